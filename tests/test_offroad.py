"""Off-road (any ego corner outside the union of lanes, gaps of up to LANE_SEAM between two lanes
counting as road) against shapely."""

import math

import pytest
import torch

from sadrl.envs.geometry import box_corners
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.road import LANE_SEAM, project_points
from sadrl.scenarios.builders import arc_road, make_bank, straight_road
from sadrl.scenarios.types import Scenario
from sadrl.envs.state import EgoState

shapely = pytest.importorskip("shapely")
from shapely.geometry import LineString, Point  # noqa: E402
from shapely.ops import unary_union  # noqa: E402


def _road_bank(kind):
    if kind == "straight":
        lanes, widths = straight_road(3, 3.5, 300.0)
        lanes[0] = lanes[0][10:40]  # the left lane exists only from x = 50 m to 195 m
    elif kind == "seams":  # 5 cm between adjacent lanes, as rounding leaves them on recorded lanes
        lanes, _ = straight_road(3, 3.5, 300.0)
        widths = [3.45] * 3
    else:
        lanes, widths = arc_road(3, 400.0, 0.6, 3.5)
    sc = Scenario(lanes=lanes, widths=widths, ego=(float(lanes[1][5, 0]), float(lanes[1][5, 1]), 0.0, 20.0),
                  horizon=10, goal_s=(1e4, 2e4))
    return make_bank([sc]).validate(), lanes, widths


def _drivable(lanes, widths):
    """The lanes' union, and with it every point within LANE_SEAM of the sides of two lanes (the seams
    between lanes side by side)."""
    area = unary_union([LineString(l.tolist()).buffer(w / 2, cap_style="flat") for l, w in zip(lanes, widths)])
    near = [LineString(l.tolist()).buffer(w / 2 + LANE_SEAM, cap_style="flat") for l, w in zip(lanes, widths)]
    seams = unary_union([a.intersection(b) for i, a in enumerate(near) for b in near[i + 1:]])
    return area, area.union(seams)


@pytest.mark.parametrize("kind", ["straight", "curved", "seams"])
def test_offroad_matches_shapely(kind):
    bank, lanes, widths = _road_bank(kind)
    env = HighwayEnv(bank, batch_size=1, seed=0)
    lanes_only, area = _drivable(lanes, widths)
    gen = torch.Generator().manual_seed(0)
    n = 3000
    # Poses around the road: pick a point on a random lane, shift it laterally up to 2 lanes.
    lane = torch.randint(0, 3, (n,), generator=gen)
    pick = torch.stack([lanes[j][torch.randint(1, len(lanes[j]) - 1, (), generator=gen)] for j in lane.tolist()])
    nxt = torch.stack([lanes[j][-1] - lanes[j][0] for j in lane.tolist()])
    heading = torch.atan2(nxt[:, 1], nxt[:, 0]) if kind != "curved" else None
    if heading is None:  # curve: tangent at the picked point (counter-clockwise about the origin)
        heading = torch.atan2(pick[:, 1], pick[:, 0]) + math.pi / 2
    shift = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * 7.0
    along = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * 8.0
    cx = pick[:, 0] - shift * torch.sin(heading) + along * torch.cos(heading)
    cy = pick[:, 1] + shift * torch.cos(heading) + along * torch.sin(heading)
    yaw = heading + (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * 0.3
    vp = env.config.vehicle
    scen = torch.zeros(n, dtype=torch.long)
    ego = EgoState(x=cx - vp.b * torch.cos(yaw), y=cy - vp.b * torch.sin(yaw), steer=torch.zeros(n),
                   v=torch.full((n,), 20.0), yaw=yaw)
    ego = EgoState(*(f.float() for f in ego))
    hint = project_points(env._road, scen, cx[:, None].float(), cy[:, None].float()).segment[:, 0]
    ours = env._evaluate(scen, torch.zeros_like(scen), ego, torch.zeros(n), hint, env._window_centre)["offroad"]
    corners = box_corners(cx, cy, yaw, torch.tensor(vp.length), torch.tensor(vp.width))
    ref, margin = [], []
    for c in corners.tolist():
        ref.append(not all(area.covers(Point(p)) for p in c))
        margin.append(min(area.boundary.distance(Point(p)) for p in c))
    ref, margin = torch.tensor(ref), torch.tensor(margin)
    assert 0.2 < ref.float().mean() < 0.8
    if kind == "seams":  # many corners fall in the 5 cm gaps between lanes, which are road
        seam_corners = sum(area.covers(Point(p)) and not lanes_only.covers(Point(p)) for c in corners.tolist() for p in c)
        assert seam_corners > 20
    # Straight: only float32 rounding may differ, within 1 mm of the boundary. Curved: the
    # lane-frame corner test errs by at most |o| * spacing / R + |o|^2 / (2 R) (offsets |o| up
    # to 2.4 m, 5 m chords, R >= 393 m: 3.8 cm); beyond that margin both must agree.
    tol = 1e-3 if kind != "curved" else 2.4 * 5.0 / 393.0 + 2.4**2 / (2 * 393.0)
    clear = margin > tol
    assert clear.float().mean() > 0.95
    assert (ours[clear] == ref[clear]).all(), f"{(ours[clear] != ref[clear]).sum()} disagreements"
