"""Scenario sets on disk: CommonRoad XML files per split and type, a manifest, and a tensor-bank cache.

Layout of a set folder::

    NAME/
      manifest.json            counts, seeds, parameter ranges, verification figures
      train/A/A_00000.xml ...  one CommonRoad 2020a file per scenario
      test/A/...
      train/.bank-<kinds>.pt   cache of the padded bank, keyed by the files' names, sizes and times

A build writes into a temporary folder beside the target and renames it at the end, so an
interrupted build leaves no half set that looks whole. Loading reads the cache when it matches
the files (``torch.load(weights_only=True)``) and rebuilds it otherwise.
"""

from __future__ import annotations

import dataclasses
import io
import hashlib
import os
import pickle
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.builders import Scenario, make_bank
from sadrl.envs.commonroad import DEFAULT_LIMITS, ReadLimits, commonroad_xml, read_commonroad
from sadrl.envs.metrics import Termination
from sadrl.io import STDERR, atomic_write_bytes, atomic_write_json, make_temp_dir
from sadrl.scenarios.from_commonroad import (
    commonroad_from_scenario, extract_ego_scenarios, scenario_from_commonroad, split_by_recording,
)
from sadrl.scenarios.naturalistic import generate_naturalistic
from sadrl.scenarios.search import PLANS, search
from sadrl.scenarios.synthetic import MILD, TYPES, SyntheticConfig, generate
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes, unavoidable_at_start

__all__ = ["PAPER_SIZES", "DEFAULT_SIZES", "build_synthetic_set", "build_real_road_set", "load_set",
           "default_set_dir", "ensure_default_set"]

#: Kinds a synthetic build knows: the critical types and simulated naturalistic traffic.
KINDS = TYPES + ("naturalistic",)
#: Train / test scenarios per synthetic type in the paper.
PAPER_SIZES = {kind: (1000, 200) for kind in TYPES}
#: The embedded default set: critical types and a naturalistic part, small enough to build in minutes.
DEFAULT_SIZES = {**{kind: (30, 10) for kind in TYPES}, "naturalistic": (30, 10)}
SPLITS = ("train", "test")
#: Least time between the start and the collision of "maintain" when only a lane change solves [s].
MIN_REACTION = 6.5


def _progress(label: str, done: int, total: int, t0: float, stream=STDERR) -> None:
    if stream is None:
        return
    width = 30
    fill = int(width * done / max(total, 1))
    rate = done / max(time.perf_counter() - t0, 1e-9)
    stream.write(f"\r{label:<14} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} ({rate:.1f}/s)")
    if done >= total:
        stream.write("\n")
    stream.flush()


def _empty_folder(path: Path) -> bool:
    return path.is_dir() and next(path.iterdir(), None) is None


class _Staging:
    """A temporary folder beside ``target`` that becomes ``target`` on success (``target`` may be an empty folder)."""

    def __init__(self, target: Path, overwrite: bool):
        self.target = Path(target)
        if self.target.exists() and not overwrite and not _empty_folder(self.target):
            raise FileExistsError(f"{self.target}: exists (pass overwrite=True, or --overwrite, to replace it)")
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.path = make_temp_dir(self.target.parent, f".{self.target.name}.partial-")  # umask's mode, not 0700

    def commit(self) -> Path:
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
            os.replace(self.target, old)
        os.replace(self.path, self.target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.target

    def abort(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def _write_scenarios(folder: Path, prefix: str, scenarios: list[Scenario]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i, sc in enumerate(scenarios):
        name = f"{prefix}_{i:05d}"
        (folder / f"{name}.xml").write_bytes(commonroad_xml(commonroad_from_scenario(sc, benchmark_id=name),
                                                            source="sadrl synthetic scenarios"))


def _feasible_drafts(draw, count: int, stats: dict, check_start: bool = True):
    """``count`` drafts from ``draw()``, checked; counts ``generated`` and ``infeasible``.

    Returns ``(scenarios, bank, free)``: the physically feasible drafts, one bank of them (every
    later check runs on it, so the recordings are tracked along the lanes once), and ``(S,)``
    bool, False where the ego starts inside an unavoidable collision (with ``check_start``;
    counted as ``unavoidable_start`` and ``infeasible`` too). The bank is None when no draft is feasible.
    """
    batch = [draw() for _ in range(count)]
    stats["generated"] += len(batch)
    feasible = [sc for sc in batch if not feasibility_problems(sc)]
    if not feasible:
        stats["infeasible"] += len(batch)
        return [], None, torch.zeros(0, dtype=torch.bool)
    bank = make_bank(feasible).validate()
    free = ~unavoidable_at_start(bank) if check_start else torch.ones(len(feasible), dtype=torch.bool)
    if check_start:
        stats["unavoidable_start"] += int((~free).sum())
    stats["infeasible"] += len(batch) - int(free.sum())
    return feasible, bank, free


def _select(kind: str, n: int, gen: torch.Generator, config: SyntheticConfig, exclude_easy: bool,
            report=None, min_reaction: float = MIN_REACTION) -> tuple[list[Scenario], dict]:
    """Generate until ``n`` scenarios pass; count what was dropped and why.

    A scenario passes when it is feasible, not easy (if ``exclude_easy``), solvable by some plan
    of :func:`~sadrl.scenarios.search.search`, and, if only a lane change solves it, leaves at
    least ``min_reaction`` seconds before the collision that keeping lane and speed causes.
    ``report(k)`` hears how many have passed so far.
    """
    report = report or (lambda k: None)
    accepted: list[Scenario] = []
    stats = {"generated": 0, "infeasible": 0, "unavoidable_start": 0, "easy": 0, "unsolvable": 0, "too_little_time": 0}
    while len(accepted) < n:
        draw = (lambda: generate_naturalistic(gen)) if kind == "naturalistic" else (lambda: generate(kind, gen, config))
        # Critical drafts fail the checks about half the time; traffic drafts rarely do.
        size = (n - len(accepted) + 2) if kind == "naturalistic" else 2 * (n - len(accepted)) + 4
        feasible, bank, free = _feasible_drafts(draw, min(64, size), stats)
        if not free.any():
            continue
        codes, ends = maintain_outcomes(bank, with_steps=True)
        if kind == "naturalistic":  # everyday traffic: kept when feasible, easy or not (counted)
            stats["easy"] += int((free & (codes == int(Termination.GOAL_REACHED))).sum())
            accepted += [sc for sc, ok in zip(feasible, free.tolist()) if ok][: n - len(accepted)]
            report(len(accepted))
            continue
        found = search(bank)
        for i, sc in enumerate(feasible):
            if not free[i]:
                continue
            easy = codes[i].item() == int(Termination.GOAL_REACHED)
            stats["easy"] += int(easy)
            if easy and exclude_easy:
                continue
            if not found.solvable[i]:
                stats["unsolvable"] += 1
                continue
            crash = codes[i].item() == int(Termination.COLLISION)
            if not found.solvable_in_lane[i] and crash and ends[i].item() * sc.dt < min_reaction:
                stats["too_little_time"] += 1
                continue
            if len(accepted) < n:
                accepted.append(sc)
        report(len(accepted))
    feasible_total = stats["generated"] - stats["infeasible"]
    stats["maintain_goal_share_of_feasible"] = stats["easy"] / max(feasible_total, 1)
    return accepted, stats


def _select_easy(kind: str, n: int, gen: torch.Generator, report=None) -> tuple[list[Scenario], dict]:
    """``n`` feasible scenarios of the mild variant of ``kind`` that "maintain" solves, and the drop counts."""
    report = report or (lambda k: None)
    accepted: list[Scenario] = []
    stats = {"generated": 0, "infeasible": 0, "not_easy": 0}
    while len(accepted) < n:
        feasible, bank, _ = _feasible_drafts(lambda: generate(kind, gen, MILD), min(64, 2 * (n - len(accepted)) + 4),
                                             stats, check_start=False)  # "maintain" solves the ones kept: their start is free
        if not feasible:
            continue
        codes = maintain_outcomes(bank)
        easy = [sc for sc, c in zip(feasible, codes.tolist()) if c == int(Termination.GOAL_REACHED)]
        stats["not_easy"] += len(feasible) - len(easy)
        accepted += easy[: n - len(accepted)]
        report(len(accepted))
    return accepted, stats


@dataclasses.dataclass(frozen=True)
class _Part:
    """One split and kind of a synthetic build: what to draw, and where to write it."""

    folder: str
    split: str
    kind: str
    n_critical: int
    n_easy: int
    seed: int
    easy_seed: int
    config: SyntheticConfig
    exclude_easy: bool
    read_back: bool


def _build_part(part: _Part, report=None) -> tuple[dict, bytes]:  # also run by sadrl.scenarios.build_worker
    """Select and write one part; returns its manifest entry and, with ``read_back``, the pickled
    scenarios as :func:`load_set` reads them from the files written (for the bank cache)."""
    report = report or (lambda k: None)
    scenarios, stats = _select(part.kind, part.n_critical, torch.Generator().manual_seed(part.seed), part.config,
                               part.exclude_easy, report)
    if part.n_easy:
        easy, easy_stats = _select_easy(part.kind, part.n_easy, torch.Generator().manual_seed(part.easy_seed),
                                        lambda k: report(len(scenarios) + k))
        scenarios = scenarios + easy
        stats["easy_included"], stats["easy_drafts"] = part.n_easy, easy_stats
    folder = Path(part.folder)
    _write_scenarios(folder, part.kind, scenarios)
    back = b""
    if part.read_back:
        back = pickle.dumps([scenario_from_commonroad(read_commonroad(f)) for f in sorted(folder.glob("*.xml"))])
    return {"count": len(scenarios), **stats}, back


def _run_in_worker(part: _Part, report, scratch: Path) -> tuple[dict, bytes]:
    """Build ``part`` in a fresh interpreter (:mod:`sadrl.scenarios.build_worker`)."""
    import subprocess

    out, log = scratch / f"{part.split}-{part.kind}.pkl", scratch / f"{part.split}-{part.kind}.log"
    with open(log, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "sadrl.scenarios.build_worker", str(out)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err)
        proc.stdin.write(pickle.dumps(part))
        proc.stdin.close()
        for line in proc.stdout:
            if line.startswith(b"progress "):
                report(int(line.split()[1]))
        code = proc.wait()
    if code != 0:
        tail = log.read_text(errors="replace")[-3000:]
        raise RuntimeError(f"building {part.split}/{part.kind} failed in a worker (exit status {code}):\n{tail}")
    with open(out, "rb") as f:
        return pickle.load(f)  # written by our own worker a moment ago


def _run_parts(parts: list[_Part], workers: int, stream) -> list[tuple[dict, bytes]]:
    """Build the parts, in ``workers`` worker processes when above 1, with one progress bar."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    total, done, t0 = sum(p.n_critical + p.n_easy for p in parts), [0] * len(parts), time.perf_counter()
    lock = threading.Lock()

    def report(i, k):
        with lock:
            done[i] = k
            _progress("building", sum(done), total, t0, stream)

    if workers <= 1:
        return [_build_part(p, lambda k, i=i: report(i, k)) for i, p in enumerate(parts)]
    # Largest parts first, so that the last to finish are short.
    order = sorted(range(len(parts)), key=lambda i: -(parts[i].n_critical + parts[i].n_easy))
    with tempfile.TemporaryDirectory(prefix="sadrl-build-") as scratch, ThreadPoolExecutor(workers) as pool:
        futures = {i: pool.submit(_run_in_worker, parts[i], lambda k, i=i: report(i, k), Path(scratch)) for i in order}
        return [futures[i].result() for i in range(len(parts))]


def _default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def build_synthetic_set(out: str | os.PathLike, sizes: dict[str, tuple[int, int]] | None = None, seed: int = 0,
                        config: SyntheticConfig | None = None, exclude_easy: bool = True, overwrite: bool = False,
                        stream=STDERR, easy_share: float = 0.0, workers: int | None = None,
                        cache: bool = True) -> dict:
    """Generate, verify and write a synthetic set with train and test splits.

    Args:
        out: the set's folder.
        sizes: ``{kind: (train, test)}`` over :data:`KINDS` (default: :data:`PAPER_SIZES`);
            "naturalistic" scenarios are kept when feasible (everyday traffic: easy ones count).
        seed: base seed; each type and split draws from its own generator, so the files do
            not depend on ``workers``.
        config: parameter ranges.
        exclude_easy: drop scenarios that the maintain behaviour solves (counted in the manifest);
            scenarios that no searched plan solves, and those that only a lane change solves
            with less than :data:`MIN_REACTION` seconds before the maintain collision, are
            always dropped and counted.
        overwrite: replace an existing set.
        stream: where the progress bar goes (None: silent).
        easy_share: a set "with easy scenarios" (WES): this share of each critical type's
            scenarios (rounded) are mild variants (:data:`~sadrl.scenarios.synthetic.MILD`)
            that "maintain" solves, the rest critical ones selected as usual (easy ones
            excluded, so the share is exact). 0: none.
        workers: processes building the (split, type) parts side by side; default: one per
            available core (at most one per part). 1 builds in this process.
        cache: also write each split's bank cache (:func:`load_set` with ``dt=0.1``), so that
            the first load takes milliseconds.

    Returns:
        The manifest (also written as ``manifest.json``).
    """
    if not 0.0 <= easy_share <= 1.0:
        raise ValueError(f"build_synthetic_set: easy_share must lie in [0, 1], got {easy_share}")
    sizes = sizes or PAPER_SIZES
    config = config or SyntheticConfig()
    unknown = set(sizes) - set(KINDS)
    if unknown:
        raise ValueError(f"build_synthetic_set: unknown scenario type(s) {sorted(unknown)}, expected {KINDS}")
    with _Staging(Path(out), overwrite) as stage:
        ranges = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(config).items()}
        manifest = {"kind": "synthetic", "seed": seed, "exclude_easy": exclude_easy or easy_share > 0,
                    "easy_share": easy_share, "min_reaction_s": MIN_REACTION,
                    "solvability": f"{len(PLANS)} option sequences through the pilot and the shield "
                                   "(sadrl.scenarios.search.PLANS)",
                    "config": ranges, "splits": {split: {} for split in SPLITS}}
        parts = []
        for s_i, split in enumerate(SPLITS):
            for k_i, kind in enumerate(KINDS):
                if kind not in sizes:
                    continue
                n = sizes[kind][s_i]
                n_easy = round(easy_share * n) if kind in TYPES else 0
                base = seed * 1_000_003 + 97 * k_i + s_i
                parts.append(_Part(str(stage / split / kind), split, kind, n - n_easy, n_easy, base, base + 50_000,
                                   config, exclude_easy or easy_share > 0, cache))
        workers = min(_default_workers() if workers is None else workers, len(parts))
        results = _run_parts(parts, workers, stream)
        for part, (entry, _) in zip(parts, results):
            manifest["splits"][part.split][part.kind] = entry
        if cache:
            for split in SPLITS:
                chosen = sorted((p.kind, back) for p, (_, back) in zip(parts, results) if p.split == split)
                scenarios = [sc for _, back in chosen for sc in pickle.loads(back)]
                if scenarios:
                    _write_cache(stage / split, [kind for kind, _ in chosen], make_bank(scenarios).validate(), 0.1)
        atomic_write_json(stage / "manifest.json", manifest)
    return manifest


def _maintain_shares(scenarios: list[Scenario]) -> dict[str, float]:
    codes = maintain_outcomes(make_bank(scenarios).validate())
    return {t.label: float((codes == int(t)).float().mean()) for t in Termination if t != Termination.RUNNING}


def build_real_road_set(out: str | os.PathLike, recordings: list, test_share: float = 0.15, seed: int = 0,
                        dt: float = 0.1, overwrite: bool = False, stream=STDERR,
                        max_speed_change: float | None = None, strict: bool = False,
                        limits: ReadLimits = DEFAULT_LIMITS) -> dict:
    """Ego-centric scenarios from CommonRoad recordings, split by recording, written as a set.

    Each recording that reads feeds either train or test (:func:`split_by_recording`); every
    vehicle recorded long enough becomes an ego (:func:`extract_ego_scenarios`, with
    ``max_speed_change`` only those of near-constant speed); infeasible ones are dropped and
    counted. The manifest also reports how "maintain" ends in each split (``maintain_shares``)
    and in each recording (``per_recording``: egos, mean initial ego speed, maintain shares), the
    calibration figure.

    A recording that does not read (:class:`~sadrl.envs.commonroad.CommonRoadError`, a file
    error) is skipped: named with the reason in the manifest (``skipped``: ``[{"file", "error"}]``)
    and, one line per file, on ``stream``; the others are split as if it were not there. With
    ``strict`` its error is raised instead, and nothing is written. Recordings are read under
    ``limits`` (:class:`~sadrl.envs.commonroad_limits.ReadLimits`).
    """
    import warnings

    from sadrl.envs.commonroad import CommonRoadError
    from sadrl.errors import user_error_message

    with _Staging(Path(out), overwrite) as stage:
        egos_of, dropped_of, skipped, t0 = {}, {}, [], time.perf_counter()
        for i, path in enumerate(recordings):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    recording = read_commonroad(path, limits=limits)
            except (CommonRoadError, OSError) as e:
                if strict:
                    if stream is not None and i:  # the error's line after the progress bar's
                        stream.write("\n")
                    raise
                error = user_error_message(e)  # names the file, and the line where there is one
                skipped.append({"file": Path(path).name, "error": error if str(path) in error else f"{path}: {error}"})
            else:
                egos = extract_ego_scenarios(recording, dt=dt, max_speed_change=max_speed_change)
                egos_of[path] = [sc for sc in egos if not feasibility_problems(sc)]
                dropped_of[path] = len(egos) - len(egos_of[path])
            _progress("recordings", i + 1, len(recordings), t0, stream)
        for skip in skipped if stream is not None else ():  # after the progress bar's last line
            stream.write(f"sadrl: skipped {skip['error']}\n")
        if not egos_of:
            raise ValueError(f"build_real_road_set: none of the {len(recordings)} recording(s) reads"
                             + (f" ({skipped[0]['error']})" if skipped else ""))
        train, test = split_by_recording(list(egos_of), test_share, seed)
        manifest = {"kind": "real-road", "seed": seed, "dt": dt, "max_speed_change": max_speed_change, "splits": {},
                    "skipped": skipped}
        for split, files in (("train", train), ("test", test)):
            kept = [sc for path in files for sc in egos_of[path]]
            per_recording = {  # calibration: how "maintain" ends in them (the paper: 92 % reach the goal)
                Path(path).name: {"egos": len(ok), "mean_speed": sum(sc.ego[3] for sc in ok) / len(ok),
                                  "maintain_shares": _maintain_shares(ok)}
                for path in files if (ok := egos_of[path])}
            _write_scenarios(stage / split / "real", "real", kept)
            entry = {"count": len(kept), "infeasible": sum(dropped_of[p] for p in files),
                     "recordings": [Path(p).name for p in files]}
            if kept:
                entry["maintain_shares"] = _maintain_shares(kept)
                entry["per_recording"] = per_recording
            manifest["splits"][split] = {"real": entry}
        atomic_write_json(stage / "manifest.json", manifest)
    return manifest


def _fingerprint(files: list[Path]) -> str:
    h = hashlib.sha256()
    for f in files:
        st = f.stat()
        h.update(f"{f.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def load_set(folder: str | os.PathLike, split: str = "train", kinds: list[str] | None = None,
             dt: float = 0.1) -> ScenarioBank:
    """The scenarios of one split (all types, or ``kinds``) as one validated bank, via the cache."""
    folder = Path(folder)
    root = folder / split
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such split in the set {folder}")
    kinds = sorted(kinds or [p.name for p in root.iterdir() if p.is_dir()])
    files = _split_files(root, kinds)
    if not files:
        raise FileNotFoundError(f"{root}: no scenario files for {kinds}")
    cache = _cache_path(root, kinds)
    if cache.exists():
        try:
            data = torch.load(cache, weights_only=True)
            if data.get("fingerprint") == _fingerprint(files) and data.get("dt") == dt:
                return ScenarioBank(**data["fields"], batch_size=[len(files)]).validate()
        except Exception:  # a corrupt or foreign cache is rebuilt, never trusted
            pass
    bank = make_bank([scenario_from_commonroad(read_commonroad(f), dt=dt) for f in files]).validate()
    _write_cache(root, kinds, bank, dt)
    return bank


def _split_files(root: Path, kinds: list[str]) -> list[Path]:
    return [f for kind in kinds for f in sorted((root / kind).glob("*.xml"))]


def _cache_path(root: Path, kinds: list[str]) -> Path:
    return root / f".bank-{'-'.join(kinds)}.pt"


def _write_cache(root: Path, kinds: list[str], bank: ScenarioBank, dt: float) -> None:
    """Save ``bank`` (read from the files of ``kinds`` under ``root``) as their cache, atomically."""
    fields = {f.name: getattr(bank, f.name) for f in dataclasses.fields(ScenarioBank)}
    buf = io.BytesIO()
    torch.save({"fingerprint": _fingerprint(_split_files(root, kinds)), "dt": dt, "fields": fields}, buf)
    atomic_write_bytes(_cache_path(root, kinds), buf.getvalue())


def default_set_dir() -> Path:
    """Where the embedded default set lives: ``$SADRL_DATA/default-v4`` or ``~/.cache/sadrl/default-v4``."""
    base = Path(os.environ.get("SADRL_DATA", Path.home() / ".cache" / "sadrl"))
    return base / "default-v4"


def ensure_default_set(stream=STDERR) -> Path:
    """The embedded default set, built deterministically (seed 0, :data:`DEFAULT_SIZES`) on first use."""
    folder = default_set_dir()
    if not (folder / "manifest.json").exists():
        build_synthetic_set(folder, DEFAULT_SIZES, seed=0, overwrite=folder.exists(), stream=stream)
    return folder
