"""The batched KS model against CommonRoad's reference ``vehicle_dynamics_ks``."""

import math

import numpy as np
import pytest
import torch

from sadrl.envs.dynamics import VEHICLE_TYPE_2, constrain_controls, rk4_step
from sadrl.envs.state import EgoState

vehiclemodels = pytest.importorskip("vehiclemodels")
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2  # noqa: E402
from vehiclemodels.vehicle_dynamics_ks import vehicle_dynamics_ks  # noqa: E402

DT, STEPS = 0.1, 100  # a 10 s rollout


def _rk4(x, u, dt, p, **kw):
    """:func:`rk4_step` on CommonRoad state vectors ``(..., 5)`` (the reference's layout)."""
    return torch.stack(tuple(rk4_step(EgoState(*x.unbind(-1)), u, dt, p, **kw)), dim=-1)

def _reference_rk4(x0, controls, p, dtype=np.float64):
    """The reference right-hand side, RK4-integrated in ``dtype`` (float32: what a float32 rollout can reach)."""
    dt, half, sixth = dtype(DT), dtype(0.5), dtype(1 / 6)
    x = np.array(x0, dtype=dtype)
    out = [x.copy()]
    for u in controls:
        f = lambda s: np.array(vehicle_dynamics_ks(s, u, p), dtype=dtype)  # noqa: E731
        k1 = f(x)
        k2 = f(x + half * dt * k1)
        k3 = f(x + half * dt * k2)
        k4 = f(x + dt * k3)
        x = (x + dt * sixth * (k1 + 2 * k2 + 2 * k3 + k4)).astype(dtype)
        out.append(x.copy())
    return np.stack(out)


def _float32_rollout(x0, controls):
    """``rk4_step`` in float32 from ``x0`` (B, 5) under ``controls`` (B, STEPS, 2); (B, STEPS + 1, 5) float64."""
    state = x0.to(torch.float32)
    ours = [state]
    for k in range(STEPS):
        state = _rk4(state, controls[:, k].to(torch.float32), DT, VEHICLE_TYPE_2)
        ours.append(state)
    return torch.stack(ours, dim=1).double().numpy()


def _controls(batch, gen):
    """Smooth random controls that also exceed the limits, so the constraints act."""
    t = torch.arange(STEPS, dtype=torch.float64) * DT
    freq = 0.1 + 0.5 * torch.rand(batch, 2, generator=gen, dtype=torch.float64)
    phase = 2 * math.pi * torch.rand(batch, 2, generator=gen, dtype=torch.float64)
    amp = torch.tensor([0.6, 14.0], dtype=torch.float64)  # beyond 0.4 rad/s and 11.5 m/s^2
    return amp * torch.sin(2 * math.pi * freq[:, None, :] * t[None, :, None] + phase[:, None, :])


def test_parameters_are_vehicle_type_2():
    p = parameters_vehicle2()
    ours = VEHICLE_TYPE_2
    assert (ours.length, ours.width, ours.a, ours.b) == (p.l, p.w, p.a, p.b)
    assert (ours.steer_min, ours.steer_max, ours.steer_rate_min, ours.steer_rate_max) == (
        p.steering.min, p.steering.max, p.steering.v_min, p.steering.v_max)
    assert (ours.v_min, ours.v_max, ours.v_switch, ours.a_max) == (
        p.longitudinal.v_min, p.longitudinal.v_max, p.longitudinal.v_switch, p.longitudinal.a_max)


def test_batched_rollout_matches_reference_in_float32():
    gen = torch.Generator().manual_seed(0)
    batch = 16
    controls = _controls(batch, gen)
    x0 = torch.zeros(batch, 5, dtype=torch.float64)
    x0[:, 0] = torch.rand(batch, generator=gen, dtype=torch.float64) * 100
    x0[:, 2] = (torch.rand(batch, generator=gen, dtype=torch.float64) * 2 - 1) * 0.05
    x0[:, 3] = torch.linspace(0.5, 45.0, batch, dtype=torch.float64)  # below and above v_switch
    x0[:, 4] = (torch.rand(batch, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
    p = parameters_vehicle2()
    ours = _float32_rollout(x0, controls)

    for i in range(batch):
        ref = _reference_rk4(x0[i].numpy(), controls[i].numpy(), p)
        err = np.abs(ours[i] - ref)
        assert err[:, [0, 1]].max() < 1e-3, f"position error {err[:, [0, 1]].max()} m in rollout {i}"
        assert err[:, [2, 4]].max() < 1e-3, f"angle error {err[:, [2, 4]].max()} rad in rollout {i}"
        assert err[:, 3].max() < 1e-3, f"speed error {err[:, 3].max()} m/s in rollout {i}"


def test_constraints_match_reference_elementwise():
    from vehiclemodels.utils.acceleration_constraints import acceleration_constraints
    from vehiclemodels.utils.steering_constraints import steering_constraints

    p = parameters_vehicle2()
    gen = torch.Generator().manual_seed(3)
    n = 2000
    state = torch.zeros(n, 5, dtype=torch.float64)
    state[:, 2] = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * 1.2
    state[:, 3] = torch.rand(n, generator=gen, dtype=torch.float64) * 70 - 16
    state[::7, 2] = p.steering.max  # exactly at the limits
    state[::11, 3] = p.longitudinal.v_min
    u = (torch.rand(n, 2, generator=gen, dtype=torch.float64) * 2 - 1) * torch.tensor([0.8, 20.0], dtype=torch.float64)
    ours = constrain_controls(EgoState(*state.unbind(-1)), u, VEHICLE_TYPE_2).numpy()
    for i in range(n):
        assert ours[i, 0] == pytest.approx(steering_constraints(state[i, 2].item(), u[i, 0].item(), p.steering))
        assert ours[i, 1] == pytest.approx(acceleration_constraints(state[i, 3].item(), u[i, 1].item(), p.longitudinal))


def _along_heading(states, psi0):
    """Travel along the initial heading of each state in ``states`` (..., 5) from the first."""
    d = states[..., :2] - states[..., :1, :2]
    return d[..., 0] * math.cos(psi0) + d[..., 1] * math.sin(psi0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_braking_at_standstill_does_not_move_without_reverse(dtype):
    psi = torch.tensor([0.0, 0.7, -2.5, math.pi], dtype=dtype)
    state = torch.stack([torch.full_like(psi, 10.0), torch.full_like(psi, -3.0), torch.zeros_like(psi),
                         torch.zeros_like(psi), psi], dim=-1)
    brake = torch.tensor([0.0, -20.0], dtype=dtype).expand(4, 2)  # beyond the limit: -11.5 m/s^2
    start = state.clone()
    for _ in range(20):  # 2 s
        state = _rk4(state, brake, DT, VEHICLE_TYPE_2, allow_reverse=False)
        assert (state[:, 3] == 0).all()
    assert torch.allclose(state[:, :2], start[:, :2], atol=1e-6, rtol=0)
    assert torch.equal(state[:, 4], start[:, 4])


@pytest.mark.parametrize("v0, accel", [(1.0, -11.5), (1.0, -3.0), (0.3, -11.5), (0.05, -1.0)])
def test_braking_to_a_stop_never_moves_backwards(v0, accel):
    state = torch.tensor([[0.0, 0.0, 0.02, v0, 0.4]], dtype=torch.float64)
    states = [state]
    for _ in range(30):
        state = _rk4(state, torch.tensor([[0.0, accel]], dtype=torch.float64), DT, VEHICLE_TYPE_2,
                         allow_reverse=False)
        states.append(state)
    states = torch.cat(states)
    s = _along_heading(states, 0.4)
    assert (s.diff() >= 0).all() and (states[:, 3] >= 0).all()
    # the braking distance, within half a step at the initial speed (the stop falls within the last step)
    assert states[-1, 3] == 0 and s[-1].item() == pytest.approx(v0 ** 2 / (2 * -accel), abs=v0 * DT / 2)


def test_reversing_still_works_with_allow_reverse():
    state = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    for _ in range(10):  # 1 s at -2 m/s^2
        state = _rk4(state, torch.tensor([[0.0, -2.0]], dtype=torch.float64), DT, VEHICLE_TYPE_2)
    assert state[0, 3].item() == pytest.approx(-2.0) and state[0, 0].item() == pytest.approx(-1.0)


def test_full_steering_range_at_speed_matches_a_float32_reference():
    """Steering swept to its limits (+-1.066 rad) at 2 to 48 m/s for 10 s: float32 rounding
    reaches about 2 mm in position (1e-3 no longer holds), as much as in a plain float32 RK4 of the
    reference; our rollout stays within 5e-5 m of that one, 1/40 of that float32 error (the two
    float32 rollouts differ in how their sin and cos round, numpy's by version, accumulated over
    the steps: 2.3e-5 m with numpy 2.4, below 1e-5 m with numpy 2.3)."""
    p = parameters_vehicle2()
    batch = 8
    t = torch.arange(STEPS, dtype=torch.float64) * DT
    controls = torch.zeros(batch, STEPS, 2, dtype=torch.float64)
    for i in range(batch):
        controls[i, :, 0] = 0.6 * torch.sign(torch.sin(2 * math.pi * (0.05 + 0.02 * i) * t + i))
        controls[i, :, 1] = 0.5 * torch.sin(2 * math.pi * 0.2 * t + i)
    x0 = torch.zeros(batch, 5, dtype=torch.float64)
    x0[:, 0] = torch.linspace(0.0, 90.0, batch, dtype=torch.float64)
    x0[:, 3] = torch.linspace(2.0, 48.0, batch, dtype=torch.float64)
    ours = _float32_rollout(x0, controls)
    worst, at_limit = 0.0, 0
    for i in range(batch):
        ref = _reference_rk4(x0[i].numpy(), controls[i].numpy(), p)
        ref32 = _reference_rk4(x0[i].numpy(), controls[i].numpy().astype(np.float32), p, np.float32)
        at_limit += np.abs(ref[:, 2]).max() > 1.0
        err, err32 = np.abs(ours[i] - ref)[:, :2].max(), np.abs(ref32 - ref)[:, :2].max()
        assert np.abs(ours[i] - ref32)[:, :2].max() < 5e-5
        assert err < 5e-3 and err == pytest.approx(err32, rel=0.1, abs=5e-5)
        worst = max(worst, err)
    assert at_limit >= 6 and worst > 1e-3  # the steering limit is reached; the 1e-3 bound above would fail
