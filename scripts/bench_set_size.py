"""What a set's size costs before and while training: loading its split, building the env on it, a step.

    python scripts/bench_set_size.py SET[:SPLIT] ... [--batch 256] [--tree ../other-checkout]
                                     [--json results/bench/set-size-cpu.json]

For each set (``default`` is the embedded default set; the split is ``train`` unless named), in a
fresh process each (``--tree``: another checkout's code on ``PYTHONPATH``, to compare): the time of
:func:`sadrl.scenarios.cache.load_set` with its bank cache in place (after an untimed load that
writes it where missing), of building the hierarchical env on the bank (``make_env``, eager:
the other vehicles' lane orders, the start states), and of an eager step of "maintain" at
``--batch`` sub-envs (median of 200 after 20). Prints the machine, the command and the load
average; not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHILD = r"""
import json, statistics, sys, time
import torch
torch.set_num_threads(int(sys.argv[4]))
from sadrl.envs.config import HighwayConfig
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.scenarios.building import ensure_default_set
from sadrl.scenarios.cache import load_set
folder = ensure_default_set(stream=None) if sys.argv[1] == "default" else sys.argv[1]
load_set(folder, sys.argv[2])  # writes the cache where it is missing
t0 = time.perf_counter(); bank = load_set(folder, sys.argv[2]); load = time.perf_counter() - t0
t0 = time.perf_counter()
env, pilot = make_env(bank, batch_size=int(sys.argv[3]), config=HighwayConfig(compile=False))
build = time.perf_counter() - t0
run, td = hierarchical_policy(maintain_policy(), pilot), env.reset()
times = []
for k in range(220):
    t0 = time.perf_counter()
    td = env.step_and_maybe_reset(run(td))[1]
    if k >= 20:
        times.append(time.perf_counter() - t0)
S, N, T = bank.veh_x.shape
print(json.dumps({"scenarios": S, "vehicles": N, "steps": T, "load_s": load, "env_build_s": build,
                  "step_ms": 1000 * statistics.median(times)}))
"""


def measure(tree: Path, folder: str, split: str, batch: int, threads: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", CHILD, folder, split, str(batch), str(threads)], cwd=tree, env=env,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets", nargs="+", help="SET[:SPLIT] (a set folder, or default)")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1, help="torch's threads (the trainer's default: 1)")
    ap.add_argument("--tree", default=None, help="another checkout whose code to time")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from sadrl.bench import machine_info
    from sadrl.io import atomic_write_json

    tree = Path(args.tree).resolve() if args.tree else ROOT
    load_before = os.getloadavg()[0]
    rows = []
    for item in args.sets:
        folder, _, split = item.partition(":")
        row = {"set": Path(folder).name, "split": split or "train",
               **measure(tree, folder, split or "train", args.batch, args.threads)}
        rows.append(row)
        print(f"{row['set']}/{row['split']}: {row['scenarios']} scenarios ({row['vehicles']} vehicles, {row['steps']} "
              f"steps padded): load {row['load_s']:.1f} s, env build {row['env_build_s']:.1f} s, "
              f"step {row['step_ms']:.1f} ms at B = {args.batch}", flush=True)
    machine = {**machine_info("cpu"), "threads": args.threads,
               "command": "python scripts/bench_set_size.py " + " ".join(sys.argv[1:])}
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()
    out = {"machine": machine, "commit": commit or None, "batch": args.batch, "rows": rows,
           "load_before": load_before, "load_after": os.getloadavg()[0]}
    print(f"{machine['cpu']}, {machine['cores']} cores, torch {machine['torch']}, {args.threads} thread(s); "
          f"load {load_before:.2f} before, {out['load_after']:.2f} after; code {out['commit']}")
    if args.json:
        atomic_write_json(ROOT / args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
