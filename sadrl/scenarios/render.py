"""Pictures of scenarios: lanes, vehicles at the start, their trajectories, the ego and its goal (PNG)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import torch

from sadrl.envs.geometry import box_corners
from sadrl.scenarios.polylines import lane_bounds, project
from sadrl.scenarios.types import Scenario

__all__ = ["render_scenario"]


def _box(x, y, yaw, length, width) -> np.ndarray:
    """``(4, 2)`` corners of a vehicle's box, from :func:`~sadrl.envs.geometry.box_corners`."""
    t = lambda v: torch.as_tensor(float(v), dtype=torch.float64)  # noqa: E731
    return box_corners(t(x), t(y), t(yaw), t(length), t(width)).numpy()


def render_scenario(sc: Scenario, path: str | os.PathLike, title: str | None = None, ego_length: float = 4.508,
                    ego_width: float = 1.61) -> Path:
    """Draw a scenario and save it as a PNG (written through a temporary file and a rename).

    Lanes are grey with their bounds; other vehicles are blue boxes at step 0 with their paths
    (a dot per second); the ego is red, with an arrow of one second at its speed; the goal
    stretch is green.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from sadrl.io import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(14, 3.2), dpi=110)
    ref = np.asarray(sc.lanes[sc.ref_lane], dtype=np.float64)
    for k, lane in enumerate(sc.lanes):
        c = np.asarray(lane, dtype=np.float64)
        w = np.broadcast_to(np.asarray(sc.widths[k], dtype=np.float64), (len(c),))
        left, right = lane_bounds(c, w)
        ax.add_patch(Polygon(np.concatenate([left, right[::-1]]), closed=True, fc="0.9", ec="0.5", lw=0.6))
        ax.plot(c[:, 0], c[:, 1], ls=(0, (4, 6)), c="0.7", lw=0.6)
        if sc.goal_s is not None and (sc.goal_lanes is None or k in sc.goal_lanes):
            s, _ = project(ref, c)
            keep = (s >= sc.goal_s[0]) & (s <= sc.goal_s[1])
            if keep.sum() >= 2:
                gl, gr = lane_bounds(c[keep], w[keep])
                ax.add_patch(Polygon(np.concatenate([gl, gr[::-1]]), closed=True, fc="tab:green", alpha=0.35, lw=0))
    steps_per_s = max(1, int(round(1.0 / sc.dt)))
    for tr in sc.tracks:
        x, y = tr.x.numpy(), tr.y.numpy()
        ax.plot(x, y, c="tab:blue", lw=0.8, alpha=0.5)
        ax.plot(x[::steps_per_s], y[::steps_per_s], ".", c="tab:blue", ms=2, alpha=0.6)
        if tr.start == 0:
            ax.add_patch(Polygon(_box(x[0], y[0], float(tr.yaw[0]), tr.length, tr.width), fc="tab:blue", ec="navy"))
    x, y, yaw, v = sc.ego
    ax.add_patch(Polygon(_box(x, y, yaw, ego_length, ego_width), fc="tab:red", ec="darkred", zorder=5))
    ax.arrow(x, y, v * np.cos(yaw), v * np.sin(yaw), width=0.3, color="tab:red", zorder=6, length_includes_head=True)
    # The road is long and narrow: show the stretch from behind the ego to past the goal, with
    # the lateral axis stretched (labelled so).
    pts = np.concatenate([np.asarray(lane, dtype=np.float64) for lane in sc.lanes])
    xs = [x - 40.0, x + 40.0]
    if sc.goal_s is not None and np.isfinite(sc.goal_s[1]):
        s_all, _ = project(ref, ref)
        xs += [float(np.interp(sc.goal_s[1], s_all, ref[:, 0])) + 40.0, float(np.interp(sc.goal_s[0], s_all, ref[:, 0]))]
    ax.set_xlim(max(min(xs), pts[:, 0].min() - 5), min(max(xs), pts[:, 0].max() + 5))
    half = 0.5 * max(float(np.max(np.asarray(w, dtype=np.float64))) for w in sc.widths)
    ax.set_ylim(pts[:, 1].min() - half - 1.0, pts[:, 1].max() + half + 1.0)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m] (stretched)")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
