"""The start every trainer shares: device, seeds and threads, the scenario banks, the env, the collector."""

from __future__ import annotations

from pathlib import Path

import torch
from torchrl.collectors import Collector

from sadrl.devices import available_device
from sadrl.envs.bank import ScenarioBank
from sadrl.trainers.config import CollectorConfig, ScenariosConfig, TrainerConfig

__all__ = ["start", "scenario_banks", "test_kinds", "training_set", "train_env", "make_collector"]


def _check_device(device: str) -> None:
    try:
        available_device(device)
    except ValueError as e:
        raise ValueError(f"config: device: {e}") from None


def start(cfg: TrainerConfig) -> None:
    """Check that ``cfg.device`` is there, seed torch and set its threads."""
    _check_device(cfg.device)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)


def scenario_banks(cfg: ScenariosConfig) -> tuple[ScenarioBank | None, ScenarioBank]:
    """``(train, test)`` banks for ``cfg``: the default set, a random-traffic bank, or a set folder.

    ``kinds`` keeps those scenario types of the set, ``count`` the first scenarios of each split;
    ``test_source`` (a set folder) gives the test split instead. The stream (``source=stream``) has no
    train bank (None) and tests on the default set's test split unless ``test_source`` names one.
    """
    test_source = cfg.test_source
    if test_source and test_source not in ("default", "random") and not Path(test_source).is_dir():
        raise FileNotFoundError(f"scenarios.test_source: {test_source} is not a scenario set folder")
    train = None if cfg.source == "stream" else _split_bank(cfg, cfg.source, train=True)
    test_from = test_source or ("default" if cfg.source == "stream" else cfg.source)
    return train, _split_bank(cfg, test_from, train=False)


def _split_bank(cfg: ScenariosConfig, source: str, train: bool) -> ScenarioBank:
    """The train (or test) split of ``source`` (``default``, ``random`` or a set folder), with
    ``cfg``'s kinds and count; only that split is read."""
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    if source == "random":
        from sadrl.scenarios.builders import random_traffic_bank

        return random_traffic_bank(32, seed=1) if train else random_traffic_bank(8, seed=2)
    folder = ensure_default_set() if source == "default" else Path(source)
    if not folder.is_dir():
        raise FileNotFoundError(f"scenarios.source: {folder} is not a scenario set folder")
    bank = load_set(folder, cfg.train_split if train else cfg.test_split, kinds=list(cfg.kinds) if cfg.kinds else None)
    return bank[: cfg.count] if cfg.count else bank  # the first scenarios (e.g. one, for the overfitting test)


def test_kinds(cfg: ScenariosConfig, bank: ScenarioBank) -> list[str]:
    """The scenario type of each scenario of the test ``bank`` :func:`scenario_banks` gives for ``cfg``
    (``random`` for random traffic)."""
    source = cfg.test_source or ("default" if cfg.source == "stream" else cfg.source)  # as scenario_banks
    if source == "random":
        return ["random"] * bank.batch_size[0]
    from sadrl.scenarios.building import default_set_dir
    from sadrl.scenarios.cache import split_kinds

    folder = default_set_dir() if source == "default" else Path(source)
    return split_kinds(folder, cfg.test_split, list(cfg.kinds) if cfg.kinds else None)[: bank.batch_size[0]]


def training_set(cfg: ScenariosConfig) -> str:
    """The name of the set trained on: ``default``, ``random`` or the set folder's name."""
    return cfg.source if cfg.source in ("default", "random", "stream") else Path(cfg.source).resolve().name


def train_env(cfg: TrainerConfig, bank: ScenarioBank | None, resume: dict | None, hierarchical: bool = True):
    """``(env, pilot)`` on the train split: the hierarchical env (options, pilot, shield) or, with
    ``hierarchical=False``, the plain env the policy controls directly (no pilot: None).

    A resumed run's env continues its streams from the checkpoint; one without them (an older
    format) gets streams that differ from the start's. With ``scenarios.source=stream`` (``bank``
    None) the env takes a fresh scenario at every reset (:class:`~sadrl.scenarios.stream.ScenarioStream`,
    the env's ``source``); closing the env (the collector's ``shutdown``) stops the stream's workers.
    """
    from sadrl.envs.highway import HighwayEnv
    from sadrl.modules.hierarchy import make_env

    seed = cfg.seed + (resume["frames"] if resume and "env" not in resume else 0)
    stream = None
    if cfg.scenarios.source == "stream":
        from sadrl.scenarios.stream import ScenarioStream

        stream = ScenarioStream(cfg.seed, workers=cfg.scenarios.stream_workers)
        # The collector's first reset takes the resumed position's scenarios, which the checkpoint's rows reuse.
        if resume and "source" in resume.get("env", {}):
            stream.position = int(resume["env"]["source"]["position"])
        bank = stream.placeholder(cfg.env.batch_size)
    if hierarchical:
        env, pilot = make_env(bank, batch_size=cfg.env.batch_size, device=cfg.device, config=cfg.env, seed=seed,
                              options=cfg.options, shield=cfg.shield)
    else:
        env, pilot = HighwayEnv(bank, batch_size=cfg.env.batch_size, config=cfg.env, device=cfg.device, seed=seed), None
    if stream is not None:
        stream.attach(getattr(env, "base_env", env))
    return env, pilot


def make_collector(env, policy, cfg: CollectorConfig, frames: int) -> Collector:
    """A collector of the frames left after ``frames``, in whole batches (the last may pass ``total_frames``)."""
    left, per_batch = max(0, cfg.total_frames - frames), cfg.frames_per_batch
    return Collector(env, policy, frames_per_batch=per_batch, total_frames=max(-(-left // per_batch), 1) * per_batch,
                     auto_register_policy_transforms=True)
