"""DQN (TorchRL's ``DQNLoss``, double DQN, replay buffer, soft target updates):
``python -m sadrl.trainers.dqn [key=value ...]``.

:func:`main` reads top to bottom: the config, the scenarios and the env, the policy (the
Q-network, masked greedy over the options, with its epsilon-greedy explorer, the decision rule
and the pilot), the loss with its target network, the optimiser, the replay buffer, the logger
and the collector; then the loop: each collected batch goes into the buffer as transitions from
one decision to the next (:func:`sadrl.trainers.returns.decision_transitions`: the rewards of the
option's steps discounted, ``gamma ** k`` on the bootstrap), and once ``buffer.learn_start``
frames are in it, ``loss.updates_per_batch`` gradient steps on sampled minibatches follow.
Config: ``configs/trainers/dqn.yaml`` over :class:`sadrl.trainers.config.DQNConfig` (``--help``
lists every key).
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
from sadrl.trainers.checkpoints import restore_training, resumed, save_checkpoint, training_state
from sadrl.trainers.compose import command, config_text, typed
from sadrl.trainers.config import DQNConfig
from sadrl.trainers.evaluation import crossed, test_due, test_figures
from sadrl.trainers.media import log_test_media
from sadrl.trainers.progress import Progress
from sadrl.trainers.returns import decision_transitions
from sadrl.trainers.run_logging import EpisodeStats, close_run, log_metrics, open_run
from sadrl.trainers.setup import make_collector, scenario_banks, start, test_kinds, train_env
from sadrl.trainers.updates import gradient_step

__all__ = ["main"]


def main(cfg: DictConfig | DQNConfig) -> dict:
    """Train DQN as ``cfg`` says (composed from ``configs/trainers/dqn.yaml``); returns the last logged values."""
    text, cfg = config_text(cfg), typed(cfg, DQNConfig)
    start(cfg)
    resume = resumed(cfg.resume, "dqn")
    frames = int(resume["frames"]) if resume else 0
    train_bank, test_bank = scenario_banks(cfg.scenarios)
    test_types = test_kinds(cfg.scenarios, test_bank)  # the scenario type of each test scenario
    env, pilot = train_env(cfg, train_bank, resume)

    # The Q-network and its explorer, epsilon-greedy over the allowed options.
    qnet = make_q_network(env, cfg.network.hidden, safety_features=cfg.network.safety_features).to(env.device)
    explore = EGreedyModule(option_spec(env.device), eps_init=cfg.explore.eps_init, eps_end=cfg.explore.eps_end,
                            annealing_num_steps=cfg.explore.annealing_frames, action_key="option",
                            action_mask_key="action_mask")

    # The loss with its target network and soft updates, the optimiser, where a checkpoint left them.
    loss = DQNLoss(qnet, action_space="categorical", delay_value=True, double_dqn=cfg.loss.double_dqn,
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

    # The replay buffer, the logger, the collector of the frames left (Q-network, explorer, decision rule, pilot).
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.buffer.size, device=env.device),
                                    batch_size=cfg.buffer.batch_size)
    run, logger = open_run(cfg, "dqn", resume)
    collector = make_collector(env, hierarchical_policy(TensorDictSequential(qnet, explore), pilot), cfg.collector,
                               frames)
    stats = EpisodeStats(cfg.logger.window)
    if resume:
        restore_training(resume, stats, env, collector)

    def checkpoint(at: int) -> None:
        learner = {"loss": loss.state_dict(), "qnet": qnet.state_dict(), "optim": optim.state_dict()}
        save_checkpoint(cfg.checkpoint.path, training_state("dqn", at, learner, stats, run, env, collector, text))

    progress, log, scalars, seen = Progress(cfg.collector.total_frames, frames), {}, {}, 0
    for batch in collector if frames < cfg.collector.total_frames else []:  # none when a resumed run is done
        # The batch's decisions into the buffer (a batch where every option ran on adds nothing), then,
        # once learn_start frames are in (again after a resume), gradient steps on sampled minibatches.
        decision = batch.get("decision", None)
        if decision is None or bool(decision.any()):
            buffer.extend(decision_transitions(batch, cfg.loss.gamma))
        explore.step(batch.numel())
        seen += batch.numel()
        if seen >= cfg.buffer.learn_start:
            for _ in range(cfg.loss.updates_per_batch):
                out = loss(buffer.sample())
                grad_norm = gradient_step(loss, optim, out["loss"], cfg.optim.max_grad_norm)
                target_update.step()
            scalars = {"train/loss": out["loss"].item(), "train/grad_norm": float(grad_norm)}
        collector.update_policy_weights_()

        # Statistics, the test split when due, the logger's row, the bar, the checkpoint when due.
        before, frames = frames, frames + batch.numel()
        stats.update(batch)
        log = {"frames": frames, **progress.rates(frames), **scalars, "train/epsilon": float(explore.eps),
               **stats.summary()}
        if test_due(before, frames, cfg):
            figures, greedy, video = test_figures(qnet, test_bank, cfg, video=logger is not None and cfg.logger.video)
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
    command("dqn", main)
