"""Writing CommonRoad 2020a XML: read-write-read keeps every value; the schema accepts what we write."""

import re
import warnings
from dataclasses import fields

import numpy as np
import pytest

import sadrl.io
import sadrl.scenarios.commonroad_write as cr
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_write import commonroad_xml, validate_commonroad_xml, write_commonroad

from .test_commonroad_read import MINIMAL, SHARED, _files, needs_shared

XSD = SHARED / "schema" / "2020a" / "XML_commonRoad_XSD.xsd"


def _same(a, b, where="scenario"):
    if isinstance(a, np.ndarray):
        assert a.shape == b.shape and (a == b).all(), where
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}[{k}]")
    elif hasattr(a, "__dataclass_fields__"):
        for f in fields(a):
            if f.name not in ("path", "version", "skipped"):
                _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _read_quietly(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_commonroad(path)


@needs_shared
@pytest.mark.parametrize("path", _files(), ids=lambda p: p.name)
def test_read_write_read_keeps_every_value(path, tmp_path):
    first = _read_quietly(path)
    again = read_commonroad(write_commonroad(first, tmp_path / path.name))
    assert again.version == "2020a"
    _same(first, again)


def _kinds(errors):
    return {re.sub(r"^line \d+: ", "", e) for e in errors}


@needs_shared
@pytest.mark.parametrize("path", _files(), ids=lambda p: p.name)
def test_what_we_write_adds_no_schema_error(path):
    """Written files validate; where the source breaks the schema, they break it no more than it does."""
    sc = _read_quietly(path)
    ours = _kinds(validate_commonroad_xml(commonroad_xml(sc), XSD))
    if sc.version == "2020a":
        assert ours <= _kinds(validate_commonroad_xml(path.read_bytes(), XSD))
    late = any(o.time[0] > 0 for o in sc.obstacles) or any(p.time > 0 for p in sc.planning_problems)
    no_goal = not all(p.goals for p in sc.planning_problems)
    if not late and not no_goal and path.name != "ZAM_Augmentation-1_1_T-1.xml":  # that one reuses an id
        assert ours == set()


def test_a_minimal_scenario_validates(tmp_path):
    f = tmp_path / "m.xml"
    f.write_text(MINIMAL)
    if not XSD.exists():
        pytest.skip(f"no schema at {XSD}")
    assert validate_commonroad_xml(commonroad_xml(read_commonroad(f)), XSD) == []


def test_writing_is_atomic(tmp_path, monkeypatch):
    f = tmp_path / "m.xml"
    f.write_text(MINIMAL)
    sc = read_commonroad(f)
    out = tmp_path / "out.xml"
    write_commonroad(sc, out)
    before = out.read_bytes()

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(sadrl.io.os, "fsync", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_commonroad(sc, out)
    assert out.read_bytes() == before  # the good file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.xml", "out.xml"]  # no temporary left


def test_written_numbers_are_exact_decimals():
    assert cr._num(0.1) == "0.1" and cr._num(1e-7) == "0.0000001" and cr._num(-3.133) == "-3.133"
    assert float(cr._num(1 / 3)) == 1 / 3


def test_numbers_written_a_sequence_at_a_time_are_each_numbers_text():
    values = [0.1, 1e-7, -3.133, 1 / 3, 2.0, -0.0, 1e22, 12.300000190734863, -5e-324, 7]
    texts = cr._nums(np.array(values, dtype=np.float64))
    assert texts == [cr._num(v) for v in values]
    assert texts[4:7] == ["2", "-0", "10000000000000000000000"]
    assert [float(t) for t in texts] == [float(v) for v in values]
