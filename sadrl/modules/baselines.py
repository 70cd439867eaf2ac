"""Baseline high-level policies: maintain, random, and a simple rule-based driver.

Each is a ``TensorDictModule`` that writes ``"option"`` like a learned actor, so it goes
wherever one goes: in front of the pilot (:func:`~sadrl.modules.hierarchy.hierarchical_policy`),
in a collector, in :func:`~sadrl.evaluate.evaluate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torch import Tensor

from sadrl.envs import observation as ob
from sadrl.modules.options import (
    ACCELERATE, BRAKE, CHANGE_LEFT, CHANGE_RIGHT, HARD_BRAKE, KEEP_LANE, LONGITUDINAL, MAINTAIN, NUM_OPTIONS,
    option_index,
)
from sadrl.modules.shield import safest_allowed

__all__ = ["ConstantOption", "maintain_policy", "RandomOption", "Sampled", "untrained_actor", "RuleConfig", "RuleBasedDriver", "rule_based_option"]


def _batch(td: TensorDictBase) -> tuple[torch.Size, torch.device]:
    ego = td.get(("observation", "ego"))
    return ego.shape[:-1], ego.device


class ConstantOption(TensorDictModuleBase):
    """Always the same option (an index or ``"lateral/longitudinal"`` name)."""

    def __init__(self, option: int | str, out_key: str = "option"):
        super().__init__()
        self.option = option_index(*option.split("/")) if isinstance(option, str) else int(option)
        self.in_keys, self.out_keys = [("observation", "ego")], [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        shape, device = _batch(tensordict)
        return tensordict.set(self.out_keys[0], torch.full(shape, self.option, dtype=torch.long, device=device))


def maintain_policy() -> ConstantOption:
    """The "maintain" baseline: keep the lane, keep the speed."""
    return ConstantOption(option_index(KEEP_LANE, MAINTAIN))


class RandomOption(TensorDictModuleBase):
    """Uniform over the options the ``"action_mask"`` allows (over all twelve without one).

    Behind :func:`~sadrl.modules.hierarchy.hierarchical_policy` its draw counts at each
    decision, like a learned actor's (the paper's untrained stochastic policy);
    ``per_step=True`` draws anew at every simulator step (``decision_period = 0``).

    Args:
        seed: seed of its own generator (on the first input's device).
        respect_mask: if False, uniform over all twelve options (a policy that ignores the shield).
        per_step: decide at every step instead of at the configured decisions.
    """

    def __init__(self, seed: int = 0, respect_mask: bool = True, out_key: str = "option", per_step: bool = False):
        super().__init__()
        self.seed, self.respect_mask = int(seed), respect_mask
        self.decision_period = 0.0 if per_step else None
        self.in_keys, self.out_keys = [("observation", "ego"), "action_mask"], [out_key]
        self._gen: torch.Generator | None = None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        shape, device = _batch(tensordict)
        if self._gen is None or self._gen.device != device:
            self._gen = torch.Generator(device=device).manual_seed(self.seed)
        mask = tensordict.get("action_mask", None) if self.respect_mask else None
        weights = torch.ones(*shape, NUM_OPTIONS, device=device) if mask is None else mask.float()
        flat = weights.reshape(-1, NUM_OPTIONS)
        option = torch.multinomial(flat, 1, generator=self._gen)[:, 0]
        return tensordict.set(self.out_keys[0], option.reshape(shape))


class Sampled(TensorDictModuleBase):
    """Runs a stochastic ``module`` in its sampling mode, whatever mode its caller asks for.

    Args:
        module: the stochastic module (e.g. the option actor).
        seed: None: it draws from torch's random state; a seed: from a random stream of its own,
            seeded with it on the first input's device and carried from call to call, so that
            its draws repeat from run to run and leave torch's random state as it was.
    """

    def __init__(self, module: TensorDictModuleBase, seed: int | None = None):
        super().__init__()
        self.module, self.seed = module, seed
        self.in_keys, self.out_keys = list(module.in_keys), list(module.out_keys)
        self._stream: tuple | None = None  # (device, CPU state, CUDA state or None)

    def _sample(self, tensordict: TensorDictBase) -> TensorDictBase:
        with set_exploration_type(ExplorationType.RANDOM):
            return self.module(tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.seed is None:
            return self._sample(tensordict)
        device = _batch(tensordict)[1]
        cuda = [device] if device.type == "cuda" else []
        with torch.random.fork_rng(devices=cuda):
            if self._stream is None or self._stream[0] != device:
                torch.random.default_generator.manual_seed(self.seed)
                if cuda:
                    with torch.cuda.device(device):
                        torch.cuda.manual_seed(self.seed)
            else:
                torch.set_rng_state(self._stream[1])
                if cuda:
                    torch.cuda.set_rng_state(self._stream[2], device)
            out = self._sample(tensordict)
            self._stream = (device, torch.get_rng_state(), torch.cuda.get_rng_state(device) if cuda else None)
        return out


def untrained_actor(env, hidden: tuple[int, ...] = (64, 64), seed: int = 0) -> Sampled:
    """The option actor as initialised for training (seeded), sampling from a stream of its own
    (seeded too): the learner before it learns, the same from run to run."""
    from sadrl.modules.networks import make_option_actor

    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return Sampled(make_option_actor(env, hidden), seed=seed)


@dataclass(frozen=True)
class RuleConfig:
    """Thresholds of :class:`RuleBasedDriver`.

    Attributes:
        hard_brake_decel: brake hard when stopping behind the lead needs more than this [m/s^2].
        brake_decel: brake when it needs more than this [m/s^2].
        min_time_gap: brake when the time gap to the lead is shorter [s].
        free_time_gap: accelerate only when the time gap is longer (or no lead) [s].
        standstill_gap: the gap kept to a stopped lead [m].
        desired_speed: accelerate below this speed when the road ahead is free [m/s].
        faster_by: change lane when the neighbour lane's lead is faster than the own lead by
            this much, or absent [m/s].
    """

    hard_brake_decel: float = 5.0
    brake_decel: float = 1.5
    min_time_gap: float = 1.0
    free_time_gap: float = 2.0
    standstill_gap: float = 4.0
    desired_speed: float = 33.0
    faster_by: float = 2.0


def rule_based_option(ego: Tensor, neighbors: Tensor, mask: Tensor | None, sensor_range: float,
                      cfg: RuleConfig = RuleConfig()) -> Tensor:
    """The rule-based driver's option for each sub-env.

    Longitudinal: hard brake or brake when stopping behind the lead needs more than the
    thresholds' deceleration or the time gap is short, accelerate when the road is free and
    the speed below ``desired_speed``, else maintain. Lateral: when the own lead is slower
    than desired (or forces braking), change to the neighbour lane (left first) whose lead is
    faster by ``faster_by`` or absent, if the mask allows it; else keep the lane. An option
    outside the mask becomes the closest allowed one.

    Args:
        ego: ``(B, F)`` ``("observation", "ego")``.
        neighbors: ``(B, 6, 4)`` ``("observation", "neighbors")``.
        mask: ``(B, 12)`` bool ``"action_mask"``, or None (all allowed).
        sensor_range: the environment's sensor range [m].
        cfg: thresholds.

    Returns:
        ``(B,)`` long options.
    """
    v = ob.decode_ego(ego).speed
    nb = ob.decode_neighbors(neighbors, sensor_range)
    gap, rel, present = nb.gap, nb.relative_speed, nb.present
    lead = ob.SLOT_INDEX["lead"]
    g, closing, has = gap[:, lead], -rel[:, lead], present[:, lead]
    room = (g - cfg.standstill_gap).clamp_min(0.1)
    need = torch.where(has & (closing > 0), closing * closing / (2 * room), 0.0)  # [m/s^2]
    time_gap = torch.where(has, g / v.clamp_min(0.1), torch.inf)
    lon = torch.full_like(g, MAINTAIN, dtype=torch.long)
    lon = torch.where((time_gap > cfg.free_time_gap) & (v < cfg.desired_speed), ACCELERATE, lon)
    lon = torch.where((need > cfg.brake_decel) | (time_gap < cfg.min_time_gap), BRAKE, lon)
    lon = torch.where((need > cfg.hard_brake_decel) | (has & (g < cfg.standstill_gap)), HARD_BRAKE, lon)
    # Lateral: a faster (or empty) neighbour lane when the own lead holds us up.
    held_up = has & ((v + rel[:, lead] < cfg.desired_speed - cfg.faster_by) | (lon >= BRAKE))
    own_lead_v = torch.where(has, v + rel[:, lead], torch.inf)
    lat = torch.full_like(lon, KEEP_LANE)
    for side, part in (("right", CHANGE_RIGHT), ("left", CHANGE_LEFT)):  # left last: it wins
        slot = ob.SLOT_INDEX[f"{side}_lead"]
        faster = ~present[:, slot] | (v + rel[:, slot] > own_lead_v + cfg.faster_by)
        allowed = torch.ones_like(held_up) if mask is None else mask[:, part * len(LONGITUDINAL):
                                                                       (part + 1) * len(LONGITUDINAL)].any(-1)
        lat = torch.where(held_up & faster & allowed, part, lat)
    # Changing lanes away from a slow lead needs no braking unless it is close.
    lon = torch.where((lat != KEEP_LANE) & (lon == BRAKE) & (time_gap > cfg.min_time_gap), MAINTAIN, lon)
    option = lat * len(LONGITUDINAL) + lon
    return option if mask is None else safest_allowed(option, mask)


class RuleBasedDriver(TensorDictModuleBase):
    """:func:`rule_based_option` as a ``TensorDictModule`` (reads the observation and the mask).

    A reactive driver: it decides at every simulator step (``decision_period = 0``).

    Args:
        sensor_range: the environment's sensor range [m] (``env.config.sensor_range``).
        config: thresholds.
    """

    def __init__(self, sensor_range: float = 100.0, config: RuleConfig | None = None, out_key: str = "option"):
        super().__init__()
        self.sensor_range, self.config = float(sensor_range), config or RuleConfig()
        self.decision_period = 0.0
        self.in_keys = [("observation", "ego"), ("observation", "neighbors"), "action_mask"]
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        ego, nb = tensordict.get(("observation", "ego")), tensordict.get(("observation", "neighbors"))
        shape = ego.shape[:-1]
        mask = tensordict.get("action_mask", None)
        option = rule_based_option(ego.reshape(-1, ego.shape[-1]), nb.reshape(-1, *nb.shape[-2:]),
                                   None if mask is None else mask.reshape(-1, NUM_OPTIONS), self.sensor_range,
                                   self.config)
        return tensordict.set(self.out_keys[0], option.reshape(shape))
