"""The evaluation on the test split during training: when it is due and the figures it logs under ``test/``."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from sadrl.envs.bank import ScenarioBank
from sadrl.trainers.config import TrainerConfig

if TYPE_CHECKING:
    from sadrl.evaluate import EvalResult

__all__ = ["crossed", "test_due", "test_figures"]


def crossed(before: int, after: int, every: int) -> bool:
    """Whether going from ``before`` to ``after`` frames passes (or reaches) a multiple of ``every``."""
    return after // every > before // every


def test_due(before: int, after: int, cfg: TrainerConfig) -> bool:
    """Whether the update that took the run from ``before`` to ``after`` frames is followed by a test:
    every ``eval.interval_frames`` and at the end."""
    return crossed(before, after, cfg.eval.interval_frames) or after >= cfg.collector.total_frames


def test_figures(policy, bank: ScenarioBank, cfg: TrainerConfig, hierarchical: bool = True) -> tuple[dict, EvalResult]:
    """The test split's figures for the high-level ``policy`` with the run's env, options and shield:
    greedy under ``test/`` (``test/share/goal_reached`` is G) and with the policy sampling under
    ``test/sampled/``; and the greedy evaluation's result (per scenario)."""
    from sadrl.evaluate import evaluate

    out, results = {}, []
    for prefix, deterministic in (("test/", True), ("test/sampled/", False)):
        result = evaluate(policy, bank, batch_size=cfg.env.batch_size, device=cfg.device,
                          config=dataclasses.replace(cfg.env, compile=False), options=cfg.options,
                          shield=cfg.shield, hierarchical=hierarchical, deterministic=deterministic)
        out.update({f"{prefix}{k}": v for k, v in result.summary().items()})
        results.append(result)
    return out, results[0]
