"""What a test evaluation shows besides its scalars: an episode of one test scenario and the figures per scenario type.

With wandb both go into the run at the evaluation's frame count: ``test/episode`` (a GIF, under
Media) and ``test/by_type`` (a table: per scenario type of the test split, the scenarios, G, the
share of every other ending and of the collisions the ego caused). With CSV the GIF is
``videos/test_episode_<frames>.gif`` in the run's folder and the table's rows go to
``test_by_type.csv`` there, one block per evaluation.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import numpy as np
import torch

from sadrl.envs.metrics import REASONS
from sadrl.evaluate import EvalResult
from sadrl.trainers.config import LoggerBackend
from sadrl.trainers.evaluation import EVERY

__all__ = ["by_type", "log_test_media"]

_COLUMNS = ["type", "scenarios", "G", *(f"share_{r}" for r in REASONS if r != "goal_reached"), "at_fault_collision"]


def by_type(result: EvalResult, kinds: list[str]) -> list[list]:
    """One row per scenario type (in order of first appearance, then ``all``) of :data:`_COLUMNS`."""
    rows = []
    for kind in [*dict.fromkeys(kinds), "all"]:
        keep = torch.tensor([kind in ("all", k) for k in kinds])
        part = EvalResult(codes=result.codes[keep], steps=result.steps[keep], interventions=result.interventions[keep],
                          at_fault=result.at_fault[keep])
        shares = part.shares
        rows.append([kind, part.episodes, shares["goal_reached"],
                     *(shares[r] for r in REASONS if r != "goal_reached"), part.at_fault_share])
    return rows


def log_test_media(logger, run: dict, frames: int, kinds: list[str], result: EvalResult,
                   video: list[np.ndarray] | None) -> None:
    """Log the test at ``frames``: the table of the greedy ``result`` per scenario type (``kinds``: the
    type of each scenario of the test split) and the ``video`` of a test episode, if any
    (:func:`~sadrl.trainers.evaluation.test_figures` draws it). Nothing without a logger."""
    if logger is None:
        return
    rows = by_type(result, kinds)
    from sadrl.video import write_video

    fps = 10.0 / EVERY
    if run["backend"] == LoggerBackend.csv.name:
        folder = Path(logger.experiment.log_dir)
        if video:
            write_video(video, folder / "videos" / f"test_episode_{frames}.gif", fps=fps)
        table = folder / "test_by_type.csv"
        new = not table.exists()
        with table.open("a", newline="") as f:
            out = csv.writer(f)
            if new:
                out.writerow(["frames", *_COLUMNS])
            out.writerows([frames, *row] for row in rows)
        return
    import wandb

    payload = {"test/by_type": wandb.Table(columns=_COLUMNS, data=rows)}
    with tempfile.TemporaryDirectory() as tmp:
        if video:
            payload["test/episode"] = wandb.Video(str(write_video(video, Path(tmp) / "episode.gif", fps=fps)),
                                                  format="gif")
        logger.log_metrics(payload, step=frames)  # wandb copies the GIF into the run's media
