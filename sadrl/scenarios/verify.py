"""Checks of scenarios: physically possible traffic, no overlaps among other vehicles, the maintain baseline.

Pure functions of :class:`~sadrl.scenarios.types.Scenario` / :class:`~sadrl.envs.bank.ScenarioBank`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.geometry import boxes_overlap
from sadrl.envs.metrics import Termination
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.hierarchy import make_env
from sadrl.modules.shield import ShieldConfig, option_mask
from sadrl.scenarios.types import Scenario, Track

__all__ = ["unavoidable_at_start", "Bounds", "tracks_overlap", "overlap_matrix", "feasibility_problems", "maintain_outcomes"]


@dataclass(frozen=True)
class Bounds:
    """Physical limits of other vehicles.

    Attributes:
        speed: largest speed [m/s].
        accel: largest absolute longitudinal acceleration [m/s^2].
        yaw_rate: largest absolute yaw rate [rad/s].
    """

    speed: float = 70.0
    accel: float = 12.0
    yaw_rate: float = 1.0


def _grid(tracks: list[Track]):
    """Tracks on one time grid: ``(N, T)`` box arguments and presence, ``T`` spanning them all."""
    t0 = min(tr.start for tr in tracks)
    T = max(tr.start + len(tr.x) for tr in tracks) - t0
    dtype = tracks[0].x.dtype
    xy = torch.zeros(4, len(tracks), T, dtype=dtype)
    present = torch.zeros(len(tracks), T, dtype=torch.bool)
    for n, tr in enumerate(tracks):
        k = slice(tr.start - t0, tr.start - t0 + len(tr.x))
        xy[0, n, k], xy[1, n, k], xy[2, n, k] = tr.x, tr.y, tr.yaw
        present[n, k] = True
    size = torch.tensor([[0.5 * tr.length, 0.5 * tr.width] for tr in tracks], dtype=dtype)
    box = (xy[0], xy[1], torch.cos(xy[2]), torch.sin(xy[2]), size[:, :1], size[:, 1:])
    return box, present


def overlap_matrix(tracks: list[Track], others: list[Track] | None = None) -> torch.Tensor:
    """``(N, M)`` bool: whether track ``i`` and ``others[j]`` (default: ``tracks``) overlap at some common step.

    One vectorized separating-axis test over all pairs and steps; a track never counts as
    overlapping itself when ``others`` is omitted.
    """
    both = tracks + (others if others is not None else [])
    if not tracks or (others is not None and not others):
        return torch.zeros(len(tracks), len(tracks if others is None else others), dtype=torch.bool)
    box, present = _grid(both)
    n = len(tracks)
    a = [f[:n, None] for f in box]
    b = [f[n:][None] if others is not None else f[None] for f in box]
    pb = present[n:] if others is not None else present
    hit = (boxes_overlap(*a, *b) & present[:n, None] & pb[None]).any(-1)
    if others is None:
        hit.fill_diagonal_(False)
    return hit


def tracks_overlap(a: Track, b: Track) -> bool:
    """Whether two vehicles' boxes overlap at any step at which both are present."""
    return bool(overlap_matrix([a], [b])[0, 0])


def feasibility_problems(sc: Scenario, bounds: Bounds = Bounds(), ego_length: float = 4.508,
                         ego_width: float = 1.61) -> list[str]:
    """What makes a scenario physically impossible; empty when it is feasible.

    Checks every other vehicle's speed, acceleration and yaw rate against ``bounds``, that no two
    other vehicles overlap at any step, and that the ego's start overlaps no vehicle.
    """
    problems = []
    for n, tr in enumerate(sc.tracks):
        v = tr.v
        if (v < -1e-6).any() or (v > bounds.speed).any():
            problems.append(f"vehicle {n}: speed outside [0, {bounds.speed}] m/s")
        if len(v) > 1:
            if (v.diff().abs() / sc.dt > bounds.accel + 1e-6).any():
                problems.append(f"vehicle {n}: |acceleration| above {bounds.accel} m/s^2")
            yaw_rate = torch.remainder(tr.yaw.diff() + math.pi, 2 * math.pi) - math.pi
            if (yaw_rate.abs() / sc.dt > bounds.yaw_rate + 1e-6).any():
                problems.append(f"vehicle {n}: |yaw rate| above {bounds.yaw_rate} rad/s")
    for i, j in torch.triu(overlap_matrix(sc.tracks), diagonal=1).nonzero().tolist():
        problems.append(f"vehicles {i} and {j} overlap")
    x, y, yaw, _ = sc.ego
    ego = Track(x=torch.tensor([x], dtype=torch.float64), y=torch.tensor([y], dtype=torch.float64),
                yaw=torch.tensor([yaw], dtype=torch.float64), v=torch.zeros(1, dtype=torch.float64),
                length=ego_length, width=ego_width)
    for n in overlap_matrix([ego], sc.tracks)[0].nonzero().flatten().tolist():
        problems.append(f"the ego's start overlaps vehicle {n}")
    return problems


def maintain_outcomes(bank: ScenarioBank, batch: int = 256, with_steps: bool = False, shielded: bool = False):
    """Termination code of the "maintain" behaviour (keep lane, keep speed) in every scenario.

    The pilot executes ``keep_lane/maintain`` without the shield (``shielded``: under the default
    shield, which replaces it with a safer option where it masks it, as the "maintain" baseline of
    the evaluations runs), so the ego follows curved lanes too. Returns ``(S,)`` long
    :class:`~sadrl.envs.metrics.Termination` codes, and with ``with_steps`` also the ``(S,)``
    steps at which the episodes ended.
    """
    shield = ShieldConfig() if shielded else ShieldConfig(enabled=False)
    result = evaluate(maintain_policy(), bank, batch_size=batch, shield=shield)
    codes, ends = result.codes, result.steps
    if (codes == int(Termination.RUNNING)).any():
        raise RuntimeError("maintain_outcomes: an episode did not end within its horizon")
    return (codes, ends) if with_steps else codes


@torch.no_grad()
def unavoidable_at_start(bank: ScenarioBank, within: float = 1.0, batch: int = 1024) -> torch.Tensor:
    """Scenarios whose ego starts inside an unavoidable collision.

    Every one of the twelve options (hard braking, any lane change) meets another vehicle
    within ``within`` seconds in the shield's prediction (the others at constant speed).

    Returns:
        ``(S,)`` bool.
    """
    S = bank.batch_size[0]
    out = torch.zeros(S, dtype=torch.bool)
    for start in range(0, S, batch):
        idx = torch.arange(start, min(S, start + batch))
        part = bank if len(idx) == S else bank[idx]  # the bank itself: its env set-up may be cached
        env, pilot = make_env(part, batch_size=len(idx), shield=ShieldConfig(enabled=False))
        env.base_env.fix_scenarios(torch.arange(len(idx)))
        td = env.reset()
        state = {k: td["pilot", k] for k in td["pilot"].keys()}
        view = option_mask(td["observation", "ego"], td["observation", "neighbors"], state, pilot.num_lanes,
                           env.base_env.config.sensor_range, ShieldConfig(), pilot.options, pilot.vehicle.width)
        out[idx] = (view["collision_time"] <= within).all(-1).cpu()
    return out
