"""What a CommonRoad file holds, as plain numpy data: lanelets, obstacles, planning problems, goals.

:func:`~sadrl.scenarios.commonroad_read.read_commonroad` returns a :class:`CommonRoadScenario`,
:func:`~sadrl.scenarios.commonroad_write.commonroad_xml` writes one, and
:mod:`sadrl.scenarios.from_commonroad` turns one into sadrl scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits
from sadrl.scenarios.polylines import resample_polyline

__all__ = ["CommonRoadError", "Lanelet", "Obstacle", "Goal", "PlanningProblem", "CommonRoadScenario"]


class CommonRoadError(ValueError):
    """A CommonRoad file could not be read; the message names file, line and element."""


@dataclass
class Lanelet:
    """One lanelet. Bounds are ``(P, 2)`` [m]; adjacency is ``(id, same_direction)`` or None."""

    id: int
    left: np.ndarray
    right: np.ndarray
    predecessors: list[int] = field(default_factory=list)
    successors: list[int] = field(default_factory=list)
    adjacent_left: tuple[int, bool] | None = None
    adjacent_right: tuple[int, bool] | None = None

    @property
    def centre(self) -> np.ndarray:
        """``(P, 2)`` centre line, the mean of the bounds (resampled to the same count)."""
        n = max(len(self.left), len(self.right))
        return 0.5 * (resample_polyline(self.left, n) + resample_polyline(self.right, n))


@dataclass
class Obstacle:
    """A dynamic or static obstacle with a rectangle shape.

    Attributes:
        time: ``(K,)`` int time steps of the states (initial state first).
        x, y, yaw, v: ``(K,)`` states [m, m, rad, m/s] (v is 0 where the file gives none).
    """

    id: int
    type: str
    role: str
    length: float
    width: float
    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray


@dataclass
class Goal:
    """One goal state; every field is optional (None: unconstrained).

    Attributes:
        time: ``(start, end)`` time steps.
        velocity, orientation: intervals [m/s], [rad].
        polygons: position as polygons ``(K, 2)`` (rectangles and circles are converted, a
            circle to a 32-gon).
        lanelets: position as lanelet ids.
    """

    time: tuple[int, int] | None = None
    velocity: tuple[float, float] | None = None
    orientation: tuple[float, float] | None = None
    polygons: list[np.ndarray] = field(default_factory=list)
    lanelets: list[int] = field(default_factory=list)


@dataclass
class PlanningProblem:
    """The ego's initial state ``(time, x, y, yaw, v)`` and its goals (possibly none)."""

    id: int
    time: int
    x: float
    y: float
    yaw: float
    v: float
    goals: list[Goal] = field(default_factory=list)


@dataclass
class CommonRoadScenario:
    """What :func:`read_commonroad` found in one file."""

    path: Path
    version: str
    benchmark_id: str
    dt: float
    lanelets: dict[int, Lanelet]
    obstacles: list[Obstacle]
    planning_problems: list[PlanningProblem]
    skipped: list[str] = field(default_factory=list)  # the warnings of the reading
    limits: ReadLimits = DEFAULT_LIMITS  # those it was read under, for the conversion to a bank
