"""When the high-level policy decides: options that run until they end (a semi-MDP).

The high-level policy proposes an option at every simulator step; :class:`DecisionRule` keeps
the running option instead, except at a *decision*. A decision comes

- at the first step of an episode;
- when the running option ends: a lane change when the pilot has completed it (or it never
  started), or the shield has aborted it; any other option when it has run for
  ``decision_period`` seconds;
- at once when the shield masks the running option;
- with ``OptionConfig.decide_when_lane_opens``, also when a lane change the shield did not
  allow at the previous step becomes allowed while the ego keeps its lane (an escape that opens
  between decisions is seen when it opens, as a driver who decides at every step sees it).

Between decisions the pilot keeps executing the running option at the simulator's time step.
A rollout marks its decision steps under ``"decision"``; the losses learn from those steps
only (:mod:`sadrl.trainers.returns`). A ``decision_period`` of one simulator step or less
decides at every step, lane changes included: a flat policy, as before options ran.

The running option and the time left of its hold travel under ``("option_hold", ...)`` like
the pilot's state (read from the root, written to ``"next"``); :func:`decision_primer` clears
them at resets, so that the first step of an episode is a decision; with lane openings on, the
lane changes allowed at the previous step travel there too (``("option_hold", "lanes_open")``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from sadrl.modules.options import CHANGE_LEFT, CHANGE_RIGHT, KEEP_LANE, LONGITUDINAL, NUM_OPTIONS, split_option

__all__ = ["HOLD_STATE", "LANES_OPEN", "decide", "open_lanes", "DecisionRule", "decision_primer"]

#: The decision state, each ``(B,)``: the running option (long) and the time left of its hold [s].
HOLD_STATE = ("option", "remaining")
#: The decision state's entry of the lane changes allowed at the previous step (``decide_when_lane_opens``).
LANES_OPEN = "lanes_open"


def open_lanes(mask: Tensor) -> Tensor:
    """``(B,)`` long bits of the lane changes ``mask`` ``(B, 12)`` allows: 1 left (any longitudinal part), 2 right."""
    n = len(LONGITUDINAL)
    left = mask[:, CHANGE_LEFT * n:(CHANGE_LEFT + 1) * n].any(-1)
    right = mask[:, CHANGE_RIGHT * n:(CHANGE_RIGHT + 1) * n].any(-1)
    return left.long() + 2 * right.long()


def decide(proposed: Tensor, running: Tensor, remaining: Tensor, direction: Tensor, mask: Tensor | None,
           period: float | Tensor, dt: float, opened: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """The option each sub-env executes this step, whether it is a decision, and the hold left after it.

    Args:
        proposed: ``(B,)`` long options the high-level policy proposes now.
        running: ``(B,)`` long the running option (any value where ``remaining`` is 0 at a reset).
        remaining: ``(B,)`` float time left of the running option's hold [s]; 0 at a reset.
        direction: ``(B,)`` long the pilot's lane change now: +1 left, -1 right, 0 none.
        mask: ``(B, 12)`` bool options the shield allows, or None (all).
        period: how long an option other than a lane change holds [s]: one float for all rows, or
            a ``(B,)`` float tensor, one period per row (rows of several policies run together).
        dt: the simulator's time step [s].
        opened: ``(B,)`` bool, a lane change became allowed at this step (a decision unless a
            lane change runs); None: no such decisions.

    Returns:
        ``(option, decision, remaining)``: the option executed, ``(B,)`` bool whether it was
        chosen now, and its hold left after this step [s].
    """
    lateral, _ = split_option(running)
    changing = lateral != KEEP_LANE
    expected = torch.where(lateral == CHANGE_LEFT, 1, -1)
    # A lane change ends when the pilot has none running, or runs one the other way (aborted).
    decision = torch.where(changing, direction != expected, remaining <= 1e-6)
    if mask is not None:
        held_allowed = mask.gather(-1, running.clamp(0, NUM_OPTIONS - 1)[..., None])[..., 0]
        decision = decision | ~held_allowed
    if opened is not None:
        decision = decision | (opened & ~changing)
    if isinstance(period, Tensor):  # one period per row
        decision = decision | (period <= dt * (1 + 1e-6))
        hold = period.to(remaining.dtype).expand_as(remaining)
    else:
        if period <= dt * (1 + 1e-6):  # one step or less: decide at every step
            decision = torch.ones_like(decision)
        hold = torch.full_like(remaining, period)
    option = torch.where(decision, proposed, running)
    remaining = torch.where(decision, hold, remaining) - dt
    return option, decision, remaining.clamp_min(0.0)


class DecisionRule(TensorDictModuleBase):
    """:func:`decide` as a ``TensorDictModule``, between the high-level policy and the pilot.

    Reads ``option_key`` (the proposal), ``("option_hold", k)``, ``("pilot", "direction")`` and
    ``"action_mask"``; writes ``option_key`` (what runs), ``"decision"`` and
    ``("next", "option_hold", k)``. Without ``("option_hold", ...)`` entries every step is a
    decision's first step. With ``on_lane_open`` it also reads and writes
    ``("option_hold", "lanes_open")`` (:func:`open_lanes`), and a lane change that opens is a decision.

    Args:
        period: hold of an option other than a lane change [s]; one step or less: every step.
            A ``(B,)`` tensor gives each sub-env its own (a float for all of them).
        dt: the simulator's time step [s].
        option_key: where the high-level policy writes its option.
        on_lane_open: also decide when a lane change becomes allowed (``OptionConfig.decide_when_lane_opens``).
    """

    def __init__(self, period: float | Tensor, dt: float, option_key: str = "option", on_lane_open: bool = False):
        super().__init__()
        self.period = period if isinstance(period, Tensor) else float(period)
        self.dt, self.option_key, self.on_lane_open = float(dt), option_key, bool(on_lane_open)
        state = (*HOLD_STATE, LANES_OPEN) if self.on_lane_open else HOLD_STATE
        self.in_keys = [option_key, ("pilot", "direction"), "action_mask", *(("option_hold", k) for k in state)]
        self.out_keys = [option_key, "decision", *(("next", "option_hold", k) for k in state)]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        proposed = tensordict.get(self.option_key)
        shape = proposed.shape
        proposed = proposed.reshape(-1)
        zeros = torch.zeros_like(proposed)
        running = tensordict.get(("option_hold", "option"), zeros).reshape(-1)
        remaining = tensordict.get(("option_hold", "remaining"), torch.zeros(proposed.shape, device=proposed.device))
        direction = tensordict.get(("pilot", "direction"), zeros).reshape(-1)
        mask = tensordict.get("action_mask", None)
        mask = None if mask is None else mask.reshape(-1, NUM_OPTIONS)
        period = self.period
        if isinstance(period, Tensor):
            period = period.to(proposed.device).reshape(-1).expand(proposed.shape)
        opened = None
        if self.on_lane_open and mask is not None:
            lanes = open_lanes(mask)
            before = tensordict.get(("option_hold", LANES_OPEN), torch.zeros_like(lanes)).reshape(-1)
            opened = (lanes & ~before) != 0
            tensordict.set(("next", "option_hold", LANES_OPEN), lanes.reshape(shape))
        option, decision, left = decide(proposed, running, remaining.reshape(-1).float(), direction, mask,
                                        period, self.dt, opened)
        tensordict.set(self.option_key, option.reshape(shape))
        tensordict.set("decision", decision.reshape(shape))
        tensordict.set(("next", "option_hold", "option"), option.reshape(shape))
        tensordict.set(("next", "option_hold", "remaining"), left.reshape(shape))
        return tensordict


def decision_primer(batch_shape: torch.Size | tuple = (), device: torch.device | str | None = None,
                    lanes_open: bool = False) -> TensorDictPrimer:
    """A :class:`~torchrl.envs.TensorDictPrimer` that clears ``("option_hold", ...)`` at resets
    (``lanes_open``: with the entry of :data:`LANES_OPEN`, for ``decide_when_lane_opens``)."""
    batch_shape = torch.Size(batch_shape)
    spec = Composite(option=Unbounded(shape=batch_shape, dtype=torch.long, device=device),
                     remaining=Unbounded(shape=batch_shape, dtype=torch.float32, device=device),
                     shape=batch_shape, device=device)
    if lanes_open:
        spec[LANES_OPEN] = Unbounded(shape=batch_shape, dtype=torch.long, device=device)
    return TensorDictPrimer(Composite(option_hold=spec, shape=batch_shape, device=device), default_value=0.0,
                            reset_key="_reset")
