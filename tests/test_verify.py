"""Pairwise track overlap (the feasibility check) against shapely, step by step."""

import math

import pytest
import torch

from sadrl.envs.geometry import box_corners
from sadrl.scenarios.types import Track
from sadrl.scenarios.verify import overlap_matrix, tracks_overlap

shapely = pytest.importorskip("shapely")
from shapely.geometry import Polygon  # noqa: E402


def _random_tracks(n, gen):
    tracks = []
    for _ in range(n):
        k = int(torch.randint(1, 12, (1,), generator=gen))
        start = int(torch.randint(0, 8, (1,), generator=gen))
        r = torch.rand(4, k, generator=gen, dtype=torch.float64)
        tracks.append(Track(x=15 * r[0], y=6 * r[1], yaw=(2 * r[2] - 1) * math.pi, v=r[3],
                            length=float(3 + 3 * torch.rand(1, generator=gen)),
                            width=float(1.5 + torch.rand(1, generator=gen)), start=start))
    return tracks


def _corners(tr, step):
    k = step - tr.start
    return Polygon(box_corners(tr.x[k], tr.y[k], tr.yaw[k], tr.length, tr.width).tolist())


def _shapely_pair(a, b):
    common = set(range(a.start, a.start + len(a.x))) & set(range(b.start, b.start + len(b.x)))
    return any(_corners(a, t).intersects(_corners(b, t)) for t in common)


def test_overlap_matrix_matches_shapely_step_by_step():
    gen = torch.Generator().manual_seed(3)
    tracks = _random_tracks(14, gen)
    hit = overlap_matrix(tracks)
    expected = [[i != j and _shapely_pair(a, b) for j, b in enumerate(tracks)] for i, a in enumerate(tracks)]
    assert hit.tolist() == expected
    assert 0 < hit.sum() < hit.numel() - len(tracks)  # the draw has both overlapping and separate pairs


def test_overlap_against_other_tracks_and_disjoint_times():
    gen = torch.Generator().manual_seed(4)
    a, b = _random_tracks(5, gen), _random_tracks(7, gen)
    hit = overlap_matrix(a, b)
    assert hit.tolist() == [[_shapely_pair(x, y) for y in b] for x in a]
    one = torch.zeros(3, dtype=torch.float64)
    early = Track(x=one, y=one, yaw=one, v=one, start=0)
    late = Track(x=one, y=one, yaw=one, v=one, start=3)  # same place, never at the same time
    assert not tracks_overlap(early, late)
    assert tracks_overlap(early, Track(x=one, y=one, yaw=one, v=one, start=2))
    assert overlap_matrix([early], []).shape == (1, 0)
