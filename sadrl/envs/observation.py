"""The observation: named features of the ego, its six neighbours and the goal.

Every feature is float32 and scaled to roughly unit range by the constants below.
"""

from __future__ import annotations

import torch
from torch import Tensor

from sadrl.envs.traffic import COL

__all__ = [
    "EGO_FEATURES", "NEIGHBOR_SLOTS", "NEIGHBOR_FEATURES", "GOAL_FEATURES",
    "SPEED_SCALE", "ACCEL_SCALE", "LATERAL_SCALE", "EDGE_SCALE", "GOAL_DISTANCE_SCALE", "TIME_SCALE",
    "CURVATURE_SCALE",
    "neighbor_features",
]

SPEED_SCALE = 40.0  # [m/s]
ACCEL_SCALE = 10.0  # [m/s^2]
LATERAL_SCALE = 3.5  # [m], about one lane width
EDGE_SCALE = 10.0  # [m]
GOAL_DISTANCE_SCALE = 500.0  # [m]
TIME_SCALE = 10.0  # [s]
CURVATURE_SCALE = 0.01  # [1/m], a curve of radius 100 m

#: ``observation/ego`` columns.
EGO_FEATURES = (
    "speed",  # v / SPEED_SCALE
    "acceleration",  # realised acceleration of the last step / ACCEL_SCALE
    "steering_angle",  # delta [rad]
    "lane_index",  # lane / (L - 1), 0 = leftmost
    "lane_left_exists",  # 1 if a lane exists to the left at the ego's position
    "lane_right_exists",  # 1 if a lane exists to the right
    "lateral_offset",  # offset from the lane centre, positive left / LATERAL_SCALE
    "heading_error",  # heading minus lane heading [rad]
    "left_edge_distance",  # lateral distance to the road's left edge / EDGE_SCALE
    "right_edge_distance",  # lateral distance to the road's right edge / EDGE_SCALE
    "lane_width",  # width of the ego's lane at its position / LATERAL_SCALE
    "lane_curvature",  # curvature of the ego's lane, positive to the left / CURVATURE_SCALE
)

#: ``observation/neighbors`` rows: lead and follower in the left, own and right lane.
NEIGHBOR_SLOTS = ("left_lead", "left_follower", "lead", "follower", "right_lead", "right_follower")
#: ``observation/neighbors`` columns.
NEIGHBOR_FEATURES = (
    "gap",  # bumper-to-bumper distance along the road / sensor range (1 when absent)
    "relative_speed",  # (v_other - v_ego) / SPEED_SCALE (0 when absent)
    "lateral_offset",  # lateral position relative to the ego / LATERAL_SCALE (0 when absent)
    "present",  # 1 if a vehicle occupies the slot within sensor range
)

#: ``observation/goal`` columns.
GOAL_FEATURES = (
    "distance",  # distance along the road to the goal's start / GOAL_DISTANCE_SCALE (0 when reached)
    "time_left",  # seconds left in the goal's time interval and the horizon / TIME_SCALE
)

def neighbor_features(
    rows: Tensor, present: Tensor, ego_s: Tensor, ego_d: Tensor, ego_v: Tensor, ego_length: float,
    sensor_range: float,
) -> Tensor:
    """Features of the six surrounding vehicles (see :data:`NEIGHBOR_SLOTS`).

    Args:
        rows: ``(B, 6, F)`` the slot vehicles' rows of :data:`sadrl.envs.traffic.FIELDS`.
        present: ``(B, 6)`` bool, a vehicle occupies the slot.
        ego_s, ego_d: ``(B,)`` ego arc length and lateral offset along the reference line [m].
        ego_v: ``(B,)`` ego speed [m/s].
        ego_length: [m].
        sensor_range: vehicles farther along the road are not seen [m].

    Returns:
        ``(B, 6, 4)`` float (see :data:`NEIGHBOR_FEATURES`).
    """
    dist = (rows[..., COL["s"]] - ego_s[:, None]).abs()
    present = present & (dist <= sensor_range)
    gap = (dist - 0.5 * (ego_length + rows[..., COL["length"]])) / sensor_range
    rel_v = (rows[..., COL["v"]] - ego_v[:, None]) / SPEED_SCALE
    lat = (rows[..., COL["d"]] - ego_d[:, None]) / LATERAL_SCALE
    zero = torch.zeros_like(gap)
    return torch.stack(
        (torch.where(present, gap, 1.0), torch.where(present, rel_v, zero), torch.where(present, lat, zero),
         present.to(gap.dtype)),
        dim=-1,
    )
