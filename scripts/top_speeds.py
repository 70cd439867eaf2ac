"""How fast policies drive: the top speed of each greedy episode on each test type of a set.

    python scripts/top_speeds.py --set SET LABEL=POLICY ... --json results/learner/top-speeds.json

POLICY is what ``sadrl evaluate`` takes (a baseline, a checkpoint ``.pt``); a checkpoint runs
with its own options and shield. Per test type: the median, 90th percentile and highest of the
episodes' top speeds [m/s], the share of episodes above ``--above`` (38 m/s: about the speed at
which braking at 8 m/s^2 no longer stops within 100 m of view) and G.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import torch  # noqa: E402

from sadrl.bench import machine_info  # noqa: E402
from sadrl.envs.metrics import Termination  # noqa: E402
from sadrl.episode_stats import first_ending, first_episode, greedy_rollout  # noqa: E402
from sadrl.evaluation_report import load_policy  # noqa: E402
from sadrl.experiments import source_commit  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from learner_sweep import test_banks  # noqa: E402  (scripts/, beside this file)


def top_speeds(spec: str, bank) -> tuple[torch.Tensor, torch.Tensor]:
    """``(top speed, termination code)`` of the greedy episode of ``spec`` in each scenario of ``bank``."""
    td = greedy_rollout(load_policy(spec, bank)[0], bank)
    done = td["next", "done"][..., 0]
    first = first_episode(done)
    speed = torch.where(first, td["next", "state", "ego", "v"], 0.0).amax(1)
    return speed, first_ending(done, td["next", "termination"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+", help="LABEL=POLICY")
    ap.add_argument("--set", required=True, help="a set folder (its test split)")
    ap.add_argument("--above", type=float, default=38.0)
    ap.add_argument("--json", default="results/learner/top-speeds.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    banks = test_banks([args.set])
    rows = []
    for item in args.policies:
        label, spec = item.split("=", 1)
        for kind, bank in banks.items():
            v, code = top_speeds(spec, bank)
            row = {"policy": label, "kind": kind, "episodes": int(v.numel()), "median": float(v.median()),
                   "p90": float(v.quantile(0.9)), "max": float(v.max()),
                   "share_above": float((v > args.above).float().mean()),
                   "goal": float((code == int(Termination.GOAL_REACHED)).float().mean())}
            rows.append(row)
            print(f"{label} {kind}: top speed median {row['median']:.1f}, p90 {row['p90']:.1f}, max {row['max']:.1f} m/s; "
                  f"{row['share_above']:.0%} above {args.above:g}; G {row['goal']:.0%}", flush=True)
    out = {"machine": machine_info("cpu"), "commit": source_commit(), "set": Path(args.set).name, "above": args.above,
           "command": "python scripts/top_speeds.py " + " ".join(
               f"{p.split('=', 1)[0]}=..." for p in args.policies) + f" --set {Path(args.set).name}", "rows": rows}
    atomic_write_json(ROOT / args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
