"""``sadrl experiment``: a tiny experiment runs, writes its results, and continues instead of repeating."""

import json

import pytest
import torch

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

    # (in this process: a run in a process of its own would train out of the patch's reach)
    monkeypatch.setattr(a2c, "main", lambda *a, **k: pytest.fail("trained again"))
    run_experiment(str(spec), out_root=tmp_path / "results", stream=None, isolate=False)
    # An evaluation set added since is evaluated on each run's checkpoint, without training again;
    # on one clean commit, the baselines measured before are kept and only the new set's measured.
    import sadrl.experiments as experiments

    monkeypatch.setattr(experiments, "source_commit", lambda: "1" * 40)
    run_experiment(str(spec), out_root=tmp_path / "results", stream=None, isolate=False)
    spec.write_text(TINY.replace("  the scenario: {set: one, split: train}",
                                 "  the scenario: {set: one, split: train}\n  its test: {set: one}"))
    measured, figures = [], experiments._figures
    monkeypatch.setattr(experiments, "_figures", lambda *a: measured.append(a[0]) or figures(*a))
    again = run_experiment(str(spec), out_root=tmp_path / "results", stream=None, isolate=False)
    assert len(measured) == 1 + 3  # maintain on the new set, then the three runs' checkpoints
    assert all(r["eval"]["its test"]["scenarios"] == 1 for r in again["runs"].values())
    assert again["runs"]["A2C / seed 1"]["eval"]["the scenario"] == run["eval"]["the scenario"]
    assert again["baselines"]["maintain"]["the scenario"] == results["baselines"]["maintain"]["the scenario"]
    spec.write_text(TINY)
    # Overrides for every run make another config: the run trains again, with them.
    seen = []

    def capture(cfg):
        seen.append(cfg)
        raise KeyboardInterrupt

    monkeypatch.setattr(a2c, "main", capture)
    with pytest.raises(KeyboardInterrupt):
        run_experiment(str(spec), out_root=tmp_path / "results", stream=None, isolate=False, only=["A2C flat"],
                       overrides=["optim.lr=0.00123"])
    assert len(seen) == 1 and seen[0].optim.lr == 0.00123 and seen[0].hierarchy is False


def test_a_run_trains_from_scratch_unless_it_names_a_config(tmp_path, monkeypatch):
    import sadrl.trainers.a2c as a2c

    monkeypatch.setenv("SADRL_DATA", str(tmp_path / "data"))
    spec = tmp_path / "two.yaml"
    spec.write_text("""
sets:
  one: {sizes: {A: [1, 1]}, seed: 0}
evaluate:
  the scenario: {set: one, split: train}
runs:
  - {label: paper, algo: a2c, overrides: [scenarios.source=@one]}
  - {label: default run, algo: a2c, config: a2c, overrides: [scenarios.source=@one]}
""")
    seen = []

    def capture(cfg):
        seen.append(cfg)
        raise KeyboardInterrupt  # the composed config is all this test needs

    monkeypatch.setattr(a2c, "main", capture)
    for label in ("paper", "default run"):
        with pytest.raises(KeyboardInterrupt):
            run_experiment(str(spec), out_root=tmp_path / "results", stream=None, isolate=False, only=[label])
    assert [cfg.pretrain.teacher for cfg in seen] == ["none", "best-option"]  # a2c_scratch, then a2c.yaml


def test_every_shipped_experiment_config_loads_and_a_bad_one_is_named(tmp_path, capsys):
    for name in ("overfitting", "generalisation", "seeds", "ablation_no_hierarchy"):
        assert load_experiment(name)["runs"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("runs: []\nevaluate: {}\nepochs: 3\n")
    assert main(["experiment", str(bad), "--out", str(tmp_path)]) == 1
    assert "unknown key(s) ['epochs']" in capsys.readouterr().err
    assert main(["experiment", "nonsense"]) == 1
    assert "experiment 'nonsense'" in capsys.readouterr().err
    for entry, message in (("{set: a, reactive: -1}", "evaluate.x.reactive must be a whole number"),
                           ("{set: a, reactiv: 2}", "evaluate.x: unknown key(s) ['reactiv']"),
                           ("{split: test}", "evaluate.x needs a set")):
        bad.write_text(f"runs: []\nevaluate: {{x: {entry}}}\n")
        assert main(["experiment", str(bad), "--out", str(tmp_path)]) == 1
        assert message in capsys.readouterr().err


def test_experiment_all_runs_the_suite_in_order_and_writes_each_table(tmp_path, monkeypatch, capsys):
    import sadrl.experiments as experiments

    assert set(experiments.SUITE) == {p.stem for p in experiments.EXPERIMENTS.glob("*.yaml")}
    ran = []

    def fake_run(name, out_root, only=None, stream=None, overrides=None):
        ran.append((name, only, overrides))
        return {"name": name, "machine": {"cpu": "x", "cores": 2, "torch": "t", "command": f"sadrl experiment {name}"},
                "baselines": {"maintain": {"s": {"G": 0.0, "scenarios": 1, "shares": {"collision": 0.0}}}}, "runs": {}}

    monkeypatch.setattr(experiments, "run_experiment", fake_run)
    assert main(["experiment", "all", "--out", str(tmp_path), "--only", "A2C", "--override", "device=cpu"]) == 0
    assert ran == [(name, ["A2C"], ["device=cpu"]) for name in experiments.SUITE]
    assert all((tmp_path / name / "table.md").is_file() for name in experiments.SUITE)
    assert capsys.readouterr().out.count("| maintain |") == 2 * len(experiments.SUITE)  # G and collisions


def test_jobs_of_one_experiment_keep_each_others_runs(tmp_path):
    from sadrl.experiments import merge_results

    path = tmp_path / "results.json"
    merge_results(path, {"name": "x", "runs": {"A / seed 0": {"G": 1}}})  # one job's run
    mine = {"name": "x", "runs": {"B / seed 0": {"G": 2}, "A / seed 0": {"G": 3}}}  # another job, later
    merge_results(path, mine)
    on_disk = json.loads(path.read_text())["runs"]
    assert on_disk == {"A / seed 0": {"G": 3}, "B / seed 0": {"G": 2}} and mine["runs"] == on_disk
    merge_results(path, {"name": "x", "runs": {"C / seed 1": {"G": 4}}})
    assert set(json.loads(path.read_text())["runs"]) == {"A / seed 0", "B / seed 0", "C / seed 1"}


def test_an_experiment_takes_set_folders_and_recordings_and_records_its_commit(tmp_path, monkeypatch, capsys):
    from sadrl.experiments import source_commit
    from sadrl.scenarios.building import build_synthetic_set

    from .test_commonroad_read import SHARED

    recordings = SHARED / "commonroad"
    if not recordings.is_dir():
        pytest.skip(f"{recordings} is absent: no shared CommonRoad recordings")
    monkeypatch.setenv("SADRL_DATA", str(tmp_path / "data"))
    build_synthetic_set(tmp_path / "mine", {"B": (0, 1)}, seed=3, stream=None, workers=1)
    chosen = tmp_path / "recordings"
    chosen.mkdir()
    for name in ("DEU_AachenBrand-1_43225_T-300.cr.xml", "DEU_LocationALower43-1_431805_T-1880.cr.xml"):
        (chosen / name).symlink_to(recordings / name)
    spec = tmp_path / "folders.yaml"
    spec.write_text(f"""
sets:
  mine: {{path: {tmp_path / 'mine'}}}
  real: {{from: {chosen}, max_speed_change: 8, test_share: 0.5}}
baselines: [maintain]
evaluate:
  B: {{set: mine}}
  real-road: {{set: real}}
  real-road, reactive: {{set: real, reactive: 3}}
runs: []
""")
    import sadrl.evaluate

    seen, evaluate = [], sadrl.evaluate.evaluate
    monkeypatch.setattr(sadrl.evaluate, "evaluate", lambda *a, **k: seen.append(k["config"]) or evaluate(*a, **k))
    results = run_experiment(str(spec), out_root=tmp_path / "results", stream=None)
    assert [c.reactive.vehicles for c in seen] == [0, 0, 3]  # each set's env, in order
    figures = results["baselines"]["maintain"]
    assert figures["real-road, reactive"]["scenarios"] == figures["real-road"]["scenarios"]
    assert all(0.0 <= f["at_fault"] <= f["shares"]["collision"] for f in figures.values())
    assert results["baselines"]["maintain"]["B"]["scenarios"] == 1
    from sadrl.experiments import set_folder_of

    spec_of_real = {"from": str(chosen), "max_speed_change": 8, "test_share": 0.5}
    real = json.loads((set_folder_of("real", spec_of_real) / "manifest.json").read_text())
    # Another spec under the same name would be another folder; the same spec the same one.
    assert set_folder_of("real", {**spec_of_real, "test_share": 0.3}) != set_folder_of("real", spec_of_real)
    assert set_folder_of("real", dict(reversed(spec_of_real.items()))) == set_folder_of("real", spec_of_real)
    assert real["kind"] == "real-road" and real["max_speed_change"] == 8
    assert results["baselines"]["maintain"]["real-road"]["scenarios"] == real["splits"]["test"]["real"]["count"] > 0
    assert results["baselines_commit"] == source_commit()
    commit = source_commit()
    assert commit is None or len(commit.split("+")[0]) == 40
    # A folder that is no set stops the command with one line naming the key.
    spec.write_text(spec.read_text().replace(str(tmp_path / "mine"), str(tmp_path / "nothing")))
    capsys.readouterr()  # what the builds said (a recording read at its true time step)
    assert main(["experiment", str(spec), "--out", str(tmp_path / "results")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sets.mine.path:" in err and "not a scenario set folder" in err


def test_wilson_interval_is_the_hand_computation():
    from sadrl.experiments import wilson_interval

    # 8 of 10, z = 1.96: centre (0.8 + 0.19208) / 1.38416, half 1.96 sqrt(0.016 + 0.009604) / 1.38416
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.71674 - 0.22658, abs=1e-4) and hi == pytest.approx(0.71674 + 0.22658, abs=1e-4)
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == 1.0 and wilson_interval(0, 0) == (0, 1)


def test_the_table_gives_collisions_at_fault_and_the_interval_of_g(tmp_path):
    from sadrl.experiments import write_table

    fig = lambda g, coll, fault: {"scenarios": 10, "G": g, "shares": {"collision": coll}, "at_fault": fault}  # noqa: E731
    results = {"machine": {"cpu": "x", "cores": 2, "torch": "t", "command": "c"},
               "baselines": {"maintain": {"A": fig(0.0, 1.0, 0.0)}},
               "runs": {f"P / seed {k}": {"label": "P", "seed": k, "frames": 1, "wall_s": 60.0, "train_shares": {},
                                          "eval": {"A": fig(g, c, f)}}
                        for k, (g, c, f) in enumerate([(80.0, 0.2, 0.1), (90.0, 0.0, 0.0)])}}
    text = write_table(results, tmp_path / "t.md").read_text()
    assert "| maintain | 100.0 (0.0) | 0-28 |" in text
    lo, hi = wilson_interval_pct(17, 20)
    assert f"| P | 10.0 (5.0) | {lo}-{hi} |" in text  # 17 goals in 20 episodes


def wilson_interval_pct(k, n):
    from sadrl.experiments import wilson_interval

    return tuple(f"{100 * v:.0f}" for v in wilson_interval(k, n))


def test_a_union_set_trains_on_the_types_of_its_members_and_refuses_overlaps(tmp_path, monkeypatch):
    from sadrl.experiments import _set_folder
    from sadrl.scenarios.cache import load_set, split_kinds

    monkeypatch.setenv("SADRL_DATA", str(tmp_path / "data"))
    sets = {"a": {"sizes": {"A": [1, 0]}, "seed": 0}, "b": {"sizes": {"B": [2, 1]}, "seed": 0},
            "both": {"union": ["a", "b"]}, "twice": {"union": ["a", "a2"]}, "a2": {"sizes": {"A": [1, 0]}, "seed": 1},
            "stranger": {"union": ["a", "nowhere"]}}
    both = _set_folder("both", sets["both"], sets)
    members = {k: load_set(_set_folder(k, sets[k], sets), "train") for k in ("a", "b")}
    train = load_set(both, "train")
    assert split_kinds(both, "train") == ["A", "B", "B"]
    assert torch.equal(train.ego_v, torch.cat([members["a"].ego_v, members["b"].ego_v]))
    assert load_set(both, "test").batch_size[0] == 1  # b's test scenario
    assert _set_folder("both", sets["both"], sets) == both  # built once, found again
    with pytest.raises(ValueError, match="both hold A scenarios in train"):
        _set_folder("twice", sets["twice"], sets)
    with pytest.raises(ValueError, match="sets.stranger.union"):
        _set_folder("stranger", sets["stranger"], sets)
