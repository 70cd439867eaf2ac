"""Typed, frozen configuration of the highway environment."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from sadrl.envs.dynamics import VEHICLE_TYPE_2, VehicleParams

__all__ = ["RewardConfig", "HighwayConfig"]


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights. Sparse by default: one value on the step an episode ends.

    Attributes:
        goal_reached: reward when the goal is reached.
        collision: reward on a collision.
        timeout: reward on a time-out.
        standstill: reward on a standstill.
        offroad: reward on leaving the road.
        progress: optional shaping per metre travelled along the road [1/m] (off: 0).
        lane_centre: optional shaping per step times ``|lateral offset| / half lane width``
            (off: 0; use a negative weight to reward keeping the centre).
    """

    goal_reached: float = 1.0
    collision: float = -1.0
    timeout: float = -1.0
    standstill: float = -1.0
    offroad: float = -1.0
    progress: float = 0.0
    lane_centre: float = 0.0


@dataclass(frozen=True)
class HighwayConfig:
    """Settings of :class:`~sadrl.envs.highway.HighwayEnv`.

    Attributes:
        vehicle: ego parameters (CommonRoad vehicle type 2 by default).
        reward: reward weights.
        standstill_speed: below this speed the ego counts as standing [m/s].
        standstill_time: standing longer than this, away from the goal, ends the episode [s].
        sensor_range: neighbours farther than this along the road are not observed [m].
        allow_reverse: if False the ego's speed is kept at or above 0 in every stage of the
            integrator (a braking command at standstill does nothing, and the ego never moves
            backwards); if True CommonRoad's ``v_min`` applies.
        invalid_action: what a NaN in the action does: ``"raise"`` (a ValueError naming the
            sub-envs) or ``"zero"`` (replaced by 0). Finite values beyond the bounds are
            always clipped to the action spec, then constrained by the vehicle model.
        compile: run the step's numerical core through ``torch.compile``.
    """

    vehicle: VehicleParams = VEHICLE_TYPE_2
    reward: RewardConfig = field(default_factory=RewardConfig)
    standstill_speed: float = 0.5
    standstill_time: float = 3.0
    sensor_range: float = 100.0
    allow_reverse: bool = False
    invalid_action: Literal["raise", "zero"] = "raise"
    compile: bool = False

    def __post_init__(self):
        if self.invalid_action not in ("raise", "zero"):
            raise ValueError(f"HighwayConfig.invalid_action: {self.invalid_action!r}, expected 'raise' or 'zero'")
        for name in ("standstill_time", "sensor_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HighwayConfig.{name}: must be positive, got {getattr(self, name)}")


def _typed(owner: str, key: str, value, default):
    """``value`` converted to the type of ``default``, or a ValueError naming the key."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{owner}.{key}: expected true or false, got {value!r}")
        return value
    if isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{owner}.{key}: expected a number, got {value!r}")
        return type(default)(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f"{owner}.{key}: expected a string, got {value!r}")
        return value
    raise ValueError(f"{owner}.{key}: cannot be set from a config file")


def _from_dict(cls, data: dict, owner: str, nested: dict):
    if not isinstance(data, dict):
        raise ValueError(f"{owner}: expected a mapping, got {type(data).__name__}")
    defaults = cls()
    known = {f for f in cls.__dataclass_fields__}
    kwargs = {}
    for key, value in data.items():
        if key not in known or key == "vehicle":
            raise ValueError(f"{owner}: unknown key {key!r} (known: {', '.join(sorted(known - {'vehicle'}))})")
        if key in nested:
            kwargs[key] = _from_dict(nested[key], value, f"{owner}.{key}", {})
        else:
            kwargs[key] = _typed(owner, key, value, getattr(defaults, key))
    return cls(**kwargs)


def config_from_dict(data: dict) -> HighwayConfig:
    """Build a :class:`HighwayConfig` from a mapping (e.g. ``configs/env/highway.yaml``).

    Unknown keys and values of the wrong type raise a ValueError that names the key. The ego
    vehicle stays CommonRoad vehicle type 2.
    """
    return _from_dict(HighwayConfig, data, "HighwayConfig", {"reward": RewardConfig})
