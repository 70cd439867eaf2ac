"""What the gymnasium views share: bounded observation spaces, the action space, the default bank, rendering."""

from __future__ import annotations

import functools
import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sadrl.envs import observation as ob
from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv

__all__ = ["OBS_KEYS", "RENDER_FPS", "RENDER_MODES", "observation_space", "action_space", "default_bank",
           "check_render_mode", "show"]

#: The paper's observation entries (``HighwayEnv.observation_entries`` adds ``"neighbor_motion"`` where
#: the env's config asks for it; the views return the env's).
OBS_KEYS = ("ego", "neighbors", "goal")
RENDER_MODES = ["rgb_array", "human"]
RENDER_FPS = 10  # one frame per simulator step of 0.1 s


def _bounds(config: HighwayConfig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Known ranges of the scaled features (±inf where a feature is unbounded), float32, per key."""
    vp, inf = config.vehicle, np.inf
    v_lo = vp.v_min if config.allow_reverse else 0.0
    # The realised acceleration is a float32 speed difference over dt: a_max up to its rounding.
    a_hi = vp.a_max + 1e-3
    ego = {  # see EgoReading
        "speed": (v_lo / ob.SPEED_SCALE, vp.v_max / ob.SPEED_SCALE),
        "acceleration": (-a_hi / ob.ACCEL_SCALE, a_hi / ob.ACCEL_SCALE),
        "steering_angle": (vp.steer_min, vp.steer_max),
        "lane_index": (0.0, 1.0), "lane_left_exists": (0.0, 1.0), "lane_right_exists": (0.0, 1.0),
        "lateral_offset": (-inf, inf), "heading_error": (-np.pi, np.pi),
        "left_edge_distance": (-inf, inf), "right_edge_distance": (-inf, inf),  # negative off the road
        "lane_width": (0.0, inf), "lane_curvature": (-inf, inf),
    }
    nb = {"gap": (-inf, 1.0), "relative_speed": (-inf, inf), "lateral_offset": (-inf, inf), "present": (0.0, 1.0)}
    goal = {"distance": (0.0, inf), "time_left": (-inf, inf)}  # time_left < 0 once the goal's interval is over

    def arrays(table, names, rows=None):
        lo, hi = (np.array([table[n][j] for n in names], np.float64) for j in (0, 1))
        if rows:
            lo, hi = np.tile(lo, (rows, 1)), np.tile(hi, (rows, 1))
        # One float32 step outwards: the features are computed in float32.
        return (np.nextafter(lo.astype(np.float32), np.float32(-inf)),
                np.nextafter(hi.astype(np.float32), np.float32(inf)))

    out = {"ego": arrays(ego, ob.EGO_FEATURES), "neighbors": arrays(nb, ob.NEIGHBOR_FEATURES, len(ob.NEIGHBOR_SLOTS)),
           "goal": arrays(goal, ob.GOAL_FEATURES)}
    if config.neighbor_motion:
        motion = {"acceleration": (-inf, inf), "lateral_speed": (-inf, inf)}
        out["neighbor_motion"] = arrays(motion, ob.NEIGHBOR_MOTION_FEATURES, len(ob.NEIGHBOR_SLOTS))
    return out


def observation_space(env: HighwayEnv) -> spaces.Dict:
    """The Dict observation space of one sub-env of ``env``; finite bounds where a feature has a known range."""
    return spaces.Dict({k: spaces.Box(lo, hi, dtype=np.float32) for k, (lo, hi) in _bounds(env.config).items()})


def action_space(env: HighwayEnv, normalized: bool) -> spaces.Box:
    """``[-1, 1]^2`` (normalized) or the control bounds ``[steering velocity, acceleration]``."""
    if normalized:
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    box = env.action_spec.space
    return spaces.Box(box.low[0].cpu().numpy(), box.high[0].cpu().numpy(), dtype=np.float32)


@functools.lru_cache(maxsize=1)
def _default_set_train() -> ScenarioBank:
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    return load_set(ensure_default_set(), "train")


def default_bank(bank: ScenarioBank | None) -> ScenarioBank:
    """``bank``, or the train split of the embedded default set (built on first use, then cached)."""
    return bank if bank is not None else _default_set_train()


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if this machine can show it; ``"human"`` needs a display."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
    if render_mode == "human" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise gym.error.Error("render_mode='human' needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                              "use render_mode='rgb_array'")
    return render_mode


def show(frame: np.ndarray, view: dict) -> None:
    """Draw ``frame`` in a matplotlib window kept in ``view`` (``render_mode="human"``)."""
    import matplotlib.pyplot as plt

    if "image" not in view:
        plt.ion()
        view["figure"], ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
        ax.set_axis_off()
        view["image"] = ax.imshow(frame)
    view["image"].set_data(frame)
    view["figure"].canvas.draw_idle()
    plt.pause(1.0 / RENDER_FPS)

