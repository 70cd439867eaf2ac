"""Frames of an episode, drawn in the ego's frame of reference (RGB arrays for videos).

The ego drives to the right, in the centre third of the picture; the window follows it. Both
axes share one scale (true aspect ratio). Lanes are grey with white bounds, the goal stretch
green, the other vehicles blue, the ego red; the text line names the running option, the
shield's mask and interventions, the speed and the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from tensordict import TensorDictBase

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig

__all__ = ["FrameStyle", "EgoPose", "FrameRenderer", "StateRenderer", "ego_pose", "world_to_pixels", "lane_bounds",
           "goal_outline", "arc_along"]

EGO_RGB = (214, 39, 40)
TRAFFIC_RGB = (31, 119, 180)
GOAL_RGB = (120, 200, 120)
ROAD_RGB = (190, 190, 190)
GRASS_RGB = (245, 245, 240)


@dataclass(frozen=True)
class FrameStyle:
    """Size of a frame: ``width x height`` pixels at ``px_per_m``; the ego sits ``behind`` metres from the left."""

    width: int = 960
    height: int = 288
    px_per_m: float = 8.0
    behind: float = 30.0
    text: bool = True

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, 3)


@dataclass(frozen=True)
class EgoPose:
    """The ego's centre [m], heading [rad], speed [m/s] and size [m], in world coordinates."""

    x: float
    y: float
    yaw: float
    v: float
    length: float = 4.508
    width: float = 1.61


def ego_pose(state: TensorDictBase, i: int, config: HighwayConfig) -> EgoPose:
    """The ego of sub-env ``i`` from the env's ``"state"`` entry, as a box centre (the state holds the rear axle)."""
    ego = state["ego"]
    x, y, v, yaw = (float(ego[k][i]) for k in ("x", "y", "v", "yaw"))
    vp = config.vehicle
    return EgoPose(x + vp.b * math.cos(yaw), y + vp.b * math.sin(yaw), yaw, v, vp.length, vp.width)


def world_to_pixels(x, y, ego: EgoPose, style: FrameStyle) -> tuple[np.ndarray, np.ndarray]:
    """Pixel column and row of world points in a frame centred on ``ego`` (ego heading to the right).

    The ego's centre maps to column ``behind * px_per_m`` and the middle row; "left of the ego"
    is up in the picture.
    """
    dx, dy = np.asarray(x, dtype=np.float64) - ego.x, np.asarray(y, dtype=np.float64) - ego.y
    c, s = np.cos(ego.yaw), np.sin(ego.yaw)
    along, left = c * dx + s * dy, -s * dx + c * dy
    col = style.behind * style.px_per_m + along * style.px_per_m
    row = 0.5 * style.height - left * style.px_per_m
    return col, row


def _box(x, y, yaw, length, width) -> np.ndarray:
    """``(4, 2)`` corners of a box centred at ``(x, y)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return np.stack((x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]), axis=-1)


def lane_bounds(centre: np.ndarray, width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right bounds of a lane from its ``(P, 2)`` centre line and ``(P,)`` widths."""
    d = np.gradient(centre, axis=0) if len(centre) > 1 else np.array([[1.0, 0.0]])
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
    normal = np.stack((-d[:, 1], d[:, 0]), axis=-1)
    return centre + 0.5 * width[:, None] * normal, centre - 0.5 * width[:, None] * normal


def arc_along(ref: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Arc length along the polyline ``ref`` of the projection of each of ``pts`` (nearest segment)."""
    a, b = ref[:-1], ref[1:]
    seg = b - a
    length = np.linalg.norm(seg, axis=-1)
    s0 = np.concatenate(([0.0], np.cumsum(length)[:-1]))
    rel = pts[:, None, :] - a[None]
    t = np.clip((rel * seg[None]).sum(-1) / np.maximum(length**2, 1e-12)[None], 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * seg[None], axis=-1)
    k = dist.argmin(axis=1)
    return s0[k] + t[np.arange(len(pts)), k] * length[k]


def goal_outline(ref: np.ndarray, centre: np.ndarray, width: np.ndarray, goal_s) -> np.ndarray | None:
    """The polygon of a lane's part of the goal stretch ``goal_s`` (arc length on the reference
    line ``ref``), resampled so that a goal shorter than a segment still shows; None if the lane misses it."""
    if len(ref) < 2 or len(centre) < 2 or not np.all(np.isfinite(goal_s)):
        return None
    s = np.maximum.accumulate(arc_along(ref, centre))  # along the driving direction
    lo, hi = max(float(goal_s[0]), s[0]), min(float(goal_s[1]), s[-1])
    if hi <= lo:
        return None
    q = np.linspace(lo, hi, 16)
    c = np.stack((np.interp(q, s, centre[:, 0]), np.interp(q, s, centre[:, 1])), -1)
    left, right = lane_bounds(c, np.interp(q, s, width))
    return np.concatenate((left, right[::-1]))


class FrameRenderer:
    """Draws frames of one scenario of a bank (the road is prepared once).

    Args:
        bank: the scenarios (any device; copied to numpy).
        scenario: the index of the scenario drawn.
        style: frame size and scale.
    """

    def __init__(self, bank: ScenarioBank, scenario: int, style: FrameStyle | None = None):
        self.style = style or FrameStyle()
        b = bank[int(scenario)]
        n = lambda t: t.detach().cpu().numpy()  # noqa: E731
        self.dt = float(n(b.dt))
        lanes = []
        ref = int(n(b.ref_lane))
        valid = n(b.lane_valid)
        xy, width = n(b.lane_xy).astype(np.float64), n(b.lane_width).astype(np.float64)
        ref_xy = xy[ref][valid[ref]]
        goal_s, goal_lanes = n(b.goal_s).astype(np.float64), n(b.goal_lanes)
        for lane in range(valid.shape[0]):
            if not valid[lane].any():
                continue
            c, w = xy[lane][valid[lane]], width[lane][valid[lane]]
            left, right = lane_bounds(c, w)
            goal = goal_outline(ref_xy, c, w, goal_s) if goal_lanes[lane] else None
            lanes.append((np.concatenate((left, right[::-1])), left, right, goal))
        self.lanes = lanes
        self.veh = {k: n(getattr(b, f"veh_{k}")) for k in ("x", "y", "yaw", "valid")}
        self.veh_size = n(b.veh_length), n(b.veh_width)

    def frame(self, t: int, ego: EgoPose, text: str = "",
              moved: dict[int, tuple[float, float, float]] | None = None) -> np.ndarray:
        """The ``(H, W, 3)`` uint8 picture at step ``t`` with the ego at ``ego``; the vehicles in
        ``moved`` (``{vehicle: (x, y, yaw)}``, reactive ones) are drawn there instead."""
        from PIL import Image, ImageDraw

        st = self.style
        img = Image.new("RGB", (st.width, st.height), GRASS_RGB)
        draw = ImageDraw.Draw(img)
        pix = lambda pts: list(zip(*world_to_pixels(pts[:, 0], pts[:, 1], ego, st)))  # noqa: E731
        for outline, _, _, _ in self.lanes:
            draw.polygon(pix(outline), fill=ROAD_RGB)
        for _, _, _, goal in self.lanes:
            if goal is not None:
                draw.polygon(pix(goal), fill=GOAL_RGB)
        for _, left, right, _ in self.lanes:
            for bound in (left, right):
                draw.line(pix(bound), fill=(255, 255, 255), width=max(1, int(st.px_per_m // 6)))
        T = self.veh["x"].shape[1]
        tt = min(max(int(t), 0), T - 1)
        length, width = self.veh_size
        moved = moved or {}
        for i in sorted(set(np.flatnonzero(self.veh["valid"][:, tt]).tolist()) | set(moved)):
            x, y, yaw = moved.get(i, (self.veh["x"][i, tt], self.veh["y"][i, tt], self.veh["yaw"][i, tt]))
            box = _box(x, y, yaw, length[i], width[i])
            draw.polygon(pix(box), fill=TRAFFIC_RGB, outline=(10, 40, 90))
        draw.polygon(pix(_box(ego.x, ego.y, ego.yaw, ego.length, ego.width)), fill=EGO_RGB, outline=(110, 10, 10))
        if st.text:
            line = f"t {tt * self.dt:5.1f} s   v {ego.v * 3.6:5.1f} km/h" + (f"   {text}" if text else "")
            draw.rectangle((0, 0, st.width, 16), fill=(255, 255, 255))
            draw.text((4, 2), line, fill=(0, 0, 0))
        return np.asarray(img, dtype=np.uint8)


class StateRenderer:
    """Frames of an env's current state: one :class:`FrameRenderer` per scenario, made on first use.

    Args:
        bank: the env's scenarios.
        config: the env's settings (the ego's size and rear-axle offset).
        style: frame size and scale.
    """

    def __init__(self, bank: ScenarioBank, config: HighwayConfig, style: FrameStyle | None = None):
        self.bank, self.config, self.style = bank, config, style or FrameStyle()
        self._renderers: dict[int, FrameRenderer] = {}

    def frame(self, state: TensorDictBase, i: int = 0, text: str = "",
              moved: dict[int, tuple[float, float, float]] | None = None) -> np.ndarray:
        """The ``(H, W, 3)`` uint8 picture of sub-env ``i`` of ``state`` (the env's ``"state"`` entry);
        ``moved`` as for :meth:`FrameRenderer.frame`."""
        k = int(state["scenario"][i])
        if k not in self._renderers:
            self._renderers[k] = FrameRenderer(self.bank, k, self.style)
        return self._renderers[k].frame(int(state["t"][i]), ego_pose(state, i, self.config), text, moved)
