"""The hierarchical environment and policy: high-level options, the pilot and the shield.

:func:`make_env` wraps a :class:`~sadrl.envs.HighwayEnv` with the state primers of the
pilot and of the decision rule, and the shield; :func:`hierarchical_policy` puts any
high-level module that writes ``"option"`` in front of the decision rule (options run until
they end) and the pilot, as one ``TensorDictSequential`` that TorchRL collectors run.
:class:`PolicyMux` runs several high-level policies side by side, each sub-env choosing the
option of its own policy (evaluation runs every policy in one batch).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import Tensor
from torchrl.envs import Compose, TransformedEnv

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.modules.decisions import DecisionRule, decision_primer
from sadrl.modules.options import OptionConfig
from sadrl.modules.pilot import Pilot, pilot_primer
from sadrl.modules.shield import Shield, ShieldConfig

__all__ = ["make_env", "hierarchical_policy", "PolicyMux", "policy_period"]


def make_env(
    bank: ScenarioBank,
    batch_size: int = 1,
    config: HighwayConfig | None = None,
    device: torch.device | str | None = None,
    seed: int = 0,
    options: OptionConfig | None = None,
    shield: ShieldConfig | None = None,
) -> tuple[TransformedEnv, Pilot]:
    """The hierarchical environment and the pilot that goes with it.

    Args:
        bank, batch_size, config, device, seed: as for :class:`~sadrl.envs.HighwayEnv`.
        options: what the options mean (accelerations, lane-change duration).
        shield: the shield's thresholds; ``ShieldConfig(enabled=False)`` switches it off.

    Returns:
        ``(env, pilot)``: the env (a ``TransformedEnv`` whose actions are ``"option"`` and the
        control ``"action"``, with ``"action_mask"`` in its observation) and the pilot to put
        in the policy (:func:`hierarchical_policy`).
    """
    base = HighwayEnv(bank, batch_size=batch_size, config=config, device=device, seed=seed)
    pilot = Pilot.for_env(base, options)
    transform = Compose(pilot_primer(base.batch_size, base.device),
                        decision_primer(base.batch_size, base.device, pilot.options.decide_when_lane_opens),
                        Shield.for_env(base, pilot, shield))
    return TransformedEnv(base, transform), pilot


def policy_period(high_level: TensorDictModuleBase, pilot: Pilot) -> float:
    """How long ``high_level``'s options hold [s]: its ``decision_period`` attribute if it has one
    (the rule-based driver decides at every step), else the pilot's ``OptionConfig.decision_period``."""
    period = getattr(high_level, "decision_period", None)
    return float(pilot.options.decision_period if period is None else period)


def hierarchical_policy(high_level: TensorDictModuleBase, pilot: Pilot,
                        decision_period: float | Tensor | None = None) -> TensorDictSequential:
    """``high_level`` (proposes ``"option"``), the decision rule, then ``pilot`` (writes the control ``"action"``).

    Args:
        high_level: any module that writes ``"option"``.
        pilot: the env's pilot (its options and time step).
        decision_period: how long options hold [s] (a ``(B,)`` tensor: per sub-env); None:
            :func:`policy_period`.
    """
    if decision_period is None:
        decision_period = policy_period(high_level, pilot)
    rule = DecisionRule(decision_period, pilot.dt, option_key=pilot.option_key,
                        on_lane_open=pilot.options.decide_when_lane_opens)
    return TensorDictSequential(high_level, rule, pilot)


class PolicyMux(TensorDictModuleBase):
    """Several high-level policies at once: sub-env ``i`` executes the option of ``policies[rows[i]]``.

    Every policy with a sub-env in the batch runs on the whole batch, and the mux keeps, row by
    row, the option of the row's policy. A deterministic policy's choice in a row depends on that row alone, so it is the
    one it makes running alone; a stochastic one draws for the whole batch, so its draws differ.

    Args:
        policies: high-level modules that each write ``option_key``.
        rows: ``(B,)`` long, the policy of each sub-env (set again with :attr:`rows` between batches).
        option_key: where the policies write their option.
    """

    def __init__(self, policies: list[TensorDictModuleBase], rows: Tensor, option_key: str = "option"):
        super().__init__()
        self.policies = torch.nn.ModuleList(policies)
        self.rows, self.option_key = rows, option_key
        self.in_keys = sorted({k for p in policies for k in p.in_keys}, key=str)
        self.out_keys = [option_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        rows = self.rows
        used = torch.bincount(rows, minlength=len(self.policies)).tolist()
        option = None
        for i, policy in enumerate(self.policies):
            if not used[i]:  # no sub-env of this batch runs it
                continue
            proposed = policy(tensordict).get(self.option_key)
            rows = rows.to(proposed.device)
            option = proposed if option is None else torch.where(rows.reshape(proposed.shape) == i, proposed, option)
        return tensordict.set(self.option_key, option)
