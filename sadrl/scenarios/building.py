"""Building scenario sets: synthetic ones (in parallel) and real-road ones from recordings; the default set.

Layout of a set folder::

    NAME/
      manifest.json            counts, seeds, parameter ranges, verification figures
      train/A/A_00000.xml.gz   one gzip-compressed CommonRoad 2020a file per scenario
      test/A/...
      train/.bank-<kinds>.pt.gz   cache of the padded bank (:mod:`sadrl.scenarios.cache`)

Sets built before scenarios were compressed hold ``A_00000.xml``; both forms read
(:func:`~sadrl.scenarios.commonroad_files.commonroad_files`), and ``sadrl scenarios export``
writes plain XML copies of a set. A build writes into a temporary folder beside the target and
renames it at the end, so an interrupted build leaves no half set that looks whole
(:mod:`sadrl.scenarios.staging`); a synthetic build, interrupted, continues where it stopped when
it is run again with the same arguments: each (split, type) part it finished is kept. Which drafts
a synthetic set keeps is :mod:`sadrl.scenarios.selection`; loading a split is
:func:`sadrl.scenarios.cache.load_set`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import warnings
from pathlib import Path

from sadrl.envs.metrics import Termination
from sadrl.errors import user_error_message
from sadrl.io import STDERR, atomic_write_json, progress_bar
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.cache import write_cache
from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError
from sadrl.scenarios.from_commonroad import extract_ego_scenarios, split_by_recording, time_step_of
from sadrl.scenarios.parts import Part, default_workers, read_back, run_parts, write_scenarios
from sadrl.scenarios.search import PLANS
from sadrl.scenarios.selection import MIN_REACTION, selection_fingerprint
from sadrl.scenarios.staging import Staging as _Staging
from sadrl.scenarios.synthetic import TYPES, SyntheticConfig
from sadrl.scenarios.types import Scenario
from sadrl.scenarios.verify import feasibility_problems, maintain_outcomes

__all__ = ["KINDS", "PAPER_SIZES", "DEFAULT_SIZES", "build_synthetic_set", "build_real_road_set", "default_set_dir",
           "built_by_this_selection", "ensure_default_set"]

#: Kinds a synthetic build knows: the critical types and simulated naturalistic traffic.
KINDS = TYPES + ("naturalistic",)
#: Train / test scenarios per synthetic type in the paper.
PAPER_SIZES = {kind: (1000, 200) for kind in TYPES}
#: The embedded default set: critical types and a naturalistic part, small enough to build in minutes.
DEFAULT_SIZES = {**{kind: (30, 10) for kind in TYPES}, "naturalistic": (30, 10)}
SPLITS = ("train", "test")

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
        cache: also write each split's bank cache (:func:`~sadrl.scenarios.cache.load_set` with
            ``dt=0.1``), so that the first load takes milliseconds.

    The build is resumable: it writes into ``.NAME.partial`` beside ``out``, and a build with the
    same arguments after an interruption keeps the parts (one per split and type) that were
    finished and builds the others (saying so on ``stream``); the set is the one an
    uninterrupted build writes. A second build of ``out`` while one runs stops with
    ``FileExistsError``.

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
    ranges = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(config).items()}
    manifest = {"kind": "synthetic", "seed": seed, "exclude_easy": exclude_easy or easy_share > 0,
                "easy_share": easy_share, "min_reaction_s": MIN_REACTION, "selection": selection_fingerprint(),
                "solvability": f"{len(PLANS)} option sequences through the pilot and the shield "
                               "(sadrl.scenarios.search.PLANS)",
                "config": ranges, "splits": {split: {} for split in SPLITS}}
    # What the build is: an interrupted build with the same key continues where it stopped.
    key = {**{k: v for k, v in manifest.items() if k != "splits"}, "sizes": sizes, "cache": cache}
    staging = _Staging(Path(out), overwrite, resume_key=key)
    with staging as stage:
        parts = []
        for s_i, split in enumerate(SPLITS):
            for k_i, kind in enumerate(KINDS):
                if kind not in sizes:
                    continue
                n = sizes[kind][s_i]
                n_easy = round(easy_share * n) if kind in TYPES else 0
                base = seed * 1_000_003 + 97 * k_i + s_i
                parts.append(Part(str(stage / split / kind), split, kind, n - n_easy, n_easy, base, base + 50_000,
                                  config, exclude_easy or easy_share > 0, cache))
        done = staging.done_parts()
        todo = [p for p in parts if p.name not in done]
        if done and stream is not None:
            stream.write(f"sadrl: {out}: continuing an interrupted build ({len(parts) - len(todo)} of {len(parts)} "
                         "parts done)\n")
        for part in todo:  # what an interrupted part left
            shutil.rmtree(part.folder, ignore_errors=True)
        workers = max(1, min(default_workers() if workers is None else workers, len(todo)))
        built = run_parts(todo, workers, stream, lambda part, result: staging.mark_done(part.name, result[0]))
        built = dict(zip((p.name for p in todo), built))
        results = [built.get(p.name) or (done[p.name], read_back(p) if cache else []) for p in parts]
        for part, (entry, _) in zip(parts, results):
            manifest["splits"][part.split][part.kind] = entry
        if cache:
            for split in SPLITS:
                chosen = sorted(((p.kind, back) for p, (_, back) in zip(parts, results) if p.split == split),
                                key=lambda kind_back: kind_back[0])
                scenarios = [sc for _, back in chosen for sc in back]
                if scenarios:
                    write_cache(stage / split, [kind for kind, _ in chosen], make_bank(scenarios).validate(), 0.1)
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

    A recording that does not read (:class:`~sadrl.scenarios.commonroad_types.CommonRoadError`, a file
    error) is skipped: named with the reason in the manifest (``skipped``: ``[{"file", "error"}]``)
    and, one line per file, on ``stream``; the others are split as if it were not there. With
    ``strict`` its error is raised instead, and nothing is written. Recordings are read under
    ``limits`` (:class:`~sadrl.scenarios.commonroad_limits.ReadLimits`).
    """
    with _Staging(Path(out), overwrite) as stage:
        egos_of, dropped_of, skipped, retimed, time_step = {}, {}, [], [], {}
        with progress_bar(len(recordings), "recordings", stream, unit="file") as bar:
            for path in recordings:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        recording = read_commonroad(path, limits=limits)
                except (CommonRoadError, OSError) as e:
                    if strict:
                        raise  # the bar ends its line on the way out, before the error's
                    error = user_error_message(e)  # names the file, and the line where there is one
                    skipped.append({"file": Path(path).name,
                                    "error": error if str(path) in error else f"{path}: {error}"})
                else:
                    time_step[path] = time_step_of(recording)
                    if time_step[path] != recording.dt:
                        retimed.append(f"{path}: positions move at their recorded speeds {time_step[path]:g} s apart, "
                                       f"not the file's timeStepSize {recording.dt:g} s; read with {time_step[path]:g} s")
                    egos = extract_ego_scenarios(recording, dt=dt, max_speed_change=max_speed_change,
                                                 time_step=time_step[path])
                    egos_of[path] = [sc for sc in egos if not feasibility_problems(sc)]
                    dropped_of[path] = len(egos) - len(egos_of[path])
                bar.update()
        for line in (retimed + [f"skipped {skip['error']}" for skip in skipped]) if stream is not None else ():
            stream.write(f"sadrl: {line}\n")  # after the progress bar's last line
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
                                  "time_step": time_step[path],
                                  "maintain_shares": _maintain_shares(ok)}
                for path in files if (ok := egos_of[path])}
            write_scenarios(stage / split / "real", "real", kept)
            entry = {"count": len(kept), "infeasible": sum(dropped_of[p] for p in files),
                     "recordings": [Path(p).name for p in files]}
            if kept:
                entry["maintain_shares"] = _maintain_shares(kept)
                entry["per_recording"] = per_recording
            manifest["splits"][split] = {"real": entry}
        atomic_write_json(stage / "manifest.json", manifest)
    return manifest


def default_set_dir() -> Path:
    """Where the embedded default set lives: ``$SADRL_DATA/default-v6`` or ``~/.cache/sadrl/default-v6``."""
    base = Path(os.environ.get("SADRL_DATA", Path.home() / ".cache" / "sadrl"))
    return base / "default-v6"


def built_by_this_selection(folder: Path) -> bool:
    """Whether the synthetic set in ``folder`` exists and its manifest records today's
    :func:`~sadrl.scenarios.selection.selection_fingerprint` (a set built by code that kept other drafts does not)."""
    try:
        return json.loads((Path(folder) / "manifest.json").read_text()).get("selection") == selection_fingerprint()
    except (OSError, ValueError, AttributeError):
        return False


def ensure_default_set(stream=STDERR) -> Path:
    """The embedded default set, built deterministically (seed 0, :data:`DEFAULT_SIZES`) on first use,
    and again (saying so on ``stream``) where the set there was built by another selection."""
    folder = default_set_dir()
    if not built_by_this_selection(folder):
        if (folder / "manifest.json").exists() and stream is not None:
            print(f"sadrl: {folder}: built by another version of the scenario selection; building it again",
                  file=stream)
        build_synthetic_set(folder, DEFAULT_SIZES, seed=0, overwrite=folder.exists(), stream=stream)
    return folder
