"""Per-step metrics of the ego: collision, off-road, time to collision, termination reason and reward.

Pure functions of batched tensors; the environment, the pilot and the shield call these.
"""

from __future__ import annotations

from enum import IntEnum

import torch
from torch import Tensor

from sadrl.envs.geometry import boxes_overlap

__all__ = [
    "Termination", "collides", "offroad", "time_to_collision", "first_contact", "first_contact_batch_last",
    "termination_code", "termination_reward",
]


class Termination(IntEnum):
    """Why an episode ended; ``RUNNING`` while it has not."""

    RUNNING = 0
    GOAL_REACHED = 1
    COLLISION = 2
    TIMEOUT = 3
    STANDSTILL = 4
    OFFROAD = 5

    @property
    def label(self) -> str:
        """Lower-case name used in logs and tables (``goal_reached``, ``collision``, ...)."""
        return self.name.lower()


#: Names of the five ways an episode ends, in code order.
REASONS = tuple(t.label for t in Termination if t != Termination.RUNNING)


def collides(ego: tuple[Tensor, ...], veh: tuple[Tensor, ...], veh_valid: Tensor) -> Tensor:
    """Whether the ego's box overlaps any valid vehicle's box.

    Args:
        ego: ``(x, y, cos, sin, half_length, half_width)`` of the ego, each ``(B, 1)``
            (or broadcastable) [m].
        veh: the same for the other vehicles, each ``(B, N)``.
        veh_valid: ``(B, N)`` presence.

    Returns:
        ``(B,)`` bool.
    """
    # Shape: (B, N)
    return (boxes_overlap(*ego, *veh) & veh_valid).any(-1)


def offroad(corner_on_lane: Tensor) -> Tensor:
    """Whether any ego corner lies outside the drivable area (the union of lanes).

    Args:
        corner_on_lane: ``(B, 4, L)`` bool, corner ``k`` lies within lane ``l``.

    Returns:
        ``(B,)`` bool.
    """
    return ~corner_on_lane.any(-1).all(-1)


def time_to_collision(gap: Tensor, closing_speed: Tensor) -> Tensor:
    """Time until a gap closes, both vehicles at constant speed: ``gap / closing_speed``.

    Args:
        gap: ``(...)`` bumper-to-bumper distance along the road [m].
        closing_speed: ``(...)`` rate at which the gap shrinks [m/s] (for a vehicle ahead the
            ego's speed minus its speed, for one behind its speed minus the ego's).

    Returns:
        ``(...)`` [s], ``inf`` where the gap does not shrink (``closing_speed <= 0``).
    """
    return torch.where(closing_speed > 0, gap / closing_speed.clamp_min(1e-6), torch.inf)


def _first_root(c0: Tensor, c1: Tensor, c2: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """First ``t`` in ``[lo, hi]`` with ``c0 + c1 t + c2 t^2 <= 0`` (``inf`` if none); all broadcast."""
    g_lo = c0 + lo * (c1 + c2 * lo)
    disc = c1 * c1 - 4 * c2 * c0
    root = disc.clamp_min(0).sqrt()
    quad = c2.abs() > 1e-9
    den = torch.where(quad, 2 * c2, 1.0)
    r1, r2 = (-c1 - root) / den, (-c1 + root) / den
    lin = torch.where(c1 < 0, -c0 / torch.where(c1 < 0, c1, -1.0), torch.inf)
    r_lo, r_hi = torch.minimum(r1, r2), torch.maximum(r1, r2)
    quad_root = torch.where(disc >= 0, torch.where(r_lo > lo, r_lo, torch.where(r_hi > lo, r_hi, torch.inf)), torch.inf)
    t = torch.where(quad, quad_root, torch.where(lin > lo, lin, torch.inf))
    t = torch.where(g_lo <= 0, lo, t)
    return torch.where((t <= hi) & (lo <= hi), t, torch.inf)


def first_contact(gap: Tensor, rel_speed: Tensor, present: Tensor, behind: Tensor, ego_v: Tensor, accel: Tensor,
                  lo: Tensor | float, hi: float) -> Tensor:
    """First time in ``[lo, hi]`` at which a vehicle at constant speed and the ego meet.

    The time to collision of an ego that accelerates (:func:`time_to_collision` is its
    constant-speed form, with ``lo = 0`` and no horizon). The ego drives with a constant
    acceleration until its speed reaches 0 and then stands; the gap is a quadratic in time
    before the stop and linear after it, so the time is exact.

    Args:
        gap: ``(B, M)`` bumper-to-bumper gaps along the road [m].
        rel_speed: ``(B, M)`` the vehicles' speed minus the ego's [m/s].
        present: ``(B, M)`` bool.
        behind: ``(M,)`` bool, the vehicle is behind the ego (else ahead).
        ego_v: ``(B,)`` ego speed [m/s].
        accel: ``(A,)`` ego accelerations [m/s^2].
        lo: start of the window [s], a float or ``(B,)``.
        hi: end of the window [s].

    Returns:
        ``(B, A, M)`` time of first contact [s], ``inf`` where none in the window.
    """
    lo = torch.as_tensor(lo, dtype=gap.dtype, device=gap.device)
    return first_contact_batch_last(gap.t(), rel_speed.t(), present.t(), behind, ego_v, accel, lo, hi).permute(2, 0, 1)


def first_contact_batch_last(gap: Tensor, rel: Tensor, present: Tensor, behind: Tensor, v0: Tensor, accel: Tensor,
                             lo: Tensor, hi: float) -> Tensor:
    """:func:`first_contact` with the batch last: ``(M, B)`` in, ``(A, M, B)`` out (``lo`` 0-d or ``(B,)``).

    The batch as the innermost dim keeps every broadcast on the outer dims, which compiled
    CPU code vectorizes.
    """
    a = accel[:, None, None]  # (A, 1, 1)
    sign = torch.where(behind, -1.0, 1.0).to(gap.dtype)[None, :, None]  # (1, M, 1)
    g0, r = gap[None], rel[None]  # (1, M, B)
    lo = lo.reshape(1, 1, -1) if lo.ndim else lo
    # Gap(t) = g0 + sign * (r t - a t^2 / 2) until the ego stops at t_s ...
    stop = torch.where(a < 0, v0 / (-a).clamp_min(1e-6), torch.inf)  # (A, 1, B)
    first = _first_root(g0, sign * r, -0.5 * sign * a, lo, stop.clamp_max(hi))
    # ... then g0 + sign * ((r + v0) t - v0 t_s / 2): the other vehicle moves on alone.
    after = _first_root(g0 - sign * 0.5 * v0 * stop.clamp_max(1e6), sign * (r + v0), torch.zeros_like(g0),
                        torch.maximum(stop, lo), torch.full_like(stop, hi))
    after = torch.where(torch.isfinite(stop), after, torch.inf)
    t = torch.where(torch.isfinite(first), first, after)
    return torch.where(present[None], t, torch.inf)


def termination_code(collision: Tensor, off_road: Tensor, goal: Tensor, standstill: Tensor, timeout: Tensor) -> Tensor:
    """One reason per step, by priority: collision, off-road, goal, standstill, time-out.

    A collision on the step that reaches the goal counts as a collision.

    Returns:
        ``(B,)`` long :class:`Termination` codes (``RUNNING`` where none holds).
    """
    code = torch.zeros_like(collision, dtype=torch.long)
    for flag, reason in (
        (timeout, Termination.TIMEOUT),
        (standstill, Termination.STANDSTILL),
        (goal, Termination.GOAL_REACHED),
        (off_road, Termination.OFFROAD),
        (collision, Termination.COLLISION),
    ):  # lowest priority first, so that higher ones overwrite
        code = torch.where(flag, int(reason), code)
    return code


def termination_reward(code: Tensor, weights: Tensor) -> Tensor:
    """Sparse reward: ``weights[code]`` (``weights[RUNNING]`` is normally 0).

    Args:
        code: ``(B,)`` long termination codes.
        weights: ``(6,)`` float, one weight per :class:`Termination` code.

    Returns:
        ``(B,)`` float.
    """
    return weights[code]
