"""The pilot: lane changes end in the target lane's centre, keep lane holds a curve, limits hold."""

import math

import pytest
import torch

from .hierarchy_helpers import drive
from .scenarios import LANE, bank, free_road_goal, lane_y
from sadrl.envs.config import HighwayConfig
from sadrl.envs.dynamics import VEHICLE_TYPE_2, constrain_controls
from sadrl.envs.state import EgoState
from sadrl.envs.metrics import Termination
from sadrl.envs.observation import EGO_INDEX as EGO
from sadrl.modules.options import LONGITUDINAL, NUM_OPTIONS, OPTIONS, OptionConfig, option_index
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import arc_road, straight_road
from sadrl.scenarios.types import Scenario

OFF = ShieldConfig(enabled=False)


def lateral(td):
    return td["next", "observation", "ego"][0, EGO["lateral_offset"]].item() * LANE


def test_option_names_and_indices():
    assert len(OPTIONS) == NUM_OPTIONS == 12 and len(set(OPTIONS)) == 12
    assert OPTIONS[option_index("change_right", "hard_brake")] == "change_right/hard_brake"
    assert OPTIONS[option_index(0, 1)] == "keep_lane/maintain"
    with pytest.raises(ValueError, match="accelerations"):
        OptionConfig(accelerations=(1.0, 0.0))


@pytest.mark.parametrize("speed", [15.0, 25.0, 36.0])
@pytest.mark.parametrize("side,lanes,start", [("change_left", 3, 1), ("change_right", 3, 1), ("change_left", 2, 1),
                                                ("change_right", 4, 0)])
def test_lane_change_ends_in_the_target_lane_centre(speed, side, lanes, start):
    sc = free_road_goal(speed=speed, goal=(990.0, 1000.0), horizon=400, num_lanes=lanes, lane=start)
    duration = OptionConfig().lane_change_duration
    n = int(round(duration / sc.dt))
    first = option_index(side, "maintain")
    out, env, _ = drive(bank(sc), lambda t: first if t == 0 else option_index("keep_lane", "maintain"), n + 20,
                        shield=OFF)
    assert all(int(td["next", "termination"]) == Termination.RUNNING for td in out)  # never off the road
    end = out[n - 1]["next"]
    target = start - 1 if side == "change_left" else start + 1
    lane = round(end["observation", "ego"][0, EGO["lane_index"]].item() * (lanes - 1))
    assert lane == target
    assert abs(end["observation", "ego"][0, EGO["lateral_offset"]].item() * LANE) < 0.1
    assert abs(math.degrees(end["observation", "ego"][0, EGO["heading_error"]].item())) < 1.0
    assert int(end["pilot", "direction"]) == 0  # the maneuver is over after its duration
    assert int(out[n - 2]["next", "pilot", "direction"]) != 0
    # ...and the car stays there.
    assert all(abs(lateral(td)) < 0.1 for td in out[n:])


def curve(radius, speed, horizon=300):
    angle = min(1500.0 / radius, 3.0)
    lanes, widths = arc_road(3, radius, angle, LANE)
    r, phi = radius - LANE, 30.0 / (radius - LANE)  # middle lane, 30 m after its start
    return Scenario(lanes=lanes, widths=widths, ego=(r * math.sin(phi), -r * math.cos(phi), phi, speed),
                    horizon=horizon, goal_s=(0.85 * radius * angle, 0.9 * radius * angle), ref_lane=2)


@pytest.mark.parametrize("radius,speed", [(300.0, 20.0), (300.0, 30.0), (500.0, 36.0), (150.0, 15.0)])
def test_keep_lane_holds_the_centre_of_a_curve(radius, speed):
    out, _, _ = drive(bank(curve(radius, speed)), lambda t: option_index("keep_lane", "maintain"), 300, shield=OFF)
    assert len(out) > 150
    assert max(abs(lateral(td)) for td in out) < 0.2
    assert int(out[-1]["next", "termination"]) in (Termination.RUNNING, Termination.GOAL_REACHED, Termination.TIMEOUT)


def test_no_option_breaks_the_vehicle_limits():
    gen = torch.Generator().manual_seed(0)
    sc = free_road_goal(speed=5.0, goal=(990.0, 1000.0), horizon=600)
    plan = torch.randint(0, NUM_OPTIONS, (600,), generator=gen)
    out, env, _ = drive(bank(sc), lambda t: int(plan[t]), 600, shield=OFF, stop_when_done=True)
    p = VEHICLE_TYPE_2
    for td in out:
        u, x = td["action"], EgoState.from_tensordict(td["state", "ego"])
        assert (u[:, 0].abs() <= p.steer_rate_max + 1e-6).all()
        assert torch.allclose(constrain_controls(x, u, p), u, atol=1e-6)  # nothing left to clip
        assert (td["next", "state", "ego", "v"] >= 0).all()
        assert (td["next", "state", "ego", "steer"].abs() <= p.steer_max).all()


@pytest.mark.parametrize("part", LONGITUDINAL)
def test_longitudinal_parts_track_their_acceleration_and_stop_at_zero(part):
    sc = free_road_goal(speed=20.0, goal=(2990.0, 3000.0), horizon=100)
    out, _, _ = drive(bank(sc), lambda t: option_index("keep_lane", part), 60, shield=OFF, stop_when_done=False,
                      config=None)
    target = OptionConfig().accelerations[LONGITUDINAL.index(part)]
    first = out[0]["next", "state", "accel"].item()
    assert first == pytest.approx(target, abs=1e-3)
    speeds = [td["next", "state", "ego", "v"][0].item() for td in out]
    assert min(speeds) >= 0.0
    if target < 0:
        assert speeds[-1] == pytest.approx(0.0, abs=1e-4)  # braked to a stop, not beyond


def test_lane_change_is_committed_and_not_started_towards_a_missing_lane():
    sc = free_road_goal(speed=25.0, goal=(990.0, 1000.0), horizon=400, num_lanes=3, lane=0)
    # Leftmost lane: a change to the left does not start.
    out, _, _ = drive(bank(sc), lambda t: option_index("change_left", "maintain"), 20, shield=OFF)
    assert all(int(td["next", "pilot", "direction"]) == 0 for td in out)
    assert max(abs(lateral(td)) for td in out) < 0.05
    # A change to the right, then "change left" requests: ignored until it has ended.
    plan = lambda t: option_index("change_right" if t == 0 else "change_left", "maintain")  # noqa: E731
    out, _, _ = drive(bank(sc), plan, 45, shield=OFF)
    dirs = [int(td["next", "pilot", "direction"]) for td in out]
    assert dirs[:39] == [-1] * 39 and dirs[39] == 0
    assert round(out[39]["next", "observation", "ego"][0, EGO["lane_index"]].item() * 2) == 1


def test_pilot_state_is_cleared_by_partial_resets():
    sc = free_road_goal(speed=25.0, goal=(60.0, 70.0), horizon=400)  # goal 10 m ahead: ends quickly
    long_road = free_road_goal(speed=25.0, goal=(990.0, 1000.0), horizon=400)
    b = bank(sc, long_road)
    from sadrl.modules.baselines import ConstantOption
    from sadrl.modules.hierarchy import make_env, hierarchical_policy

    env, pilot = make_env(b, batch_size=2, shield=OFF)
    env.base_env.fix_scenarios([0, 1])
    policy = hierarchical_policy(ConstantOption("change_left/maintain"), pilot)
    r = env.rollout(12, policy, break_when_any_done=False)
    done = r["next", "done"][0, :, 0]
    k = int(done.nonzero()[0, 0])
    assert k < 10
    # Sub-env 0 finished at step k and was reset: its maneuver state starts afresh.
    assert int(r["pilot", "direction"][0, k + 1]) == 0 and float(r["pilot", "elapsed"][0, k + 1]) == 0.0
    assert int(r["next", "pilot", "direction"][0, k + 1]) == 1  # and a new change starts there
    assert float(r["pilot", "elapsed"][1, k + 1]) == pytest.approx((k + 1) * 0.1, abs=1e-5)  # the other runs on


# Low speed: a lane change braked to a stop (or driven slowly to its end) leaves the car
# aligned with the lane, and it drives on from there. No standstill time-out: the car stands.
STANDING = HighwayConfig(standstill_time=1000.0)
LOW_SPEEDS = (5.0, 8.0, 10.0, 12.0, 15.0)


def heading(td, i):
    return abs(math.degrees(td["next", "observation", "ego"][i, EGO["heading_error"]].item()))


def check_braked_change_then_drive_on(scenarios, hold_options, hold, on=200):
    """Sub-env ``i`` starts ``change_left`` with ``hold_options[i](t)``'s longitudinal part for ``hold`` steps,
    then drives on with ``keep_lane/accelerate`` for ``on`` steps."""
    n = len(scenarios)
    plan = lambda t: torch.tensor([option_index("change_left" if t == 0 else "keep_lane", h(t))  # noqa: E731
                                   if t < hold else option_index("keep_lane", "accelerate") for h in hold_options])
    out, _, _ = drive(bank(*scenarios), plan, hold + on, batch_size=n, scenarios=list(range(n)), shield=OFF,
                      config=STANDING, stop_when_done=False)
    end = out[hold - 1]["next"]
    for i in range(n):
        assert all(int(td["next", "termination"][i]) == Termination.RUNNING for td in out), i  # never off the road
        stopped = end["state", "ego", "v"][i].item() < 1e-3
        # Stopped, or the change is over (and some seconds of keep lane have passed): aligned.
        assert stopped or int(end["pilot", "direction"][i]) == 0, i
        assert heading(out[hold - 1], i) <= 2.0, (i, heading(out[hold - 1], i))
        # Driving on, the car returns to (or holds) a lane's centre.
        assert all(abs(td["next", "observation", "ego"][i, EGO["lateral_offset"]].item() * LANE) < 0.2
                   for td in out[-30:]), i


def long_road(speed):
    sc = free_road_goal(speed=speed, goal=(3990.0, 4000.0), horizon=2000, num_lanes=3, lane=1)
    sc.lanes, sc.widths = straight_road(3, LANE, 4000.0)
    return sc


@pytest.mark.parametrize("part", LONGITUDINAL)
def test_lane_change_at_low_speed_ends_aligned_whatever_the_longitudinal_part(part):
    # 36 s: at 5 m/s with maintain the change runs over 150 m (about 30 s).
    check_braked_change_then_drive_on([long_road(v) for v in LOW_SPEEDS], [lambda t: part] * len(LOW_SPEEDS), 360)


def test_lane_change_braked_to_a_stop_half_way_ends_aligned():
    # Maintain for 2 s (the car is half-way, at its largest heading), then brake or brake hard.
    speeds = (8.0, 11.0, 15.0, 20.0)
    holds = [lambda t, p=p: "maintain" if t < 20 else p for p in ("brake", "hard_brake")]
    check_braked_change_then_drive_on([long_road(v) for v in speeds for _ in holds], holds * len(speeds), 120)


def test_lane_change_braked_to_a_stop_on_a_curve_ends_aligned():
    scenarios = [curve(300.0, 12.0) for _ in range(3)]
    holds = [lambda t: "brake", lambda t: "hard_brake", lambda t: "maintain" if t < 15 else "hard_brake"]
    check_braked_change_then_drive_on(scenarios, holds, 80)


def test_the_pilot_remembers_the_last_lane_change_and_the_time_since_it_ended():
    sc = free_road_goal(speed=25.0, goal=(990.0, 1000.0), horizon=400, num_lanes=3, lane=0)
    plan = lambda t: option_index("change_right" if t == 0 else "keep_lane", "maintain")  # noqa: E731
    out, _, _ = drive(bank(sc), plan, 50, shield=OFF)
    last = [int(td["next", "pilot", "last"]) for td in out]
    since = [float(td["next", "pilot", "since"]) for td in out]
    assert last[:39] == [0] * 39 and last[39:] == [-1] * 11  # the change to the right ended at step 39
    assert since[39] == 0.0 and since[49] == pytest.approx(1.0, abs=1e-5)  # ten steps of 0.1 s later
