"""A scenario before padding: lanes, the ego's start, the goal and the other vehicles' states.

Every scenario source produces these; :func:`~sadrl.scenarios.builders.make_bank` pads a list
of them into a :class:`~sadrl.envs.bank.ScenarioBank`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor

__all__ = ["Track", "Scenario"]


@dataclass
class Track:
    """One other vehicle: its states from step ``start`` on.

    Attributes:
        x, y, yaw, v: ``(K,)`` states at steps ``start .. start + K - 1`` [m, m, rad, m/s].
        length, width: size [m].
        start: first step at which the vehicle is present.
    """

    x: Tensor
    y: Tensor
    yaw: Tensor
    v: Tensor
    length: float = 4.5
    width: float = 1.8
    start: int = 0


@dataclass
class Scenario:
    """One scenario before padding (see :class:`~sadrl.envs.bank.ScenarioBank` for meanings).

    Attributes:
        lanes: centre lines ``(P_l, 2)``, left to right.
        widths: lane widths, one float or ``(P_l,)`` per lane.
        ego: initial ``(x, y, yaw, v)`` of the ego's centre.
        horizon: steps an episode may last.
        dt: time step [s].
        tracks: other vehicles.
        goal_s, goal_time, goal_speed: intervals (``None`` for unbounded).
        goal_lanes: lane indices that count for the goal (``None`` for all).
        ref_lane: lane along which ``s`` is measured.
    """

    lanes: list[Tensor]
    widths: list
    ego: tuple[float, float, float, float]
    horizon: int
    dt: float = 0.1
    tracks: list[Track] = field(default_factory=list)
    goal_s: tuple[float, float] | None = None
    goal_time: tuple[float, float] | None = None
    goal_speed: tuple[float, float] | None = None
    goal_lanes: list[int] | None = None
    ref_lane: int = 0
