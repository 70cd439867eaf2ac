"""The evaluation on the test split during training: when it is due and the figures it logs under ``test/``."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.trainers.config import TrainerConfig

if TYPE_CHECKING:
    from sadrl.evaluate import EvalResult

__all__ = ["EVERY", "crossed", "test_due", "test_figures", "test_settings", "random_state_kept"]

#: The test episode's video keeps every this many simulator steps (0.1 s each): smaller files.
EVERY = 2


def crossed(before: int, after: int, every: int) -> bool:
    """Whether going from ``before`` to ``after`` frames passes (or reaches) a multiple of ``every``."""
    return after // every > before // every


def test_due(before: int, after: int, cfg: TrainerConfig) -> bool:
    """Whether the update that took the run from ``before`` to ``after`` frames is followed by a test:
    every ``eval.interval_frames`` and at the end."""
    return crossed(before, after, cfg.eval.interval_frames) or after >= cfg.collector.total_frames


def test_settings(cfg: TrainerConfig) -> dict:
    """The run's device, env (not compiled: tests are short), options and shield, as the evaluations take them."""
    return dict(device=cfg.device, config=dataclasses.replace(cfg.env, compile=False), options=cfg.options,
                shield=cfg.shield)


def random_state_kept(cfg: TrainerConfig):
    """A context in which torch's random state (CPU, and the run's CUDA device) is a copy, restored after it."""
    device = torch.device(cfg.device)
    return torch.random.fork_rng(devices=[device] if device.type == "cuda" else [])


def test_figures(policy, bank: ScenarioBank, cfg: TrainerConfig, hierarchical: bool = True,
                 video: bool = False) -> tuple[dict, EvalResult, list | None]:
    """The test split's figures for the high-level ``policy`` with the run's env, options and shield:
    greedy under ``test/`` (``test/share/goal_reached`` is G) and with the policy sampling under
    ``test/sampled/``; the greedy evaluation's result (per scenario); and with ``video`` (and the
    hierarchy) the frames of the greedy episode on test scenario ``cfg.logger.video_scenario``,
    every :data:`EVERY`-th step (else None).

    With the hierarchy both run in one batch (:func:`~sadrl.evaluate.evaluate_policies`: the
    greedy rows and the sampling rows side by side, ``2 x`` the split's scenarios), and the video is
    drawn from that batch's greedy row as it steps. The sampling draws from a copy of torch's random
    state, so that a test leaves the training's random stream as it was: a run trains the same
    whatever its tests (their interval, the split, how they run).
    """
    settings = test_settings(cfg)
    recorder = None
    if video and hierarchical:
        from sadrl.watch import EpisodeRecorder

        k = cfg.logger.video_scenario
        if k >= bank.batch_size[0]:
            raise ValueError(f"config: logger.video_scenario={k}, but the test split has {bank.batch_size[0]} scenarios")
        recorder = EpisodeRecorder(bank, {k: k}, every=EVERY)
    with random_state_kept(cfg):
        results = _results(policy, bank, cfg, hierarchical, settings, recorder)
    out = {}
    for prefix, result in zip(("test/", "test/sampled/"), results):
        out.update({f"{prefix}{k}": v for k, v in result.summary().items()})
    return out, results[0], None if recorder is None else recorder.frames[cfg.logger.video_scenario]


def _results(policy, bank: ScenarioBank, cfg: TrainerConfig, hierarchical: bool, settings: dict,
             recorder=None) -> list[EvalResult]:
    from sadrl.evaluate import evaluate, evaluate_policies
    from sadrl.modules.baselines import Sampled

    if hierarchical:
        return evaluate_policies([policy, Sampled(policy)], bank, batch_size=max(cfg.env.batch_size, 2 * len(bank)),
                                 on_step=recorder, **settings)
    return [evaluate(policy, bank, batch_size=cfg.env.batch_size, hierarchical=False, deterministic=d, **settings)
            for d in (True, False)]
