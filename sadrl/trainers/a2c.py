"""A2C on the hierarchical stack: ``python -m sadrl.trainers.a2c [key=value ...]``.

:func:`main` reads top to bottom: the config, the scenarios and the env, the policy (the option
actor, the decision rule and the pilot) and the critic, the loss and the optimiser, the logger
and the collector, then the loop: advantages over decisions
(:func:`sadrl.trainers.returns.decision_advantages`), one gradient step on the decision steps,
logging, the test split's evaluation and checkpoints. Config: ``configs/trainers/a2c.yaml``
over :class:`sadrl.trainers.config.A2CConfig` (``--help`` lists every key).
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.objectives import A2CLoss

from sadrl.modules.hierarchy import hierarchical_policy
from sadrl.modules.networks import make_continuous_actor, make_option_actor, make_value_network
from sadrl.trainers.checkpoints import restore_training, resumed, save_checkpoint, training_state
from sadrl.trainers.compose import command, config_text, typed
from sadrl.trainers.config import A2CConfig, CriticSteps
from sadrl.trainers.evaluation import crossed, test_due, test_figures
from sadrl.trainers.imitation import clone_prior, kl_to_prior, warm_start
from sadrl.trainers.media import log_test_media
from sadrl.trainers.progress import Progress
from sadrl.trainers.returns import decision_advantages
from sadrl.trainers.run_logging import EpisodeStats, close_run, log_metrics, open_run, policy_statistics
from sadrl.trainers.setup import make_collector, scenario_banks, start, test_kinds, train_env
from sadrl.trainers.updates import decision_steps, gradient_step, normalize_advantage, shuffled_minibatches

__all__ = ["main"]


def main(cfg: DictConfig | A2CConfig) -> dict:
    """Train A2C as ``cfg`` says (composed from ``configs/trainers/a2c.yaml``); returns the last logged values."""
    text, cfg = config_text(cfg), typed(cfg, A2CConfig)
    start(cfg)
    resume = resumed(cfg.resume, "a2c")
    frames = int(resume["frames"]) if resume else 0
    train_bank, test_bank = scenario_banks(cfg.scenarios)
    test_types = test_kinds(cfg.scenarios, test_bank)  # the scenario type of each test scenario
    env, pilot = train_env(cfg, train_bank, resume, hierarchical=cfg.hierarchy)

    # The actor (options, or without the hierarchy steering rate and acceleration) and the critic.
    make_actor = make_option_actor if cfg.hierarchy else make_continuous_actor
    actor = make_actor(env, cfg.network.hidden, safety_features=cfg.network.safety_features).to(env.device)
    critic = make_value_network(env, cfg.network.hidden, safety_features=cfg.network.safety_features).to(env.device)

    # The loss and the optimiser, where a checkpoint left them.
    loss = A2CLoss(actor, critic, entropy_coeff=cfg.loss.entropy_coeff, critic_coeff=cfg.loss.critic_coeff)
    loss.set_keys(action="option" if cfg.hierarchy else "action")
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr)
    if resume:
        actor.load_state_dict(resume["actor"])
        critic.load_state_dict(resume["critic"])
        optim.load_state_dict(resume["optim"])
        torch.set_rng_state(resume["rng"])
    # A fresh run starts from a teacher's decisions where pretrain.teacher names one (behaviour cloning).
    warm = {} if resume else warm_start(cfg, env, pilot, actor, critic)
    prior = clone_prior(cfg, actor, resume)  # the clone to keep near (pretrain.kl_coeff), or None

    # The logger, the collector of the frames left (running the policy: actor, decision rule, pilot).
    run, logger = open_run(cfg, "a2c", resume)
    policy = hierarchical_policy(actor, pilot) if cfg.hierarchy else actor
    collector = make_collector(env, policy, cfg.collector, frames)
    stats = EpisodeStats(cfg.logger.window)
    if resume:
        restore_training(resume, stats, env, collector)

    def checkpoint(at: int) -> None:
        learner = {"actor": actor.state_dict(), "critic": critic.state_dict(), "optim": optim.state_dict(),
                   **({"prior": prior.state_dict()} if prior is not None else {})}
        save_checkpoint(cfg.checkpoint.path, training_state("a2c", at, learner, stats, run, env, collector, text))

    progress, log = Progress(cfg.collector.total_frames, frames), {}
    for batch in collector if frames < cfg.collector.total_frames else []:  # none when a resumed run is done
        # Advantages over decisions, then one clipped gradient step on the loss at the decision steps
        # (shuffled, as PPO's minibatches are). With loss.critic_steps=all the critic learns at every
        # step (the value of going on with the running option), where unfinished options bootstrap.
        decision_advantages(batch, critic, cfg.loss.gamma, cfg.loss.gae_lambda)
        steps, decisions = decision_steps(batch)
        if cfg.loss.normalize_advantage:
            normalize_advantage(decisions)
        count = decisions.shape[0]  # (a tensordict's numel() is 1 where it is empty)
        scalars = {"train/decisions": count, **(warm if not frames else {})}
        if count:  # none where every option ran on: nothing to learn from
            for idx, step_idx in shuffled_minibatches(count, steps.numel(), count, env.device):
                out = loss(decisions[idx])
                every_step = cfg.loss.critic_steps is CriticSteps.all
                critic_loss = loss.loss_critic(steps[step_idx])[0].mean() if every_step else out["loss_critic"]
                total = out["loss_objective"] + critic_loss + out.get("loss_entropy", 0.0)  # none without a bonus
                if prior is not None:
                    out["loss_kl_to_clone"] = kl_to_prior(prior, actor, decisions[idx])
                    total = total + cfg.pretrain.kl_coeff * out["loss_kl_to_clone"]
                grad_norm = gradient_step(loss, optim, total, cfg.optim.max_grad_norm)
            collector.update_policy_weights_()
            scalars.update({f"train/{k}": v.item() for k, v in out.detach().items() if k.startswith("loss_")})
            scalars["train/grad_norm"] = float(grad_norm)
            if cfg.hierarchy:
                scalars.update(policy_statistics(actor, decisions))

        # Statistics, the test split when due, the logger's row, the bar, the checkpoint when due.
        before, frames = frames, frames + batch.numel()
        stats.update(batch)
        log = {"frames": frames, **progress.rates(frames), **scalars, **stats.summary()}
        if test_due(before, frames, cfg):
            figures, greedy, video = test_figures(actor, test_bank, cfg, cfg.hierarchy,
                                                 video=logger is not None and cfg.logger.video)
            log.update(figures)
            log_test_media(logger, run, frames, test_types, greedy, video)
        log_metrics(logger, log)
        progress.show(log)
        if crossed(before, frames, cfg.checkpoint.interval_frames):
            checkpoint(frames)

    progress.close()
    checkpoint(frames)
    collector.shutdown()
    close_run(logger, run)
    return log


if __name__ == "__main__":
    command("a2c", main)
