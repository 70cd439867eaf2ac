"""Bounds on what the CommonRoad reader accepts: overflow, encodings, non-finite and huge values, counts, sizes."""

import dataclasses
import warnings

import numpy as np
import pytest

from sadrl.scenarios.builders import bank_nbytes, make_bank
from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError
from sadrl.scenarios.from_commonroad import extract_ego_scenarios, scenario_from_commonroad

from .test_commonroad_read import MINIMAL, _files, needs_shared

TRAJ_TIME = "<state><time><exact>1</exact></time>"  # the trajectory's one state (read column by column)
INIT_TIME = "<exact>0</exact></time>\n      <position><point><x>10"  # the obstacle's initial state
GOAL_END = "<intervalEnd>50</intervalEnd>"
STATE_TAIL = "<orientation><exact>0</exact></orientation><velocity><exact>20</exact></velocity></state>"


def _write(tmp_path, text, name="f.xml"):
    f = tmp_path / name
    f.write_bytes(text.encode() if isinstance(text, str) else text)
    return f


def _refused(tmp_path, text, match, limits=None):
    f = _write(tmp_path, text)
    with pytest.raises(CommonRoadError, match=match) as e:
        read_commonroad(f, limits=limits) if limits else read_commonroad(f)
    assert str(f) in str(e.value)
    return str(e.value)


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e309", "9" * 400, "1e18", "1e9", "1e30"])
def test_a_trajectory_time_step_that_overflows_or_is_huge_is_refused(tmp_path, value):
    text = MINIMAL.replace(TRAJ_TIME, f"<state><time><exact>{value}</exact></time>")
    _refused(tmp_path, text, r"f.xml:\d+: <exact>: ")


@pytest.mark.parametrize("value", ["inf", "1e309", "9" * 400, "-5"])
def test_an_initial_or_goal_time_step_out_of_range_is_refused(tmp_path, value):
    _refused(tmp_path, MINIMAL.replace(INIT_TIME, INIT_TIME.replace(">0<", f">{value}<")), r"f.xml:10: <exact>: ")
    _refused(tmp_path, MINIMAL.replace(GOAL_END, f"<intervalEnd>{value}</intervalEnd>"), r"f.xml:28: <intervalEnd>: ")


def test_a_reversed_goal_interval_is_refused(tmp_path):
    _refused(tmp_path, MINIMAL.replace(GOAL_END, "<intervalEnd>5</intervalEnd>"),
             r"f.xml:28: <time>: interval start 10 is above its end 5")


def test_invalid_utf8_is_a_commonroad_error_with_the_line(tmp_path):
    data = MINIMAL.encode().replace(b"<type>car</type>", b"<type>c\xff\xfer</type>")
    _refused(tmp_path, data, r"f.xml:7: malformed XML")
    _refused(tmp_path, b"\xff" * 10 + MINIMAL.encode(), r"f.xml:1: malformed XML")


@pytest.mark.parametrize("value", ["inf", "nan", "1e308", "0", "-0.1", "1e-9", "abc"])
def test_time_step_size_must_be_finite_and_in_range(tmp_path, value):
    _refused(tmp_path, MINIMAL.replace('timeStepSize="0.1"', f'timeStepSize="{value}"'), r"f.xml:1: <commonRoad>: timeStepSize")


@pytest.mark.parametrize("value", ["1e30", "inf", "-1e7", "1e309"])
def test_a_lanelet_coordinate_out_of_range_is_refused(tmp_path, value):
    text = MINIMAL.replace("<point><x>100</x><y>3.5</y>", f"<point><x>{value}</x><y>3.5</y>")
    _refused(tmp_path, text, r"f.xml:3: <x>: ")


@pytest.mark.parametrize("value", ["3.5e38", "1e4", "0", "1e-50", "inf"])
def test_a_vehicle_size_out_of_range_is_refused(tmp_path, value):
    _refused(tmp_path, MINIMAL.replace("<length>4.5</length>", f"<length>{value}</length>"), r"f.xml:8: <length>: ")


@pytest.mark.parametrize("old, new", [("<exact>0</exact>", "<exact>1e300</exact>"), ("<exact>20</exact>", "<exact>1e300</exact>")],
                         ids=["orientation", "velocity"])
def test_a_huge_angle_or_speed_is_refused(tmp_path, old, new):
    text = MINIMAL.replace(STATE_TAIL, STATE_TAIL.replace(old, new))
    _refused(tmp_path, text, r"f.xml:17: <exact>: '1e300' is outside")


def test_huge_ids_are_refused(tmp_path):
    _refused(tmp_path, MINIMAL.replace('<lanelet id="1">', f'<lanelet id="{"9" * 30}">'), r"f.xml:2: <lanelet>: attribute id=")


def test_a_file_spanning_more_than_the_longest_duration_is_refused(tmp_path):
    # 1e6 steps is a valid time step, but 1e5 s after the others at 0.1 s per step.
    text = MINIMAL.replace(TRAJ_TIME, "<state><time><exact>1000000</exact></time>")
    _refused(tmp_path, text, r"f.xml:\d+: <dynamicObstacle>: time steps 0 to 1000000 span 100000 s, above the limit of 3600 s")


@pytest.mark.parametrize("field, value, match", [
    ("max_bytes", 100, r"f.xml: \d+ bytes, above the limit of 100 bytes \(ReadLimits.max_bytes\)"),
    ("max_tags", 20, r"f.xml: more than 20 tags and attributes \(ReadLimits.max_tags\)"),
    ("max_depth", 4, r"f.xml:\d+: <\w+>: nested deeper than 4 elements \(ReadLimits.max_depth\)"),
    ("max_lanelets", 0, r"f.xml:2: <lanelet>: more than 0 lanelets \(ReadLimits.max_lanelets\)"),
    ("max_obstacles", 0, r"f.xml:6: <dynamicObstacle>: more than 0 obstacles \(ReadLimits.max_obstacles\)"),
    ("max_points", 1, r"f.xml:3: <leftBound>: 2 points, above the limit of 1 \(ReadLimits.max_points\)"),
    ("max_states", 0, r"f.xml:\d+: <trajectory>: 1 states, above the limit of 0 \(ReadLimits.max_states\)"),
    ("max_time_step", 10, r"f.xml:28: <intervalEnd>: '50' is outside \[0, 10\]"),
    ("max_duration", 2.0, r"f.xml:\d+: <planningProblem>: time steps 0 to 50 span 5 s, above the limit of 2 s"),
    ("max_coordinate", 50.0, r"f.xml:3: <x>: '100' is outside \[-50, 50\]"),
])
def test_every_limit_is_an_argument(tmp_path, field, value, match):
    _refused(tmp_path, MINIMAL, match, limits=dataclasses.replace(DEFAULT_LIMITS, **{field: value}))


def test_limits_are_frozen_and_checked():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_LIMITS.max_bytes = 1
    with pytest.raises(ValueError, match="min_dt"):
        ReadLimits(min_dt=1.0, max_dt=0.5)
    with pytest.raises(ValueError, match="max_states"):
        ReadLimits(max_states=-1)


def test_the_reader_keeps_its_limits_for_the_conversion(tmp_path):
    f = _write(tmp_path, MINIMAL)
    small = ReadLimits(max_bank_bytes=bank_nbytes(S=1, L=1, P=26, N=1, T=2, itemsize=8) - 1)  # 1 lane of 100 m, 1 step
    sc = read_commonroad(f, limits=small)
    assert sc.limits is small and read_commonroad(f).limits == DEFAULT_LIMITS
    with pytest.raises(CommonRoadError, match=r"f.xml: the bank would take 837 bytes, above the limit of 836 bytes"):
        scenario_from_commonroad(sc)
    long = _write(tmp_path, MINIMAL.replace(TRAJ_TIME, "<state><time><exact>80</exact></time>"), "long.xml")
    assert len(extract_ego_scenarios(read_commonroad(long), min_duration=1.0)) == 1
    with pytest.raises(CommonRoadError, match=r"long.xml: the bank of 1 egos would take \d+ bytes, above the limit of 836 bytes"):
        extract_ego_scenarios(read_commonroad(long, limits=small), min_duration=1.0)


def test_a_bank_that_a_small_dt_would_make_huge_is_refused_before_it_is_allocated(tmp_path):
    sc = read_commonroad(_write(tmp_path, MINIMAL))
    with pytest.raises(CommonRoadError, match=r"the bank would take \d+ bytes, above the limit"):
        scenario_from_commonroad(sc, dt=1e-9)
    with pytest.raises(CommonRoadError, match=r"f.xml: lane of lanelet\(s\) \[1\]: \d+ points at spacing 1e-05 m, above "
                                               r"the limit of \d+ \(ReadLimits.max_lane_points\)"):
        scenario_from_commonroad(sc, spacing=1e-5)


def test_lanes_the_bank_cannot_hold_are_refused(tmp_path):
    touching = MINIMAL.replace("<point><x>100</x><y>3.5</y>", "<point><x>100</x><y>0</y>")
    with pytest.raises(CommonRoadError, match=r"f.xml: lane of lanelet\(s\) \[1\]: its bounds touch"):
        scenario_from_commonroad(read_commonroad(_write(tmp_path, touching)))
    short = MINIMAL.replace("<x>100</x>", "<x>0.5</x>")
    with pytest.raises(CommonRoadError, match=r"f.xml: lane of lanelet\(s\) \[1\]: 0.5 m long, shorter than 1 m"):
        scenario_from_commonroad(read_commonroad(_write(tmp_path, short)))


def test_bank_nbytes_is_what_make_bank_allocates(tmp_path):
    sc = read_commonroad(_write(tmp_path, MINIMAL))
    scenarios = [scenario_from_commonroad(sc), scenario_from_commonroad(sc, dt=0.05)]
    bank = make_bank(scenarios)
    real = sum(v.numel() * v.element_size() for v in bank.values())
    S, L, P = bank.lane_xy.shape[:3]
    N, T = bank.veh_x.shape[1:]
    assert bank_nbytes(S, L, P, N, T, itemsize=4) == real


@needs_shared
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_every_shared_file_reads_at_a_fifth_of_the_default_limits():
    """A fifth of each count and extent limit still reads every shared recording."""
    names = ("max_bytes", "max_tags", "max_lanelets", "max_obstacles", "max_points", "max_states", "max_duration",
             "max_coordinate")
    tight = dataclasses.replace(DEFAULT_LIMITS, **{n: type(getattr(DEFAULT_LIMITS, n))(getattr(DEFAULT_LIMITS, n) / 5)
                                                   for n in names})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for path in _files():
            sc = read_commonroad(path, limits=tight)
            assert np.isfinite(sc.dt)
