"""The twelve maneuver options: a lateral and a longitudinal part, each with a name.

Option ``k`` combines lateral part ``k // 4`` (:data:`LATERAL`) with longitudinal part
``k % 4`` (:data:`LONGITUDINAL`); :data:`OPTIONS` holds their names, e.g. ``OPTIONS[1] ==
"keep_lane/maintain"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = [
    "LATERAL", "LONGITUDINAL", "OPTIONS", "NUM_OPTIONS", "KEEP_LANE", "CHANGE_LEFT", "CHANGE_RIGHT",
    "ACCELERATE", "MAINTAIN", "BRAKE", "HARD_BRAKE", "option_index", "split_option", "OptionConfig",
]

#: Lateral parts, in index order.
LATERAL = ("keep_lane", "change_left", "change_right")
#: Longitudinal parts, in index order.
LONGITUDINAL = ("accelerate", "maintain", "brake", "hard_brake")
KEEP_LANE, CHANGE_LEFT, CHANGE_RIGHT = range(3)
ACCELERATE, MAINTAIN, BRAKE, HARD_BRAKE = range(4)
#: Names of the twelve options, ``"<lateral>/<longitudinal>"``, in index order.
OPTIONS = tuple(f"{lat}/{lon}" for lat in LATERAL for lon in LONGITUDINAL)
NUM_OPTIONS = len(OPTIONS)


def option_index(lateral: int | str, longitudinal: int | str) -> int:
    """Index of the option with the given parts (indices or names)."""
    lat = LATERAL.index(lateral) if isinstance(lateral, str) else int(lateral)
    lon = LONGITUDINAL.index(longitudinal) if isinstance(longitudinal, str) else int(longitudinal)
    return lat * len(LONGITUDINAL) + lon


def split_option(option: Tensor) -> tuple[Tensor, Tensor]:
    """``(lateral, longitudinal)`` parts of long option indices (any shape)."""
    return torch.div(option, len(LONGITUDINAL), rounding_mode="floor"), option % len(LONGITUDINAL)


@dataclass(frozen=True)
class OptionConfig:
    """What the options mean, and how the pilot executes them.

    Attributes:
        accelerations: target acceleration of each longitudinal part, in
            :data:`LONGITUDINAL` order [m/s^2]: accelerate, maintain, brake, hard brake.
        lane_change_duration: time a lane change takes from start to the target lane's
            centre [s].
        lateral_frequency: natural frequency of the lane-keeping error dynamics [rad/s].
        lateral_damping: their damping ratio.
        steering_time_constant: time constant of the steering-angle servo [s] (at least one
            time step is used).
        lane_change_speed: below this speed a lane change's profile runs over the distance
            it covers in ``lane_change_duration`` at this speed, not in that time [m/s].
        stop_speed: below this speed the profile slows down further, with the cube of the
            speed, so that it stops when the car stops and the heading it asks for falls to 0
            with the square of the speed [m/s] (see :func:`~sadrl.modules.pilot.lane_change_rate`).
        lateral_speed: below this speed the lateral controller's gains are fixed per metre
            travelled instead of per second (so the steering it asks for stays bounded as the
            car stops) [m/s].
        decision_period: how long an option other than a lane change runs before the
            high-level policy decides again [s]; a lane change runs until it ends. One
            simulator step or less decides at every step
            (:mod:`sadrl.modules.decisions`).
        decide_when_lane_opens: also decide when a lane change the shield did not allow at the
            previous step becomes allowed (while the ego keeps its lane).
    """

    accelerations: tuple[float, float, float, float] = (1.5, 0.0, -3.5, -8.0)
    lane_change_duration: float = 4.0
    lateral_frequency: float = 1.5
    lateral_damping: float = 0.9
    steering_time_constant: float = 0.1
    lane_change_speed: float = 15.0
    stop_speed: float = 8.0
    lateral_speed: float = 5.0
    decision_period: float = 1.0
    decide_when_lane_opens: bool = False

    def __post_init__(self):
        if len(self.accelerations) != len(LONGITUDINAL):
            raise ValueError(f"OptionConfig.accelerations must hold {len(LONGITUDINAL)} values, got {self.accelerations}")
        for name in ("lane_change_duration", "lateral_frequency", "lateral_damping", "steering_time_constant",
                     "lane_change_speed", "stop_speed", "lateral_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"OptionConfig.{name} must be positive, got {getattr(self, name)}")
        if self.stop_speed > self.lane_change_speed:
            raise ValueError(f"OptionConfig.stop_speed must not exceed lane_change_speed ({self.lane_change_speed}), "
                             f"got {self.stop_speed}")
        if not 0 <= self.decision_period < float("inf"):
            raise ValueError(f"OptionConfig.decision_period must be >= 0 [s] and finite, got {self.decision_period}")
