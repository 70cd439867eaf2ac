"""The solvability search: option sequences through pilot and shield find what solves a scenario."""

import math

import torch

from sadrl.modules.options import LONGITUDINAL
from sadrl.scenarios.builders import arc_road, follow_lane, make_bank
from sadrl.scenarios.search import PLANS, STARTS, Plan, search
from sadrl.scenarios.types import Scenario

from .scenarios import LANE, free_road_goal, stopped_car_ahead


def test_search_finds_the_lane_change_around_a_stopped_car():
    bank = make_bank([stopped_car_ahead(gap=60.0, horizon=400)]).validate()
    res = search(bank)
    assert res.solvable.tolist() == [True] and res.solvable_in_lane.tolist() == [False]
    assert PLANS[res.plan.item()].lane != 0


def test_search_finds_a_free_road_solvable_in_lane():
    res = search(make_bank([free_road_goal(goal=(150.0, 250.0))]).validate())
    assert res.solvable_in_lane.tolist() == [True]


def test_a_blocked_road_is_unsolvable():
    sc = stopped_car_ahead(gap=40.0, horizon=300)
    # Stopped cars in both other lanes too: no plan gets past.
    for lane in (0, 2):
        sc.tracks.append(follow_lane(sc.lanes[lane], 90.0, 0.0, sc.horizon + 1, sc.dt))
    res = search(make_bank([sc]).validate())
    assert res.solvable.tolist() == [False] and res.plan.tolist() == [-1]


def test_search_changes_lanes_on_a_curved_road():
    # A stopped car in the middle lane of a left-hand curve: only a lane change gets past.
    radius, angle = 400.0, 1.0
    lanes, widths = arc_road(3, radius, angle, LANE)
    r, phi = radius - LANE, 30.0 / (radius - LANE)
    sc = Scenario(lanes=lanes, widths=widths, ego=(r * math.sin(phi), -r * math.cos(phi), phi, 20.0), horizon=300,
                  goal_s=(0.8 * radius * angle, 0.9 * radius * angle), ref_lane=2)
    sc.tracks = [follow_lane(sc.lanes[1], 120.0, 0.0, sc.horizon + 1, sc.dt)]
    res = search(make_bank([sc]).validate())
    assert res.solvable.tolist() == [True] and res.solvable_in_lane.tolist() == [False]


def test_plans_cover_both_sides_all_starts_and_longitudinal_parts():
    assert len(PLANS) == len(LONGITUDINAL) * (1 + 2 * len(STARTS)) and len(set(PLANS)) == len(PLANS)
    assert Plan(0, 0.0, "maintain") in PLANS and Plan(-1, 0.0, "accelerate") in PLANS
    assert Plan(1, 3.0, "hard_brake") in PLANS


def test_plans_left_out_are_not_tried():
    # Only a lane change passes the stopped car: restricted to the plans that keep the lane, the
    # search finds none, in that scenario only.
    bank = make_bank([stopped_car_ahead(gap=60.0, horizon=400), free_road_goal(goal=(150.0, 250.0))]).validate()
    in_lane = torch.tensor([p.lane == 0 for p in PLANS])
    res = search(bank, allowed=torch.stack([in_lane, torch.ones(len(PLANS), dtype=torch.bool)]))
    assert res.solvable.tolist() == [False, True] and res.plan[0].item() == -1
    assert search(bank, allowed=torch.zeros(2, len(PLANS), dtype=torch.bool)).solvable.tolist() == [False, False]
