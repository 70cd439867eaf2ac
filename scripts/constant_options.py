"""What choosing one constant option per scenario can reach: each constant option's G, and the union.

    python scripts/constant_options.py --sets SET ... --json results/learner/constant-options.json

Each option of ``sadrl.trainers.teachers.CONSTANT_OPTIONS`` is asked for at every step (the shield
replacing it while it is not allowed) in every test scenario of the sets, and the rule-based driver
beside them. The union is the share of scenarios at least one of them solves: the G of a policy
that picks, per scenario, the right constant option (the ``best-option`` teacher's choice, made
with the scenario's future known), the ceiling of what a side-and-speed choice can give.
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
from sadrl.experiments import source_commit  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from sadrl.trainers.teachers import CONSTANT_OPTIONS, constant_options_solved  # noqa: E402
from learner_sweep import test_banks  # noqa: E402  (scripts/, beside this file)


def solved(bank) -> dict[str, torch.Tensor]:
    """``{policy: (S,) bool}``: which scenarios of ``bank`` each constant option and the rule-based driver solve."""
    return dict(zip((*CONSTANT_OPTIONS, "rule-based"), constant_options_solved(bank, rule_based=True)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", nargs="+", required=True, help="set folders (their test split)")
    ap.add_argument("--json", default="results/learner/constant-options.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for kind, bank in test_banks(args.sets).items():
        ok = solved(bank)
        union = torch.stack([ok[n] for n in CONSTANT_OPTIONS]).any(0)
        row = {"kind": kind, "episodes": int(union.numel()), "goal": {n: float(v.float().mean()) for n, v in ok.items()},
               "union": float(union.float().mean()), "union_with_rule": float((union | ok["rule-based"]).float().mean())}
        rows.append(row)
        print(f"{kind}: " + ", ".join(f"{n} {v:.0%}" for n, v in row["goal"].items()) + f"; union {row['union']:.0%}",
              flush=True)
    atomic_write_json(ROOT / args.json, {
        "machine": machine_info("cpu"), "commit": source_commit(), "options": list(CONSTANT_OPTIONS), "rows": rows,
        "command": "python scripts/constant_options.py --sets " + " ".join(Path(s).name for s in args.sets)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
