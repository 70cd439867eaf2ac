"""How policies fail: the endings of the greedy episodes that miss the goal, by their lane changes.

    python scripts/failure_modes.py --set SET LABEL=POLICY ... --json results/learner/failure-modes.json

POLICY is what ``sadrl evaluate`` takes (a baseline, a checkpoint ``.pt``); a checkpoint runs with
its own options and shield. For each test type of the set: the episodes, G, and the episodes that
missed the goal, by ending and by what their lane changes did (``sadrl.episode_stats``): none
started, one or more started and none aborted, two or more started, one aborted by the shield,
the episode ended while a change (or its return) was running, a collision after an abort.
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
from sadrl.envs.metrics import REASONS, Termination  # noqa: E402
from sadrl.episode_stats import first_ending, first_episode, greedy_rollout, lane_change_events  # noqa: E402
from sadrl.evaluation_report import load_policy  # noqa: E402
from sadrl.experiments import source_commit  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from learner_sweep import test_banks  # noqa: E402  (scripts/, beside this file)

PATTERNS = ("kept the lane", "changed, no abort", "two or more changes", "an abort", "ended during a change",
            "collision after an abort")


def episodes(spec: str, bank) -> dict[str, torch.Tensor]:
    """The ending and the lane-change counts of the greedy episode of ``spec`` in each scenario of ``bank``."""
    td = greedy_rollout(load_policy(spec, bank)[0], bank)
    done = td["next", "done"][..., 0]
    steps = first_episode(done)
    started, aborted, changing = lane_change_events(td["next", "pilot", "direction"], td["pilot", "direction"][:, 0],
                                                    steps)
    return {"code": first_ending(done, td["next", "termination"]), "started": started, "aborted": aborted, "changing": changing}


def summarise(ep: dict[str, torch.Tensor]) -> dict:
    """The row of one policy on one type: G, the failures by ending and by lane-change pattern."""
    fail = ep["code"] != int(Termination.GOAL_REACHED)
    n = lambda m: int((m & fail).sum())  # noqa: E731
    endings = {r: n(ep["code"] == int(Termination[r.upper()])) for r in REASONS if r != "goal_reached"}
    endings["running"] = n(ep["code"] == 0)
    s, a = ep["started"], ep["aborted"]
    patterns = dict(zip(PATTERNS, (n(s == 0), n((s >= 1) & (a == 0)), n(s >= 2), n(a >= 1), n(ep["changing"]),
                                     n((a >= 1) & (ep["code"] == int(Termination.COLLISION))))))
    return {"episodes": int(fail.numel()), "goal": float((~fail).float().mean()), "failures": int(fail.sum()),
            "endings": endings, "patterns": patterns}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+", help="LABEL=POLICY")
    ap.add_argument("--set", required=True, help="a set folder (its test split)")
    ap.add_argument("--kinds", nargs="*", help="the test types to run (default: all of the set)")
    ap.add_argument("--json", default="results/learner/failure-modes.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    banks = {k: b for k, b in test_banks([args.set]).items() if not args.kinds or k in args.kinds}
    rows = []
    for item in args.policies:
        label, spec = item.split("=", 1)
        for kind, bank in banks.items():
            row = {"policy": label, "kind": kind, **summarise(episodes(spec, bank))}
            rows.append(row)
            print(f"{label} {kind}: G {row['goal']:.0%}; {row['failures']} failures: "
                  + ", ".join(f"{k} {v}" for k, v in {**row["endings"], **row["patterns"]}.items() if v), flush=True)
    out = {"machine": machine_info("cpu"), "commit": source_commit(), "set": Path(args.set).name,
           "command": "python scripts/failure_modes.py " + " ".join(f"{p.split('=', 1)[0]}=..." for p in args.policies)
           + f" --set {Path(args.set).name}" + (" --kinds " + " ".join(args.kinds) if args.kinds else ""),
           "rows": rows}
    atomic_write_json(ROOT / args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
