"""The observation: named features of the ego, its six neighbours and the goal.

Every feature is float32 and scaled to roughly unit range by the constants below. The
observation's named readings in physical units (:class:`EgoReading`, :class:`NeighborReading`)
come from :func:`decode_ego` and :func:`decode_neighbors`, which the pilot, the shield and the
rule-based driver use; the environment writes the ego's through :func:`encode_ego`.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from sadrl.envs.state import TrafficState

__all__ = [
    "EGO_FEATURES", "NEIGHBOR_SLOTS", "NEIGHBOR_FEATURES", "GOAL_FEATURES", "EGO_INDEX", "SLOT_INDEX",
    "NEIGHBOR_INDEX", "SPEED_SCALE", "ACCEL_SCALE", "LATERAL_SCALE", "EDGE_SCALE", "GOAL_DISTANCE_SCALE",
    "TIME_SCALE", "CURVATURE_SCALE", "LATERAL_SPEED_SCALE", "EgoReading", "NeighborReading", "encode_ego",
    "decode_ego", "decode_neighbors", "neighbor_features", "NEIGHBOR_MOTION_FEATURES", "neighbor_motion_features",
]

SPEED_SCALE = 40.0  # [m/s]
ACCEL_SCALE = 10.0  # [m/s^2]
LATERAL_SCALE = 3.5  # [m], about one lane width
EDGE_SCALE = 10.0  # [m]
GOAL_DISTANCE_SCALE = 500.0  # [m]
TIME_SCALE = 10.0  # [s]
CURVATURE_SCALE = 0.01  # [1/m], a curve of radius 100 m
LATERAL_SPEED_SCALE = 1.0  # [m/s], about a lane change's


class EgoReading(NamedTuple):
    """``("observation", "ego")`` in physical units, each field ``(...)``; its columns in this order.

    The observation holds each field scaled as written after it; :func:`encode_ego` and
    :func:`decode_ego` convert.

    Attributes:
        speed: ego speed [m/s]; ``/ SPEED_SCALE``.
        acceleration: realised acceleration of the last step [m/s^2]; ``/ ACCEL_SCALE``.
        steering_angle: ``delta`` [rad]; as is.
        lane_index: long, the lane the ego's centre is closest to (0 = leftmost); ``/ (L - 1)``.
        lane_left_exists: bool, a lane exists to the left at the ego's position; 1.0 / 0.0.
        lane_right_exists: bool, a lane exists to the right; 1.0 / 0.0.
        lateral_offset: offset from the lane centre, positive left [m]; ``/ LATERAL_SCALE``.
        heading_error: heading minus lane heading [rad]; as is.
        left_edge_distance: lateral distance to the road's left edge [m]; ``/ EDGE_SCALE``.
        right_edge_distance: lateral distance to the road's right edge [m]; ``/ EDGE_SCALE``.
        lane_width: width of the ego's lane at its position [m]; ``/ LATERAL_SCALE``.
        lane_curvature: curvature of the ego's lane, positive to the left [1/m]; ``/ CURVATURE_SCALE``.
    """

    speed: Tensor
    acceleration: Tensor
    steering_angle: Tensor
    lane_index: Tensor
    lane_left_exists: Tensor
    lane_right_exists: Tensor
    lateral_offset: Tensor
    heading_error: Tensor
    left_edge_distance: Tensor
    right_edge_distance: Tensor
    lane_width: Tensor
    lane_curvature: Tensor


class NeighborReading(NamedTuple):
    """``("observation", "neighbors")`` in physical units, each field ``(..., 6)`` (one per slot).

    Attributes:
        gap: bumper-to-bumper distance along the road [m]; ``/ sensor_range`` (1 when absent,
            so the sensor range once decoded).
        relative_speed: the vehicle's speed minus the ego's [m/s]; ``/ SPEED_SCALE`` (0 when absent).
        lateral_offset: lateral position relative to the ego [m]; ``/ LATERAL_SCALE`` (0 when absent).
        present: bool, a vehicle occupies the slot within sensor range; 1.0 / 0.0.
    """

    gap: Tensor
    relative_speed: Tensor
    lateral_offset: Tensor
    present: Tensor


#: ``observation/ego`` columns (see :class:`EgoReading`).
EGO_FEATURES = EgoReading._fields
#: ``observation/neighbors`` rows: lead and follower in the left, own and right lane.
NEIGHBOR_SLOTS = ("left_lead", "left_follower", "lead", "follower", "right_lead", "right_follower")
#: ``observation/neighbors`` columns (see :class:`NeighborReading`).
NEIGHBOR_FEATURES = NeighborReading._fields

#: ``observation/neighbor_motion`` columns (with ``HighwayConfig.neighbor_motion``), per slot:
#: acceleration / ACCEL_SCALE and lateral speed (positive left) / LATERAL_SPEED_SCALE, from the
#: recording's last step (:func:`sadrl.envs.traffic.recorded_motion`); 0 where the slot is empty.
NEIGHBOR_MOTION_FEATURES = ("acceleration", "lateral_speed")

#: ``observation/goal`` columns.
GOAL_FEATURES = (
    "distance",  # distance along the road to the goal's start / GOAL_DISTANCE_SCALE (0 when reached)
    "time_left",  # seconds left in the goal's time interval and the horizon / TIME_SCALE
)

#: Column of each ego feature, row of each neighbour slot, column of each neighbour feature.
EGO_INDEX = {name: i for i, name in enumerate(EGO_FEATURES)}
SLOT_INDEX = {name: i for i, name in enumerate(NEIGHBOR_SLOTS)}
NEIGHBOR_INDEX = {name: i for i, name in enumerate(NEIGHBOR_FEATURES)}


def encode_ego(r: EgoReading, num_lanes: int) -> Tensor:
    """``("observation", "ego")`` ``(..., 12)`` float from the readings (flags may be bool or 0/1 float).

    Args:
        r: the readings, fields ``(...)`` (``speed``'s dtype is the observation's).
        num_lanes: lanes of the bank (``L``).
    """
    dtype = r.speed.dtype
    return torch.stack((
        r.speed / SPEED_SCALE, r.acceleration / ACCEL_SCALE, r.steering_angle,
        r.lane_index.to(dtype) / max(num_lanes - 1, 1), r.lane_left_exists.to(dtype), r.lane_right_exists.to(dtype),
        r.lateral_offset / LATERAL_SCALE, r.heading_error, r.left_edge_distance / EDGE_SCALE,
        r.right_edge_distance / EDGE_SCALE, r.lane_width / LATERAL_SCALE, r.lane_curvature / CURVATURE_SCALE,
    ), dim=-1)


def decode_ego(ego: Tensor, num_lanes: int | None = None) -> EgoReading:
    """The readings of ``("observation", "ego")`` ``(..., 12)``, fields ``(...)``.

    Args:
        ego: the observation.
        num_lanes: lanes of the bank (``L``), to read the lane index (``lane_index`` is None
            without it).
    """
    f = EgoReading(*ego.unbind(-1))
    return EgoReading(
        speed=f.speed * SPEED_SCALE, acceleration=f.acceleration * ACCEL_SCALE, steering_angle=f.steering_angle,
        lane_index=None if num_lanes is None else (f.lane_index * max(num_lanes - 1, 1)).round().long(),
        lane_left_exists=f.lane_left_exists > 0.5, lane_right_exists=f.lane_right_exists > 0.5,
        lateral_offset=f.lateral_offset * LATERAL_SCALE, heading_error=f.heading_error,
        left_edge_distance=f.left_edge_distance * EDGE_SCALE, right_edge_distance=f.right_edge_distance * EDGE_SCALE,
        lane_width=f.lane_width * LATERAL_SCALE, lane_curvature=f.lane_curvature * CURVATURE_SCALE,
    )


def decode_neighbors(neighbors: Tensor, sensor_range: float) -> NeighborReading:
    """The readings of ``("observation", "neighbors")`` ``(..., 6, 4)``, fields ``(..., 6)``.

    Args:
        neighbors: the observation.
        sensor_range: the environment's sensor range [m] (the gap's scale).
    """
    f = NeighborReading(*neighbors.unbind(-1))
    return NeighborReading(gap=f.gap * sensor_range, relative_speed=f.relative_speed * SPEED_SCALE,
                           lateral_offset=f.lateral_offset * LATERAL_SCALE, present=f.present > 0.5)


def neighbor_features(
    vehicles: TrafficState, present: Tensor, ego_s: Tensor, ego_d: Tensor, ego_v: Tensor, ego_length: float,
    sensor_range: float,
) -> Tensor:
    """Features of the six surrounding vehicles (see :data:`NEIGHBOR_SLOTS`).

    Args:
        vehicles: the slot vehicles' states, fields ``(B, 6)``.
        present: ``(B, 6)`` bool, a vehicle occupies the slot.
        ego_s, ego_d: ``(B,)`` ego arc length and lateral offset along the reference line [m].
        ego_v: ``(B,)`` ego speed [m/s].
        ego_length: [m].
        sensor_range: vehicles farther along the road are not seen [m].

    Returns:
        ``(B, 6, 4)`` float (see :class:`NeighborReading`).
    """
    dist = (vehicles.s - ego_s[:, None]).abs()
    present = present & (dist <= sensor_range)
    gap = (dist - 0.5 * (ego_length + vehicles.length)) / sensor_range
    rel_v = (vehicles.v - ego_v[:, None]) / SPEED_SCALE
    lat = (vehicles.d - ego_d[:, None]) / LATERAL_SCALE
    zero = torch.zeros_like(gap)
    return torch.stack(
        (torch.where(present, gap, 1.0), torch.where(present, rel_v, zero), torch.where(present, lat, zero),
         present.to(gap.dtype)),
        dim=-1,
    )


def neighbor_motion_features(acceleration: Tensor, lateral_speed: Tensor, neighbors: Tensor) -> Tensor:
    """``("observation", "neighbor_motion")`` ``(B, 6, 2)`` from the slots' acceleration and lateral
    speed ``(B, 6)`` [m/s^2, m/s] and their :func:`neighbor_features` (zero where a slot is empty)."""
    present = neighbors[..., 3] > 0.5
    motion = torch.stack((acceleration / ACCEL_SCALE, lateral_speed / LATERAL_SPEED_SCALE), dim=-1)
    return torch.where(present[..., None], motion, torch.zeros_like(motion))
