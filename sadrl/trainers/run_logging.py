"""What a training run logs: the run's name, the logger (wandb, CSV or none), episode statistics.

Scalars go under ``train/`` (losses, termination shares of the last training episodes), ``test/``
(the test split, :mod:`sadrl.trainers.evaluation`; its video and table: :mod:`sadrl.trainers.media`) and
``time/`` (throughput), one row per update.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import sys
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase

from sadrl.envs.metrics import REASONS, Termination
from sadrl.trainers.config import LoggerBackend, LoggerConfig, TrainerConfig

__all__ = ["open_run", "close_run", "make_logger", "log_metrics", "EpisodeStats", "policy_statistics"]


def open_run(cfg: TrainerConfig, algo: str, resume: dict | None) -> tuple[dict, object]:
    """``(run, logger)``: the logged run, the one resumed (same backend) or ``<name>__seed<k>__<time>``
    under ``cfg.logger.dir``, and its logger (None for ``none``).

    A wandb run holds the resolved config and is grouped by ``logger.group`` (default: the
    trainer config's name, e.g. ``a2c_gpu``; ``algo`` outside the command), its job type is
    ``algo`` and its tag the training set (:func:`~sadrl.trainers.setup.training_set`).
    """
    log = cfg.logger
    if resume and resume.get("run", {}).get("backend") == log.backend.name:
        run = dict(resume["run"])
    else:
        name = f"{log.name or algo}__seed{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
        run = {"backend": log.backend.name, "name": name, "dir": str(Path(log.dir).resolve())}
    init = {}
    if log.backend is LoggerBackend.wandb:
        from omegaconf import OmegaConf

        from sadrl.trainers.setup import training_set

        init = {"config": OmegaConf.to_container(OmegaConf.structured(cfg), enum_to_str=True),
                "group": log.group or _config_name() or algo, "job_type": algo,
                "tags": [training_set(cfg.scenarios)]}
    logger = make_logger(dataclasses.replace(log, dir=run["dir"]), run["name"], run.get("id"), **init)
    if logger is not None and log.backend is LoggerBackend.wandb:
        run["id"] = logger.experiment.id
    return run, logger


def _config_name() -> str | None:
    """The config the trainer command composed (``--config-name``), or None outside it."""
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get().job.config_name if HydraConfig.initialized() else None


def close_run(logger, run: dict) -> None:
    """Finish the logged run (wandb writes its last files and says how to upload an offline run)."""
    if logger is not None and run["backend"] == LoggerBackend.wandb.name:
        logger.experiment.finish()


def make_logger(cfg: LoggerConfig, name: str, run_id: str | None = None, **init):
    """A TorchRL logger for ``cfg.backend`` (``wandb``, ``csv``) or None for ``none``.

    The CSV logger appends to ``cfg.dir/name`` when it exists (a resumed run); wandb continues
    the run ``run_id`` when given (``resume="allow"``), with ``init`` passed to ``wandb.init``
    (``config``, ``group``, ``job_type``, ``tags``). wandb runs offline unless
    ``WANDB_MODE=online``, and with no login (``WANDB_API_KEY`` or an entry in the netrc file) it
    says so in one line and runs offline too, so a run never waits; an offline run ends with
    wandb's own line on how to upload it (``wandb sync``).
    """
    if cfg.backend is LoggerBackend.none:
        return None
    if cfg.backend is LoggerBackend.csv:
        from torchrl.record.loggers import CSVLogger

        return CSVLogger(exp_name=name, log_dir=str(cfg.dir))
    from torchrl.record.loggers import WandbLogger

    online = os.environ.get("WANDB_MODE") == "online"
    if online and not _wandb_login():
        online = False
        os.environ["WANDB_MODE"] = "offline"
        print(f"wandb: WANDB_MODE=online but no wandb login (WANDB_API_KEY or `wandb login`): offline run under "
              f"{cfg.dir}/wandb", file=sys.stderr)
    elif not online:
        os.environ.setdefault("WANDB_MODE", "offline")
    Path(cfg.dir).mkdir(parents=True, exist_ok=True)
    # log_env_packages=False: TorchRL would write the package versions over the config's ``env`` key.
    return WandbLogger(exp_name=name, offline=not online, save_dir=str(cfg.dir), project=cfg.project, id=run_id,
                       log_env_packages=False, **init)


def _wandb_login() -> bool:
    """Whether wandb has an API key: ``WANDB_API_KEY``, or the netrc entry ``wandb login`` writes."""
    import netrc
    from urllib.parse import urlparse

    if os.environ.get("WANDB_API_KEY"):
        return True
    host = urlparse(os.environ.get("WANDB_BASE_URL", "https://api.wandb.ai")).hostname
    try:
        return netrc.netrc(os.environ.get("NETRC")).authenticators(host) is not None
    except (OSError, netrc.NetrcParseError):
        return False


def log_metrics(logger, values: dict) -> None:
    """One row of ``values`` at ``values["frames"]``; wandb groups the panels by prefix (train/, test/, time/)."""
    if logger is not None:
        logger.log_metrics({k: v for k, v in values.items() if k != "frames"}, step=values["frames"])


@torch.no_grad()
def policy_statistics(actor, decisions: TensorDictBase) -> dict[str, float]:
    """How decided the option actor is on a batch of its ``decisions``: the sampling
    distribution's mean entropy [nats] and the share of decisions where the sampled option is
    not the greedy one."""
    if decisions.numel() == 0:
        return {}
    dist = actor.get_dist(decisions.clone(False))
    greedy = dist.deterministic_sample.reshape(-1)
    return {"train/policy_entropy": float(dist.entropy().mean()),
            "train/share_sampled_not_greedy": float((greedy != decisions.get("option").reshape(-1)).float().mean())}


class EpisodeStats:
    """Moving averages over the last ``window`` finished training episodes."""

    def __init__(self, window: int = 500):
        self.codes = collections.deque(maxlen=window)
        self.lengths = collections.deque(maxlen=window)
        self.interventions = collections.deque(maxlen=window)
        self.decisions = collections.deque(maxlen=window)
        self._open: torch.Tensor | None = None  # decisions so far in each sub-env's running episode
        self.episodes = 0

    def update(self, batch: TensorDictBase) -> None:
        """Add the episodes that end in a collected batch (``[B, T]``)."""
        nxt = batch["next"]
        done = nxt["done"][..., 0]
        self.codes.extend(nxt["termination"][done].tolist())
        self.lengths.extend((nxt["state", "t"][done]).tolist())
        if "shield_interventions" in nxt.keys():
            self.interventions.extend(nxt["shield_interventions"][done].tolist())
        if "decision" in batch.keys():
            decision = batch["decision"].reshape(-1, done.shape[-1]).long()
            ends = done.reshape(decision.shape)
            if self._open is None or self._open.shape[0] != decision.shape[0]:
                self._open = torch.zeros(decision.shape[0], dtype=torch.long, device=decision.device)
            for t in range(decision.shape[-1]):
                self._open += decision[:, t]
                self.decisions.extend(self._open[ends[:, t]].tolist())
                self._open[ends[:, t]] = 0
        self.episodes += int(done.sum())

    def state_dict(self) -> dict:
        """The episodes in the window, the decisions of the running ones and the count, to save."""
        return {"codes": list(self.codes), "lengths": list(self.lengths), "interventions": list(self.interventions),
                "decisions": list(self.decisions), "open": self._open, "episodes": self.episodes}

    def load_state_dict(self, state: dict) -> None:
        for name in ("codes", "lengths", "interventions", "decisions"):
            getattr(self, name).extend(state[name])
        self._open, self.episodes = state["open"], int(state["episodes"])

    def summary(self) -> dict[str, float]:
        if not self.codes:
            return {}
        codes = torch.tensor(list(self.codes))
        out = {f"train/share_{r}": float((codes == int(Termination[r.upper()])).float().mean()) for r in REASONS}
        out["train/episode_length"] = float(torch.tensor(list(self.lengths), dtype=torch.float).mean())
        if self.interventions:
            out["train/shield_interventions"] = float(torch.tensor(list(self.interventions), dtype=torch.float).mean())
        if self.decisions:
            out["train/decisions_per_episode"] = float(torch.tensor(list(self.decisions), dtype=torch.float).mean())
        out["train/episodes"] = self.episodes
        return out
