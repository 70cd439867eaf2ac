"""Scenarios into a bank, and small builders: straight and curved roads, lane-following vehicles.

:func:`make_bank` pads :class:`~sadrl.scenarios.types.Scenario` objects into the simulator's
:class:`~sadrl.envs.bank.ScenarioBank`; every scenario source (the synthetic and naturalistic
generators, the CommonRoad conversion) goes through it. The builders make hand-built scenarios
for tests, examples and benchmarks.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sadrl.envs.bank import ScenarioBank
from sadrl.scenarios.types import Scenario, Track

__all__ = ["straight_road", "arc_road", "follow_lane", "make_bank", "bank_nbytes", "random_traffic_bank"]

INF = float("inf")


def straight_road(num_lanes: int, lane_width: float = 3.5, length: float = 1000.0, spacing: float = 5.0):
    """Parallel straight lanes along +x; lane 0 (leftmost) has the largest y, the rightmost y = 0.

    Returns:
        ``(lanes, widths)`` for :class:`Scenario`.
    """
    xs = torch.arange(0.0, length + 1e-6, spacing, dtype=torch.float64)
    lanes = [torch.stack((xs, torch.full_like(xs, (num_lanes - 1 - i) * lane_width)), -1) for i in range(num_lanes)]
    return lanes, [lane_width] * num_lanes


def arc_road(num_lanes: int, radius: float, angle: float, lane_width: float = 3.5, spacing: float = 5.0):
    """Concentric lanes of a left-hand curve about the origin, starting on the positive y-axis side.

    The rightmost lane has radius ``radius``; lanes to its left have smaller radii. Travel is
    counter-clockwise, starting at heading 0 from the point ``(0, -radius)``.

    Returns:
        ``(lanes, widths)`` for :class:`Scenario`.
    """
    lanes = []
    for i in range(num_lanes):
        r = radius - (num_lanes - 1 - i) * lane_width
        n = max(2, int(math.ceil(r * angle / spacing)) + 1)
        phi = torch.linspace(0.0, angle, n, dtype=torch.float64)
        lanes.append(torch.stack((r * torch.sin(phi), -r * torch.cos(phi)), -1))
    return lanes, [lane_width] * num_lanes


def follow_lane(lane: Tensor, s0: float, v: float | Tensor, steps: int, dt: float, **size) -> Track:
    """A vehicle driving along a centre line from arc length ``s0``, with speed ``v`` per step.

    Args:
        lane: ``(P, 2)`` centre line.
        s0: initial arc length [m].
        v: constant speed [m/s], or ``(steps,)`` speeds.
        steps: number of states.
        dt: time step [s].
        **size: ``length``, ``width``, ``start`` of the :class:`Track`.
    """
    lane = lane.to(torch.float64)
    seg = lane[1:] - lane[:-1]
    cum = torch.cat((torch.zeros(1, dtype=torch.float64), seg.norm(dim=-1).cumsum(0)))
    v = torch.as_tensor(v, dtype=torch.float64).expand(steps).clone()
    s = s0 + torch.cat((torch.zeros(1, dtype=torch.float64), (v[:-1] * dt).cumsum(0)))
    i = (torch.searchsorted(cum, s, right=True) - 1).clamp(0, len(seg) - 1)
    frac = ((s - cum[i]) / (cum[i + 1] - cum[i]))[:, None]
    xy = lane[i] + frac * seg[i]
    yaw = torch.atan2(seg[i, 1], seg[i, 0])
    return Track(x=xy[:, 0], y=xy[:, 1], yaw=yaw, v=v, **size)


def bank_nbytes(S: int, L: int, P: int, N: int, T: int, itemsize: int = 4) -> int:
    """Bytes of the tensors :func:`make_bank` allocates for these sizes, with floats of ``itemsize`` bytes.

    ``S`` scenarios, ``L`` lanes of ``P`` points, ``N`` vehicles (at least 1) over ``T`` steps
    (the longest horizon plus one); bools take 1 byte, longs 8.
    """
    N = max(N, 1)
    floats = S * (3 * L * P + 4 * N * T + 2 * N + 4 + 3 * 2 + 1)
    return floats * itemsize + S * (L * P + N * T + L) + 8 * 2 * S


def make_bank(scenarios: list[Scenario], dtype: torch.dtype = torch.float32) -> ScenarioBank:
    """Pad scenarios into one :class:`ScenarioBank` (not validated: call ``.validate()``)."""
    S = len(scenarios)
    L = max(len(sc.lanes) for sc in scenarios)
    P = max(len(lane) for sc in scenarios for lane in sc.lanes)
    N = max([len(sc.tracks) for sc in scenarios] + [1])
    T = max(sc.horizon + 1 for sc in scenarios)
    f = dict(dtype=dtype)
    lane_xy, lane_w = torch.zeros(S, L, P, 2, **f), torch.zeros(S, L, P, **f)
    lane_valid = torch.zeros(S, L, P, dtype=torch.bool)
    veh = {k: torch.zeros(S, N, T, **f) for k in ("x", "y", "yaw", "v")}
    veh_valid = torch.zeros(S, N, T, dtype=torch.bool)
    veh_l, veh_w = torch.zeros(S, N, **f), torch.zeros(S, N, **f)
    goal_lanes = torch.zeros(S, L, dtype=torch.bool)

    def interval(x):
        return (-INF, INF) if x is None else x

    for k, sc in enumerate(scenarios):
        for j, (lane, w) in enumerate(zip(sc.lanes, sc.widths)):
            lane_xy[k, j, : len(lane)] = lane.to(dtype)
            lane_w[k, j, : len(lane)] = torch.as_tensor(w, dtype=dtype)
            lane_valid[k, j, : len(lane)] = True
        for j, tr in enumerate(sc.tracks):
            n = min(len(tr.x), T - tr.start)
            for name in ("x", "y", "yaw", "v"):
                veh[name][k, j, tr.start : tr.start + n] = getattr(tr, name)[:n].to(dtype)
            veh_valid[k, j, tr.start : tr.start + n] = True
            veh_l[k, j], veh_w[k, j] = tr.length, tr.width
        goal_lanes[k, : len(sc.lanes)] = True if sc.goal_lanes is None else False
        if sc.goal_lanes is not None:
            goal_lanes[k, sc.goal_lanes] = True
    col = lambda vals, dt=dtype: torch.tensor(vals, dtype=dt)  # noqa: E731
    return ScenarioBank(
        lane_xy=lane_xy, lane_width=lane_w, lane_valid=lane_valid,
        ref_lane=col([sc.ref_lane for sc in scenarios], torch.long),
        veh_x=veh["x"], veh_y=veh["y"], veh_yaw=veh["yaw"], veh_v=veh["v"], veh_valid=veh_valid,
        veh_length=veh_l, veh_width=veh_w,
        ego_x=col([sc.ego[0] for sc in scenarios]), ego_y=col([sc.ego[1] for sc in scenarios]),
        ego_yaw=col([sc.ego[2] for sc in scenarios]), ego_v=col([sc.ego[3] for sc in scenarios]),
        goal_s=col([interval(sc.goal_s) for sc in scenarios]),
        goal_lanes=goal_lanes,
        goal_time=col([interval(sc.goal_time) for sc in scenarios]),
        goal_speed=col([interval(sc.goal_speed) for sc in scenarios]),
        horizon=col([sc.horizon for sc in scenarios], torch.long),
        dt=col([sc.dt for sc in scenarios]),
        batch_size=[S],
    )


def random_traffic_bank(
    num_scenarios: int,
    num_vehicles: int = 24,
    num_lanes: int = 3,
    horizon: int = 200,
    dt: float = 0.1,
    seed: int = 0,
) -> ScenarioBank:
    """Straight roads with lane-keeping traffic at a constant speed per lane (no overlaps).

    For benchmarks and tests: each lane's vehicles share one speed (so they never collide
    with each other), spaced at random gaps; the ego starts in a free gap of a random lane,
    and the goal is a 50 m stretch of road that keeping the start speed reaches at 60 % of
    the horizon.
    """
    gen = torch.Generator().manual_seed(seed)

    def u(lo, hi):
        return lo + (hi - lo) * torch.rand((), generator=gen, dtype=torch.float64).item()

    scenarios = []
    for _ in range(num_scenarios):
        speeds = [u(20.0, 35.0) for _ in range(num_lanes)]
        length = 60.0 + max(speeds) * horizon * dt * 1.6 + 200.0
        lanes, widths = straight_road(num_lanes, 3.5, length)
        ego_lane = int(torch.randint(0, num_lanes, (), generator=gen))
        ego_s = 100.0
        per_lane = [num_vehicles // num_lanes + (1 if j < num_vehicles % num_lanes else 0) for j in range(num_lanes)]
        tracks = []
        for j in range(num_lanes):
            s = 0.0 + u(0, 10)
            for _ in range(per_lane[j]):
                if j == ego_lane and abs(s - ego_s) < 15.0:
                    s = ego_s + 15.0 + u(0, 10)
                tracks.append(follow_lane(lanes[j], s, speeds[j], horizon + 1, dt, length=u(4.0, 5.0), width=1.8))
                s += u(15.0, 40.0)
        ego_v = speeds[ego_lane]
        goal_start = ego_s + ego_v * 0.6 * horizon * dt  # reached at 60 % of the horizon at constant speed
        scenarios.append(Scenario(
            lanes=lanes, widths=widths, ego=(ego_s, float(lanes[ego_lane][0, 1]), 0.0, ego_v),
            horizon=horizon, dt=dt, tracks=tracks, goal_s=(goal_start, goal_start + 50.0),
            goal_time=(0.0, horizon * dt), ref_lane=num_lanes - 1,
        ))
    return make_bank(scenarios)
