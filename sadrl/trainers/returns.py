"""Returns over decisions: generalised advantage estimation for options that run several steps.

A decision at step ``t`` whose option runs ``k`` simulator steps has the semi-MDP TD error

    delta_d = r_t + gamma r_{t+1} + ... + gamma^(k-1) r_{t+k-1} + gamma^k V(s_{t+k}) - V(s_t)

and GAE over decisions is ``A_d = delta_d + gamma^k lambda A_{d+1}``. Both equal the step-level
GAE recursion with ``lambda`` replaced by 1 on the steps after which the option goes on:
:func:`smdp_gae` runs that recursion, so a decision at every step is plain GAE.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor

__all__ = ["smdp_gae", "decision_advantages"]


def smdp_gae(reward: Tensor, value: Tensor, next_value: Tensor, done: Tensor, terminated: Tensor,
             next_decision: Tensor, gamma: float, lmbda: float) -> tuple[Tensor, Tensor]:
    """Advantages and value targets of every step, with options held between decisions.

    Args:
        reward, value, next_value: ``(..., T)`` float: the step's reward, ``V(s_t)`` and ``V(s_{t+1})``.
        done: ``(..., T)`` bool: the episode ends with this step (terminated or truncated).
        terminated: ``(..., T)`` bool: it ends in a terminal state (no bootstrap).
        next_decision: ``(..., T)`` bool: step ``t + 1`` is a decision (the last step's entry
            is not read: the trajectory is cut there and bootstraps from ``V(s_T)``).
        gamma: discount per simulator step.
        lmbda: GAE's lambda per decision.

    Returns:
        ``(advantage, value_target)``, each ``(..., T)``; at a decision step they are the
        semi-MDP advantage of its option and its lambda-return.
    """
    delta = reward + gamma * (~terminated).to(value.dtype) * next_value - value
    lam = torch.where(next_decision, torch.full_like(value, lmbda), torch.ones_like(value))
    carry = gamma * lam * (~done).to(value.dtype)
    advantage = torch.empty_like(delta)
    running = torch.zeros_like(delta[..., 0])
    for t in range(delta.shape[-1] - 1, -1, -1):
        running = delta[..., t] + carry[..., t] * running
        advantage[..., t] = running
    return advantage, advantage + value


def _decisions(batch: TensorDictBase, like: Tensor) -> tuple[Tensor, Tensor]:
    """``(decision, next_decision)`` of a ``[..., T]`` batch: whether step ``t`` (and ``t + 1``) is a
    decision; every step is one without a ``"decision"`` key, and the step after the last counts as one."""
    decision = batch.get("decision", None)
    if decision is None:
        decision = torch.ones_like(like, dtype=torch.bool)
    return decision, torch.cat((decision[..., 1:], torch.ones_like(decision[..., :1])), dim=-1)


@torch.no_grad()
def decision_advantages(batch: TensorDictBase, critic, gamma: float, lmbda: float) -> TensorDictBase:
    """Write ``"advantage"``, ``"value_target"`` and ``"state_value"`` into a collected ``[B, T]`` batch.

    Reads ``"decision"`` (every step is one where it is absent), the rewards and done flags
    under ``"next"``, and the critic's values of ``s_t`` and ``s_{t+1}``.
    """
    critic(batch)
    value = batch.get("state_value")[..., 0]
    next_value = critic(batch.get("next").copy()).get("state_value")[..., 0]
    nxt = batch.get("next")
    _, next_decision = _decisions(batch, value)
    advantage, target = smdp_gae(nxt.get("reward")[..., 0], value, next_value, nxt.get("done")[..., 0],
                                 nxt.get("terminated")[..., 0], next_decision, gamma, lmbda)
    batch.set("advantage", advantage[..., None])
    batch.set("value_target", target[..., None])
    return batch


@torch.no_grad()
def decision_transitions(batch: TensorDictBase, gamma: float) -> TensorDictBase:
    """The transitions of a collected ``[B, T]`` batch from one decision to the next, for replay.

    Each decision step becomes one transition: its root entries (observation, option), under
    ``("next", "reward")`` the discounted reward of the steps its option ran, under
    ``"steps_to_next_obs"`` their number ``k`` (TorchRL's TD(0) estimators discount by
    ``gamma ** k``), and under ``"next"`` the state where the option ended: the next decision's,
    the episode's last, or the batch's last (cut there, bootstrapped as if decided). Without a
    ``"decision"`` key every step is one (``k = 1``).

    Returns:
        A flat tensordict of the decisions.
    """
    nxt = batch.get("next")
    reward = nxt.get("reward")[..., 0]
    decision, next_decision = _decisions(batch, reward)
    T = reward.shape[-1]
    stop = next_decision | nxt.get("done")[..., 0]
    ret, steps, end = torch.empty_like(reward), torch.empty_like(reward, dtype=torch.long), torch.empty_like(
        reward, dtype=torch.long)
    acc_r, acc_k = torch.zeros_like(reward[..., 0]), torch.zeros_like(steps[..., 0])
    acc_e = torch.full_like(acc_k, T - 1)
    for t in range(T - 1, -1, -1):  # the option's rewards from each step to where it stops
        s = stop[..., t]
        acc_r = reward[..., t] + gamma * torch.where(s, 0.0, acc_r)
        acc_k = 1 + torch.where(s, 0, acc_k)
        acc_e = torch.where(s, t, acc_e)
        ret[..., t], steps[..., t], end[..., t] = acc_r, acc_k, acc_e
    rows, cols = decision.nonzero(as_tuple=True)
    out = batch[rows, cols].exclude("next")
    out.set("next", nxt[rows, end[rows, cols]].clone())
    out.set(("next", "reward"), ret[rows, cols][..., None])
    out.set("steps_to_next_obs", steps[rows, cols][..., None])
    return out
