"""Reading CommonRoad scenario XML (formats 2020a and 2018b), plain or gzip-compressed, safely.

:func:`read_commonroad` returns a :class:`~sadrl.scenarios.commonroad_types.CommonRoadScenario`
of plain numpy data: lanelets, obstacles with their states per time step, and planning problems
with their goals. Odd but real content is handled as documented (see the notes of ``shared/scenarios/SOURCES.md``):

- an obstacle given only by an occupancy set (set-based ``*_S-*`` files) is skipped with a
  warning that names it (no trajectory to replay);
- an obstacle whose shape is not a rectangle is skipped with a warning that names it;
- a planning problem without a goal state keeps an empty goal list (the caller decides);
- obstacles that enter late (initial time > 0) keep their first time step;
- a trajectory that repeats a time step (some hand-made files restate the initial state at
  step 0) keeps the first state of that step, with a warning that names the obstacle;
- files without an ``<?xml ...?>`` declaration parse as usual.

Parsing is safe: no DTD is loaded, no entity is expanded, no network is touched, no XInclude
is processed, and a document type declaration is refused. What a file may hold is bounded by a
:class:`~sadrl.scenarios.commonroad_limits.ReadLimits` (size, tags, nesting, counts, time steps and
their span, time step size, coordinates, speeds, angles, vehicle sizes); every number must be
finite and within its bounds; the byte limit holds for the decompressed XML of a ``.xml.gz``
file, which is inflated no further than that (:mod:`sadrl.scenarios.commonroad_files`). Malformed
input, corrupt gzip data included, raises
:class:`~sadrl.scenarios.commonroad_types.CommonRoadError` naming the file, the line and the
element, and nothing else.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from lxml import etree

from sadrl.scenarios.commonroad_files import plain_name, read_xml_bytes
from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits, parse_id, parse_number
from sadrl.scenarios.commonroad_types import CommonRoadError, CommonRoadScenario, Goal, Lanelet, Obstacle, PlanningProblem

__all__ = ["read_commonroad"]


_PLAIN_POINTS = etree.XPath("count(point) = count(point[count(x) = 1 and count(y) = 1])")
_POINT_X, _POINT_Y = etree.XPath("point/x/text()"), etree.XPath("point/y/text()")


class _Reader:
    """Element helpers that raise with the file, the line and the element."""

    def __init__(self, path: Path, limits: ReadLimits):
        self.path, self.limits = path, limits
        self.dt = 1.0  # the file's timeStepSize, once read
        self.span: tuple[int, int] | None = None  # earliest and latest time step so far

    def fail(self, el, what: str):
        line = getattr(el, "sourceline", None)
        tag = el.tag if el is not None else "?"
        raise CommonRoadError(f"{self.path}:{line}: <{tag}>: {what}")

    def child(self, el, tag: str):
        c = el.find(tag)
        if c is None:
            self.fail(el, f"missing <{tag}>")
        return c

    def number(self, el, tag: str | None = None, kind: str = "coordinate"):
        """The number in ``el`` (or its child ``tag``), within the bounds of ``kind`` (see ReadLimits.bounds)."""
        node = el if tag is None else self.child(el, tag)
        try:
            return parse_number((node.text or "").strip(), self.limits, kind)
        except ValueError as e:
            self.fail(node, str(e))

    def count(self, el, tag: str, limit: int, name: str):
        n = int(el.xpath(f"count({tag})"))
        if n > limit:
            self.fail(el, f"{n} {tag}s, above the limit of {limit} (ReadLimits.{name})")

    def times(self, el, lo: int, hi: int):
        """Widen the file's span of time steps by ``lo .. hi``; refuse it past ReadLimits.max_duration."""
        lo, hi = (lo, hi) if self.span is None else (min(lo, self.span[0]), max(hi, self.span[1]))
        self.span = lo, hi
        seconds = (hi - lo) * self.dt
        if seconds > self.limits.max_duration:
            self.fail(el, f"time steps {lo} to {hi} span {seconds:g} s, above the limit of "
                          f"{self.limits.max_duration:g} s (ReadLimits.max_duration)")

    def point(self, el) -> tuple[float, float]:
        return self.number(el, "x"), self.number(el, "y")

    def points(self, el) -> np.ndarray:
        self.count(el, "point", self.limits.max_points, "max_points")
        if _PLAIN_POINTS(el):  # fast path, column by column; anything odd is read point by point
            try:
                pts = np.array([_POINT_X(el), _POINT_Y(el)], dtype=np.float64).T.reshape(-1, 2)
            except ValueError:
                pts = None
            if pts is not None and len(pts) >= 2 and self.limits.in_range(pts, "coordinate"):
                return pts
        pts = [self.point(p) for p in el.findall("point")]
        if len(pts) < 2:
            self.fail(el, f"needs at least 2 <point>s, has {len(pts)}")
        return np.asarray(pts, dtype=np.float64)

    def exact_or_mid(self, el, kind: str):
        """``<exact>`` or the middle of ``<intervalStart>``/``<intervalEnd>``."""
        if el.find("exact") is not None:
            return self.number(el, "exact", kind)
        lo, hi = self.interval(el, kind)
        return int((lo + hi) / 2) if kind == "time" else 0.5 * (lo + hi)

    def interval(self, el, kind: str, ordered: bool = False):
        if el.find("exact") is not None:
            v = self.number(el, "exact", kind)
            return v, v
        lo, hi = self.number(el, "intervalStart", kind), self.number(el, "intervalEnd", kind)
        if ordered and lo > hi:
            self.fail(el, f"interval start {lo:g} is above its end {hi:g}")
        return lo, hi

    def ref(self, el) -> int:
        value = el.get("ref")
        if value is None:
            self.fail(el, "missing attribute 'ref'")
        try:
            return parse_id(value)
        except ValueError:
            self.fail(el, f"attribute ref={value[:40]!r} is not an integer id")

    def ident(self, el) -> int:
        value = el.get("id")
        try:
            return parse_id(value)
        except (TypeError, ValueError):
            self.fail(el, f"attribute id={(value or '')[:40]!r} is not an integer id")


def _parse_tree(path: Path, limits: ReadLimits):
    """The root of ``path``, parsed safely within the size, tag and depth limits."""
    data = read_xml_bytes(path, limits.max_bytes)  # gunzipped, for a .xml.gz
    if data.count(b"<") + data.count(b"=") > limits.max_tags:  # before lxml builds a tree of them
        raise CommonRoadError(f"{path}: more than {limits.max_tags} tags and attributes (ReadLimits.max_tags)")
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False, huge_tree=False,
        remove_comments=True, remove_pis=True,
    )
    try:
        root = etree.fromstring(data, parser, base_url=str(path))
    except etree.XMLSyntaxError as e:
        line = e.position[0] if e.position else "?"
        msg = " ".join(str(e.msg).split())
        raise CommonRoadError(f"{path}:{line}: malformed XML: {msg}") from None
    except (etree.LxmlError, ValueError, OSError) as e:  # anything else lxml may raise on odd bytes
        raise CommonRoadError(f"{path}: malformed XML: {type(e).__name__}: {e}") from None
    if root.getroottree().docinfo.doctype:
        raise CommonRoadError(f"{path}:1: a document type declaration is not allowed (entity expansion risk)")
    if root.tag != "commonRoad":
        raise CommonRoadError(f"{path}:{root.sourceline}: <{root.tag}>: the root element must be <commonRoad>")
    deep = root.xpath("/" + "*/" * limits.max_depth + "*")[:1]
    if deep:
        raise CommonRoadError(f"{path}:{deep[0].sourceline}: <{deep[0].tag}>: nested deeper than {limits.max_depth} "
                              "elements (ReadLimits.max_depth)")
    return root


def _lanelet(r: _Reader, el) -> Lanelet:
    def adjacency(tag):
        a = el.find(tag)
        if a is None:
            return None
        direction = a.get("drivingDir", "same")
        if direction not in ("same", "opposite"):
            r.fail(a, f"drivingDir={direction!r}, expected 'same' or 'opposite'")
        return r.ref(a), direction == "same"

    return Lanelet(
        id=r.ident(el),
        left=r.points(r.child(el, "leftBound")),
        right=r.points(r.child(el, "rightBound")),
        predecessors=[r.ref(p) for p in el.findall("predecessor")],
        successors=[r.ref(s) for s in el.findall("successor")],
        adjacent_left=adjacency("adjacentLeft"),
        adjacent_right=adjacency("adjacentRight"),
    )


def _state(r: _Reader, el) -> tuple[int, float, float, float, float]:
    pos = r.child(el, "position")
    point = pos.find("point")
    if point is None:
        r.fail(pos, "expected an exact <point> position")
    x, y = r.point(point)
    v = r.exact_or_mid(el.find("velocity"), "speed") if el.find("velocity") is not None else 0.0
    yaw = r.exact_or_mid(r.child(el, "orientation"), "angle")
    return r.exact_or_mid(r.child(el, "time"), "time"), x, y, yaw, v


#: Every state of a trajectory has exactly one exact point, time, orientation and velocity.
_PLAIN_STATES = etree.XPath("count(state) = count(state[count(position/point/x) = 1 and count(position/point/y) = 1"
                            " and count(time/exact) = 1 and count(orientation/exact) = 1"
                            " and count(velocity/exact) = 1])")
_STATE_FIELDS = [etree.XPath(f"state/{path}/text()") for path in
                 ("time/exact", "position/point/x", "position/point/y", "orientation/exact", "velocity/exact")]
_STATE_KINDS = ("time", "coordinate", "coordinate", "angle", "speed")


def _trajectory(r: _Reader, traj) -> np.ndarray:
    """``(K, 5)`` states (time, x, y, yaw, v) of a ``<trajectory>``.

    Plain trajectories (the common case, recordings hold tens of thousands of states) are read
    column by column; anything else (intervals, missing or bad values) state by state, which
    names the element at fault.
    """
    r.count(traj, "state", r.limits.max_states, "max_states")
    if _PLAIN_STATES(traj):
        try:
            arr = np.array([f(traj) for f in _STATE_FIELDS], dtype=np.float64).T.reshape(-1, 5)
        except ValueError:
            arr = None
        if arr is not None and all(r.limits.in_range(arr[:, k], kind) for k, kind in enumerate(_STATE_KINDS)):
            arr[:, 0] = arr[:, 0].astype(np.int64)  # as the state-by-state reader: int(float(text))
            return arr
    return np.asarray([_state(r, s) for s in traj.findall("state")], dtype=np.float64).reshape(-1, 5)


def _obstacle(r: _Reader, el, role: str, skipped: list[str]) -> Obstacle | None:
    oid = r.ident(el)
    shape = r.child(el, "shape")
    rect = shape.find("rectangle")
    if rect is None:
        kinds = ", ".join(c.tag for c in shape)
        msg = f"{r.path}: obstacle {oid} skipped: shape <{kinds}> is not a rectangle"
        warnings.warn(msg, stacklevel=3)
        skipped.append(msg)
        return None
    if el.find("occupancySet") is not None and el.find("trajectory") is None:
        msg = f"{r.path}: obstacle {oid} skipped: it has an occupancy set, not a trajectory to replay"
        warnings.warn(msg, stacklevel=3)
        skipped.append(msg)
        return None
    states = np.asarray([_state(r, r.child(el, "initialState"))], dtype=np.float64)
    traj = el.find("trajectory")
    if traj is not None:
        states = np.concatenate((states, _trajectory(r, traj)))
    arr = states[np.argsort(states[:, 0], kind="stable")]  # of states sharing a time step the first stays
    times = arr[:, 0].astype(np.int64)
    keep = np.concatenate(([True], np.diff(times) > 0))
    if not keep.all():
        msg = (f"{r.path}: obstacle {oid}: {int((~keep).sum())} state(s) repeat a time step; "
               "the first state of each step is kept")
        warnings.warn(msg, stacklevel=3)
        skipped.append(msg)
        arr, times = arr[keep], times[keep]
    r.times(el, int(times[0]), int(times[-1]))
    length, width = r.number(rect, "length", "size"), r.number(rect, "width", "size")
    otype = el.find("type")
    return Obstacle(
        id=oid, type=(otype.text or "").strip() if otype is not None else "unknown", role=role,
        length=length, width=width, time=times, x=arr[:, 1], y=arr[:, 2], yaw=arr[:, 3], v=arr[:, 4],
    )


def _circle_polygon(cx: float, cy: float, radius: float, n: int = 32) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], axis=1)


def _rectangle_polygon(r: _Reader, rect) -> np.ndarray:
    length, width = r.number(rect, "length", "extent"), r.number(rect, "width", "extent")
    phi = r.number(rect, "orientation", "angle") if rect.find("orientation") is not None else 0.0
    cx, cy = r.point(r.child(rect, "center")) if rect.find("center") is not None else (0.0, 0.0)
    c, s = np.cos(phi), np.sin(phi)
    corners = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * [length, width]
    return np.stack([cx + corners[:, 0] * c - corners[:, 1] * s, cy + corners[:, 0] * s + corners[:, 1] * c], 1)


def _goal(r: _Reader, el) -> Goal:
    goal = Goal()
    if el.find("time") is not None:
        goal.time = r.interval(el.find("time"), "time", ordered=True)
    if el.find("velocity") is not None:
        goal.velocity = r.interval(el.find("velocity"), "speed", ordered=True)
    if el.find("orientation") is not None:
        goal.orientation = r.interval(el.find("orientation"), "angle")
    pos = el.find("position")
    if pos is not None:
        for shape in pos:
            if shape.tag == "rectangle":
                goal.polygons.append(_rectangle_polygon(r, shape))
            elif shape.tag == "polygon":
                goal.polygons.append(r.points(shape))
            elif shape.tag == "circle":
                cx, cy = r.point(r.child(shape, "center")) if shape.find("center") is not None else (0.0, 0.0)
                goal.polygons.append(_circle_polygon(cx, cy, r.number(shape, "radius", "extent")))
            elif shape.tag == "lanelet":
                goal.lanelets.append(r.ref(shape))
            elif shape.tag == "point":
                x, y = r.point(shape)
                goal.polygons.append(_circle_polygon(x, y, 0.5))
            else:
                r.fail(shape, "unknown goal position (expected rectangle, polygon, circle, lanelet or point)")
    return goal


def _planning_problem(r: _Reader, el) -> PlanningProblem:
    t, x, y, yaw, v = _state(r, r.child(el, "initialState"))
    goals = [_goal(r, g) for g in el.findall("goalState")]
    r.times(el, min([t] + [g.time[0] for g in goals if g.time]), max([t] + [g.time[1] for g in goals if g.time]))
    return PlanningProblem(id=r.ident(el), time=t, x=x, y=y, yaw=yaw, v=v, goals=goals)


def read_commonroad(path: str | os.PathLike, limits: ReadLimits = DEFAULT_LIMITS) -> CommonRoadScenario:
    """Read one CommonRoad XML file (format 2020a or 2018b), plain or gzip-compressed.

    Args:
        path: the file: ``.xml``, or ``.xml.gz`` (gzip data are told by their magic bytes, not the name).
        limits: bounds on what the file may hold (see :class:`ReadLimits`); the scenario keeps
            them for the conversion to a bank.

    Raises:
        CommonRoadError: the file is malformed (corrupt or cut-short gzip data too), beyond a
            limit, has a DTD, or misses a required element; the message names the file, the line
            and the element.
        OSError: the file cannot be opened.
    """
    path = Path(path)
    root = _parse_tree(path, limits)
    r = _Reader(path, limits)
    version = root.get("commonRoadVersion", "")
    if version not in ("2018a", "2018b", "2020a"):
        r.fail(root, f"commonRoadVersion={version[:40]!r}, expected 2018b or 2020a")
    text = root.get("timeStepSize", "")
    try:
        r.dt = dt = float(text)
    except ValueError:
        r.fail(root, f"timeStepSize={text[:40]!r} is not a number")
    if not limits.min_dt <= dt <= limits.max_dt:  # NaN too
        r.fail(root, f"timeStepSize={text[:40]!r} is outside [{limits.min_dt:g}, {limits.max_dt:g}] s "
                     "(ReadLimits.min_dt, max_dt)")
    lanelets = {}
    for k, el in enumerate(root.iterchildren("lanelet")):
        if k == limits.max_lanelets:
            r.fail(el, f"more than {limits.max_lanelets} lanelets (ReadLimits.max_lanelets)")
        lanelet = _lanelet(r, el)
        if lanelet.id in lanelets:
            r.fail(el, f"duplicate lanelet id {lanelet.id}")
        lanelets[lanelet.id] = lanelet
    skipped: list[str] = []
    obstacles, ids = [], set()
    for k, el in enumerate(root.iterchildren("dynamicObstacle", "staticObstacle", "obstacle")):
        if k == limits.max_obstacles:
            r.fail(el, f"more than {limits.max_obstacles} obstacles (ReadLimits.max_obstacles)")
        if el.tag in ("dynamicObstacle", "staticObstacle"):
            role = "dynamic" if el.tag == "dynamicObstacle" else "static"
        elif el.tag == "obstacle":  # 2018b
            role = (r.child(el, "role").text or "").strip()
            if role not in ("dynamic", "static"):
                r.fail(el, f"role {role[:40]!r}, expected 'dynamic' or 'static'")
        ob = _obstacle(r, el, role, skipped)
        if ob is not None:
            if ob.id in ids:
                r.fail(el, f"duplicate obstacle id {ob.id}")
            ids.add(ob.id)
            obstacles.append(ob)
    problems = [_planning_problem(r, el) for el in root.findall("planningProblem")]
    return CommonRoadScenario(
        path=path, version=version, benchmark_id=root.get("benchmarkID", Path(plain_name(path)).stem), dt=dt,
        lanelets=lanelets, obstacles=obstacles, planning_problems=problems, skipped=skipped, limits=limits,
    )
