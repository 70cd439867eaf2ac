"""Synthetic critical scenarios (A, B, cut-out): ranges, feasibility, determinism, calibration."""

import pytest
import torch

from sadrl.envs.metrics import Termination
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.synthetic import KMH, SyntheticConfig, generate
from sadrl.scenarios.types import Track
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes

from .scenarios import free_road_goal

CFG = SyntheticConfig()


@pytest.fixture(scope="module")
def sets():
    gen = torch.Generator().manual_seed(0)
    return {kind: [generate(kind, gen) for _ in range(30)] for kind in ("A", "B", "cutout")}


@pytest.mark.parametrize("kind", ["A", "B", "cutout"])
def test_scenarios_are_feasible_and_valid(sets, kind):
    for sc in sets[kind]:
        assert feasibility_problems(sc) == []
    make_bank(sets[kind]).validate()


@pytest.mark.parametrize("kind", ["A", "B", "cutout"])
def test_parameters_lie_in_the_documented_ranges(sets, kind):
    for sc in sets[kind]:
        assert 2 <= len(sc.lanes) <= 4
        assert 3.5 <= sc.widths[0] <= 3.75
        x0, y0, yaw0, v0 = sc.ego
        assert 60 * KMH <= v0 <= 130 * KMH and yaw0 == 0.0
        assert sc.goal_s[0] > x0 + 0.5 * v0 * sc.horizon * sc.dt  # the goal is well ahead
        lead = sc.tracks[0]
        if kind == "A":
            assert lead.y[0].item() == pytest.approx(y0)
            assert CFG.headway_a[0] <= (lead.x[0].item() - x0 - 4.5) / v0 <= CFG.headway_a[1]
            decel = -(lead.v.diff() / sc.dt).min().item()
            assert CFG.decel_a[0] - 1e-6 <= decel <= CFG.decel_a[1] + 1e-6
        if kind == "B":
            assert abs(lead.y[0].item() - y0) == pytest.approx(sc.widths[0])  # from an adjacent lane ...
            assert lead.y[-1].item() == pytest.approx(y0)  # ... into the ego's
            lat = (lead.y.diff() / sc.dt).abs().max().item()
            assert CFG.lateral_speed[0] - 0.05 <= lat <= CFG.lateral_speed[1] + 1e-6
        if kind == "cutout":
            revealed = sc.tracks[1]
            assert lead.y[0].item() == pytest.approx(y0) and abs(lead.y[-1].item() - y0) == pytest.approx(sc.widths[0])
            assert revealed.y[0].item() == pytest.approx(y0) and revealed.v[-1].item() == pytest.approx(0.0)


def test_background_traffic_fills_other_lanes(sets):
    counts = [len(sc.tracks) - (1 if kind == "A" or kind == "B" else 2) for kind in sets for sc in sets[kind]]
    assert sum(c > 0 for c in counts) > 0.8 * len(counts)
    for kind in sets:
        for sc in sets[kind]:
            actors = 1 if kind in ("A", "B") else 2
            for tr in sc.tracks[actors:]:
                assert abs(tr.y[0].item() - sc.ego[1]) > 1.0  # not in the ego's lane


def test_same_seed_same_scenario():
    a = generate("B", torch.Generator().manual_seed(5))
    b = generate("B", torch.Generator().manual_seed(5))
    assert a.ego == b.ego and len(a.tracks) == len(b.tracks)
    assert all(torch.equal(x.x, y.x) and torch.equal(x.y, y.y) for x, y in zip(a.tracks, b.tracks))


def test_maintain_fails_in_critical_scenarios(sets):
    """Calibration: keeping lane and speed almost never reaches the goal (paper: 0 % on A, B, cut-out)."""
    for kind, limit in (("A", 0.0), ("B", 0.0), ("cutout", 0.1)):
        codes = maintain_outcomes(make_bank(sets[kind]).validate())
        share = (codes == int(Termination.GOAL_REACHED)).float().mean().item()
        assert share <= limit, f"{kind}: maintain reaches the goal in {share:.0%}"
        assert (codes == int(Termination.COLLISION)).float().mean() >= 0.9


def test_maintain_reaches_an_easy_goal():
    codes = maintain_outcomes(make_bank([free_road_goal(goal=(150.0, 250.0))]).validate())
    assert codes.tolist() == [int(Termination.GOAL_REACHED)]


def test_feasibility_names_the_problems():
    sc = free_road_goal()
    t = torch.arange(11, dtype=torch.float64) * 0.1
    still = Track(x=torch.full_like(t, 80.0), y=torch.full_like(t, 3.5), yaw=torch.zeros_like(t), v=torch.zeros_like(t))
    jump = Track(x=80.0 + 30 * t, y=torch.full_like(t, 0.0), yaw=torch.zeros_like(t),
                 v=torch.where(t < 0.5, 30.0, 10.0))
    spin = Track(x=200.0 + 10 * t, y=torch.full_like(t, 7.0), yaw=3 * t, v=torch.full_like(t, 10.0))
    on_ego = Track(x=torch.full_like(t, 50.0), y=torch.full_like(t, 3.5), yaw=torch.zeros_like(t),
                   v=torch.zeros_like(t), start=0)
    sc.tracks = [still, still, jump, spin, on_ego]
    problems = feasibility_problems(sc)
    assert "vehicles 0 and 1 overlap" in problems
    assert "vehicle 2: |acceleration| above 12.0 m/s^2" in problems
    assert "vehicle 3: |yaw rate| above 1.0 rad/s" in problems
    assert "the ego's start overlaps vehicle 4" in problems


def test_an_ego_starting_inside_an_unavoidable_collision_is_flagged():
    from sadrl.scenarios.builders import follow_lane
    from sadrl.scenarios.verify import unavoidable_at_start

    from .scenarios import stopped_car_ahead

    close = stopped_car_ahead(gap=8.0, speed=30.0)  # 3.5 m of gap at 30 m/s: contact in 0.12 s whatever the ego does
    for lane in (0, 2):
        close.tracks.append(follow_lane(close.lanes[lane], 50.0, 30.0, close.horizon + 1, close.dt))
    far = stopped_car_ahead(gap=80.0, speed=30.0)  # hard braking stops in 56 m
    later = stopped_car_ahead(gap=30.0, speed=15.0)  # maintain meets it after 1.7 s: not unavoidable now
    flagged = unavoidable_at_start(make_bank([close, far, later]).validate())
    assert flagged.tolist() == [True, False, False]
