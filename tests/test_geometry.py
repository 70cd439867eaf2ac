"""Oriented-box overlap and the numpy polyline projection against shapely, the batched projection by hand."""

import math

import numpy as np
import pytest
import torch

from sadrl.envs.geometry import box_corners, boxes_overlap, project_to_segments, wrap_angle

shapely = pytest.importorskip("shapely")
from shapely.geometry import LineString, Point, Polygon  # noqa: E402

from sadrl.scenarios.polylines import project  # noqa: E402


def _shapely_overlap(corners_a, corners_b):
    return [Polygon(a).intersects(Polygon(b)) for a, b in zip(corners_a.tolist(), corners_b.tolist())]


def _random_pairs(n, gen, spread):
    def draw(*shape):
        return torch.rand(*shape, generator=gen, dtype=torch.float64)

    a = dict(x=torch.zeros(n, dtype=torch.float64), y=torch.zeros(n, dtype=torch.float64),
             yaw=(draw(n) * 2 - 1) * math.pi, length=1 + 6 * draw(n), width=1 + 2 * draw(n))
    b = dict(x=(draw(n) * 2 - 1) * spread, y=(draw(n) * 2 - 1) * spread, yaw=(draw(n) * 2 - 1) * math.pi,
             length=1 + 6 * draw(n), width=1 + 2 * draw(n))
    return a, b


def _box_args(box, dtype):
    yaw = box["yaw"].to(dtype)
    return [box["x"].to(dtype), box["y"].to(dtype), torch.cos(yaw), torch.sin(yaw), 0.5 * box["length"].to(dtype),
            0.5 * box["width"].to(dtype)]


def _overlap(a, b, dtype):
    return boxes_overlap(*_box_args(a, dtype), *_box_args(b, dtype))


def test_overlap_matches_shapely_on_random_pairs():
    gen = torch.Generator().manual_seed(0)
    a, b = _random_pairs(12_000, gen, spread=6.0)
    ours = _overlap(a, b, torch.float64).tolist()
    ref = _shapely_overlap(box_corners(**a), box_corners(**b))
    assert sum(ref) > 2000 and len(ref) - sum(ref) > 2000  # both outcomes well represented
    assert ours == ref


def test_overlap_matches_shapely_when_touching_or_nearly():
    """Boxes placed so that they touch, then pushed apart or together by tiny amounts."""
    gen = torch.Generator().manual_seed(1)
    n = 4000
    yaw = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
    la, wa = 1 + 6 * torch.rand(n, generator=gen, dtype=torch.float64), 1 + 2 * torch.rand(n, generator=gen, dtype=torch.float64)
    lb, wb = 1 + 6 * torch.rand(n, generator=gen, dtype=torch.float64), 1 + 2 * torch.rand(n, generator=gen, dtype=torch.float64)
    # Same heading, b beside a along a's length axis, with a random lateral shift.
    eps = torch.tensor([-1e-6, 0.0, 1e-6, 1e-3, -1e-3], dtype=torch.float64)[torch.randint(0, 5, (n,), generator=gen)]
    along = 0.5 * (la + lb) + eps
    shift = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * 0.5 * (wa + wb) * 0.9
    bx = along * torch.cos(yaw) - shift * torch.sin(yaw)
    by = along * torch.sin(yaw) + shift * torch.cos(yaw)
    a = dict(x=torch.zeros(n, dtype=torch.float64), y=torch.zeros(n, dtype=torch.float64), yaw=yaw, length=la, width=wa)
    b = dict(x=bx, y=by, yaw=yaw.clone(), length=lb, width=wb)
    ours = torch.tensor(_overlap(a, b, torch.float64).tolist())
    ref = torch.tensor(_shapely_overlap(box_corners(**a), box_corners(**b)))
    # 1e-6 m from contact, in float64, both must agree on every pair; at exact contact
    # (eps = 0) the last bit of rounding in the corner coordinates decides, for shapely too.
    decided = eps != 0
    assert (ours[decided] == ref[decided]).all()
    assert ours[eps == 1e-6].sum() == 0 and ours[eps == -1e-6].all()
    # Exactly touching boxes with axis-aligned headings are overlapping for both.
    t = boxes_overlap(*[torch.tensor(v, dtype=torch.float64) for v in (0, 0, 1, 0, 2, 1, 4, 1, 1, 0, 2, 1)])
    assert bool(t) and Polygon([(2, 1), (-2, 1), (-2, -1), (2, -1)]).intersects(Polygon([(6, 2), (2, 2), (2, 0), (6, 0)]))


def test_overlap_float32_agrees_away_from_contact():
    gen = torch.Generator().manual_seed(2)
    a, b = _random_pairs(10_000, gen, spread=8.0)
    ref = torch.tensor(_shapely_overlap(box_corners(**a), box_corners(**b)))
    ours = _overlap(a, b, torch.float32)
    assert (ours == ref).float().mean() > 0.999


def test_box_corners_rotate_counter_clockwise():
    c = box_corners(torch.tensor(1.0), torch.tensor(2.0), torch.tensor(math.pi / 2), torch.tensor(4.0), torch.tensor(2.0))
    expected = torch.tensor([[0.0, 4.0], [0.0, 0.0], [2.0, 0.0], [2.0, 4.0]])
    torch.testing.assert_close(c, expected, atol=1e-6, rtol=0)


def test_project_to_segments_by_hand():
    along, lat, d2 = project_to_segments(
        torch.tensor([1.0, 3.0, -1.0]), torch.tensor([1.0, -2.0, 0.0]),
        torch.tensor(0.0), torch.tensor(0.0), torch.tensor(1.0), torch.tensor(0.0), torch.tensor(2.0),
    )
    torch.testing.assert_close(along, torch.tensor([1.0, 3.0, -1.0]))
    torch.testing.assert_close(lat, torch.tensor([1.0, -2.0, 0.0]))
    torch.testing.assert_close(d2, torch.tensor([1.0, 5.0, 1.0]))


@pytest.mark.parametrize("segments", [1, 7, 300])
def test_the_numpy_projection_is_shapelys_arc_length_and_distance(segments):
    """Arc length and |offset| of points on random polylines equal shapely's ``project`` and
    ``distance``; the offset's sign is the side (left positive); 2,000 points on 300 segments
    take several chunks."""
    rng = np.random.default_rng(segments)
    line = np.cumsum(rng.normal(size=(segments + 1, 2)) * [8.0, 1.0], axis=0)
    pts = line[rng.integers(0, segments + 1, 2000)] + rng.normal(size=(2000, 2)) * 2.0
    s, d = project(line, pts)
    ref = LineString(line)
    np.testing.assert_allclose(s, [ref.project(Point(p)) for p in pts], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(d), [ref.distance(Point(p)) for p in pts], rtol=0, atol=1e-9)
    a, b = line[0], line[1]  # a hair left and right of the first segment's midpoint
    beside = (a + b) / 2 + np.array([[b[1] - a[1], a[0] - b[0]]]) * np.array([[-1e-3], [1e-3]])
    assert np.sign(project(line, beside)[1]).tolist() == [1.0, -1.0]


def test_wrap_angle():
    torch.testing.assert_close(wrap_angle(torch.tensor([3 * math.pi / 2, -3 * math.pi / 2, 0.1])),
                               torch.tensor([-math.pi / 2, math.pi / 2, 0.1]))
