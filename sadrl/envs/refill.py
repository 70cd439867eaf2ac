"""Rows of a running env's bank replaced by new scenarios, and what the env derived from them recomputed.

A scenario source (:attr:`HighwayEnv.source <sadrl.envs.highway.HighwayEnv>`) writes fresh
scenarios into the rows of the sub-envs it resets. The bank's padded sizes stay, so do the
tensors' shapes (and a compiled step); :func:`widen` first makes the per-step searches
independent of the bank's contents.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import Tensor

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.road import Road, track_lane_coordinates
from sadrl.envs.traffic import build_traffic_index

__all__ = ["widen", "refill"]


def widen(env) -> None:
    """Let ``env`` take any scenario of its bank's padded sizes at :func:`refill`.

    Every vehicle becomes a collision candidate and every lane's order holds up to all ``N``
    vehicles, instead of the most that the bank's first contents needed. Call it before the
    first step (a compiled step reads these sizes when it compiles).
    """
    index, N = env._traffic, env.bank.num_vehicles
    pad = N - index.lane_s.shape[1]
    env._traffic = dataclasses.replace(
        index, window=N, lane_s=torch.nn.functional.pad(index.lane_s, (0, pad), value=math.inf),
        lane_order=torch.nn.functional.pad(index.lane_order, (0, pad)))


def refill(env, rows: Tensor, new: ScenarioBank) -> None:
    """Write the scenarios ``new`` into ``env``'s bank at ``rows`` (long, ``(len(new),)``), in place.

    ``new`` has the bank's padded sizes; the road, the other vehicles' lane coordinates and order,
    and the start states of those rows are recomputed, the rest of the bank is untouched.
    """
    bank, S = env.bank, env.bank.batch_size[0]
    new = new.to(env.device)
    for field in dataclasses.fields(ScenarioBank):
        getattr(bank, field.name)[rows] = getattr(new, field.name).to(getattr(bank, field.name).dtype)
    n, L, P, N, T = len(rows), bank.num_lanes, bank.lane_xy.shape[2], bank.num_vehicles, bank.num_steps
    road = Road.from_lanes(new.lane_xy, new.lane_width, new.lane_valid)
    seg_len = road.min_segment_length()
    if math.ceil(env.config.vehicle.v_max * float(new.dt.max()) / seg_len) > len(env._window_centre) // 2:
        raise ValueError(f"refill: a segment of {seg_len:.3g} m, shorter than the env's first scenarios' allow")
    env._road.segments.view(S, L * P, -1)[rows] = road.segments.view(n, L * P, -1)
    env._road.num_points[rows] = road.num_points
    env._lane_length[rows] = road.lane_length()
    fastest = float(new.veh_v.masked_fill(~new.veh_valid, 0).abs().max())
    k_veh = math.ceil(max(fastest, 1.0) * 1.25 * float(new.dt.max()) / seg_len) + 1
    s, d, lane = track_lane_coordinates(road, new.ref_lane, new.veh_x, new.veh_y, new.veh_valid, k_veh)
    vp = env.config.vehicle
    index = build_traffic_index(new.veh_x, new.veh_y, new.veh_yaw, new.veh_v, new.veh_valid, new.veh_length,
                                new.veh_width, s, d, lane, L, 0.5 * math.hypot(vp.length, vp.width))
    mine = env._traffic
    for field, value in zip(mine.vehicles, index.vehicles):  # (S * T * N,) each
        field.view(S, T * N)[rows] = value.view(n, T * N)
    mine.s_sorted.view(S, T, N)[rows] = index.s_sorted.view(n, T, N)
    mine.order.view(S, T, N)[rows] = index.order.view(n, T, N)
    M = index.lane_s.shape[1]
    mine.lane_s.view(S, T * L, N)[rows] = torch.nn.functional.pad(index.lane_s, (0, N - M), value=math.inf).view(
        n, T * L, N)
    mine.lane_order.view(S, T * L, N)[rows] = torch.nn.functional.pad(index.lane_order, (0, N - M)).view(n, T * L, N)
    ego0, hint0, obs0 = env._starts(rows)
    for field, value in zip(env._ego0, ego0):
        field[rows] = value
    env._hint0[rows] = hint0
    for key, value in obs0.items():
        env._obs0[key][rows] = value
