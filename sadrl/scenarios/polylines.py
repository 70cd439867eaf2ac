"""Polylines in numpy: resampling, length, projection of points, point in polygon, lane bounds.

The exact (float64) geometry of the conversions between CommonRoad files and sadrl scenarios
and of the scenario pictures; the simulator's batched geometry is :mod:`sadrl.envs.geometry`.
"""

from __future__ import annotations

import numpy as np

from sadrl.envs.render import lane_bounds  # one definition, shared with the frames of episodes

__all__ = ["resample_polyline", "polyline_length", "project", "point_in_polygon", "lane_bounds"]


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced in arc length along a polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    if s[-1] <= 0:
        return np.repeat(points[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def polyline_length(p: np.ndarray) -> float:
    """Length of a ``(P, 2)`` polyline [m]."""
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


#: Entries of the (points x segments) arrays of one chunk of :func:`project` and :func:`point_in_polygon`.
_CHUNK = 1 << 18


def _chunked(fn):
    """Apply ``fn(pts, line)`` to chunks of ``pts`` so that its arrays hold at most ``_CHUNK`` entries."""
    def run(pts: np.ndarray, line: np.ndarray):
        step = max(1, _CHUNK // max(len(line), 1))
        if len(pts) <= step:
            return fn(pts, line)
        parts = [fn(pts[i:i + step], line) for i in range(0, len(pts), step)]
        return tuple(np.concatenate(p) for p in zip(*parts)) if isinstance(parts[0], tuple) else np.concatenate(parts)
    return run


def point_in_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule; ``pts`` ``(M, 2)``, ``poly`` ``(K, 2)``."""
    return _chunked(_point_in_polygon_chunk)(pts, poly)


def _point_in_polygon_chunk(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = ((y0 > y) != (y1 > y)) & (x < (x1 - x0) * (y - y0) / np.where(y1 == y0, 1e-12, y1 - y0) + x0)
    return crosses.sum(axis=1) % 2 == 1


def project(line: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and signed offset (left positive) of points on a polyline (numpy, exact)."""
    return _chunked(lambda p, _: _project_chunk(line, p))(pts, line[1:])


def _project_chunk(line: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # (points x segments) arrays, each component apart and reused in place: the same arithmetic,
    # bit for bit, as the vector form, in less than half the time.
    a = line[:-1]
    u = line[1:] - a
    length = np.linalg.norm(u, axis=1)
    u = u / np.maximum(length, 1e-12)[:, None]
    ux, uy = u[:, 0], u[:, 1]
    rx = pts[:, 0:1] - a[:, 0]
    ry = pts[:, 1:2] - a[:, 1]
    along = rx * ux
    along += ry * uy
    lat = ux * ry
    lat -= uy * rx
    tc = np.minimum(np.maximum(along, 0.0, out=rx), length, out=rx)  # the foot on the segment
    gap = np.subtract(along, tc, out=ry)
    gap *= gap
    d2 = np.multiply(lat, lat, out=along)
    d2 += gap
    k = d2.argmin(1)
    s0 = np.concatenate(([0.0], np.cumsum(length)))[:-1]
    idx = np.arange(len(pts))
    return s0[k] + tc[idx, k], np.sign(lat[idx, k]) * np.sqrt(d2[idx, k])
