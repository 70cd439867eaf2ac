"""IDM against a scalar reference; simulated naturalistic traffic: feasible, lively, mostly easy."""

import math

import pytest
import torch

from sadrl.envs.metrics import Termination
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.naturalistic import generate_naturalistic, idm_acceleration
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes


def idm_scalar(v, gap, dv, v0, T, a, b, s0):
    """The IDM as written in Treiber, Hennecke and Helbing (2000), one vehicle at a time."""
    s_star = s0 + max(0.0, v * T + v * dv / (2 * math.sqrt(a * b)))
    return a * (1 - (v / v0) ** 4 - (s_star / gap) ** 2)


def test_batched_idm_matches_the_scalar_reference():
    gen = torch.Generator().manual_seed(0)
    n = 500
    r = lambda lo, hi: lo + (hi - lo) * torch.rand(n, generator=gen, dtype=torch.float64)  # noqa: E731
    v, gap, dv, v0, T, a = r(0, 40), r(1, 150), r(-10, 10), r(20, 40), r(0.8, 2.0), r(0.8, 2.0)
    ours = idm_acceleration(v, gap, dv, v0, T, a, 2.0, 2.0)
    ref = torch.tensor([idm_scalar(*(x[i].item() for x in (v, gap, dv, v0, T, a)), 2.0, 2.0) for i in range(n)])
    torch.testing.assert_close(ours, ref.double())
    free = idm_acceleration(torch.tensor([20.0]), torch.tensor([math.inf]), torch.zeros(1), torch.tensor([30.0]),
                            torch.tensor([1.5]), torch.tensor([1.2]), 2.0, 2.0)
    assert free.item() == pytest.approx(1.2 * (1 - (20 / 30) ** 4))


@pytest.fixture(scope="module")
def traffic():
    gen = torch.Generator().manual_seed(0)
    return [generate_naturalistic(gen) for _ in range(12)]


def test_traffic_is_feasible_and_changes_lanes(traffic):
    for sc in traffic:
        assert feasibility_problems(sc) == []
    changers = sum(int((tr.y.diff().abs() > 1e-6).any()) for sc in traffic for tr in sc.tracks)
    assert changers >= 12  # MOBIL lane changes happen
    make_bank(traffic).validate()


def test_maintain_mostly_reaches_the_goal_in_everyday_traffic(traffic):
    """Calibration: the paper's maintain reaches 92 % of real-road goals; here at least 60 %."""
    codes = maintain_outcomes(make_bank(traffic).validate())
    assert (codes == int(Termination.GOAL_REACHED)).float().mean() >= 0.6


def test_same_seed_same_traffic():
    a = generate_naturalistic(torch.Generator().manual_seed(4))
    b = generate_naturalistic(torch.Generator().manual_seed(4))
    assert a.ego == b.ego and all(torch.equal(x.x, y.x) for x, y in zip(a.tracks, b.tracks))
