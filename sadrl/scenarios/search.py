"""Solvability: a batched search over option sequences, executed by the pilot under the shield.

A plan is a lateral part (keep the lane, change left, change right), the time the lane change
is requested, and a longitudinal part held throughout. Each step the plan's option goes
through the shield (which replaces an unsafe one by the safest allowed option) and the pilot
(which turns it into the control), exactly as a learned policy's would; every scenario-plan
pair runs in one batch. Curved roads work like straight ones.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch
from torch import Tensor
from torchrl.envs.utils import step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.metrics import Termination
from sadrl.modules.hierarchy import make_env
from sadrl.modules.options import CHANGE_LEFT, CHANGE_RIGHT, KEEP_LANE, LONGITUDINAL, OptionConfig, option_index
from sadrl.modules.shield import ShieldConfig

__all__ = ["Plan", "PLANS", "SearchResult", "search"]


@dataclass(frozen=True)
class Plan:
    """Request a change of ``lane`` lanes (-1 left, +1 right, 0 none) from ``start`` seconds on,
    holding the longitudinal part ``longitudinal`` (a name of :data:`~sadrl.modules.options.LONGITUDINAL`)."""

    lane: int
    start: float
    longitudinal: str

    def option(self, changing: bool) -> int:
        lat = KEEP_LANE if not changing else (CHANGE_LEFT if self.lane < 0 else CHANGE_RIGHT)
        return option_index(lat, self.longitudinal)


STARTS = (0.0, 1.5, 3.0)  # [s]
#: The plans tried: keep the lane with each longitudinal part; change left or right at each start with each.
PLANS = tuple([Plan(0, 0.0, lon) for lon in LONGITUDINAL]
              + [Plan(side, t, lon) for side, t, lon in itertools.product((-1, 1), STARTS, LONGITUDINAL)])


@dataclass
class SearchResult:
    """Per scenario ``(S,)``: solvable by some plan, by a plan that keeps the lane, and the plan found.

    Attributes:
        solvable: bool, some plan reaches the goal.
        solvable_in_lane: bool, a plan without a lane change reaches the goal.
        plan: long, index into :data:`PLANS` of a successful plan, the first among those run to
            the end (-1 for none).
        success: ``(S, P)`` bool, the scenario-plan pairs that reached the goal; False for a pair
            not tried, and possibly for one stopped once its scenario was settled (the plans of
            ``finish`` are never stopped early, so theirs are exact).
    """

    solvable: Tensor
    solvable_in_lane: Tensor
    plan: Tensor
    success: Tensor


def search(bank: ScenarioBank, plans: tuple[Plan, ...] = PLANS, chunk: int = 4096,
           options: OptionConfig | None = None, shield: ShieldConfig | None = None,
           allowed: Tensor | None = None, finish: Tensor | None = None) -> SearchResult:
    """Try the plans in every scenario; scenario-plan pairs run together in batches of ``chunk``.

    First every plan that keeps the lane and the immediate lane changes that do not brake;
    the other plans only for the scenarios those did not solve. ``allowed`` ``(S, len(plans))``
    bool, if given, names the pairs worth trying (the others count as failing and never run):
    e.g. only the plans that keep the lane where a lane change could not count. ``finish``
    ``(len(plans),)`` bool names plans whose pairs run in the first round, wherever allowed, and
    to their end even where the scenario is settled (e.g. "maintain" under the shield, whose
    outcome the selection wants).
    """
    S, P = bank.batch_size[0], len(plans)
    allowed = torch.ones(S, P, dtype=torch.bool) if allowed is None else allowed.to(torch.bool).cpu()
    success = torch.zeros(S, P, dtype=torch.bool)
    braking = ("brake", "hard_brake")
    finish = torch.zeros(P, dtype=torch.bool) if finish is None else finish.to(torch.bool).cpu()
    first = torch.tensor([p.lane == 0 or (p.start == 0.0 and p.longitudinal not in braking) for p in plans]) | finish
    _run(bank, plans, (allowed & first).nonzero(), success, chunk, options, shield, finish)
    rest = allowed & ~first & ~success.any(1, keepdim=True)
    if rest.any():
        _run(bank, plans, rest.nonzero(), success, chunk, options, shield, finish)
    in_lane = torch.tensor([p.lane == 0 for p in plans])
    found = torch.where(success.any(1), success.float().argmax(1), torch.full((S,), -1))
    return SearchResult(solvable=success.any(1), solvable_in_lane=(success & in_lane).any(1), plan=found,
                        success=success)


@torch.no_grad()
def _run(bank: ScenarioBank, plans: tuple[Plan, ...], pairs: Tensor, success: Tensor, chunk: int,
         options: OptionConfig | None, shield: ShieldConfig | None, finish: Tensor) -> None:
    """Step scenario-plan ``pairs`` ``(K, 2)`` to their ends; mark the pairs that reach the goal."""
    for start in range(0, len(pairs), chunk):
        part = pairs[start : start + chunk]
        scen, plan_idx = part[:, 0], part[:, 1]
        env, pilot = make_env(bank, batch_size=len(part), options=options, shield=shield)
        env.base_env.fix_scenarios(scen)
        td = env.reset()
        chosen = [plans[i] for i in plan_idx.tolist()]
        keep = torch.tensor([p.option(False) for p in chosen])
        change = torch.tensor([p.option(p.lane != 0) for p in chosen])
        t_change = torch.tensor([p.start for p in chosen])
        started = torch.tensor([p.lane == 0 for p in chosen])  # plans without a change have nothing to start
        done = torch.zeros(len(part), dtype=torch.bool)
        dt = pilot.dt
        in_lane = torch.tensor([p.lane == 0 for p in plans])
        for k in range(int(bank.horizon[scen].max()) + 1):
            # Request the change from its start time until the pilot has begun it.
            td["option"] = torch.where(~started & (k * dt >= t_change - 1e-6), change, keep)
            td = env.step(pilot(td))
            nxt = td["next"]
            started |= nxt["pilot", "direction"] != 0
            ended = nxt["done"][:, 0] & ~done
            reached = ended & (nxt["termination"] == int(Termination.GOAL_REACHED))
            success[scen[reached], plan_idx[reached]] = True
            done |= nxt["done"][:, 0]
            # Settled pairs need not finish: a lane change once any plan of the scenario succeeded,
            # an in-lane plan once an in-lane plan did (what the selection asks of a scenario);
            # the plans of ``finish`` always do.
            settled = (success[scen] & (in_lane | ~in_lane[plan_idx, None])).any(1) & ~finish[plan_idx]
            if (done | settled).all():
                break
            td = step_mdp(td, keep_other=True)
