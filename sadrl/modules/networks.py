"""The learner's networks: the high-level actor, the value network, the Q-network, the continuous actor.

Every network reads every ``("observation", ...)`` entry, flattened and concatenated into
``"features"`` by :class:`ObservationFlattener` (like Stable-Baselines3's MultiInputPolicy),
and is built from an environment's specs, so that it fits any bank. With ``safety_features``
the features also hold :func:`safety_features` of the neighbours (inverse time to collision,
the deceleration that closing needs, the time gap), computed from the observation by
:class:`SafetyFeatures`: what the rule-based driver and the shield read from it.
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn
from torchrl.data import Categorical
from torchrl.modules import MLP, MaskedCategorical, ProbabilisticActor, QValueModule, TanhNormal, ValueOperator

from sadrl.envs import observation as ob
from sadrl.modules.options import NUM_OPTIONS

__all__ = ["ObservationFlattener", "SafetyFeatures", "safety_features", "make_option_actor", "make_value_network",
           "make_q_network", "make_continuous_actor", "option_spec"]


def option_spec(device: torch.device | str | None = None) -> Categorical:
    """The unbatched spec of ``"option"`` (twelve options)."""
    return Categorical(NUM_OPTIONS, shape=(), dtype=torch.long, device=device)


class ObservationFlattener(TensorDictModuleBase):
    """Concatenate observation entries, each flattened past the batch dims, into ``out_key``.

    Args:
        keys: the entries, in order (e.g. :meth:`from_env`).
        shapes: the shape of each entry past the batch dims.
        out_key: where the features go (float32).
    """

    def __init__(self, keys: Sequence, shapes: Sequence[Sequence[int]], out_key: str = "features"):
        super().__init__()
        self.in_keys, self.out_keys = list(keys), [out_key]
        self.shapes = [torch.Size(s) for s in shapes]

    @classmethod
    def from_env(cls, env, prefix: str = "observation", out_key: str = "features") -> "ObservationFlattener":
        """Every leaf under ``prefix`` of ``env``'s observation spec, in sorted key order."""
        spec = env.observation_spec[prefix]
        batch = len(env.batch_size)
        keys = sorted(spec.keys(True, True), key=str)
        shapes = [spec[k].shape[batch:] for k in keys]
        return cls([(prefix, *((k,) if isinstance(k, str) else k)) for k in keys], shapes, out_key)

    @property
    def num_features(self) -> int:
        return sum(s.numel() for s in self.shapes)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        parts = []
        for key, shape in zip(self.in_keys, self.shapes):
            value = tensordict.get(key)
            lead = value.shape[: value.ndim - len(shape)]
            parts.append(value.reshape(*lead, shape.numel()).float())
        return tensordict.set(self.out_keys[0], torch.cat(parts, dim=-1))


#: Columns of :func:`safety_features`, per neighbour slot.
SAFETY_FEATURES = ("inverse_ttc", "needed_decel", "time_gap")
_MAX_INVERSE_TTC = 2.0  # [1/s]: a time to collision of 0.5 s or less
_MAX_NEEDED_DECEL = 20.0  # [m/s^2]
_STOP_GAP = 2.0  # [m]: the gap that closing must leave
_MAX_TIME_GAP = 10.0  # [s]


def safety_features(ego: Tensor, neighbors: Tensor, sensor_range: float) -> Tensor:
    """How urgent each neighbour is, from the observation: ``(..., 6, 3)`` float.

    For a lead (``left_lead``, ``lead``, ``right_lead``) the closing speed is the ego's speed
    minus the lead's, for a follower the follower's minus the ego's. Per slot, in this order:

    - ``inverse_ttc``: closing speed / gap [1/s] (0 when not closing), at most 2, halved (0..1);
    - ``needed_decel``: closing^2 / (2 (gap - 2 m)) [m/s^2], the constant deceleration that ends
      the closing 2 m short of the other vehicle (0 when not closing), at most 20, over
      :data:`~sadrl.envs.observation.ACCEL_SCALE`;
    - ``time_gap``: gap / the speed of the rear vehicle of the pair [s], at most 10, over
      :data:`~sadrl.envs.observation.TIME_SCALE`.

    An empty slot reads 0, 0, 1 (nothing closing, the longest time gap).

    Args:
        ego: ``(..., 12)`` ``("observation", "ego")``.
        neighbors: ``(..., 6, 4)`` ``("observation", "neighbors")``.
        sensor_range: the environment's sensor range [m] (the gap's scale).
    """
    v = ob.decode_ego(ego).speed[..., None]
    nb = ob.decode_neighbors(neighbors, sensor_range)
    follower = torch.tensor([s.endswith("follower") for s in ob.NEIGHBOR_SLOTS], device=ego.device)
    closing = torch.where(follower, nb.relative_speed, -nb.relative_speed).clamp_min(0.0)
    gap = nb.gap.clamp_min(0.0)
    inverse_ttc = (closing / gap.clamp_min(0.1)).clamp_max(_MAX_INVERSE_TTC) / _MAX_INVERSE_TTC
    needed = (closing * closing / (2 * (gap - _STOP_GAP).clamp_min(0.5))).clamp_max(_MAX_NEEDED_DECEL)
    rear_speed = torch.where(follower, v + nb.relative_speed, v).clamp_min(0.1)
    time_gap = (gap / rear_speed).clamp_max(_MAX_TIME_GAP) / ob.TIME_SCALE
    out = torch.stack((inverse_ttc, needed / ob.ACCEL_SCALE, time_gap), dim=-1)
    empty = torch.tensor([0.0, 0.0, 1.0], dtype=out.dtype, device=out.device)
    return torch.where(nb.present[..., None], out, empty)


class SafetyFeatures(TensorDictModuleBase):
    """:func:`safety_features` of the observation, flattened to ``(..., 18)`` under ``out_key``.

    Args:
        sensor_range: the environment's sensor range [m].
    """

    def __init__(self, sensor_range: float, out_key: str = "safety_features"):
        super().__init__()
        self.sensor_range = float(sensor_range)
        self.in_keys, self.out_keys = [("observation", "ego"), ("observation", "neighbors")], [out_key]

    num_features = len(ob.NEIGHBOR_SLOTS) * len(SAFETY_FEATURES)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        f = safety_features(tensordict.get(self.in_keys[0]), tensordict.get(self.in_keys[1]), self.sensor_range)
        return tensordict.set(self.out_keys[0], f.flatten(-2))


def _encoder(env, safety: bool) -> tuple[list[TensorDictModuleBase], int]:
    """The modules that write ``"features"``, in order, and how many features there are."""
    flat = ObservationFlattener.from_env(env)
    if not safety:
        return [flat], flat.num_features
    derived = SafetyFeatures(getattr(env, "base_env", env).config.sensor_range)
    flat = ObservationFlattener([*flat.in_keys, derived.out_keys[0]], [*flat.shapes, (derived.num_features,)])
    return [derived, flat], flat.num_features


def _mlp(num_in: int, num_out: int, hidden: Sequence[int], activation=nn.Tanh) -> MLP:
    return MLP(in_features=num_in, out_features=num_out, num_cells=list(hidden), activation_class=activation)


def make_option_actor(env, hidden: Sequence[int] = (64, 64), mask_key: str = "action_mask",
                      option_key: str = "option", safety_features: bool = False) -> ProbabilisticActor:
    """The high-level actor: ``MaskedCategorical`` over the twelve options from an MLP.

    Writes ``option_key`` and its ``"action_log_prob"``; samples only options the
    ``mask_key`` entry allows (the shield's mask). Its deterministic mode is the most likely
    allowed option. ``safety_features``: the MLP also reads :class:`SafetyFeatures`.
    """
    features, n = _encoder(env, safety_features)
    logits = TensorDictModule(_mlp(n, NUM_OPTIONS, hidden), in_keys=["features"], out_keys=["logits"])
    return ProbabilisticActor(
        TensorDictSequential(*features, logits), in_keys={"logits": "logits", "mask": mask_key}, out_keys=[option_key],
        distribution_class=MaskedCategorical, return_log_prob=True, spec=option_spec(env.device),
    )


def make_value_network(env, hidden: Sequence[int] = (64, 64), safety_features: bool = False) -> TensorDictSequential:
    """State-value network for actor-critic losses: writes ``"state_value"``."""
    features, n = _encoder(env, safety_features)
    return TensorDictSequential(*features, ValueOperator(_mlp(n, 1, hidden), in_keys=["features"]))


def make_q_network(env, hidden: Sequence[int] = (64, 64), mask_key: str = "action_mask",
                   option_key: str = "option", num_outputs_per_option: int = 1,
                   safety_features: bool = False) -> TensorDictSequential:
    """Q-network head over the options for value-based losses (DQN).

    Writes ``"action_value"`` ``(..., 12)`` and the greedy allowed ``option_key`` with its
    ``"chosen_action_value"``. With ``num_outputs_per_option > 1`` the MLP's output is
    ``(..., num_outputs_per_option * 12)`` under ``"quantiles"`` instead, for distributional
    losses (QR-DQN), and the greedy option uses their mean. ``safety_features``: the MLP also
    reads :class:`SafetyFeatures`.
    """
    features, num_in = _encoder(env, safety_features)
    n = int(num_outputs_per_option)
    mlp = _mlp(num_in, NUM_OPTIONS * n, hidden, activation=nn.ReLU)
    if n == 1:
        head = TensorDictModule(mlp, in_keys=["features"], out_keys=["action_value"])
        return TensorDictSequential(*features, head, QValueModule(
            action_space="categorical", action_mask_key=mask_key, spec=option_spec(env.device),
            out_keys=[option_key, "action_value", "chosen_action_value"]))
    quantiles = TensorDictModule(nn.Sequential(mlp, nn.Unflatten(-1, (n, NUM_OPTIONS))), in_keys=["features"],
                                 out_keys=["quantiles"])
    mean = TensorDictModule(lambda q: q.mean(-2), in_keys=["quantiles"], out_keys=["action_value"])
    return TensorDictSequential(*features, quantiles, mean, QValueModule(
        action_space="categorical", action_mask_key=mask_key, spec=option_spec(env.device),
        out_keys=[option_key, "action_value", "chosen_action_value"]))


def make_continuous_actor(env, hidden: Sequence[int] = (64, 64), safety_features: bool = False) -> ProbabilisticActor:
    """The no-hierarchy ablation's actor: a ``TanhNormal`` over the control within its bounds.

    Writes ``"action"`` ``[steering velocity, acceleration]`` and its log-probability; use it
    on a plain :class:`~sadrl.envs.HighwayEnv` (no pilot, no shield). ``safety_features``: the
    MLP also reads :class:`SafetyFeatures`.
    """
    features, n = _encoder(env, safety_features)
    spec = env.action_spec
    low, high = spec.space.low.reshape(-1, 2)[0], spec.space.high.reshape(-1, 2)[0]
    net = nn.Sequential(_mlp(n, 4, hidden), NormalParamExtractor())
    params = TensorDictModule(net, in_keys=["features"], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        TensorDictSequential(*features, params), in_keys=["loc", "scale"], out_keys=["action"],
        distribution_class=TanhNormal, distribution_kwargs={"low": low, "high": high}, return_log_prob=True,
        spec=env.action_spec_unbatched if hasattr(env, "action_spec_unbatched") else None,
    )
