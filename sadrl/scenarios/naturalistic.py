"""Naturalistic highway traffic: IDM car following with MOBIL lane changes, recorded open loop.

This is a traffic simulation, not recorded data (it is never called highD): vehicles on a
straight road of 2 to 4 lanes follow the Intelligent Driver Model (Treiber, Hennecke and Helbing
2000) and change lanes by MOBIL (Kesting, Treiber and Helbing 2007). Their trajectories are
recorded; the car nearest the middle of the traffic becomes the ego (its first state), the
stretch of road around where it was after ``duration`` seconds the goal (reached up to 2 s later
still counts), and the others replay open loop, as in real-road extraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from sadrl.scenarios.builders import straight_road
from sadrl.scenarios.types import Scenario, Track

__all__ = ["TrafficConfig", "idm_acceleration", "generate_naturalistic"]


@dataclass(frozen=True)
class TrafficConfig:
    """Parameters of the traffic simulation (ranges are drawn uniformly per vehicle or per road).

    Attributes:
        num_lanes: lanes (inclusive integer range).
        lane_width: [m].
        vehicles_per_lane: vehicles placed per lane at the start.
        desired_speed: IDM desired speed v0 [m/s].
        time_headway: IDM safe time headway T [s].
        min_gap: IDM jam distance s0 [m].
        max_accel: IDM maximum acceleration a [m/s^2].
        comfort_decel: IDM comfortable deceleration b [m/s^2].
        politeness: MOBIL politeness p.
        threshold: MOBIL switching threshold [m/s^2].
        safe_decel: MOBIL: no lane change that makes the new follower brake harder [m/s^2].
        change_duration: a lane change lasts this long [s].
        max_decel: braking is limited to this, as brakes are [m/s^2].
        min_change_speed: no lane change starts below this speed [m/s].
        duration: recorded time [s].
        dt: time step [s].
    """

    num_lanes: tuple[int, int] = (2, 4)
    lane_width: tuple[float, float] = (3.5, 3.75)
    vehicles_per_lane: int = 8
    desired_speed: tuple[float, float] = (22.0, 36.0)
    time_headway: tuple[float, float] = (1.0, 1.8)
    min_gap: float = 2.0
    max_accel: tuple[float, float] = (1.0, 1.6)
    comfort_decel: float = 2.0
    politeness: tuple[float, float] = (0.1, 0.5)
    threshold: float = 0.2
    safe_decel: float = 4.0
    change_duration: float = 4.0
    max_decel: float = 9.0
    min_change_speed: float = 8.0
    duration: float = 15.0
    dt: float = 0.1


def idm_acceleration(v: Tensor, gap: Tensor, dv: Tensor, v0: Tensor, T: Tensor, a: Tensor, b: float | Tensor,
                     s0: float | Tensor) -> Tensor:
    """IDM acceleration [m/s^2].

    Args:
        v: speed [m/s].
        gap: bumper-to-bumper gap to the leader [m] (``inf`` without one).
        dv: approach rate ``v - v_leader`` [m/s].
        v0, T, a, b, s0: desired speed [m/s], time headway [s], maximum acceleration and
            comfortable deceleration [m/s^2], jam distance [m]; all broadcast.
    """
    s_star = s0 + (v * T + v * dv / (2.0 * torch.sqrt(a * b))).clamp_min(0.0)
    return a * (1.0 - (v / v0) ** 4 - (s_star / gap.clamp_min(0.1)) ** 2)


def _leaders(x: Tensor, occupies: Tensor) -> tuple[Tensor, Tensor]:
    """For every vehicle and lane ``(N, L)``: index of the nearest vehicle ahead and behind (-1: none).

    ``occupies`` ``(N, L)`` says which lanes each vehicle takes up (two while it changes lanes).
    """
    N = len(x)
    dx = x[None, :] - x[:, None]  # (N, N): j relative to i
    same = occupies[None, :, :]  # (1, N, L): j in lane l
    ahead = torch.where(same & (dx > 0)[..., None], dx[..., None], torch.inf)  # (N, N, L)
    behind = torch.where(same & (dx < 0)[..., None], -dx[..., None], torch.inf)
    eye = torch.eye(N, dtype=torch.bool)[..., None]
    ahead, behind = ahead.masked_fill(eye, torch.inf), behind.masked_fill(eye, torch.inf)
    near_ahead, near_behind = ahead.min(1), behind.min(1)
    lead = torch.where(torch.isfinite(near_ahead.values), near_ahead.indices, -1)
    follow = torch.where(torch.isfinite(near_behind.values), near_behind.indices, -1)
    return lead, follow


def generate_naturalistic(gen: torch.Generator, config: TrafficConfig | None = None) -> Scenario:
    """Simulate IDM/MOBIL traffic and record it as one ego-centric scenario."""
    cfg = config or TrafficConfig()

    def u(lo_hi, n=None):
        lo, hi = lo_hi
        shape = () if n is None else (n,)
        return lo + (hi - lo) * torch.rand(shape, generator=gen, dtype=torch.float64)

    L = int(torch.randint(cfg.num_lanes[0], cfg.num_lanes[1] + 1, (), generator=gen))
    width = float(u(cfg.lane_width))
    N = L * cfg.vehicles_per_lane
    v0, T, a = u(cfg.desired_speed, N), u(cfg.time_headway, N), u(cfg.max_accel, N)
    p = float(u(cfg.politeness))
    length = torch.where(torch.rand(N, generator=gen) < 0.15, 12.0, 4.5).double()
    width_v = torch.where(length > 5, 2.5, 1.8).double()
    lane = torch.arange(N) % L
    # Start in a steady state: even spacing per lane at the equilibrium gap of the slowest driver.
    x = torch.zeros(N, dtype=torch.float64)
    v = 0.8 * v0
    for lane_k in range(L):
        idx = (lane == lane_k).nonzero()[:, 0]
        spacing = 0.8 * v0[idx].min() * T[idx].max() + cfg.min_gap + 12.0
        gaps = spacing * (1.2 + 0.6 * u((0, 1), len(idx)))
        x[idx] = 60.0 + torch.cumsum(gaps, 0) - gaps[0]
    slack = 2.0  # [s] recorded past the goal time, so arriving a little late still counts
    steps = int(round((cfg.duration + slack) / cfg.dt)) + 1
    y_of = lambda k: (L - 1 - k) * width  # noqa: E731 (lane 0 leftmost, largest y)
    y = torch.tensor([y_of(int(k)) for k in lane], dtype=torch.float64)
    change_from = torch.full((N,), -1.0, dtype=torch.float64)  # start time of an ongoing change
    lane_old = lane.clone()
    y_start, y_goal = y.clone(), y.clone()
    rec = {k: torch.zeros(steps, N, dtype=torch.float64) for k in ("x", "y", "yaw", "v")}
    for k in range(steps):
        t = k * cfg.dt
        # Lateral motion of ongoing lane changes (raised-cosine lateral speed).
        tau = ((t - change_from) / cfg.change_duration).clamp(0.0, 1.0)
        moving = change_from >= 0
        y = torch.where(moving, y_start + (y_goal - y_start) * (tau - torch.sin(2 * math.pi * tau) / (2 * math.pi)), y)
        vy = torch.where(moving & (tau < 1), (y_goal - y_start) * (1 - torch.cos(2 * math.pi * tau)) / cfg.change_duration,
                         torch.zeros_like(y))
        change_from = torch.where(moving & (tau >= 1), -1.0, change_from)
        moving = change_from >= 0
        rec["x"][k], rec["y"][k], rec["v"][k] = x, y, v
        rec["yaw"][k] = torch.atan2(vy, v.clamp_min(0.1))
        occupies = torch.nn.functional.one_hot(lane, L).bool()
        occupies |= torch.nn.functional.one_hot(lane_old, L).bool() & moving[:, None]
        lead, follow = _leaders(x, occupies)

        def accel(i: Tensor, leader: Tensor) -> Tensor:
            has = leader >= 0
            j = leader.clamp_min(0)
            gap = torch.where(has, x[j] - x[i] - 0.5 * (length[j] + length[i]), torch.inf)
            dv = torch.where(has, v[i] - v[j], 0.0)
            return idm_acceleration(v[i], gap, dv, v0[i], T[i], a[i], cfg.comfort_decel, cfg.min_gap)

        everyone = torch.arange(N)
        acc = accel(everyone, lead[everyone, lane]).clamp(-cfg.max_decel, None)
        # MOBIL for vehicles not already changing, towards each existing neighbour lane.
        best_gain = torch.zeros(N, dtype=torch.float64)
        best_lane = lane.clone()
        for side in (-1, 1):
            target = lane + side
            ok = (target >= 0) & (target < L) & ~moving & (v > cfg.min_change_speed)
            tgt = target.clamp(0, L - 1)
            new_lead, new_follow = lead[everyone, tgt], follow[everyone, tgt]
            acc_new = accel(everyone, new_lead)
            # The new follower, before and after the change.
            f = new_follow.clamp_min(0)
            has_f = new_follow >= 0
            f_before = torch.where(has_f, accel(f, new_lead), 0.0)
            gap_f = torch.where(has_f, x - x[f] - 0.5 * (length + length[f]), torch.inf)
            f_after = torch.where(has_f, idm_acceleration(v[f], gap_f, v[f] - v, v0[f], T[f], a[f], cfg.comfort_decel,
                                                          cfg.min_gap), 0.0)
            # The old follower gains when this vehicle leaves.
            o = follow[everyone, lane]
            oc = o.clamp_min(0)
            has_o = o >= 0
            o_before = torch.where(has_o, accel(oc, everyone), 0.0)
            o_after = torch.where(has_o, accel(oc, lead[everyone, lane]), 0.0)
            gain = acc_new - acc + p * ((f_after - f_before) + (o_after - o_before))
            gap_ahead = torch.where(new_lead >= 0, x[new_lead.clamp_min(0)] - x - 0.5 * (length + length[new_lead.clamp_min(0)]),
                                    torch.inf)
            safe = (f_after > -cfg.safe_decel) & (gap_f > cfg.min_gap + 2.0) & (gap_ahead > cfg.min_gap + 2.0)
            take = ok & safe & (gain > cfg.threshold) & (gain > best_gain)
            best_gain = torch.where(take, gain, best_gain)
            best_lane = torch.where(take, target, best_lane)
        start = best_lane != lane
        if start.any():
            y_start = torch.where(start, y, y_start)
            y_goal = torch.where(start, torch.tensor([y_of(int(k)) for k in best_lane], dtype=torch.float64), y_goal)
            change_from = torch.where(start, t, change_from)
            lane_old = torch.where(start, lane, lane_old)
            lane = best_lane
        v_new = (v + acc * cfg.dt).clamp_min(0.0)
        x = x + 0.5 * (v + v_new) * cfg.dt
        v = v_new
    road_length = float(rec["x"].max()) + 300.0
    lanes, widths = straight_road(L, width, road_length)
    # The ego: the vehicle nearest the middle of the traffic at the start (a car, not a truck).
    cars = (length < 5).nonzero()[:, 0]
    ego = int(cars[(rec["x"][0, cars] - rec["x"][0].median()).abs().argmin()])
    tracks = [Track(x=rec["x"][:, n].clone(), y=rec["y"][:, n].clone(), yaw=rec["yaw"][:, n].clone(),
                    v=rec["v"][:, n].clone(), length=float(length[n]), width=float(width_v[n]))
              for n in range(N) if n != ego]
    s_end = float(rec["x"][int(round(cfg.duration / cfg.dt)), ego])
    return Scenario(
        lanes=lanes, widths=widths,
        ego=(float(rec["x"][0, ego]), float(rec["y"][0, ego]), float(rec["yaw"][0, ego]), float(rec["v"][0, ego])),
        horizon=steps - 1, dt=cfg.dt, tracks=tracks,
        goal_s=(s_end - 15.0, s_end + 15.0), goal_time=(0.0, cfg.duration + slack), ref_lane=L - 1,
    )
