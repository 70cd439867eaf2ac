"""Who caused a collision: at-fault or not, for open-loop replay where others cannot react.

The replayed vehicles follow their recordings whatever the ego does, so a follower drives into
an ego that brakes or changes lane differently from the recorded vehicle. A collision is **not at
fault** (after nuPlan's at-fault rule) when every vehicle the ego overlaps

- hits it from behind: its centre lies behind the ego's rear axle line in the ego's frame and within
  the ego's lane-width band (``|lateral| < LATERAL_BAND``), while the ego was not braking harder
  than ``brake_threshold`` [m/s^2] on that step; or
- meets a stopped ego (speed below ``STOPPED`` [m/s]) that was not braking harder than the threshold
  (it had stopped before).

Every other collision (the ego drives into a vehicle ahead, cuts into one beside it, or brakes
hard in front of a follower) is at fault.
"""

from __future__ import annotations

import torch
from torch import Tensor

from sadrl.envs.geometry import boxes_overlap

__all__ = ["collision_at_fault", "BRAKE_THRESHOLD", "STOPPED", "LATERAL_BAND"]

BRAKE_THRESHOLD = 4.0  # [m/s^2]: harder than the brake option (3.5); the hard-brake option (8) is over it
STOPPED = 0.1  # [m/s]
LATERAL_BAND = 1.75  # [m]: half a 3.5 m lane


def collision_at_fault(ego_x: Tensor, ego_y: Tensor, ego_yaw: Tensor, ego_v: Tensor, ego_accel: Tensor,
                       ego_length: float, ego_width: float, veh_x: Tensor, veh_y: Tensor, veh_yaw: Tensor,
                       veh_length: Tensor, veh_width: Tensor, veh_valid: Tensor,
                       brake_threshold: float = BRAKE_THRESHOLD) -> tuple[Tensor, Tensor]:
    """Whether the ego collides, and whether it is at fault.

    Args:
        ego_x, ego_y: ``(B,)`` the ego box's centre [m]; ego_yaw [rad]; ego_v [m/s]; ego_accel
            ``(B,)`` its acceleration on the step that ended in the collision [m/s^2].
        ego_length, ego_width: the ego's box [m].
        veh_x, veh_y, veh_yaw, veh_length, veh_width, veh_valid: ``(B, N)`` the other vehicles at
            the same step.
        brake_threshold: braking harder than this makes a rear-end collision the ego's fault.

    Returns:
        ``(collides, at_fault)``, each ``(B,)`` bool; ``at_fault`` implies ``collides``.
    """
    c, s = torch.cos(ego_yaw)[:, None], torch.sin(ego_yaw)[:, None]
    hit = boxes_overlap(ego_x[:, None], ego_y[:, None], c, s, torch.full_like(c, 0.5 * ego_length),
                        torch.full_like(c, 0.5 * ego_width), veh_x, veh_y, torch.cos(veh_yaw), torch.sin(veh_yaw),
                        0.5 * veh_length, 0.5 * veh_width) & veh_valid
    dx, dy = veh_x - ego_x[:, None], veh_y - ego_y[:, None]
    along, across = c * dx + s * dy, -s * dx + c * dy
    from_behind = (along < 0) & (across.abs() < LATERAL_BAND)
    calm = (ego_accel >= -brake_threshold)[:, None]
    stopped = (ego_v.abs() < STOPPED)[:, None]
    excused = (from_behind | stopped) & calm
    collides = hit.any(-1)
    return collides, collides & (hit & ~excused).any(-1)
