"""Several trained option actors as one policy: greedy over the sum of their log-probabilities.

    python scripts/ensemble_clones.py CKPT.pt ... --sets SET ... --json results/learner/ensemble.json

Each checkpoint's actor scores the options the shield allows; the ensemble takes the option whose
summed log-probability is highest, with the first checkpoint's options, shield and observation. G
and the collision share per test type of each set, beside each member's own G: whether the seeds'
misses are their own (an ensemble gains) or shared (it does not).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from tensordict.nn import TensorDictModuleBase  # noqa: E402

from sadrl.bench import machine_info  # noqa: E402
from sadrl.evaluate import evaluate  # noqa: E402
from sadrl.evaluation_report import checkpoint_policy  # noqa: E402
from sadrl.experiments import source_commit  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from learner_sweep import test_banks  # noqa: E402  (scripts/, beside this file)


class Ensemble(TensorDictModuleBase):
    """Greedy over the summed log-probabilities of ``actors`` (option actors) on the allowed options."""

    def __init__(self, actors: list):
        super().__init__()
        self.actors = torch.nn.ModuleList(actors)
        first = actors[0]
        self.decision_period, self.option_config, self.shield_config = (first.decision_period, first.option_config,
                                                                         first.shield_config)
        self.neighbor_motion = getattr(first, "neighbor_motion", False)
        self.in_keys = sorted({k for a in actors for k in a.in_keys}, key=str)
        self.out_keys = ["option"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        mask = tensordict.get("action_mask")
        total = torch.zeros(mask.shape, device=mask.device)
        for actor in self.actors:
            logits = actor.get_dist(tensordict.select(*actor.in_keys, strict=False).clone()).logits
            total = total + torch.log_softmax(torch.where(mask, logits, -1e9), -1)
        return tensordict.set("option", torch.where(mask, total, -torch.inf).argmax(-1))


def row(policy, bank) -> dict:
    result = evaluate(policy, bank, options=policy.option_config, shield=policy.shield_config)
    return {"goal": result.shares["goal_reached"], "collision": result.shares["collision"], "episodes": result.episodes}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--sets", nargs="+", required=True, help="set folders (their test splits)")
    ap.add_argument("--json", default="results/learner/ensemble.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    out = {"machine": machine_info("cpu"), "commit": source_commit(), "sets": [Path(s).name for s in args.sets],
           "checkpoints": args.checkpoints, "types": {}}
    for kind, bank in test_banks(args.sets).items():
        members = [checkpoint_policy(c, bank)[0] for c in args.checkpoints]
        out["types"][kind] = {"ensemble": row(Ensemble(members), bank), "members": [row(m, bank) for m in members]}
        t = out["types"][kind]
        print(f"{kind}: ensemble {t['ensemble']['goal']:.0%}; members "
              + ", ".join(f"{m['goal']:.0%}" for m in t["members"]), flush=True)
    atomic_write_json(ROOT / args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
