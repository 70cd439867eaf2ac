"""Which drafts a set keeps: feasible, solvable, not solved by keeping lane and speed, with time to react.

:func:`select_scenarios` draws critical (or naturalistic) drafts until enough pass and counts
what it dropped and why; :func:`select_easy` draws mild drafts that "maintain" solves, for sets
with easy scenarios. Both check drafts in banks of up to :data:`DRAFT_BATCH` at a time;
:func:`critical_verdicts` is the check of critical drafts that the scenario stream shares.
"""

from __future__ import annotations

import hashlib
import math

import torch

from sadrl.envs.config import HighwayConfig
from sadrl.envs.metrics import Termination
from sadrl.modules.options import OptionConfig
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.naturalistic import TrafficConfig, generate_naturalistic
from sadrl.scenarios.search import PLANS, Plan, search
from sadrl.scenarios.synthetic import MILD, SyntheticConfig, generate
from sadrl.scenarios.types import Scenario
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes, unavoidable_at_start

__all__ = ["MIN_REACTION", "DRAFT_BATCH", "SELECTION_VERSION", "selection_fingerprint", "feasible_drafts",
           "critical_verdicts", "select_scenarios", "select_easy"]

#: Least time between the start and the collision of "maintain" when only a lane change solves [s].
MIN_REACTION = 6.5
#: Most drafts checked in one bank: a simulator step costs about as much for a few rows as for
#: hundreds, so larger banks check each draft for less.
DRAFT_BATCH = 256
#: Raised whenever code that decides which drafts pass changes (a generator, the env, the pilot,
#: the shield, the search), so that sets built before are told apart (:func:`selection_fingerprint`).
SELECTION_VERSION = 2


def selection_fingerprint() -> str:
    """A digest of what decides the drafts a synthetic set keeps: :data:`SELECTION_VERSION`, the
    default settings of the generators, the env, the options and the shield, the search's plans
    and :data:`MIN_REACTION`. A set's manifest records it; a set with another was built by
    another selection (the default set is then built again)."""
    inputs = (SELECTION_VERSION, SyntheticConfig(), MILD, TrafficConfig(), HighwayConfig(), OptionConfig(),
              ShieldConfig(), PLANS, MIN_REACTION)
    return hashlib.sha256(repr(inputs).encode()).hexdigest()[:16]


def feasible_drafts(draw, count: int, stats: dict, check_start: bool = True):
    """``count`` drafts from ``draw()``, checked; counts ``generated`` and ``infeasible``.

    Returns ``(scenarios, bank, free)``: the physically feasible drafts, one bank of them (every
    later check runs on it, so the recordings are tracked along the lanes once), and ``(S,)``
    bool, False where the ego starts inside an unavoidable collision (with ``check_start``;
    counted as ``unavoidable_start`` and ``infeasible`` too). The bank is None when no draft is feasible.
    """
    batch = [draw() for _ in range(count)]
    stats["generated"] += len(batch)
    feasible = [sc for sc in batch if not feasibility_problems(sc)]
    if not feasible:
        stats["infeasible"] += len(batch)
        return [], None, torch.zeros(0, dtype=torch.bool)
    bank = make_bank(feasible).validate()
    free = ~unavoidable_at_start(bank) if check_start else torch.ones(len(feasible), dtype=torch.bool)
    if check_start:
        stats["unavoidable_start"] += int((~free).sum())
    stats["infeasible"] += len(batch) - int(free.sum())
    return feasible, bank, free


#: The search's plan that keeps the lane and the speed: "maintain" under the shield.
_MAINTAIN = torch.tensor([p == Plan(0, 0.0, "maintain") for p in PLANS])


def critical_verdicts(bank, dt: torch.Tensor, tried: torch.Tensor | None = None, exclude_easy: bool = True,
                      min_reaction: float = MIN_REACTION) -> tuple[list[str | None], torch.Tensor]:
    """Why each critical draft of ``bank`` fails the selection, or None where it passes.

    A draft fails as ``easy`` when "maintain" reaches its goal, without the shield or under it
    (with ``exclude_easy``: the "maintain" baseline, which runs under the shield, solves none of
    the scenarios kept), as
    ``too_little_time`` when no plan that keeps the lane solves it and "maintain" collides sooner
    than ``min_reaction`` seconds after the start (a lane change would have too little time to
    count, so lane changes are not searched there), and as ``unsolvable`` when no plan of
    :func:`~sadrl.scenarios.search.search` solves it. "Maintain" under the shield is the search's
    plan that keeps the lane and the speed, run to its end (the same steps as the baseline's:
    ``test_maintain_under_the_shield_is_the_searchs_maintain_plan``).

    Args:
        bank: the drafts.
        dt: ``(S,)`` float64, each draft's time step [s].
        tried: ``(S,)`` bool, the drafts to check (the others get ``"untried"``); None: all.

    Returns:
        The verdicts, and ``(S,)`` bool: the tried drafts where "maintain" reaches the goal (with
        ``exclude_easy``: without the shield or under it; else without it).
    """
    S = len(dt)
    tried = torch.ones(S, dtype=torch.bool) if tried is None else tried
    codes, ends = maintain_outcomes(bank, with_steps=True)
    easy = tried & (codes == int(Termination.GOAL_REACHED))
    early = (codes == int(Termination.COLLISION)) & (ends.double() * dt < min_reaction)
    searched = tried & ~(easy & exclude_easy)
    in_lane = torch.tensor([p.lane == 0 for p in PLANS])
    found = search(bank, allowed=searched[:, None] & (in_lane | ~early[:, None]),
                   finish=_MAINTAIN if exclude_easy else None)
    if exclude_easy:
        easy = easy | found.success[:, _MAINTAIN].any(1)
    verdicts: list[str | None] = []
    for i in range(S):
        if not tried[i]:
            verdicts.append("untried")
        elif easy[i] and exclude_easy:
            verdicts.append("easy")
        elif early[i] and not found.solvable_in_lane[i]:
            verdicts.append("too_little_time")
        elif not found.solvable[i]:
            verdicts.append("unsolvable")
        else:
            verdicts.append(None)
    return verdicts, easy


def select_scenarios(kind: str, n: int, gen: torch.Generator, config: SyntheticConfig, exclude_easy: bool,
                     report=None, min_reaction: float = MIN_REACTION) -> tuple[list[Scenario], dict]:
    """Generate until ``n`` scenarios pass; count what was dropped and why.

    A scenario passes when it is feasible, not easy (if ``exclude_easy``), solvable by some plan
    of :func:`~sadrl.scenarios.search.search`, and, if only a lane change solves it, leaves at
    least ``min_reaction`` seconds before the collision that keeping lane and speed causes.
    ``report(k)`` hears how many have passed so far.
    """
    report = report or (lambda k: None)
    accepted: list[Scenario] = []
    stats = {"generated": 0, "infeasible": 0, "unavoidable_start": 0, "easy": 0, "unsolvable": 0, "too_little_time": 0}
    while len(accepted) < n:
        draw = (lambda: generate_naturalistic(gen)) if kind == "naturalistic" else (lambda: generate(kind, gen, config))
        feasible, bank, free = feasible_drafts(draw, _drafts_wanted(kind, n - len(accepted), len(accepted), stats),
                                               stats)
        if not free.any():
            continue
        if kind == "naturalistic":  # everyday traffic: kept when feasible, easy or not (counted)
            codes = maintain_outcomes(bank)
            stats["easy"] += int((free & (codes == int(Termination.GOAL_REACHED))).sum())
            accepted += [sc for sc, ok in zip(feasible, free.tolist()) if ok][: n - len(accepted)]
            report(len(accepted))
            continue
        dt = torch.tensor([sc.dt for sc in feasible], dtype=torch.float64)
        verdicts, easy = critical_verdicts(bank, dt, free, exclude_easy, min_reaction)
        stats["easy"] += int((free & easy).sum())
        for sc, verdict in zip(feasible, verdicts):
            if verdict in ("unsolvable", "too_little_time"):
                stats[verdict] += 1
            elif verdict is None and len(accepted) < n:
                accepted.append(sc)
        report(len(accepted))
    feasible_total = stats["generated"] - stats["infeasible"]
    stats["maintain_goal_share_of_feasible"] = stats["easy"] / max(feasible_total, 1)
    return accepted, stats


def _drafts_wanted(kind: str, missing: int, passed: int, stats: dict) -> int:
    """How many drafts to check next for ``missing`` more scenarios: by the share that passed so
    far (at first: half the critical drafts pass, nearly all traffic drafts), a few more for luck."""
    share = passed / stats["generated"] if stats["generated"] else (1.0 if kind == "naturalistic" else 0.5)
    return min(DRAFT_BATCH, math.ceil(missing / max(share, 0.05) * 1.1) + 2)


def select_easy(kind: str, n: int, gen: torch.Generator, report=None) -> tuple[list[Scenario], dict]:
    """``n`` feasible scenarios of the mild variant of ``kind`` that "maintain" solves, and the drop counts."""
    report = report or (lambda k: None)
    accepted: list[Scenario] = []
    stats = {"generated": 0, "infeasible": 0, "not_easy": 0}
    while len(accepted) < n:
        feasible, bank, _ = feasible_drafts(lambda: generate(kind, gen, MILD), min(DRAFT_BATCH, 2 * (n - len(accepted)) + 4),
                                            stats, check_start=False)  # "maintain" solves the ones kept: their start is free
        if not feasible:
            continue
        codes = maintain_outcomes(bank)
        easy = [sc for sc, c in zip(feasible, codes.tolist()) if c == int(Termination.GOAL_REACHED)]
        stats["not_easy"] += len(feasible) - len(easy)
        accepted += easy[: n - len(accepted)]
        report(len(accepted))
    return accepted, stats
