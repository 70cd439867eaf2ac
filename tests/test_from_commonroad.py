"""CommonRoad scenarios as banks: lanes, resampling, goals; every shared file with a goal runs in the env."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import Termination
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError, Obstacle
from sadrl.scenarios.from_commonroad import motion_time_step, resample_track, scenario_from_commonroad, time_step_of

from .test_commonroad_read import MINIMAL, SHARED, _files, needs_shared

NO_GOAL = {"ZAM_Zip-2_1_T-1.xml", "DEU_LocationALower-28_1_S-1.xml"}


@needs_shared
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("path", [p for p in _files() if p.name not in NO_GOAL], ids=lambda p: p.name)
def test_shared_files_become_valid_banks_that_start_clean(path):
    sc = read_commonroad(path)
    scenario = scenario_from_commonroad(sc, dt=0.1)
    bank = make_bank([scenario]).validate()
    env = HighwayEnv(bank, seed=0)
    td = env.reset()
    td["action"] = torch.zeros(1, 2)
    out = env.step(td)["next"]
    # Holding still for one step from the recorded start is neither a crash nor off the road.
    assert out["termination"].item() in (Termination.RUNNING, Termination.GOAL_REACHED)
    assert bank.goal_lanes.any()
    if scenario.goal_s is not None:
        assert scenario.goal_s[0] <= scenario.goal_s[1]


@needs_shared
@pytest.mark.parametrize("name", sorted(NO_GOAL))
def test_files_without_a_goal_are_refused_by_name(name):
    folder = "commonroad-synthetic" if name.startswith("ZAM") else "commonroad"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = read_commonroad(SHARED / folder / name)
    with pytest.raises(CommonRoadError, match=rf"{name}: planning problem \d+ has no goal state"):
        scenario_from_commonroad(sc)


@needs_shared
def test_highd_lanes_are_ordered_left_to_right():
    sc = read_commonroad(SHARED / "commonroad" / "DEU_LocationAUpper26-1_2675_T-150.cr.xml")
    scen = scenario_from_commonroad(sc)
    # This carriageway drives towards -x: its left is -y. Lane centres at the same x:
    ys = [float(np.interp(250.0, lane[:, 0].flip(0).numpy(), lane[:, 1].flip(0).numpy())) for lane in scen.lanes]
    assert ys == sorted(ys) and len(ys) == 3
    assert all(lane[0, 0] > lane[-1, 0] for lane in scen.lanes)  # driving direction kept


@needs_shared
def test_recordings_at_0_04_s_resample_to_0_1_s():
    sc = read_commonroad(SHARED / "commonroad" / "DEU_LocationBLower-2_5_T-1.xml")
    scen = scenario_from_commonroad(sc, dt=0.1)
    ob = next(o for o in sc.obstacles if o.time[0] == 0 and len(o.time) > 100)
    track = next(t for t in scen.tracks if abs(t.x[0].item() - ob.x[0]) < 1e-9 and abs(t.y[0].item() - ob.y[0]) < 1e-9)
    # Step k of the track is file step 2.5 k: check the file's own states at k = 2, 4, ...
    for k in (2, 4, 10, 20):
        j = int(round(k * 2.5))
        assert track.x[k].item() == pytest.approx(ob.x[j], abs=1e-9)
        assert track.y[k].item() == pytest.approx(ob.y[j], abs=1e-9)


def test_heading_is_interpolated_across_the_wrap():
    ob = Obstacle(1, "car", "dynamic", 4.0, 2.0, np.array([0, 1]), np.array([0.0, 1.0]), np.zeros(2),
                  np.array([math.pi - 0.1, -math.pi + 0.1]), np.array([10.0, 10.0]))
    tr = resample_track(ob, dt_file=1.0, dt=0.5, t0=0, steps=3)
    assert abs(abs(tr.yaw[1].item()) - math.pi) < 1e-9  # through pi, not through 0
    assert tr.x.tolist() == [0.0, 0.5, 1.0] and tr.start == 0


def test_late_entry_and_the_goal_from_a_minimal_file(tmp_path):
    f = tmp_path / "m.xml"
    f.write_text(MINIMAL.replace("<exact>0</exact></time>\n      <position><point><x>10",
                                 "<exact>3</exact></time>\n      <position><point><x>10").replace(
        "<time><exact>1</exact></time><position><point><x>12", "<time><exact>40</exact></time><position><point><x>12"))
    scen = scenario_from_commonroad(read_commonroad(f), dt=0.1)
    (track,) = scen.tracks
    assert track.start == 3 and len(track.x) == 38  # steps 3 .. 40 of the file
    assert scen.goal_time == pytest.approx((1.0, 5.0))
    assert scen.goal_s == pytest.approx((88.0, 92.0), abs=0.05)  # circle of radius 2 around x = 90
    assert scen.goal_lanes == [0] and scen.horizon == 40


def test_an_obstacle_on_the_ego_start_is_left_out(tmp_path):
    f = tmp_path / "self.xml"
    f.write_text(MINIMAL.replace("<point><x>10</x><y>1.75</y>", "<point><x>0.2</x><y>1.75</y>"))
    with pytest.warns(UserWarning, match=r"obstacle 2 starts where the ego starts"):
        scen = scenario_from_commonroad(read_commonroad(f))
    assert scen.tracks == []


@needs_shared
def test_every_long_enough_vehicle_of_a_recording_becomes_an_ego():
    from sadrl.scenarios.from_commonroad import extract_ego_scenarios

    sc = read_commonroad(SHARED / "commonroad" / "DEU_LocationAUpper26-1_263685_T-3760.cr.xml")
    dt_file = time_step_of(sc)  # 0.2 s: its states are 0.2 s apart (see below)
    long_enough = [o for o in sc.obstacles if o.role == "dynamic" and (o.time[-1] - o.time[0]) * dt_file >= 5.0]
    scenarios = extract_ego_scenarios(sc, dt=0.1, min_duration=5.0)
    assert len(scenarios) == len(long_enough) > 10
    for ob, scen in zip(long_enough, scenarios):
        assert scen.ego == (ob.x[0], ob.y[0], ob.yaw[0], ob.v[0])
        assert len(scen.tracks) < len(sc.obstacles)  # its own recording is not an obstacle
        assert all(not (abs(t.x[0].item() - ob.x[0]) < 1e-9 and t.start == 0) for t in scen.tracks)
        env = HighwayEnv(make_bank([scen]).validate(), seed=0)
        # The recorded end lies in the goal stretch: its s is the middle of the interval.
        end = torch.tensor([[ob.x[-1], ob.y[-1]]], dtype=torch.float32)
        from sadrl.envs.road import project_points

        s_end = project_points(env._road, torch.zeros(1, dtype=torch.long), end[:, :1], end[:, 1:]).s[0, 0, scen.ref_lane]
        assert s_end.item() == pytest.approx(0.5 * (scen.goal_s[0] + scen.goal_s[1]), abs=0.05)
        assert scen.goal_time[1] == pytest.approx((ob.time[-1] - ob.time[0]) * dt_file + 2.0)


def test_split_by_recording_keeps_recordings_apart():
    from sadrl.scenarios.from_commonroad import split_by_recording

    paths = [Path(f"rec{i}.xml") for i in range(10)]
    train, test = split_by_recording(paths, test_share=0.3, seed=1)
    assert len(test) == 3 and len(train) == 7 and not set(train) & set(test)
    assert split_by_recording(paths, 0.3, seed=1) == (train, test)
    assert split_by_recording(list(reversed(paths)), 0.3, seed=1) == (train, test)  # order does not matter


def _moving_file(tmp_path, factor: float, steps: int = 30):
    """MINIMAL with its vehicle driving ``factor`` times its stated 20 m/s at the stated 0.1 s."""
    states = "".join(
        f"<state><time><exact>{k}</exact></time><position><point><x>{10 + factor * 2.0 * k:g}</x><y>1.75</y></point>"
        "</position><orientation><exact>0</exact></orientation><velocity><exact>20</exact></velocity></state>"
        for k in range(1, steps + 1))
    text = MINIMAL.replace("<x>100</x>", "<x>400</x>").replace(
        MINIMAL[MINIMAL.index("<trajectory>") + len("<trajectory>"):MINIMAL.index("</trajectory>")], states)
    f = tmp_path / f"moving_{factor:g}.xml"
    f.write_text(text.replace("<intervalEnd>50</intervalEnd>", f"<intervalEnd>{steps}</intervalEnd>"))
    return read_commonroad(f)


def test_the_time_step_is_the_one_at_which_vehicles_move_at_their_speeds(tmp_path):
    consistent, doubled = _moving_file(tmp_path, 1.0), _moving_file(tmp_path, 2.0)
    assert motion_time_step(consistent) == pytest.approx(0.1) and time_step_of(consistent) == 0.1
    assert motion_time_step(doubled) == pytest.approx(0.2) and time_step_of(doubled) == 0.2
    assert time_step_of(_moving_file(tmp_path, 1.04)) == 0.1  # within 5 %: the file's own


def test_a_file_whose_positions_disagree_with_its_time_step_replays_at_the_recorded_speeds(tmp_path):
    doubled = _moving_file(tmp_path, 2.0)
    scen = scenario_from_commonroad(doubled, dt=0.1)
    (track,) = scen.tracks
    speed = (track.x[1:] - track.x[:-1]) / 0.1
    assert speed.numpy() == pytest.approx(20.0)  # the stated 20 m/s, not the 40 m/s of 0.1 s steps
    assert scen.horizon == 60 and scen.goal_time == pytest.approx((2.0, 6.0))  # 30 file steps of 0.2 s
    literal = scenario_from_commonroad(doubled, dt=0.1, time_step=0.1)  # the file taken at its word
    assert ((literal.tracks[0].x[1:] - literal.tracks[0].x[:-1]) / 0.1).numpy() == pytest.approx(40.0)


@needs_shared
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("path", [p for p in _files() if "commonroad-synthetic" not in str(p)], ids=lambda p: p.name)
def test_replayed_recordings_drive_at_their_recorded_speeds(path):
    from sadrl.scenarios.from_commonroad import extract_ego_scenarios

    egos = extract_ego_scenarios(read_commonroad(path), dt=0.1, min_duration=1.0)
    ratios = []
    for scen in egos[:3]:
        for t in scen.tracks:
            v = 0.5 * (t.v[1:] + t.v[:-1])
            moved = torch.hypot(t.x[1:] - t.x[:-1], t.y[1:] - t.y[:-1]) / 0.1
            ok = v > 1.0
            if int(ok.sum()) > 5:
                ratios.append(float((moved[ok] / v[ok]).median()))
    if not ratios:
        pytest.skip(f"{path.name}: no vehicle moves for long enough")
    assert np.median(ratios) == pytest.approx(1.0, abs=0.03)
