"""What happened in an episode, read from a rollout: the lane changes it started and aborted.

Pure functions of the rollout's tensors, and the rollout itself, for diagnosis (``scripts/failure_modes.py``,
``scripts/top_speeds.py``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torchrl.envs.utils import ExplorationType, set_exploration_type

from sadrl.envs.bank import ScenarioBank
from sadrl.evaluate import observing
from sadrl.modules.hierarchy import hierarchical_policy, make_env

__all__ = ["first_ending", "first_episode", "greedy_rollout", "lane_change_events"]


@torch.no_grad()
def greedy_rollout(policy: TensorDictModuleBase, bank: ScenarioBank) -> TensorDictBase:
    """``(S, T)``: the deterministic rollout of a high-level ``policy`` on every scenario of ``bank``, one
    row each, for the bank's longest horizon (rows go on into a next episode after theirs ends;
    :func:`first_episode` picks each row's own). A checkpoint's policy runs with its own options and shield."""
    S = bank.batch_size[0]
    env, pilot = make_env(bank, batch_size=S, config=observing(None, [policy]),
                          options=getattr(policy, "option_config", None),
                          shield=getattr(policy, "shield_config", None))
    env.base_env.fix_scenarios(torch.arange(S))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(int(bank.horizon.max()) + 1, hierarchical_policy(policy, pilot), break_when_any_done=False)


def first_episode(done: Tensor) -> Tensor:
    """``(B, T)`` bool: the steps of each row's first episode, up to and including the step it ends at.

    Args:
        done: ``(B, T)`` bool, ``("next", "done")`` of a rollout that does not stop when a row ends.
    """
    d = done.long()
    return d.cumsum(1) - d == 0


def first_ending(done: Tensor, termination: Tensor) -> Tensor:
    """``(B,)`` long: how each row's first episode ended (its termination code at its first done
    step; ``RUNNING``, 0, where none ended: the code is 0 at every step that is not done).

    Args:
        done, termination: ``(B, T)`` ``("next", "done")`` and ``("next", "termination")`` of a rollout.
    """
    return termination.gather(1, done.float().argmax(1, keepdim=True))[:, 0]


def lane_change_events(direction: Tensor, start_direction: Tensor, steps: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Lane changes in each row's episode, from the pilot's maneuver direction after each step.

    A change starts where the direction goes from 0 to +-1; it is aborted where it flips sign
    (the pilot turns back to the lane it left).

    Args:
        direction: ``(B, T)`` ``("next", "pilot", "direction")`` of each step (+1 left, -1 right, 0 none).
        start_direction: ``(B,)`` the direction before the first step (at the reset).
        steps: ``(B, T)`` bool, the steps that count (e.g. :func:`first_episode`).

    Returns:
        ``(started, aborted, changing_at_end)``: ``(B,)`` long counts of changes started and
        of aborts, and ``(B,)`` bool, a change (or its return) was still running at the last
        counted step.
    """
    d = direction.sign().long()
    before = torch.cat((start_direction.sign().long()[:, None], d[:, :-1]), dim=1)
    started = ((before == 0) & (d != 0) & steps).sum(1)
    aborted = ((before != 0) & (d == -before) & steps).sum(1)
    last = (steps.long().cumsum(1) == steps.long().sum(1, keepdim=True)) & steps  # the last counted step
    changing = ((d != 0) & last).any(1)
    return started, aborted, changing
