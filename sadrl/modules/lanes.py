"""The shield's reading of lanes: whether a lane beside leaves room for a change, when a change's
profile moves the ego's body between lanes, and which vehicle beside is cutting into the ego's lane
(pure functions of the observation; :mod:`sadrl.modules.shield` uses them)."""

from __future__ import annotations

import torch
from torch import Tensor

from sadrl.envs import observation as ob
from sadrl.envs.metrics import time_to_collision
from sadrl.modules.pilot import smooth_step

__all__ = ["crossing_times", "lane_change_safe", "watched_neighbors"]


def crossing_times(lane_width: Tensor, ego_width: float, duration: float) -> tuple[Tensor, Tensor]:
    """When a lane change's quintic profile puts the ego's body into the target lane and out of its own.

    Args:
        lane_width: ``(B,)`` [m].
        ego_width: [m].
        duration: the lane change's duration [s].

    Returns:
        ``(enter, leave)`` ``(B,)`` [s] after the change's start.
    """
    w = lane_width.clamp_min(ego_width + 0.1)

    def at(f: Tensor) -> Tensor:  # invert the smooth step by Newton's method (it is monotonic)
        tau = f
        for _ in range(6):
            p, dp, _ = smooth_step(tau)
            tau = (tau - (p - f) / dp.clamp_min(1e-3)).clamp(0.0, 1.0)
        return tau * duration

    return at(0.5 * (w - ego_width) / w), at(0.5 * (w + ego_width) / w)


def lane_change_safe(gap: Tensor, rel_speed: Tensor, present: Tensor, cfg) -> Tensor:
    """Whether the target lane's lead and follower leave room for a change.

    Args:
        gap, rel_speed, present: ``(B, 2)`` of the target lane's lead and follower (in that
            order): gap [m], their speed minus the ego's [m/s], presence.
        cfg: the thresholds (a :class:`~sadrl.modules.shield.ShieldConfig`).

    Returns:
        ``(B,)`` bool.
    """
    ttc = time_to_collision(gap, torch.stack((-rel_speed[:, 0], rel_speed[:, 1]), dim=-1))
    ok = ((gap >= cfg.min_gap) & (ttc >= cfg.min_ttc)) | ~present
    return ok[:, 0] & ok[:, 1]


def watched_neighbors(ego: Tensor, neighbors: Tensor, motion: Tensor | None, horizon: float,
                      width: float = 1.8) -> Tensor:
    """``neighbors`` with the own lane's lead replaced by a cutting-in one where that is nearer.

    A lead of a lane beside whose body reaches into the ego's lane now or within ``horizon``
    seconds (moving at its observed lateral speed, ``motion``'s second column; at its current
    offset without ``motion``), ``width`` wide, counts as a lead of the own lane: the nearest of
    these and the own lane's lead fills the ``"lead"`` slot. The lanes beside keep theirs.
    """
    e, nb = ob.decode_ego(ego), ob.decode_neighbors(neighbors, 1.0)
    d = nb.lateral_offset + e.lateral_offset[:, None]  # (B, 6) from the own lane's centre, positive left
    if motion is not None:
        lat_v = motion[..., 1] * ob.LATERAL_SPEED_SCALE
        d = torch.where(d * lat_v < 0, torch.sign(d) * (d.abs() - lat_v.abs() * horizon).clamp_min(0.0), d)
    reach = d.abs() < 0.5 * (e.lane_width[:, None] + width)
    lead = neighbors[:, ob.SLOT_INDEX["lead"]]
    for slot in ("left_lead", "right_lead"):
        k = ob.SLOT_INDEX[slot]
        cand = neighbors[:, k]
        cut = nb.present[:, k] & reach[:, k]
        nearer = cut & ((lead[:, 3] < 0.5) | (cand[:, 0] < lead[:, 0]))
        lead = torch.where(nearer[:, None], cand, lead)
    i = ob.SLOT_INDEX["lead"]
    return torch.cat((neighbors[:, :i], lead[:, None], neighbors[:, i + 1:]), dim=1)
