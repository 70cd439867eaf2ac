"""The on-policy trainers (A2C, PPO) on the hierarchical stack; entry points in ``a2c.py``, ``ppo.py``.

:func:`train` reads top to bottom: scenarios, env, networks, GAE and loss, optimiser, logger,
collector, then the loop with the update, logging, evaluation on the test split and checkpoints.
A2C makes one gradient step per batch; PPO ``loss.epochs`` passes over shuffled minibatches.
Both learn from the decision steps of a batch only, with advantages over decisions
(:func:`sadrl.trainers.returns.decision_advantages`).
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.objectives import A2CLoss, ClipPPOLoss

from sadrl.modules.hierarchy import hierarchical_policy
from sadrl.modules.networks import make_continuous_actor, make_option_actor, make_value_network
from sadrl.trainers._common import policy_statistics, setup
from sadrl.trainers.returns import decision_advantages


def train(cfg: DictConfig, algo: str = "a2c") -> dict:
    """Run ``algo`` ("a2c" or "ppo") as configured by ``cfg``; returns the last logged values."""
    run = setup(cfg, algo)
    resume, frames, env, pilot = run.resume, run.frames, run.env, run.pilot

    # Networks from the env's specs, the loss and the optimiser.
    hidden = tuple(cfg.network.hidden)
    make_actor = make_option_actor if run.hierarchical else make_continuous_actor
    actor, critic = make_actor(env, hidden).to(env.device), make_value_network(env, hidden).to(env.device)
    if algo == "ppo":
        loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.loss.clip_epsilon, entropy_coeff=cfg.loss.entropy_coeff,
                           critic_coeff=cfg.loss.critic_coeff)
    else:
        loss = A2CLoss(actor, critic, entropy_coeff=cfg.loss.entropy_coeff, critic_coeff=cfg.loss.critic_coeff)
    loss.set_keys(action="option" if run.hierarchical else "action")
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr)
    if resume:
        actor.load_state_dict(resume["actor"])
        critic.load_state_dict(resume["critic"])
        optim.load_state_dict(resume["optim"])
        torch.set_rng_state(resume["rng"])

    # Logger, collector, checkpoints and monitor.
    policy = hierarchical_policy(actor, pilot) if run.hierarchical else actor
    loop = run.loop(cfg, algo, policy, actor, lambda: {
        "actor": actor.state_dict(), "critic": critic.state_dict(), "optim": optim.state_dict()})
    for batch in loop.batches():
        # The update: advantages over decisions, then clipped gradient steps on the loss at the
        # decision steps (A2C: one on all of them; PPO: epochs over shuffled minibatches).
        # With loss.critic_steps=all the critic also learns at the steps between decisions (the
        # value of going on with the running option), where a batch's unfinished options bootstrap.
        decision_advantages(batch, critic, float(cfg.loss.gamma), float(cfg.loss.gae_lambda))
        steps = batch.reshape(-1)
        decision = steps.get("decision", None)
        if decision is not None and not bool(decision.any()):  # every option ran on: nothing to learn from
            frames += batch.numel()
            loop.after_update(batch, frames, {"train/decisions": 0})
            continue
        flat = steps if decision is None else steps[decision]
        epochs, size = (int(cfg.loss.epochs), int(cfg.loss.minibatch_size)) if algo == "ppo" else (1, flat.numel())
        critic_on_steps = str(cfg.loss.get("critic_steps", "decisions")) == "all"
        for _ in range(epochs):
            chunks = torch.randperm(flat.numel(), device=flat.device).split(size)
            step_chunks = torch.randperm(steps.numel(), device=steps.device).chunk(len(chunks))
            for idx, step_idx in zip(chunks, step_chunks):
                out = loss(flat[idx])
                value_loss = loss.loss_critic(steps[step_idx])[0].mean() if critic_on_steps else out["loss_critic"]
                total_loss = out["loss_objective"] + value_loss + out["loss_entropy"]
                optim.zero_grad()
                total_loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.optim.max_grad_norm)
                optim.step()
        loop.collector.update_policy_weights_()
        frames += batch.numel()
        losses = {f"train/{k}": v.item() for k, v in out.detach().items() if k.startswith("loss_")}
        scalars = {**losses, "train/grad_norm": float(grad_norm), "train/decisions": flat.numel()}
        if run.hierarchical:
            scalars.update(policy_statistics(actor, flat))
        loop.after_update(batch, frames, scalars)
    return loop.finish(frames)
