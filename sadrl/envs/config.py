"""Typed, frozen configuration of the highway environment.

The trainers compose these dataclasses into their Hydra configs (``env.*``, ``env.reward.*``, see
:mod:`sadrl.trainers.config`), which type-check every value and run the range checks of ``__post_init__``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from sadrl.envs.dynamics import VEHICLE_TYPE_2, VehicleParams
from sadrl.envs.reactive import ReactiveConfig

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
        neighbor_motion: also observe each neighbour's acceleration and lateral speed
            (``("observation", "neighbor_motion")``, see :mod:`sadrl.envs.observation`): what a
            radar tracker gives, beyond the paper's gaps and relative speeds. Off by default
            (the paper's observation); open-loop replay only (not with ``reactive``).
        reactive: followers that would drive into the ego switch to IDM
            (:mod:`sadrl.envs.reactive`); off by default (``vehicles=0``): every other vehicle
            replays its recording open loop, as in the paper.
    """

    vehicle: VehicleParams = VEHICLE_TYPE_2
    reward: RewardConfig = field(default_factory=RewardConfig)
    standstill_speed: float = 0.5
    standstill_time: float = 3.0
    sensor_range: float = 100.0
    allow_reverse: bool = False
    invalid_action: str = "raise"
    compile: bool = False
    neighbor_motion: bool = False
    reactive: ReactiveConfig = field(default_factory=ReactiveConfig)

    def __post_init__(self):
        if self.invalid_action not in ("raise", "zero"):
            raise ValueError(f"HighwayConfig.invalid_action must be raise or zero, got {self.invalid_action!r}")
        if self.neighbor_motion and self.reactive.vehicles:
            raise ValueError("HighwayConfig.neighbor_motion needs open-loop replay (reactive.vehicles=0), "
                             f"got reactive.vehicles={self.reactive.vehicles}")
        for name in ("standstill_time", "sensor_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HighwayConfig.{name} must be positive, got {getattr(self, name)}")
