"""Other vehicles, indexed for the step: their named states and, per step, orderings along the road.

Other vehicles replay their recordings, so everything about them is computed once from the
bank: their lane coordinates and, for every scenario and step, their order along the road
(``s``), overall and per lane. A step then looks at a few candidates instead of all ``N``:
the lead and follower of each lane are next to the ego's position in that lane's order, and
every vehicle that can touch the ego lies within ``K`` places of it in the overall order,
``K`` computed from the bank so that none is missed.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import torch
from torch import Tensor

from sadrl.envs.road import cached_result, tensors_key
from sadrl.envs.state import TrafficState

__all__ = ["TrafficIndex", "build_traffic_index", "cached_traffic_index", "vehicle_states", "collision_candidates",
           "lane_neighbors", "lane_neighbors_with", "recorded_motion"]

#: Recent results of :func:`build_traffic_index`, keyed by the tensors they came from.
_INDEXES: OrderedDict = OrderedDict()
_INDEXES_SIZE = 2


@dataclass(frozen=True)
class TrafficIndex:
    """The other vehicles of a bank, for gathers; ``S`` scenarios, ``T`` steps, ``N`` vehicles.

    Attributes:
        vehicles: every vehicle at every step, each field ``(S * T * N,)`` (float32, ``valid``
            bool, ``lane`` long); vehicle ``n`` of scenario ``s`` at step ``t`` is entry
            ``(s * T + t) * N + n``.
        s_sorted: ``(S * T, N)`` ``s`` of the vehicles present at each step in increasing
            order, ``inf`` after the last present one.
        order: ``(S * T, N)`` long, the vehicle of each entry of ``s_sorted``.
        lane_s: ``(S * T * L, M)`` the same per lane (``M`` the most vehicles any lane holds).
        lane_order: ``(S * T * L, M)`` long.
        window: ``K``, the most vehicles within ``reach`` metres ahead of any vehicle.
        reach: largest ``|s_ego - s_vehicle|`` at which the two can touch [m].
        N, T, L: sizes.
    """

    vehicles: TrafficState
    s_sorted: Tensor
    order: Tensor
    lane_s: Tensor
    lane_order: Tensor
    window: int
    reach: float
    N: int
    T: int
    L: int


def _sorted(s: Tensor, keep: Tensor) -> tuple[Tensor, Tensor]:
    key = torch.where(keep, s, torch.inf)
    key, order = key.sort(dim=-1, stable=True)
    return key, order


def build_traffic_index(
    x: Tensor, y: Tensor, yaw: Tensor, v: Tensor, valid: Tensor, length: Tensor, width: Tensor,
    s: Tensor, d: Tensor, lane: Tensor, num_lanes: int, ego_radius: float,
) -> TrafficIndex:
    """Index other vehicles given in ``(S, N, T)`` (sizes ``(S, N)``) with their lane coordinates.

    Args:
        x, y, yaw, v, valid: ``(S, N, T)`` states and presence.
        length, width: ``(S, N)`` sizes [m].
        s, d: ``(S, N, T)`` arc length and lateral offset along the reference line [m].
        lane: ``(S, N, T)`` long lane index (-1 off every lane).
        num_lanes: ``L``.
        ego_radius: half the ego's diagonal [m].
    """
    S, N, T = x.shape

    def step_major(f: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
        # Layout (S, T, N): the vehicles of one scenario at one step are contiguous.
        return f.expand(S, N, T).to(dtype).transpose(1, 2).contiguous()

    # (S, T, N), contiguous: the sort and the per-lane orders below read them along N.
    s_t, valid_t, lane_t = step_major(s), step_major(valid, torch.bool), step_major(lane, torch.long)
    flat = lambda f, dtype=torch.float32: step_major(f, dtype).reshape(S * T * N)  # noqa: E731
    vehicles = TrafficState(
        x=flat(x), y=flat(y), cos_yaw=flat(torch.cos(yaw)), sin_yaw=flat(torch.sin(yaw)), v=flat(v),
        length=flat(length[..., None]), width=flat(width[..., None]), valid=valid_t.reshape(S * T * N),
        s=s_t.reshape(S * T * N), d=flat(d), lane=lane_t.reshape(S * T * N))
    s_sorted, order = _sorted(s_t, valid_t)
    # Two boxes touch only if their centres are within the sum of their half diagonals;
    # along the reference line that distance may stretch by the curvature (margin 25 %, +1 m).
    veh_radius = 0.5 * float(torch.hypot(length, width).masked_fill(~valid.any(-1), 0).max()) if N else 0.0
    reach = 1.25 * (ego_radius + veh_radius) + 1.0
    window = _window(s_sorted, reach)
    lane_s, lane_order = _lane_orders(s_t, valid_t, lane_t, order, num_lanes)
    M = lane_s.shape[-1]
    return TrafficIndex(
        vehicles=vehicles, s_sorted=s_sorted.reshape(S * T, N).float().contiguous(),
        order=order.reshape(S * T, N).contiguous(),
        lane_s=lane_s.reshape(S * T * num_lanes, M), lane_order=lane_order.reshape(S * T * num_lanes, M),
        window=window, reach=reach, N=N, T=T, L=num_lanes,
    )


def _window(s_sorted: Tensor, reach: float) -> int:
    """``K``: the most vehicles from any present vehicle (itself included) to ``reach`` metres ahead of it,
    in rows of ``s`` sorted along the road (``inf`` where none): one more than the farthest place ``k``
    ahead of a present vehicle that lies within reach of it (within reach at ``k`` places, within reach
    at every nearer place too, the rows being sorted)."""
    limit = s_sorted + reach
    present = torch.isfinite(s_sorted)

    def within(k: int) -> bool:  # some present vehicle has the one k places ahead within reach
        return bool((present[..., :-k] & (s_sorted[..., k:] <= limit[..., :-k])).any())

    low, high = 0, s_sorted.shape[-1]  # within(low) holds (0: trivially), within(high) does not
    while high - low > 1:  # within(k) holds for every k below the farthest: bisect
        mid = (low + high) // 2
        low, high = (mid, high) if within(mid) else (low, mid)
    return low + 1


#: Scenarios whose per-lane orders are made together: bounds the temporaries of a large bank.
_CHUNK = 64


def _lane_orders(s: Tensor, valid: Tensor, lane: Tensor, order: Tensor, num_lanes: int) -> tuple[Tensor, Tensor]:
    """``(S, T, L, M)`` float32 and long: what ``_sorted(s, valid & (lane == j))`` gives for each lane
    ``j``, cut to ``M`` places, the most vehicles any lane holds at any step.

    Read from the overall order (``order``, the stable sort of all present vehicles along ``s``)
    instead of sorting once per lane: the vehicles of lane ``j`` in the overall order are in the
    lane's own stable order, and the places after them hold, as a stable sort of ``inf`` keys
    does, every other vehicle in index order. Inputs ``(S, T, N)``; made ``_CHUNK`` scenarios at a time.
    """
    S, T, N = s.shape
    dev, L = s.device, num_lanes
    lanes = torch.arange(L, device=dev)[:, None]

    def mine(sl: slice) -> Tensor:  # (n, T, L, N): each lane's vehicles, in index order
        return (valid[sl] & torch.isfinite(s[sl]))[:, :, None, :] & (lane[sl][:, :, None, :] == lanes)

    M = max([1] + [int(mine(slice(a, a + _CHUNK)).sum(-1).max()) for a in range(0, S, _CHUNK)]) if T else 1
    lane_s = torch.empty((S, T, L, M), dtype=torch.float32, device=dev)
    lane_order = torch.empty((S, T, L, M), dtype=torch.long, device=dev)
    index = torch.arange(N, device=dev)
    for a in range(0, S, _CHUNK):
        sl = slice(a, min(S, a + _CHUNK))
        o = order[sl][:, :, None, :].expand(-1, -1, L, -1)
        in_lane = mine(sl)
        at_place = in_lane.gather(-1, o)  # each lane's vehicles, in the overall order
        count = at_place.sum(-1, keepdim=True)
        rank = torch.where(at_place, at_place.cumsum(-1) - 1, N)  # N: a place past the end, dropped
        others = torch.where(in_lane, N, count + (~in_lane).cumsum(-1) - 1)
        shape = (*o.shape[:-1], N + 1)
        ids = torch.zeros(shape, dtype=torch.long, device=dev)
        ids.scatter_(-1, rank, o).scatter_(-1, others, index.expand_as(o))
        keys = torch.full(shape, torch.inf, dtype=torch.float32, device=dev)
        keys.scatter_(-1, rank, s[sl].gather(-1, order[sl]).float()[:, :, None, :].expand(-1, -1, L, -1))
        lane_s[sl], lane_order[sl] = keys[..., :M], ids[..., :M]
    return lane_s, lane_order


def cached_traffic_index(*tensors: Tensor, num_lanes: int, ego_radius: float) -> TrafficIndex:
    """:func:`build_traffic_index` of ``tensors`` (its tensor arguments in order), reused when the
    same tensors come again: envs built one after another on one bank (the scenario checks build
    several) index its vehicles once. The key is :func:`~sadrl.envs.road.tensors_key` of the tensors."""
    return cached_result(_INDEXES, tensors, tensors_key(tensors) + (num_lanes, ego_radius),
                         lambda: build_traffic_index(*tensors, num_lanes=num_lanes, ego_radius=ego_radius), _INDEXES_SIZE)


def vehicle_states(index: TrafficIndex, step_row: Tensor, vehicle: Tensor) -> TrafficState:
    """States of vehicles ``(B, K)`` at the scenario steps ``step_row = s * T + t`` ``(B,)``, fields ``(B, K)``."""
    entry = step_row[:, None] * index.N + vehicle
    return TrafficState(*(f[entry] for f in index.vehicles))


def collision_candidates(index: TrafficIndex, step_row: Tensor, ego_s: Tensor,
                         return_ids: bool = False) -> TrafficState | tuple[TrafficState, Tensor]:
    """Vehicles that may touch the ego: ``2 K`` around its place in the order along the road.

    Returns:
        Their states, fields ``(B, 2 K)`` (absent candidates have ``valid`` False), and with
        ``return_ids`` their vehicle indices ``(B, 2 K)`` too.
    """
    K, N = index.window, index.N
    s_row = index.s_sorted[step_row]  # (B, N)
    place = (s_row < ego_s[:, None]).sum(-1, keepdim=True)  # vehicles behind the ego
    pos = place + torch.arange(-K, K, device=ego_s.device)  # (B, 2K)
    inside = (pos >= 0) & (pos < N)
    pos = pos.clamp(0, N - 1)
    present = inside & torch.isfinite(s_row.gather(1, pos))
    vehicle = index.order[step_row].gather(1, pos)
    cand = vehicle_states(index, step_row, vehicle)
    cand = cand._replace(valid=cand.valid & present)
    return (cand, vehicle) if return_ids else cand


def _lane_places(index: TrafficIndex, step_row: Tensor, ego_s: Tensor, ego_lane: Tensor,
                 offsets: tuple[int, ...]) -> tuple[Tensor, Tensor]:
    """The vehicles at ``offsets`` from the ego's place in the orders of the left, own and right
    lane (0: the lead, -1: the follower, 1 and -2 the next ones out): ``(B, 3, len(offsets))``
    vehicle indices and whether each is there."""
    L, M = index.L, index.lane_s.shape[1]
    lanes = ego_lane[:, None] + torch.arange(-1, 2, device=ego_s.device)  # (B, 3)
    lane_ok = (lanes >= 0) & (lanes < L)
    r = step_row[:, None] * L + lanes.clamp(0, L - 1)  # (B, 3)
    s_rows = index.lane_s[r]  # (B, 3, M)
    place = (s_rows < ego_s[:, None, None]).sum(-1, keepdim=True)  # (B, 3, 1)
    pos = torch.cat([place + k for k in offsets], dim=-1)
    ok = lane_ok[..., None] & (pos >= 0) & (pos < M)
    pos = pos.clamp(0, M - 1)
    present = ok & torch.isfinite(s_rows.gather(2, pos))
    return index.lane_order[r].gather(2, pos), present


def lane_neighbors(index: TrafficIndex, step_row: Tensor, ego_s: Tensor, ego_lane: Tensor,
                   return_ids: bool = False) -> tuple[TrafficState, Tensor] | tuple[TrafficState, Tensor, Tensor]:
    """Lead and follower in the left, own and right lane (see ``NEIGHBOR_SLOTS``).

    The lead of a lane is the first vehicle in it with ``s >= s_ego``, the follower the last
    with ``s < s_ego``.

    Returns:
        ``(vehicles, present)``: their states, fields ``(B, 6)``, and ``(B, 6)`` bool; with
        ``return_ids`` also their vehicle indices ``(B, 6)`` long (meaningless where absent).
    """
    vehicle, present = _lane_places(index, step_row, ego_s, ego_lane, (0, -1))
    vehicle = vehicle.reshape(-1, 6)
    out = vehicle_states(index, step_row, vehicle), present.reshape(-1, 6)
    return (*out, vehicle) if return_ids else out


def recorded_motion(index: TrafficIndex, scen: Tensor, t: Tensor, vehicle: Tensor,
                    dt: Tensor) -> tuple[Tensor, Tensor]:
    """Acceleration and lateral speed of recorded vehicles ``(B, K)`` at step ``t`` ``(B,)``.

    Backward differences over the step that ends at ``t`` (``dv / dt`` and ``dd / dt``, ``d``
    the lateral offset from the reference lane); at step 0, and past the recording's end, the
    difference over its first, and last, step. Zero where the vehicle is absent at either end.

    Args:
        scen: ``(B,)`` long scenario of each row; ``dt`` ``(B,)`` its step [s].

    Returns:
        ``(acceleration [m/s^2], lateral_speed [m/s])``, ``(B, K)`` each.
    """
    if index.T < 2:
        zero = torch.zeros(vehicle.shape, device=vehicle.device)
        return zero, zero.clone()
    hi = t.clamp(1, index.T - 1)
    now = vehicle_states(index, scen * index.T + hi, vehicle)
    before = vehicle_states(index, scen * index.T + hi - 1, vehicle)
    both = now.valid & before.valid
    zero = torch.zeros_like(now.v)
    return (torch.where(both, (now.v - before.v) / dt[:, None], zero),
            torch.where(both, (now.d - before.d) / dt[:, None], zero))


def lane_neighbors_with(index: TrafficIndex, step_row: Tensor, ego_s: Tensor, ego_lane: Tensor,
                        moved: TrafficState, moved_id: Tensor) -> tuple[TrafficState, Tensor, Tensor]:
    """:func:`lane_neighbors` where the vehicles ``moved_id`` ``(B, R)`` (-1: none) are not where
    their recordings put them but at ``moved`` (fields ``(B, R)``).

    The recorded places give two candidates each way per lane (so that one moved vehicle
    does not hide the next), the moved vehicles join them in their lanes, and the nearest
    ahead and behind fill each lane's slots.

    Returns:
        ``(vehicles, present, vehicle_id)``, fields and both ``(B, 6)``.
    """
    B, R = moved_id.shape
    vehicle, present = _lane_places(index, step_row, ego_s, ego_lane, (0, 1, -1, -2))  # (B, 3, 4)
    rec = vehicle_states(index, step_row, vehicle.reshape(B, 12))
    present = present & ~(vehicle[..., None] == moved_id[:, None, None, :]).any(-1)
    lanes = ego_lane[:, None] + torch.arange(-1, 2, device=ego_s.device)  # (B, 3)
    moved_ok = (moved.valid & (moved.lane >= 0))[:, None, :] & (moved.lane[:, None, :] == lanes[:, :, None])
    cand = TrafficState(*(torch.cat((a.reshape(B, 3, 4), b[:, None, :].expand(B, 3, R)), dim=-1)
                          for a, b in zip(rec, moved)))
    ids = torch.cat((vehicle, moved_id[:, None, :].expand(B, 3, R)), dim=-1)
    ok = torch.cat((present, moved_ok), dim=-1)  # (B, 3, 4 + R)
    ahead = cand.s >= ego_s[:, None, None]
    lead_key = torch.where(ok & ahead, cand.s, torch.inf)
    follow_key = torch.where(ok & ~ahead, cand.s, -torch.inf)
    lead, follow = lead_key.argmin(-1, keepdim=True), follow_key.argmax(-1, keepdim=True)
    pick = torch.cat((lead, follow), dim=-1)  # (B, 3, 2): lead, follower per lane
    there = torch.cat((torch.isfinite(lead_key.gather(2, lead)), torch.isfinite(follow_key.gather(2, follow))), -1)
    slots = TrafficState(*(f.gather(2, pick).reshape(B, 6) for f in cand))
    return slots, there.reshape(B, 6), ids.gather(2, pick).reshape(B, 6)
