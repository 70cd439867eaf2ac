"""Checks of scenarios: physically possible traffic, no overlaps among other vehicles, the maintain baseline.

Pure functions of :class:`~sadrl.envs.builders.Scenario` / :class:`~sadrl.envs.bank.ScenarioBank`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.builders import Scenario, Track
from sadrl.envs.geometry import boxes_overlap
from sadrl.envs.metrics import Termination
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.hierarchy import make_env
from sadrl.modules.shield import ShieldConfig, option_mask

__all__ = ["unavoidable_at_start", "Bounds", "tracks_overlap", "feasibility_problems", "maintain_outcomes"]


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


def _box(tr: Track, k: slice):
    return (tr.x[k], tr.y[k], torch.cos(tr.yaw[k]), torch.sin(tr.yaw[k]),
            torch.tensor(0.5 * tr.length, dtype=tr.x.dtype), torch.tensor(0.5 * tr.width, dtype=tr.x.dtype))


def tracks_overlap(a: Track, b: Track) -> bool:
    """Whether two vehicles' boxes overlap at any step at which both are present."""
    lo, hi = max(a.start, b.start), min(a.start + len(a.x), b.start + len(b.x))
    if hi <= lo:
        return False
    ka, kb = slice(lo - a.start, hi - a.start), slice(lo - b.start, hi - b.start)
    return bool(boxes_overlap(*_box(a, ka), *_box(b, kb)).any())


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
    for i in range(len(sc.tracks)):
        for j in range(i + 1, len(sc.tracks)):
            if tracks_overlap(sc.tracks[i], sc.tracks[j]):
                problems.append(f"vehicles {i} and {j} overlap")
    x, y, yaw, _ = sc.ego
    ego = Track(x=torch.tensor([x], dtype=torch.float64), y=torch.tensor([y], dtype=torch.float64),
                yaw=torch.tensor([yaw], dtype=torch.float64), v=torch.zeros(1, dtype=torch.float64),
                length=ego_length, width=ego_width)
    for n, tr in enumerate(sc.tracks):
        if tracks_overlap(ego, tr):
            problems.append(f"the ego's start overlaps vehicle {n}")
    return problems


def maintain_outcomes(bank: ScenarioBank, batch: int = 256, with_steps: bool = False):
    """Termination code of the "maintain" behaviour (keep lane, keep speed) in every scenario.

    The pilot executes ``keep_lane/maintain`` without the shield, so the ego follows curved
    lanes too. Returns ``(S,)`` long :class:`~sadrl.envs.metrics.Termination` codes, and with
    ``with_steps`` also the ``(S,)`` steps at which the episodes ended.
    """
    result = evaluate(maintain_policy(), bank, batch_size=batch, shield=ShieldConfig(enabled=False))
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
        env, pilot = make_env(bank[idx], batch_size=len(idx), shield=ShieldConfig(enabled=False))
        env.base_env.fix_scenarios(torch.arange(len(idx)))
        td = env.reset()
        state = {k: td["pilot", k] for k in td["pilot"].keys()}
        view = option_mask(td["observation", "ego"], td["observation", "neighbors"], state, pilot.num_lanes,
                           env.base_env.config.sensor_range, ShieldConfig(), pilot.options, pilot.vehicle.width)
        out[idx] = (view["collision_time"] <= within).all(-1).cpu()
    return out
