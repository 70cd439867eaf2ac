"""The learner's networks: the high-level actor, the value network, the Q-network, the continuous actor.

Every network reads every ``("observation", ...)`` entry, flattened and concatenated into
``"features"`` by :class:`ObservationFlattener` (like Stable-Baselines3's MultiInputPolicy),
and is built from an environment's specs, so that it fits any bank.
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import MLP, MaskedCategorical, ProbabilisticActor, QValueModule, TanhNormal, ValueOperator

from sadrl.modules.options import NUM_OPTIONS

__all__ = ["ObservationFlattener", "make_option_actor", "make_value_network", "make_q_network",
           "make_continuous_actor", "option_spec"]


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


def _mlp(num_in: int, num_out: int, hidden: Sequence[int], activation=nn.Tanh) -> MLP:
    return MLP(in_features=num_in, out_features=num_out, num_cells=list(hidden), activation_class=activation)


def make_option_actor(env, hidden: Sequence[int] = (64, 64), mask_key: str = "action_mask",
                      option_key: str = "option") -> ProbabilisticActor:
    """The high-level actor: ``MaskedCategorical`` over the twelve options from an MLP.

    Writes ``option_key`` and its ``"action_log_prob"``; samples only options the
    ``mask_key`` entry allows (the shield's mask). Its deterministic mode is the most likely
    allowed option.
    """
    flat = ObservationFlattener.from_env(env)
    logits = TensorDictModule(_mlp(flat.num_features, NUM_OPTIONS, hidden), in_keys=["features"], out_keys=["logits"])
    return ProbabilisticActor(
        TensorDictSequential(flat, logits), in_keys={"logits": "logits", "mask": mask_key}, out_keys=[option_key],
        distribution_class=MaskedCategorical, return_log_prob=True, spec=option_spec(env.device),
    )


def make_value_network(env, hidden: Sequence[int] = (64, 64)) -> TensorDictSequential:
    """State-value network for actor-critic losses: writes ``"state_value"``."""
    flat = ObservationFlattener.from_env(env)
    return TensorDictSequential(flat, ValueOperator(_mlp(flat.num_features, 1, hidden), in_keys=["features"]))


def make_q_network(env, hidden: Sequence[int] = (64, 64), mask_key: str = "action_mask",
                   option_key: str = "option", num_outputs_per_option: int = 1) -> TensorDictSequential:
    """Q-network head over the options for value-based losses (DQN).

    Writes ``"action_value"`` ``(..., 12)`` and the greedy allowed ``option_key`` with its
    ``"chosen_action_value"``. With ``num_outputs_per_option > 1`` the MLP's output is
    ``(..., num_outputs_per_option * 12)`` under ``"quantiles"`` instead, for distributional
    losses (QR-DQN), and the greedy option uses their mean.
    """
    flat = ObservationFlattener.from_env(env)
    n = int(num_outputs_per_option)
    mlp = _mlp(flat.num_features, NUM_OPTIONS * n, hidden, activation=nn.ReLU)
    if n == 1:
        head = TensorDictModule(mlp, in_keys=["features"], out_keys=["action_value"])
        return TensorDictSequential(flat, head, QValueModule(
            action_space="categorical", action_mask_key=mask_key, spec=option_spec(env.device),
            out_keys=[option_key, "action_value", "chosen_action_value"]))
    quantiles = TensorDictModule(nn.Sequential(mlp, nn.Unflatten(-1, (n, NUM_OPTIONS))), in_keys=["features"],
                                 out_keys=["quantiles"])
    mean = TensorDictModule(lambda q: q.mean(-2), in_keys=["quantiles"], out_keys=["action_value"])
    return TensorDictSequential(flat, quantiles, mean, QValueModule(
        action_space="categorical", action_mask_key=mask_key, spec=option_spec(env.device),
        out_keys=[option_key, "action_value", "chosen_action_value"]))


def make_continuous_actor(env, hidden: Sequence[int] = (64, 64)) -> ProbabilisticActor:
    """The no-hierarchy ablation's actor: a ``TanhNormal`` over the control within its bounds.

    Writes ``"action"`` ``[steering velocity, acceleration]`` and its log-probability; use it
    on a plain :class:`~sadrl.envs.HighwayEnv` (no pilot, no shield).
    """
    flat = ObservationFlattener.from_env(env)
    spec = env.action_spec
    low, high = spec.space.low.reshape(-1, 2)[0], spec.space.high.reshape(-1, 2)[0]
    net = nn.Sequential(_mlp(flat.num_features, 4, hidden), NormalParamExtractor())
    params = TensorDictModule(net, in_keys=["features"], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        TensorDictSequential(flat, params), in_keys=["loc", "scale"], out_keys=["action"],
        distribution_class=TanhNormal, distribution_kwargs={"low": low, "high": high}, return_log_prob=True,
        spec=env.action_spec_unbatched if hasattr(env, "action_spec_unbatched") else None,
    )
