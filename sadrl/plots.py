"""Training curves as PNG: the moving-average share of every termination reason, per seed and over seeds.

Reads runs logged with ``logger.backend=csv`` (TorchRL's ``CSVLogger``: one ``step,value`` file
per scalar under ``RUN/scalars/``). Runs are grouped by the name before ``__seed`` (the trainers
name runs ``<algo>__seed<k>__<time>``); each group is drawn as its mean with the band between the
lowest and highest seed, and each seed as a thin line.

A resumed run appends to its folder; the rows it logs again after its checkpoint replace those
the interrupted run wrote past it. Folders of the same ``<name>__seed<k>`` (a run resumed into a
new folder) are one seed, drawn as one curve.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from sadrl.envs.metrics import REASONS

__all__ = ["read_scalar", "seed_curve", "mean_and_spread", "group_runs", "plot_termination_shares"]


def read_scalar(run: str | os.PathLike, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of one scalar of a CSV run (e.g. ``train/share_goal_reached``)."""
    path = Path(run) / "scalars" / f"{name}.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{run}: no scalar {name!r} (expected {path})")
    rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
    try:
        data = np.array([(float(a), float(b)) for a, b in rows], dtype=np.float64).reshape(-1, 2)
    except ValueError as e:
        raise ValueError(f"{path}: expected 'step,value' lines ({e})") from None
    data = _latest_rows(data)
    return data[:, 0], data[:, 1]


def _latest_rows(data: np.ndarray) -> np.ndarray:
    """Rows whose step is not after the one before start again (a resumed run): they replace
    the earlier rows from that step on."""
    keep: list[np.ndarray] = []
    for row in data:
        while keep and keep[-1][0] >= row[0]:
            keep.pop()
        keep.append(row)
    return np.array(keep, dtype=np.float64).reshape(-1, 2)


def seed_curve(folders: list[str | os.PathLike], name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of one scalar over the folders of one seed, in step order; folders
    without the scalar are left out unless none has it."""
    parts = [read_scalar(f, name) for f in folders if (Path(f) / "scalars" / f"{name}.csv").is_file()]
    if not parts:
        read_scalar(folders[0], name)  # the error naming the missing file
    parts.sort(key=lambda part: part[0][0] if len(part[0]) else np.inf)
    data = _latest_rows(np.concatenate([np.stack(part, axis=1) for part in parts]))
    return data[:, 0], data[:, 1]


def mean_and_spread(curves: list[tuple[np.ndarray, np.ndarray]], points: int = 200):
    """Curves on one grid (linear interpolation over the steps all of them cover).

    Returns:
        ``(grid, mean, low, high)``: the mean over curves and the lowest and highest curve.
    """
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    grid = np.linspace(lo, hi, points) if hi > lo else np.array([lo])
    values = np.stack([np.interp(grid, steps, vals) for steps, vals in curves])
    return grid, values.mean(0), values.min(0), values.max(0)


def group_runs(runs: list[str | os.PathLike]) -> dict[str, list[Path]]:
    """Runs by the part of their folder name before ``__seed`` (the whole name if there is none)."""
    groups: dict[str, list[Path]] = {}
    for run in runs:
        run = Path(run)
        groups.setdefault(run.name.split("__seed")[0], []).append(run)
    return groups


def _seeds(members: list[Path]) -> list[list[Path]]:
    """A group's folders by seed: the name up to the part after ``__seed`` (the whole name if none)."""
    seeds: dict[str, list[Path]] = {}
    for run in members:
        head, sep, tail = run.name.partition("__seed")
        seeds.setdefault(head + sep + tail.split("__")[0] if sep else run.name, []).append(run)
    return list(seeds.values())


def _frames_label(x: float, _pos=None) -> str:
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}"


def plot_termination_shares(runs: list[str | os.PathLike], out: str | os.PathLike, title: str | None = None) -> Path:
    """One panel per termination reason: share over the last training episodes against frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401 (matplotlib.ticker below)

    from sadrl.io import atomic_write_bytes

    groups = group_runs(runs)
    fig, axes = plt.subplots(1, len(REASONS), figsize=(4 * len(REASONS), 3.4), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for reason, ax in zip(REASONS, axes):
        for g, (label, members) in enumerate(sorted(groups.items())):
            color = colors[g % len(colors)]
            curves = [seed_curve(seed, f"train/share_{reason}") for seed in _seeds(members)]
            for steps, values in curves:
                ax.plot(steps, 100 * values, color=color, lw=0.6, alpha=0.35)
            grid, mean, low, high = mean_and_spread(curves)
            ax.fill_between(grid, 100 * low, 100 * high, color=color, alpha=0.15)
            ax.plot(grid, 100 * mean, color=color, lw=2, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
        ax.set_title(reason.replace("_", " "))
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_frames_label))
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("share of training episodes [%]")
    axes[-1].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())
