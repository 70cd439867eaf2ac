"""The sadrl command: scenario inspection and the benchmark's JSON."""

import json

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
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and lines[1].startswith(f"ERROR {bad}:")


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
    assert "ERROR" in capsys.readouterr().err
