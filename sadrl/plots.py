"""Training curves as PNG: the moving-average share of every termination reason, the test G and the
losses, per seed and over seeds.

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

__all__ = ["read_scalar", "seed_curve", "mean_and_spread", "group_runs", "plot_termination_shares", "EXTRA_PANELS",
           "extra_panels"]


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


#: The second row of ``sadrl plot``: test evaluations and losses, where the runs logged them.
EXTRA_PANELS = (
    ("test/share/goal_reached", "G on the test set [%]", 100.0),
    ("test/share/collision", "test collisions [%]", 100.0),
    ("train/loss_objective", "policy loss", 1.0),
    ("train/loss_critic", "critic loss", 1.0),
    ("train/loss", "TD loss", 1.0),
    ("train/policy_entropy", "policy entropy [nats]", 1.0),
)


def _has(members: list[Path], name: str) -> bool:
    return any((Path(m) / "scalars" / f"{name}.csv").is_file() for m in members)


def _draw(ax, groups: dict[str, list[Path]], name: str, scale: float, colors: list[str], required: bool) -> None:
    """Each group's mean with its spread over seeds and each seed thin, for one scalar (``required``:
    every seed must have it, else the error names the file)."""
    import matplotlib.ticker

    for g, (label, members) in enumerate(sorted(groups.items())):
        seeds = [seed for seed in _seeds(members) if required or _has(seed, name)]
        if not seeds:
            continue
        color = colors[g % len(colors)]
        curves = [seed_curve(seed, name) for seed in seeds]
        for steps, values in curves:
            ax.plot(steps, scale * values, color=color, lw=0.6, alpha=0.35, marker="." if len(steps) < 20 else None)
        grid, mean, low, high = mean_and_spread(curves)
        ax.fill_between(grid, scale * low, scale * high, color=color, alpha=0.15)
        ax.plot(grid, scale * mean, color=color, lw=2, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
    ax.set_xlabel("frames")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_frames_label))
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
    ax.grid(alpha=0.3)


def extra_panels(runs: list[str | os.PathLike]) -> list[tuple[str, str, float]]:
    """The panels of :data:`EXTRA_PANELS` whose scalar at least one of ``runs`` logged."""
    return [panel for panel in EXTRA_PANELS if _has([Path(r) for r in runs], panel[0])]


def plot_termination_shares(runs: list[str | os.PathLike], out: str | os.PathLike, title: str | None = None) -> Path:
    """Training curves as a PNG.

    The first row has one panel per termination reason (the share over the last training
    episodes against frames); a second row shows those of :data:`EXTRA_PANELS` that the runs
    logged: the test G and collisions at each evaluation, the losses and the policy's entropy.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sadrl.io import atomic_write_bytes

    groups = group_runs(runs)
    extra = extra_panels(runs)
    cols = max(len(REASONS), len(extra))
    rows = 2 if extra else 1
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.4 * rows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for reason, ax in zip(REASONS, axes[0]):
        _draw(ax, groups, f"train/share_{reason}", 100.0, colors, required=True)
        ax.set_title(reason.replace("_", " "))
        ax.set_ylim(-3, 103)
    axes[0][0].set_ylabel("share of training episodes [%]")
    axes[0][len(REASONS) - 1].legend(fontsize=8, loc="best")
    for (name, label, scale), ax in zip(extra, axes[1] if extra else []):
        _draw(ax, groups, name, scale, colors, required=False)
        ax.set_title(label)
    for row in axes:
        for ax in row:
            if not ax.has_data():
                ax.set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())
