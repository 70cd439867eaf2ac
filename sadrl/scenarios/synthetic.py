"""Synthetic critical highway scenarios after UN Regulation 157 (ALKS): types A, B and cut-out.

Each generator draws its parameters from the documented ranges of :class:`SyntheticConfig`
(straight roads of 2 to 4 lanes, ego 60 to 130 km/h) and returns a
:class:`~sadrl.scenarios.types.Scenario`:

- **A** (lead brakes): a lead vehicle in the ego lane at a time headway of 1.0 to 2.5 s brakes
  at 2 to 9.8 m/s^2, to a standstill or to a lower speed.
- **B** (cut-in): a vehicle in an adjacent lane, slower or at a similar speed, cuts in 0 to 60 m
  ahead of the ego with a lateral speed of 0.5 to 3 m/s, then brakes.
- **Cut-out**: a lead vehicle 2 s ahead leaves the lane (lateral speed 0.5 to 3 m/s) and reveals
  a stopped or hard-braking vehicle 10 to 100 m ahead of it at the moment it has left.

Background traffic drives at constant speeds in the other lanes (``density`` vehicles per km and
lane), so that a lane change is sometimes blocked. The goal is a 50 m stretch of road that the
ego reaches at its initial speed after 80 % of the horizon, within the horizon: braking to a stop
is not a success. Lane changes of other vehicles follow a lateral speed that rises from 0 to
the drawn lateral speed and back (a raised cosine), so heading and yaw rate stay continuous.

Ranges follow UN R157 (ECE/TRANS/WP.29/2020/81), Annex 5 section 4 (test scenarios: lead vehicle
deceleration, cut-in with lateral speeds up to 3 m/s and longitudinal gaps, cut-out revealing a
stationary obstacle) and the ALKS test catalogues built on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from sadrl.scenarios.builders import straight_road
from sadrl.scenarios.types import Scenario, Track
from sadrl.scenarios.verify import overlap_matrix

__all__ = ["SyntheticConfig", "MILD", "generate", "TYPES"]

TYPES = ("A", "B", "cutout")
KMH = 1 / 3.6


@dataclass(frozen=True)
class SyntheticConfig:
    """Parameter ranges of the synthetic scenarios (``(low, high)``, drawn uniformly).

    Attributes:
        num_lanes: lanes per road (inclusive integer range).
        lane_width: [m].
        ego_speed: ego initial speed [m/s] (60 to 130 km/h).
        headway_a: type A time headway to the lead [s].
        decel_a: type A lead deceleration [m/s^2].
        brake_start: time at which the braking (A), cut-in (B) or cut-out starts [s].
        final_speed_share: share of the initial speed kept by a vehicle that does not stop.
        p_standstill: probability that a braking vehicle brakes to a standstill.
        cut_in_gap: type B gap ahead of the ego where the cut-in ends [m].
        cut_in_speed_share: type B cutting vehicle's speed as a share of the ego's.
        decel_b: type B deceleration after the cut-in [m/s^2].
        lateral_speed: lateral speed of cut-ins and cut-outs [m/s].
        reveal_gap: cut-out distance from the leaving lead to the revealed vehicle [m].
        decel_reveal: deceleration of a revealed vehicle that is not stopped [m/s^2].
        density: background vehicles per km and lane.
        time_after_event: the episode lasts this long after the critical event starts (the
            braking in A, the end of the cut-in in B, the reveal in cut-out) [s].
        dt: time step [s].
    """

    num_lanes: tuple[int, int] = (2, 4)
    lane_width: tuple[float, float] = (3.5, 3.75)
    ego_speed: tuple[float, float] = (60 * KMH, 130 * KMH)
    headway_a: tuple[float, float] = (1.0, 2.5)
    decel_a: tuple[float, float] = (2.0, 9.8)
    brake_start: tuple[float, float] = (1.0, 3.0)
    final_speed_share: tuple[float, float] = (0.0, 0.5)
    p_standstill: float = 0.5
    cut_in_gap: tuple[float, float] = (0.0, 60.0)
    cut_in_speed_share: tuple[float, float] = (0.5, 1.0)
    decel_b: tuple[float, float] = (2.0, 6.0)
    lateral_speed: tuple[float, float] = (0.5, 3.0)
    reveal_gap: tuple[float, float] = (10.0, 100.0)
    decel_reveal: tuple[float, float] = (6.0, 9.8)
    density: float = 12.0
    time_after_event: float = 12.0
    dt: float = 0.1


#: Mild variants of the three types, for sets "with easy scenarios" (WES): the lead brakes
#: gently to a speed it keeps, a cut-in ends far ahead and barely brakes, a cut-out reveals a
#: gently braking vehicle far ahead. "Maintain" survives most of them; a WES set keeps only
#: those it solves.
MILD = SyntheticConfig(headway_a=(2.0, 3.5), decel_a=(0.5, 2.0), final_speed_share=(0.75, 0.95), p_standstill=0.0,
                       cut_in_gap=(40.0, 80.0), cut_in_speed_share=(0.9, 1.0), decel_b=(0.3, 1.0),
                       reveal_gap=(80.0, 150.0), decel_reveal=(0.3, 1.0))


class _Draw:
    def __init__(self, gen: torch.Generator):
        self.gen = gen

    def u(self, lo_hi: tuple[float, float]) -> float:
        lo, hi = lo_hi
        return lo + (hi - lo) * torch.rand((), generator=self.gen, dtype=torch.float64).item()

    def i(self, lo: int, hi: int) -> int:
        return int(torch.randint(lo, hi + 1, (), generator=self.gen))

    def p(self, prob: float) -> bool:
        return torch.rand((), generator=self.gen).item() < prob


def _track(x0: float, speeds: torch.Tensor, lateral: torch.Tensor, dt: float, length=4.5, width=1.8) -> Track:
    """A vehicle driving along +x with per-step speeds and lateral positions."""
    x = x0 + torch.cat((torch.zeros(1, dtype=torch.float64), torch.cumsum(0.5 * (speeds[1:] + speeds[:-1]) * dt, 0)))
    vy = torch.gradient(lateral, spacing=dt)[0]
    yaw = torch.atan2(vy, speeds.clamp_min(0.1))
    return Track(x=x, y=lateral.clone(), yaw=yaw, v=torch.sqrt(speeds**2 + vy**2), length=length, width=width)


def _braking_speeds(v0: float, decel: float, t_start: float, v_final: float, steps: int, dt: float) -> torch.Tensor:
    t = torch.arange(steps, dtype=torch.float64) * dt
    return torch.clamp(v0 - decel * (t - t_start).clamp_min(0.0), min=v_final)


def _change_duration(distance: float, lateral_speed: float) -> float:
    """Duration of a lane change of ``distance`` metres whose peak lateral speed is ``lateral_speed``."""
    return 2.0 * distance / lateral_speed


def _lane_change(y_from: float, y_to: float, t_start: float, lateral_speed: float, steps: int, dt: float):
    """Lateral positions from one lane centre to the other.

    The lateral speed rises from 0 to ``lateral_speed`` and back to 0 (a raised cosine), so that
    heading and yaw rate stay continuous.
    """
    t = torch.arange(steps, dtype=torch.float64) * dt
    duration = _change_duration(abs(y_to - y_from), lateral_speed)
    tau = ((t - t_start) / duration).clamp(0.0, 1.0)
    return y_from + (y_to - y_from) * (tau - torch.sin(2 * math.pi * tau) / (2 * math.pi))


def generate(kind: Literal["A", "B", "cutout"], gen: torch.Generator, config: SyntheticConfig | None = None) -> Scenario:
    """One synthetic scenario of type ``kind`` (see the module docstring), drawn with ``gen``.

    Background vehicles are placed so that none overlaps another vehicle at any step; the
    scenario-defining vehicles are drawn first.
    """
    if kind not in TYPES:
        raise ValueError(f"generate: kind {kind!r}, expected one of {TYPES}")
    cfg = config or SyntheticConfig()
    d = _Draw(gen)
    dt = cfg.dt
    num_lanes, width = d.i(*cfg.num_lanes), d.u(cfg.lane_width)
    v0 = d.u(cfg.ego_speed)
    ego_lane = d.i(0, num_lanes - 1)
    t0 = d.u(cfg.brake_start)
    x0 = 100.0
    # The lane a cut-in comes from or a cut-out goes to, and when the critical event starts.
    sides = [k for k in (ego_lane - 1, ego_lane + 1) if 0 <= k < num_lanes]
    side = sides[d.i(0, len(sides) - 1)]
    lat_v = d.u(cfg.lateral_speed)
    t_change = _change_duration(width, lat_v)
    t_event = t0 if kind == "A" else t0 + t_change
    steps = int(round((t_event + cfg.time_after_event) / dt)) + 1
    horizon = (steps - 1) * dt  # on the time grid
    length = x0 + v0 * horizon * 1.3 + 300.0
    lanes, widths = straight_road(num_lanes, width, length)
    y_of = [float(lane[0, 1]) for lane in lanes]
    flat = lambda y: torch.full((steps,), y, dtype=torch.float64)  # noqa: E731

    def final_speed(v):
        return 0.0 if d.p(cfg.p_standstill) else v * d.u(cfg.final_speed_share)

    actors: list[Track] = []
    if kind == "A":
        headway = d.u(cfg.headway_a)
        speeds = _braking_speeds(v0, d.u(cfg.decel_a), t0, final_speed(v0), steps, dt)
        actors.append(_track(x0 + 4.5 + headway * v0, speeds, flat(y_of[ego_lane]), dt))
    elif kind == "B":
        v_cut = v0 * d.u(cfg.cut_in_speed_share)
        gap = d.u(cfg.cut_in_gap)
        # Where the cut-in ends, the vehicle is `gap` metres ahead of the ego (at its speed).
        x_start = x0 + 4.5 + gap + (v0 - v_cut) * t_event
        speeds = _braking_speeds(v_cut, d.u(cfg.decel_b), t_event, final_speed(v_cut), steps, dt)
        actors.append(_track(x_start, speeds, _lane_change(y_of[side], y_of[ego_lane], t0, lat_v, steps, dt), dt))
    else:  # cut-out
        x_lead = x0 + 4.5 + 2.0 * v0
        actors.append(_track(x_lead, torch.full((steps,), v0, dtype=torch.float64),
                             _lane_change(y_of[ego_lane], y_of[side], t0, lat_v, steps, dt), dt))
        # The revealed vehicle is `reveal_gap` ahead of the lead when the lead has left the lane.
        x_rev = x_lead + v0 * t_event + 4.5 + d.u(cfg.reveal_gap)
        if d.p(cfg.p_standstill):
            speeds = torch.zeros(steps, dtype=torch.float64)
        else:  # drives at the ego's speed until revealed, then brakes hard to a stop
            x_rev -= v0 * t_event
            speeds = _braking_speeds(v0, d.u(cfg.decel_reveal), t_event, 0.0, steps, dt)
        actors.append(_track(x_rev, speeds, flat(y_of[ego_lane]), dt))

    # Background traffic in the other lanes, at constant speeds, never overlapping anything.
    background: list[Track] = []
    spacing = 1000.0 / cfg.density
    for lane in range(num_lanes):
        if lane == ego_lane:
            continue
        v_lane = v0 * d.u((0.8, 1.1))
        x = d.u((0.0, spacing))
        while x < x0 + 0.6 * length:
            cand = _track(x, torch.full((steps,), v_lane, dtype=torch.float64), flat(y_of[lane]), dt,
                          length=d.u((4.0, 5.0)))
            near_ego = abs(x - x0) < 12.0
            if not near_ego and not overlap_matrix([cand], actors + background).any():
                background.append(cand)
            x += spacing * d.u((0.5, 1.5))
    goal_start = x0 + 0.8 * v0 * horizon
    return Scenario(
        lanes=lanes, widths=widths, ego=(x0, y_of[ego_lane], 0.0, v0), horizon=steps - 1, dt=dt,
        tracks=actors + background, goal_s=(goal_start, goal_start + 50.0), goal_time=(0.0, horizon),
        ref_lane=num_lanes - 1,
    )
