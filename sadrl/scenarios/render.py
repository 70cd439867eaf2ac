"""Pictures of scenarios (PNG): lanes, the other vehicles at a time, their paths, the ego and its goal.

Drawn in the ego's frame of reference: the ego's start at the origin heading to the right, both
axes in metres at one scale, the window from behind the ego to past its goal (or a stretch
ahead where the goal sets no position).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from sadrl.scenarios.types import Scenario
from sadrl.envs.render import EGO_RGB, GOAL_RGB, TRAFFIC_RGB, arc_along, goal_outline, lane_bounds

__all__ = ["render_scenario"]

BEHIND, AHEAD, LONGEST = 30.0, 150.0, 260.0  # [m] window: behind the ego, ahead without a goal, at most


def _rgb(c) -> tuple[float, float, float]:
    return tuple(v / 255.0 for v in c)


def _to_ego(pts: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    """World points ``(..., 2)`` in the frame of the ego's start (x ahead, y to its left)."""
    c, s = np.cos(yaw), np.sin(yaw)
    d = pts - origin
    return np.stack((c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]), axis=-1)


def _box(x, y, yaw, length, width) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = 0.5 * np.array([[length, width], [-length, width], [-length, -width], [length, -width]])
    return np.stack((x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]), axis=-1)


def render_scenario(sc: Scenario, path: str | os.PathLike, title: str | None = None, at: float = 0.0,
                    ego_length: float = 4.508, ego_width: float = 1.61) -> Path:
    """Draw a scenario at time ``at`` [s] and save it as a PNG (written atomically).

    Lanes are grey with their bounds; the goal stretch green; other vehicles blue boxes where they
    are at ``at``, with their paths (a dot per second); the ego red at its start, with an arrow of one
    second at its speed (a scenario records no ego trajectory: ``sadrl watch`` plays one).

    Raises:
        ValueError: ``at`` outside ``[0, horizon * dt]``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from sadrl.io import atomic_write_bytes

    end = sc.horizon * sc.dt
    if not 0.0 <= at <= end + 1e-9:
        raise ValueError(f"--at {at:g}: the scenario lasts {end:g} s")
    step = int(round(at / sc.dt))
    x0, y0, yaw0, v0 = (float(v) for v in sc.ego)
    origin = np.array([x0, y0])
    frame = lambda pts: _to_ego(np.asarray(pts, dtype=np.float64), origin, yaw0)  # noqa: E731
    ref = np.asarray(sc.lanes[sc.ref_lane], dtype=np.float64)
    ego_s = float(arc_along(ref, origin[None])[0])
    goal = sc.goal_s if sc.goal_s is not None and np.all(np.isfinite(sc.goal_s)) else None
    reach = (goal[1] - ego_s + 30.0) if goal is not None else AHEAD
    x_lo, x_hi = -BEHIND, float(np.clip(reach, AHEAD / 2, LONGEST))
    fig_w = 14.0
    ys = []
    shapes = []
    for k, lane in enumerate(sc.lanes):
        c = np.asarray(lane, dtype=np.float64)
        w = np.broadcast_to(np.asarray(sc.widths[k], dtype=np.float64), (len(c),))
        left, right = lane_bounds(c, w)
        outline = frame(np.concatenate([left, right[::-1]]))
        inside = (outline[:, 0] >= x_lo) & (outline[:, 0] <= x_hi)
        if inside.any():
            ys.append(outline[inside, 1])
        g = None
        if goal is not None and (sc.goal_lanes is None or k in sc.goal_lanes):
            outline_goal = goal_outline(ref, c, w, goal)
            g = None if outline_goal is None else frame(outline_goal)
        shapes.append((outline, frame(c), g))
    y_lo, y_hi = (min(y.min() for y in ys) - 2.0, max(y.max() for y in ys) + 2.0) if ys else (-10.0, 10.0)
    fig_h = float(np.clip((fig_w - 1.3) * (y_hi - y_lo) / (x_hi - x_lo), 0.8, 8.0)) + 1.0
    fig, ax = plt.subplots(figsize=(fig_w, fig_h), dpi=110)
    for outline, centre, g in shapes:
        ax.add_patch(Polygon(outline, closed=True, fc="0.85", ec="0.45", lw=0.6))
        ax.plot(centre[:, 0], centre[:, 1], ls=(0, (4, 6)), c="0.65", lw=0.6)
        if g is not None:
            ax.add_patch(Polygon(g, closed=True, fc=_rgb(GOAL_RGB), alpha=0.8, lw=0))
    per_s = max(1, int(round(1.0 / sc.dt)))
    for tr in sc.tracks:
        xy = frame(np.stack((tr.x.numpy(), tr.y.numpy()), -1))
        ax.plot(xy[:, 0], xy[:, 1], c=_rgb(TRAFFIC_RGB), lw=0.7, alpha=0.45)
        ax.plot(xy[::per_s, 0], xy[::per_s, 1], ".", c=_rgb(TRAFFIC_RGB), ms=2, alpha=0.5)
        k = step - tr.start
        if 0 <= k < len(tr.x):
            box = _box(float(tr.x[k]), float(tr.y[k]), float(tr.yaw[k]), tr.length, tr.width)
            ax.add_patch(Polygon(frame(box), fc=_rgb(TRAFFIC_RGB), ec="navy", lw=0.6, zorder=4))
    ax.add_patch(Polygon(_box(0.0, 0.0, 0.0, ego_length, ego_width), fc=_rgb(EGO_RGB), ec="darkred", zorder=5))
    ax.arrow(0.0, 0.0, v0, 0.0, width=0.25, color=_rgb(EGO_RGB), zorder=6, length_includes_head=True)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("ahead of the ego's start [m]")
    ax.set_ylabel("left [m]")
    label = f"t = {at:g} s of {end:g} s" + (f", goal {goal[0] - ego_s:.0f}-{goal[1] - ego_s:.0f} m ahead"
                                              if goal is not None else ", no goal position")
    if goal is not None and goal[0] - ego_s > x_hi:
        label += " (beyond the window)"
    ax.set_title(f"{title} ({label})" if title else label, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
