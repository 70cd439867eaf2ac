"""Ego dynamics: CommonRoad's kinematic single-track model (KS), batched.

The state follows CommonRoad's vehicle-model documentation (``vehicleModels_commonRoad.pdf``)
and its reference implementation ``vehiclemodels.vehicle_dynamics_ks``:

    x = [s_x, s_y, delta, v, psi]  # [m, m, rad, m/s, rad], reference point: rear axle
    u = [v_delta, a_long]          # [rad/s, m/s^2]

The state is an :class:`~sadrl.envs.state.EgoState` whose fields ``x, y, steer, v, yaw`` are
those five, in that order; the control a ``(..., 2)`` tensor, the environment's action.

with the steering and acceleration constraints applied to ``u`` inside the right-hand side,
exactly as the reference does, and the parameters of CommonRoad vehicle type 2 (BMW 320i).
Every function is pure and works on any leading batch shape, on any device.

``allow_reverse=False`` (the simulator's default) keeps the speed at or above 0 in every RK4
stage, not only at the end of the step: a stage whose speed would fall below 0 stands (speed 0
in its derivative), so braking at standstill leaves the vehicle where it is, and braking to a
stop never moves it backwards along its heading. The acceleration keeps CommonRoad's
constraints, so a step that brakes to exactly 0 ends at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from sadrl.envs.state import EgoState

__all__ = ["VehicleParams", "VEHICLE_TYPE_2", "constrain_controls", "ks_derivative", "rk4_step"]


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of a CommonRoad vehicle for the kinematic single-track model.

    Attributes:
        length: body length [m].
        width: body width [m].
        a: distance from the centre of gravity to the front axle [m].
        b: distance from the centre of gravity to the rear axle [m].
        steer_min: minimum steering angle [rad].
        steer_max: maximum steering angle [rad].
        steer_rate_min: minimum steering velocity [rad/s].
        steer_rate_max: maximum steering velocity [rad/s].
        v_min: minimum speed [m/s].
        v_max: maximum speed [m/s].
        v_switch: speed above which the engine's power limits the acceleration [m/s].
        a_max: maximum absolute acceleration [m/s^2].
    """

    length: float
    width: float
    a: float
    b: float
    steer_min: float
    steer_max: float
    steer_rate_min: float
    steer_rate_max: float
    v_min: float
    v_max: float
    v_switch: float
    a_max: float

    @property
    def wheelbase(self) -> float:
        """Distance between the axles [m]."""
        return self.a + self.b


# CommonRoad vehicle type 2 (BMW 320i), as in ``vehiclemodels.parameters_vehicle2``.
VEHICLE_TYPE_2 = VehicleParams(
    length=4.508,
    width=1.61,
    a=1.1561957064,
    b=1.4227170936,
    steer_min=-1.066,
    steer_max=1.066,
    steer_rate_min=-0.4,
    steer_rate_max=0.4,
    v_min=-13.9,
    v_max=50.8,
    v_switch=7.319,
    a_max=11.5,
)


def constrain_controls(state: EgoState, control: Tensor, p: VehicleParams) -> Tensor:
    """Apply CommonRoad's steering and acceleration constraints.

    Args:
        state: KS state, fields ``(...)``.
        control: ``(..., 2)`` requested ``[v_delta, a_long]``.
        p: vehicle parameters.

    Returns:
        ``(..., 2)`` the admissible controls (``steering_constraints`` and
        ``acceleration_constraints`` of ``vehiclemodels``, element-wise).
    """
    delta, v = state.steer, state.v
    v_delta, acc = control[..., 0], control[..., 1]
    # Steering: no rate beyond the rate limits, none that pushes past the angle limits.
    blocked = ((delta <= p.steer_min) & (v_delta <= 0)) | ((delta >= p.steer_max) & (v_delta >= 0))
    v_delta = torch.where(blocked, torch.zeros_like(v_delta), v_delta.clamp(p.steer_rate_min, p.steer_rate_max))
    # Acceleration: power limit above v_switch, none beyond the speed limits.
    pos_limit = torch.where(v > p.v_switch, p.a_max * p.v_switch / v.clamp_min(p.v_switch), torch.full_like(v, p.a_max))
    stopped = ((v <= p.v_min) & (acc <= 0)) | ((v >= p.v_max) & (acc >= 0))
    acc = torch.where(stopped, torch.zeros_like(acc), torch.minimum(acc.clamp_min(-p.a_max), pos_limit))
    return torch.stack((v_delta, acc), dim=-1)


def _forward_only(state: EgoState) -> EgoState:
    """``state`` with its speed clamped at 0."""
    return state._replace(v=state.v.clamp_min(0.0))


def _moved(state: EgoState, slope: EgoState, h: float | Tensor) -> EgoState:
    """``state + h * slope``, field by field."""
    return EgoState(*(f + h * df for f, df in zip(state, slope)))


def ks_derivative(state: EgoState, control: Tensor, p: VehicleParams, allow_reverse: bool = True) -> EgoState:
    """Right-hand side of the KS model, ``vehicle_dynamics_ks`` batched.

    Args:
        state: KS state, fields ``(...)``.
        control: ``(..., 2)`` requested controls (constrained here, as the reference does).
        p: vehicle parameters.
        allow_reverse: False: a speed below 0 counts as 0 (the vehicle stands).

    Returns:
        The time derivative of each field (``x`` holds ``dx/dt`` [m/s], ``steer`` the
        steering velocity [rad/s], ...).
    """
    if not allow_reverse:
        state = _forward_only(state)
    u = constrain_controls(state, control, p)
    v, psi = state.v, state.yaw
    return EgoState(x=v * torch.cos(psi), y=v * torch.sin(psi), steer=u[..., 0], v=u[..., 1],
                    yaw=v / p.wheelbase * torch.tan(state.steer))


def rk4_step(state: EgoState, control: Tensor, dt: float | Tensor, p: VehicleParams,
             allow_reverse: bool = True) -> EgoState:
    """One classical Runge-Kutta step of the KS model with the control held constant.

    Args:
        state: KS state, fields ``(...)``.
        control: ``(..., 2)`` requested controls.
        dt: step size [s], a float or a tensor broadcastable to ``(...)``.
        p: vehicle parameters.
        allow_reverse: True: CommonRoad's ``p.v_min`` applies (the reference model). False: the
            speed stays at or above 0 in every stage and in the result (see the module's notes).

    Returns:
        The state after ``dt``.
    """
    k1 = ks_derivative(state, control, p, allow_reverse)
    k2 = ks_derivative(_moved(state, k1, 0.5 * dt), control, p, allow_reverse)
    k3 = ks_derivative(_moved(state, k2, 0.5 * dt), control, p, allow_reverse)
    k4 = ks_derivative(_moved(state, k3, dt), control, p, allow_reverse)
    slope = EgoState(*(a + 2.0 * b + 2.0 * c + d for a, b, c, d in zip(k1, k2, k3, k4)))
    new = _moved(state, slope, dt / 6.0)
    return new if allow_reverse else _forward_only(new)
