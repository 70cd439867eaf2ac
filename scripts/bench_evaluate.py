"""``sadrl evaluate`` end to end, and the env-steps/s of its stepping loop.

    python scripts/bench_evaluate.py [--repeats 3] [--rows 4096] [--tree ../other-checkout] [--device cuda]
                                     [--json results/bench/evaluate-cpu.json]

The command ``sadrl evaluate maintain random rule-based --sets default`` (the embedded default
set's test split) runs as a subprocess, ``--repeats`` times after one untimed run (the set and
its caches built): wall clock from start to exit, the median. ``--tree`` runs the command of
another checkout (its ``sadrl`` on ``PYTHONPATH``) instead, to compare; the stepping rate is then
not measured. The stepping rate is measured in this process: the three policies on the test split
with :func:`sadrl.evaluate.evaluate_policies` as the command runs them (policies x scenarios rows),
and on the split's scenarios repeated to about ``--rows`` rows (a larger set), eager as the command
runs by default and again compiled (``sadrl evaluate --compile``: the env core, the pilot and the
shield through ``torch.compile``), counting every sub-env step (the batch's rows times the steps
until its last episode ended) over the time of the call less that of building its env; the first
call of each, which compiles and fills the bank's caches, is timed apart (``first_wall_s``). Prints
the machine, the command and the load average; not a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

POLICIES = ["maintain", "random", "rule-based"]


def command_wall(tree: Path, repeats: int, device: str = "cpu") -> dict:
    """Median wall clock of the command run from ``tree``, start to exit, after an untimed run."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    on = [] if device == "cpu" else ["--device", device]  # older checkouts ran on the CPU only
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "sadrl", "evaluate", *POLICIES, "--sets", "default", *on,
               "--out", f"{out}/evaluation"]
        times = []
        for k in range(repeats + 1):
            t0 = time.perf_counter()
            subprocess.run(cmd, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            if k:  # the first run builds what is missing
                times.append(time.perf_counter() - t0)
    return {"command": " ".join(["python -m sadrl evaluate", *POLICIES, "--sets default", *on]), "tree": str(tree),
            "repeats": repeats, "wall_s": statistics.median(times), "wall_s_all": times}


def stepping_rate(target_rows: int | None, repeats: int, device: str = "cpu", compile: bool = False) -> dict:
    """Env-steps/s of :func:`evaluate_policies` with the three policies on the test split (``target_rows``
    None) or on its scenarios repeated to about ``target_rows`` rows; ``compile``: as ``--compile`` runs."""
    import torch

    from sadrl.envs.config import HighwayConfig
    from sadrl.evaluate import evaluate_policies
    from sadrl.evaluation_report import load_policy
    from sadrl.modules.hierarchy import make_env
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    bank = load_set(ensure_default_set(), "test").to(device)
    copies = 1 if target_rows is None else max(1, target_rows // (len(POLICIES) * bank.batch_size[0]))
    bank = bank[torch.arange(bank.batch_size[0]).repeat(copies)] if copies > 1 else bank  # a larger set
    policies = [load_policy(spec, bank)[0].to(device) for spec in POLICIES]
    rows = len(policies) * bank.batch_size[0]
    limit = int(bank.horizon.max()) + 1
    runs, config, first = [], HighwayConfig(compile=compile), None
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        make_env(bank, batch_size=rows, device=device, config=config)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        results = evaluate_policies(policies, bank, batch_size=rows, device=device, config=config)
        wall = time.perf_counter() - t0
        first = wall if first is None else first
        steps = max(int(r.steps.max()) if bool((r.codes != 0).all()) else limit for r in results)
        if k:  # the first call warms up
            runs.append({"wall_s": wall, "env_build_s": build, "steps": steps,
                         "env_steps_per_s": rows * steps / max(wall - build, 1e-9)})
    best = sorted(runs, key=lambda r: r["env_steps_per_s"])[len(runs) // 2]
    return {"rows": rows, "threads": torch.get_num_threads(), "compiled": compile, "first_wall_s": first, **best}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each measurement (median)")
    parser.add_argument("--rows", type=int, default=4096, help="rows of the larger stepping measurement")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout whose command is timed (default: this one)")
    parser.add_argument("--device", default="cpu", help="where the command and the stepping run, e.g. cuda")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = parser.parse_args()

    import torch

    from sadrl.bench import machine_info

    torch.set_num_threads(1)  # as sadrl evaluate runs by default
    info = machine_info(args.device)
    info["command"] = " ".join(["python", "scripts/bench_evaluate.py", *sys.argv[1:]])
    info["load_average_before"] = os.getloadavg()
    print(f"machine: {info}")
    out = {"machine": info, "command": command_wall(args.tree.resolve(), args.repeats, args.device)}
    print(f"{out['command']['command']} ({out['command']['tree']}): {out['command']['wall_s']:.2f} s wall, "
          f"median of {args.repeats}")
    if args.tree.resolve() == ROOT:
        out["stepping"] = []
        for target, compiled in ((None, False), (args.rows, False), (args.rows, True)):
            rate = stepping_rate(target, args.repeats, args.device, compiled)
            out["stepping"].append(rate)
            print(f"stepping{' compiled' if compiled else ''}: {rate['rows']} rows x {rate['steps']} steps, "
                  f"{rate['env_steps_per_s']:,.0f} env-steps/s ({rate['wall_s']:.2f} s, env build "
                  f"{rate['env_build_s']:.2f} s; first call {rate['first_wall_s']:.1f} s)")
    info["load_average_after"] = os.getloadavg()
    print(f"load average before {info['load_average_before']}, after {info['load_average_after']}")
    if args.json:
        from sadrl.io import atomic_write_json

        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
