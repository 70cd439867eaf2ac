"""Reading CommonRoad XML: every shared file, checked against SOURCES.md's independent statistics; bad input."""

import re
import warnings
from pathlib import Path

import pytest

from sadrl.scenarios.commonroad_limits import ReadLimits
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError

SHARED = Path(__file__).resolve().parents[2] / "shared" / "scenarios"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"no shared scenarios at {SHARED}")


def _stats():
    """Rows of the statistics tables in SOURCES.md (made with xml.etree, not by sadrl)."""
    rows = {}
    for line in (SHARED / "SOURCES.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 13 and cells[0].endswith(".xml") and re.fullmatch(r"[\d.]+", cells[2] or "x"):
            rows[cells[0]] = cells
    return rows


def _files():
    if not SHARED.is_dir():
        return []
    return sorted(p for d in ("commonroad", "commonroad-synthetic") for p in (SHARED / d).glob("*.xml"))


@needs_shared
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("path", _files(), ids=lambda p: p.name)
def test_every_shared_file_loads_as_sources_md_counts(path):
    stats = _stats()[path.name]
    _, version, dt, _, lanelets, dynamic, prediction, _, last_step, static, problems, goal_region, _ = stats
    sc = read_commonroad(path)
    assert sc.version == version and sc.dt == float(dt)
    assert len(sc.lanelets) == int(lanelets)
    dyn = [o for o in sc.obstacles if o.role == "dynamic"]
    if prediction == "occupancySet":  # not replayable: skipped with a warning naming each
        assert dyn == [] and sum("occupancy set" in s for s in sc.skipped) == int(dynamic)
    else:
        assert len(dyn) == int(dynamic)
        assert max((int(o.time[-1]) for o in dyn), default=0) == int(last_step)
    assert len([o for o in sc.obstacles if o.role == "static"]) == int(static)
    assert len(sc.planning_problems) == int(problems)
    assert any(p.goals for p in sc.planning_problems) == (goal_region == "yes")
    for lanelet in sc.lanelets.values():
        assert lanelet.left.shape[1] == 2 and len(lanelet.centre) >= 2


@needs_shared
def test_late_entering_vehicles_keep_their_first_step():
    sc = read_commonroad(SHARED / "commonroad" / "DEU_LocationBLower-2_5_T-1.xml")
    assert max(int(o.time[0]) for o in sc.obstacles) == 903


@needs_shared
def test_skipped_obstacles_are_named_in_a_warning():
    with pytest.warns(UserWarning, match=r"DEU_LocationALower-28_1_S-1.xml: obstacle \d+ skipped: it has an occupancy"):
        read_commonroad(SHARED / "commonroad" / "DEU_LocationALower-28_1_S-1.xml")


MINIMAL = """<commonRoad timeStepSize="0.1" commonRoadVersion="2020a" benchmarkID="T">
  <lanelet id="1">
    <leftBound><point><x>0</x><y>3.5</y></point><point><x>100</x><y>3.5</y></point></leftBound>
    <rightBound><point><x>0</x><y>0</y></point><point><x>100</x><y>0</y></point></rightBound>
  </lanelet>
  <dynamicObstacle id="2">
    <type>car</type>
    <shape><rectangle><length>4.5</length><width>1.8</width></rectangle></shape>
    <initialState>
      <time><exact>0</exact></time>
      <position><point><x>10</x><y>1.75</y></point></position>
      <orientation><exact>0</exact></orientation>
      <velocity><exact>20</exact></velocity>
    </initialState>
    <trajectory>
      <state><time><exact>1</exact></time><position><point><x>12</x><y>1.75</y></point></position>
        <orientation><exact>0</exact></orientation><velocity><exact>20</exact></velocity></state>
    </trajectory>
  </dynamicObstacle>
  <planningProblem id="3">
    <initialState>
      <time><exact>0</exact></time>
      <position><point><x>0</x><y>1.75</y></point></position>
      <orientation><exact>0</exact></orientation>
      <velocity><exact>15</exact></velocity>
    </initialState>
    <goalState>
      <time><intervalStart>10</intervalStart><intervalEnd>50</intervalEnd></time>
      <position><circle><radius>2</radius><center><x>90</x><y>1.75</y></center></circle></position>
    </goalState>
  </planningProblem>
</commonRoad>
"""


def test_a_minimal_file(tmp_path):
    f = tmp_path / "ok.xml"
    f.write_text(MINIMAL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a well-formed file reads without any warning
        sc = read_commonroad(f)
    assert sc.skipped == []
    (ob,) = sc.obstacles
    assert ob.time.tolist() == [0, 1] and ob.x.tolist() == [10.0, 12.0] and ob.v.tolist() == [20.0, 20.0]
    (pp,) = sc.planning_problems
    assert (pp.x, pp.y, pp.v) == (0.0, 1.75, 15.0) and pp.goals[0].time == (10, 50)
    assert pp.goals[0].polygons[0][:, 0].max() == pytest.approx(92.0)
    assert sc.lanelets[1].centre[:, 1].tolist() == [1.75, 1.75]


CIRCLE = """  <dynamicObstacle id="4">
    <type>car</type>
    <shape><circle><radius>1</radius></circle></shape>
    <initialState>
      <time><exact>0</exact></time>
      <position><point><x>30</x><y>1.75</y></point></position>
      <orientation><exact>0</exact></orientation>
      <velocity><exact>20</exact></velocity>
    </initialState>
  </dynamicObstacle>
"""
REPEATED = """      <state><time><exact>1</exact></time><position><point><x>99</x><y>1.75</y></point></position>
        <orientation><exact>0</exact></orientation><velocity><exact>5</exact></velocity></state>
"""


def test_a_skipped_shape_and_a_repeated_time_step_warn_and_nothing_else(tmp_path):
    f = tmp_path / "odd.xml"
    # Obstacle 2 gets a second state at step 1; obstacle 4 is a circle.
    text = MINIMAL.replace("    </trajectory>", REPEATED + "    </trajectory>", 1)
    f.write_text(text.replace("  <planningProblem", CIRCLE + "  <planningProblem", 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = read_commonroad(f)
    messages = [str(w.message) for w in caught]
    assert messages == [f"{f}: obstacle 2: 1 state(s) repeat a time step; the first state of each step is kept",
                        f"{f}: obstacle 4 skipped: shape <circle> is not a rectangle"]
    assert all(w.category is UserWarning for w in caught) and sc.skipped == messages
    (ob,) = sc.obstacles  # the circle is gone; of step 1 the first state stays
    assert ob.time.tolist() == [0, 1] and ob.x.tolist() == [10.0, 12.0]


def test_malformed_xml_names_file_and_line(tmp_path):
    f = tmp_path / "bad.xml"
    f.write_text(MINIMAL.replace("</lanelet>", "</lanelt>"))
    with pytest.raises(CommonRoadError, match=r"bad.xml:5: malformed XML"):
        read_commonroad(f)


def test_missing_element_names_file_line_and_element(tmp_path):
    f = tmp_path / "missing.xml"
    f.write_text(MINIMAL.replace("<orientation><exact>0</exact></orientation>\n      <velocity><exact>20",
                                 "<velocity><exact>20"))
    with pytest.raises(CommonRoadError, match=r"missing.xml:9: <initialState>: missing <orientation>"):
        read_commonroad(f)


def test_bad_number_is_named(tmp_path):
    f = tmp_path / "nan.xml"
    f.write_text(MINIMAL.replace("<length>4.5</length>", "<length>four</length>"))
    with pytest.raises(CommonRoadError, match=r"nan.xml:8: <length>: expected a number, got 'four'"):
        read_commonroad(f)


def test_entities_and_dtds_are_refused(tmp_path):
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>\n'
            + MINIMAL.replace('benchmarkID="T"', 'benchmarkID="&lol2;"'))
    f = tmp_path / "bomb.xml"
    f.write_text(bomb)
    with pytest.raises(CommonRoadError, match=r"bomb.xml:1: a document type declaration is not allowed"):
        read_commonroad(f)
    external = '<?xml version="1.0"?>\n<!DOCTYPE c SYSTEM "http://127.0.0.1:9/x.dtd">\n' + MINIMAL
    f.write_text(external)
    with pytest.raises(CommonRoadError, match="document type declaration"):
        read_commonroad(f)


def test_files_above_the_size_bound_are_refused(tmp_path):
    f = tmp_path / "big.xml"
    f.write_text(MINIMAL)
    with pytest.raises(CommonRoadError, match=r"big.xml: \d+ bytes, above the limit of 100 bytes"):
        read_commonroad(f, limits=ReadLimits(max_bytes=100))


def test_wrong_root_and_version(tmp_path):
    f = tmp_path / "root.xml"
    f.write_text("<scenario/>")
    with pytest.raises(CommonRoadError, match=r"root.xml:1: <scenario>: the root element must be <commonRoad>"):
        read_commonroad(f)
    f.write_text(MINIMAL.replace('"2020a"', '"2031z"'))
    with pytest.raises(CommonRoadError, match=r"commonRoadVersion='2031z'"):
        read_commonroad(f)
