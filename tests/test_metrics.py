"""Metrics against hand computations: time to collision at constant speeds and with the ego accelerating."""

import pytest
import torch

from sadrl.envs.metrics import first_contact, first_contact_batch_last, time_to_collision


def test_time_to_collision_against_hand_computed_times():
    # 30 m to a lead 6 m/s slower: 5 s; 12 m to a follower 4 m/s faster: 3 s; a gap that opens
    # or holds never closes; a gap already at 0 closing is a collision now.
    gap = torch.tensor([[30.0, 12.0], [30.0, 12.0], [0.0, 7.5]])
    closing = torch.tensor([[6.0, 4.0], [-6.0, 0.0], [2.0, 0.5]])
    ttc = time_to_collision(gap, closing)
    assert ttc.shape == (3, 2)
    assert ttc[0].tolist() == pytest.approx([5.0, 3.0])
    assert torch.isinf(ttc[1]).all()
    assert ttc[2].tolist() == pytest.approx([0.0, 15.0])


def test_first_contact_at_constant_speed_is_the_time_to_collision():
    g = torch.Generator().manual_seed(3)
    n = 200
    gap, rel = torch.rand(n, 2, generator=g) * 60, torch.randn(n, 2, generator=g) * 8
    behind = torch.tensor([False, True])
    t = first_contact(gap, rel, torch.ones(n, 2, dtype=torch.bool), behind, torch.full((n,), 20.0),
                      torch.tensor([0.0]), 0.0, 1e4)[:, 0]
    ttc = time_to_collision(gap, torch.where(behind, rel, -rel))
    finite = torch.isfinite(ttc)
    assert finite.float().mean() > 0.3
    torch.testing.assert_close(t[finite], ttc[finite], rtol=1e-4, atol=1e-4)
    assert torch.isinf(t[~finite]).all()
    # The batch-last form gives the same times.
    last = first_contact_batch_last(gap.t(), rel.t(), torch.ones(2, n, dtype=torch.bool), behind,
                                    torch.full((n,), 20.0), torch.tensor([0.0]), torch.tensor(0.0), 1e4)
    assert torch.equal(last.permute(2, 0, 1)[:, 0], t)


def test_first_contact_against_hand_computed_times():
    yes, ahead, behind = torch.tensor([[True]]), torch.tensor([False]), torch.tensor([True])
    v = torch.tensor([20.0])
    # A stopped car 20 m ahead of an ego at 20 m/s: contact after 1 s at constant speed;
    # braking at 4 m/s^2, 20 t - 2 t^2 = 20 at t = 5 - sqrt(15); braking at 10 m/s^2 stops
    # after 20 m, at 2 s: touching, just.
    gap, rel = torch.tensor([[20.0]]), torch.tensor([[-20.0]])
    t = first_contact(gap, rel, yes, ahead, v, torch.tensor([0.0, -4.0, -10.0, -12.0]), 0.0, 3.0)[0, :, 0]
    assert t[0] == pytest.approx(1.0) and t[1] == pytest.approx(5 - 15 ** 0.5, abs=1e-5)
    assert t[2] == pytest.approx(2.0, abs=1e-3) and torch.isinf(t[3])
    # A follower 10 m behind, 5 m/s faster: 2 s at constant speed, never if we speed up by 4 m/s^2
    # (10 - 5 t + 2 t^2 > 0); if we brake to a stop (a = -10, stopped at 2 s after 20 m), the
    # follower at 25 m/s closes 10 + 20 m... no: the gap 10 - 5 t - 5 t^2 hits 0 at t = 1.
    t = first_contact(torch.tensor([[10.0]]), torch.tensor([[5.0]]), yes, behind, v,
                      torch.tensor([0.0, 4.0, -10.0]), 0.0, 3.0)[0, :, 0]
    assert t[0] == pytest.approx(2.0) and torch.isinf(t[1]) and t[2] == pytest.approx(1.0, abs=1e-5)
    # After the ego has stopped the other one goes on alone: a car 5 m ahead driving away at
    # 2 m/s from an ego at 4 m/s braking at 2 m/s^2 (stops after 4 m in 2 s): gap 5 - 2 t + t^2 > 0.
    t = first_contact(torch.tensor([[5.0]]), torch.tensor([[-2.0]]), yes, ahead, torch.tensor([4.0]),
                      torch.tensor([-2.0]), 0.0, 3.0)
    assert torch.isinf(t).all()
    # A stopped car 3 m ahead of an ego at 4 m/s braking at 2 m/s^2: 4 t - t^2 = 3 at t = 1.
    t = first_contact(torch.tensor([[3.0]]), torch.tensor([[-4.0]]), yes, ahead, torch.tensor([4.0]),
                      torch.tensor([-2.0]), 0.0, 3.0)
    assert t.item() == pytest.approx(1.0, abs=1e-5)
    # Windows: only contacts from `lo` on count; a gap already closed counts at `lo`.
    t = first_contact(gap, rel, yes, ahead, v, torch.tensor([0.0]), torch.tensor([1.5]), 3.0)
    assert t.item() == pytest.approx(1.5)
    assert torch.isinf(first_contact(gap, rel, torch.tensor([[False]]), ahead, v, torch.tensor([0.0]), 0.0, 3.0)).all()


def test_first_contact_matches_dense_sampling():
    g = torch.Generator().manual_seed(0)
    n = 500
    gap = torch.rand(n, 2, generator=g) * 80 - 2
    rel = torch.randn(n, 2, generator=g) * 10
    v = torch.rand(n, generator=g) * 40
    behind = torch.tensor([False, True])
    accel = torch.tensor([1.5, 0.0, -3.5, -8.0])
    t = first_contact(gap, rel, torch.ones(n, 2, dtype=torch.bool), behind, v, accel, 0.0, 3.0)
    # Reference: positions on a fine time grid (float64).
    ts = torch.linspace(0, 3.0, 3001, dtype=torch.float64)
    v0, a = v.double()[:, None, None, None], accel.double()[None, :, None, None]
    stop = torch.where(a < 0, v0 / -a, torch.inf)
    tt = torch.minimum(ts, stop)
    x_ego = v0 * tt + 0.5 * a * tt * tt
    other = torch.where(behind, -1.0, 1.0).double()[None, None, :, None] * gap.double()[:, None, :, None]
    other = other + (v0 + rel.double()[:, None, :, None]) * ts
    diff = torch.where(behind[None, None, :, None], x_ego - other, other - x_ego)  # the gap over time
    hit = diff <= 0
    ref = torch.where(hit, ts, torch.inf).amin(-1)
    close = torch.isclose(t.double(), ref, atol=1.5e-3) | (torch.isinf(t) & torch.isinf(ref))
    assert close.float().mean() > 0.999, (t[~close][:5], ref[~close][:5])
