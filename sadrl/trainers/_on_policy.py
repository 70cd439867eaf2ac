"""The on-policy trainers (A2C, PPO) on the hierarchical stack; entry points in ``a2c.py``, ``ppo.py``.

:func:`train` reads top to bottom: scenarios, env, networks, GAE and loss, optimiser, logger,
collector, then the loop with the update, logging, evaluation on the test split and checkpoints.
A2C makes one gradient step per batch; PPO ``loss.epochs`` passes over shuffled minibatches.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.objectives import A2CLoss, ClipPPOLoss
from torchrl.objectives.value import GAE

from sadrl.envs.config import HighwayConfig
from sadrl.evaluate import evaluate
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.modules.networks import make_option_actor, make_value_network
from sadrl.trainers._common import (
    EpisodeStats, check_keys, load_checkpoint, make_logger, save_checkpoint, scenario_banks,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def train(cfg: DictConfig, algo: str = "a2c") -> dict:
    """Run ``algo`` ("a2c" or "ppo") as configured by ``cfg``; returns the last logged values."""
    check_keys(cfg, OmegaConf.load(CONFIGS / f"{algo}.yaml"))
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(int(cfg.threads))
    resume = load_checkpoint(cfg.resume) if cfg.resume else None
    frames = int(resume["frames"]) if resume else 0

    # Scenarios and the environment.
    train_bank, test_bank = scenario_banks(cfg.scenarios)
    env, pilot = make_env(train_bank, batch_size=int(cfg.env.batch_size), device=cfg.device,
                          config=HighwayConfig(compile=bool(cfg.env.compile)), seed=int(cfg.seed) + frames)

    # Networks from the env's specs, GAE, the loss and the optimiser.
    hidden = tuple(cfg.network.hidden)
    actor, critic = make_option_actor(env, hidden).to(env.device), make_value_network(env, hidden).to(env.device)
    gae = GAE(gamma=cfg.loss.gamma, lmbda=cfg.loss.gae_lambda, value_network=critic, average_gae=False)
    if algo == "ppo":
        loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.loss.clip_epsilon, entropy_coeff=cfg.loss.entropy_coeff,
                           critic_coeff=cfg.loss.critic_coeff)
    else:
        loss = A2CLoss(actor, critic, entropy_coeff=cfg.loss.entropy_coeff, critic_coeff=cfg.loss.critic_coeff)
    loss.set_keys(action="option")
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr)
    if resume:
        actor.load_state_dict(resume["actor"])
        critic.load_state_dict(resume["critic"])
        optim.load_state_dict(resume["optim"])
        torch.set_rng_state(resume["rng"])

    # Logger, then the collector.
    name = f"{algo}__seed{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    logger = make_logger(cfg.logger, name)
    total = int(cfg.collector.total_frames)
    per_batch = int(cfg.collector.frames_per_batch)
    left = max(0, total - frames)
    collector = Collector(env, hierarchical_policy(actor, pilot), frames_per_batch=per_batch,
                          total_frames=max(left, per_batch), auto_register_policy_transforms=True)
    stats = EpisodeStats(int(cfg.logger.window))
    next_eval = (frames // cfg.eval.interval_frames + 1) * cfg.eval.interval_frames
    next_ckpt = (frames // cfg.checkpoint.interval_frames + 1) * cfg.checkpoint.interval_frames
    last: dict = {}
    test_g = math.nan
    t_start, frames_start = time.perf_counter(), frames

    def checkpoint() -> None:
        save_checkpoint(cfg.checkpoint.path, {
            "algo": algo, "frames": frames, "actor": actor.state_dict(), "critic": critic.state_dict(),
            "optim": optim.state_dict(), "rng": torch.get_rng_state(), "config": OmegaConf.to_yaml(cfg)})

    for batch in collector if left > 0 else ():
        # The update: advantages, then clipped gradient steps on the loss (A2C: one on the whole
        # batch; PPO: epochs over shuffled minibatches).
        with torch.no_grad():
            gae(batch)
        flat = batch.reshape(-1)
        epochs, size = (int(cfg.loss.epochs), int(cfg.loss.minibatch_size)) if algo == "ppo" else (1, flat.numel())
        for _ in range(epochs):
            for idx in torch.randperm(flat.numel(), device=flat.device).split(size):
                out = loss(flat[idx])
                total_loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total_loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.optim.max_grad_norm)
                optim.step()
        collector.update_policy_weights_()
        frames += batch.numel()
        stats.update(batch)

        # Logging, evaluation, checkpoints.
        fps = (frames - frames_start) / (time.perf_counter() - t_start)
        losses = {f"train/{k}": v.item() for k, v in out.detach().items() if k.startswith("loss_")}
        last = {"frames": frames, "time/frames_per_s": fps, **losses, "train/grad_norm": float(grad_norm),
                **stats.summary()}
        if frames >= next_eval or frames >= total:
            result = evaluate(actor, test_bank, batch_size=int(cfg.env.batch_size), device=cfg.device)
            last.update({f"test/{k}": v for k, v in result.summary().items()})
            next_eval += cfg.eval.interval_frames
        if logger is not None:
            for key, value in last.items():
                logger.log_scalar(key, value, step=frames)
        goal, test_goal = last.get("train/share_goal_reached", math.nan), test_g
        if "test/share/goal_reached" in last:
            test_goal = test_g = last["test/share/goal_reached"]
        print(f"\rframes {frames:>10,}/{total:,}  {fps:>9,.0f} frames/s  goal (train, last {len(stats.codes)}) "
              f"{goal:6.1%}  G (test) {test_goal:6.1%}", end="", flush=True)
        if frames >= next_ckpt:
            checkpoint()
            next_ckpt += cfg.checkpoint.interval_frames
        if frames >= total:
            break
    print()
    collector.shutdown()
    checkpoint()
    return last


def entry_point(algo: str):
    """The Hydra ``main`` of ``python -m sadrl.trainers.<algo>``: reads ``configs/<algo>.yaml``."""

    @hydra.main(config_path=str(CONFIGS), config_name=algo, version_base="1.3")
    def main(cfg: DictConfig) -> None:
        train(cfg, algo)

    return main
