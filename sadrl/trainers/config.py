"""The trainers' configs: one frozen dataclass per component, one schema per trainer.

``configs/trainers/<algo>.yaml`` holds the algorithm's choices (loss, optimiser, exploration, replay
buffer, checkpoint file) over its schema (:class:`A2CConfig`, :class:`PPOConfig`, :class:`DQNConfig`,
:class:`QRDQNConfig`, stored in Hydra's ConfigStore by :mod:`sadrl.trainers.compose`), whose fields
give every other default. Composing types each value; :func:`~sadrl.trainers.compose.typed` builds
the dataclasses, whose ``__post_init__`` checks the ranges. Frame counts (:data:`Frames`) are
floats in the schema (``1e6`` is one) and whole numbers once built.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from omegaconf import MISSING

from sadrl.devices import is_device_name
from sadrl.envs.config import HighwayConfig
from sadrl.modules.options import OptionConfig
from sadrl.modules.shield import ShieldConfig
from sadrl.trainers.imitation import SCENARIO_TEACHERS, PretrainConfig

__all__ = ["CONFIGS", "Frames", "LoggerBackend", "CriticSteps", "ScenariosConfig", "EnvConfig", "CollectorConfig",
           "OptimConfig", "NetworkConfig", "QuantileNetworkConfig", "LoggerConfig", "EvalConfig", "CheckpointConfig",
           "ExploreConfig", "BufferConfig", "A2CLossConfig", "PPOLossConfig", "DQNLossConfig", "QRDQNLossConfig",
           "TrainerConfig", "A2CConfig", "PPOConfig", "DQNConfig", "QRDQNConfig", "SCHEMAS"]
#: The trainers' YAML configs (``sadrl/configs`` links to the repository's top-level ``configs/``; wheels carry them).
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "trainers"
#: A number of frames: a float in the schema (``1e6`` parses as one), a whole number once built.
Frames = float


def _whole(owner: object, least: int, *names: str) -> None:
    """Set the fields ``names`` of a frozen dataclass to their int values, or raise naming the first bad one."""
    for name, value in ((n, getattr(owner, n)) for n in names):
        shown = int(value) if isinstance(value, float) and value.is_integer() else value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
            raise ValueError(f"{type(owner).__name__}.{name} must be a whole number, got {shown!r}")
        if value < least:
            raise ValueError(f"{type(owner).__name__}.{name} must be >= {least}, got {shown!r}")
        object.__setattr__(owner, name, int(value))


def _at_least(owner: object, least: float, *names: str) -> None:
    for name in names:  # None (an optional field unset) passes
        if getattr(owner, name) is not None and not getattr(owner, name) >= least:
            raise ValueError(f"{type(owner).__name__}.{name} must be >= {least}, got {getattr(owner, name)!r}")


class LoggerBackend(enum.Enum):
    """Where the scalars go: wandb (offline unless logged in and ``WANDB_MODE=online``), CSV files, nowhere."""

    wandb = "wandb"
    csv = "csv"
    none = "none"


class CriticSteps(enum.Enum):
    """Where the on-policy critic learns: at the decision steps (like the actor) or at every step."""

    decisions = "decisions"
    all = "all"


@dataclass(frozen=True)
class ScenariosConfig:
    """The scenarios trained and tested on.

    Attributes:
        source: ``default`` (the embedded set, built on first use), ``random`` (random traffic), a
            scenario set folder or ``stream`` (a fresh scenario at every reset, :mod:`sadrl.scenarios.stream`).
        train_split, test_split: the set's splits to train and to test on.
        kinds, count: keep these scenario types of the set (e.g. ``[A, B, cutout]``), and the first
            ``count`` scenarios of each split (e.g. 1: the overfitting test); None: all.
        test_source: a set folder whose test split is the test bank; None: the source's (``stream``: the default set's).
        stream_workers: processes generating the stream's scenarios ahead (None: one per core; 0: none).
    """

    source: str = "default"
    train_split: str = "train"
    test_split: str = "test"
    kinds: Optional[tuple[str, ...]] = None
    count: Optional[int] = None
    test_source: Optional[str] = None
    stream_workers: Optional[int] = None

    def __post_init__(self):
        if not self.source:
            raise ValueError("ScenariosConfig.source must be set (default, random, stream or a scenario set folder)")
        _at_least(self, 1, "count")
        _at_least(self, 0, "stream_workers")


@dataclass(frozen=True)
class EnvConfig(HighwayConfig):
    """The training env: :class:`~sadrl.envs.config.HighwayConfig` (``env.reward.*`` included) and its batch.

    Attributes:
        batch_size: sub-envs stepped at once.
        compile: ``torch.compile`` the env core, the pilot and the shield (half a minute to compile).
    """

    compile: bool = True
    batch_size: int = 256

    def __post_init__(self):
        super().__post_init__()
        _at_least(self, 1, "batch_size")


@dataclass(frozen=True)
class CollectorConfig:
    """The collector: ``frames_per_batch`` per collected batch (``env.batch_size`` x steps), ``total_frames`` to train."""

    frames_per_batch: Frames = 2048
    total_frames: Frames = 1_000_000

    def __post_init__(self):
        _whole(self, 1, "frames_per_batch", "total_frames")


@dataclass(frozen=True)
class OptimConfig:
    """Adam's learning rate ``lr``; gradients are clipped to the norm ``max_grad_norm``."""

    lr: float = MISSING
    max_grad_norm: float = MISSING

    def __post_init__(self):
        _at_least(self, 0.0, "lr", "max_grad_norm")


@dataclass(frozen=True)
class NetworkConfig:
    """The networks.

    Attributes:
        hidden: the MLPs' hidden layer widths.
        safety_features: the networks also read :func:`sadrl.modules.networks.safety_features`.
    """

    hidden: tuple[int, ...] = (64, 64)
    safety_features: bool = False

    def __post_init__(self):
        if not all(isinstance(w, int) and w >= 1 for w in self.hidden):
            raise ValueError(f"{type(self).__name__}.hidden must hold widths >= 1, got {self.hidden}")


@dataclass(frozen=True)
class QuantileNetworkConfig(NetworkConfig):
    """The QR-DQN network: ``quantiles`` per option."""

    quantiles: int = MISSING

    def __post_init__(self):
        super().__post_init__()
        _at_least(self, 1, "quantiles")


@dataclass(frozen=True)
class LoggerConfig:
    """The run's logger.

    Attributes:
        backend: wandb, csv or none.
        project: the wandb project.
        name: run names are ``<name>__seed<k>__<time>`` (None: the algorithm's name).
        dir: where runs are logged.
        window: episodes in the moving averages of the termination shares.
        group: the wandb group (None: the trainer config's name); job type: the algorithm; tag: the training set.
        video, video_scenario: at each test, a GIF of the episode on test scenario ``video_scenario`` (an index).
    """

    backend: LoggerBackend = LoggerBackend.wandb
    project: str = "sadrl"
    name: Optional[str] = None
    dir: str = "runs"
    window: int = 500
    group: Optional[str] = None
    video: bool = True
    video_scenario: int = 0

    def __post_init__(self):
        _at_least(self, 1, "window")
        _at_least(self, 0, "video_scenario")


@dataclass(frozen=True)
class EvalConfig:
    """The evaluation on the test split during training, every ``interval_frames`` frames and at the end."""

    interval_frames: Frames = 250_000

    def __post_init__(self):
        _whole(self, 1, "interval_frames")


@dataclass(frozen=True)
class CheckpointConfig:
    """The checkpoints: one every ``interval_frames`` frames and one at the end, to the file ``path`` (each
    replaces the last; in a Hydra multirun a relative ``path`` lies in the job's output folder)."""

    interval_frames: Frames = 250_000
    path: str = MISSING

    def __post_init__(self):
        _whole(self, 1, "interval_frames")


@dataclass(frozen=True)
class ExploreConfig:
    """Epsilon-greedy over the allowed options, from ``eps_init`` to ``eps_end`` over ``annealing_frames``."""

    eps_init: float = MISSING
    eps_end: float = MISSING
    annealing_frames: Frames = MISSING

    def __post_init__(self):
        for name in ("eps_init", "eps_end"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"ExploreConfig.{name} must be in [0, 1], got {getattr(self, name)!r}")
        _whole(self, 1, "annealing_frames")


@dataclass(frozen=True)
class BufferConfig:
    """The replay buffer (not saved in checkpoints).

    Attributes:
        size: frames it holds.
        batch_size: transitions per sampled minibatch.
        learn_start: frames collected before the first update (again after a resume).
    """

    size: Frames = MISSING
    batch_size: int = MISSING
    learn_start: Frames = MISSING

    def __post_init__(self):
        _whole(self, 1, "size")
        _whole(self, 0, "learn_start")
        _at_least(self, 1, "batch_size")


@dataclass(frozen=True)
class A2CLossConfig:
    """TorchRL's ``A2CLoss`` over decisions (advantages: :func:`sadrl.trainers.returns.decision_advantages`).

    Attributes:
        gamma, gae_lambda: the discount per simulator step, GAE's lambda per decision.
        entropy_coeff, critic_coeff: weights of the entropy bonus and the critic loss.
        critic_steps: decisions (the critic learns where the actor does) or all (at every step).
        normalize_advantage: each batch's advantages to mean 0, std 1 (:func:`~sadrl.trainers.updates.normalize_advantage`).
    """

    gamma: float = MISSING
    gae_lambda: float = MISSING
    entropy_coeff: float = MISSING
    critic_coeff: float = MISSING
    critic_steps: CriticSteps = MISSING
    normalize_advantage: bool = False

    def __post_init__(self):
        _at_least(self, 0.0, "gamma", "gae_lambda", "entropy_coeff", "critic_coeff")


@dataclass(frozen=True)
class PPOLossConfig(A2CLossConfig):
    """TorchRL's ``ClipPPOLoss``: clip_epsilon, and epochs over shuffled minibatches of decisions."""

    clip_epsilon: float = MISSING
    epochs: int = MISSING
    minibatch_size: int = MISSING

    def __post_init__(self):
        super().__post_init__()
        _at_least(self, 1, "epochs", "minibatch_size")


@dataclass(frozen=True)
class DQNLossConfig:
    """TorchRL's ``DQNLoss`` (smooth L1), soft target updates (``target_tau`` per gradient step)."""

    gamma: float = MISSING
    double_dqn: bool = MISSING
    target_tau: float = MISSING
    updates_per_batch: int = MISSING

    def __post_init__(self):
        _at_least(self, 0.0, "gamma", "target_tau")
        _at_least(self, 1, "updates_per_batch")


@dataclass(frozen=True)
class QRDQNLossConfig:
    """:class:`sadrl.trainers.losses.QRDQNLoss` (``kappa``: the quantile Huber threshold), soft target updates."""

    gamma: float = MISSING
    kappa: float = MISSING
    target_tau: float = MISSING
    updates_per_batch: int = MISSING

    def __post_init__(self):
        _at_least(self, 0.0, "gamma", "kappa", "target_tau")
        _at_least(self, 1, "updates_per_batch")


@dataclass(frozen=True)
class TrainerConfig:
    """What every trainer reads.

    Attributes:
        seed: seeds torch and the env's streams.
        device: where the env, the networks and the updates run (``cpu``, ``cuda``, ``cuda:1``).
        threads: torch's CPU threads.
        resume: a checkpoint to continue from (None: a fresh run).
    """

    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    scenarios: ScenariosConfig = field(default_factory=ScenariosConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    options: OptionConfig = field(default_factory=OptionConfig)
    shield: ShieldConfig = field(default_factory=ShieldConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    optim: OptimConfig = MISSING
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = MISSING
    resume: Optional[str] = None

    def __post_init__(self):
        name = type(self).__name__
        _at_least(self, 1, "threads")
        if not is_device_name(self.device):
            raise ValueError(f"{name}.device: not a torch device: {self.device!r}")
        per_batch, batch = self.collector.frames_per_batch, self.env.batch_size
        if per_batch % batch:
            raise ValueError(f"{name}.collector.frames_per_batch ({per_batch}) must be a multiple of env.batch_size "
                             f"({batch}), e.g. {-(-per_batch // batch) * batch}")


@dataclass(frozen=True)
class A2CConfig(TrainerConfig):
    """A2C (:mod:`sadrl.trainers.a2c`).

    Attributes:
        hierarchy: options through pilot and shield (False: the policy controls steering rate and
            acceleration directly, the ablation).
        pretrain: the warm start from a teacher (:class:`~sadrl.trainers.imitation.PretrainConfig`).
    """

    hierarchy: bool = True
    network: NetworkConfig = field(default_factory=NetworkConfig)
    loss: A2CLossConfig = MISSING
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)

    def __post_init__(self):
        super().__post_init__()
        if self.pretrain.teacher != "none" and not self.hierarchy:
            raise ValueError(f"{type(self).__name__}.pretrain.teacher needs hierarchy=true (a teacher chooses options)")
        if self.pretrain.teacher in SCENARIO_TEACHERS and self.scenarios.source == "stream":  # it solves them first
            raise ValueError(f"{type(self).__name__}.pretrain.teacher={self.pretrain.teacher} needs a fixed training set, "
                             "not scenarios.source=stream (add pretrain.teacher=none)")


@dataclass(frozen=True)
class PPOConfig(A2CConfig):
    """PPO (:mod:`sadrl.trainers.ppo`)."""

    loss: PPOLossConfig = MISSING


@dataclass(frozen=True)
class DQNConfig(TrainerConfig):
    """DQN (:mod:`sadrl.trainers.dqn`)."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    explore: ExploreConfig = MISSING
    buffer: BufferConfig = MISSING
    loss: DQNLossConfig = MISSING


@dataclass(frozen=True)
class QRDQNConfig(DQNConfig):
    """QR-DQN (:mod:`sadrl.trainers.qrdqn`)."""

    network: QuantileNetworkConfig = MISSING
    loss: QRDQNLossConfig = MISSING


#: The schema of each trainer, stored in Hydra's ConfigStore as ``<algo>_schema`` (:mod:`sadrl.trainers.compose`).
SCHEMAS = {"a2c": A2CConfig, "ppo": PPOConfig, "dqn": DQNConfig, "qrdqn": QRDQNConfig}
