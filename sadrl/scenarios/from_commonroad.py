"""CommonRoad scenarios as sadrl scenarios: lanelets chained into lanes, trajectories resampled.

The highway lanelet network of the ego's carriageway becomes the bank's lanes: lanelets are
grouped by driving direction (the connected set of same-direction neighbours, predecessors and
successors of the ego's lanelet), chained along their successors into lanes, and ordered from
left to right by their lateral offset from the longest lane. Centre lines are resampled to a
uniform spacing. Other vehicles' states are resampled to the bank's time step (positions and
speed linearly, heading with its angle unwrapped). The planning problem gives the ego's start
and the goal: a position (polygon, rectangle, circle or lanelets) becomes an interval of
distance along the road and the lanes it covers; time and speed intervals carry over; a goal
orientation is not used (the lanes fix the driving direction). An obstacle that starts where
the ego starts (some hand-made files record the ego as an obstacle too) is left out, with a
warning that names it.

**Time step.** A file's ``timeStepSize`` is checked against its own motion: the time step at which
the dynamic obstacles' positions move at their recorded speeds (:func:`motion_time_step`, the
median over obstacles of distance moved / (speed x steps)). Some highD conversions state 0.1 s
while their positions are 0.2 s apart (a 17.6 m truck would drive 50 m/s); where the two disagree
by more than 5 %, the conversions use the motion's time step (:func:`time_step_of`), so that the
replayed vehicles drive at their recorded speeds, as the ego does. ``time_step=`` overrides both.

What a conversion allocates is bounded by the limits the file was read under
(:class:`~sadrl.scenarios.commonroad_limits.ReadLimits`, kept as ``sc.limits``): lanes of at most
``max_lane_points`` points, and tensors of at most ``max_bank_bytes`` (checked before they are
allocated). Lanes the bank cannot hold (bounds that touch, shorter than 1 m) are refused.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import torch

from sadrl.scenarios.builders import bank_nbytes
from sadrl.scenarios.commonroad_types import CommonRoadError, CommonRoadScenario, Lanelet, Obstacle
from sadrl.scenarios.polylines import point_in_polygon, polyline_length, project, resample_polyline
from sadrl.scenarios.types import Scenario, Track

__all__ = ["scenario_from_commonroad", "extract_ego_scenarios", "motion_time_step", "time_step_of", "split_by_recording", "resample_track", "chain_lanes"]


def _centre_and_width(lanelet: Lanelet) -> tuple[np.ndarray, np.ndarray]:
    n = max(len(lanelet.left), len(lanelet.right), 2)
    left, right = resample_polyline(lanelet.left, n), resample_polyline(lanelet.right, n)
    return 0.5 * (left + right), np.linalg.norm(left - right, axis=1)


def _heading(p: np.ndarray, end: bool) -> float:
    d = p[-1] - p[-2] if end else p[1] - p[0]
    return float(np.arctan2(d[1], d[0]))


#: Shortest lane [m], and narrowest [m] (shorter or narrower ones do not survive float32 in the bank).
_MIN_LANE_LENGTH, _MIN_LANE_WIDTH = 1.0, 1e-3


def _carriageway(lanelets: dict[int, Lanelet], start: int) -> set[int]:
    """Lanelets reachable from ``start`` through same-direction adjacency and succession."""
    group, todo = set(), [start]
    while todo:
        lid = todo.pop()
        if lid in group or lid not in lanelets:
            continue
        group.add(lid)
        ll = lanelets[lid]
        todo += ll.predecessors + ll.successors
        todo += [a[0] for a in (ll.adjacent_left, ll.adjacent_right) if a is not None and a[1]]
    return group


def chain_lanes(lanelets: dict[int, Lanelet], group: set[int]) -> list[list[int]]:
    """Chain the lanelets of one carriageway along successors into lanes (each lanelet once).

    At a split the chain follows the successor with the smallest change of heading; the other
    branch starts a lane of its own. At a merge the chain that arrives second ends there.
    """
    used: set[int] = set()
    chains = []

    def ready(lid):
        return all(p in used or p not in group for p in lanelets[lid].predecessors)

    while len(used) < len(group):
        free = sorted(lid for lid in group if lid not in used)
        lid = next((x for x in free if ready(x)), free[0])
        chain = []
        while lid is not None and lid not in used:
            chain.append(lid)
            used.add(lid)
            centre, _ = _centre_and_width(lanelets[lid])
            nxt = [s for s in lanelets[lid].successors if s in group and s not in used]
            if not nxt:
                break
            h = _heading(centre, end=True)
            lid = min(nxt, key=lambda s: abs(np.angle(np.exp(1j * (_heading(_centre_and_width(lanelets[s])[0], False) - h)))))
        chains.append(chain)
    return chains


def _lane_polyline(sc: CommonRoadScenario, chain: list[int], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre line and widths of a chain of lanelets, resampled ``spacing`` apart; refuses what the bank cannot hold."""
    lanelets, where = sc.lanelets, f"{sc.path}: lane of lanelet(s) {chain}"
    pts, widths = [], []
    for k, lid in enumerate(chain):
        c, w = _centre_and_width(lanelets[lid])
        if k > 0:
            c, w = c[1:], w[1:]
        pts.append(c)
        widths.append(w)
    pts, widths = np.concatenate(pts), np.concatenate(widths)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate(([True], seg > 1e-6))
    pts, widths = pts[keep], widths[keep]
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
    if s[-1] < _MIN_LANE_LENGTH:
        raise CommonRoadError(f"{where}: {s[-1]:.3g} m long, shorter than {_MIN_LANE_LENGTH:g} m")
    if widths.min() < _MIN_LANE_WIDTH:
        raise CommonRoadError(f"{where}: its bounds touch (width {widths.min():.3g} m)")
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    if n > sc.limits.max_lane_points:
        raise CommonRoadError(f"{where}: {n} points at spacing {spacing:g} m, above the limit of "
                              f"{sc.limits.max_lane_points} (ReadLimits.max_lane_points)")
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], 1), np.interp(t, s, widths)


def resample_track(ob: Obstacle, dt_file: float, dt: float, t0: int, steps: int) -> Track | None:
    """States of an obstacle on the bank's time grid ``0, dt, ..., (steps - 1) dt`` after step ``t0``.

    Returns:
        A :class:`Track`, or None if the obstacle is never present on that grid.
    """
    t = (ob.time - t0) * dt_file
    grid = np.arange(steps) * dt
    inside = (grid >= t[0] - 1e-9) & (grid <= t[-1] + 1e-9)
    if not inside.any():
        return None
    first = int(np.flatnonzero(inside)[0])
    g = grid[inside]
    yaw = np.interp(g, t, np.unwrap(ob.yaw))
    yaw = np.remainder(yaw + np.pi, 2 * np.pi) - np.pi
    as_t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    return Track(x=as_t(np.interp(g, t, ob.x)), y=as_t(np.interp(g, t, ob.y)), yaw=as_t(yaw),
                 v=as_t(np.interp(g, t, ob.v)), length=ob.length, width=ob.width, start=first)


def _ego_lanelet(sc: CommonRoadScenario, x: float, y: float) -> int:
    best, best_d = None, np.inf
    for lid, ll in sc.lanelets.items():
        _, d = project(_centre_and_width(ll)[0], np.array([[x, y]]))
        if abs(d[0]) < best_d:
            best, best_d = lid, abs(d[0])
    if best is None:
        raise CommonRoadError(f"{sc.path}: no lanelet to place the ego on")
    return best


def _road(sc: CommonRoadScenario, x: float, y: float, spacing: float):
    """Lanes of the carriageway under ``(x, y)``, left to right: ``(lanes, chains, ref)``."""
    group = _carriageway(sc.lanelets, _ego_lanelet(sc, x, y))
    chains = chain_lanes(sc.lanelets, group)
    lanes = []
    for ch in chains:
        lanes.append(_lane_polyline(sc, ch, spacing))
        _check_bytes(sc, "its lanes", bank_nbytes(1, len(lanes), max(len(c) for c, _ in lanes), 0, 0, itemsize=8))
    ref = int(np.argmax([polyline_length(c) for c, _ in lanes]))
    offsets = []
    for c, _ in lanes:
        s, d = project(lanes[ref][0], c)
        inside = (s > 1e-6) & (s < polyline_length(lanes[ref][0]) - 1e-6)
        offsets.append(float(np.median(d[inside] if inside.any() else d)))
    order = np.argsort(offsets)[::-1]  # left (positive offset) first
    return [lanes[i] for i in order], [chains[i] for i in order], int(np.flatnonzero(order == ref)[0])


def _check_bytes(sc: CommonRoadScenario, what: str, nbytes: int):
    """Refuse, before allocating them, tensors above ``sc.limits.max_bank_bytes``."""
    if nbytes > sc.limits.max_bank_bytes:
        raise CommonRoadError(f"{sc.path}: {what} would take {nbytes} bytes, above the limit of "
                              f"{sc.limits.max_bank_bytes} bytes (ReadLimits.max_bank_bytes)")


def _tracks(sc: CommonRoadScenario, t0: int, horizon: int, dt: float, ego_xy, skip: int | None = None):
    """Other vehicles on the bank's grid from file step ``t0``; leaves out obstacle ``skip``."""
    tracks = []
    for ob in sc.obstacles:
        if ob.id == skip:
            continue
        at_start = np.flatnonzero(ob.time == t0)
        if skip is None and at_start.size and np.hypot(ob.x[at_start[0]] - ego_xy[0], ob.y[at_start[0]] - ego_xy[1]) < 1.0:
            warnings.warn(f"{sc.path}: obstacle {ob.id} starts where the ego starts (a recording of the ego "
                          "itself); it is left out", stacklevel=3)
            continue
        if ob.role == "static":
            ob = Obstacle(ob.id, ob.type, ob.role, ob.length, ob.width, np.array([t0, t0 + horizon * dt / sc.dt + 1]),
                          np.repeat(ob.x[:1], 2), np.repeat(ob.y[:1], 2), np.repeat(ob.yaw[:1], 2), np.zeros(2))
        track = resample_track(ob, sc.dt, dt, t0, horizon + 1)
        if track is not None:
            tracks.append(track)
    return tracks


MOTION_TOLERANCE = 0.05  # relative disagreement between timeStepSize and the motion that is accepted


def motion_time_step(sc: CommonRoadScenario, min_speed: float = 1.0) -> float | None:
    """The time step [s] at which the dynamic obstacles' positions move at their recorded speeds.

    For each dynamic obstacle with at least two steps between states faster than ``min_speed``:
    the median of distance moved / (mean speed x time steps); the median over obstacles. None
    when no obstacle moves (or the file gives no speeds).
    """
    per_obstacle = []
    for ob in sc.obstacles:
        if ob.role != "dynamic" or len(ob.time) < 3:
            continue
        moving = (ob.v[1:] > min_speed) & (ob.v[:-1] > min_speed)
        if moving.sum() < 2:
            continue
        moved = np.hypot(np.diff(ob.x), np.diff(ob.y))
        expected = 0.5 * (ob.v[1:] + ob.v[:-1]) * np.diff(ob.time)
        per_obstacle.append(float(np.median(moved[moving] / expected[moving])))
    return float(np.median(per_obstacle)) if per_obstacle else None


def time_step_of(sc: CommonRoadScenario) -> float:
    """``sc.dt``, or the motion's time step (3 significant digits) where they disagree by over 5 %."""
    motion = motion_time_step(sc)
    if motion is None or abs(motion / sc.dt - 1.0) <= MOTION_TOLERANCE:
        return sc.dt
    return float(f"{motion:.3g}")


def scenario_from_commonroad(sc: CommonRoadScenario, dt: float = 0.1, spacing: float = 4.0,
                             problem: int = 0, time_step: float | None = None) -> Scenario:
    """One sadrl :class:`Scenario` from a CommonRoad scenario and one of its planning problems.

    Args:
        sc: what :func:`~sadrl.scenarios.commonroad_read.read_commonroad` returned.
        dt: the bank's time step [s].
        spacing: centre-line point spacing [m].
        problem: index of the planning problem.
        time_step: the file's time step [s]; None: :func:`time_step_of` (``timeStepSize``
            unless the motion disagrees).

    Raises:
        CommonRoadError: no planning problem, no goal, or no lanelet; the message names the file.
    """
    if not sc.planning_problems:
        raise CommonRoadError(f"{sc.path}: no planning problem")
    pp = sc.planning_problems[problem]
    if not pp.goals:
        raise CommonRoadError(f"{sc.path}: planning problem {pp.id} has no goal state (use real-road extraction)")
    if len(pp.goals) > 1:
        warnings.warn(f"{sc.path}: planning problem {pp.id}: {len(pp.goals)} goal states, the first is used",
                      stacklevel=2)
    goal = pp.goals[0]
    sc = replace(sc, dt=time_step or time_step_of(sc))
    lanes, chains, ref = _road(sc, pp.x, pp.y, spacing)
    ref_line = lanes[ref][0]

    # Time: the ego's initial step is step 0; the horizon is the last recorded step.
    t0 = pp.time
    ends = [int(o.time[-1]) for o in sc.obstacles if o.role == "dynamic"]
    if goal.time is not None:
        ends = [min(max(ends), goal.time[1])] if ends else [goal.time[1]]
    if not ends:
        raise CommonRoadError(f"{sc.path}: neither traffic nor a goal time interval sets a horizon")
    last = max(ends[0], t0 + 1)
    horizon = max(1, int(np.floor((last - t0) * sc.dt / dt + 1e-9)))
    _check_bytes(sc, "the bank", bank_nbytes(1, len(lanes), max(len(c) for c, _ in lanes), len(sc.obstacles),
                                             horizon + 1, itemsize=8))
    tracks = _tracks(sc, t0, horizon, dt, (pp.x, pp.y))

    # Goal: a stretch of road and the lanes it covers.
    goal_lanes: set[int] = set()
    s_lo, s_hi = np.inf, -np.inf
    shapes = list(goal.polygons)
    for lid in goal.lanelets:
        if lid not in sc.lanelets:
            raise CommonRoadError(f"{sc.path}: goal refers to lanelet {lid}, which does not exist")
        ll = sc.lanelets[lid]
        shapes.append(np.concatenate([ll.left, ll.right[::-1]]))
        goal_lanes |= {k for k, ch in enumerate(chains) if lid in ch}
    for poly in shapes:
        s, _ = project(ref_line, poly)
        s_lo, s_hi = min(s_lo, float(s.min())), max(s_hi, float(s.max()))
        for k, (c, w) in enumerate(lanes):
            # The lane counts if the shape covers part of its centre line or reaches into it.
            _, d = project(c, poly)
            if point_in_polygon(c, poly).any() or (np.abs(d) <= 0.5 * w.min()).any() or (d.min() < 0 < d.max()):
                goal_lanes.add(k)
    goal_s = (s_lo, s_hi) if shapes else None
    goal_time = None if goal.time is None else ((goal.time[0] - t0) * sc.dt, (goal.time[1] - t0) * sc.dt)
    to_t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    return Scenario(
        lanes=[to_t(c) for c, _ in lanes], widths=[to_t(w) for _, w in lanes],
        ego=(pp.x, pp.y, pp.yaw, pp.v), horizon=horizon, dt=dt, tracks=tracks,
        goal_s=goal_s, goal_time=goal_time, goal_speed=goal.velocity,
        goal_lanes=sorted(goal_lanes) if goal_lanes else None, ref_lane=ref,
    )


def extract_ego_scenarios(sc: CommonRoadScenario, dt: float = 0.1, spacing: float = 4.0, min_duration: float = 5.0,
                          goal_margin: float = 15.0, time_slack: float = 2.0,
                          max_speed_change: float | None = None, time_step: float | None = None) -> list[Scenario]:
    """Ego-centric scenarios from a recording: every vehicle recorded long enough becomes the ego.

    The vehicle's first state is the ego's start; the goal is to be within ``goal_margin`` metres
    (along the road, in any lane) of where the recorded vehicle was at the end of its trajectory,
    no later than ``time_slack`` seconds after it got there; the other vehicles replay their
    recordings. The planning problem of the file, if any, is not used.

    Args:
        sc: a recording read by :func:`~sadrl.scenarios.commonroad_read.read_commonroad`.
        dt: the bank's time step [s].
        spacing: centre-line point spacing [m].
        min_duration: shortest trajectory that makes an ego [s].
        goal_margin: half length of the goal stretch [m].
        time_slack: seconds after the recorded arrival that still count [s].
        max_speed_change: if given, only vehicles whose recorded speed stays within this range
            (largest minus smallest speed) [m/s] become egos: free-flowing traffic, where a
            constant speed is a sensible plan, without the braking phases of congestion.
        time_step: the file's time step [s]; None: :func:`time_step_of`.

    Returns:
        One scenario per eligible vehicle, in the file's obstacle order.
    """
    sc = replace(sc, dt=time_step or time_step_of(sc))
    out, sizes = [], np.zeros(4, dtype=np.int64)  # the largest L, P, N, T so far, as make_bank pads them
    for ob in sc.obstacles:
        duration = (ob.time[-1] - ob.time[0]) * sc.dt
        if ob.role != "dynamic" or duration < min_duration:
            continue
        if max_speed_change is not None and float(ob.v.max() - ob.v.min()) > max_speed_change:
            continue
        lanes, _, ref = _road(sc, ob.x[0], ob.y[0], spacing)
        t0 = int(ob.time[0])
        horizon = max(1, int(np.floor((duration + time_slack) / dt + 1e-9)))
        sizes = np.maximum(sizes, [len(lanes), max(len(c) for c, _ in lanes), len(sc.obstacles) - 1, horizon + 1])
        _check_bytes(sc, f"the bank of {len(out) + 1} egos", bank_nbytes(len(out) + 1, *sizes.tolist(), itemsize=8))
        s_end, _ = project(lanes[ref][0], np.array([[ob.x[-1], ob.y[-1]]]))
        to_t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
        out.append(Scenario(
            lanes=[to_t(c) for c, _ in lanes], widths=[to_t(w) for _, w in lanes],
            ego=(float(ob.x[0]), float(ob.y[0]), float(ob.yaw[0]), float(ob.v[0])), horizon=horizon, dt=dt,
            tracks=_tracks(sc, t0, horizon, dt, (ob.x[0], ob.y[0]), skip=ob.id),
            goal_s=(float(s_end[0]) - goal_margin, float(s_end[0]) + goal_margin),
            goal_time=(0.0, duration + time_slack), ref_lane=ref,
        ))
    return out


def split_by_recording(paths: list, test_share: float, seed: int = 0) -> tuple[list, list]:
    """Split recordings (not scenarios) into train and test, so that no recording feeds both."""
    paths = sorted(paths, key=str)
    gen = torch.Generator().manual_seed(seed)
    order = torch.randperm(len(paths), generator=gen).tolist()
    n_test = max(1, round(test_share * len(paths))) if len(paths) > 1 else 0
    test = sorted((paths[i] for i in order[:n_test]), key=str)
    train = sorted((paths[i] for i in order[n_test:]), key=str)
    return train, test
