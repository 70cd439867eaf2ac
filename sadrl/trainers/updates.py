"""Pieces of the trainers' updates: the decision steps of a batch, shuffled minibatches, a clipped gradient step."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor

__all__ = ["decision_steps", "normalize_advantage", "shuffled_minibatches", "gradient_step"]


def decision_steps(batch: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
    """``(steps, decisions)``: a collected ``[B, T]`` batch flat, and its steps where an option was
    chosen (every step without a ``"decision"`` key; none where every option ran on)."""
    steps = batch.reshape(-1)
    decision = steps.get("decision", None)
    return steps, (steps if decision is None else steps[decision])


def normalize_advantage(decisions: TensorDictBase, key: str = "advantage") -> TensorDictBase:
    """Shift and scale the ``key`` entry of ``decisions`` (a batch's decision steps) to mean 0 and
    standard deviation 1, in place (PPO's per-batch normalisation): the policy gradient then keeps its
    size whatever the scale of the returns, against a fixed entropy bonus. Fewer than two decisions
    stay as they are."""
    a = decisions.get(key)
    if a.numel() >= 2:
        decisions.set(key, (a - a.mean()) / a.std().clamp_min(1e-8))
    return decisions


def shuffled_minibatches(decisions: int, steps: int, size: int, device) -> list[tuple[Tensor, Tensor]]:
    """Indices of a shuffled pass: ``size`` decisions at a time, each with as many chunks of the
    ``steps`` (for a critic that learns at every step)."""
    chunks = torch.randperm(decisions, device=device).split(size)
    step_chunks = torch.randperm(steps, device=device).chunk(len(chunks))
    return list(zip(chunks, step_chunks))


def gradient_step(loss_module: torch.nn.Module, optim: torch.optim.Optimizer, loss: Tensor,
                  max_grad_norm: float) -> Tensor:
    """One step of ``optim`` on ``loss`` with the gradient of ``loss_module``'s parameters clipped; the norm."""
    optim.zero_grad()
    loss.backward()
    grad_norm = torch.nn.utils.clip_grad_norm_(loss_module.parameters(), max_grad_norm)
    optim.step()
    return grad_norm
