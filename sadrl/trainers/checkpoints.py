"""Checkpoints: written atomically, read with ``weights_only=True``, and what a resumed run continues from.

A checkpoint holds the algorithm's name, the frames trained, the learner's state (networks,
optimiser), torch's RNG, the episode statistics, the logged run, the env's random streams, the
collector's running episodes and the config; a run resumed from it continues exactly as the
uninterrupted run would have.
"""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import torch
from tensordict import TensorDict

from sadrl.io import atomic_write_bytes

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "resumed", "training_state", "restore_training"]

_FORMAT = "sadrl-checkpoint-1"


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not a sadrl checkpoint."""


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Write ``state`` (tensors, numbers, strings, nested dicts) atomically."""
    buf = io.BytesIO()
    torch.save({"format": _FORMAT, "time": time.time(), **state}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint with ``weights_only=True``; a clear error when it is missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # a truncated or foreign file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict) or state.get("format") != _FORMAT:
        raise CheckpointError(f"{path}: not a sadrl checkpoint")
    return state


def resumed(path: str | None, algo: str) -> dict | None:
    """The checkpoint a run resumes from (None: a fresh run); refused when another algorithm wrote it."""
    if not path:
        return None
    state = load_checkpoint(path)
    if state.get("algo", algo) != algo:
        raise ValueError(f"resume: {path}: a {state['algo']} checkpoint, not {algo}")
    return state


def _base(env):
    return getattr(env, "base_env", env)


def training_state(algo: str, frames: int, learner: dict, stats, run: dict, env, collector, config: str) -> dict:
    """What a checkpoint of a training run holds.

    Args:
        learner: the algorithm's state dicts (networks, optimiser).
        stats: the :class:`~sadrl.trainers.run_logging.EpisodeStats`.
        run: the logged run (:func:`~sadrl.trainers.run_logging.open_run`).
        env, collector: the training env (its random streams) and the collector (its running
            episodes: env, pilot and decision state; its own trajectory ids restart).
        config: the config as YAML.
    """
    return {"algo": algo, "frames": frames, **learner, "rng": torch.get_rng_state(), "stats": stats.state_dict(),
            "run": run, "env": _base(env).stream_state(), "carrier": collector._carrier.exclude("collector").to_dict(),
            "config": config}


def restore_training(state: dict, stats, env, collector) -> None:
    """The episode statistics, the env's streams and the collector's running episodes where ``state`` left them."""
    if "stats" in state:
        stats.load_state_dict(state["stats"])
    if "env" in state:
        _base(env).load_stream_state(state["env"])
    if "carrier" in state:
        carrier = collector._carrier
        carrier.update(TensorDict(state["carrier"], batch_size=carrier.batch_size, device=carrier.device))
