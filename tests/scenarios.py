"""Small named hand-built scenarios for the environment tests."""

from sadrl.scenarios.builders import arc_road, follow_lane, make_bank, straight_road
from sadrl.scenarios.types import Scenario

LANE = 3.5


def lane_y(num_lanes, lane):
    return (num_lanes - 1 - lane) * LANE


def free_road_goal(speed=20.0, goal=(150.0, 250.0), horizon=200, num_lanes=3, lane=1, goal_time=None):
    lanes, widths = straight_road(num_lanes, LANE, 1000.0)
    return Scenario(lanes=lanes, widths=widths, ego=(50.0, lane_y(num_lanes, lane), 0.0, speed), horizon=horizon,
                    goal_s=goal, goal_time=goal_time, ref_lane=num_lanes - 1)


def stopped_car_ahead(gap=30.0, speed=20.0, horizon=100):
    sc = free_road_goal(speed=speed, goal=(800.0, 900.0), horizon=horizon)
    sc.tracks = [follow_lane(sc.lanes[1], 50.0 + gap, 0.0, horizon + 1, sc.dt)]
    return sc


def curved_road(radius=300.0, speed=20.0, horizon=100):
    lanes, widths = arc_road(3, radius, 1.5, LANE)
    # ego on the middle lane's start: point (0, -r), heading 0
    r = radius - LANE
    return Scenario(lanes=lanes, widths=widths, ego=(0.0, -r, 0.0, speed), horizon=horizon, goal_s=(400.0, 420.0),
                    ref_lane=2)


def bank(*scenarios):
    return make_bank(list(scenarios)).validate()
