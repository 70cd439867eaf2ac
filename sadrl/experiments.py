"""The paper's experiments: ``sadrl experiment NAME`` runs ``configs/experiments/NAME.yaml``.

An experiment config names scenario sets (set folders, or sets built deterministically on first
use under ``$SADRL_DATA/experiments``: synthetic ones, or real-road egos of CommonRoad
recordings), training runs (an algorithm, seeds and ``key=value`` overrides of its trainer
config, where ``@SET`` stands for a set's folder; the config is the algorithm's from-scratch one,
:data:`~sadrl.trainers.compose.SCRATCH_CONFIGS`, unless the run names another with ``config``),
baselines, and the test sets every trained policy and baseline is evaluated on. Results go to
``results/experiments/NAME/``:

    results.json       every run: label, algorithm, seed, frames, wall time, the commit it ran
                       on, G and termination shares per evaluation set; the baselines; the machine
    table.md           G (%) per policy and evaluation set (mean over seeds, with min-max)
    curves.png         termination-share training curves per label (mean and spread over seeds)
    configs/*.yaml     the exact trainer config of each run
    runs/              the CSV logs
    checkpoints/       the last checkpoint of each run

A run already in ``results.json`` with the same config is not run again, so an interrupted
experiment continues where it stopped; ``sadrl experiment all`` runs the whole :data:`SUITE` so.
An evaluation set added to the config since is evaluated on the checkpoint of each run done
before (kept under ``checkpoints/``), and the baselines measured on the same clean commit are kept.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import shutil
import time
from pathlib import Path

import yaml

from sadrl.io import STDOUT, atomic_write_json, atomic_write_text

__all__ = ["EXPERIMENTS", "SUITE", "load_experiment", "merge_results", "run_experiment", "source_commit"]

#: Where the experiment configs live (beside the trainers' configs, ``configs/trainers/``).
EXPERIMENTS = Path(__file__).resolve().parent / "configs" / "experiments"
#: The paper's experiments in the order ``sadrl experiment all`` runs them (RESULTS.md's order).
SUITE = ("overfitting", "generalisation", "seeds", "ablation_no_hierarchy")


def load_experiment(name: str) -> dict:
    """The experiment config ``name`` (a file under :data:`EXPERIMENTS`, or a path), checked."""
    path = Path(name) if name.endswith(".yaml") else EXPERIMENTS / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in EXPERIMENTS.glob("*.yaml"))
        raise FileNotFoundError(f"experiment {name!r}: no {path} (known: {', '.join(known)})")
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from None
    for key in ("runs", "evaluate"):
        if key not in spec:
            raise ValueError(f"{path}: missing key {key!r}")
    unknown = set(spec) - {"name", "description", "paper", "sets", "runs", "baselines", "evaluate"}
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}")
    for label, entry in spec["evaluate"].items():
        if not isinstance(entry, dict) or "set" not in entry:
            raise ValueError(f"{path}: evaluate.{label} needs a set")
        if unknown := set(entry) - EVAL_KEYS:
            raise ValueError(f"{path}: evaluate.{label}: unknown key(s) {sorted(unknown)}")
        if not (isinstance(entry.get("reactive", 0), int) and entry.get("reactive", 0) >= 0):
            raise ValueError(f"{path}: evaluate.{label}.reactive must be a whole number, 0 or more")
    spec.setdefault("name", path.stem)
    return spec


def set_folder_of(name: str, spec: dict) -> Path:
    """Where the set ``name`` built from ``spec`` lies: ``$SADRL_DATA/experiments/NAME-<hash of spec>``,
    so that experiments that give one name different specs never share a folder, and equal specs do."""
    import hashlib

    from sadrl.scenarios.building import default_set_dir

    digest = hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:10]
    return default_set_dir().parent / "experiments" / f"{name}-{digest}"


def _set_folder(name: str, spec: dict, sets: dict | None = None) -> Path:
    """A named set of the experiment: ``default``; a folder (``path``); real-road egos of the
    CommonRoad recordings in a folder (``from``, with ``max_speed_change``, ``test_share``,
    ``seed``), or a synthetic set (``sizes``, ``seed``, ``easy_share``), both built on first use;
    or the union of other sets of the experiment (``union``: their names), :func:`union_set`."""
    from sadrl.scenarios.building import build_real_road_set, build_synthetic_set, built_by_this_selection, \
        ensure_default_set
    from sadrl.scenarios.commonroad_files import commonroad_files

    sets = sets or {}
    if name == "default":
        return ensure_default_set()
    if "path" in spec:
        folder = Path(spec["path"]).expanduser()
        if not (folder / "manifest.json").is_file():
            raise ValueError(f"sets.{name}.path: {folder} is not a scenario set folder (no manifest.json)")
        return folder
    if "union" in spec:
        members = [str(m) for m in spec["union"]]
        if not members or name in members or any(m not in sets for m in members):
            raise ValueError(f"sets.{name}.union: expected names of the experiment's other sets, got {spec['union']}")
        resolved = {m: _set_folder(m, sets[m], sets) for m in members}
        return union_set(set_folder_of(name, {"union": {m: str(f) for m, f in resolved.items()}}), resolved)
    folder = set_folder_of(name, spec)
    if "from" in spec:
        source = Path(spec["from"]).expanduser()
        recordings = commonroad_files(source) if source.is_dir() else []
        if not recordings:
            raise ValueError(f"sets.{name}.from: {spec['from']} holds no CommonRoad recordings")
        if not (folder / "manifest.json").exists():
            build_real_road_set(folder, recordings, test_share=float(spec.get("test_share", 0.15)),
                                seed=int(spec.get("seed", 0)), max_speed_change=spec.get("max_speed_change"),
                                overwrite=folder.exists())
        return folder
    if "sizes" not in spec:
        raise ValueError(f"sets.{name}: give path, from (recordings) or sizes (a synthetic set)")
    if not built_by_this_selection(folder):
        sizes = {kind: tuple(v) for kind, v in spec["sizes"].items()}
        build_synthetic_set(folder, sizes, seed=int(spec.get("seed", 0)), easy_share=float(spec.get("easy_share", 0.0)),
                            overwrite=folder.exists())
    return folder


def union_set(folder: Path, members: dict[str, Path]) -> Path:
    """A set folder whose splits hold the scenario types of every set of ``members`` (``{name: folder}``):
    ``SPLIT/TYPE`` links to the member's folder of that type, the manifest names the members.
    Two members with scenarios of one type in one split are an error (the union would lose some)."""
    links: dict[tuple[str, str], Path] = {}
    for member, root in members.items():
        for split_dir in sorted(p for p in Path(root).iterdir() if p.is_dir() and not p.name.startswith(".")):
            for kind_dir in sorted(p for p in split_dir.iterdir() if p.is_dir() and any(p.iterdir())):
                key = (split_dir.name, kind_dir.name)
                if key in links:
                    raise ValueError(f"union of {sorted(members)}: {member} and another set both hold "
                                     f"{kind_dir.name} scenarios in {split_dir.name}")
                links[key] = kind_dir.resolve()
    manifest = {"kind": "union", "of": {m: str(Path(f).resolve()) for m, f in members.items()},
                "splits": {split: sorted(k for s, k in links if s == split) for split in sorted({s for s, _ in links})}}
    if (folder / "manifest.json").is_file() and json.loads((folder / "manifest.json").read_text()) == manifest:
        return folder
    shutil.rmtree(folder, ignore_errors=True)
    for (split, kind), target in links.items():
        (folder / split).mkdir(parents=True, exist_ok=True)
        (folder / split / kind).symlink_to(target, target_is_directory=True)
    atomic_write_json(folder / "manifest.json", manifest)
    return folder


def source_commit() -> str | None:
    """The git commit of the checkout sadrl runs from (``+dirty`` with uncommitted changes), None outside one."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True,
                               text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if commit.returncode != 0:
        return None
    return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


#: Keys of an entry of ``evaluate``.
EVAL_KEYS = {"set", "split", "kinds", "count", "reactive"}


def _eval_banks(spec: dict, folders: dict[str, Path]) -> dict:
    """``{label: (bank, env config)}`` for the experiment's evaluation sets (``set``, ``split``, ``kinds``,
    ``count``; ``reactive``: followers that would drive into the ego switch to IDM, up to that many per
    episode, :mod:`sadrl.envs.reactive`; 0 or absent: open-loop replay)."""
    from sadrl.envs.config import HighwayConfig
    from sadrl.envs.reactive import ReactiveConfig
    from sadrl.scenarios.cache import load_set

    banks = {}
    for label, e in spec["evaluate"].items():
        bank = load_set(folders[e["set"]], e.get("split", "test"), kinds=e.get("kinds"))
        config = HighwayConfig(reactive=ReactiveConfig(vehicles=int(e.get("reactive", 0))))
        banks[label] = (bank[: int(e["count"])] if e.get("count") else bank, config)
    return banks


def _figures(policy, hierarchical: bool, bank_config: tuple) -> dict:
    from sadrl.evaluate import evaluate

    bank, config = bank_config
    result = evaluate(policy, bank, hierarchical=hierarchical, config=config)
    return {"scenarios": result.episodes, "G": 100.0 * result.goal_rate, "shares": dict(result.shares),
            "at_fault": result.at_fault_share}


def run_experiment(name: str, out_root: str | os.PathLike = "results/experiments", only: list[str] | None = None,
                   stream=STDOUT, overrides: list[str] | None = None, isolate: bool = True) -> dict:
    """Run (or continue) experiment ``name``; returns the results written to ``results.json``.

    ``overrides`` (``key=value``) are added to every run's own, e.g. ``["device=cuda"]``; a run done
    before with another config runs again. Jobs of one experiment may run at once (each with its
    own ``only``): each run is merged into ``results.json`` under a lock (:func:`merge_results`).
    With ``isolate`` each run trains in a process of its own (:func:`_train_in_child`), so that
    what one run holds (its training set's tensors, compiled code) is returned to the system
    before the next: at the paper's scale one process training run after run outgrows 24 GiB.
    """
    from sadrl.bench import machine_info
    from sadrl.envs.metrics import REASONS
    from sadrl.evaluation_report import load_policy
    from sadrl.trainers.compose import SCRATCH_CONFIGS, compose_config, config_text

    spec = load_experiment(name)
    extra = list(overrides or [])
    out = Path(out_root) / spec["name"]
    (out / "configs").mkdir(parents=True, exist_ok=True)
    results_file = out / "results.json"
    results = json.loads(results_file.read_text()) if results_file.exists() else {}
    results.update({"name": spec["name"], "description": spec.get("description", ""), "paper": spec.get("paper", {}),
                    "machine": machine_info("cpu")})
    results["machine"]["command"] = f"sadrl experiment {name}"
    commit = source_commit()
    results.setdefault("runs", {})
    used = {e["set"] for e in spec["evaluate"].values()} | {
        o.partition("=@")[2] for r in spec["runs"] for o in r.get("overrides", []) if "=@" in o}
    folders = {s: _set_folder(s, spec.get("sets", {}).get(s, {}), spec.get("sets", {})) for s in sorted(used)}
    banks = _eval_banks(spec, folders)

    def save() -> None:
        merge_results(results_file, results)

    # Baselines, once per evaluation set; those measured before on this (clean) commit are kept.
    before = results.get("baselines", {}) if commit and "+" not in commit and \
        results.get("baselines_commit") == commit else {}
    results["baselines_commit"] = commit
    results["baselines"] = {b: {label: before.get(b, {}).get(label) or _figures(*load_policy(b, bank[0]), bank)
                                for label, bank in banks.items()} for b in spec.get("baselines", [])}
    save()
    for run in spec["runs"]:
        label, algo = run["label"], run["algo"]
        if only and label not in only:
            continue
        for seed in run.get("seeds", [0]):
            key = f"{label} / seed {seed}"
            overrides = [_expand(o, folders) for o in [*run.get("overrides", []), *extra]] + [
                f"seed={seed}", f"logger.name={_slug(label)}", "logger.backend=csv", f"logger.dir={out / 'runs'}",
                f"checkpoint.path={out / 'checkpoints' / f'{_slug(label)}-seed{seed}.pt'}"]
            cfg = compose_config(run.get("config", SCRATCH_CONFIGS[algo]), overrides)  # the paper's: from scratch
            text = config_text(cfg)
            checkpoint = str(cfg.checkpoint.path)
            done = results["runs"].get(key, {})
            if done.get("config") == text:  # done before with this config
                missing = [e for e in banks if e not in done["eval"]]
                if missing and Path(checkpoint).is_file():  # evaluation sets added since: on its checkpoint
                    done["eval"].update({e: _figures(*load_policy(checkpoint, banks[e][0]), banks[e]) for e in missing})
                    save()
                    missing = []
                if not missing:
                    continue
            if stream:
                stream.write(f"== {spec['name']}: {key} ({algo})\n")
            for old in (out / "runs").glob(f"{_slug(label)}__seed{seed}__*"):  # logs of an older config
                shutil.rmtree(old, ignore_errors=True)
            t0 = time.perf_counter()
            last = _train_in_child(algo, cfg) if isolate else _train(algo, cfg)
            wall = time.perf_counter() - t0
            atomic_write_text(out / "configs" / f"{_slug(label)}-seed{seed}.yaml", text)
            evals = {e: _figures(*load_policy(checkpoint, bank[0]), bank) for e, bank in banks.items()}
            results["runs"][key] = {"label": label, "algo": algo, "seed": seed, "frames": int(last["frames"]),
                                    "wall_s": wall, "commit": commit, "config": text, "eval": evals,
                                    "train_shares": {r: last[f"train/share_{r}"] for r in REASONS
                                                     if f"train/share_{r}" in last}}
            save()
    write_table(results, out / "table.md")
    _curves(out)
    return results


def _train_in_child(algo: str, cfg) -> dict:
    """:func:`_train` in a fresh (spawned) process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_train, algo, cfg).result()


def _train(algo: str, cfg) -> dict:
    """``sadrl.trainers.ALGO.main`` on the composed config ``cfg``; its last figures."""
    return dict(importlib.import_module(f"sadrl.trainers.{algo}").main(cfg))


def merge_results(path: Path, results: dict) -> None:
    """Write ``results`` to ``path`` atomically, keeping the runs another job wrote there meanwhile.

    Under an exclusive lock on ``path.lock`` (``flock``; where there is none, no lock): the runs on
    disk and in ``results`` are merged (``results``'s win for the same key), ``results["runs"]``
    becomes the merged runs, and the file is replaced.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: one job at a time
        fcntl = None
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as lock:
        if fcntl:
            fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            on_disk = json.loads(path.read_text()).get("runs", {}) if path.exists() else {}
        except (OSError, ValueError):
            on_disk = {}
        results["runs"] = {**on_disk, **results.get("runs", {})}
        atomic_write_json(path, results)


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in label.lower()).strip("-")


def _expand(override: str, folders: dict[str, Path]) -> str:
    """``key=@SET`` -> ``key=<folder of SET>``."""
    key, sep, value = override.partition("=")
    if sep and value.startswith("@"):
        return f"{key}={folders[value[1:]]}"
    return override


def write_table(results: dict, path: Path) -> Path:
    """G (%) per policy and evaluation set: baselines, then each label's mean over seeds (min-max),
    with the training goal share at the end of training (%, mean over seeds)."""
    runs = list(results["runs"].values())
    sets = list(next(iter(results["baselines"].values())).keys()) if results.get("baselines") else \
        (list(runs[0]["eval"]) if runs else [])
    lines = ["| policy | seeds | frames | wall time | training goal share | " + " | ".join(sets) + " |",
             "|---|---:|---:|---:|---:|" + "---:|" * len(sets)]
    for b, per_set in results.get("baselines", {}).items():
        lines.append(f"| {b} | | | | | " + " | ".join(f"{per_set[s]['G']:.1f}" for s in sets) + " |")
    labels = list(dict.fromkeys(r["label"] for r in runs))
    for label in labels:
        mine = [r for r in runs if r["label"] == label]
        cells = []
        for s in sets:
            g = [r["eval"][s]["G"] for r in mine]
            cells.append(f"{sum(g) / len(g):.1f}" + (f" ({min(g):.0f}-{max(g):.0f})" if len(g) > 1 else ""))
        wall = sum(r["wall_s"] for r in mine) / len(mine)
        train = [r["train_shares"].get("goal_reached", float("nan")) for r in mine]
        lines.append(f"| {label} | {len(mine)} | {mine[0]['frames']:,} | {wall / 60:.1f} min | "
                     f"{100 * sum(train) / len(train):.1f} | " + " | ".join(cells) + " |")
    n = {s: (next(iter(results["baselines"].values()))[s]["scenarios"] if results.get("baselines")
             else runs[0]["eval"][s]["scenarios"]) for s in sets}
    m = results["machine"]
    lines += ["", "G: greedy policy, every evaluation scenario once. Training goal share: the sampling "
              "(exploring) policy's share of goals over the last 500 training episodes at the end of training. "
              "Test scenarios per set: " + ", ".join(f"{s} {n[s]}" for s in sets) + ". "
              f"Machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']}; command `{m['command']}`."]
    rows = [(b, [per_set]) for b, per_set in results.get("baselines", {}).items()]
    rows += [(label, [r["eval"] for r in runs if r["label"] == label]) for label in labels]
    lines += ["", "Collisions (%, mean over seeds; in brackets the part the ego was at fault in, where recorded) "
              "and G's 95 % interval (Wilson, over the episodes of all seeds together):", "",
              "| policy | " + " | ".join(f"{s}: collisions | {s}: G interval" for s in sets) + " |",
              "|---|" + "---:|---:|" * len(sets)]
    for label, evals in rows:
        cells = []
        for s in sets:
            figs = [e[s] for e in evals]
            coll = sum(100 * f["shares"]["collision"] for f in figs) / len(figs)
            fault = [100 * f["at_fault"] for f in figs if "at_fault" in f]
            goals = round(sum(f["G"] * f["scenarios"] / 100 for f in figs))
            lo, hi = wilson_interval(goals, sum(f["scenarios"] for f in figs))
            cells.append(f"{coll:.1f}" + (f" ({sum(fault) / len(fault):.1f})" if len(fault) == len(figs) else "")
                         + f" | {100 * lo:.0f}-{100 * hi:.0f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return atomic_write_text(path, "\n".join(lines) + "\n")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's score interval of a binomial share (95 % for ``z = 1.96``); ``(0, 1)`` without trials."""
    if trials == 0:
        return 0.0, 1.0
    p, z2 = successes / trials, z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def _curves(out: Path) -> None:
    runs = sorted(p for p in (out / "runs").glob("*__seed*") if (p / "scalars" / "train").is_dir())
    runs = [p for p in runs if (p / "scalars" / "train" / "share_goal_reached.csv").exists()]
    if runs:
        from sadrl.plots import plot_termination_shares

        plot_termination_shares(runs, out / "curves.png", title=f"{out.name}: moving average over training episodes")
