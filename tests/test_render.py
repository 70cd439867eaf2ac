"""Frames: the ego and the other vehicles are drawn where their states say, in the ego's frame."""

import math

import numpy as np
import pytest

from sadrl.scenarios.builders import random_traffic_bank
from sadrl.envs.render import EGO_RGB, GOAL_RGB, TRAFFIC_RGB, EgoPose, FrameRenderer, FrameStyle, world_to_pixels


@pytest.fixture(scope="module")
def bank():
    return random_traffic_bank(2, num_vehicles=9, seed=4)


def _pixel(frame, col, row):
    return tuple(int(c) for c in frame[int(round(float(row))), int(round(float(col)))])


def test_the_ego_is_drawn_at_its_position_heading_right(bank):
    style = FrameStyle(text=False)
    r = FrameRenderer(bank, 0, style)
    ego = EgoPose(float(bank.ego_x[0]), float(bank.ego_y[0]), float(bank.ego_yaw[0]), 25.0)
    frame = r.frame(0, ego)
    assert frame.shape == style.shape and frame.dtype == np.uint8
    col, row = world_to_pixels(ego.x, ego.y, ego, style)
    assert (col, row) == (style.behind * style.px_per_m, style.height / 2)
    assert _pixel(frame, col, row) == EGO_RGB
    # 2 m ahead of the ego's nose along its heading there is no ego paint.
    ahead = world_to_pixels(ego.x + 4.5, ego.y, ego, style)
    assert _pixel(frame, *ahead) != EGO_RGB


def test_the_window_follows_the_ego_and_turns_with_it(bank):
    style = FrameStyle(text=False)
    r = FrameRenderer(bank, 0, style)
    # Any pose: the ego's centre is always at the same pixel, and a point 10 m ahead along its
    # heading lands 10 m to the right of it, whatever the heading (true aspect ratio).
    for yaw in (0.0, 0.3, math.pi):
        ego = EgoPose(float(bank.ego_x[0]) + 50.0, float(bank.ego_y[0]), yaw, 20.0)
        frame = r.frame(5, ego)
        assert _pixel(frame, style.behind * style.px_per_m, style.height / 2) == EGO_RGB
        col, row = world_to_pixels(ego.x + 10 * math.cos(yaw), ego.y + 10 * math.sin(yaw), ego, style)
        assert col == pytest.approx((style.behind + 10) * style.px_per_m) and row == pytest.approx(style.height / 2)
        col, row = world_to_pixels(ego.x - 2 * math.sin(yaw), ego.y + 2 * math.cos(yaw), ego, style)
        assert row == pytest.approx(style.height / 2 - 2 * style.px_per_m)  # left of the ego is up


def test_other_vehicles_are_drawn_where_the_bank_puts_them_at_that_step(bank):
    style = FrameStyle(text=False)
    r = FrameRenderer(bank, 0, style)
    ego = EgoPose(float(bank.ego_x[0]), float(bank.ego_y[0]), 0.0, 25.0)
    t = 20
    seen = 0
    for i in range(bank.veh_x.shape[1]):
        if not bool(bank.veh_valid[0, i, t]):
            continue
        col, row = world_to_pixels(float(bank.veh_x[0, i, t]), float(bank.veh_y[0, i, t]), ego, style)
        if 2 <= col < style.width - 2 and 2 <= row < style.height - 2 and abs(float(bank.veh_x[0, i, t]) - ego.x) > 4:
            assert _pixel(r.frame(t, ego), col, row) == TRAFFIC_RGB
            seen += 1
    assert seen >= 2


def test_the_goal_stretch_is_drawn(bank):
    style = FrameStyle(text=False, px_per_m=2.0, behind=10.0)
    r = FrameRenderer(bank, 0, style)
    gs = bank.goal_s[0]
    x_goal = float(bank.lane_xy[0, 0, 0, 0]) + float(gs.mean())  # straight road along +x from its start
    lane = int(bank.ref_lane[0])
    y_goal = float(bank.lane_xy[0, lane, 0, 1])
    ego = EgoPose(x_goal - 60.0, y_goal, 0.0, 25.0)
    col, row = world_to_pixels(x_goal, y_goal + 1.2, ego, style)
    assert _pixel(r.frame(0, ego), col, row) == GOAL_RGB
