"""Policies on real-road sets with open-loop replay and with reactive followers, side by side.

    python scripts/reactive_replay.py --sets SET [SET ...] --policies maintain rule-based CKPT.pt \\
        [--slots 4] [--json results/real-road/reactive.json]

Each policy runs once on every test scenario of each set twice: with every other vehicle replaying
its recording (the paper's set-up), then with up to ``--slots`` followers per episode switching
to IDM where they would drive into the ego (:mod:`sadrl.envs.reactive`). The README's table of
the two is regenerated from the JSON by ``python scripts/readme_tables.py``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from sadrl.bench import machine_info  # noqa: E402
from sadrl.envs.config import HighwayConfig  # noqa: E402
from sadrl.envs.reactive import ReactiveConfig  # noqa: E402
from sadrl.evaluation_report import evaluate_sets, load_splits  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", nargs="+", required=True, help="scenario set folders (their test split)")
    p.add_argument("--policies", nargs="+", default=["maintain", "rule-based"],
                   help="as for sadrl evaluate: baselines, options, checkpoints")
    p.add_argument("--names", nargs="*", default=[], help="a name for each policy in the table (default: as given)")
    p.add_argument("--slots", type=int, default=4, help="reactive followers at once per episode")
    p.add_argument("--json", default=str(ROOT / "results" / "real-road" / "reactive.json"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    names = dict(zip(args.policies, args.names))
    banks, _ = load_splits(args.sets, "test")
    rows, t0 = [], time.perf_counter()
    for slots in (0, args.slots):
        config = HighwayConfig(reactive=ReactiveConfig(vehicles=slots))
        for row in evaluate_sets(args.policies, banks, config=config):
            rows.append({**row, "policy": names.get(row["policy"], row["policy"]), "reactive": slots})
    info = machine_info("cpu")
    info["command"] = shlex.join(["python", "scripts/reactive_replay.py", *(sys.argv[1:] if argv is None else argv)])
    atomic_write_json(Path(args.json), {"machine": info, "slots": args.slots, "rows": rows,
                                        "seconds": time.perf_counter() - t0})
    for r in rows:
        print(f"{r['policy']:>24} {r['set']:>28} reactive {r['reactive']}: G {r['G_percent']:.1f} %, "
              f"collision {100 * r['collision']:.1f} % (at fault {100 * r['collision_at_fault']:.1f} %)")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
