"""HighwayEnv: specs, seeding, batching, partial resets, termination reasons, observations."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from sadrl.envs import observation as ob
from sadrl.envs.config import HighwayConfig, RewardConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import Termination
from sadrl.envs.observation import EGO_FEATURES, GOAL_FEATURES, NEIGHBOR_FEATURES, NEIGHBOR_SLOTS
from sadrl.scenarios.builders import random_traffic_bank
from sadrl.envs.observation import EGO_INDEX as EGO
from sadrl.envs.observation import NEIGHBOR_INDEX as NB
from sadrl.envs.observation import SLOT_INDEX as SLOT
from sadrl.envs.state import EgoState, HighwayState

from .conftest import devices
from .scenarios import LANE, bank, curved_road, free_road_goal, stopped_car_ahead


@pytest.fixture(scope="module")
def traffic():
    return random_traffic_bank(12, num_vehicles=24, horizon=120, seed=3)


def run_constant(env, action, steps):
    """Step with a constant action until every sub-env has finished once; return the outputs."""
    td = env.reset()
    outs = []
    for _ in range(steps):
        td["action"] = torch.as_tensor(action, dtype=torch.float32, device=env.device).expand(*env.batch_size, 2)
        td = env.step(td)
        outs.append(td["next"].clone())
        if td["next", "done"].all():
            break
        td = step_mdp(td)
    return outs


def first_end(outs, i=0):
    for k, o in enumerate(outs):
        if o["done"][i].item():
            return k, Termination(o["termination"][i].item()), o
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("device", devices())
@pytest.mark.parametrize("batch", [1, 5])
def test_check_env_specs_and_rollout(traffic, device, batch):
    env = HighwayEnv(traffic, batch_size=batch, device=device, seed=0)
    check_env_specs(env)
    r = env.rollout(30, break_when_any_done=False)
    assert r.shape == (batch, 30)
    for key in [("observation", "ego"), ("observation", "neighbors"), ("observation", "goal")]:
        assert r[key].dtype == torch.float32 and r[key].device.type == device
        assert torch.isfinite(r[key]).all()
    assert r["next", "observation", "ego"].shape[-1] == len(EGO_FEATURES)
    assert r["next", "observation", "neighbors"].shape[-2:] == (len(NEIGHBOR_SLOTS), len(NEIGHBOR_FEATURES))
    assert r["next", "observation", "goal"].shape[-1] == len(GOAL_FEATURES)


def test_same_seed_same_rollout_and_other_seed_differs(traffic):
    def roll(seed):
        env = HighwayEnv(traffic, batch_size=4, seed=seed)
        torch.manual_seed(0)  # the random actions of rollout()
        return env.rollout(80, break_when_any_done=False)

    a, b, c = roll(7), roll(7), roll(8)
    assert (a == b).all()
    assert not (a["state", "scenario"] == c["state", "scenario"]).all()


def test_batch_equals_single_sub_envs(traffic):
    """Sub-env i of a batch seeded k behaves exactly like a single env seeded k + i."""
    B, steps, seed = 4, 150, 11
    gen = torch.Generator().manual_seed(0)
    actions = (torch.rand(steps, B, 2, generator=gen) * 2 - 1) * torch.tensor([0.05, 3.0])
    batched = HighwayEnv(traffic, batch_size=B, seed=seed)
    singles = [HighwayEnv(traffic, batch_size=1, seed=seed + i) for i in range(B)]

    def drive(env, acts):
        td, outs = env.reset(), []
        for a in acts:
            td["action"] = a
            td, td_next = env.step_and_maybe_reset(td)
            outs.append(td["next"].exclude("state").clone())
            td = td_next
        return torch.stack(outs, dim=-1)

    out_b = drive(batched, actions)
    ends = out_b["done"].sum().item()
    assert ends > B  # episodes ended and sub-envs were reset along the way
    for i, env in enumerate(singles):
        out_i = drive(env, actions[:, i : i + 1])
        torch.testing.assert_close(out_b[i : i + 1].to_dict(), out_i.to_dict(), rtol=1e-5, atol=1e-5)


def test_goal_reached():
    env = HighwayEnv(bank(free_road_goal(speed=20.0, goal=(150.0, 250.0))), seed=0)
    k, reason, out = first_end(run_constant(env, [0.0, 0.0], 200))
    assert reason is Termination.GOAL_REACHED
    assert k + 1 == math.ceil((150.0 - 50.0) / (20.0 * 0.1))  # the first step whose centre is past s = 150
    assert out["terminated"].item() and not out["truncated"].item()
    assert out["reward"].item() == 1.0


def test_collision_with_a_stopped_car():
    env = HighwayEnv(bank(stopped_car_ahead(gap=30.0)), seed=0)
    k, reason, out = first_end(run_constant(env, [0.0, 0.0], 100))
    assert reason is Termination.COLLISION
    # contact when the bumper gap (30 m minus half lengths 2.254 + 2.25) is covered at 20 m/s
    assert k + 1 == math.ceil((30.0 - 2.254 - 2.25) / 2.0)
    assert out["terminated"].item() and out["reward"].item() == -1.0


def test_a_collision_on_the_step_that_reaches_the_goal_counts_as_a_collision():
    # The goal from s = 75 m is reached on step 13 (centre at 50 + 13 * 2 m); the stopped car
    # 30 m ahead is hit on the same step (see the test above).
    def end(goal, gap):
        sc = free_road_goal(speed=20.0, goal=goal, horizon=100)
        if gap is not None:
            sc.tracks = stopped_car_ahead(gap=gap).tracks
        k, reason, out = first_end(run_constant(HighwayEnv(bank(sc), seed=0), [0.0, 0.0], 100))
        return k + 1, reason, out["reward"].item()

    assert end((75.0, 250.0), None) == (13, Termination.GOAL_REACHED, 1.0)
    assert end((900.0, 950.0), 30.0) == (13, Termination.COLLISION, -1.0)
    assert end((75.0, 250.0), 30.0) == (13, Termination.COLLISION, -1.0)


def test_termination_priority_collision_offroad_goal_standstill_timeout():
    from itertools import combinations

    from sadrl.envs.metrics import termination_code

    order = [Termination.COLLISION, Termination.OFFROAD, Termination.GOAL_REACHED, Termination.STANDSTILL,
             Termination.TIMEOUT]  # the arguments' order, highest priority first
    for n in range(1, 6):
        for held in combinations(range(5), n):
            flags = [torch.tensor([k in held]) for k in range(5)]
            assert Termination(int(termination_code(*flags))) is order[min(held)], held
    assert int(termination_code(*[torch.tensor([False])] * 5)) == Termination.RUNNING


def test_timeout_at_the_horizon_truncates():
    env = HighwayEnv(bank(free_road_goal(goal=(900.0, 950.0), horizon=40)), seed=0)
    k, reason, out = first_end(run_constant(env, [0.0, 0.0], 100))
    assert reason is Termination.TIMEOUT and k + 1 == 40
    assert out["truncated"].item() and not out["terminated"].item()
    assert out["reward"].item() == -1.0


def test_timeout_past_the_goal_interval_terminates():
    env = HighwayEnv(bank(free_road_goal(goal=(900.0, 950.0), horizon=100, goal_time=(0.0, 2.0))), seed=0)
    k, reason, out = first_end(run_constant(env, [0.0, 0.0], 100))
    assert reason is Termination.TIMEOUT and k + 1 == 21  # t = 2.1 s > 2.0 s
    assert out["terminated"].item() and not out["truncated"].item()


def test_standstill():
    cfg = HighwayConfig(standstill_time=2.0)
    env = HighwayEnv(bank(free_road_goal(speed=5.0, goal=(900.0, 950.0), horizon=200)), config=cfg, seed=0)
    k, reason, out = first_end(run_constant(env, [0.0, -5.0], 200))
    assert reason is Termination.STANDSTILL
    # stops after 1 s (5 m/s at -5 m/s^2), below 0.5 m/s from t = 0.9 s; then more than 2 s
    assert 29 <= k + 1 <= 31
    assert out["terminated"].item()
    assert env.reset()["state", "ego", "v"][0] == 5.0


@pytest.mark.parametrize("compile", [False, True])
def test_braking_at_standstill_stays_put_unless_reverse_is_allowed(compile):
    scenario = free_road_goal(speed=0.0, goal=(900.0, 950.0), horizon=200)
    env = HighwayEnv(bank(scenario), config=HighwayConfig(compile=compile), seed=0)
    start = env.reset()["state", "ego"][0]  # the rear axle's position
    outs = run_constant(env, [0.0, -11.5], 20)  # 2 s, before the standstill time ends the episode
    assert len(outs) == 20
    for out in outs:
        ego = out["state", "ego"][0]
        assert abs(ego["x"] - start["x"]) <= 1e-6 and abs(ego["y"] - start["y"]) <= 1e-6
        assert ego["v"].item() == 0.0
    env = HighwayEnv(bank(scenario), config=HighwayConfig(allow_reverse=True), seed=0)
    ego = run_constant(env, [0.0, -2.0], 10)[-1]["state", "ego"][0]
    assert ego["v"].item() == pytest.approx(-2.0) and (ego["x"] - start["x"]).item() == pytest.approx(-1.0, abs=1e-4)


def test_offroad_when_steering_away():
    env = HighwayEnv(bank(free_road_goal(goal=(900.0, 950.0))), seed=0)
    outs = run_constant(env, [0.4, 0.0], 200)
    k, reason, out = first_end(outs)
    assert reason is Termination.OFFROAD and out["terminated"].item()
    ego = out["state", "ego"][0]
    # The left road edge is at y = 3 * 3.5 - 0.5 * 3.5 = 8.75 m (middle lane centre y = 3.5).
    b = env.config.vehicle.b
    cy, psi = ego["y"] + b * torch.sin(ego["yaw"]), ego["yaw"]
    hl, hw = env.config.vehicle.length / 2, env.config.vehicle.width / 2
    top = cy + hl * torch.sin(psi).abs() + hw * torch.cos(psi)
    assert top > 8.75
    prev = outs[k - 1]["state", "ego"][0]
    cy0, psi0 = prev["y"] + b * torch.sin(prev["yaw"]), prev["yaw"]
    assert cy0 + hl * torch.sin(psi0).abs() + hw * torch.cos(psi0) <= 8.75


def test_partial_reset_only_resets_finished_sub_envs():
    scen = bank(free_road_goal(goal=(90.0, 200.0)), free_road_goal(goal=(900.0, 950.0), horizon=150))
    env = HighwayEnv(scen, batch_size=2, seed=0)
    env.fix_scenarios([0, 1])
    td = env.reset()
    seen_reset = False
    for _ in range(60):
        td["action"] = torch.zeros(2, 2)
        td, td_next = env.step_and_maybe_reset(td)
        if td["next", "done"][0].item():
            assert td_next["state", "t"][0] == 0 and td_next["state", "scenario"][0] == 0
            assert td_next["state", "t"][1] == td["next", "state", "t"][1]  # the other one goes on
            torch.testing.assert_close(td_next["state", "ego"][1].to_dict(), td["next", "state", "ego"][1].to_dict())
            seen_reset = True
        td = td_next
    assert seen_reset
    assert td["state", "t"][1] == 60


def test_fixed_scenarios_are_replayed(traffic):
    env = HighwayEnv(traffic, batch_size=3, seed=0)
    env.fix_scenarios([5, 5, 2])
    r = env.rollout(200, break_when_any_done=False)
    assert set(r["state", "scenario"][0].tolist()) == {5} and set(r["state", "scenario"][2].tolist()) == {2}
    with pytest.raises(ValueError, match="fix_scenarios"):
        env.fix_scenarios([0, 1, 99])


def test_observation_on_a_hand_built_scene():
    sc = stopped_car_ahead(gap=40.0)
    from sadrl.scenarios.builders import follow_lane

    sc.tracks.append(follow_lane(sc.lanes[0], 40.0, 25.0, sc.horizon + 1, sc.dt, length=5.0))  # left follower
    sc.tracks.append(follow_lane(sc.lanes[2], 300.0, 30.0, sc.horizon + 1, sc.dt))  # right lane, out of range
    env = HighwayEnv(bank(sc), seed=0)
    obs = env.reset()["observation"]
    ego, nb, goal = obs["ego"][0], obs["neighbors"][0], obs["goal"][0]
    assert ego[EGO["speed"]] == pytest.approx(20.0 / 40.0)
    assert ego[EGO["lane_curvature"]] == 0.0 and ego[EGO["lane_width"]] == pytest.approx(1.0)
    assert ego[EGO["lane_index"]] == pytest.approx(0.5)  # middle of three lanes
    assert ego[EGO["lane_left_exists"]] == 1 and ego[EGO["lane_right_exists"]] == 1
    assert ego[EGO["lateral_offset"]] == pytest.approx(0.0, abs=1e-5)
    assert ego[EGO["heading_error"]] == pytest.approx(0.0, abs=1e-6)
    assert ego[EGO["left_edge_distance"]] == pytest.approx(1.5 * LANE / 10, abs=1e-5)
    assert ego[EGO["right_edge_distance"]] == pytest.approx(1.5 * LANE / 10, abs=1e-5)
    lead = nb[SLOT["lead"]]
    assert lead[NB["present"]] == 1
    assert lead[NB["gap"]] == pytest.approx((40.0 - 2.254 - 2.25) / 100.0, abs=1e-4)
    assert lead[NB["relative_speed"]] == pytest.approx(-20.0 / 40.0)
    lf = nb[SLOT["left_follower"]]
    assert lf[NB["present"]] == 1 and lf[NB["gap"]] == pytest.approx((10.0 - 2.254 - 2.5) / 100.0, abs=1e-4)
    assert lf[NB["lateral_offset"]] == pytest.approx(1.0, abs=1e-5)  # one lane (3.5 m) to the left
    assert lf[NB["relative_speed"]] == pytest.approx(5.0 / 40.0)
    for slot in ("follower", "left_lead", "right_lead", "right_follower"):
        assert nb[SLOT[slot], NB["present"]] == 0 and nb[SLOT[slot], NB["gap"]] == 1.0
    assert goal[0] == pytest.approx((800.0 - 50.0) / 500.0)
    assert goal[1] == pytest.approx(10.0 / 10.0)  # horizon 100 steps of 0.1 s
    # Decoded, the same scene in physical units.
    e, n = ob.decode_ego(obs["ego"], num_lanes=3), ob.decode_neighbors(obs["neighbors"], env.config.sensor_range)
    assert e.speed.item() == pytest.approx(20.0) and e.lane_index.item() == 1 and e.lane_index.dtype == torch.long
    assert e.lane_width.item() == pytest.approx(LANE) and bool(e.lane_left_exists) and bool(e.lane_right_exists)
    assert e.left_edge_distance.item() == pytest.approx(1.5 * LANE, abs=1e-4) and e.acceleration.item() == 0.0
    assert n.gap[0, SLOT["lead"]].item() == pytest.approx(40.0 - 2.254 - 2.25, abs=1e-2)
    assert n.relative_speed[0, SLOT["lead"]].item() == pytest.approx(-20.0)
    assert n.lateral_offset[0, SLOT["left_follower"]].item() == pytest.approx(LANE, abs=1e-4)
    assert n.present[0].tolist() == [False, True, True, False, False, False]
    assert torch.equal(ob.encode_ego(ob.decode_ego(obs["ego"], 3), 3), obs["ego"])


def test_state_is_named_and_starts_at_the_scenarios_ego(traffic):
    env = HighwayEnv(traffic, batch_size=3, seed=0)
    td = env.reset()
    assert set(td["state", "ego"].keys()) == set(EgoState._fields)
    assert env.observation_spec["state"].is_in(td["state"])
    ego, scen, b = EgoState.from_tensordict(td["state", "ego"]), td["state", "scenario"], env.config.vehicle.b
    # The scenario gives the box centre; the KS state holds the rear axle, b behind it.
    torch.testing.assert_close(ego.x + b * torch.cos(ego.yaw), traffic.ego_x[scen].float())
    torch.testing.assert_close(ego.y + b * torch.sin(ego.yaw), traffic.ego_y[scen].float())
    torch.testing.assert_close(ego.v, traffic.ego_v[scen].float())
    assert (ego.steer == 0).all()
    state = HighwayState.from_tensordict(td["state"])
    assert all(torch.equal(a, b) for a, b in zip(state.ego, ego))
    assert torch.equal(state.t, torch.zeros(3, dtype=torch.long))
    after = env.step(td.set("action", torch.zeros(3, 2)))["next", "state"]
    assert torch.equal(after["t"], torch.ones(3, dtype=torch.long)) and set(after.keys()) == set(HighwayState._fields) - {"reactive"}  # off


def test_curved_road_lane_frame():
    env = HighwayEnv(bank(curved_road(radius=300.0)), seed=0)
    td = env.reset()
    ego = td["observation", "ego"][0]
    assert ego[EGO["lateral_offset"]] == pytest.approx(0.0, abs=2e-3)
    assert ego[EGO["heading_error"]] == pytest.approx(0.0, abs=0.01)
    assert ego[EGO["lane_width"]] * ob.LATERAL_SCALE == pytest.approx(LANE)
    # A left-hand curve: the middle lane's radius is 300 - 3.5 m.
    assert ego[EGO["lane_curvature"]] * ob.CURVATURE_SCALE == pytest.approx(1.0 / (300.0 - LANE), rel=1e-3)
    # Driving straight from the tangent point, the centre leaves the curve outwards (to the
    # right): after x metres the offset is sqrt(r^2 + x^2) - r (chords add at most 1 cm).
    out = run_constant(env, [0.0, 0.0], 10)
    r = 300.0 - LANE
    for k, o in enumerate(out):
        x = 20.0 * 0.1 * (k + 1)
        d = o["observation", "ego"][0, EGO["lateral_offset"]].item() * LANE
        assert d == pytest.approx(-(math.sqrt(r * r + x * x) - r), abs=0.02)


def test_nan_action_raises_and_out_of_range_is_clipped():
    env = HighwayEnv(bank(free_road_goal()), seed=0)
    td = env.reset()
    td["action"] = torch.tensor([[float("nan"), 0.0]])
    with pytest.raises(ValueError, match=r"NaN in 'action' of sub-env\(s\) \[0\]"):
        env.step(td)
    td = env.reset()
    td["action"] = torch.tensor([[0.0, 100.0]])
    fast = env.step(td)["next", "state", "ego", "v"][0]
    td = env.reset()
    td["action"] = torch.tensor([[0.0, 11.5]])
    assert env.step(td)["next", "state", "ego", "v"][0] == fast
    env0 = HighwayEnv(bank(free_road_goal()), config=HighwayConfig(invalid_action="zero"), seed=0)
    td = env0.reset()
    td["action"] = torch.tensor([[float("nan"), float("nan")]])
    assert all(torch.isfinite(x).all() for x in env0.step(td)["next", "state", "ego"].values())


def test_reward_weights_and_shaping_from_config():
    cfg = HighwayConfig(reward=RewardConfig(goal_reached=5.0, progress=0.1))
    env = HighwayEnv(bank(free_road_goal(speed=20.0, goal=(150.0, 250.0))), config=cfg, seed=0)
    outs = run_constant(env, [0.0, 0.0], 200)
    rewards = torch.stack([o["reward"][0, 0] for o in outs])
    torch.testing.assert_close(rewards[:-1], torch.full_like(rewards[:-1], 0.1 * 2.0), rtol=1e-4, atol=1e-4)
    assert rewards[-1] == pytest.approx(5.0 + 0.2, abs=1e-4)


@pytest.mark.slow
def test_compiled_step_matches_eager(traffic):
    """torch.compile (what the benchmark uses) changes speed, not results, and compiles the step
    once: a rollout with partial resets never fails the compiled step's guards."""
    torch._dynamo.reset()  # what tests before compiled at other batch sizes is not this env's recompilation
    eager = HighwayEnv(traffic, batch_size=6, seed=2)
    compiled = HighwayEnv(traffic, batch_size=6, seed=2, config=HighwayConfig(compile=True))
    torch.manual_seed(0)
    a = eager.rollout(120, break_when_any_done=False)
    torch.manual_seed(0)
    with torch._dynamo.config.patch(error_on_recompile=True):
        b = compiled.rollout(120, break_when_any_done=False)
    assert (a["next", "termination"] == b["next", "termination"]).all()
    assert a["next", "done"].sum() > 6
    torch.testing.assert_close(a.to_dict(), b.to_dict(), rtol=1e-4, atol=1e-4)


def test_neighbor_motion_reads_the_recordings_rates():
    """A lead braking at 3 m/s^2 from step 9 on and drifting left at 0.5 m/s, a left follower at
    constant speed: the observed acceleration and lateral speed are theirs, slot by slot."""
    from sadrl.scenarios.builders import follow_lane

    sc = free_road_goal(speed=20.0, goal=(800.0, 900.0), horizon=100)
    steps, dt = sc.horizon + 1, sc.dt
    v = torch.full((steps,), 25.0, dtype=torch.float64)
    v[10:] = (25.0 - 3.0 * dt * torch.arange(1, steps - 9, dtype=torch.float64)).clamp_min(0.0)
    lead = follow_lane(sc.lanes[1], 90.0, v, steps, dt)
    lead.y[:] = lead.y + 0.5 * dt * torch.arange(steps, dtype=torch.float64)  # straight road along x
    sc.tracks = [lead, follow_lane(sc.lanes[0], 30.0, 20.0, steps, dt)]
    env = HighwayEnv(bank(sc), seed=0, config=HighwayConfig(neighbor_motion=True))
    check_env_specs(env)
    r = env.rollout(20, lambda td: td.set("action", torch.zeros(1, 2)))
    motion = torch.cat((r["observation", "neighbor_motion"][0], r["next", "observation", "neighbor_motion"][0, -1:]))
    accel = motion[..., 0] * ob.ACCEL_SCALE
    lat = motion[..., 1] * ob.LATERAL_SPEED_SCALE
    # v[t] - v[t-1] over dt: 0 up to step 9, -3 m/s^2 from step 10 (step 0: its first step's).
    want = torch.zeros(21)
    want[10:] = -3.0
    torch.testing.assert_close(accel[:, SLOT["lead"]], want, atol=1e-3, rtol=0)
    torch.testing.assert_close(lat[:, SLOT["lead"]], torch.full((21,), 0.5), atol=1e-3, rtol=0)
    torch.testing.assert_close(motion[:, SLOT["left_follower"]], torch.zeros(21, 2), atol=1e-4, rtol=0)
    empty = [SLOT[k] for k in ("left_lead", "follower", "right_lead", "right_follower")]
    assert (motion[:, empty] == 0).all()
    # Without the setting, the paper's observation alone.
    assert "neighbor_motion" not in HighwayEnv(bank(sc), seed=0).observation_spec["observation"].keys()
    with pytest.raises(ValueError, match="neighbor_motion needs open-loop replay"):
        from sadrl.envs.reactive import ReactiveConfig
        HighwayConfig(neighbor_motion=True, reactive=ReactiveConfig(vehicles=2))


def test_a_checkpoint_trained_with_neighbor_motion_is_evaluated_with_it(tmp_path):
    from tensordict.nn import InteractionType, set_interaction_type

    from sadrl.evaluate import evaluate
    from sadrl.evaluation_report import checkpoint_policy
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.networks import make_option_actor
    from sadrl.trainers.checkpoints import save_checkpoint

    bank = random_traffic_bank(4, seed=3)
    env, _ = make_env(bank, batch_size=1, config=HighwayConfig(neighbor_motion=True))
    torch.manual_seed(0)
    actor = make_option_actor(env, hidden=(8,))
    assert ("observation", "neighbor_motion") in actor.module[0].in_keys  # the flattener reads it
    ckpt = save_checkpoint(tmp_path / "a.pt", {"actor": actor.state_dict(),
                                               "config": "network:\n  hidden: [8]\nenv:\n  neighbor_motion: true\n"})
    loaded, _ = checkpoint_policy(str(ckpt), bank)  # a plain env would not fit its first layer
    td = env.reset()
    with set_interaction_type(InteractionType.DETERMINISTIC):
        torch.testing.assert_close(loaded(td.clone())["logits"], actor(td.clone())["logits"])
    assert evaluate(loaded, bank).episodes == 4  # evaluate builds its env with the motion entry
