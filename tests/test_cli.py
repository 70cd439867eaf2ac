"""The sadrl command: scenario inspection, the benchmark's JSON, one line per user error."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import sadrl
from sadrl.cli import main

from .test_commonroad_read import MINIMAL


def test_inspect_prints_one_line_per_file_and_fails_on_a_bad_one(tmp_path, capsys):
    good, bad = tmp_path / "good.xml", tmp_path / "bad.xml"
    good.write_text(MINIMAL)
    bad.write_text(MINIMAL.replace("</lanelet>", ""))
    assert main(["scenarios", "inspect", str(good)]) == 0
    out = capsys.readouterr().out
    assert out.strip() == (f"{good}: 2020a, 1 lanelets, 1 vehicles, horizon 1 steps, dt 0.1 s, "
                           "goal: time 10-50, 1 shape(s)")
    assert main(["scenarios", "inspect", str(good), str(bad)]) == 1
    captured = capsys.readouterr()
    assert captured.out.startswith(f"{good}: 2020a") and len(captured.out.splitlines()) == 1
    (line,) = captured.err.splitlines()  # the bad file's errors go to stderr, one line
    assert line.startswith(f"sadrl: {bad}:")


def test_bench_env_writes_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "env", "--batch", "2", "--steps", "5", "--no-compile", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["machine"]["torch"] and data["machine"]["threads"] == 1
    (row,) = data["rows"]
    assert row["B"] == 2 and row["steps"] == 5 and row["env_steps_per_s"] > 0
    assert "env-steps/s" in capsys.readouterr().out


def test_bench_stack_writes_json(tmp_path, capsys):
    out = tmp_path / "s.json"
    args = ["bench", "stack", "--batch", "3", "--steps", "4", "--no-compile", "--policy", "rule", "--json", str(out)]
    assert main(args) == 0
    data = json.loads(out.read_text())
    (row,) = data["rows"]
    assert data["what"] == "stack" and row["policy"] == "rule" and row["B"] == 3 and row["env_steps_per_s"] > 0


def test_render_writes_a_png(tmp_path, capsys):
    good = tmp_path / "good.xml"
    good.write_text(MINIMAL)
    out = tmp_path / "pic.png"
    assert main(["scenarios", "render", str(good), "-o", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    bad = tmp_path / "bad.xml"
    bad.write_text("<commonRoad")
    assert main(["scenarios", "render", str(bad), "-o", str(tmp_path / "no.png")]) == 1
    assert not (tmp_path / "no.png").exists()
    assert capsys.readouterr().err.startswith(f"sadrl: {bad}:")


def test_render_draws_a_later_time_and_replays_a_video(tmp_path, capsys):
    from PIL import Image

    good = tmp_path / "good.xml"
    good.write_text(MINIMAL)
    assert main(["scenarios", "render", str(good), "--at", "0.1", "-o", str(tmp_path / "later.png")]) == 0
    assert main(["scenarios", "render", str(good), "--at", "1e4", "-o", str(tmp_path / "never.png")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--at 10000" in err[0] and "the scenario lasts" in err[0]
    assert not (tmp_path / "never.png").exists()
    assert main(["scenarios", "render", str(good), "--video", "-o", str(tmp_path / "replay.gif")]) == 0
    out = capsys.readouterr().out
    frames = int(out.split("(")[1].split()[0])
    with Image.open(tmp_path / "replay.gif") as im:
        assert im.n_frames == frames > 1


def test_evaluate_baselines_and_a_checkpoint_writes_markdown_and_csv(tmp_path, capsys):
    import sadrl.scenarios.building as ds
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.networks import make_option_actor, make_q_network
    from sadrl.scenarios.builders import random_traffic_bank
    from sadrl.trainers.checkpoints import save_checkpoint

    ds.build_synthetic_set(tmp_path / "set", {"A": (1, 2)}, seed=0, stream=None, workers=1)
    env, _ = make_env(random_traffic_bank(2), batch_size=1)
    actor = make_option_actor(env, hidden=(8,))
    ckpt = save_checkpoint(tmp_path / "a.pt", {"actor": actor.state_dict(), "config": "network:\n  hidden: [8]\n"})
    qnet = make_q_network(env, hidden=(8,), num_outputs_per_option=4)  # a QR-DQN checkpoint
    q_ckpt = save_checkpoint(tmp_path / "q.pt", {"algo": "qrdqn", "qnet": qnet.state_dict(),
                                                 "config": "network:\n  hidden: [8]\n  quantiles: 4\n"})
    out = tmp_path / "report"
    args = ["evaluate", "maintain", "rule-based", str(ckpt), str(q_ckpt), "--sets", str(tmp_path / "set"),
            "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert re.search(r"\| maintain \| set/test/A \| 2 \| (0\.0|50\.0|100\.0) \|", text)  # G of 2 scenarios
    assert "| rule-based | set/test/A | 2 |" in text
    assert f"| {q_ckpt} | set/test/A | 2 |" in text
    rows = (out.with_suffix(".csv")).read_text().splitlines()
    assert rows[0].startswith("policy,set,scenarios,G_percent,goal_reached") and len(rows) == 5
    assert out.with_suffix(".md").exists()
    assert main(["evaluate", "nonsense", "--sets", str(tmp_path / "set"), "--out", str(out)]) == 1
    assert "policy 'nonsense'" in capsys.readouterr().err
    # --reactive reaches the env: the same set with reactive followers, and a count below 0 is refused.
    import sadrl.evaluation_report as report

    seen, evaluate_sets = [], report.evaluate_sets
    def spy(*a, **k):
        seen.append(k["config"].reactive.vehicles)
        return evaluate_sets(*a, **k)
    report.evaluate_sets = spy
    try:
        assert main(["evaluate", "maintain", "--sets", str(tmp_path / "set"), "--out", str(out), "--reactive", "2"]) == 0
    finally:
        report.evaluate_sets = evaluate_sets
    assert seen == [2] and "| maintain | set/test/A | 2 |" in capsys.readouterr().out
    assert main(["evaluate", "maintain", "--reactive", "-1"]) == 2
    assert "argument --reactive: must be at least 0, got -1" in capsys.readouterr().err


def test_evaluation_reports_its_progress_in_episodes(monkeypatch):
    import torch

    import sadrl.io
    from sadrl.evaluate import evaluate
    from sadrl.evaluation_report import evaluate_sets
    from sadrl.modules.baselines import maintain_policy
    from sadrl.scenarios.builders import random_traffic_bank

    from .test_io import _Terminal

    bank = random_traffic_bank(5, horizon=30, seed=2)
    heard = []
    plain = evaluate(maintain_policy(), bank, batch_size=2)
    counted = evaluate(maintain_policy(), bank, batch_size=2, progress=heard.append)
    assert sum(heard) == 5 and len(heard) >= 3  # three batches, each episode heard once
    assert torch.equal(plain.codes, counted.codes) and torch.equal(plain.steps, counted.steps)
    monkeypatch.setattr(sadrl.io, "TERMINAL_REFRESH", (0.0, 0.0))
    terminal = _Terminal()
    evaluate_sets(["maintain", "rule-based"], {"tiny": bank}, stream=terminal)
    last = terminal.getvalue().split("\r")[-1]
    assert last.startswith("evaluating: 100%") and "10/10" in last and "rule-based on tiny" in last


def _one_error_line(capsys):
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sadrl: "), captured.err
    return lines[0]


def test_building_into_a_folder_that_is_not_empty_is_one_line(tmp_path, capsys):
    out = tmp_path / "set"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["scenarios", "build", "A", "--out", str(out), "--train", "1", "--test", "1"]) == 1
    line = _one_error_line(capsys)
    assert str(out) in line and "exists" in line and "--overwrite" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"] and (out / "notes.txt").read_text() == "mine"


def test_rendering_a_missing_file_is_one_line(tmp_path, capsys):
    missing = tmp_path / "missing.xml"
    assert main(["scenarios", "render", str(missing), "-o", str(tmp_path / "x.png")]) == 1
    assert _one_error_line(capsys) == f"sadrl: {missing}: No such file or directory"


@pytest.mark.parametrize("args, option", [
    (["bench", "env", "--batch", "0"], "--batch"),
    (["bench", "env", "--batch", "4", "--steps", "-1"], "--steps"),
    (["bench", "stack", "--threads", "0"], "--threads"),
    (["scenarios", "build", "A", "--train", "-2"], "--train"),
    (["scenarios", "build", "real", "--from", ".", "--test-share", "1.5"], "--test-share"),
    (["bench", "env", "--device", "nonsense"], "--device"),
    (["scenarios", "bild", "A"], "bild"),
])
def test_a_bad_value_on_the_command_line_is_one_line_and_status_2(args, option, capsys):
    assert main(args) == 2
    assert option in _one_error_line(capsys)


def test_evaluating_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    missing = tmp_path / "nowhere.pt"
    assert main(["evaluate", "maintain", str(missing), "--sets", str(tmp_path)]) == 1
    assert _one_error_line(capsys) == f"sadrl: {missing}: no such checkpoint"
    assert main(["evaluate", "maintain", "--sets", str(tmp_path / "noset")]) == 1
    assert str(tmp_path / "noset") in _one_error_line(capsys)


def test_plotting_a_folder_without_runs_is_one_line(tmp_path, capsys):
    assert main(["plot", str(tmp_path), "-o", str(tmp_path / "p.png")]) == 1
    line = _one_error_line(capsys)
    assert str(tmp_path) in line and "share_goal_reached" in line
    assert not (tmp_path / "p.png").exists()


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out == f"sadrl {sadrl.__version__}\n"


def _sadrl(*args, env=None):
    root = Path(__file__).resolve().parents[1]
    environ = {k: v for k, v in os.environ.items() if k != "SADRL_DEBUG"}
    environ["PYTHONPATH"] = os.pathsep.join([str(root), environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "sadrl", *args], capture_output=True, text=True,
                          env={**environ, **(env or {})}, cwd=root, timeout=300)


@pytest.mark.slow
def test_the_command_prints_no_traceback_unless_debugging(tmp_path):
    missing = str(tmp_path / "missing.xml")
    plain = _sadrl("scenarios", "render", missing, "-o", str(tmp_path / "x.png"))
    assert plain.returncode == 1 and plain.stdout == ""
    assert plain.stderr == f"sadrl: {missing}: No such file or directory\n"
    for debugging in (_sadrl("scenarios", "render", missing, "-o", "x.png", env={"SADRL_DEBUG": "1"}),
                      _sadrl("--debug", "scenarios", "render", missing, "-o", "x.png")):
        assert debugging.returncode == 1
        assert "Traceback (most recent call last)" in debugging.stderr and "FileNotFoundError" in debugging.stderr
    usage = _sadrl("bench", "env", "--batch", "0")
    assert usage.returncode == 2 and len(usage.stderr.splitlines()) == 1 and "--batch" in usage.stderr
    version = _sadrl("--version")
    assert version.returncode == 0 and version.stdout == f"sadrl {sadrl.__version__}\n"
