"""The hierarchical environment and policy: high-level options, the pilot and the shield.

:func:`make_env` wraps a :class:`~sadrl.envs.HighwayEnv` with the pilot's state primer and
the shield; :func:`hierarchical_policy` puts any high-level module that writes ``"option"``
in front of the pilot, as one ``TensorDictSequential`` that TorchRL collectors run.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import Compose, TransformedEnv

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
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
    transform = Compose(pilot_primer(base.batch_size, base.device), Shield.for_env(base, pilot, shield))
    return TransformedEnv(base, transform), pilot


def hierarchical_policy(high_level: TensorDictModuleBase, pilot: Pilot) -> TensorDictSequential:
    """``high_level`` (writes ``"option"``), then ``pilot`` (writes the control ``"action"``)."""
    return TensorDictSequential(high_level, pilot)
