"""Trainers: a smoke run, resume continues the frame count, bad config and checkpoints fail clearly."""

import importlib

import pytest
import torch

from sadrl.trainers.checkpoints import CheckpointError, load_checkpoint, save_checkpoint
from sadrl.trainers.compose import SCRATCH_CONFIGS, compose_config
from sadrl.trainers.config import CONFIGS


def config(tmp_path, *overrides, name="a2c"):
    """The from-scratch config of trainer ``name`` (no warm start), small enough for a test."""
    return compose_config(SCRATCH_CONFIGS[name], [
        "scenarios.source=random", "env.batch_size=16", "env.compile=false", "collector.frames_per_batch=320",
        "eval.interval_frames=640", "checkpoint.interval_frames=640", f"checkpoint.path={tmp_path}/a2c.pt",
        f"logger.dir={tmp_path}/runs", *overrides])


def train(cfg, algo="a2c"):
    """The trainer's ``main`` (``python -m sadrl.trainers.<algo>`` runs it on the composed config)."""
    return importlib.import_module(f"sadrl.trainers.{algo}").main(cfg)


def test_a2c_smoke_run_logs_and_checkpoints(tmp_path):
    last = train(config(tmp_path, "collector.total_frames=1280", "logger.backend=csv"))
    assert last["frames"] == 1280 and last["time/frames_per_s"] > 0
    assert {"train/loss_objective", "train/loss_critic", "test/share/goal_reached"} <= set(last)
    state = load_checkpoint(tmp_path / "a2c.pt")
    assert state["frames"] == 1280 and "actor" in state and "optim" in state
    assert list((tmp_path / "runs").rglob("*.csv"))


def test_on_policy_losses_learn_from_decision_steps_only(tmp_path):
    # Options held for 1 s: a PPO minibatch step per 10 decisions, far fewer than the frames would give.
    cfg = config(tmp_path, "collector.total_frames=640", "logger.backend=none", "loss.minibatch_size=10",
                 "loss.epochs=1", "options.decision_period=1.0", name="ppo")
    last = train(cfg, "ppo")
    decisions = last["train/decisions"]
    assert 16 <= decisions < 320 / 3  # at least each sub-env's first step; far fewer than the frames
    state = load_checkpoint(tmp_path / "a2c.pt")
    steps = {int(v["step"]) for v in state["optim"]["state"].values()}
    assert steps.pop() < 2 * (320 // 10)
    assert 0.0 <= last["train/share_sampled_not_greedy"] <= 1.0 and last["train/policy_entropy"] > 0


def test_a_batch_without_decisions_is_collected_and_not_learned_from(tmp_path):
    # Two sub-envs, 4 steps per batch, options held 5 s: most batches hold no decision.
    last = train(config(tmp_path, "env.batch_size=2", "collector.frames_per_batch=8", "collector.total_frames=160",
                        "options.decision_period=5.0", "logger.backend=none", "eval.interval_frames=160",
                        "checkpoint.interval_frames=160"))
    assert last["frames"] == 160
    state = load_checkpoint(tmp_path / "a2c.pt")
    steps = {int(v["step"]) for v in state["optim"]["state"].values()}
    assert 1 <= steps.pop() < 160 // 8  # some updates, fewer than the batches


def test_the_critic_can_learn_at_every_step(tmp_path):
    weights = {}
    for where in ("decisions", "all"):
        (tmp_path / where).mkdir()
        last = train(config(tmp_path / where, "collector.total_frames=640", "logger.backend=none",
                            f"loss.critic_steps={where}"))
        assert last["train/loss_critic"] > 0
        weights[where] = load_checkpoint(tmp_path / where / "a2c.pt")
    # Same seed, same actor loss inputs: only the critic's samples differ, and with them the weights.
    critic = [w["critic"] for w in weights.values()]
    assert any(not torch.equal(a, b) for a, b in zip(critic[0].values(), critic[1].values()))


def test_episode_statistics_count_decisions_per_episode_across_batches():
    from tensordict import TensorDict

    from sadrl.trainers.run_logging import EpisodeStats

    def batch(decision, done):
        decision, done = torch.tensor(decision, dtype=torch.bool), torch.tensor(done, dtype=torch.bool)
        nxt = TensorDict({"done": done[..., None], "termination": done.long(), "state": {"t": torch.ones_like(done,
                          dtype=torch.long)}}, batch_size=done.shape)
        return TensorDict({"decision": decision, "next": nxt}, batch_size=done.shape)

    stats = EpisodeStats()
    # Sub-env 0: an episode of 3 decisions over two batches, then one of 1; sub-env 1: one of 2.
    stats.update(batch([[1, 0, 1], [1, 1, 0]], [[0, 0, 0], [0, 0, 1]]))
    stats.update(batch([[0, 1, 1], [1, 0, 0]], [[0, 1, 1], [0, 0, 0]]))
    assert sorted(stats.decisions) == [1, 2, 3]
    assert stats.summary()["train/decisions_per_episode"] == pytest.approx(2.0)


def wandb_records(run_folder):
    """The records of an offline wandb run (``offline-run-*/run-<id>.wandb``: wandb's LevelDB-style log of
    protobuf records, 32 KiB blocks of chunks with 7-byte headers after a 7-byte file header), by type."""
    import struct

    from wandb.proto import wandb_internal_pb2 as pb

    data = next(run_folder.glob("run-*.wandb")).read_bytes()
    assert data[:4] == b":W&B"
    records, pos, chunk = {}, 7, b""
    while pos + 7 <= len(data):
        if 32768 - pos % 32768 < 7:  # a block's tail too short for a header is padding
            pos += 32768 - pos % 32768
            continue
        _, size, kind = struct.unpack("<IHB", data[pos:pos + 7])
        if size == kind == 0:
            break
        chunk, pos = chunk + data[pos + 7:pos + 7 + size], pos + 7 + size
        if kind in (1, 4):  # a full record or the last chunk of one
            record = pb.Record()
            record.ParseFromString(chunk)
            records.setdefault(record.WhichOneof("record_type"), []).append(record)
            chunk = b""
    return records


def wandb_run(run_folder) -> dict:
    """An offline run as read back: its name, group, job type, tags, config and history rows."""
    import json

    records = wandb_records(run_folder)
    run = records["run"][0].run
    config = {i.key: json.loads(i.value_json) for r in records["run"] for i in r.run.config.update}
    rows = []
    for record in records.get("history", []):
        row = {}
        for item in record.history.item:  # media are nested: ("test/episode", "path")
            *outer, key = [item.key] if item.key else list(item.nested_key)
            nested = row
            for name in outer:
                nested = nested.setdefault(name, {})
            nested[key] = json.loads(item.value_json)
        rows.append(row)
    return {"name": run.display_name, "group": run.run_group, "job_type": run.job_type, "tags": list(run.tags),
            "config": config, "rows": rows}


def test_wandb_runs_offline_without_a_login(tmp_path, monkeypatch, capsys):
    import json

    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    last = train(config(tmp_path, "collector.total_frames=640", "logger.backend=wandb", "seed=2", "optim.lr=0.001",
                        "eval.interval_frames=320"))
    assert last["frames"] == 640
    runs = list((tmp_path / "runs" / "wandb").glob("offline-run-*"))
    assert len(runs) == 1 and list(runs[0].glob("*.wandb"))
    assert len([line for line in capsys.readouterr().err.splitlines() if "wandb sync" in line]) == 1
    # Read back: the resolved config, the grouping keys, and at each test (320 and 640 frames) the
    # figures, the episode video and the table per scenario type.
    run = wandb_run(runs[0])
    assert run["config"]["seed"] == 2 and run["config"]["optim"]["lr"] == 0.001
    assert run["config"]["env"]["batch_size"] == 16 and run["config"]["logger"]["backend"] == "wandb"
    assert (run["group"], run["job_type"], run["tags"]) == ("a2c", "a2c", ["random"])
    media = [row for row in run["rows"] if "test/episode" in row]
    assert [row["test/step"] for row in media] == [320, 640]
    for row in media:
        gif = runs[0] / "files" / row["test/episode"]["path"]
        assert row["test/episode"]["_type"] == "video-file" and gif.read_bytes()[:6] == b"GIF89a"
        table = json.loads((runs[0] / "files" / row["test/by_type"]["path"]).read_text())
        assert table["columns"][:3] == ["type", "scenarios", "G"] and [r[:2] for r in table["data"]] == [
            ["random", 8], ["all", 8]]
    scalars = next(row for row in run["rows"] if row.get("test/step") == 640 and "test/share/goal_reached" in row)
    assert table["data"][-1][2] == scalars["test/share/goal_reached"] == last["test/share/goal_reached"]


def test_the_tests_during_training_leave_training_as_it_was(tmp_path):
    """Tests every 320 frames or only at the end: the same weights (the sampled test draws from a copy)."""
    weights = {}
    for every in ("320", "640"):
        train(config(tmp_path / every, "collector.total_frames=640", "logger.backend=none", "logger.video=false",
                     f"eval.interval_frames={every}", f"checkpoint.path={tmp_path}/{every}.pt"))
        weights[every] = load_checkpoint(tmp_path / f"{every}.pt")["actor"]
    assert all(torch.equal(weights["320"][k], weights["640"][k]) for k in weights["320"])


@pytest.mark.slow
def test_the_episode_video_and_the_table_per_type_leave_training_as_it_was(tmp_path):
    import csv

    from PIL import Image

    weights = {}
    for video in ("true", "false"):
        train(config(tmp_path / video, "collector.total_frames=640", "logger.backend=csv", f"logger.video={video}",
                     "logger.video_scenario=3", "eval.interval_frames=320", f"checkpoint.path={tmp_path}/{video}.pt"))
        weights[video] = load_checkpoint(tmp_path / f"{video}.pt")["actor"]
    assert all(torch.equal(weights["true"][k], weights["false"][k]) for k in weights["true"])
    folder = next((tmp_path / "true" / "runs").iterdir())
    gifs = sorted(p.name for p in (folder / "videos").glob("*.gif"))
    assert gifs == ["test_episode_320.gif", "test_episode_640.gif"]
    with Image.open(folder / "videos" / gifs[0]) as gif:
        assert gif.n_frames > 5 and gif.size == (960, 288)
    rows = list(csv.DictReader((folder / "test_by_type.csv").open()))
    assert [(r["frames"], r["type"], r["scenarios"]) for r in rows] == [
        ("320", "random", "8"), ("320", "all", "8"), ("640", "random", "8"), ("640", "all", "8")]
    assert not list((tmp_path / "false").rglob("*.gif"))
    with pytest.raises(ValueError, match="logger.video_scenario=8"):
        train(config(tmp_path, "collector.total_frames=320", "logger.backend=csv", "logger.video_scenario=8"))


@pytest.mark.slow
def test_the_table_per_type_splits_the_test_split_by_scenario_type(tmp_path):
    from sadrl.envs.metrics import Termination
    from sadrl.evaluate import EvalResult
    from sadrl.scenarios.building import build_synthetic_set
    from sadrl.scenarios.cache import load_set
    from sadrl.trainers.config import ScenariosConfig
    from sadrl.trainers.media import by_type
    from sadrl.trainers.setup import test_kinds

    build_synthetic_set(tmp_path / "set", {"A": (1, 2), "cutout": (1, 1)}, seed=0, stream=None)
    kinds = test_kinds(ScenariosConfig(source=str(tmp_path / "set")), load_set(tmp_path / "set", "test"))
    assert kinds == ["A", "A", "cutout"]
    assert test_kinds(ScenariosConfig(source=str(tmp_path / "set"), kinds=("cutout",)),
                      load_set(tmp_path / "set", "test", kinds=["cutout"])) == ["cutout"]
    goal, crash = int(Termination.GOAL_REACHED), int(Termination.COLLISION)
    result = EvalResult(codes=torch.tensor([goal, crash, crash]), steps=torch.ones(3, dtype=torch.long),
                        interventions=torch.zeros(3, dtype=torch.long), at_fault=torch.tensor([False, True, False]))
    rows = {row[0]: row for row in by_type(result, kinds)}
    # type, scenarios, G, collision, ..., at fault
    assert rows["A"][:4] == ["A", 2, 0.5, 0.5] and rows["A"][-1] == 0.5
    assert rows["cutout"][:4] == ["cutout", 1, 0.0, 1.0] and rows["cutout"][-1] == 0.0
    assert rows["all"][1] == 3 and rows["all"][2] == pytest.approx(1 / 3)


def test_ppo_smoke_run_takes_several_minibatch_steps(tmp_path):
    # A decision at every step (one-step period), so that every frame is a sample.
    cfg = config(tmp_path, "collector.total_frames=640", "logger.backend=none", "loss.minibatch_size=80",
                 "loss.epochs=2", "options.decision_period=0.1", name="ppo")
    last = train(cfg, "ppo")
    state = load_checkpoint(tmp_path / "a2c.pt")  # checkpoint.path is overridden to the same file
    assert last["frames"] == 640 and state["algo"] == "ppo"
    # 2 batches x 2 epochs x 4 minibatches of 80 frames: 16 optimiser steps.
    steps = {int(v["step"]) for v in state["optim"]["state"].values()}
    assert steps == {16}


@pytest.mark.parametrize("algo", ["dqn", "qrdqn"])
def test_value_based_smoke_runs_learn_from_the_replay_buffer(tmp_path, algo):
    cfg = config(tmp_path, "collector.total_frames=960", "logger.backend=csv", "buffer.learn_start=320",
                 "buffer.batch_size=64", "loss.updates_per_batch=2", "explore.annealing_frames=640", name=algo)
    last = train(cfg, algo)
    assert last["frames"] == 960 and "train/loss" in last and "test/share/goal_reached" in last
    assert last["train/epsilon"] < 1.0
    state = load_checkpoint(tmp_path / "a2c.pt")
    assert state["algo"] == algo
    # 3 batches, learning from the first (320 frames in the buffer): 3 x 2 optimiser steps.
    assert {int(v["step"]) for v in state["optim"]["state"].values()} == {6}
    # Resume: frames, weights and optimiser continue.
    more = train(config(tmp_path, "collector.total_frames=1280", "logger.backend=none",
                                   "buffer.learn_start=320", "buffer.batch_size=64", "loss.updates_per_batch=2",
                                   f"resume={tmp_path}/a2c.pt", name=algo), algo)
    assert more["frames"] == 1280
    assert {int(v["step"]) for v in load_checkpoint(tmp_path / "a2c.pt")["optim"]["state"].values()} == {8}


def _same(a, b) -> bool:
    """Equal nested dicts/lists of tensors and numbers."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return torch.equal(a, b) if isinstance(a, torch.Tensor) else a == b


@pytest.mark.parametrize("algo", ["a2c", pytest.param("ppo", marks=pytest.mark.slow)])
def test_an_interrupted_and_resumed_run_is_the_uninterrupted_run(tmp_path, algo):
    # 4 sub-envs, 80 steps per batch: episodes end before and after the interruption, and run across it.
    def run(name, frames, *more):
        cfg = config(tmp_path, "env.batch_size=4", "logger.backend=csv", f"collector.total_frames={frames}",
                     f"logger.name={name}", f"checkpoint.path={tmp_path}/{name}.pt", *ppo, *more, name=algo)
        return train(cfg, algo)

    ppo = ["loss.minibatch_size=8"] if algo == "ppo" else []  # shuffled minibatches: the RNG carries on

    whole = run("whole", 1280)
    run("cut", 640)
    assert load_checkpoint(tmp_path / "cut.pt")["stats"]["episodes"] > 0
    resumed = run("cut", 1280, f"resume={tmp_path}/cut.pt")
    untimed = lambda last: {k: v for k, v in last.items() if not k.startswith("time/")}  # noqa: E731
    assert untimed(resumed) == untimed(whole) and whole["frames"] == 1280 and whole["train/episodes"] > 4
    a, b = load_checkpoint(tmp_path / "whole.pt"), load_checkpoint(tmp_path / "cut.pt")
    for key in ("frames", "actor", "critic", "optim", "rng", "stats", "env", "carrier"):
        assert _same(a[key], b[key]), key
    # One CSV folder per run, the resumed part appended: the same rows as the uninterrupted run's.
    folders = {p.name.split("__")[0]: p for p in (tmp_path / "runs").iterdir()}
    assert sorted(folders) == ["cut", "whole"]
    scalars = sorted(p.relative_to(folders["whole"]) for p in folders["whole"].rglob("*.csv"))
    assert scalars == sorted(p.relative_to(folders["cut"]) for p in folders["cut"].rglob("*.csv"))
    for scalar in scalars:
        if "time" not in scalar.parts:
            assert (folders["cut"] / scalar).read_text() == (folders["whole"] / scalar).read_text(), scalar


def test_the_same_seed_trains_the_same_weights(tmp_path):
    weights = []
    for run in ("a", "b"):
        train(config(tmp_path, "collector.total_frames=640", "logger.backend=none", "seed=3",
                     f"checkpoint.path={tmp_path}/{run}.pt"))
        weights.append(load_checkpoint(tmp_path / f"{run}.pt")["actor"])
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    train(config(tmp_path, "collector.total_frames=640", "logger.backend=none", "seed=4",
                 f"checkpoint.path={tmp_path}/c.pt"))
    other = load_checkpoint(tmp_path / "c.pt")["actor"]
    assert not all(torch.equal(weights[0][k], other[k]) for k in other)


def test_unknown_keys_and_wrong_types_stop_before_training(tmp_path):
    with pytest.raises(ValueError, match="unknown key 'env.batchsize'"):
        train(config(tmp_path, "+env.batchsize=3"))
    with pytest.raises(ValueError, match="optim.lr expects float"):
        train(config(tmp_path, "optim.lr=fast"))


def test_options_and_shield_come_from_the_config(tmp_path):
    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig
    from sadrl.trainers.setup import scenario_banks, train_env

    run = typed(config(tmp_path, "shield.enabled=false", "shield.min_gap=7.5", "options.lane_change_duration=5.0",
                       "options.accelerations=[1.0,0.0,-3.0,-7.0]"), A2CConfig)
    env, pilot = train_env(run, scenario_banks(run.scenarios)[0], None)
    assert run.shield.enabled is False and run.shield.min_gap == 7.5
    assert pilot.options.lane_change_duration == 5.0 and run.options.accelerations == (1.0, 0.0, -3.0, -7.0)
    last = train(config(tmp_path, "collector.total_frames=640", "logger.backend=none", "shield.enabled=false"))
    assert last.get("train/shield_interventions", 0.0) == 0.0 and last["test/shield_interventions_per_episode"] == 0.0
    with pytest.raises(ValueError, match="accelerations"):
        typed(config(tmp_path, "options.accelerations=[1.0,2.0]"), A2CConfig)


def test_missing_or_corrupt_checkpoints_give_clear_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(bad)
    good = save_checkpoint(tmp_path / "good.pt", {"frames": 3})
    assert load_checkpoint(good)["frames"] == 3
    with pytest.raises(CheckpointError, match="bad.pt"):
        train(config(tmp_path, f"resume={bad}"))


@pytest.mark.slow
def test_a2c_learns_a_type_a_scenario_that_maintain_fails(tmp_path):
    """One type A scenario: maintain does not reach its goal (it collides without the shield; with
    it, it is braked to a stop), random options drawn at every step reach it in 12 of 20 seeds and
    drawn at each decision in 16 of 20 (when this was written); A2C's greedy policy reaches it,
    deterministically, after 320,000 frames."""
    from sadrl.evaluate import evaluate
    from sadrl.modules.baselines import maintain_policy
    from sadrl.modules.shield import ShieldConfig
    from sadrl.scenarios.building import build_synthetic_set
    from sadrl.scenarios.cache import load_set

    build_synthetic_set(tmp_path / "one", {"A": (1, 1)}, seed=0, stream=None)
    bank = load_set(tmp_path / "one", "train")
    assert evaluate(maintain_policy(), bank).counts["goal_reached"] == 0
    assert evaluate(maintain_policy(), bank, shield=ShieldConfig(enabled=False)).counts["collision"] == 1
    last = train(config(tmp_path, f"scenarios.source={tmp_path / 'one'}", "scenarios.test_split=train",
                        "logger.backend=none", "env.batch_size=128", "collector.frames_per_batch=2048",
                        "collector.total_frames=320000", "eval.interval_frames=1000000",
                        "checkpoint.interval_frames=1000000"))
    assert last["test/share/goal_reached"] == 1.0
    assert last["train/share_goal_reached"] > 0.1  # the sampling policy gets there too, more and more often


@pytest.mark.parametrize("name", ["a2c", "a2c_scratch", "a2c_gpu", "a2c_sweep_local", "a2c_sweep_slurm", "a2c_warm"])
def test_gpu_and_sweep_configs_compose_and_pass_the_key_check(name):
    from hydra import compose, initialize_config_dir

    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig

    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(name, return_hydra_config=True)
    launcher = cfg.hydra.launcher._target_
    assert {"a2c_sweep_local": "JoblibLauncher", "a2c_sweep_slurm": "SlurmLauncher"}.get(name, "BasicLauncher") in launcher
    built = typed(compose_config(name), A2CConfig)  # every key of the A2C schema, every value in range
    if name == "a2c_warm":
        assert built.pretrain.teacher == "rule-based" and built.options.decision_period == 0.1
    if name in ("a2c", "a2c_sweep_local"):  # the teacher, two DAgger rounds, then 200,000 frames of A2C at 0.0001
        assert (built.pretrain.teacher, built.pretrain.dagger_rounds) == ("best-option", 2)
        assert built.collector.total_frames == 200_000 and built.optim.lr == 0.0001
        assert built.options.decision_period == 0.1
        assert built.shield.return_hold == 6.0  # no change back towards the lane just left for 6 s
        assert built.shield.cut_in_horizon == 2.0 and built.env.neighbor_motion  # cut-ins watched 2 s ahead
    if name in ("a2c_scratch", "a2c_gpu", "a2c_sweep_slurm"):  # A2C from scratch at option level, as the paper trains
        assert built.pretrain.teacher == "none" and built.shield.return_hold == 0.0 == built.shield.cut_in_horizon
        assert built.options.decision_period > 0.1 and built.optim.lr == 0.0007


@pytest.mark.slow
def test_a_local_seed_sweep_runs_each_seed(tmp_path):
    import subprocess
    import sys

    args = [sys.executable, "-m", "sadrl.trainers.a2c", "--multirun", "--config-name", "a2c_sweep_local", "seed=0,1",
            "scenarios.source=random", "pretrain.teacher=none", "env.batch_size=16", "env.compile=false", "collector.frames_per_batch=320",
            "collector.total_frames=320", "logger.backend=none", f"checkpoint.path={tmp_path}/a2c-seed${{seed}}.pt",
            f"hydra.sweep.dir={tmp_path}/sweep"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert {load_checkpoint(tmp_path / f"a2c-seed{k}.pt")["frames"] for k in (0, 1)} == {320}


@pytest.mark.slow
def test_a_multirun_makes_one_wandb_run_and_one_checkpoint_folder_per_job(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "WANDB_MODE": "offline", "PYTHONPATH": os.pathsep.join([str(root), os.environ.get(
        "PYTHONPATH", "")])}
    env.pop("WANDB_API_KEY", None)
    args = [sys.executable, "-m", "sadrl.trainers.a2c", "--multirun", "seed=0,1", "scenarios.source=random",
            "pretrain.teacher=none", "env.batch_size=16", "env.compile=false", "collector.frames_per_batch=320", "collector.total_frames=320",
            "logger.video=false", f"hydra.sweep.dir={tmp_path}/sweep"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    # Each job's checkpoint in its own output folder (the relative checkpoints/a2c.pt), the path said.
    for job in (0, 1):
        path = tmp_path / "sweep" / str(job) / "checkpoints" / "a2c.pt"
        assert load_checkpoint(path)["frames"] == 320 and f"checkpoints to {path}" in done.stderr
    assert not (tmp_path / "checkpoints").exists()
    assert load_checkpoint(tmp_path / "sweep/1/checkpoints/a2c.pt")["run"]["name"].startswith("a2c__seed1__")
    # Two wandb runs, one per seed, each with its own config; the upload hint once per run.
    runs = [wandb_run(p) for p in sorted((tmp_path / "runs" / "wandb").glob("offline-run-*"))]
    assert sorted(r["config"]["seed"] for r in runs) == [0, 1]
    assert sorted(r["name"].split("__")[1] for r in runs) == ["seed0", "seed1"]
    assert all(r["group"] == "a2c" and r["job_type"] == "a2c" for r in runs)
    assert all(any(row.get("test/step") == 320 for row in r["rows"]) for r in runs)
    assert done.stderr.count("wandb sync ") == 2


def test_reward_settings_reach_the_training_env_and_frame_counts_are_whole(tmp_path):
    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig
    from sadrl.trainers.setup import scenario_banks, train_env

    run = typed(config(tmp_path, "env.reward.collision=-5", "env.reward.progress=0.01", "collector.total_frames=1e6"),
                A2CConfig)
    env, _ = train_env(run, scenario_banks(run.scenarios)[0], None)
    assert env.base_env.config.reward.collision == -5.0 and env.base_env.config.reward.progress == 0.01
    assert run.collector.total_frames == 1_000_000 and type(run.collector.total_frames) is int


@pytest.mark.parametrize("algo, present, absent", [
    ("a2c", ["hierarchy:", "reward:", "critic_steps:", "total_frames:"], ["buffer:", "clip_epsilon:", "quantiles:"]),
    pytest.param("qrdqn", ["buffer:", "explore:", "quantiles:", "kappa:"], ["hierarchy:", "gae_lambda:", "double_dqn:"],
                 marks=pytest.mark.slow),
])
def test_help_lists_the_keys_of_the_trainer_and_no_groups(algo, present, absent):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", f"sadrl.trainers.{algo}", "--help"], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith(f"python -m sadrl.trainers.{algo} ")
    assert "Configuration groups" not in done.stdout and "experiments" not in done.stdout
    assert all(key in done.stdout for key in present) and not any(key in done.stdout for key in absent)


def test_the_progress_bar_shows_frames_elapsed_and_eta(monkeypatch):
    import io
    import re

    import sadrl.io
    from sadrl.trainers.progress import Progress

    monkeypatch.setattr(sadrl.io, "LOG_REFRESH", (0.0, 0.0))  # a log's bar draws at once, not after a minute
    out = io.StringIO()
    progress = Progress(total=1000, frames=200, stream=out)
    rates = progress.rates(600)
    progress.show({"frames": 600, "train/share_goal_reached": 0.25, "test/share/goal_reached": 0.5})
    progress.close()
    text = out.getvalue()
    assert rates["time/frames_per_s"] > 0 and set(rates) == {"time/frames_per_s", "time/frames_per_s_recent"}
    assert "600/1.00k" in text and re.search(r"\d\d:\d\d<\d\d:\d\d", text)  # elapsed < remaining
    assert "goal (train) 25.0%" in text and "G (test) 50.0%" in text


def test_normalised_advantages_have_mean_0_and_std_1_and_change_the_actors_update(tmp_path):
    from tensordict import TensorDict

    from sadrl.trainers.updates import normalize_advantage

    td = TensorDict({"advantage": torch.tensor([[1.0], [2.0], [3.0], [6.0]])}, batch_size=[4])
    a = normalize_advantage(td)["advantage"][:, 0]
    # mean 3, sample std sqrt(((-2)^2 + 1 + 0 + 9) / 3) = sqrt(14 / 3)
    torch.testing.assert_close(a, (torch.tensor([1.0, 2.0, 3.0, 6.0]) - 3.0) / (14 / 3) ** 0.5)
    one = TensorDict({"advantage": torch.tensor([[0.4]])}, batch_size=[1])
    assert float(normalize_advantage(one)["advantage"]) == pytest.approx(0.4)  # one decision: as it was
    actors = {}
    for on in ("false", "true"):
        (tmp_path / on).mkdir()
        train(config(tmp_path / on, "collector.total_frames=640", "logger.backend=none",
                     f"loss.normalize_advantage={on}"))
        actors[on] = load_checkpoint(tmp_path / on / "a2c.pt")["actor"]
    assert any(not torch.equal(a, b) for a, b in zip(actors["false"].values(), actors["true"].values()))


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
def test_no_entropy_bonus_trains(tmp_path, algo):
    last = train(config(tmp_path, "collector.total_frames=640", "logger.backend=none", "loss.entropy_coeff=0.0",
                        name=algo), algo)
    assert last["frames"] == 640 and "train/loss_objective" in last
    assert last.get("train/loss_entropy", 0.0) == 0.0  # A2CLoss leaves it out, ClipPPOLoss writes 0
