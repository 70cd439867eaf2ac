"""Scenario sets: build (atomic, deterministic, counted), load through the cache, real-road extraction."""

import io
import json
import shutil
from unittest import mock

import pytest
import torch

import sadrl.scenarios.building as ds
import sadrl.scenarios.cache as cache
import sadrl.scenarios.parts as parts_module
import sadrl.scenarios.selection as selection
from sadrl.cli import main
from sadrl.envs.metrics import Termination
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.commonroad_files import commonroad_files
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_write import commonroad_xml
from sadrl.scenarios.from_commonroad import scenario_from_commonroad
from sadrl.scenarios.synthetic import generate
from sadrl.scenarios.to_commonroad import commonroad_from_scenario
from sadrl.scenarios.verify import maintain_outcomes

from .test_commonroad_read import SHARED, needs_shared
from .test_io import mode, umask

TINY = {"A": (2, 1), "B": (2, 1), "cutout": (2, 1)}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("sets") / "tiny"
    # In worker processes, each scenario written by a task of its own (the parts' files numbered
    # from where each task starts), under the usual umask (test_a_set_follows_the_umask).
    with umask(0o022), mock.patch.object(parts_module, "WRITE_CHUNK", 1):
        return out, ds.build_synthetic_set(out, TINY, seed=3, stream=None, workers=2)


def test_build_writes_splits_manifest_and_nothing_else(built):
    out, manifest = built
    assert json.loads((out / "manifest.json").read_text()) == manifest
    for split, col in (("train", 0), ("test", 1)):
        for kind, (n_train, n_test) in TINY.items():
            files = commonroad_files(out / split / kind)
            assert len(files) == (n_train, n_test)[col] == manifest["splits"][split][kind]["count"]
            assert all(f.name.endswith(".xml.gz") and f.read_bytes()[:2] == b"\x1f\x8b" for f in files)
            assert max(f.stat().st_size for f in files) < 200_000  # plain XML: 1 to 1.7 MB
            stats = manifest["splits"][split][kind]
            assert stats["generated"] >= stats["count"] + stats["infeasible"]
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]
    assert manifest["config"]["lane_width"] == [3.5, 3.75] and manifest["seed"] == 3


def test_a_set_follows_the_umask(built):
    """Built under umask 022 (in worker processes too), the set is readable by all, as other files are."""
    out, _ = built
    files = [p for p in out.rglob("*") if p.is_file()]
    folders = [out, *(p for p in out.rglob("*") if p.is_dir())]
    assert {p.name for p in files} >= {"manifest.json", ".bank-A-B-cutout.pt.gz", "A_00000.xml.gz"}
    assert {mode(p) for p in files} == {0o644} and {mode(p) for p in folders} == {0o755}


def test_a_later_build_in_the_same_process_follows_the_umask_of_its_time(built, tmp_path):
    """The fixture's build ran worker processes under umask 022; one under 077 afterwards, in the
    same process, writes its scenario files in its own workers with 077's modes."""
    out = tmp_path / "private"
    with umask(0o077):
        ds.build_synthetic_set(out, {"A": (1, 1)}, seed=3, stream=None, workers=2)
    assert {mode(p) for p in out.rglob("*.xml.gz")} == {0o600}


@pytest.mark.slow
def test_the_same_seed_builds_the_same_files(built, tmp_path):
    out, _ = built
    again = tmp_path / "again"
    ds.build_synthetic_set(again, TINY, seed=3, stream=None, workers=1)  # the fixture ran worker processes
    files = commonroad_files(out, "*/*/*")
    assert len(files) == 9
    for f in files:
        assert (again / f.relative_to(out)).read_bytes() == f.read_bytes()
    for split in ("train", "test"):  # the caches written by the build hold what loading the files gives
        cached = cache.load_set(again, split)
        fresh = make_bank([scenario_from_commonroad(read_commonroad(f)) for f in commonroad_files(again / split, "*/*")])
        assert torch.equal(cached.veh_x, fresh.veh_x) and torch.equal(cached.lane_xy, fresh.lane_xy)


def test_the_bank_cache_of_a_build_holds_what_its_files_give(built):
    """The build writes each split's cache from the scenarios it wrote, not from parsing its files:
    every field of the cached bank equals the bank read from the files."""
    out, _ = built
    for split in ("train", "test"):
        cached = cache.load_set(out, split)
        files = commonroad_files(out / split, "*/*")
        fresh = make_bank([scenario_from_commonroad(read_commonroad(f)) for f in files]).validate()
        assert cached.batch_size == fresh.batch_size == torch.Size([len(files)])
        for name in cached.to_dict():
            a, b = getattr(cached, name), getattr(fresh, name)
            assert a.dtype == b.dtype and torch.equal(a, b), name


@pytest.mark.slow
def test_a_failing_worker_names_its_part(tmp_path):
    parts = [parts_module.Part(str(tmp_path / kind), "train", kind, 1, 0, 0, 0, ds.SyntheticConfig(), True, False)
             for kind in ("A", "nonsense")]
    with pytest.raises(RuntimeError, match="building train/nonsense failed in a worker: ValueError"):
        parts_module.run_parts(parts, workers=2, stream=None)


def test_load_uses_the_cache_until_a_file_changes(built, monkeypatch):
    out, _ = built
    bank = cache.load_set(out, "train")
    assert bank.batch_size[0] == 6
    calls = []
    real = cache.read_commonroad
    monkeypatch.setattr(cache, "read_commonroad", lambda p: calls.append(p) or real(p))
    again = cache.load_set(out, "train")
    assert calls == [] and torch.equal(again.veh_x, bank.veh_x)
    f = commonroad_files(out / "train" / "A")[0]
    f.write_bytes(f.read_bytes())  # same content, new modification time: the cache must not be trusted
    cache.load_set(out, "train")
    assert len(calls) == 6


def test_a_corrupt_cache_is_rebuilt(built):
    out, _ = built
    cache.load_set(out, "test", kinds=["B"])
    (out / "test" / ".bank-B.pt.gz").write_bytes(b"not a checkpoint")
    assert cache.load_set(out, "test", kinds=["B"]).batch_size[0] == 1


def test_an_interrupted_build_leaves_nothing_that_looks_whole(tmp_path, monkeypatch):
    def boom(folder, prefix, scenarios, first=0):
        raise KeyboardInterrupt

    monkeypatch.setattr(parts_module, "write_scenarios", boom)
    with pytest.raises(KeyboardInterrupt):
        ds.build_synthetic_set(tmp_path / "broken", {"A": (1, 1)}, stream=None, workers=1)
    assert [p.name for p in tmp_path.iterdir()] == [".broken.partial"]  # hidden, without a manifest: to resume from
    assert not (tmp_path / ".broken.partial" / "manifest.json").exists()


def _files(folder):
    """The set's files and their bytes, but the bank caches (they record the files' times)."""
    return {str(f.relative_to(folder)): f.read_bytes() for f in sorted(folder.rglob("*"))
            if f.is_file() and not f.name.startswith(".bank-")}


def test_an_interrupted_build_continues_with_the_parts_it_finished(tmp_path, monkeypatch):
    sizes = {"A": (1, 1)}  # two parts: train/A, test/A
    whole = ds.build_synthetic_set(tmp_path / "whole", sizes, seed=5, stream=None, workers=1)
    real_build = parts_module.build_part
    built = []

    def dies_at_the_test_split(part, report=None):
        built.append(part.split)
        if part.split == "test":
            raise KeyboardInterrupt
        return real_build(part, report)

    monkeypatch.setattr(parts_module, "build_part", dies_at_the_test_split)
    with pytest.raises(KeyboardInterrupt):
        ds.build_synthetic_set(tmp_path / "set", sizes, seed=5, stream=None, workers=1)
    assert built == ["train", "test"]
    assert not (tmp_path / "set").exists() and (tmp_path / ".set.partial").is_dir()
    monkeypatch.setattr(parts_module, "build_part", lambda part, report=None: built.append(part.split) or real_build(part, report))
    built.clear()
    said = io.StringIO()
    resumed = ds.build_synthetic_set(tmp_path / "set", sizes, seed=5, stream=said, workers=1)
    assert built == ["test"] and "continuing an interrupted build (1 of 2 parts done)" in said.getvalue()
    assert resumed == whole and _files(tmp_path / "set") == _files(tmp_path / "whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set", "whole"]  # no partial folder, no lock left
    monkeypatch.setattr(cache, "read_commonroad", None)  # the banks come from the caches, not from the files
    for split in ("train", "test"):
        a, b = cache.load_set(tmp_path / "set", split), cache.load_set(tmp_path / "whole", split)
        assert all(torch.equal(a.get(k), b.get(k)) for k in a.to_dict())


def test_a_build_with_other_arguments_starts_afresh(tmp_path):
    from sadrl.scenarios.staging import Staging

    with pytest.raises(KeyboardInterrupt):
        with Staging(tmp_path / "set", overwrite=False, resume_key={"seed": 5}) as stage:
            (stage / "train").mkdir()
            raise KeyboardInterrupt
    staging = Staging(tmp_path / "set", overwrite=False, resume_key={"seed": 5})
    staging.mark_done("train-A", {"count": 1})
    staging.abort()  # interrupted again, with a part done
    same = Staging(tmp_path / "set", overwrite=False, resume_key={"seed": 5})
    assert same.resumed and same.done_parts() == {"train-A": {"count": 1}} and (same.path / "train").is_dir()
    same.abort()
    other = Staging(tmp_path / "set", overwrite=False, resume_key={"seed": 6})
    assert not other.resumed and other.done_parts() == {} and not (other.path / "train").exists()
    other.abort()


def test_a_second_build_of_the_same_set_stops_while_one_runs(tmp_path):
    from sadrl.scenarios.staging import Staging

    with Staging(tmp_path / "set", overwrite=False, resume_key={"k": 1}):
        with pytest.raises(FileExistsError, match="another build of it is running"):
            Staging(tmp_path / "set", overwrite=False, resume_key={"k": 1})
    assert (tmp_path / "set").is_dir() and not (tmp_path / ".set.partial.lock").exists()


def test_an_existing_set_is_kept_unless_overwritten(built):
    out, _ = built
    with pytest.raises(FileExistsError, match="exists"):
        ds.build_synthetic_set(out, TINY, seed=3, stream=None)


def test_a_set_may_go_into_an_empty_folder(tmp_path):
    (tmp_path / "set").mkdir()
    with ds._Staging(tmp_path / "set", overwrite=False) as stage:
        (stage / "manifest.json").write_text("{}")
    assert [p.name for p in tmp_path.iterdir()] == ["set"] and (tmp_path / "set" / "manifest.json").exists()
    with pytest.raises(FileExistsError, match="exists"):
        ds._Staging(tmp_path / "set", overwrite=False)


def test_synthetic_scenarios_survive_the_xml_round_trip(tmp_path):
    gen = torch.Generator().manual_seed(11)
    originals = [generate(kind, gen) for kind in ("A", "B", "cutout") for _ in range(2)]
    back = []
    for i, sc in enumerate(originals):
        f = tmp_path / f"{i}.xml"
        f.write_bytes(commonroad_xml(commonroad_from_scenario(sc)))
        back.append(scenario_from_commonroad(read_commonroad(f), dt=sc.dt))
    for a, b in zip(originals, back):
        assert a.ego == pytest.approx(b.ego) and a.horizon == b.horizon
        assert a.goal_s == pytest.approx(b.goal_s, abs=1e-6) and a.goal_time == pytest.approx(b.goal_time)
        for ta, tb in zip(a.tracks, b.tracks):
            assert ta.start == tb.start and torch.allclose(ta.x, tb.x) and torch.allclose(ta.yaw, tb.yaw)
    assert maintain_outcomes(make_bank(originals)).tolist() == maintain_outcomes(make_bank(back)).tolist()


@needs_shared
def test_real_road_set_splits_by_recording(tmp_path):
    files = [SHARED / "commonroad" / f for f in ("DEU_LocationALower43-1_431805_T-1880.cr.xml",
                                                  "DEU_LocationAUpper36-1_365865_T-5940.cr.xml")]
    manifest = ds.build_real_road_set(tmp_path / "real", files, test_share=0.5, seed=0, stream=None)
    train, test = (set(manifest["splits"][s]["real"]["recordings"]) for s in ("train", "test"))
    assert train and test and not train & test and train | test == {f.name for f in files}
    bank = cache.load_set(tmp_path / "real", "test")
    assert bank.batch_size[0] == manifest["splits"]["test"]["real"]["count"] > 0
    shares = manifest["splits"]["test"]["real"]["maintain_shares"]
    assert sum(shares.values()) == pytest.approx(1.0) and shares["offroad"] == 0.0  # keep lane follows the road
    per = manifest["splits"]["test"]["real"]["per_recording"]
    assert sum(r["egos"] for r in per.values()) == bank.batch_size[0]


@needs_shared
def test_real_road_egos_of_near_constant_speed(tmp_path):
    """The free-flow filter keeps only egos whose recorded speed varies within the bound."""
    from sadrl.scenarios.commonroad_read import read_commonroad as read
    from sadrl.scenarios.from_commonroad import extract_ego_scenarios, time_step_of

    recording = read(SHARED / "commonroad" / "DEU_LocationAUpper26-1_26752_T-827.cr.xml")
    every = extract_ego_scenarios(recording)
    steady = extract_ego_scenarios(recording, max_speed_change=2.0)
    ranges = [float(ob.v.max() - ob.v.min()) for ob in recording.obstacles
              if ob.role == "dynamic" and (ob.time[-1] - ob.time[0]) * time_step_of(recording) >= 5.0]
    assert len(every) == len(ranges) and len(steady) == sum(r <= 2.0 for r in ranges)
    assert 0 < len(steady) < len(every)
    starts = {(round(sc.ego[0], 6), round(sc.ego[1], 6)) for sc in every}
    assert all((round(sc.ego[0], 6), round(sc.ego[1], 6)) in starts for sc in steady)


SMALL = ("DEU_AachenBrand-1_43225_T-300.cr.xml", "DEU_LocationALower43-1_431805_T-1880.cr.xml")


@pytest.fixture
def recordings_with_a_broken_one(tmp_path):
    """A folder of two shared recordings (copied) and a truncated third."""
    if not SHARED.is_dir():
        pytest.skip(f"no shared scenarios at {SHARED}")
    folder = tmp_path / "recordings"
    folder.mkdir()
    for name in SMALL:
        shutil.copyfile(SHARED / "commonroad" / name, folder / name)
    data = (folder / SMALL[0]).read_bytes()
    (folder / "DEU_Truncated-1_1_T-1.xml").write_bytes(data[: len(data) // 2])
    return folder


def test_a_recording_that_does_not_read_is_skipped_and_named(recordings_with_a_broken_one, tmp_path, capsys):
    from sadrl.io import STDERR
    from sadrl.scenarios.commonroad_types import CommonRoadError

    folder = recordings_with_a_broken_one
    broken = folder / "DEU_Truncated-1_1_T-1.xml"
    manifest = ds.build_real_road_set(tmp_path / "real", sorted(folder.glob("*.xml")), test_share=0.5, seed=0,
                                      stream=STDERR)
    (skip,) = manifest["skipped"]
    assert skip["file"] == broken.name and skip["error"].startswith(f"{broken}:") and "malformed XML" in skip["error"]
    lines = [line for line in capsys.readouterr().err.split("\n") if "skipped" in line]
    assert lines == [f"sadrl: skipped {skip['error']}"]
    # the others are split as if the broken one were not there
    alone = ds.build_real_road_set(tmp_path / "alone", [folder / n for n in SMALL], test_share=0.5, seed=0, stream=None)
    assert manifest["splits"] == alone["splits"] and alone["skipped"] == []
    assert json.loads((tmp_path / "real" / "manifest.json").read_text())["skipped"] == [skip]
    assert cache.load_set(tmp_path / "real", "train").batch_size[0] == manifest["splits"]["train"]["real"]["count"] > 0

    with pytest.raises(CommonRoadError, match="malformed XML"):
        ds.build_real_road_set(tmp_path / "strict", sorted(folder.glob("*.xml")), stream=None, strict=True)
    assert not (tmp_path / "strict").exists() and not list(tmp_path.glob(".strict*"))
    with pytest.raises(ValueError, match="none of the 1 recording"):
        ds.build_real_road_set(tmp_path / "none", [broken], stream=None)


def test_cli_build_from_a_folder_skips_or_with_strict_stops(recordings_with_a_broken_one, tmp_path, capsys):
    folder = recordings_with_a_broken_one
    broken = folder / "DEU_Truncated-1_1_T-1.xml"
    assert main(["scenarios", "build", "real", "--from", str(folder), "--out", str(tmp_path / "real"),
                 "--test-share", "0.5"]) == 0
    captured = capsys.readouterr()
    (line,) = [line for line in captured.err.split("\n") if "skipped" in line]
    assert line.startswith(f"sadrl: skipped {broken}:") and "malformed XML" in line
    assert "real/train/real:" in captured.out
    assert main(["scenarios", "build", "real", "--from", str(folder), "--out", str(tmp_path / "strict"),
                 "--strict"]) == 1
    err = capsys.readouterr().err
    (line,) = [line for line in err.split("\n") if line.startswith("sadrl:")]
    assert line.startswith(f"sadrl: {broken}:") and "malformed XML" in line and err.endswith(line + "\n")
    assert not (tmp_path / "strict").exists()


@pytest.mark.slow
def test_cli_build_and_the_default_set(tmp_path, monkeypatch, capsys):
    assert main(["scenarios", "build", "A", "--out", str(tmp_path / "a"), "--train", "1", "--test", "1"]) == 0
    assert "a/train/A: 1 scenarios" in capsys.readouterr().out
    assert main(["scenarios", "build", "nonsense"]) == 1
    monkeypatch.setenv("SADRL_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(ds, "DEFAULT_SIZES", {"A": (1, 1)})
    folder = ds.ensure_default_set(stream=None)
    assert folder == tmp_path / "data" / "default-v6" and (folder / "manifest.json").exists()
    assert ds.ensure_default_set(stream=None) == folder  # built once
    assert ds.built_by_this_selection(folder)  # its manifest records the selection that built it


def test_a_default_set_built_by_another_selection_is_built_again(tmp_path, monkeypatch):
    import io
    import json

    from sadrl.modules.shield import ShieldConfig
    from sadrl.scenarios import selection

    monkeypatch.setenv("SADRL_DATA", str(tmp_path))
    builds = []
    monkeypatch.setattr(ds, "build_synthetic_set", lambda folder, *a, **k: builds.append(folder) or (
        folder.mkdir(parents=True, exist_ok=True),
        (folder / "manifest.json").write_text(json.dumps({"selection": selection.selection_fingerprint()}))))
    folder = ds.ensure_default_set(stream=None)
    assert builds == [folder] and ds.ensure_default_set(stream=None) == folder and len(builds) == 1
    # The generators', the shield's or the selection's code changes: the old set no longer counts.
    monkeypatch.setattr(selection, "SELECTION_VERSION", selection.SELECTION_VERSION + 1)
    assert not ds.built_by_this_selection(folder)
    err = io.StringIO()
    assert ds.ensure_default_set(stream=err) == folder and len(builds) == 2
    assert err.getvalue() == f"sadrl: {folder}: built by another version of the scenario selection; building it again\n"
    (folder / "manifest.json").write_text("{not json")
    assert not ds.built_by_this_selection(folder)
    # Another default of the shield is another selection too.
    before = selection.selection_fingerprint()
    monkeypatch.setattr(selection, "ShieldConfig", lambda: ShieldConfig(lead_decel=0.0))
    assert selection.selection_fingerprint() != before


@pytest.mark.slow
def test_a_naturalistic_part_builds_and_counts_easy_ones(tmp_path):
    manifest = ds.build_synthetic_set(tmp_path / "nat", {"naturalistic": (2, 1)}, seed=0, stream=None)
    stats = manifest["splits"]["train"]["naturalistic"]
    assert stats["count"] == 2 and stats["easy"] >= 0 and stats["unsolvable"] == 0
    assert cache.load_set(tmp_path / "nat", "train").batch_size[0] == 2
    assert set(ds.DEFAULT_SIZES) == {"A", "B", "cutout", "naturalistic"}


@pytest.mark.slow
def test_a_wes_set_holds_easy_scenarios_at_the_stated_share(tmp_path):
    from sadrl.scenarios.building import build_synthetic_set
    from sadrl.scenarios.cache import load_set
    from sadrl.scenarios.verify import maintain_outcomes

    manifest = build_synthetic_set(tmp_path / "wes", {"A": (4, 2)}, seed=3, easy_share=0.5, stream=None)
    assert manifest["easy_share"] == 0.5
    st = manifest["splits"]["train"]["A"]
    assert st["count"] == 4 and st["easy_included"] == 2 and st["easy_drafts"]["generated"] >= 2
    codes = maintain_outcomes(load_set(tmp_path / "wes", "train"))
    assert int((codes == int(Termination.GOAL_REACHED)).sum()) == 2  # exactly the easy share
    with pytest.raises(ValueError, match="easy_share"):
        build_synthetic_set(tmp_path / "bad", {"A": (1, 1)}, easy_share=1.5, stream=None)


def test_a_lane_change_only_scenario_needs_6_5_s_before_the_maintain_collision(monkeypatch):
    # Stand-ins for the drafts and their checks, told apart by the horizon: "maintain" collides
    # after `crash` steps of 0.1 s; `in_lane`: braking in the lane solves it too.
    from types import SimpleNamespace

    from sadrl.scenarios.search import PLANS

    from .scenarios import free_road_goal

    cases = {101: dict(crash=64, in_lane=False, solvable=True),   # 6.4 s, only a lane change: dropped
             102: dict(crash=66, in_lane=False, solvable=True),   # 6.6 s: kept
             103: dict(crash=30, in_lane=True, solvable=True),    # braking solves it: kept however soon
             104: dict(crash=70, in_lane=False, solvable=False)}  # nothing solves it: dropped
    drafts = iter([free_road_goal(horizon=h) for _ in range(10) for h in cases])
    in_lane = torch.tensor([p.lane == 0 for p in PLANS])
    lane_changes_tried = []

    def feasible_drafts(draw, count, stats, check_start=True):
        batch = [draw() for _ in range(count)]
        stats["generated"] += count
        return batch, batch, torch.ones(count, dtype=torch.bool)

    def outcomes(batch, with_steps=False, shielded=False):
        codes = torch.full((len(batch),), int(Termination.COLLISION))
        return (codes, torch.tensor([cases[sc.horizon]["crash"] for sc in batch])) if with_steps else codes

    def search(batch, allowed, finish=None):
        lane_changes_tried.extend((sc.horizon, bool(a[~in_lane].any())) for sc, a in zip(batch, allowed))
        return SimpleNamespace(solvable=torch.tensor([cases[sc.horizon]["solvable"] for sc in batch]),
                               solvable_in_lane=torch.tensor([cases[sc.horizon]["in_lane"] for sc in batch]),
                               success=torch.zeros(len(batch), len(PLANS), dtype=torch.bool))  # maintain: no goal

    monkeypatch.setattr(selection, "generate", lambda kind, gen, config: next(drafts))
    monkeypatch.setattr(selection, "feasible_drafts", feasible_drafts)
    monkeypatch.setattr(selection, "maintain_outcomes", outcomes)
    monkeypatch.setattr(selection, "search", search)
    monkeypatch.setattr(selection, "_drafts_wanted", lambda kind, missing, passed, stats: 10 if missing == 3 else 8)
    assert selection.MIN_REACTION == 6.5
    # One batch of 10 drafts (cases in turn): 3 accepted, the others counted by reason.
    accepted, stats = selection.select_scenarios("A", 3, torch.Generator(), None, exclude_easy=True)
    assert [sc.horizon for sc in accepted] == [102, 103, 102]
    assert stats["too_little_time"] == 3 and stats["unsolvable"] == 2 and stats["generated"] == 10
    # Lane changes are searched only where they could count: not where maintain collides within 6.5 s.
    assert dict(lane_changes_tried) == {101: False, 102: True, 103: False, 104: True}
    # The next 8 drafts, with a longer reaction time: 6.6 s is too little now.
    accepted, stats = selection.select_scenarios("A", 2, torch.Generator(), None, exclude_easy=True, min_reaction=6.7)
    assert [sc.horizon for sc in accepted] == [103, 103] and stats["too_little_time"] == 4


def test_the_bank_cache_is_compressed_and_one_that_inflates_too_far_is_rebuilt(built, monkeypatch):
    out, _ = built
    first = cache.load_set(out, "test", kinds=["B"])
    path = out / "test" / ".bank-B.pt.gz"
    assert path.read_bytes()[:2] == b"\x1f\x8b" and not (out / "test" / ".bank-B.pt").exists()
    monkeypatch.setattr(cache, "MAX_INFLATION", 1)  # any real cache inflates more than 1x
    rebuilt = []
    monkeypatch.setattr(cache, "make_bank", lambda scenarios: rebuilt.append(1) or make_bank(scenarios))
    again = cache.load_set(out, "test", kinds=["B"])
    assert rebuilt and torch.equal(again.veh_x, first.veh_x)


def test_a_draft_that_maintain_solves_under_the_shield_is_easy():
    """The "maintain" baseline runs under the shield, which brakes where keeping the speed would
    collide: a draft it solves (run as the baseline is, by :func:`maintain_outcomes`) is easy,
    though keeping lane and speed alone collides there."""
    from sadrl.scenarios.synthetic import SyntheticConfig
    from sadrl.scenarios.verify import feasibility_problems

    gen = torch.Generator().manual_seed(5)
    drafts = [d for d in (generate("B", gen, SyntheticConfig()) for _ in range(12)) if not feasibility_problems(d)]
    bank = make_bank(drafts).validate()
    goal = int(Termination.GOAL_REACHED)
    plain, shielded = maintain_outcomes(bank) == goal, maintain_outcomes(bank, shielded=True) == goal
    assert (shielded & ~plain).any()  # drafts the shield makes maintain solve
    dt = torch.tensor([d.dt for d in drafts], dtype=torch.float64)
    verdicts, easy = selection.critical_verdicts(bank, dt)
    assert [v == "easy" for v in verdicts] == (plain | shielded).tolist() == easy.tolist()
    verdicts, easy = selection.critical_verdicts(bank, dt, exclude_easy=False)
    assert "easy" not in verdicts and easy.tolist() == plain.tolist()


@pytest.mark.parametrize("kind", ["A", "B", "cutout"])
def test_maintain_under_the_shield_is_the_searchs_maintain_plan(kind):
    """The selection reads "maintain" under the shield from the search's plan that keeps lane and
    speed (run to its end): on 48 drafts of each type it reaches the goal exactly where the
    "maintain" baseline does."""
    from sadrl.scenarios.search import Plan, search
    from sadrl.scenarios.synthetic import SyntheticConfig
    from sadrl.scenarios.verify import feasibility_problems

    gen = torch.Generator().manual_seed(23)
    drafts = [d for d in (generate(kind, gen, SyntheticConfig()) for _ in range(48)) if not feasibility_problems(d)]
    bank = make_bank(drafts).validate()
    baseline = maintain_outcomes(bank, shielded=True) == int(Termination.GOAL_REACHED)
    plans = selection.PLANS
    found = search(bank, finish=torch.tensor([p == Plan(0, 0.0, "maintain") for p in plans]))
    assert torch.equal(found.success[:, plans.index(Plan(0, 0.0, "maintain"))], baseline)
    assert baseline.any() or kind != "B"  # some of B's drafts are easy under the shield


def test_which_drafts_pass_does_not_depend_on_how_many_are_checked_together(monkeypatch):
    from sadrl.scenarios.synthetic import SyntheticConfig

    def fingerprint(kind):
        accepted, stats = selection.select_scenarios(kind, 3, torch.Generator().manual_seed(11), SyntheticConfig(),
                                                     exclude_easy=True)
        return [(sc.ego, sc.horizon, len(sc.tracks)) for sc in accepted], stats["generated"]

    together = fingerprint("A")
    monkeypatch.setattr(selection, "DRAFT_BATCH", 2)  # two drafts a bank: many banks, other paddings
    apart = fingerprint("A")
    assert apart[0] == together[0] and apart[1] >= 4  # at least two banks were checked
