"""The step's candidate search (neighbours, collision candidates) against brute force over all vehicles."""

import math

import torch

from sadrl.envs.geometry import boxes_overlap
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.observation import EGO_INDEX, LATERAL_SCALE, SPEED_SCALE
from sadrl.envs.road import project_points
from sadrl.scenarios.builders import make_bank, straight_road
from sadrl.scenarios.types import Scenario, Track
from sadrl.envs.state import EgoState, TrafficState


def brute_force_neighbors(ego_s, ego_d, ego_v, ego_lane, ego_length, veh, sensor_range):
    """Nearest vehicle per slot by scanning every vehicle; ties go to the lowest index."""
    out = torch.zeros(len(ego_s), 6, 4)
    for b in range(len(ego_s)):
        for slot in range(6):
            rel, follower = slot // 2 - 1, slot % 2 == 1
            best = None
            for n in range(veh.s.shape[1]):
                r = TrafficState(*(f[b, n] for f in veh))
                ds = (r.s - ego_s[b]).item()
                lane = int(r.lane)
                if not r.valid or lane < 0 or lane - int(ego_lane[b]) != rel:
                    continue
                if (ds < 0) != follower or abs(ds) > sensor_range:
                    continue
                if best is None or abs(ds) < best[0]:
                    best = (abs(ds), r)
            if best is None:
                out[b, slot] = torch.tensor([1.0, 0.0, 0.0, 0.0])
            else:
                dist, r = best
                out[b, slot] = torch.tensor([
                    (dist - 0.5 * (ego_length + r.length)) / sensor_range,
                    (r.v - ego_v[b]) / SPEED_SCALE, (r.d - ego_d[b]) / LATERAL_SCALE, 1.0])
    return out


def weaving_traffic(num_scenarios=3, vehicles=30, horizon=60, seed=0):
    """Vehicles that weave across lanes, leave the road, appear late and leave early."""
    gen = torch.Generator().manual_seed(seed)
    scenarios = []
    for _ in range(num_scenarios):
        lanes, widths = straight_road(4, 3.5, 800.0)
        tracks = []
        t = torch.arange(horizon + 1, dtype=torch.float64) * 0.1
        for _ in range(vehicles):
            x0 = 40 + 260 * torch.rand((), generator=gen, dtype=torch.float64).item()
            v = 15 + 20 * torch.rand((), generator=gen, dtype=torch.float64).item()
            y0 = -3.0 + 16.0 * torch.rand((), generator=gen, dtype=torch.float64).item()
            amp, w = 3.0 * torch.rand((), generator=gen).item(), 0.5 + torch.rand((), generator=gen).item()
            start = int(torch.randint(0, horizon // 2, (), generator=gen))
            k = int(torch.randint(horizon // 3, horizon + 1 - start, (), generator=gen))
            tt = t[:k]
            y = y0 + amp * torch.sin(w * tt)
            tracks.append(Track(x=x0 + v * tt, y=y, yaw=torch.atan2(amp * w * torch.cos(w * tt), torch.full_like(tt, v)),
                                v=torch.full_like(tt, v), start=start, length=4.0 + 8 * torch.rand((), generator=gen).item(),
                                width=1.8 + 0.7 * torch.rand((), generator=gen).item()))
        scenarios.append(Scenario(lanes=lanes, widths=widths, ego=(20.0, 3.5, 0.0, 20.0), horizon=horizon,
                                  tracks=tracks, goal_s=(700.0, 800.0), ref_lane=3))
    return make_bank(scenarios).validate()


def test_fast_search_matches_brute_force():
    bank = weaving_traffic()
    env = HighwayEnv(bank, batch_size=1, seed=0)
    S, T, N = bank.batch_size[0], env._T, bank.num_vehicles
    gen = torch.Generator().manual_seed(1)
    n = 600
    scen = torch.randint(0, S, (n,), generator=gen)
    t = torch.randint(0, bank.horizon[0].item() + 1, (n,), generator=gen)
    every = TrafficState(*(f.view(S, T, N)[scen, t] for f in env._traffic.vehicles))  # fields (n, N)
    # Half the egos right on top of a present vehicle (collisions), half anywhere.
    pick = torch.randint(0, N, (n,), generator=gen)
    host = TrafficState(*(f[torch.arange(n), pick] for f in every))
    cx = torch.where(torch.arange(n) % 2 == 0, host.x + 3 * torch.randn(n, generator=gen),
                     40 + 300 * torch.rand(n, generator=gen))
    cy = torch.where(torch.arange(n) % 2 == 0, host.y + 1.5 * torch.randn(n, generator=gen),
                     -1.5 + 13 * torch.rand(n, generator=gen))
    yaw = 0.2 * torch.randn(n, generator=gen)
    vp = env.config.vehicle
    ego = EgoState(x=cx - vp.b * torch.cos(yaw), y=cy - vp.b * torch.sin(yaw), steer=torch.zeros(n),
                   v=25 * torch.rand(n, generator=gen), yaw=yaw)
    hint = project_points(env._road, scen, cx[:, None], cy[:, None]).segment[:, 0]
    ev = env._evaluate(scen, t, ego, torch.zeros(n), hint, env._window_centre)

    # Collisions: every vehicle, every pair.
    hit = boxes_overlap(cx[:, None], cy[:, None], torch.cos(yaw)[:, None], torch.sin(yaw)[:, None],
                        torch.tensor(vp.length / 2), torch.tensor(vp.width / 2),
                        every.x, every.y, every.cos_yaw, every.sin_yaw, every.length / 2, every.width / 2)
    ref_hit = (hit & every.valid).any(-1)
    assert ref_hit.float().mean() > 0.2
    assert (ev["collision"] == ref_hit).all()

    # Neighbours: the ego's lane, s and d as the env computed them.
    lane_idx = torch.tensor([round(x * 3) for x in ev["ego"][:, EGO_INDEX["lane_index"]].tolist()])
    ego_d = project_points(env._road, scen, cx[:, None], cy[:, None]).d[:, 0, 3]
    ref = brute_force_neighbors(ev["s"], ego_d, ego.v, lane_idx, vp.length, every, env.config.sensor_range)
    assert ref[..., 3].sum() > n  # many slots filled
    torch.testing.assert_close(ev["neighbors"], ref, atol=1e-5, rtol=1e-5)
    assert env._traffic.window < N  # the search looks at fewer vehicles than all
    assert env._traffic.reach > 0.5 * (math.hypot(vp.length, vp.width) + math.hypot(12.0, 2.5))


def test_envs_on_one_bank_index_its_vehicles_once_and_a_changed_bank_again(monkeypatch):
    import sadrl.envs.traffic as traffic
    from sadrl.scenarios.builders import random_traffic_bank

    built = []
    real = traffic.build_traffic_index
    monkeypatch.setattr(traffic, "build_traffic_index", lambda *a, **k: built.append(1) or real(*a, **k))
    traffic._INDEXES.clear()
    bank = random_traffic_bank(3, horizon=30, seed=4)
    first, second = HighwayEnv(bank, batch_size=2), HighwayEnv(bank, batch_size=3)
    assert len(built) == 1 and first._traffic is second._traffic
    bank.veh_x[0, 0, :] += 1.0  # an in-place change: the old index no longer describes the bank
    third = HighwayEnv(bank, batch_size=2)
    assert len(built) == 2 and third._traffic is not first._traffic
    moved = third._traffic.vehicles.x.view(3, 31, -1)[0, :, 0]
    assert torch.allclose(moved, first._traffic.vehicles.x.view(3, 31, -1)[0, :, 0] + 1.0)


def test_envs_on_one_bank_share_its_road_and_a_bank_whose_lanes_moved_gets_its_own():
    from sadrl.envs.road import Road
    from sadrl.scenarios.builders import random_traffic_bank

    bank = random_traffic_bank(3, horizon=30, seed=4)
    first, second = HighwayEnv(bank, batch_size=2), HighwayEnv(bank, batch_size=3)
    assert first._road is second._road
    bank.lane_xy[..., 1] += 0.5  # in place: every lane half a metre to the left
    third = HighwayEnv(bank, batch_size=2)
    assert third._road is not first._road
    assert torch.equal(third._road.segments, Road.from_lanes(bank.lane_xy, bank.lane_width, bank.lane_valid).segments)
    assert not torch.equal(third._road.segments, first._road.segments)


def _lane_orders_by_sorting(s, valid, lane, num_lanes):
    """The per-lane orders by the definition: a stable sort along ``s`` of each lane's vehicles, cut
    to the most any lane holds."""
    per_lane = [torch.where(valid & (lane == j), s, torch.inf).sort(dim=-1, stable=True) for j in range(num_lanes)]
    keys = torch.stack([p[0] for p in per_lane], dim=2)
    ids = torch.stack([p[1] for p in per_lane], dim=2)
    M = max(1, int(torch.isfinite(keys).sum(-1).max()))
    return keys[..., :M], ids[..., :M]


def test_the_lane_orders_are_each_lanes_stable_sort_along_the_road(monkeypatch):
    import sadrl.envs.traffic as traffic

    monkeypatch.setattr(traffic, "_CHUNK", 3)  # several chunks, the last one short
    gen = torch.Generator().manual_seed(4)
    S, T, N, L = 7, 5, 9, 3
    s = torch.randint(0, 6, (S, T, N), generator=gen).float()  # many ties
    s[0, 0, 2] = torch.inf  # a present vehicle off the lanes' length
    valid = torch.rand(S, T, N, generator=gen) < 0.8
    lane = torch.randint(-1, L, (S, T, N), generator=gen)  # -1: off every lane
    order = torch.where(valid, s, torch.inf).sort(dim=-1, stable=True)[1]
    got_s, got_ids = traffic._lane_orders(s, valid, lane, order, L)
    want_s, want_ids = _lane_orders_by_sorting(s, valid, lane, L)
    assert torch.equal(got_s, want_s) and torch.equal(got_ids, want_ids)


def test_the_window_counts_the_most_vehicles_within_reach_ahead():
    import sadrl.envs.traffic as traffic

    gen = torch.Generator().manual_seed(5)
    for _ in range(20):
        s = (torch.rand(6, 12, generator=gen) * 40).round()  # ties, some within reach exactly
        s = torch.where(torch.rand(6, 12, generator=gen) < 0.2, torch.inf, s).sort(-1)[0]
        reach = 6.0
        # by the definition: from each present vehicle, those at most reach metres ahead, itself included
        want = max([1] + [int(((s[r] >= s[r, i]) & (s[r] <= s[r, i] + reach)).sum()) - int((s[r, :i] == s[r, i]).sum())
                          for r in range(6) for i in range(12) if torch.isfinite(s[r, i])])
        assert traffic._window(s, reach) == want
