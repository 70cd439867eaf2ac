"""The shield: its predictions, its mask, its enforcement, and masked sampling."""

import pytest
import torch

from .hierarchy_helpers import drive
from .scenarios import bank, free_road_goal
from sadrl.modules.baselines import RandomOption
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.modules.networks import make_option_actor
from sadrl.modules.options import OPTIONS, option_index
from sadrl.envs.metrics import Termination
from sadrl.modules.shield import ShieldConfig, crossing_times, lane_change_safe, safest_allowed
from sadrl.scenarios.builders import follow_lane, make_bank, random_traffic_bank
from sadrl.scenarios.synthetic import generate


def allowed(td):
    return {OPTIONS[k] for k in td["action_mask"][0].nonzero()[:, 0].tolist()}


def test_lane_change_gap_rules():
    cfg = ShieldConfig(min_gap=5.0, min_ttc=3.0)
    present = torch.tensor([[True, True]])
    ok = lambda g, r: bool(lane_change_safe(torch.tensor([g]), torch.tensor([r]), present, cfg))  # noqa: E731
    assert ok([30.0, 30.0], [0.0, 0.0])
    assert not ok([4.0, 30.0], [0.0, 0.0])  # lead too close
    assert not ok([30.0, 4.0], [5.0, -5.0])  # follower too close even if slower
    assert not ok([20.0, 30.0], [-8.0, 0.0])  # lead 8 m/s slower: 2.5 s to contact
    assert ok([20.0, 30.0], [-6.0, 0.0])  # 3.3 s
    assert not ok([30.0, 25.0], [0.0, 10.0])  # follower 10 m/s faster: 2.5 s
    assert bool(lane_change_safe(torch.tensor([[1.0, 1.0]]), torch.zeros(1, 2), torch.tensor([[False, False]]), cfg))


def test_crossing_times_of_the_quintic():
    enter, leave = crossing_times(torch.tensor([3.5]), 1.61, 4.0)
    # The body enters the target lane after a lateral move of (3.5 - 1.61) / 2 = 0.945 m (27 %)
    # and leaves its own after 2.555 m (73 %): symmetric about the middle of the change.
    assert 0 < enter.item() < 2.0 < leave.item() < 4.0
    assert enter.item() + leave.item() == pytest.approx(4.0, abs=0.05)


def test_safest_allowed_keeps_allowed_options_and_replaces_the_others():
    mask = torch.zeros(3, 12, dtype=torch.bool)
    mask[:, [option_index("keep_lane", "brake"), option_index("keep_lane", "hard_brake")]] = True
    mask[2, option_index("change_left", "maintain")] = True
    req = torch.tensor([option_index("keep_lane", "brake"), option_index("keep_lane", "accelerate"),
                        option_index("change_left", "accelerate")])
    out = safest_allowed(req, mask)
    assert [OPTIONS[k] for k in out.tolist()] == ["keep_lane/brake", "keep_lane/brake", "change_left/maintain"]


def test_mask_blocks_missing_and_occupied_lanes():
    # Leftmost lane: no change to the left. A car beside us in the right lane: no change right.
    sc = free_road_goal(speed=25.0, goal=(990.0, 1000.0), horizon=300, num_lanes=2, lane=0)
    sc.tracks = [follow_lane(sc.lanes[1], 52.0, 25.0, sc.horizon + 1, sc.dt)]
    env, _ = make_env(bank(sc))
    td = env.reset()
    assert allowed(td) == {f"keep_lane/{p}" for p in ("accelerate", "maintain", "brake", "hard_brake")}
    # The same road with the neighbour lane free: both lateral parts that exist are allowed.
    sc.tracks = []
    env, _ = make_env(bank(sc))
    assert {o.split("/")[0] for o in allowed(env.reset())} == {"keep_lane", "change_right"}


@pytest.mark.parametrize("speed, starts", [(7.0, False), (9.0, True)])
def test_no_lane_change_starts_below_the_minimum_speed(speed, starts):
    # A free three-lane road, the ego in the middle lane: only the speed (ShieldConfig's
    # min_lane_change_speed, 8 m/s) decides whether a change may start.
    sc = free_road_goal(speed=speed, goal=(900.0, 950.0), horizon=300)
    assert ShieldConfig().min_lane_change_speed == 8.0
    env, _ = make_env(bank(sc))
    lateral = {o.split("/")[0] for o in allowed(env.reset())}
    assert lateral == ({"keep_lane", "change_left", "change_right"} if starts else {"keep_lane"})
    # An option asking for a change does not move the ego sideways with the shield on; with
    # it off the same option does (so the option would have moved it).
    left = option_index("change_left", "maintain")
    y0 = sc.ego[1]
    for shield, moved in ((None, starts), (ShieldConfig(enabled=False), True)):
        out, _, _ = drive(bank(sc), lambda t: left, 40, shield=shield)  # 4 s
        y = torch.stack([td["next", "state", "ego", "y"][0] for td in out])
        assert len(out) == 40
        if moved:
            assert (y - y0).max() > 0.5  # the profile runs slower at low speed
        else:
            assert (y - y0).abs().max() < 0.01
            assert all(OPTIONS[int(td["next", "executed_option"])] == "keep_lane/maintain" for td in out)


def test_mask_forbids_options_that_run_into_a_stopped_car():
    sc = free_road_goal(speed=20.0, goal=(990.0, 1000.0), horizon=300, num_lanes=1, lane=0)
    sc.tracks = [follow_lane(sc.lanes[0], 50.0 + 4.508 + 40.0, 0.0, sc.horizon + 1, sc.dt)]  # 40 m gap, stopped
    env, _ = make_env(bank(sc))
    # 40 m at 20 m/s: maintain and accelerate meet it within 3 s; braking at 3.5 m/s^2 does
    # too (20 t - 1.75 t^2 = 40 at t = 2.8 s); hard braking (8 m/s^2) stops after 25 m.
    assert allowed(env.reset()) == {"keep_lane/hard_brake"}


def record_controls(env):
    """Append the control ``"action"`` that reaches the base env at each step to the returned list."""
    seen, step = [], env.base_env._step

    def spy(td):
        seen.append(td["action"].clone())
        return step(td)

    env.base_env._step = spy
    return seen


def test_shield_never_lets_a_masked_option_through_over_10000_random_steps():
    g = torch.Generator().manual_seed(3)
    scenarios = [generate(kind, g) for kind in ("A", "B", "cutout") for _ in range(6)]
    env, pilot = make_env(make_bank(scenarios), batch_size=50, seed=1)
    received = record_controls(env)
    policy = hierarchical_policy(RandomOption(seed=0, respect_mask=False, per_step=True), pilot)
    r = env.rollout(200, policy, break_when_any_done=False)  # 50 x 200 = 10,000 steps, with resets
    received = torch.stack(received, dim=1)  # (50, 200, 2): steering rate and acceleration the simulator got
    mask, executed, requested = r["action_mask"], r["next", "executed_option"], r["option"]
    assert mask.gather(-1, executed[..., None]).all()
    outside = ~mask.gather(-1, requested[..., None])[..., 0]
    assert outside.sum() > 1000  # the random policy often asks for masked options...
    assert torch.equal(r["next", "shield_intervened"], outside)  # ...each is recorded...
    assert torch.equal(executed[~outside], requested[~outside])  # ...and allowed ones pass unchanged
    # The simulator drives the replacement: its control is the pilot's for the executed option
    # (from the same observation and maneuver state), not the one for the masked request.
    for_executed = pilot.control(r, executed)[0].reshape(received.shape)
    for_requested = pilot.control(r, requested)[0].reshape(received.shape)
    torch.testing.assert_close(received, for_executed)
    differs = (received - for_requested).abs().amax(-1) > 1e-3
    assert differs[outside].sum() > 2000 and not differs[~outside].any()
    # The ego's next state follows that control: the acceleration the simulator applied.
    applied = r["next", "state", "accel"]
    assert (applied - received[..., 1]).abs().max() < 1e-4
    # ...and counted per episode (reset to 0 with each new episode).
    count, prev = r["next", "shield_interventions"], r["shield_interventions"]
    assert torch.equal(count, prev + outside.long())
    first = r["shield_interventions"][:, 0]
    assert (first == 0).all()


def test_masked_categorical_actor_never_samples_a_masked_option():
    env, pilot = make_env(random_traffic_bank(16, seed=2), batch_size=64, seed=0)
    actor = make_option_actor(env, hidden=(32,))
    r = env.rollout(60, hierarchical_policy(actor, pilot), break_when_any_done=False)
    assert not r["action_mask"].all()  # the mask has work to do
    assert r["action_mask"].gather(-1, r["option"][..., None]).all()
    assert not r["next", "shield_intervened"].any()


def test_running_lane_change_is_aborted_when_the_target_lane_closes():
    # A fast car approaches from behind in the target lane; when the ego starts the change it
    # is too far to matter (TTC > 3 s), later it is not.
    sc = free_road_goal(speed=20.0, goal=(990.0, 1000.0), horizon=300, num_lanes=2, lane=1)
    # 45.5 m gap, 14 m/s faster: TTC 3.25 s at the start, below 3 s half a second later.
    sc.tracks = [follow_lane(sc.lanes[0], 0.0, 34.0, sc.horizon + 1, sc.dt)]
    plan = lambda t: option_index("change_left", "maintain")  # noqa: E731
    out, env, _ = drive(bank(sc), plan, 60)
    dirs = [int(td["next", "pilot", "direction"]) for td in out]
    assert dirs[0] == 1
    assert -1 in dirs  # aborted: the pilot heads back to the lane it left
    assert all(int(td["next", "termination"]) == 0 for td in out)
    assert round(out[-1]["next", "observation", "ego"][0, 3].item()) == 1  # back in the right lane


def test_shield_switched_off_allows_everything():
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, shield=ShieldConfig(enabled=False))
    policy = hierarchical_policy(RandomOption(seed=0, respect_mask=False), pilot)
    r = env.rollout(30, policy, break_when_any_done=False)
    assert r["action_mask"].all() and not r["next", "shield_intervened"].any()
    assert torch.equal(r["next", "executed_option"], r["option"])


def test_shield_without_pilot_state_raises_a_clear_error():
    from torchrl.envs import Compose, TransformedEnv
    from sadrl.envs import HighwayEnv
    from sadrl.modules.pilot import Pilot, pilot_primer
    from sadrl.modules.shield import Shield

    base = HighwayEnv(random_traffic_bank(4))
    env = TransformedEnv(base, Shield.for_env(base, Pilot.for_env(base)))
    with pytest.raises(KeyError, match="pilot_primer"):
        env.reset()
    # With the primer in front, the same shield starts every episode with no maneuver and a mask.
    env = TransformedEnv(base, Compose(pilot_primer(base.batch_size), Shield.for_env(base, Pilot.for_env(base))))
    td = env.reset()
    assert (td["pilot", "direction"] == 0).all() and td["action_mask"].shape == (1, 12) and td["action_mask"].any()


@pytest.mark.parametrize("gap, expected", [
    (7.0, {"brake", "hard_brake"}),
    (8.3, {"maintain", "brake", "hard_brake"}),
    (9.0, {"accelerate", "maintain", "brake", "hard_brake"}),
])
def test_following_distance_rule_against_a_hand_computation(gap, expected):
    """Ego and lead at 30 m/s; after 0.1 s of an option the ego brakes at 8 m/s^2 and the lead may too.

    Needed gap = travelled in 0.1 s + the ego's stop from its speed then - the lead's stop + 5 m:
    maintain 3 + 56.25 - 56.25 + 5 = 8.0 m; accelerate 3.0075 + 30.15^2/16 - 56.25 + 5 = 8.51 m;
    brake (3.5) 6.68 m; hard brake 5.0 m.
    """
    sc = free_road_goal(speed=30.0, goal=(990.0, 1000.0), horizon=300, num_lanes=1, lane=0)
    sc.tracks = [follow_lane(sc.lanes[0], 50.0 + 4.508 + gap, 30.0, sc.horizon + 1, sc.dt)]
    on, _ = make_env(bank(sc), shield=ShieldConfig(lead_decel=8.0))
    assert {o.split("/")[1] for o in allowed(on.reset())} == expected
    off, _ = make_env(bank(sc), shield=ShieldConfig(lead_decel=0.0))  # at constant speeds nobody meets
    assert {o.split("/")[1] for o in allowed(off.reset())} == {"accelerate", "maintain", "brake", "hard_brake"}


@pytest.mark.parametrize("speed, expected", [
    (37.0, {"accelerate", "maintain", "brake", "hard_brake"}),
    (38.5, {"brake", "hard_brake"}),
])
def test_stopping_within_sight_against_a_hand_computation(speed, expected):
    """An empty one-lane road seen 100 m ahead, as if a stopped vehicle stood there: needed =
    travelled in 0.1 s + the stop from the speed then at 8 m/s^2 + 5 m. At 37 m/s: maintain 3.7 +
    85.56 + 5 = 94.3 m, accelerate 95.0 m, both within 100 m. At 38.5 m/s: maintain 3.85 + 92.64
    + 5 = 101.5 m and accelerate 102.2 m, beyond; brake 3.83 + 90.96 + 5 = 99.8 m and hard brake
    97.6 m, within."""
    sc = free_road_goal(speed=speed, goal=(990.0, 1000.0), horizon=300, num_lanes=1, lane=0)
    on, _ = make_env(bank(sc), shield=ShieldConfig(stop_within_sight=True))
    assert {o.split("/")[1] for o in allowed(on.reset())} == expected
    off, _ = make_env(bank(sc), shield=ShieldConfig())  # an empty lane is free
    assert {o.split("/")[1] for o in allowed(off.reset())} == {"accelerate", "maintain", "brake", "hard_brake"}


def test_stopping_within_sight_caps_the_speed_of_a_driver_that_always_accelerates():
    sc = free_road_goal(speed=34.0, goal=(1900.0, 2000.0), horizon=300, num_lanes=3, lane=1)
    top = {}
    for rule in (False, True):
        accelerate = option_index("keep_lane", "accelerate")
        steps, _, _ = drive(bank(sc), lambda t: accelerate, 200, shield=ShieldConfig(stop_within_sight=rule))
        top[rule] = max(float(td["next", "state", "ego", "v"].max()) for td in steps)
    assert top[False] > 40.0  # 20 s at 1.5 m/s^2 from 34 m/s, nothing in the way
    assert 37.5 < top[True] < 38.6  # the speed the hand computation above allows

    sc = free_road_goal(speed=30.0, goal=(990.0, 1000.0), horizon=300, num_lanes=1, lane=0)
    sc.tracks = [follow_lane(sc.lanes[0], 50.0 + 4.508 + 3.0, 30.0, sc.horizon + 1, sc.dt)]  # 3 m < 5 m
    env, _ = make_env(bank(sc), shield=ShieldConfig(lead_decel=8.0))
    assert allowed(env.reset()) == {"keep_lane/hard_brake"}


def _observation(lead_gap=None, left_lead=None, ego_offset=0.0, sensor_range=100.0):
    """``(ego (1, 12), neighbors (1, 6, 4))`` on a 2-lane road, the ego in the right lane; ``left_lead``:
    ``(gap [m], lateral offset from the ego [m])``."""
    from sadrl.envs import observation as ob
    one = lambda x: torch.tensor([float(x)])  # noqa: E731
    ego = ob.encode_ego(ob.EgoReading(
        speed=one(20.0), acceleration=one(0.0), steering_angle=one(0.0), lane_index=torch.tensor([1]),
        lane_left_exists=one(1.0), lane_right_exists=one(0.0), lateral_offset=one(ego_offset), heading_error=one(0.0),
        left_edge_distance=one(5.0), right_edge_distance=one(1.0), lane_width=one(3.5), lane_curvature=one(0.0)), 2)
    nb = torch.zeros(1, 6, 4)
    nb[:, :, 0] = 1.0  # absent slots read the sensor range
    for slot, reading in (("lead", None if lead_gap is None else (lead_gap, 0.0)), ("left_lead", left_lead)):
        if reading is not None:
            nb[0, ob.SLOT_INDEX[slot]] = torch.tensor([reading[0] / sensor_range, -6.0 / ob.SPEED_SCALE,
                                                       reading[1] / ob.LATERAL_SCALE, 1.0])
    return ego, nb


def _lateral_motion(speed):
    """``neighbor_motion`` ``(1, 6, 2)``: the left lead moving sideways at ``speed`` [m/s] (positive left)."""
    from sadrl.envs import observation as ob
    motion = torch.zeros(1, 6, 2)
    motion[0, ob.SLOT_INDEX["left_lead"], 1] = speed / ob.LATERAL_SPEED_SCALE
    return motion


@pytest.mark.parametrize("left_offset, lateral_speed, ego_offset, lead_gap, taken", [
    (3.5, -1.0, 0.0, None, True),    # 3.5 - 2 s x 1 m/s = 1.5 m: its body (1.8 m) reaches past 2.65 m
    (3.5, -0.3, 0.0, None, False),   # 3.5 - 0.6 = 2.9 m: it stays in its lane
    (3.5, 1.0, 0.0, None, False),    # moving away
    (3.5, None, 0.0, None, False),   # no motion observed: where it is now, in its lane
    (2.5, None, 0.0, None, True),    # ... reaching into the ego's lane now
    (2.9, None, -0.3, None, True),   # 2.6 m from the centre of the ego's lane (the ego sits 0.3 m right of it)
    (3.5, -1.0, 0.0, 20.0, False),   # the own lane's lead is nearer (20 m against 30 m)
    (3.5, -1.0, 0.0, 50.0, True),    # ... farther
])
def test_a_lead_beside_that_cuts_in_within_the_horizon_is_watched_as_the_own_lanes_lead(
        left_offset, lateral_speed, ego_offset, lead_gap, taken):
    from sadrl.envs import observation as ob
    from sadrl.modules.shield import watched_neighbors
    ego, nb = _observation(lead_gap=lead_gap, left_lead=(30.0, left_offset), ego_offset=ego_offset)
    motion = None if lateral_speed is None else _lateral_motion(lateral_speed)
    out = watched_neighbors(ego, nb, motion, horizon=2.0)
    lead, left = ob.SLOT_INDEX["lead"], ob.SLOT_INDEX["left_lead"]
    expected = nb[0, left] if taken else nb[0, lead]
    assert torch.equal(out[0, lead], expected)
    keep = [k for k in range(6) if k != lead]
    assert torch.equal(out[0, keep], nb[0, keep])  # the lanes beside keep their vehicles


def test_a_shield_that_watches_cut_ins_brakes_for_one_in_time():
    # A vehicle 15 m ahead in the lane to the left, 6 m/s slower, moves into the ego's lane at up to
    # 1.5 m/s; the ego asks to keep its lane at its speed at every step.
    from sadrl.envs.config import HighwayConfig
    from sadrl.envs.metrics import Termination
    from sadrl.scenarios.synthetic import _lane_change, _track
    from tests.scenarios import LANE
    sc = free_road_goal(speed=20.0, goal=(600.0, 700.0), horizon=120, num_lanes=2, lane=1)
    steps = sc.horizon + 1
    sc.tracks = [_track(50.0 + 4.5 + 15.0, torch.full((steps,), 14.0, dtype=torch.float64),
                        _lane_change(LANE, 0.0, 0.0, 1.5, steps, sc.dt), sc.dt)]
    plan = lambda t: option_index("keep_lane", "maintain")  # noqa: E731
    ends = {}
    for horizon in (0.0, 2.0):
        out, _, _ = drive(bank(sc), plan, 120, shield=ShieldConfig(cut_in_horizon=horizon),
                          config=HighwayConfig(neighbor_motion=True))
        ends[horizon] = int(out[-1]["next", "termination"])
    # Watching only the vehicle whose centre is in its lane, the shield brakes too late; watching
    # the cut-in 2 s ahead, it follows the vehicle until the scenario's time is up.
    assert ends == {0.0: Termination.COLLISION, 2.0: Termination.TIMEOUT}


def test_the_cut_in_horizon_cannot_be_negative():
    with pytest.raises(ValueError, match="cut_in_horizon"):
        ShieldConfig(cut_in_horizon=-1.0)


def _changes(out):
    """The steps at which a lane change starts, with its direction."""
    dirs = [int(td["next", "pilot", "direction"]) for td in out]
    return [(t, d) for t, d in enumerate(dirs) if d != 0 and (t == 0 or dirs[t - 1] == 0)]


def test_the_return_hold_keeps_a_change_back_towards_the_lane_just_left_from_starting_for_its_time():
    # A free road: change left, then ask to change right (back) at every step.
    sc = free_road_goal(speed=25.0, goal=(990.0, 1000.0), horizon=400, num_lanes=3, lane=1)
    plan = lambda t: option_index("change_left" if t == 0 else "change_right", "maintain")  # noqa: E731
    starts = {}
    for hold in (0.0, 3.0):
        out, _, _ = drive(bank(sc), plan, 120, shield=ShieldConfig(return_hold=hold))
        starts[hold] = _changes(out)
    (t0, d0), (t1, d1) = starts[0.0][:2]
    assert (d0, d1) == (1, -1) and t1 == 40  # without it: back at once when the first change has ended
    assert starts[3.0][:2] == [(0, 1), (t1 + 30, -1)]  # held for 3 s (30 steps of 0.1 s)


@pytest.mark.parametrize("lead, since, back_allowed", [
    # the ego in the leftmost lane, 1 s after a change to the left
    (None, 1.0, False),              # a free lane: no change back right
    (None, 6.5, True),               # ... after the hold's 6 s
    ((20.0, -10.0), 1.0, True),      # a lead 20 m ahead, 10 m/s slower: no option that stays keeps the distance
    ((20.0, -5.0), 1.0, False),      # 5 m/s slower: braking hard does, so the hold holds
])
def test_the_return_hold_gives_way_only_where_every_other_option_is_less_safe(lead, since, back_allowed):
    from sadrl.envs import observation as ob
    from sadrl.modules.shield import option_mask
    one = lambda x: torch.tensor([float(x)])  # noqa: E731
    ego = ob.encode_ego(ob.EgoReading(
        speed=one(25.0), acceleration=one(0.0), steering_angle=one(0.0), lane_index=torch.tensor([0]),
        lane_left_exists=one(0.0), lane_right_exists=one(1.0), lateral_offset=one(0.0), heading_error=one(0.0),
        left_edge_distance=one(1.0), right_edge_distance=one(5.0), lane_width=one(3.5), lane_curvature=one(0.0)), 3)
    nb = torch.zeros(1, 6, 4)
    nb[:, :, 0] = 1.0  # nobody within the sensor range of 100 m
    if lead is not None:
        nb[0, ob.SLOT_INDEX["lead"]] = torch.tensor([lead[0] / 100.0, lead[1] / ob.SPEED_SCALE, 0.0, 1.0])
    zero = torch.zeros(1, dtype=torch.long)
    state = dict(direction=zero, target=zero, elapsed=torch.zeros(1), offset0=torch.zeros(1),
                 last=torch.ones(1, dtype=torch.long), since=torch.tensor([since]))
    mask = option_mask(ego, nb, state, 3, 100.0, ShieldConfig(return_hold=6.0))["mask"][0]
    right = [option_index("change_right", p) for p in ("accelerate", "maintain", "brake", "hard_brake")]
    assert bool(mask[right].any()) == back_allowed
    free = option_mask(ego, nb, state, 3, 100.0, ShieldConfig())["mask"][0]
    assert free[right].any()  # without the hold the change back is allowed in every case
