"""The pilot: a non-learned module that turns a maneuver option into the ego's control.

Lateral: keep lane tracks the lane centre; a lane change follows a quintic lateral profile
from the current position to the target lane's centre in ``lane_change_duration`` seconds,
tracked by a curvature controller with feed-forward of the road's curvature and the
profile's lateral acceleration, through a first-order steering-angle servo. A lane change
is committed: once started, the lateral part of later options is ignored until it ends
(the shield may abort it, see :func:`abort_lane_change`). A change towards a lane that does
not exist is not started.

Longitudinal: each part tracks its acceleration (:class:`~sadrl.modules.options.OptionConfig`)
within the vehicle's limits (engine power above ``v_switch``, ``v_max``) and never below the
acceleration that would stop the vehicle within the step.

The maneuver state (:data:`PILOT_STATE`) lives in the tensordict under ``"pilot"``: the
pilot reads ``("pilot", k)`` and writes the new state to ``("next", "pilot", k)``, the way
TorchRL's recurrent modules carry their hidden state, and :func:`pilot_primer` puts it on
an environment so that resets (full or partial) clear it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from sadrl.compiling import compile_core
from sadrl.envs import observation as ob
from sadrl.envs.dynamics import VEHICLE_TYPE_2, VehicleParams
from sadrl.modules.options import CHANGE_LEFT, CHANGE_RIGHT, KEEP_LANE, OptionConfig, split_option

__all__ = ["PILOT_STATE", "Pilot", "pilot_step", "abort_lane_change", "lane_change_rate", "pilot_state_spec", "pilot_primer",
           "smooth_step"]

#: The maneuver state, each ``(B,)``.
PILOT_STATE = (
    "direction",  # long: +1 lane change to the left, -1 to the right, 0 none
    "target",  # long: index of the lane the change goes to (0 = leftmost)
    "elapsed",  # float: time since the lane change started [s]
    "offset0",  # float: lateral offset from the target lane's centre at the start [m], positive left
    "last",  # long: direction of the last lane change that ended (+1 left, -1 right, 0 none yet)
    "since",  # float: time since it ended [s]
)
STOP_DISTANCE = 1.0  # [m]


def pilot_state_spec(batch_shape: torch.Size | tuple = (), device: torch.device | str | None = None) -> Composite:
    """The spec of ``"pilot"``: a Composite of :data:`PILOT_STATE`."""
    batch_shape = torch.Size(batch_shape)
    kinds = {"direction": torch.long, "target": torch.long, "elapsed": torch.float32, "offset0": torch.float32,
             "last": torch.long, "since": torch.float32}
    return Composite(
        {k: Unbounded(shape=batch_shape, dtype=kinds[k], device=device) for k in PILOT_STATE},
        shape=batch_shape, device=device,
    )


def pilot_primer(batch_shape: torch.Size | tuple = (), device: torch.device | str | None = None) -> TensorDictPrimer:
    """A :class:`~torchrl.envs.TensorDictPrimer` that sets the maneuver state to "none" at reset."""
    return TensorDictPrimer(Composite(pilot=pilot_state_spec(batch_shape, device), shape=torch.Size(batch_shape),
                                      device=device), default_value=0.0, reset_key="_reset")


def smooth_step(tau: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The smooth step ``10 t^3 - 15 t^4 + 6 t^5`` and its first two derivatives in ``t``."""
    t2 = tau * tau
    return (t2 * tau * (10 - 15 * tau + 6 * t2), t2 * (30 - 60 * tau + 30 * t2), tau * (60 - 180 * tau + 120 * t2))


def lane_change_rate(v: Tensor, options: OptionConfig) -> tuple[Tensor, Tensor, Tensor]:
    """How fast a lane change's profile runs at speed ``v`` ``(B,)`` [m/s], in profile seconds per second.

    1 from ``options.lane_change_speed`` up (the profile takes ``lane_change_duration``
    seconds); below it ``v / lane_change_speed`` (the profile runs over the distance it covers
    at that speed); below ``options.stop_speed`` that times ``(v / stop_speed)^2`` (the
    profile's heading, ``rate / v``, falls with the square of the speed, so that braking to a
    stop at a constant deceleration asks for a constant curvature).

    Returns:
        ``(rate, rate / v, d rate / d v)``, each ``(B,)``, finite at ``v = 0``.
    """
    fast = v >= options.lane_change_speed
    low = (v / options.stop_speed).clamp(0.0, 1.0)
    low = low * low
    per_speed = torch.where(fast, 1 / v.clamp_min(options.lane_change_speed), low / options.lane_change_speed)
    rate = torch.where(fast, 1.0, v * per_speed)
    rate_dv = torch.where(fast, 0.0, torch.where(v < options.stop_speed, 3 * low, 1.0) / options.lane_change_speed)
    return rate, per_speed, rate_dv


def pilot_step(
    option: Tensor, ego: Tensor, state: dict[str, Tensor], num_lanes: int, dt: float,
    vehicle: VehicleParams = VEHICLE_TYPE_2, options: OptionConfig = OptionConfig(),
) -> tuple[Tensor, dict[str, Tensor]]:
    """The control for one step of every sub-env, and the maneuver state after it.

    Args:
        option: ``(B,)`` long option indices.
        ego: ``(B, F)`` ``("observation", "ego")`` (:data:`sadrl.envs.observation.EGO_FEATURES`).
        state: the maneuver state, :data:`PILOT_STATE` each ``(B,)``.
        num_lanes: lanes of the environment's bank (to read the lane index).
        dt: the environment's time step [s].
        vehicle: the ego's parameters.
        options: what the options mean.

    Returns:
        ``(control, new_state)``: ``(B, 2)`` ``[steering velocity, acceleration]`` within the
        vehicle's limits, and the state after the step.
    """
    f = ob.decode_ego(ego, num_lanes)
    lane, d, width = f.lane_index, f.lateral_offset, f.lane_width
    lat, lon = split_option(option.reshape(-1))
    direction, target, elapsed, offset0, last, since = (state[k] for k in PILOT_STATE)
    # Start a lane change where none runs and the target lane exists.
    want = torch.where(lat == CHANGE_LEFT, 1, torch.where(lat == CHANGE_RIGHT, -1, 0))
    possible = torch.where(want > 0, f.lane_left_exists, f.lane_right_exists) & (lat != KEEP_LANE)
    start = (direction == 0) & possible
    direction = torch.where(start, want, direction)
    target = torch.where(start, lane - want, target)
    elapsed = torch.where(start, 0.0, elapsed)
    offset0 = torch.where(start, d + (target - lane).to(d.dtype) * width, offset0)
    active = direction != 0
    # Longitudinal: the part's acceleration within the engine's and the speed's limits.
    speed = f.speed
    accel = torch.tensor(options.accelerations, dtype=speed.dtype, device=speed.device)[lon]
    a_hi = torch.minimum(vehicle.a_max * (vehicle.v_switch / speed.clamp_min(1e-3)).clamp_max(1.0),
                         (vehicle.v_max - speed) / dt).clamp_min(0.0)
    a_lo = torch.maximum(torch.full_like(speed, -vehicle.a_max), -speed.clamp_min(0.0) / dt)
    accel = torch.minimum(torch.maximum(accel, a_lo), a_hi)
    # Lateral error from the reference: the target lane's centre, or the own lane's.
    e = torch.where(active, d + (target - lane).to(d.dtype) * width, d)
    T = options.lane_change_duration
    # The profile runs at ``rate`` profile seconds per second (``elapsed`` is the profile's
    # time); the feed-forward looks ahead by the steering servo's lag.
    v = speed.clamp_min(0.0)
    rate, per_speed, rate_dv = lane_change_rate(v, options)
    rate_dot = rate_dv * accel
    tau = (elapsed / T).clamp(0.0, 1.0)
    tau_ff = ((elapsed + max(options.steering_time_constant, dt) * rate) / T).clamp(0.0, 1.0)
    p, dp_now, _ = smooth_step(tau)
    _, dp, ddp = smooth_step(tau_ff)
    zero = torch.zeros_like(e)
    e_ref = torch.where(active, offset0 * (1 - p), zero)
    de_ref = torch.where(active, -offset0 * dp_now * rate / T, zero)
    dde_ref = torch.where(active, -offset0 * (ddp * (rate * rate) / (T * T) + dp * rate_dot / T), zero)
    heading_ref = torch.where(active, -offset0 * dp_now * per_speed / T, zero)  # de_ref / v, finite at v = 0
    # Below ``lateral_speed`` the gains are per metre (the frequency in time falls with the
    # speed): every term below is then of order v^2 and the curvature stays bounded as v -> 0.
    w = options.lateral_frequency * (v / options.lateral_speed).clamp_max(1.0)
    z = options.lateral_damping
    # The observed offset is the box centre's, ``b`` ahead of the rear axle: it also moves
    # sideways as the car yaws.
    yaw_rate = f.speed * torch.tan(f.steering_angle) / vehicle.wheelbase
    de = f.speed * torch.sin(f.heading_error) + vehicle.b * yaw_rate * torch.cos(f.heading_error)
    dde = dde_ref + 2 * z * w * (de_ref - de) + w * w * (e_ref - e)
    v = f.speed.clamp_min(1e-3)
    kappa = f.lane_curvature + dde / (v * v * torch.cos(f.heading_error).clamp_min(0.5))
    # Braking to a stop within d = v^2 / 2|a|: the heading error's gain is at least 1/d per
    # metre (1/STOP_DISTANCE at most), so that the heading is aligned when the car stops.
    gain = 2 * z * options.lateral_frequency / v.clamp_min(options.lateral_speed)
    stop_gain = 1 / torch.maximum(v * v / (2 * accel.abs()).clamp_min(1e-6), torch.full_like(v, STOP_DISTANCE))
    extra = torch.where(accel < 0, (stop_gain - gain).clamp_min(0.0), 0.0)
    kappa = kappa + extra * (heading_ref - f.heading_error)
    delta_des = torch.atan(vehicle.wheelbase * kappa).clamp(vehicle.steer_min, vehicle.steer_max)
    steer = (delta_des - f.steering_angle) / max(options.steering_time_constant, dt)
    steer = torch.minimum(torch.maximum(steer, (vehicle.steer_min - f.steering_angle) / dt),
                          (vehicle.steer_max - f.steering_angle) / dt)
    steer = steer.clamp(vehicle.steer_rate_min, vehicle.steer_rate_max)
    # The lane change ends when its profile's time is up.
    elapsed = torch.where(active, elapsed + dt * rate, 0.0)
    done = active & (elapsed >= T - 1e-4)
    new = dict(direction=torch.where(done, 0, direction), target=torch.where(active & ~done, target, 0),
               elapsed=torch.where(done, 0.0, elapsed), offset0=torch.where(active & ~done, offset0, 0.0),
               last=torch.where(done, direction, last), since=torch.where(done, 0.0, (since + dt).clamp_max(1e4)))
    return torch.stack((steer, accel), dim=-1), new


def abort_lane_change(ego: Tensor, state: dict[str, Tensor], num_lanes: int, abort: Tensor) -> dict[str, Tensor]:
    """Turn running lane changes where ``abort`` ``(B,)`` holds into a return to the lane they left.

    The return is a lane change of its own (a fresh profile from the current position); it
    is committed like any other.
    """
    f = ob.decode_ego(ego, num_lanes)
    direction, target = state["direction"], state["target"]
    abort = abort & (direction != 0)
    origin = target + direction  # a change to the left went from lane target + 1
    back = origin - f.lane_index
    return dict(
        direction=torch.where(abort, -direction, direction),
        target=torch.where(abort, origin, target),
        elapsed=torch.where(abort, 0.0, state["elapsed"]),
        offset0=torch.where(abort, f.lateral_offset - back.to(f.lateral_offset.dtype) * f.lane_width,
                            state["offset0"]),
        last=state["last"], since=state["since"],
    )


class Pilot(TensorDictModuleBase):
    """:func:`pilot_step` as a ``TensorDictModule``.

    Reads ``option_key``, ``("observation", "ego")`` and ``("pilot", k)``; writes ``"action"``
    (the simulator's control) and ``("next", "pilot", k)``. Without a ``"pilot"`` entry
    (no primer on the env) it starts from "no maneuver".

    Args:
        num_lanes: lanes of the environment's bank.
        dt: the environment's time step [s].
        vehicle: the ego's parameters.
        options: what the options mean.
        option_key: where the high-level policy writes the option.
        compile: run :func:`pilot_step` through ``torch.compile``.

    Examples:
        >>> from sadrl.envs import HighwayEnv
        >>> from sadrl.scenarios.builders import random_traffic_bank
        >>> env = HighwayEnv(random_traffic_bank(4), batch_size=2)
        >>> pilot = Pilot.for_env(env)
        >>> td = env.reset().set("option", torch.tensor([1, 5]))
        >>> pilot(td)["action"].shape
        torch.Size([2, 2])
    """

    def __init__(self, num_lanes: int, dt: float, vehicle: VehicleParams = VEHICLE_TYPE_2,
                 options: OptionConfig | None = None, option_key: str = "option", compile: bool = False):
        super().__init__()
        self._step_fn = compile_core(pilot_step) if compile else pilot_step
        self.num_lanes, self.dt, self.vehicle = int(num_lanes), float(dt), vehicle
        self.options = options or OptionConfig()
        self.option_key = option_key
        self.in_keys = [option_key, ("observation", "ego"), *(("pilot", k) for k in PILOT_STATE)]
        self.out_keys = ["action", *(("next", "pilot", k) for k in PILOT_STATE)]

    @classmethod
    def for_env(cls, env, options: OptionConfig | None = None, option_key: str = "option") -> "Pilot":
        """A pilot for a :class:`~sadrl.envs.HighwayEnv` (or an env that wraps one); compiled if the env is."""
        base = getattr(env, "base_env", env)
        dts = base.bank.dt.unique()
        if dts.numel() != 1:
            raise ValueError(f"Pilot.for_env: the bank mixes time steps {dts.tolist()}; the pilot needs one")
        return cls(base.bank.num_lanes, float(dts[0]), base.config.vehicle, options, option_key,
                   compile=base.config.compile)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        control, new = self.control(tensordict, tensordict.get(self.option_key))
        tensordict.set("action", control.reshape(*tensordict.batch_size, 2))
        for k in PILOT_STATE:
            tensordict.set(("next", "pilot", k), new[k].reshape(tensordict.batch_size))
        return tensordict

    def control(self, tensordict: TensorDictBase, option: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """:func:`pilot_step` for ``option`` from the observation and maneuver state in ``tensordict``.

        Returns the ``(B, 2)`` control and the state after the step, flattened to ``(B,)``.
        """
        ego = tensordict.get(("observation", "ego"))
        return self._step_fn(option.reshape(-1), ego.reshape(-1, ego.shape[-1]), self.read_state(tensordict),
                             self.num_lanes, self.dt, self.vehicle, self.options)

    def read_state(self, tensordict: TensorDictBase) -> dict[str, Tensor]:
        """The maneuver state in ``tensordict``, flattened to ``(B,)`` (zeros where absent)."""
        ego = tensordict.get(("observation", "ego"))
        n = ego.reshape(-1, ego.shape[-1]).shape[0]
        state = {}
        for k in PILOT_STATE:
            value = tensordict.get(("pilot", k), None)
            if value is None:
                dtype = torch.long if k in ("direction", "target", "last") else ego.dtype
                value = torch.zeros(n, dtype=dtype, device=ego.device)
            state[k] = value.reshape(n)
        return state
