"""The same trained policies under the shield's return hold: G with and without it, weights unchanged.

    python scripts/return_hold.py LABEL=CKPT.pt ... --holds 0 6 --sets SET ... --json results/learner/return-hold.json

Each checkpoint runs with its own options, shield and observation, the shield's ``return_hold``
set to each value of ``--holds`` (seconds; 0: off); the baselines named among the policies
(``rule-based``, a constant option) run under the default shield with the same holds. G and the
collision share per test type of each set: what holding off the changes back towards the lane
just left does to a policy that was not trained with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import torch  # noqa: E402

from sadrl.bench import machine_info  # noqa: E402
from sadrl.evaluate import evaluate  # noqa: E402
from sadrl.evaluation_report import load_policy  # noqa: E402
from sadrl.experiments import source_commit  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from sadrl.modules.shield import ShieldConfig  # noqa: E402
from learner_sweep import test_banks  # noqa: E402  (scripts/, beside this file)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+", help="LABEL=POLICY: a checkpoint .pt or what `sadrl evaluate` takes")
    ap.add_argument("--holds", nargs="+", type=float, default=[0.0, 6.0])
    ap.add_argument("--sets", nargs="+", required=True, help="set folders (their test splits)")
    ap.add_argument("--json", default="results/learner/return-hold.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    banks = test_banks(args.sets)
    rows = []
    for item in args.policies:
        label, _, spec = item.rpartition("=")
        held = [{"policy": label or spec, "hold": hold, "types": {}} for hold in args.holds]
        for kind, bank in banks.items():
            policy, hierarchical = load_policy(spec, bank)  # once per set, then under each hold
            own = getattr(policy, "shield_config", None) or ShieldConfig()
            for row in held:
                result = evaluate(policy, bank, hierarchical=hierarchical,
                                  shield=dataclasses.replace(own, return_hold=row["hold"]))
                row["types"][kind] = {"goal": result.shares["goal_reached"], "collision": result.shares["collision"],
                                      "episodes": result.episodes}
        for row in held:
            rows.append(row)
            print(f"{row['policy']}, hold {row['hold']:g} s: " + ", ".join(
                f"{k} {v['goal']:.0%}" for k, v in row["types"].items()), flush=True)
    atomic_write_json(ROOT / args.json, {"machine": machine_info("cpu"), "commit": source_commit(),
                                         "sets": [Path(s).name for s in args.sets], "rows": rows,
                                         "command": "python scripts/return_hold.py " + " ".join(sys.argv[1:])})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
