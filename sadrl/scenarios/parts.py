"""The parts of a synthetic build (one per split and type): selecting their scenarios and writing
them, in worker processes side by side.

A part's selection is one task (its drafts come from one generator, in order); writing its
scenarios is split into tasks of :data:`WRITE_CHUNK` scenarios, so that a worker whose selection
ended early writes what another selected, and the build ends when the work ends, not when the
worker that drew the costliest parts does. The files do not depend on how many workers there
are (``test_the_same_seed_builds_the_same_files``).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from queue import Empty

import torch

from sadrl.io import progress_bar
from sadrl.scenarios.commonroad_files import commonroad_files
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadScenario
from sadrl.scenarios.commonroad_write import write_commonroad
from sadrl.scenarios.from_commonroad import scenario_from_commonroad
from sadrl.scenarios.selection import select_easy, select_scenarios
from sadrl.scenarios.synthetic import SyntheticConfig
from sadrl.scenarios.to_commonroad import commonroad_from_scenario
from sadrl.scenarios.types import Scenario

__all__ = ["Part", "WRITE_CHUNK", "write_scenarios", "write_part", "build_part", "read_back", "run_parts", "default_workers"]

#: Scenarios written by one task of a build in worker processes.
WRITE_CHUNK = 20
_PROGRESS = None  # in a worker process: the queue its progress goes to


def write_scenarios(folder: Path, prefix: str, scenarios: list[Scenario], first: int = 0) -> list[CommonRoadScenario]:
    """``folder/PREFIX_00000.xml.gz`` ...: each scenario as gzip-compressed CommonRoad XML, numbered
    from ``first``; returns the CommonRoad scenarios written, in the order of their file names."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for i, sc in enumerate(scenarios, start=first):
        name = f"{prefix}_{i:05d}"
        written.append(commonroad_from_scenario(sc, benchmark_id=name))
        write_commonroad(written[-1], folder / f"{name}.xml.gz", source="sadrl synthetic scenarios")
    return written


@dataclasses.dataclass(frozen=True)
class Part:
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

    @property
    def name(self) -> str:
        return f"{self.split}-{self.kind}"


#: Relative time to select one scenario of each type (``scripts/bench_build.py --phases``: cut-outs
#: search the most plans, naturalistic drafts simulate their traffic); the order in which worker processes take the parts.
_COST = {"cutout": 2.0, "B": 1.6, "naturalistic": 1.5, "A": 1.0}


def _select(part: Part, report) -> tuple[dict, list[Scenario]]:
    """A part's scenarios and its manifest entry (what was drawn and dropped)."""
    scenarios, stats = select_scenarios(part.kind, part.n_critical, torch.Generator().manual_seed(part.seed),
                                        part.config, part.exclude_easy, report)
    if part.n_easy:
        easy, easy_stats = select_easy(part.kind, part.n_easy, torch.Generator().manual_seed(part.easy_seed),
                                       lambda k: report(len(scenarios) + k))
        scenarios = scenarios + easy
        stats["easy_included"], stats["easy_drafts"] = part.n_easy, easy_stats
    return {"count": len(scenarios), **stats}, scenarios


def write_part(part: Part, scenarios: list[Scenario], first: int = 0) -> list[Scenario]:
    """Write scenarios ``first, first + 1, ...`` of a part; with ``read_back``, returns them as
    :func:`~sadrl.scenarios.cache.load_set` reads them from the files written (for the bank
    cache). The writer is lossless (every number is written as the shortest text that reads back
    as the same float), so they are made from the CommonRoad scenarios written without parsing the
    files again (``test_the_bank_cache_of_a_build_holds_what_its_files_give``)."""
    written = write_scenarios(Path(part.folder), part.kind, scenarios, first)
    return [scenario_from_commonroad(sc) for sc in written] if part.read_back else []


def build_part(part: Part, report=None) -> tuple[dict, list[Scenario]]:
    """Select and write one part in this process: its manifest entry and, with ``read_back``, its
    scenarios as read from its files."""
    entry, scenarios = _select(part, report or (lambda k: None))
    return entry, write_part(part, scenarios)


def read_back(part: Part) -> list[Scenario]:
    """What :func:`build_part` returns for the bank cache, from a finished part's files."""
    return [scenario_from_commonroad(read_commonroad(f)) for f in commonroad_files(Path(part.folder))]


# In worker processes. Results travel pickled with the plain pickler: through multiprocessing's,
# torch shares every tensor through a file descriptor of its own.
def _start_worker(queue) -> None:
    global _PROGRESS
    torch.set_num_threads(1)  # one process per core
    _PROGRESS = queue


def _select_in_worker(i: int, part: Part) -> tuple[dict, bytes]:
    entry, scenarios = _select(part, lambda k: _PROGRESS.put((i, k)))
    return entry, pickle.dumps(scenarios)


def _write_in_worker(part: Part, scenarios: bytes, first: int) -> bytes:
    return pickle.dumps(write_part(part, pickle.loads(scenarios), first))


def run_parts(parts: list[Part], workers: int, stream, on_done=None) -> list[tuple[dict, list[Scenario]]]:
    """Build the parts, in ``workers`` worker processes when above 1, with one progress bar (of
    scenarios selected); ``on_done(part, result)`` hears each part once all its files are written.

    A task that fails stops the build: tasks not started are cancelled, the error names the part.
    """
    sizes = [p.n_critical + p.n_easy for p in parts]
    done = [0] * len(parts)
    on_done = on_done or (lambda part, result: None)
    with progress_bar(sum(sizes), "building", stream, unit="scenario") as bar:
        def report(i: int, k: int) -> None:
            if k > done[i]:
                bar.update(k - done[i])
                done[i] = k

        if workers <= 1:
            results = []
            for i, p in enumerate(parts):
                results.append(build_part(p, lambda k, i=i: report(i, k)))
                on_done(p, results[-1])
            return results
        results = _run_in_workers(parts, sizes, workers, report, on_done)
        for i, size in enumerate(sizes):
            report(i, size)
    return results


def _run_in_workers(parts, sizes, workers, report, on_done) -> list:
    # Fresh interpreters (spawn): a build run from a thread-using program must not fork it, and a
    # worker forked from a server started earlier would keep that server's umask.
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()

    def drain() -> None:
        while True:
            try:
                report(*queue.get_nowait())
            except Empty:
                return

    entries: list = [None] * len(parts)
    written: list[list] = [[] for _ in parts]  # per part: what each of its write tasks read back (None: not yet)
    results: list = [None] * len(parts)

    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_start_worker, initargs=(queue,)) as pool:
        # The costliest selections first; each part's writing is queued when its selection ends.
        order = sorted(range(len(parts)), key=lambda i: -sizes[i] * _COST.get(parts[i].kind, 1.0))
        tasks = {pool.submit(_select_in_worker, i, parts[i]): (i, None) for i in order}
        try:
            while tasks:
                finished, _ = wait(tasks, timeout=0.2, return_when=FIRST_COMPLETED)
                drain()
                for future in finished:
                    i, first = tasks.pop(future)
                    result = _result(future, parts[i])
                    if first is None:  # a selection: queue its writing
                        entries[i], scenarios = result[0], pickle.loads(result[1])
                        starts = range(0, len(scenarios), WRITE_CHUNK)
                        written[i] = [None] * len(starts)
                        for at in starts:
                            chunk = pickle.dumps(scenarios[at:at + WRITE_CHUNK])
                            tasks[pool.submit(_write_in_worker, parts[i], chunk, at)] = (i, at)
                    else:
                        written[i][first // WRITE_CHUNK] = pickle.loads(result)
                    if all(chunk is not None for chunk in written[i]):  # every file of the part is written
                        results[i] = (entries[i], [sc for chunk in written[i] for sc in chunk])
                        on_done(parts[i], results[i])
        except BaseException:
            pool.shutdown(cancel_futures=True)  # waits for the running tasks only
            raise
    drain()
    return results


def _result(future, part: Part):
    try:
        return future.result()
    except Exception as e:
        raise RuntimeError(f"building {part.split}/{part.kind} failed in a worker: {type(e).__name__}: {e}") from e


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
