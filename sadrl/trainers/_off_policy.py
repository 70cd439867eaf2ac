"""The value-based trainers (DQN, QR-DQN) on the hierarchical stack; entry points in ``dqn.py``, ``qrdqn.py``.

:func:`train` reads top to bottom: scenarios, env, the Q-network (masked greedy over the options)
and its epsilon-greedy explorer, the loss (TorchRL's ``DQNLoss``, or :class:`QRDQNLoss`) with a
soft target update, the replay buffer, optimiser, logger and collector; then the loop: each
collected batch goes into the buffer as transitions from one decision to the next (rewards of
the option's steps discounted, ``gamma ** k`` on the bootstrap), and once ``buffer.learn_start``
frames are in it, ``loss.updates_per_batch`` gradient steps on sampled minibatches follow.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictSequential
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import EGreedyModule
from torchrl.objectives import DQNLoss, SoftUpdate

from sadrl.modules.hierarchy import hierarchical_policy
from sadrl.modules.networks import make_q_network, option_spec
from sadrl.trainers._common import setup
from sadrl.trainers.losses import QRDQNLoss
from sadrl.trainers.returns import decision_transitions


def train(cfg: DictConfig, algo: str = "dqn") -> dict:
    """Run ``algo`` ("dqn" or "qrdqn") as configured by ``cfg``; returns the last logged values."""
    run = setup(cfg, algo)
    resume, frames, env, pilot = run.resume, run.frames, run.env, run.pilot

    # The Q-network, its explorer, the loss with its target network, the optimiser.
    quantiles = int(cfg.network.quantiles) if algo == "qrdqn" else 1
    qnet = make_q_network(env, tuple(cfg.network.hidden), num_outputs_per_option=quantiles).to(env.device)
    explore = EGreedyModule(option_spec(env.device), eps_init=cfg.explore.eps_init, eps_end=cfg.explore.eps_end,
                            annealing_num_steps=int(cfg.explore.annealing_frames), action_key="option",
                            action_mask_key="action_mask")
    if algo == "qrdqn":
        loss = QRDQNLoss(qnet, gamma=cfg.loss.gamma, kappa=cfg.loss.kappa)
    else:
        loss = DQNLoss(qnet, action_space="categorical", delay_value=True, double_dqn=bool(cfg.loss.double_dqn),
                       loss_function="smooth_l1")
        loss.make_value_estimator(gamma=cfg.loss.gamma)
    loss.set_keys(action="option")
    target_update = SoftUpdate(loss, tau=cfg.loss.target_tau)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr)
    if resume:
        loss.load_state_dict(resume["loss"])  # online and target parameters
        optim.load_state_dict(resume["optim"])
        explore.step(frames)  # epsilon where the run left it
        torch.set_rng_state(resume["rng"])

    # The replay buffer; the logger, collector, checkpoints and monitor.
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.buffer.size), device=env.device),
                                    batch_size=int(cfg.buffer.batch_size))
    loop = run.loop(cfg, algo, hierarchical_policy(TensorDictSequential(qnet, explore), pilot), qnet, lambda: {
        "loss": loss.state_dict(), "qnet": qnet.state_dict(), "optim": optim.state_dict()})
    learn_start, seen = int(cfg.buffer.learn_start), 0
    scalars: dict = {}
    for batch in loop.batches():
        decision = batch.get("decision", None)
        if decision is None or bool(decision.any()):  # a batch where every option ran on adds nothing
            buffer.extend(decision_transitions(batch, float(cfg.loss.gamma)))
        explore.step(batch.numel())
        seen += batch.numel()
        if seen >= learn_start:  # after a resume the buffer fills again first
            for _ in range(int(cfg.loss.updates_per_batch)):
                out = loss(buffer.sample())
                optim.zero_grad()
                out["loss"].backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.optim.max_grad_norm)
                optim.step()
                target_update.step()
            scalars = {"train/loss": out["loss"].item(), "train/grad_norm": float(grad_norm)}
        loop.collector.update_policy_weights_()
        frames += batch.numel()
        loop.after_update(batch, frames, {**scalars, "train/epsilon": float(explore.eps)})
    return loop.finish(frames)
