"""Writing CommonRoad 2020a XML that :func:`~sadrl.scenarios.commonroad_read.read_commonroad` reads back unchanged.

Also :func:`validate_commonroad_xml`, a check of the written bytes against a CommonRoad XSD.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from lxml import etree

from sadrl.io import atomic_write_bytes, atomic_write_gzip
from sadrl.scenarios.commonroad_types import CommonRoadScenario

__all__ = ["commonroad_xml", "write_commonroad", "validate_commonroad_xml"]

_DYNAMIC_TYPES = {"unknown", "car", "truck", "bus", "motorcycle", "bicycle", "pedestrian", "priorityVehicle",
                  "train", "taxi"}
_STATIC_TYPES = {"unknown", "parkedVehicle", "constructionZone", "roadBoundary"}


def _num(x: float) -> str:
    """Shortest text that reads back as the same float, without an exponent (xs:decimal)."""
    text = repr(float(x))  # shortest round-trip digits; numpy is only needed for exponent forms
    if "e" in text or "n" in text:
        return np.format_float_positional(float(x), unique=True, trim="-")
    return text[:-2] if text.endswith(".0") else text


def _sub(parent, tag: str, text: str | None = None, **attrib):
    el = etree.SubElement(parent, tag, {k: str(v) for k, v in attrib.items()})
    if text is not None:
        el.text = text
    return el


def _point_el(parent, x, y, tag="point"):
    p = _sub(parent, tag)
    _sub(p, "x", _num(x))
    _sub(p, "y", _num(y))
    return p


def _exact(parent, tag, value, integer=False):
    _sub(_sub(parent, tag), "exact", str(int(value)) if integer else _num(value))


def _interval(parent, tag, lo, hi, integer=False):
    el = _sub(parent, tag)
    fmt = (lambda v: str(int(v))) if integer else _num
    _sub(el, "intervalStart", fmt(lo))
    _sub(el, "intervalEnd", fmt(hi))


def _nums(values) -> list[str]:
    """:func:`_num` of each value, a sequence at a time (one ``repr`` pass; the rare exponent forms apart)."""
    values = list(map(float, values))
    texts = [t[:-2] if t.endswith(".0") else t for t in map(repr, values)]
    return [_num(v) if "e" in t or "n" in t else t for t, v in zip(texts, values)]


def _states_xml(tag: str, t, x, y, yaw, v) -> str:
    """States as XML text (one string, parsed once: building them element by element is slow)."""
    head, tail = f"<{tag}><position><point><x>", f"</exact></velocity></{tag}>"
    return "".join(f"{head}{xk}</x><y>{yk}</y></point></position><orientation><exact>{ak}</exact></orientation>"
                   f"<time><exact>{tk}</exact></time><velocity><exact>{vk}{tail}"
                   for tk, xk, yk, ak, vk in zip(map(str, map(int, t)), _nums(x), _nums(y), _nums(yaw), _nums(v)))


def _points_el(parent, tag: str, pts):
    """``<tag>`` holding one ``<point>`` per row of ``pts`` (as text, parsed once, like the states)."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    inner = "".join(f"<point><x>{x}</x><y>{y}</y></point>" for x, y in zip(_nums(pts[:, 0]), _nums(pts[:, 1])))
    el = etree.fromstring(f"<{tag}>{inner}</{tag}>")
    parent.append(el)
    return el


def _state_el(parent, tag, t, x, y, yaw, v):
    st = etree.fromstring(_states_xml(tag, [t], [x], [y], [yaw], [v]))
    parent.append(st)
    return st


def commonroad_xml(sc: CommonRoadScenario, author: str = "sadrl", affiliation: str = "sadrl",
                   source: str = "sadrl", date: str = "2026-01-01") -> bytes:
    """The scenario as CommonRoad 2020a XML (what :func:`read_commonroad` reads back unchanged).

    Everything the reader keeps is written; what it does not read (accelerations, line
    markings, traffic signs, the location) is not. The 2020a schema asks for an initial time
    of 0 for every obstacle: recordings with late-entering vehicles keep their real initial
    time, as the recordings themselves do, so such files do not validate against the schema.
    """
    root = etree.Element("commonRoad", {
        "commonRoadVersion": "2020a", "benchmarkID": sc.benchmark_id, "date": date, "author": author,
        "affiliation": affiliation, "source": source, "timeStepSize": _num(sc.dt),
    })
    loc = _sub(root, "location")
    _sub(loc, "geoNameId", "-999")
    _sub(loc, "gpsLatitude", "999")
    _sub(loc, "gpsLongitude", "999")
    tags = _sub(root, "scenarioTags")
    _sub(tags, "interstate")
    for ll in sc.lanelets.values():
        el = _sub(root, "lanelet", id=ll.id)
        for tag, pts in (("leftBound", ll.left), ("rightBound", ll.right)):
            _points_el(el, tag, pts)
        for p in ll.predecessors:
            _sub(el, "predecessor", ref=p)
        for s in ll.successors:
            _sub(el, "successor", ref=s)
        for tag, adj in (("adjacentLeft", ll.adjacent_left), ("adjacentRight", ll.adjacent_right)):
            if adj is not None:
                _sub(el, tag, ref=adj[0], drivingDir="same" if adj[1] else "opposite")
        _sub(el, "laneletType", "interstate")
    for role in ("static", "dynamic"):
        for ob in (o for o in sc.obstacles if o.role == role):
            el = _sub(root, f"{role}Obstacle", id=ob.id)
            types = _STATIC_TYPES if role == "static" else _DYNAMIC_TYPES
            _sub(el, "type", ob.type if ob.type in types else "unknown")
            rect = _sub(_sub(el, "shape"), "rectangle")
            _sub(rect, "length", _num(ob.length))
            _sub(rect, "width", _num(ob.width))
            _state_el(el, "initialState", ob.time[0], ob.x[0], ob.y[0], ob.yaw[0], ob.v[0])
            if role == "dynamic" and len(ob.time) > 1:
                states = (a[1:].tolist() for a in (ob.time, ob.x, ob.y, ob.yaw, ob.v))
                el.append(etree.fromstring(f"<trajectory>{_states_xml('state', *states)}</trajectory>"))
    for pp in sc.planning_problems:
        el = _sub(root, "planningProblem", id=pp.id)
        st = _sub(el, "initialState")
        _point_el(_sub(st, "position"), pp.x, pp.y)
        _exact(st, "velocity", pp.v)
        _exact(st, "orientation", pp.yaw)
        _exact(st, "yawRate", 0.0)
        _exact(st, "slipAngle", 0.0)
        _exact(st, "time", pp.time, integer=True)
        for goal in pp.goals:
            g = _sub(el, "goalState")
            if goal.time is not None:
                _interval(g, "time", *goal.time, integer=True)
            if goal.polygons or goal.lanelets:
                pos = _sub(g, "position")
                for poly in goal.polygons:
                    _points_el(pos, "polygon", poly)
                for lid in goal.lanelets:
                    _sub(pos, "lanelet", ref=lid)
            if goal.orientation is not None:
                _interval(g, "orientation", *goal.orientation)
            if goal.velocity is not None:
                _interval(g, "velocity", *goal.velocity)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_commonroad(sc: CommonRoadScenario, path: str | os.PathLike, **attrs) -> Path:
    """Write :func:`commonroad_xml` to ``path`` atomically (a temporary file, then a rename).

    A ``path`` ending in ``.gz`` gets the XML gzip-compressed (:func:`~sadrl.io.atomic_write_gzip`
    at level 6: a scenario's file is 4 % larger than at 9 and compressed in less than half the
    time; the same scenario gives the same bytes).
    """
    data = commonroad_xml(sc, **attrs)
    return atomic_write_gzip(path, data, level=6) if Path(path).name.lower().endswith(".gz") else atomic_write_bytes(path, data)


def validate_commonroad_xml(data: bytes, xsd: str | os.PathLike) -> list[str]:
    """Errors of ``data`` against a CommonRoad XSD (empty when it validates)."""
    schema = etree.XMLSchema(etree.parse(str(xsd), etree.XMLParser(no_network=True, resolve_entities=False)))
    doc = etree.fromstring(data, etree.XMLParser(no_network=True, resolve_entities=False, load_dtd=False))
    return [] if schema.validate(doc) else [f"line {e.line}: {e.message}" for e in schema.error_log]
