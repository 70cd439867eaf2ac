"""Bounds on what the CommonRoad reader accepts, and the number parsing that enforces them.

:class:`ReadLimits` holds every bound, with defaults far above every shared recording (the
largest of each is given per field). :func:`~sadrl.scenarios.commonroad_read.read_commonroad` takes one
(``limits=``) and keeps it on the scenario it returns, so that the conversion to a bank
(:mod:`sadrl.scenarios.from_commonroad`) applies the same limits to what it allocates.

What a file may cost is bounded as follows. Reading holds the file's bytes (at most
``max_bytes``), lxml's tree of at most ``max_tags`` elements and attributes with their text
(120 to 230 bytes per element or attribute) and the arrays read from it: about
``2 * max_bytes + 300 * max_tags`` bytes, 430 MB at the defaults (a file of goal circles at the
tag limit measured 267 bytes per tag). A conversion checks, before allocating them, that the
bank make_bank would pad its scenarios into takes at most ``max_bank_bytes`` counted at 8 bytes
per number: the scenarios' own float64 tensors take no more, and the float32 bank half of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["ReadLimits", "DEFAULT_LIMITS", "parse_number", "parse_id"]

#: Ids are integers that fit in 64 bits.
MAX_ID = 2**63 - 1


@dataclass(frozen=True)
class ReadLimits:
    """Bounds on one CommonRoad file; anything beyond raises :class:`~sadrl.scenarios.commonroad_types.CommonRoadError`.

    The largest value among the shared recordings (``shared/scenarios/commonroad`` and
    ``commonroad-synthetic``) is given in brackets.

    Attributes:
        max_bytes: file size [bytes], of the decompressed XML for a gzip-compressed file (2.0 MB).
        max_tags: tags and attributes, counted as ``<`` and ``=`` in the raw bytes before lxml
            builds a tree (117 143).
        max_depth: element nesting (7).
        max_lanelets: lanelets per file (46).
        max_obstacles: obstacles per file (68).
        max_points: points per lanelet bound or goal polygon (201).
        max_states: states per trajectory (432).
        max_time_step: time steps lie in ``[0, max_time_step]`` (5 940).
        max_duration: latest minus earliest time step of the file (obstacles, planning problems,
            goal time intervals), times the time step size [s] (594 s).
        min_dt, max_dt: range of ``timeStepSize`` [s] (0.04 to 0.2 s).
        max_coordinate: positions lie in ``[-max_coordinate, max_coordinate]`` [m]; goal shapes
            (rectangle sides, circle radii) are at most twice that (891 m).
        max_speed: ``|velocity|`` [m/s], states and goal intervals (50 m/s).
        max_angle: ``|orientation|`` [rad] (3.34 rad).
        min_vehicle_size, max_vehicle_size: range of an obstacle's length and width [m]
            (1.34 to 160 m).
        max_lane_points: points of one lane of the bank after resampling at the conversion's
            spacing (136 at 4 m).
        max_bank_bytes: the tensors of one conversion (scenario_from_commonroad, or all the
            egos of extract_ego_scenarios, padded as make_bank pads them) at 8 bytes per number
            [bytes] (10.3 MB).
    """

    max_bytes: int = 64 * 2**20
    max_tags: int = 1_000_000
    max_depth: int = 32
    max_lanelets: int = 2_000
    max_obstacles: int = 5_000
    max_points: int = 10_000
    max_states: int = 100_000
    max_time_step: int = 10_000_000
    max_duration: float = 3_600.0
    min_dt: float = 1e-3
    max_dt: float = 10.0
    max_coordinate: float = 1e6
    max_speed: float = 1_000.0
    max_angle: float = 1_000.0
    min_vehicle_size: float = 0.01
    max_vehicle_size: float = 1_000.0
    max_lane_points: int = 5_000
    max_bank_bytes: int = 256 * 2**20

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"ReadLimits.{f.name}={value!r}: expected a finite number >= 0")
        for lo, hi in (("min_dt", "max_dt"), ("min_vehicle_size", "max_vehicle_size")):
            if not 0 < getattr(self, lo) <= getattr(self, hi):
                raise ValueError(f"ReadLimits: need 0 < {lo} <= {hi}, got {getattr(self, lo)} and {getattr(self, hi)}")

    def bounds(self, kind: str) -> tuple[float, float, str]:
        """``(lo, hi, field)`` for a kind of number: time, coordinate, extent, speed, angle or size."""
        c = self.max_coordinate
        return {
            "time": (0, self.max_time_step, "max_time_step"),
            "coordinate": (-c, c, "max_coordinate"),
            "extent": (0.0, 2 * c, "max_coordinate"),
            "speed": (-self.max_speed, self.max_speed, "max_speed"),
            "angle": (-self.max_angle, self.max_angle, "max_angle"),
            "size": (self.min_vehicle_size, self.max_vehicle_size, "min_vehicle_size, max_vehicle_size"),
        }[kind]

    def in_range(self, values: np.ndarray, kind: str) -> bool:
        """Whether every value is finite and within :meth:`bounds` (for the column-by-column fast paths)."""
        lo, hi, _ = self.bounds(kind)
        return bool(np.isfinite(values).all() and (values >= lo).all() and (values <= hi).all())


DEFAULT_LIMITS = ReadLimits()


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def parse_number(text: str, limits: ReadLimits, kind: str) -> float | int:
    """``text`` as a finite number within ``limits.bounds(kind)``; a time step is truncated to an int.

    Raises:
        ValueError: the reason, for the reader to name with the file, line and element.
    """
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"expected a number, got {text[:40]!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {text[:40]!r}")
    lo, hi, name = limits.bounds(kind)
    if not lo <= value <= hi:
        raise ValueError(f"{text[:40]!r} is outside [{_fmt(lo)}, {_fmt(hi)}] (ReadLimits.{name})")
    return int(value) if kind == "time" else value


def parse_id(text: str | None) -> int:
    """An integer id in ``[-MAX_ID, MAX_ID]``; ValueError otherwise."""
    value = int(text)  # TypeError for None, ValueError for non-integers and for more than 4300 digits
    if abs(value) > MAX_ID:
        raise ValueError("out of the 64-bit range")
    return value
