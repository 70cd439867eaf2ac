"""What the trainers share: scenario banks from the config, loggers, checkpoints, episode statistics."""

from __future__ import annotations

import collections
import dataclasses
import io
import os
import sys
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.metrics import REASONS, Termination
from sadrl.io import STDOUT, atomic_write_bytes

#: The trainers' YAML configs (``sadrl/configs`` links to the repository's top-level ``configs/``; wheels carry them).
CONFIGS = Path(__file__).resolve().parents[1] / "configs"

__all__ = ["CONFIGS", "policy_statistics", "RunSetup", "TrainingLoop", "setup", "entry_point", "check_keys",
           "check_values", "scenario_banks", "make_logger", "EpisodeStats", "Monitor", "save_checkpoint",
           "load_checkpoint", "CheckpointError"]


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not a sadrl checkpoint."""


def check_keys(cfg: DictConfig, defaults: DictConfig, where: str = "") -> None:
    """Raise a ValueError naming every key of ``cfg`` that ``defaults`` lacks, and wrong types."""
    for key, value in cfg.items():
        name = f"{where}{key}"
        if key not in defaults:
            raise ValueError(f"config: unknown key {name!r} (known here: {', '.join(map(str, defaults.keys()))})")
        ref = defaults[key]
        if isinstance(ref, DictConfig):
            if not isinstance(value, DictConfig):
                raise ValueError(f"config: {name} must be a mapping, got {value!r}")
            check_keys(value, ref, f"{name}.")
        elif ref is not None and value is not None:
            number = (int, float)
            ok = (isinstance(value, bool) == isinstance(ref, bool)
                  and (isinstance(value, number) if isinstance(ref, number) else isinstance(value, type(ref))))
            if not ok and not OmegaConf.is_list(ref):
                raise ValueError(f"config: {name} expects {type(ref).__name__}, got {value!r}")


#: Whole-number keys of every trainer and their least values (None: any).
_WHOLE = {"seed": None, "threads": 1, "env.batch_size": 1, "collector.total_frames": 1, "collector.frames_per_batch": 1,
          "eval.interval_frames": 1, "checkpoint.interval_frames": 1, "logger.window": 1}
#: Whole-number keys of some trainers (PPO, DQN, QR-DQN), checked where the config has them.
_WHOLE_IF_THERE = {"loss.epochs": 1, "loss.minibatch_size": 1, "loss.updates_per_batch": 1, "buffer.size": 1,
                   "buffer.batch_size": 1, "buffer.learn_start": 0, "explore.annealing_frames": 1,
                   "network.quantiles": 1}
_BACKENDS = ("wandb", "csv", "none")


def _whole(cfg: DictConfig, key: str, least: int | None) -> int:
    """``cfg``'s value at ``key`` as an int: a whole number (``1e6`` too) of at least ``least``."""
    value = OmegaConf.select(cfg, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
        raise ValueError(f"config: {key} must be a whole number, got {value!r}")
    if least is not None and value < least:
        raise ValueError(f"config: {key} must be >= {least}, got {value!r}")
    return int(value)


def _check_device(device) -> None:
    try:
        device = torch.device(str(device))
    except (RuntimeError, ValueError):
        raise ValueError(f"config: device: not a torch device: {device!r}") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"config: device={device}: CUDA is not available "
                         f"({'no GPU found' if torch.version.cuda else 'this torch build has no CUDA'})")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"config: device={device}: there are {torch.cuda.device_count()} CUDA devices")


def check_values(cfg: DictConfig) -> None:
    """Raise a ValueError naming the first value of ``cfg`` out of range (after :func:`check_keys`)."""
    numbers = {key: _whole(cfg, key, least) for key, least in _WHOLE.items()}
    for key, least in _WHOLE_IF_THERE.items():
        if OmegaConf.select(cfg, key) is not None:
            _whole(cfg, key, least)
    per_batch, batch = numbers["collector.frames_per_batch"], numbers["env.batch_size"]
    if per_batch % batch:
        raise ValueError(f"config: collector.frames_per_batch ({per_batch}) must be a multiple of env.batch_size "
                         f"({batch}), e.g. {-(-per_batch // batch) * batch}")
    period = OmegaConf.select(cfg, "options.decision_period")
    if isinstance(period, bool) or not isinstance(period, (int, float)) or period < 0:
        raise ValueError(f"config: options.decision_period must be >= 0 [s], got {period!r}")
    backend = OmegaConf.select(cfg, "logger.backend")
    if backend not in _BACKENDS:
        raise ValueError(f"config: logger.backend must be wandb, csv or none, got {backend!r}")
    critic_steps = OmegaConf.select(cfg, "loss.critic_steps", default="decisions")
    if critic_steps not in ("decisions", "all"):
        raise ValueError(f"config: loss.critic_steps must be decisions or all, got {critic_steps!r}")
    if not OmegaConf.select(cfg, "scenarios.source"):
        raise ValueError("config: scenarios.source must be set (default, random or a scenario set folder)")
    _check_device(cfg.device)


def scenario_banks(cfg: DictConfig) -> tuple[ScenarioBank, ScenarioBank]:
    """``(train, test)`` banks for ``cfg.scenarios``: the default set, a random-traffic bank, or a set folder.

    ``kinds`` (a list) keeps those scenario types of the set, ``count`` the first scenarios of each split.
    """
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    source = str(cfg.source)
    if source == "random":
        from sadrl.scenarios.builders import random_traffic_bank

        return random_traffic_bank(32, seed=1), random_traffic_bank(8, seed=2)
    folder = ensure_default_set() if source == "default" else Path(source)
    if not folder.is_dir():
        raise FileNotFoundError(f"scenarios.source: {folder} is not a scenario set folder")
    kinds = list(cfg.kinds) if cfg.get("kinds") else None
    banks = [load_set(folder, split, kinds=kinds) for split in (cfg.train_split, cfg.test_split)]
    if cfg.get("count"):  # the first scenarios of each split (e.g. one, for the overfitting test)
        banks = [bank[: int(cfg.count)] for bank in banks]
    return banks[0], banks[1]


def make_logger(cfg: DictConfig, name: str, run_id: str | None = None):
    """A TorchRL logger for ``cfg.logger.backend`` (``wandb``, ``csv``) or None for ``none``.

    The CSV logger appends to ``cfg.dir/name`` when it exists (a resumed run); wandb continues
    the run ``run_id`` when given (``resume="allow"``). wandb runs offline unless
    ``WANDB_MODE=online``, and with no login (``WANDB_API_KEY`` or an entry in the netrc file) it
    says so in one line and runs offline too, so a run never waits.
    """
    backend = str(cfg.backend)
    if backend == "none":
        return None
    if backend == "csv":
        from torchrl.record.loggers import CSVLogger

        return CSVLogger(exp_name=name, log_dir=str(cfg.dir))
    if backend == "wandb":
        from torchrl.record.loggers import WandbLogger

        online = os.environ.get("WANDB_MODE") == "online"
        offline = f"offline run under {cfg.dir}/wandb; upload it with `wandb sync {cfg.dir}/wandb/offline-run-*`"
        if online and not _wandb_login():
            online = False
            os.environ["WANDB_MODE"] = "offline"
            print(f"wandb: WANDB_MODE=online but no wandb login (WANDB_API_KEY or `wandb login`): {offline}",
                  file=sys.stderr)
        elif not online:
            os.environ.setdefault("WANDB_MODE", "offline")
            print(f"wandb: {offline}", file=sys.stderr)
        Path(cfg.dir).mkdir(parents=True, exist_ok=True)
        return WandbLogger(exp_name=name, offline=not online, save_dir=str(cfg.dir), project=str(cfg.project),
                           id=run_id)
    raise ValueError(f"config: logger.backend must be wandb, csv or none, got {backend!r}")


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


@dataclasses.dataclass
class RunSetup:
    """What :func:`setup` prepares for a trainer.

    Attributes:
        resume: the checkpoint's state, or None.
        frames: frames already trained.
        env: the hierarchical env on the train split (seeded past the resumed frames).
        pilot: its pilot.
        test_bank: the test split.
        options, shield: the configured option meanings and shield thresholds.
        hierarchical: options through pilot and shield (False: continuous control of the env).
    """

    resume: dict | None
    frames: int
    env: object
    pilot: object
    test_bank: ScenarioBank
    options: object
    shield: object
    hierarchical: bool = True

    def evaluate_test(self, policy, cfg: DictConfig) -> dict:
        """The test split's figures for ``policy``, with the run's options and shield: greedy
        (``share/goal_reached`` is G) and, under ``sampled/``, with the policy sampling."""
        from sadrl.evaluate import evaluate

        out = {}
        for prefix, deterministic in (("", True), ("sampled/", False)):
            result = evaluate(policy, self.test_bank, batch_size=int(cfg.env.batch_size), device=cfg.device,
                              options=self.options, shield=self.shield, hierarchical=self.hierarchical,
                              deterministic=deterministic)
            out.update({f"{prefix}{k}": v for k, v in result.summary().items()})
        return out

    def loop(self, cfg: DictConfig, algo: str, policy, eval_policy, state) -> "TrainingLoop":
        """The logger, collector, checkpoints and monitor around a trainer's update (:class:`TrainingLoop`).

        Args:
            policy: what the collector runs (exploration included).
            eval_policy: the high-level policy evaluated on the test split.
            state: ``() -> dict`` of what the checkpoint holds besides algorithm, frames, RNG and config.
        """
        return TrainingLoop(self, cfg, algo, policy, eval_policy, state)


def setup(cfg: DictConfig, algo: str) -> RunSetup:
    """The start every trainer shares: config check, seeds, threads, the resumed checkpoint, scenarios, env."""
    from sadrl.envs.config import HighwayConfig
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.options import OptionConfig
    from sadrl.modules.shield import ShieldConfig

    check_keys(cfg, OmegaConf.load(CONFIGS / f"{algo}.yaml"))
    check_values(cfg)
    resume = _resumed(cfg.resume, algo) if cfg.resume else None
    torch.manual_seed(int(cfg.seed))
    torch.set_num_threads(int(cfg.threads))
    frames = int(resume["frames"]) if resume else 0
    train_bank, test_bank = scenario_banks(cfg.scenarios)
    options = OptionConfig(accelerations=tuple(float(a) for a in cfg.options.accelerations),
                           lane_change_duration=float(cfg.options.lane_change_duration),
                           decision_period=float(cfg.options.decision_period))
    shield = ShieldConfig(**{k: (bool(v) if k == "enabled" else float(v)) for k, v in cfg.shield.items()})
    # The env's streams continue from the checkpoint (TrainingLoop); one without them (an older
    # format) gets streams that differ from the start's.
    env_config, seed = HighwayConfig(compile=bool(cfg.env.compile)), int(cfg.seed)
    if resume and "env" not in resume:
        seed += frames
    hierarchical = bool(cfg.get("hierarchy", True))
    if hierarchical:
        env, pilot = make_env(train_bank, batch_size=int(cfg.env.batch_size), device=cfg.device, config=env_config,
                              seed=seed, options=options, shield=shield)
    else:  # the ablation: the policy's control goes to the env directly, no pilot, no shield
        from sadrl.envs.highway import HighwayEnv

        env, pilot = HighwayEnv(train_bank, batch_size=int(cfg.env.batch_size), config=env_config,
                                device=cfg.device, seed=seed), None
    return RunSetup(resume, frames, env, pilot, test_bank, options, shield, hierarchical)


def _resumed(path, algo: str) -> dict:
    state = load_checkpoint(path)
    if state.get("algo", algo) != algo:
        raise ValueError(f"resume: {path}: a {state['algo']} checkpoint, not {algo}")
    return state


def entry_point(algo: str, train):
    """The ``main`` of ``python -m sadrl.trainers.<algo>``: Hydra reads ``configs/<algo>.yaml`` and
    the overrides, then ``train(cfg, algo)`` runs.

    A user error ends the command with one line ``sadrl.trainers.<algo>: MESSAGE`` on stderr
    (:mod:`sadrl.errors`), Hydra's own (an override that does not parse or names no key, a
    missing config) included; ``SADRL_DEBUG=1`` shows the traceback instead.
    """
    import hydra

    from sadrl.errors import exits_on_user_error

    prog = f"sadrl.trainers.{algo}"

    @hydra.main(config_path=str(CONFIGS), config_name=algo, version_base="1.3")
    @exits_on_user_error(prog)
    def run(cfg: DictConfig) -> None:
        train(cfg, algo)

    def main() -> None:
        _hydra_errors_in_one_line(run, prog)

    return main


def _hydra_errors_in_one_line(run, prog: str) -> None:
    """``run()``, with Hydra's errors (which it prints over several lines) as one line and exit status 2.

    ``HYDRA_FULL_ERROR=1`` makes Hydra raise them instead of printing them; a user error in the
    run itself has already become ``SystemExit``, and bugs keep their (full) traceback.
    """
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from sadrl.errors import UsageError, debug_requested, report

    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        run()
    except (HydraException, OmegaConfBaseException) as e:
        if debug_requested() or before is not None:
            raise
        raise SystemExit(report(UsageError(_hydra_message(e)), prog)) from None
    finally:
        if before is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)


def _hydra_message(error: BaseException) -> str:
    """Hydra's message with OmegaConf's cause, without its ``full_key: ...`` detail lines."""
    text = str(error)
    if getattr(error, "override", None):  # an override that does not parse
        text = f"override {error.override!r}: {text}"
    if error.__cause__ is not None and str(error.__cause__) not in text:
        text += f": {error.__cause__}"
    lines = [line for line in text.splitlines() if not line.strip().startswith(("full_key:", "object_type="))]
    return " ".join(" ".join(lines).split())


class Monitor:
    """What every trainer does after an update: statistics, test evaluation, logging, progress, checkpoints.

    Args:
        cfg: the run's config (``logger``, ``eval``, ``checkpoint``, ``collector.total_frames``).
        logger: a TorchRL logger or None.
        frames: frames already trained (a resumed run).
        evaluate_test: ``() -> dict`` of test-split figures (``share/goal_reached`` among them).
        save: ``(frames) -> None``, writes the checkpoint.
        stream: where the progress bar goes (None: nowhere).
    """

    def __init__(self, cfg: DictConfig, logger, frames: int, evaluate_test, save, stream=STDOUT):
        self.cfg, self.logger, self.evaluate_test, self.save, self.stream = cfg, logger, evaluate_test, save, stream
        self.total = int(cfg.collector.total_frames)
        self.stats = EpisodeStats(int(cfg.logger.window))
        every_eval, every_ckpt = int(cfg.eval.interval_frames), int(cfg.checkpoint.interval_frames)
        self.next_eval = (frames // every_eval + 1) * every_eval
        self.next_ckpt = (frames // every_ckpt + 1) * every_ckpt
        self.frames_start, self.t_start = frames, time.perf_counter()
        self.recent = collections.deque([(self.t_start, frames)], maxlen=11)
        self.test_goal = float("nan")
        self.last: dict = {}

    def after_update(self, batch: TensorDictBase, frames: int, scalars: dict[str, float]) -> dict:
        """Record a collected ``batch`` once trained on; returns the values logged at ``frames``."""
        self.stats.update(batch)
        now = time.perf_counter()
        fps = (frames - self.frames_start) / max(now - self.t_start, 1e-9)
        self.recent.append((now, frames))  # the last updates: throughput without the compile warm-up
        (t0, f0), (t1, f1) = self.recent[0], self.recent[-1]
        recent = (f1 - f0) / (t1 - t0) if len(self.recent) > 1 else fps
        self.last = {"frames": frames, "time/frames_per_s": fps, "time/frames_per_s_recent": recent, **scalars,
                     **self.stats.summary()}
        if frames >= self.next_eval or frames >= self.total:
            test = self.evaluate_test()
            self.last.update({f"test/{k}": v for k, v in test.items()})
            self.test_goal = test.get("share/goal_reached", self.test_goal)
            while self.next_eval <= frames:
                self.next_eval += int(self.cfg.eval.interval_frames)
        if self.logger is not None:  # one row per update; wandb groups the panels by prefix (train/, test/, time/)
            self.logger.log_metrics({k: v for k, v in self.last.items() if k != "frames"}, step=frames)
        self._progress(frames, fps)
        if frames >= self.next_ckpt:
            self.save(frames)
            while self.next_ckpt <= frames:
                self.next_ckpt += int(self.cfg.checkpoint.interval_frames)
        return self.last

    def _progress(self, frames: int, fps: float) -> None:
        if self.stream is None:
            return
        width, share = 24, min(frames / max(self.total, 1), 1.0)
        bar = "#" * int(width * share) + "." * (width - int(width * share))
        goal = self.last.get("train/share_goal_reached", float("nan"))
        self.stream.write(f"\r[{bar}] {share:4.0%} {frames:>10,}/{self.total:,} frames  {fps:>8,.0f} frames/s  "
                          f"goal (train, last {len(self.stats.codes)}) {goal:6.1%}  G (test) {self.test_goal:6.1%}")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.write("\n")


class TrainingLoop:
    """What every trainer's loop shares: the run's logger, its collector (for the frames left after
    a resume), the checkpoint writer and the :class:`Monitor`.

    ``for batch in loop.batches(): <update>; loop.after_update(batch, frames, scalars)``, then
    ``return loop.finish(frames)`` (closes the collector, writes the last checkpoint).
    """

    def __init__(self, run: RunSetup, cfg: DictConfig, algo: str, policy, eval_policy, state):
        from torchrl.collectors import Collector

        self.cfg, self.algo, self.state = cfg, algo, state
        self.run = self._run_name(cfg, algo, run.resume)
        logged = OmegaConf.merge(cfg.logger, {"dir": self.run["dir"]})
        logger = make_logger(logged, self.run["name"], self.run.get("id"))
        if logger is not None and self.run["backend"] == "wandb":
            self.run["id"] = logger.experiment.id
        per_batch = int(cfg.collector.frames_per_batch)
        self.left = max(0, int(cfg.collector.total_frames) - run.frames)
        # Whole batches (the loop stops at the configured frames), which TorchRL asks for.
        self.collector = Collector(run.env, policy, frames_per_batch=per_batch,
                                   total_frames=max(-(-self.left // per_batch), 1) * per_batch,
                                   auto_register_policy_transforms=True)
        self.base_env = getattr(run.env, "base_env", run.env)
        self.monitor = Monitor(cfg, logger, run.frames, lambda: run.evaluate_test(eval_policy, cfg), self.checkpoint)
        if run.resume:
            self._restore(run.resume)

    @staticmethod
    def _run_name(cfg: DictConfig, algo: str, resume: dict | None) -> dict:
        """The logged run: the resumed one (same backend) or ``<name>__seed<k>__<time>`` under ``logger.dir``."""
        if resume and resume.get("run", {}).get("backend") == cfg.logger.backend:
            return dict(resume["run"])
        name = f"{cfg.logger.name or algo}__seed{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
        return {"backend": str(cfg.logger.backend), "name": name, "dir": str(Path(str(cfg.logger.dir)).resolve())}

    def _restore(self, resume: dict) -> None:
        """The moving averages, the env's streams and the collector's running episodes where they were."""
        if "stats" in resume:
            self.monitor.stats.load_state_dict(resume["stats"])
        if "env" in resume:
            self.base_env.load_stream_state(resume["env"])
        if "carrier" in resume:
            carrier = self._carrier()
            carrier.update(TensorDict(resume["carrier"], batch_size=carrier.batch_size, device=carrier.device))

    def _carrier(self) -> TensorDictBase:
        """What the collector steps on next: the running episodes (env, pilot and decision state); the
        collector's own trajectory ids under ``"collector"`` restart with a resumed run."""
        return self.collector._carrier

    def checkpoint(self, at: int) -> None:
        save_checkpoint(self.cfg.checkpoint.path, {
            "algo": self.algo, "frames": at, **self.state(), "rng": torch.get_rng_state(),
            "stats": self.monitor.stats.state_dict(), "run": self.run, "env": self.base_env.stream_state(),
            "carrier": self._carrier().exclude("collector").to_dict(), "config": OmegaConf.to_yaml(self.cfg)})

    def batches(self):
        """Collected batches until the configured frames are reached (none when a resumed run is done)."""
        if self.left <= 0:
            return
        for batch in self.collector:
            yield batch
            if self.monitor.last.get("frames", 0) >= self.monitor.total:
                break

    def after_update(self, batch: TensorDictBase, frames: int, scalars: dict[str, float]) -> dict:
        return self.monitor.after_update(batch, frames, scalars)

    def finish(self, frames: int) -> dict:
        self.monitor.close()
        self.checkpoint(frames)
        self.collector.shutdown()
        if self.monitor.logger is not None and self.run["backend"] == "wandb":
            self.monitor.logger.experiment.finish()
        return self.monitor.last


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Write ``state`` (tensors, numbers, strings, nested dicts) atomically."""
    buf = io.BytesIO()
    torch.save({"format": "sadrl-checkpoint-1", "time": time.time(), **state}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint with ``weights_only=True``; a clear error when it is missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # a truncated or foreign file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict) or state.get("format") != "sadrl-checkpoint-1":
        raise CheckpointError(f"{path}: not a sadrl checkpoint")
    return state
