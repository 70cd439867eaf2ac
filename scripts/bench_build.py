"""``sadrl scenarios build`` end to end: scenarios per minute and bytes per scenario on disk.

    python scripts/bench_build.py [--train 100] [--kinds synthetic] [--seed 7] [--workers 2]
                                  [--tree ../other-checkout] [--json results/bench/build-cpu.json]

Runs ``sadrl scenarios build KIND --train N --test 0 --seed S --workers W`` as a subprocess for
each kind, from start to exit, into a temporary folder (``--tree``: another checkout's command,
its ``sadrl`` on ``PYTHONPATH``, to compare), and reports the wall clock, the scenarios per minute
and the set's size on disk per scenario (scenario files and bank cache). ``--phases N`` also
selects N scenarios of each critical type in this process, one thread, and times its phases
(drafting, the feasibility and start checks with the env set-up, "maintain", the search), then
writes them as a build does (the files, and the scenarios read from them for the bank cache). Prints
the machine, the command and the load average before and after; not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def build_once(tree: Path, kind: str, train: int, seed: int, workers: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "set"
        cmd = [sys.executable, "-m", "sadrl", "scenarios", "build", kind, "--train", str(train), "--test", "0",
               "--seed", str(seed), "--workers", str(workers), "--out", str(out)]
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        manifest = json.loads((out / "manifest.json").read_text())
        count = sum(part["count"] for split in manifest["splits"].values() for part in split.values())
        files = [f for f in out.rglob("*") if f.is_file() and f.name != "manifest.json"]
        size = sum(f.stat().st_size for f in files)
    return {"command": " ".join(["sadrl", *cmd[3:-2]]), "tree": str(tree), "kind": kind, "scenarios": count,
            "wall_s": wall, "scenarios_per_min": 60 * count / wall, "bytes_per_scenario": size / max(count, 1)}


def phases(kind: str, n: int, seed: int) -> dict:
    """Seconds spent in each phase of selecting ``n`` scenarios of ``kind`` (one thread)."""
    import torch

    from sadrl.bench import Timer
    from sadrl.scenarios import selection
    from sadrl.scenarios.parts import Part, write_part
    from sadrl.scenarios.synthetic import SyntheticConfig

    patched = {"generate": "drafting", "feasibility_problems": "feasibility", "unavoidable_at_start":
               "start check and env set-up", "maintain_outcomes": "maintain", "search": "search"}
    timers = {phase: Timer() for phase in patched.values()}
    saved = {name: getattr(selection, name) for name in patched}
    for name, phase in patched.items():
        setattr(selection, name, timers[phase].wrap(saved[name]))
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    try:
        scenarios, stats = selection.select_scenarios(kind, n, torch.Generator().manual_seed(seed), SyntheticConfig(),
                                              exclude_easy=True)
    finally:
        for name, fn in saved.items():
            setattr(selection, name, fn)
    selecting = time.perf_counter() - t0
    spent = {phase: timer.seconds for phase, timer in timers.items()}
    spent["other"] = selecting - sum(spent.values())
    with tempfile.TemporaryDirectory() as tmp:
        part = Part(tmp, "train", kind, n, 0, seed, seed, SyntheticConfig(), True, True)
        t0 = time.perf_counter()
        write_part(part, scenarios)
        spent["writing"] = time.perf_counter() - t0
    wall = selecting + spent["writing"]
    return {"kind": kind, "scenarios": n, "drafts": stats["generated"], "wall_s": wall, "phases_s": spent,
            "dropped": {k: stats[k] for k in ("easy", "unsolvable", "too_little_time", "infeasible")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=100, help="train scenarios per type")
    parser.add_argument("--kinds", nargs="+", default=["synthetic"], help="what to build (names sadrl takes)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout whose command is timed (default: this one)")
    parser.add_argument("--phases", type=int, default=0, help="also time the phases of selecting this many per type")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = parser.parse_args()

    from sadrl.bench import machine_info
    from sadrl.io import atomic_write_json

    info = machine_info("cpu")
    info["command"] = " ".join(["python", "scripts/bench_build.py", *sys.argv[1:]])
    info["load_average_before"] = os.getloadavg()
    print(f"machine: {info}")
    runs = []
    for kind in args.kinds:
        run = build_once(args.tree.resolve(), kind, args.train, args.seed, args.workers)
        runs.append(run)
        print(f"{run['command']} ({run['tree']}): {run['scenarios']} scenarios in {run['wall_s']:.1f} s, "
              f"{run['scenarios_per_min']:.0f}/min, {run['bytes_per_scenario'] / 1e3:.0f} kB per scenario", flush=True)
    profile = []
    for kind in (("A", "B", "cutout") if args.phases else ()):
        profile.append(phases(kind, args.phases, args.seed))
        print(f"{kind}: {args.phases} scenarios from {profile[-1]['drafts']} drafts in {profile[-1]['wall_s']:.1f} s: "
              + ", ".join(f"{k} {v:.1f} s" for k, v in profile[-1]["phases_s"].items()), flush=True)
    info["load_average_after"] = os.getloadavg()
    print(f"load average before {info['load_average_before']}, after {info['load_average_after']}")
    if args.json:
        atomic_write_json(args.json, {"machine": info, "builds": runs, "phases": profile})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
