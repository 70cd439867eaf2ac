"""At-fault collisions: rear-end hits on a calm ego are not its fault; driving into a car ahead,
braking hard in front of a follower or cutting into a neighbour are."""

import math

import torch

from sadrl.envs.fault import collision_at_fault

L, W = 4.5, 1.8


def case(ego, others, accel=0.0, v=20.0, yaw=0.0):
    """One ego at ``ego`` (x, y) heading ``yaw``; others as ``(x, y, yaw)`` of 4.5 x 1.8 m cars."""
    t = lambda v: torch.tensor([float(v)])  # noqa: E731
    n = len(others)
    veh = torch.tensor(others, dtype=torch.float32).reshape(1, n, 3)
    return collision_at_fault(t(ego[0]), t(ego[1]), t(yaw), t(v), t(accel), L, W, veh[..., 0], veh[..., 1],
                              veh[..., 2], torch.full((1, n), L), torch.full((1, n), W),
                              torch.ones(1, n, dtype=torch.bool))


def flags(out):
    return bool(out[0][0]), bool(out[1][0])


def test_no_overlap_is_no_collision():
    assert flags(case((0, 0), [(10, 0, 0)])) == (False, False)


def test_a_follower_hitting_a_calm_ego_from_behind_is_not_its_fault():
    assert flags(case((0, 0), [(-4.0, 0.3, 0)])) == (True, False)
    assert flags(case((0, 0), [(-4.0, 0.3, 0)], accel=-3.5)) == (True, False)  # the brake option


def test_braking_hard_in_front_of_a_follower_is_the_egos_fault():
    assert flags(case((0, 0), [(-4.0, 0.0, 0)], accel=-8.0)) == (True, True)


def test_driving_into_a_car_ahead_is_the_egos_fault():
    assert flags(case((0, 0), [(4.0, 0.2, 0)])) == (True, True)


def test_cutting_into_a_neighbour_is_the_egos_fault():
    # The other car is beside the ego (a lane change into it), slightly behind its centre.
    assert flags(case((0, 0), [(-1.0, 1.9, 0)], yaw=0.1)) == (True, True)


def test_a_stopped_ego_hit_is_not_its_fault_and_the_frame_turns_with_the_ego():
    assert flags(case((0, 0), [(3.5, 0.0, 0)], v=0.0)) == (True, False)
    # The same rear-end hit on a road heading north-west.
    yaw = 2.3
    behind = (-4.0 * math.cos(yaw), -4.0 * math.sin(yaw), yaw)
    assert flags(case((0, 0), [behind], yaw=yaw)) == (True, False)
    ahead = (4.0 * math.cos(yaw), 4.0 * math.sin(yaw), yaw)
    assert flags(case((0, 0), [ahead], yaw=yaw)) == (True, True)


def test_one_vehicle_at_fault_among_several_makes_the_collision_at_fault():
    assert flags(case((0, 0), [(-4.0, 0.0, 0), (4.0, 0.0, 0)])) == (True, True)


def test_evaluation_tells_a_rear_end_hit_from_driving_into_a_stopped_car():
    from sadrl.evaluate import evaluate
    from sadrl.modules.baselines import ConstantOption, maintain_policy
    from sadrl.modules.options import option_index
    from sadrl.modules.shield import ShieldConfig

    from tests.scenarios import bank, follow_lane, free_road_goal, stopped_car_ahead

    rear = free_road_goal(speed=20.0, goal=(800.0, 900.0), horizon=100)
    rear.tracks = [follow_lane(rear.lanes[1], 20.0, 30.0, 101, rear.dt)]  # 30 m behind, 10 m/s faster
    b = bank(stopped_car_ahead(gap=40.0), rear)
    off = ShieldConfig(enabled=False)  # the shield would avoid both
    calm = evaluate(maintain_policy(), b, shield=off)
    assert calm.codes.tolist() == [2, 2]  # both collide
    assert calm.at_fault.tolist() == [True, False]
    assert calm.at_fault_share == 0.5 and calm.summary()["at_fault_collision"] == 0.5
    # Braking hard in front of the same follower makes the rear-end hit the ego's fault.
    hard = evaluate(ConstantOption(option_index("keep_lane", "hard_brake")), bank(rear), shield=off)
    assert hard.codes.tolist() == [2] and hard.at_fault.tolist() == [True]
