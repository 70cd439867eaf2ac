"""Reactive replay: a follower that would drive into a braking ego switches to IDM, and only then."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from sadrl.envs import HighwayConfig, HighwayEnv, Termination
from sadrl.envs.reactive import ReactiveConfig, ReactiveState, empty_state, overlay, recorded_at, switch_on
from sadrl.envs.state import TrafficState
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import ConstantOption
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import follow_lane

from tests.scenarios import bank, free_road_goal

DT = 0.1


def follower_behind(gap=25.0, speed=20.0, horizon=300):
    """The ego at 20 m/s with a follower ``gap`` m (centre to centre) behind, in the same lane, at
    ``speed``, recorded at constant speed: it drives into an ego that brakes."""
    sc = free_road_goal(speed=20.0, goal=(900.0, 950.0), horizon=horizon)
    sc.tracks = [follow_lane(sc.lanes[1], 50.0 - gap, speed, horizon + 1, sc.dt)]
    return sc


def run(sc, accel, reactive=0, steps=None):
    """Drive the ego with acceleration ``accel(t)`` (steering 0); the per-step outputs and the env."""
    cfg = HighwayConfig(reactive=ReactiveConfig(vehicles=reactive))
    env = HighwayEnv(bank(sc), batch_size=1, config=cfg)
    td = env.reset()
    out = []
    for t in range(steps or sc.horizon):
        td["action"] = torch.tensor([[0.0, accel(t)]])
        td = env.step(td)
        out.append(td["next"].clone())
        if bool(td["next", "done"].all()):
            break
        td = step_mdp(td, keep_other=True)
    return out, env


def test_the_env_keeps_its_specs_and_the_state_has_the_slots_only_when_on():
    on = HighwayEnv(bank(follower_behind()), batch_size=3, config=HighwayConfig(reactive=ReactiveConfig(vehicles=2)))
    check_env_specs(on)
    td = on.reset()
    assert torch.equal(td["state", "reactive", "vehicle"], torch.full((3, 2), -1))
    off = HighwayEnv(bank(follower_behind()), batch_size=3)
    assert "reactive" not in off.reset()["state"].keys()


def test_a_steady_ego_leaves_the_follower_on_its_recording():
    # 25 m centre to centre at 20 m/s, no approach: IDM would brake it about 1 m/s^2, under the 3 of
    # the switch, so the reactive run is the open-loop run, step for step.
    sc = follower_behind(gap=25.0)
    a, _ = run(sc, lambda t: 0.0, reactive=2, steps=100)
    b, _ = run(sc, lambda t: 0.0, reactive=0, steps=100)
    assert all(bool((x["state", "reactive", "vehicle"] == -1).all()) for x in a)
    for x, y in zip(a, b):
        assert torch.equal(x["observation", "neighbors"], y["observation", "neighbors"])
        assert torch.equal(x["termination"], y["termination"])


def test_a_follower_that_would_drive_into_a_braking_ego_brakes_instead():
    sc = follower_behind(gap=25.0)
    brake = lambda t: -6.0 if t < 40 else 0.0  # noqa: E731  to a stop, then stand
    open_loop, _ = run(sc, brake, reactive=0)
    assert int(open_loop[-1]["termination"]) == int(Termination.COLLISION)
    reactive, env = run(sc, brake, reactive=1, steps=len(open_loop) + 20)
    codes = [int(x["termination"]) for x in reactive]
    assert int(Termination.COLLISION) not in codes
    switched = [i for i, x in enumerate(reactive) if int(x["state", "reactive", "vehicle"][0, 0]) == 0]
    assert switched and switched[0] < len(open_loop)
    # It stays behind the ego, where the observation and the picture put it too.
    last = reactive[-1]
    ego_x = float(last["state", "ego", "x"]) + env.config.vehicle.b
    moved = env.moved_vehicles(last["state"], 0)
    assert moved[0][0] < ego_x - env.config.vehicle.length / 2 - 1.0
    assert float(env.bank.veh_x[0, 0, int(last["state", "t"])]) > ego_x  # its recording drove through
    follower = last["observation", "neighbors"][0, 3]  # the own lane's follower slot: present, clear of the ego
    assert bool(follower[3] > 0.5) and 1.0 < float(follower[0]) * env.config.sensor_range < 10.0


def test_the_follower_returns_to_its_recording_once_the_ego_drives_away():
    # A short brake makes the follower switch; the ego then accelerates away past the recorded speed,
    # and the follower catches up with its recording and replays it again.
    sc = follower_behind(gap=20.0, horizon=400)
    out, env = run(sc, lambda t: -5.0 if t < 15 else 2.5, reactive=1, steps=400)
    held = [int(x["state", "reactive", "vehicle"][0, 0]) for x in out]
    first = held.index(0)
    released = held.index(-1, first)
    assert first < 20 and released > first
    assert all(h == -1 for h in held[released:])
    assert not any(int(x["termination"]) == int(Termination.COLLISION) for x in out)


def test_positions_between_recorded_steps_are_interpolated():
    sc = follower_behind(gap=25.0)
    env = HighwayEnv(bank(sc), batch_size=1)
    scen, vehicle = torch.zeros(1, dtype=torch.long), torch.zeros(1, 1, dtype=torch.long)
    at = lambda tau: recorded_at(env._traffic, scen, vehicle, torch.tensor([[tau]]))  # noqa: E731
    x0 = float(env.bank.veh_x[0, 0, 7])
    assert float(at(7.0).x) == pytest.approx(x0)
    assert float(at(7.5).x) == pytest.approx(x0 + 0.5 * 20.0 * DT, abs=1e-4)  # 20 m/s over half a step
    assert float(at(7.5).s) - float(at(7.0).s) == pytest.approx(1.0, abs=1e-4)
    assert not bool(recorded_at(env._traffic, scen, -vehicle - 1, torch.tensor([[7.0]])).valid)


def _one(**fields):
    base = dict(x=0.0, y=0.0, cos_yaw=1.0, sin_yaw=0.0, v=20.0, length=5.0, width=2.0, valid=True, s=0.0, d=0.0,
                lane=1)
    base.update(fields)
    return TrafficState(*(torch.tensor([[base[k]]]) for k in TrafficState._fields))


def test_the_switch_is_idms_braking_against_the_threshold():
    # IDM behind the ego (a = 2, b = 3, T = 1 s, s0 = 2 m) at v = 20 m/s, approaching at 5 m/s:
    # s* = 2 + 20 + 20 * 5 / (2 sqrt 6) = 42.41 m; braking 2 (s*/gap)^2 > 3 for gap < 34.63 m.
    cfg = ReactiveConfig(vehicles=1)
    ego_v, ego_len, ego_w = torch.tensor([15.0]), 5.0, 2.0
    s_star = 2.0 + 20.0 + 20.0 * 5.0 / (2 * math.sqrt(6.0))
    limit = s_star / math.sqrt(1.5)

    def switches(gap, d=0.0, present=True):
        fol = _one(s=100.0 - gap - 5.0, d=d)  # bumper gap ``gap`` behind an ego at s = 100
        rs = switch_on(empty_state(1, 1), fol, torch.tensor([[4]]), torch.tensor([[present]]), torch.tensor([12]),
                       torch.tensor([100.0]), torch.tensor([0.0]), ego_v, ego_len, ego_w, cfg)
        return int(rs.vehicle[0, 0]) == 4, rs

    assert switches(limit - 0.05)[0] and not switches(limit + 0.05)[0]
    assert not switches(limit - 5, d=2.4)[0]  # beside the ego, not behind it
    assert not switches(limit - 5, present=False)[0]
    rs = switches(limit - 5)[1]
    assert float(rs.tau[0, 0]) == 12.0 and float(rs.v[0, 0]) == 20.0  # from its recorded state at that step


def test_a_full_batch_of_slots_takes_no_more_and_a_taken_vehicle_is_not_taken_twice():
    cfg = ReactiveConfig(vehicles=1)
    fol = _one(s=80.0)
    args = (torch.tensor([10]), torch.tensor([100.0]), torch.tensor([0.0]), torch.tensor([5.0]), 5.0, 2.0, cfg)
    full = ReactiveState(torch.tensor([[7]]), torch.tensor([[3.0]]), torch.tensor([[9.0]]))
    assert torch.equal(switch_on(full, fol, torch.tensor([[4]]), torch.tensor([[True]]), *args).vehicle, full.vehicle)
    two = ReactiveState(torch.tensor([[4, -1]]), torch.tensor([[3.0, 0.0]]), torch.tensor([[9.0, 0.0]]))
    assert torch.equal(switch_on(two, fol, torch.tensor([[4]]), torch.tensor([[True]]), *args).vehicle, two.vehicle)


def test_overlay_writes_the_moved_vehicles_columns_only():
    field = torch.arange(8.0).reshape(2, 4)
    out = overlay(field, torch.tensor([[2, -1], [-1, -1]]), torch.tensor([[50.0, 60.0], [70.0, 80.0]]))
    assert out.tolist() == [[0.0, 1.0, 50.0, 3.0], [4.0, 5.0, 6.0, 7.0]]


def test_evaluate_counts_no_collision_for_braking_when_followers_react():
    sc = follower_behind(gap=25.0)
    policy, off = ConstantOption("keep_lane/brake"), ShieldConfig(enabled=False)  # the shield would not brake
    replay = evaluate(policy, bank(sc, sc), batch_size=2, shield=off)
    react = evaluate(policy, bank(sc, sc), batch_size=2, shield=off,
                     config=HighwayConfig(reactive=ReactiveConfig(vehicles=2)))
    assert replay.shares["collision"] == 1.0 and not bool(replay.at_fault.any())
    assert react.shares["collision"] == 0.0


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="vehicles"):
        ReactiveConfig(vehicles=-1)
    with pytest.raises(ValueError, match="switch_decel"):
        ReactiveConfig(switch_decel=0.0)


def test_the_video_draws_a_reactive_follower_where_it_is():
    from sadrl.envs.render import TRAFFIC_RGB, EgoPose, FrameStyle, world_to_pixels
    from sadrl.watch import record_episodes

    sc, style = follower_behind(gap=25.0, horizon=100), FrameStyle(text=False)
    policy, off = ConstantOption("keep_lane/brake"), ShieldConfig(enabled=False)
    reactive, _ = record_episodes(policy, bank(sc), [0], config=HighwayConfig(reactive=ReactiveConfig(vehicles=1)),
                                  shield=off, style=style)
    replayed, _ = record_episodes(policy, bank(sc), [0], shield=off, style=style)
    # The step the replayed follower hits the ego: the ego drove the same in both episodes up to there.
    t = len(replayed[0]) - 1
    out, env = run(sc, lambda _: -3.5, reactive=1, steps=t)
    state = out[-1]["state"]
    assert int(state["t"]) == t
    yaw = float(state["ego", "yaw"])
    ego = EgoPose(float(state["ego", "x"]) + env.config.vehicle.b * math.cos(yaw), float(state["ego", "y"]), yaw, 0.0)

    def pixel(frame, x, y):
        col, row = (int(round(float(c))) for c in world_to_pixels(x, y, ego, style))
        return tuple(frame[row, col])

    moved = env.moved_vehicles(state, 0)[0]
    recorded = float(env.bank.veh_x[0, 0, t]), float(env.bank.veh_y[0, 0, t])
    assert moved[0] < recorded[0] - 8.0  # it lags its recording by more than a car length
    assert pixel(reactive[0][t], *moved[:2]) == TRAFFIC_RGB and pixel(replayed[0][t], *moved[:2]) != TRAFFIC_RGB
    assert pixel(replayed[0][t], *recorded) == TRAFFIC_RGB and pixel(reactive[0][t], *recorded) != TRAFFIC_RGB
