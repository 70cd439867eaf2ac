"""Reactive replay: a recorded follower that would drive into the ego switches to IDM.

Other vehicles replay their recordings open loop (the paper's set-up), so a follower drives
into an ego that brakes where the recorded vehicle did not. In reactive mode
(``HighwayConfig.reactive.vehicles > 0`` slots per sub-env) such a follower takes a slot and
from then on drives by IDM behind the ego along its own recorded path:

- **Switch.** After each step, each of the ego's three followers (left, own and right lane)
  that overlaps the ego laterally (``|d_vehicle - d_ego|`` below half the two widths plus
  ``lateral_margin``) and that IDM, with its recorded speed as desired speed, would brake
  harder than ``switch_decel`` behind the ego switches, the one that would brake hardest
  first, at most one per step and while a slot is free.
- **Drive.** Its state is its speed and ``tau``, the (fractional) step of its recording it
  has reached: its position, heading, lane and presence are the recording's at ``tau``
  (interpolated between steps), its speed its own. IDM sets the acceleration, with the ego
  as leader while it is ahead and overlaps laterally, and as desired speed the recorded
  speed at ``tau`` plus ``catch_up`` per second of lag (at most ``max_catch_up`` more), so
  that it drifts back onto its recording once the ego is out of its way. ``tau`` advances by
  the distance driven over the length of the recording's step.
- **Release.** When ``tau`` reaches the current step (the vehicle is back on its recording)
  or the recording ends, the slot frees and the vehicle replays again.

Reactive vehicles react to the ego only: to the rest of the traffic they stay where their
recording was, and the others do not see them (collisions between other vehicles are not
simulated in either mode). In the ego's collision test, its observation, the at-fault rule and
the pictures, a reactive vehicle is where its state puts it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from torchrl.data import Composite, Unbounded

from sadrl.envs.observation import SLOT_INDEX
from sadrl.envs.state import TrafficState
from sadrl.envs.traffic import collision_candidates, lane_neighbors_with

__all__ = ["ReactiveConfig", "ReactiveState", "empty_state", "free_slots", "slots_spec", "recorded_at", "advance",
           "switch_on", "traffic_step", "overlay", "moved_poses"]


@dataclass(frozen=True)
class ReactiveConfig:
    """Reactive replay of followers (off by default: open-loop replay, as in the paper).

    Attributes:
        vehicles: reactive slots per sub-env (0: every vehicle replays its recording).
        switch_decel: a follower switches when IDM would brake it harder than this behind the
            ego [m/s^2].
        time_headway, min_gap, max_accel, comfort_decel: IDM's ``T`` [s], ``s0`` [m], ``a`` and
            ``b`` [m/s^2].
        max_decel: the hardest braking of a reactive vehicle [m/s^2].
        lateral_margin: added to half the two widths for the ego to count as its leader [m].
        catch_up: desired speed above the recorded one per second the vehicle lags its
            recording [m/s per s]; ``max_catch_up`` caps it [m/s].
    """

    vehicles: int = 0
    switch_decel: float = 3.0
    time_headway: float = 1.0
    min_gap: float = 2.0
    max_accel: float = 2.0
    comfort_decel: float = 3.0
    max_decel: float = 8.0
    lateral_margin: float = 0.3
    catch_up: float = 3.0
    max_catch_up: float = 5.0

    def __post_init__(self):
        if self.vehicles < 0:
            raise ValueError(f"ReactiveConfig.vehicles must be 0 or more, got {self.vehicles}")
        for name in ("switch_decel", "time_headway", "max_accel", "comfort_decel", "max_decel"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ReactiveConfig.{name} must be positive, got {getattr(self, name)}")
        for name in ("min_gap", "lateral_margin", "catch_up", "max_catch_up"):
            if getattr(self, name) < 0:
                raise ValueError(f"ReactiveConfig.{name} must be 0 or more, got {getattr(self, name)}")


class ReactiveState(NamedTuple):
    """The reactive slots of ``B`` sub-envs, each field ``(B, R)``.

    Attributes:
        vehicle: long, the vehicle in the slot (-1: free).
        tau: float, the step of its recording it has reached.
        v: float, its speed [m/s].
    """

    vehicle: Tensor
    tau: Tensor
    v: Tensor


def empty_state(batch: int, slots: int, device: torch.device | str | None = None) -> ReactiveState:
    """Every slot free."""
    return ReactiveState(vehicle=torch.full((batch, slots), -1, dtype=torch.long, device=device),
                         tau=torch.zeros(batch, slots, device=device), v=torch.zeros(batch, slots, device=device))


def free_slots(slots: int, which: Tensor, fill) -> ReactiveState | None:
    """The slots of the sub-envs ``which`` at reset, all free, each field through ``fill`` (the env's
    reset writes the rows ``which`` of a ``(B, ...)`` tensor); None without slots (open-loop replay)."""
    if slots == 0:
        return None
    return ReactiveState(*(fill(f) for f in empty_state(len(which), slots, which.device)))


def slots_spec(batch: torch.Size, slots: int, device) -> Composite:
    """The spec of ``("state", "reactive")``."""
    f32 = dict(dtype=torch.float32, device=device)
    return Composite(vehicle=Unbounded(shape=(*batch, slots), dtype=torch.long, device=device),
                     tau=Unbounded(shape=(*batch, slots), **f32), v=Unbounded(shape=(*batch, slots), **f32),
                     shape=batch, device=device)


def recorded_at(index, scen: Tensor, vehicle: Tensor, tau: Tensor) -> TrafficState:
    """The recording of ``vehicle`` ``(B, R)`` (of scenario ``scen`` ``(B,)``) at fractional steps ``tau`` ``(B, R)``.

    ``index`` is the env's :class:`~sadrl.envs.traffic.TrafficIndex`. Positions, heading,
    speed and lane coordinates are interpolated between the two steps around ``tau``; lane
    and presence are those of the earlier step; a negative ``vehicle`` is absent.
    """
    T, N = index.T, index.N
    k0 = tau.floor().clamp(0, T - 1)
    w = (tau - k0).clamp(0, 1)
    k0 = k0.long()
    k1 = (k0 + 1).clamp_max(T - 1)
    n = vehicle.clamp_min(0)
    row = scen[:, None] * T
    e0, e1 = (row + k0) * N + n, (row + k1) * N + n
    f = index.vehicles
    a, b = TrafficState(*(x[e0] for x in f)), TrafficState(*(x[e1] for x in f))
    b_ok = b.valid  # past the recording's end: hold the last pose
    lerp = lambda p, q: torch.where(b_ok, p + w * (q - p), p)  # noqa: E731
    c, s = lerp(a.cos_yaw, b.cos_yaw), lerp(a.sin_yaw, b.sin_yaw)
    norm = torch.hypot(c, s).clamp_min(1e-6)
    return TrafficState(x=lerp(a.x, b.x), y=lerp(a.y, b.y), cos_yaw=c / norm, sin_yaw=s / norm, v=lerp(a.v, b.v),
                        length=a.length, width=a.width, valid=a.valid & (vehicle >= 0), s=lerp(a.s, b.s),
                        d=lerp(a.d, b.d), lane=a.lane)


def _idm(v: Tensor, gap: Tensor, dv: Tensor, v0: Tensor, cfg: ReactiveConfig) -> Tensor:
    """IDM acceleration [m/s^2] (``gap`` inf without a leader)."""
    s_star = cfg.min_gap + (v * cfg.time_headway + v * dv / (2.0 * (cfg.max_accel * cfg.comfort_decel) ** 0.5)
                            ).clamp_min(0.0)
    free = 1.0 - (v / v0.clamp_min(0.1)) ** 4
    return cfg.max_accel * (free - (s_star / gap.clamp_min(0.1)) ** 2)


def _gap_to_ego(veh: TrafficState, ego_s: Tensor, ego_d: Tensor, ego_v: Tensor, ego_length: float,
                ego_width: float, cfg: ReactiveConfig) -> tuple[Tensor, Tensor]:
    """Bumper gap behind the ego (inf where the ego does not lead it) and approach rate, fields ``(B, R)``."""
    ahead = ego_s[:, None] > veh.s
    overlap = (veh.d - ego_d[:, None]).abs() < 0.5 * (veh.width + ego_width) + cfg.lateral_margin
    gap = ego_s[:, None] - veh.s - 0.5 * (veh.length + ego_length)
    gap = torch.where(ahead & overlap & veh.valid, gap, torch.inf)
    return gap, veh.v - ego_v[:, None]


def advance(rs: ReactiveState, index, scen: Tensor, t: Tensor, ego_s: Tensor, ego_d: Tensor, ego_v: Tensor,
            dt: Tensor, ego_length: float, ego_width: float, cfg: ReactiveConfig) -> tuple[ReactiveState, TrafficState]:
    """One step of the reactive vehicles, to step ``t`` ``(B,)`` behind the ego at ``ego_s``, ``ego_d``, ``ego_v``.

    Returns the slots after the step (released where a vehicle is back on its recording or
    its recording ended) and the reactive vehicles' states there, fields ``(B, R)`` (absent
    in free slots).
    """
    now = recorded_at(index, scen, rs.vehicle, rs.tau)
    gap, dv = _gap_to_ego(now._replace(v=rs.v), ego_s, ego_d, ego_v, ego_length, ego_width, cfg)
    lag = (t[:, None].to(rs.tau.dtype) - rs.tau) * dt[:, None]
    v0 = now.v + (cfg.catch_up * lag).clamp(0, cfg.max_catch_up)
    a = _idm(rs.v, gap, dv, v0, cfg).clamp(-cfg.max_decel, cfg.max_accel)
    v = (rs.v + a * dt[:, None]).clamp_min(0.0)
    # The recording's step length at tau: driven distance over it advances tau.
    k0 = rs.tau.floor()
    step_len = (recorded_at(index, scen, rs.vehicle, k0 + 1.0).s - recorded_at(index, scen, rs.vehicle, k0).s).abs()
    tau = rs.tau + (0.5 * (rs.v + v) * dt[:, None] / step_len.clamp_min(0.05)).clamp_max(2.0)
    limit = t[:, None].clamp_max(index.T - 1).to(tau.dtype)
    tau = torch.minimum(tau, limit)
    after = recorded_at(index, scen, rs.vehicle, tau)
    keep = (rs.vehicle >= 0) & (tau < limit) & after.valid
    out = ReactiveState(vehicle=torch.where(keep, rs.vehicle, -1), tau=torch.where(keep, tau, 0.0),
                        v=torch.where(keep, v, 0.0))
    return out, after._replace(v=v, valid=after.valid & keep)


def switch_on(rs: ReactiveState, followers: TrafficState, follower_id: Tensor, present: Tensor, t: Tensor,
              ego_s: Tensor, ego_d: Tensor, ego_v: Tensor, ego_length: float, ego_width: float,
              cfg: ReactiveConfig) -> ReactiveState:
    """Slots after the followers ``(B, F)`` (replayed, at step ``t``) that IDM would brake hard switch.

    ``follower_id`` ``(B, F)`` long and ``present`` ``(B, F)`` bool name them. At most one
    vehicle per sub-env switches per call: the one IDM would brake hardest, into the first
    free slot; it starts from its recorded state at ``t``.
    """
    gap, dv = _gap_to_ego(followers._replace(valid=followers.valid & present), ego_s, ego_d, ego_v, ego_length,
                          ego_width, cfg)
    a = _idm(followers.v, gap, dv, followers.v, cfg)
    taken = (follower_id[:, :, None] == rs.vehicle[:, None, :]).any(-1)
    want = present & torch.isfinite(gap) & (a < -cfg.switch_decel) & ~taken
    a = torch.where(want, a, torch.inf)
    best = a.argmin(-1, keepdim=True)  # (B, 1)
    go = want.gather(1, best)[:, 0]
    free = rs.vehicle < 0
    slot = free.to(torch.int8).argmax(-1, keepdim=True)  # first free slot
    go = go & free.any(-1)
    hit = go[:, None] & (torch.arange(rs.vehicle.shape[1], device=slot.device) == slot)
    new_id = follower_id.gather(1, best).expand_as(rs.vehicle)
    new_v = followers.v.gather(1, best).expand_as(rs.v)
    return ReactiveState(vehicle=torch.where(hit, new_id, rs.vehicle),
                         tau=torch.where(hit, t[:, None].to(rs.tau.dtype), rs.tau),
                         v=torch.where(hit, new_v, rs.v))


def traffic_step(rs: ReactiveState, index, scen: Tensor, t: Tensor, step_row: Tensor, ego_s: Tensor, ego_d: Tensor,
                 ego_v: Tensor, ego_lane: Tensor, dt: Tensor, ego_length: float, ego_width: float,
                 cfg: ReactiveConfig) -> tuple[TrafficState, TrafficState, Tensor, ReactiveState]:
    """The other vehicles at step ``t`` for the ego's tests, with the reactive ones where they are.

    Moves the reactive vehicles (:func:`advance`), takes the collision candidates and the lane
    neighbours with them in place of their recordings, and lets the followers that IDM would brake
    hard switch (:func:`switch_on`).

    Returns:
        ``(candidates, neighbours, present, slots)``: the collision candidates (fields
        ``(B, 2 K + R)``), the six lane slots (fields ``(B, 6)``) and whether each is taken, and the
        slots after the step.
    """
    rs, moved = advance(rs, index, scen, t, ego_s, ego_d, ego_v, dt, ego_length, ego_width, cfg)
    cand, cand_id = collision_candidates(index, step_row, ego_s, return_ids=True)
    away = (cand_id[..., None] == rs.vehicle[:, None, :]).any(-1)
    cand = TrafficState(*(torch.cat(f, dim=1) for f in zip(cand._replace(valid=cand.valid & ~away), moved)))
    nb, present, nb_id = lane_neighbors_with(index, step_row, ego_s, ego_lane, moved, rs.vehicle)
    follow = [SLOT_INDEX[k] for k in ("left_follower", "follower", "right_follower")]
    rs = switch_on(rs, TrafficState(*(f[:, follow] for f in nb)), nb_id[:, follow], present[:, follow], t, ego_s,
                   ego_d, ego_v, ego_length, ego_width, cfg)
    return cand, nb, present, rs


def moved_poses(index, state, i: int) -> dict[int, tuple[float, float, float]]:
    """``{vehicle: (x, y, yaw)}`` of the reactive vehicles of sub-env ``i`` in an env's ``"state"``
    entry (their centres; empty without slots)."""
    if "reactive" not in state.keys():
        return {}
    slots = state["reactive"][i : i + 1]
    pose = recorded_at(index, state["scenario"][i : i + 1], slots["vehicle"], slots["tau"])
    yaw = torch.atan2(pose.sin_yaw, pose.cos_yaw)
    return {int(n): (float(pose.x[0, k]), float(pose.y[0, k]), float(yaw[0, k]))
            for k, n in enumerate(slots["vehicle"][0].tolist()) if n >= 0}


def overlay(field: Tensor, vehicle: Tensor, value: Tensor) -> Tensor:
    """``field`` ``(B, N)`` (one value per vehicle) with the reactive vehicles' ``value`` ``(B, R)``
    written at their columns ``vehicle`` ``(B, R)`` (free slots, -1, change nothing)."""
    B, N = field.shape
    padded = torch.cat((field, field.new_zeros(B, 1)), dim=1)
    col = torch.where(vehicle >= 0, vehicle, N)
    return padded.scatter(1, col, value.to(field.dtype))[:, :N]
