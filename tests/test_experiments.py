"""``sadrl experiment``: a tiny experiment runs, writes its results, and continues instead of repeating."""

import json

import pytest

from sadrl.cli import main
from sadrl.experiments import load_experiment, run_experiment

TINY = """
description: a tiny check
paper: {A2C: "above 95"}
sets:
  one: {sizes: {A: [1, 1]}, seed: 0}
baselines: [maintain]
evaluate:
  the scenario: {set: one, split: train}
runs:
  - label: A2C
    algo: a2c
    seeds: [0, 1]
    overrides: [scenarios.source=@one, scenarios.test_split=train, env.batch_size=16, env.compile=false,
                collector.frames_per_batch=320, collector.total_frames=320, eval.interval_frames=320]
  - label: A2C flat
    algo: a2c
    overrides: [scenarios.source=@one, scenarios.test_split=train, env.batch_size=16, env.compile=false,
                collector.frames_per_batch=320, collector.total_frames=320, eval.interval_frames=320, hierarchy=false]
"""


@pytest.mark.slow
def test_a_tiny_experiment_runs_and_continues(tmp_path, monkeypatch):
    monkeypatch.setenv("SADRL_DATA", str(tmp_path / "data"))
    spec = tmp_path / "tiny.yaml"
    spec.write_text(TINY)
    results = run_experiment(str(spec), out_root=tmp_path / "results", stream=None)
    out = tmp_path / "results" / "tiny"
    assert set(results["runs"]) == {"A2C / seed 0", "A2C / seed 1", "A2C flat / seed 0"}
    run = results["runs"]["A2C / seed 1"]
    assert run["frames"] == 320 and run["eval"]["the scenario"]["scenarios"] == 1 and run["wall_s"] > 0
    assert results["baselines"]["maintain"]["the scenario"]["G"] == 0.0  # a type A scenario: maintain collides
    assert json.loads((out / "results.json").read_text())["runs"].keys() == results["runs"].keys()
    assert (out / "configs" / "a2c-flat-seed0.yaml").read_text().count("hierarchy: false") == 1
    table = (out / "table.md").read_text()
    assert "| A2C | 2 | 320 | " in table and "| maintain |" in table
    # A second call finds every run done with the same config and trains nothing.
    import sadrl.trainers.a2c as a2c

    monkeypatch.setattr(a2c, "main", lambda *a, **k: pytest.fail("trained again"))
    run_experiment(str(spec), out_root=tmp_path / "results", stream=None)


def test_every_shipped_experiment_config_loads_and_a_bad_one_is_named(tmp_path, capsys):
    for name in ("overfitting", "generalisation", "seeds", "ablation_no_hierarchy", "no_synthetic"):
        assert load_experiment(name)["runs"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("runs: []\nevaluate: {}\nepochs: 3\n")
    assert main(["experiment", str(bad), "--out", str(tmp_path)]) == 1
    assert "unknown key(s) ['epochs']" in capsys.readouterr().err
    assert main(["experiment", "nonsense"]) == 1
    assert "experiment 'nonsense'" in capsys.readouterr().err
