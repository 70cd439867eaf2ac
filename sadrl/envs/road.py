"""Lanes as centre-line polylines: arc length, and batched projection of points onto them.

The hot path projects a few points (the ego's centre and corners) onto a small window of
candidate segments around a hint carried from the previous step; the same function, fed
with the segments around the nearest vertex, projects arbitrary points (other vehicles'
trajectories, the ego's initial state).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.geometry import project_to_segments, wrap_angle

__all__ = ["Road", "LaneProjection", "LANE_SEAM", "project_onto_lanes", "offsets_on_lanes", "nearest_segments",
           "project_points", "track_lane_coordinates", "tracking_window", "cached_lane_coordinates", "bank_lane_coordinates",
           "remember_lane_coordinates", "bank_road", "tensors_key", "cached_result"]

# Columns of Road.segments.
_AX, _AY, _UX, _UY, _LEN, _S0, _W0, _W1, _HEAD, _CURV = range(10)
_NCOL = 10


@dataclass(frozen=True)
class Road:
    """The lanes of a bank as a flat table of segments, for gathers.

    Attributes:
        segments: ``(S * L * P, 10)`` one row per point ``p``, describing the segment from
            point ``p`` to ``p + 1``: start x, y [m], unit direction x, y, length [m], arc
            length of the start [m], widths at both ends [m], heading [rad], curvature
            [1/m] (positive to the left; the mean of the turning rates at its two ends). Rows past a
            lane's last segment are padding and never selected.
        num_points: ``(S, L)`` long, valid points per lane (0 for a missing lane).
        L: lanes per scenario (padded).
        P: points per lane (padded).
    """

    segments: Tensor
    num_points: Tensor
    L: int
    P: int

    @classmethod
    def from_lanes(cls, lane_xy: Tensor, lane_width: Tensor, lane_valid: Tensor) -> "Road":
        """Build from ``(S, L, P, 2)`` points, ``(S, L, P)`` widths and validity."""
        S, L, P, _ = lane_xy.shape
        vec = torch.cat((lane_xy[..., 1:, :] - lane_xy[..., :-1, :], torch.zeros_like(lane_xy[..., :1, :])), dim=-2)
        seg_valid = torch.cat((lane_valid[..., 1:], torch.zeros_like(lane_valid[..., :1])), dim=-1)
        length = vec.norm(dim=-1) * seg_valid
        unit = vec / length.clamp_min(1e-9)[..., None]
        s0 = torch.cat((torch.zeros_like(length[..., :1]), length.cumsum(-1)[..., :-1]), dim=-1)
        w1 = torch.cat((lane_width[..., 1:], lane_width[..., -1:]), dim=-1)
        heading = torch.atan2(unit[..., 1], unit[..., 0])
        rows = torch.stack(
            (lane_xy[..., 0], lane_xy[..., 1], unit[..., 0], unit[..., 1], length, s0, lane_width, w1, heading,
             _segment_curvature(heading, length)), dim=-1)
        return cls(segments=rows.reshape(S * L * P, _NCOL).contiguous(), num_points=lane_valid.sum(-1), L=L, P=P)

    def lane_length(self) -> Tensor:
        """``(S, L)`` total length of each lane [m] (0 for a missing lane)."""
        return self.segments[:, _LEN].view(-1, self.L, self.P).sum(-1)

    def min_segment_length(self) -> float:
        """Shortest valid segment of any lane [m]."""
        length = self.segments[:, _LEN]
        return float(length[length > 0].min()) if (length > 0).any() else float("inf")


def _segment_curvature(heading: Tensor, length: Tensor) -> Tensor:
    """``(..., P)`` curvature of each segment from the headings and lengths of the segments.

    At each inner vertex the turning rate is the heading change over half the two segments'
    lengths; a segment takes the mean of the rates at its ends (the one rate at a lane's end).
    """
    valid = length > 0
    pair = valid[..., 1:] & valid[..., :-1]  # vertex p + 1 joins segments p and p + 1
    rate = wrap_angle(heading[..., 1:] - heading[..., :-1]) / (0.5 * (length[..., 1:] + length[..., :-1])).clamp_min(1e-9)
    rate = torch.where(pair, rate, 0.0)
    pad = torch.zeros_like(rate[..., :1])
    start, end = torch.cat((pad, rate), -1), torch.cat((rate, pad), -1)  # rates at each segment's ends
    n_start, n_end = torch.cat((pad, pair.to(rate.dtype)), -1), torch.cat((pair.to(rate.dtype), pad), -1)
    return torch.where(valid, (start + end) / (n_start + n_end).clamp_min(1.0), 0.0)


class LaneProjection(NamedTuple):
    """Points projected onto every lane of their scenario; all ``(B, Q, L)``.

    Attributes:
        s: arc length of the foot point along the lane [m].
        d: signed distance to the lane's centre line, positive to the left [m].
        half_width: half the lane width at the foot point [m].
        heading: heading of the lane at the foot point [rad].
        s_line: arc length of the foot of the perpendicular on the closest segment's line,
            unclamped (below 0 before the lane's start, beyond its length after its end) [m].
        lateral: signed offset from the closest segment's line, positive to the left [m].
        curvature: curvature of the lane at the closest segment, positive to the left [1/m].
        segment: index of the closest segment.
        in_extent: the foot point lies between the lane's ends (and the lane exists).
    """

    s: Tensor
    d: Tensor
    half_width: Tensor
    heading: Tensor
    s_line: Tensor
    lateral: Tensor
    curvature: Tensor
    segment: Tensor
    in_extent: Tensor

    @property
    def on_lane(self) -> Tensor:
        """The point lies within the lane (between its ends, within half its width)."""
        return self.in_extent & (self.d.abs() <= self.half_width)


def project_onto_lanes(road: Road, scenario: Tensor, px: Tensor, py: Tensor, candidates: Tensor) -> LaneProjection:
    """Project points onto each lane, choosing the closest among candidate segments.

    Args:
        road: the bank's lanes.
        scenario: ``(B,)`` long, scenario of each sub-env.
        px, py: ``(B, Q)`` points [m].
        candidates: ``(B, 1 or Q, L, C)`` long, candidate segment indices (clamped here to
            the lane's segments).

    Returns:
        The projection onto every lane, each field ``(B, Q, L)``.
    """
    L, P = road.L, road.P
    nseg = (road.num_points[scenario] - 1)[:, None, :, None]  # (B, 1, L, 1)
    seg = torch.minimum(candidates.clamp_min(0), (nseg - 1).clamp_min(0))  # (B, Qc, L, C)
    lane = torch.arange(L, device=px.device)[None, None, :, None]
    # Whole rows of the table: embedding's row gather, several times faster than indexing, the same values.
    index = (scenario[:, None, None, None] * L + lane) * P + seg  # (B, Qc, L, C)
    rows = F.embedding(index, road.segments)  # (B, Qc, L, C, _NCOL)
    along, lat, d2 = project_to_segments(
        px[:, :, None, None], py[:, :, None, None],
        rows[..., _AX], rows[..., _AY], rows[..., _UX], rows[..., _UY], rows[..., _LEN],
    )  # (B, Q, L, C)
    best = d2.argmin(dim=-1, keepdim=True)  # (B, Q, L, 1)
    along, lat, d2 = along.gather(-1, best)[..., 0], lat.gather(-1, best)[..., 0], d2.gather(-1, best)[..., 0]
    seg = seg.expand(d2.shape + (seg.shape[-1],)).gather(-1, best)[..., 0]
    row = F.embedding(index.expand(d2.shape + (index.shape[-1],)).gather(-1, best)[..., 0], road.segments)
    length = row[..., _LEN]
    frac = (along / length.clamp_min(1e-9)).clamp(0.0, 1.0)
    nseg = nseg[..., 0]
    in_extent = (nseg >= 1) & ~((seg == 0) & (along < 0)) & ~((seg == nseg - 1) & (along > length))
    return LaneProjection(
        s=row[..., _S0] + frac * length,
        d=torch.where(lat >= 0, 1.0, -1.0) * d2.sqrt(),
        half_width=0.5 * (row[..., _W0] + frac * (row[..., _W1] - row[..., _W0])),
        heading=row[..., _HEAD],
        s_line=row[..., _S0] + along,
        lateral=lat,
        curvature=row[..., _CURV],
        segment=seg,
        in_extent=in_extent,
    )


#: Gaps narrower than this between two lanes count as road [m] (:func:`offsets_on_lanes`).
LANE_SEAM = 0.2


def offsets_on_lanes(centre: LaneProjection, lane_length: Tensor, ox: Tensor, oy: Tensor,
                     seam: float = LANE_SEAM) -> Tensor:
    """Whether points near a projected point lie within each lane, in its lane frame.

    Each point ``centre + (ox, oy)`` is placed in the frame of the centre's closest segment
    on every lane (arc length ``s_line + o . u``, lateral offset ``lateral + u x o``, ``u``
    the segment's direction) and tested against half the lane's width there and the lane's ends.
    Exact on straight lanes. Where the centre line bends, the error is at most
    ``|o| * spacing / R + |o|^2 / (2 R)`` for chords of length ``spacing`` on a curve of
    radius ``R`` (a car's corner, ``|o| = 2.4`` m, 5 m chords: 3 cm at ``R = 400`` m, 1.5 cm
    at ``R = 800`` m). This avoids a second windowed search per corner, the largest cost of
    a step otherwise.

    The width is the one at the centre's projection, not at the point's: on recorded lanes,
    whose widths vary by tenths of a metre within metres, two adjacent lanes then leave seams of
    a few centimetres between them where they share a boundary. A point counts as within a lane
    also where it lies, between the lane's ends, within ``seam`` of the lane's sides and of
    another lane's as well (it is between two lanes, not beyond the road's edge): gaps up to
    ``seam`` between two lanes side by side are road, the road's outer edges and the lanes'
    ends stay exact.

    Args:
        centre: projection of the reference points, fields ``(B, 1, L)``.
        lane_length: ``(B, L)`` total length of each lane [m].
        ox, oy: ``(B, Q)`` offsets of the points from the reference point [m].
        seam: the widest gap between two lanes that counts as road [m] (0: none).

    Returns:
        ``(B, Q, L)`` bool.
    """
    ux, uy = torch.cos(centre.heading), torch.sin(centre.heading)  # (B, 1, L)
    o_x, o_y = ox[:, :, None], oy[:, :, None]
    s = centre.s_line + o_x * ux + o_y * uy
    d = centre.lateral + ux * o_y - uy * o_x
    length = lane_length[:, None, :]
    along = (s >= 0) & (s <= length) & (length > 0)
    within = (d.abs() <= centre.half_width) & along
    if seam <= 0:
        return within
    near = (d.abs() <= centre.half_width + seam) & along
    return within | (near & (near.sum(-1, keepdim=True) >= 2))


def nearest_segments(road: Road, scenario: Tensor, px: Tensor, py: Tensor, window: int = 2) -> Tensor:
    """Candidate segments around each point's nearest vertex on every lane.

    Args:
        road: the bank's lanes.
        scenario: ``(B,)`` long.
        px, py: ``(B, Q)`` points [m].
        window: segments taken on each side of the nearest vertex.

    Returns:
        ``(B, Q, L, 2 * window)`` long candidate segment indices.
    """
    L, P = road.L, road.P
    pts = road.segments.view(-1, L, P, _NCOL)[scenario][..., :2].double()  # (B, L, P, 2)
    valid = torch.arange(P, device=px.device) < road.num_points[scenario][..., None]  # (B, L, P)
    query = torch.stack((px, py), dim=-1).double()  # (B, Q, 2)
    # Squared distances to every vertex through a matrix product (float64 against cancellation).
    d2 = torch.cdist(query, pts.reshape(len(scenario), L * P, 2)).square().view(*px.shape, L, P)
    d2 = torch.where(valid[:, None], d2, torch.inf)
    vertex = d2.argmin(dim=-1, keepdim=True)  # (B, Q, L, 1)
    return vertex + torch.arange(-window, window, device=px.device)


def project_points(road: Road, scenario: Tensor, px: Tensor, py: Tensor, chunk: int = 1 << 22) -> LaneProjection:
    """Project arbitrary points (no hint) onto every lane, in chunks to bound memory.

    Args:
        road: the bank's lanes.
        scenario: ``(B,)`` long.
        px, py: ``(B, Q)`` points [m].
        chunk: at most about this many point-vertex distances at once.

    Returns:
        The projection, each field ``(B, Q, L)``.
    """
    B, Q = px.shape
    per_point = road.L * road.P
    cols = max(1, chunk // per_point)
    rows = []
    for i in range(B):
        parts = []
        for j in range(0, Q, cols):
            sc, x, y = scenario[i : i + 1], px[i : i + 1, j : j + cols], py[i : i + 1, j : j + cols]
            parts.append(project_onto_lanes(road, sc, x, y, nearest_segments(road, sc, x, y)))
        rows.append(LaneProjection(*(torch.cat(f, dim=1) for f in zip(*parts))))
    return LaneProjection(*(torch.cat(f, dim=0) for f in zip(*rows)))


def track_lane_coordinates(road: Road, ref_lane: Tensor, x: Tensor, y: Tensor, valid: Tensor, window: int):
    """Lane coordinates of recorded trajectories, tracked step by step.

    Each vehicle is projected onto every lane around the segment it was closest to one step
    before (``window`` segments either way, enough for one step of travel); where it appears
    (first present, or present again after a gap) its nearest vertex starts the search.

    Args:
        road: the bank's lanes.
        ref_lane: ``(S,)`` long, the lane along which ``s`` and ``d`` are measured.
        x, y: ``(S, N, T)`` positions [m].
        valid: ``(S, N, T)`` presence.
        window: segments searched on each side.

    Returns:
        ``(s, d, lane)``, each ``(S, N, T)``: arc length and signed offset along the reference
        lane [m], and the index of the lane the point lies in (closest centre; -1 on no lane).
    """
    S, N, T = x.shape
    scen = torch.arange(S, device=x.device)
    offsets = torch.arange(-window, window + 1, device=x.device)
    hint = torch.zeros(S, N, road.L, dtype=torch.long, device=x.device)
    prev = torch.zeros(S, N, dtype=torch.bool, device=x.device)
    out_s, out_d, out_lane = [], [], []
    ref = ref_lane[:, None, None].expand(S, N, 1)
    for t in range(T):
        entering = valid[..., t] & ~prev
        if entering.any():
            si, ni = entering.nonzero(as_tuple=True)
            start = nearest_segments(road, si, x[si, ni, t][:, None], y[si, ni, t][:, None], window=1)
            hint[si, ni] = start[:, 0, :, 1]  # the nearest vertex
        proj = project_onto_lanes(road, scen, x[..., t], y[..., t], hint[..., None] + offsets)
        hint = torch.where(valid[..., t, None], proj.segment, hint)
        prev = valid[..., t]
        closest = torch.where(proj.on_lane, proj.d.abs(), torch.inf).min(-1)
        out_lane.append(torch.where(torch.isfinite(closest.values), closest.indices, -1))
        out_s.append(proj.s.gather(-1, ref)[..., 0])
        out_d.append(proj.d.gather(-1, ref)[..., 0])
    return torch.stack(out_s, -1), torch.stack(out_d, -1), torch.stack(out_lane, -1)


def tracking_window(road: Road, bank: ScenarioBank) -> int:
    """Segments :func:`track_lane_coordinates` searches either way: one step of the fastest recorded vehicle."""
    seg_len = max(road.min_segment_length(), 1e-3)
    fastest = float(bank.veh_v.masked_fill(~bank.veh_valid, 0).abs().max()) if bank.veh_v.shape[1] else 0.0
    return math.ceil(max(fastest, 1.0) * 1.25 * float(bank.dt.max()) / seg_len) + 1


#: Recent results of :func:`track_lane_coordinates` and :meth:`Road.from_lanes`, keyed by the bank tensors they came from.
_LANE_COORDS: OrderedDict = OrderedDict()
_LANE_COORDS_SIZE = 2
_ROADS: OrderedDict = OrderedDict()


def tensors_key(tensors) -> tuple:
    """A key for results derived from ``tensors``: each one's storage, version counter (bumped by
    every in-place change), shape and device. Whoever keys by it holds the tensors with the
    result, so that a new tensor at a freed address cannot take an old key."""
    return tuple((t.data_ptr(), t._version, tuple(t.shape), str(t.device)) for t in tensors)


def bank_road(bank: ScenarioBank) -> Road:
    """:meth:`Road.from_lanes` of the bank's lanes, reused when the same lane tensors come again
    (keyed as :func:`cached_lane_coordinates` is): loading a set through its cache and building an
    env on it each need the road (2 s for 3,000 scenarios)."""
    tensors = (bank.lane_xy, bank.lane_width, bank.lane_valid)
    return cached_result(_ROADS, tensors, tensors_key(tensors), lambda: Road.from_lanes(*tensors))


def cached_lane_coordinates(road: Road, bank: ScenarioBank, window: int):
    """Other vehicles' lane coordinates, reused when the same bank tensors come again.

    Environments built one after another on the same bank (the scenario checks build several)
    track the recordings once. The key is :func:`tensors_key` of the bank tensors they come from.
    """
    tensors, key = _coords_key(bank, window)
    return cached_result(_LANE_COORDS, tensors, key, lambda: track_lane_coordinates(
        road, bank.ref_lane, bank.veh_x, bank.veh_y, bank.veh_valid, window))


def bank_lane_coordinates(bank: ScenarioBank) -> tuple[int, tuple[Tensor, Tensor, Tensor]]:
    """``(window, (s, d, lane))``: the other vehicles' lane coordinates a :class:`~sadrl.envs.HighwayEnv`
    on ``bank`` uses (through :func:`cached_lane_coordinates`), and the tracking window they took."""
    road = bank_road(bank)
    window = tracking_window(road, bank)
    return window, cached_lane_coordinates(road, bank, window)


def remember_lane_coordinates(bank: ScenarioBank, window: int, coords: tuple[Tensor, Tensor, Tensor]) -> bool:
    """Take ``coords`` (saved from :func:`bank_lane_coordinates` on the same scenarios) as the lane
    coordinates of ``bank``, so that envs built on it skip the tracking; False (and nothing kept)
    where they do not fit: another window or shape."""
    road = bank_road(bank)
    shape = bank.veh_x.shape
    if window != tracking_window(road, bank) or any(c.shape != shape for c in coords):
        return False
    s, d, lane = coords
    tensors, key = _coords_key(bank, window)
    _remember(_LANE_COORDS, tensors, key, (s.to(bank.veh_x), d.to(bank.veh_x), lane.to(bank.veh_x.device, torch.long)))
    return True


def _coords_key(bank: ScenarioBank, window: int) -> tuple[tuple, tuple]:
    tensors = (bank.veh_x, bank.veh_y, bank.veh_valid, bank.ref_lane, bank.lane_xy, bank.lane_width, bank.lane_valid)
    return tensors, tensors_key(tensors) + (window,)


def cached_result(cache: OrderedDict, tensors: tuple, key: tuple, make, size: int = _LANE_COORDS_SIZE):
    """``make()``, derived from ``tensors`` and kept in ``cache`` under ``key`` (:func:`tensors_key`
    and what else the result depends on); the same key again returns it without calling ``make``.
    The ``size`` most recently used entries stay."""
    if key in cache:
        cache.move_to_end(key)
        return cache[key][1]
    out = make()
    _remember(cache, tensors, key, out, size)
    return out


def _remember(cache: OrderedDict, tensors: tuple, key: tuple, out, size: int = _LANE_COORDS_SIZE) -> None:
    """Keep ``out`` with the ``tensors`` it came from (so that a new tensor at a freed address cannot
    take the key) under ``key``; the oldest entries go past ``size``."""
    cache[key] = (tensors, out)
    while len(cache) > size:
        cache.popitem(last=False)
