"""Trainer commands: a user error is one line on stderr and a non-zero exit, before anything is built."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from sadrl.trainers.checkpoints import save_checkpoint
from sadrl.trainers.compose import typed
from tests.test_trainers import config, train


def check_values(cfg):
    """The config as its schema's frozen dataclasses, whose ``__post_init__`` checks every range."""
    return typed(cfg, OmegaConf.get_type(cfg))

PROG = "sadrl.trainers.a2c"
TINY = ["scenarios.source=random", "pretrain.teacher=none", "env.batch_size=16", "env.compile=false",
        "collector.frames_per_batch=320",
        "collector.total_frames=320", "logger.backend=none"]


def _command(tmp_path, *overrides, env=None):
    """``python -m sadrl.trainers.a2c TINY... OVERRIDES...`` in ``tmp_path``; the finished process."""
    args = [sys.executable, "-m", PROG, *TINY, f"checkpoint.path={tmp_path}/out.pt", f"hydra.run.dir={tmp_path}/hydra",
            *overrides]
    environ = {k: v for k, v in os.environ.items() if k not in ("SADRL_DEBUG", "HYDRA_FULL_ERROR")}
    environ.update(PYTHONPATH=str(Path(__file__).resolve().parents[1]), OMP_NUM_THREADS="1", **(env or {}))
    return subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=environ)


def _truncated(tmp_path):
    path = save_checkpoint(tmp_path / "cut.pt", {"algo": "a2c", "frames": 320, "w": torch.zeros(1000)})
    path.write_bytes(path.read_bytes()[:500])
    return path


CASES = {  # override -> what the one line names
    "resume=/nonexistent.pt": "/nonexistent.pt: no such checkpoint",
    "truncated": "cut.pt: not a readable checkpoint",
    "+foo=1": "unknown key 'foo'",
    "foo=1": "foo",  # Hydra's composition error: the key is not in the config
    "collector.total_frames=abc": "collector.total_frames",
    "collector.total_frames=-5": "collector.total_frames must be >= 1, got -5",
    "seed=abc": "seed",
    "seed=1.5": "seed must be a whole number, got 1.5",
    "logger.backend=bogus": "logger.backend must be wandb, csv or none, got 'bogus'",
    "collector.frames_per_batch=0": "collector.frames_per_batch must be >= 1, got 0",
    "collector.frames_per_batch=100": "collector.frames_per_batch (100) must be a multiple of env.batch_size (16)",
    "env.batch_size=0": "env.batch_size must be >= 1, got 0",
    "device=cuda": "CUDA is not available",
}
#: Run by default: one case of each kind (a composition error, a type, a range, a device, each
#: checkpoint error); the others, each a subprocess of its own, carry the ``slow`` mark (the range
#: checks all run in process in ``test_values_are_checked_for_range``).
DEFAULT_CASES = ("resume=/nonexistent.pt", "truncated", "+foo=1", "seed=1.5", "collector.total_frames=-5", "device=cuda")


@pytest.mark.parametrize("case", [c if c in DEFAULT_CASES else pytest.param(c, marks=pytest.mark.slow) for c in CASES])
def test_a_user_error_is_one_line_and_a_non_zero_exit(tmp_path, case):
    if case == "device=cuda" and torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    override = f"resume={_truncated(tmp_path)}" if case == "truncated" else case
    done = _command(tmp_path, override)
    lines = done.stderr.splitlines()
    assert done.returncode != 0 and len(lines) == 1, done.stderr[-3000:]
    assert lines[0].startswith(f"{PROG}: ") and CASES[case] in lines[0], lines[0]
    assert not (tmp_path / "out.pt").exists()  # nothing written
    if case == "truncated":
        assert len((tmp_path / "cut.pt").read_bytes()) == 500  # nor the checkpoint overwritten


def test_debug_shows_the_traceback(tmp_path):
    done = _command(tmp_path, "seed=1.5", env={"SADRL_DEBUG": "1"})
    assert done.returncode != 0 and "Traceback" in done.stderr and "seed must be a whole number" in done.stderr


@pytest.mark.parametrize("override, message", [
    ("threads=0", "threads must be >= 1"),
    ("options.decision_period=-1.0", "options.decision_period must be >= 0"),
    ("scenarios.source=null", "scenarios.source must be set"),
    ("~scenarios.source", "scenarios.source must be set"),
    ("seed=true", "seed must be a whole number"),
    ("eval.interval_frames=0", "eval.interval_frames must be >= 1"),
    ("device=gpu", "device: not a torch device: 'gpu'"),
])
def test_values_are_checked_for_range(tmp_path, override, message):
    with pytest.raises(ValueError, match=message):
        check_values(config(tmp_path, override))


def test_whole_floats_pass_and_values_are_checked_before_anything_is_built(tmp_path, monkeypatch):
    from sadrl.trainers import a2c

    check_values(config(tmp_path, "collector.total_frames=1e6", "collector.frames_per_batch=3.2e2"))
    check_values(config(tmp_path, "loss.minibatch_size=10", name="ppo"))
    with pytest.raises(ValueError, match="loss.minibatch_size must be >= 1"):
        check_values(config(tmp_path, "loss.minibatch_size=0", name="ppo"))

    def built(*_):
        raise AssertionError("built before the config was checked")

    monkeypatch.setattr(a2c, "scenario_banks", built)
    monkeypatch.setattr(a2c, "resumed", built)
    with pytest.raises(ValueError, match="collector.total_frames"):
        a2c.main(config(tmp_path, "collector.total_frames=0"))


def test_a_checkpoint_of_another_algorithm_is_refused(tmp_path, monkeypatch):
    from sadrl.trainers import a2c

    monkeypatch.setattr(a2c, "scenario_banks", lambda *_: pytest.fail("built before the checkpoint was checked"))
    path = save_checkpoint(tmp_path / "dqn.pt", {"algo": "dqn", "frames": 320})
    with pytest.raises(ValueError, match="dqn.pt: a dqn checkpoint, not a2c"):
        train(config(tmp_path, f"resume={path}"))


def test_wandb_online_without_a_login_falls_back_to_offline(tmp_path, monkeypatch, capsys):
    from sadrl.trainers.config import LoggerBackend, LoggerConfig
    from sadrl.trainers.run_logging import make_logger

    monkeypatch.setenv("WANDB_MODE", "online")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("NETRC", str(tmp_path / "no-netrc"))
    logger = make_logger(LoggerConfig(backend=LoggerBackend.wandb, dir=str(tmp_path), project="p"), "x")
    try:
        ours = [line for line in capsys.readouterr().err.splitlines() if "login" in line]  # wandb adds its own
        assert len(ours) == 1 and "no wandb login" in ours[0] and "offline run under" in ours[0]
        assert logger.offline
    finally:
        logger.experiment.finish()
