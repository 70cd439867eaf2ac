"""Which drafts a set keeps: feasible, solvable, not solved by keeping lane and speed, with time to react.

:func:`select_scenarios` draws critical (or naturalistic) drafts until enough pass and counts
what it dropped and why; :func:`select_easy` draws mild drafts that "maintain" solves, for sets
with easy scenarios. Both check drafts in banks of up to 64 at a time.
"""

from __future__ import annotations

import torch

from sadrl.envs.metrics import Termination
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.naturalistic import generate_naturalistic
from sadrl.scenarios.search import search
from sadrl.scenarios.synthetic import MILD, SyntheticConfig, generate
from sadrl.scenarios.types import Scenario
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes, unavoidable_at_start

__all__ = ["MIN_REACTION", "feasible_drafts", "select_scenarios", "select_easy"]

#: Least time between the start and the collision of "maintain" when only a lane change solves [s].
MIN_REACTION = 6.5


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
        # Critical drafts fail the checks about half the time; traffic drafts rarely do.
        size = (n - len(accepted) + 2) if kind == "naturalistic" else 2 * (n - len(accepted)) + 4
        feasible, bank, free = feasible_drafts(draw, min(64, size), stats)
        if not free.any():
            continue
        codes, ends = maintain_outcomes(bank, with_steps=True)
        if kind == "naturalistic":  # everyday traffic: kept when feasible, easy or not (counted)
            stats["easy"] += int((free & (codes == int(Termination.GOAL_REACHED))).sum())
            accepted += [sc for sc, ok in zip(feasible, free.tolist()) if ok][: n - len(accepted)]
            report(len(accepted))
            continue
        found = search(bank)
        for i, sc in enumerate(feasible):
            if not free[i]:
                continue
            easy = codes[i].item() == int(Termination.GOAL_REACHED)
            stats["easy"] += int(easy)
            if easy and exclude_easy:
                continue
            if not found.solvable[i]:
                stats["unsolvable"] += 1
                continue
            crash = codes[i].item() == int(Termination.COLLISION)
            if not found.solvable_in_lane[i] and crash and ends[i].item() * sc.dt < min_reaction:
                stats["too_little_time"] += 1
                continue
            if len(accepted) < n:
                accepted.append(sc)
        report(len(accepted))
    feasible_total = stats["generated"] - stats["infeasible"]
    stats["maintain_goal_share_of_feasible"] = stats["easy"] / max(feasible_total, 1)
    return accepted, stats


def select_easy(kind: str, n: int, gen: torch.Generator, report=None) -> tuple[list[Scenario], dict]:
    """``n`` feasible scenarios of the mild variant of ``kind`` that "maintain" solves, and the drop counts."""
    report = report or (lambda k: None)
    accepted: list[Scenario] = []
    stats = {"generated": 0, "infeasible": 0, "not_easy": 0}
    while len(accepted) < n:
        feasible, bank, _ = feasible_drafts(lambda: generate(kind, gen, MILD), min(64, 2 * (n - len(accepted)) + 4),
                                            stats, check_start=False)  # "maintain" solves the ones kept: their start is free
        if not feasible:
            continue
        codes = maintain_outcomes(bank)
        easy = [sc for sc, c in zip(feasible, codes.tolist()) if c == int(Termination.GOAL_REACHED)]
        stats["not_easy"] += len(feasible) - len(easy)
        accepted += easy[: n - len(accepted)]
        report(len(accepted))
    return accepted, stats
