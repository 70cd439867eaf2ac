"""The hierarchical environment and policy: high-level options, the pilot and the shield.

:func:`make_env` wraps a :class:`~sadrl.envs.HighwayEnv` with the state primers of the
pilot and of the decision rule, and the shield; :func:`hierarchical_policy` puts any
high-level module that writes ``"option"`` in front of the decision rule (options run until
they end) and the pilot, as one ``TensorDictSequential`` that TorchRL collectors run.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import Compose, TransformedEnv

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.modules.decisions import DecisionRule, decision_primer
from sadrl.modules.options import OptionConfig
from sadrl.modules.pilot import Pilot, pilot_primer
from sadrl.modules.shield import Shield, ShieldConfig

__all__ = ["make_env", "hierarchical_policy"]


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
    transform = Compose(pilot_primer(base.batch_size, base.device), decision_primer(base.batch_size, base.device),
                        Shield.for_env(base, pilot, shield))
    return TransformedEnv(base, transform), pilot


def hierarchical_policy(high_level: TensorDictModuleBase, pilot: Pilot,
                        decision_period: float | None = None) -> TensorDictSequential:
    """``high_level`` (proposes ``"option"``), the decision rule, then ``pilot`` (writes the control ``"action"``).

    Args:
        high_level: any module that writes ``"option"``.
        pilot: the env's pilot (its options and time step).
        decision_period: how long options hold [s]; None: the ``decision_period`` attribute of
            ``high_level`` if it has one (the rule-based driver decides at every step), else
            the pilot's ``OptionConfig.decision_period``.
    """
    if decision_period is None:
        decision_period = getattr(high_level, "decision_period", None)
    if decision_period is None:
        decision_period = pilot.options.decision_period
    rule = DecisionRule(decision_period, pilot.dt, option_key=pilot.option_key)
    return TensorDictSequential(high_level, rule, pilot)
