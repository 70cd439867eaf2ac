"""Evaluate the baseline policies on the default set's test split, per scenario type.

    python scripts/baselines.py            # writes results/baselines/default-test.json

The README's baseline table is regenerated from that file by ``python scripts/readme_tables.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from sadrl.bench import machine_info  # noqa: E402
from sadrl.evaluate import evaluate  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402
from sadrl.modules.baselines import RandomOption, RuleBasedDriver, maintain_policy, untrained_actor  # noqa: E402
from sadrl.modules.hierarchy import make_env  # noqa: E402
from sadrl.modules.shield import ShieldConfig  # noqa: E402
from sadrl.scenarios.building import ensure_default_set, KINDS  # noqa: E402
from sadrl.scenarios.cache import load_set  # noqa: E402


def main() -> int:
    torch.set_num_threads(1)
    folder = ensure_default_set()
    policies = {
        "maintain (no shield)": (maintain_policy, ShieldConfig(enabled=False)),
        "maintain": (maintain_policy, ShieldConfig()),
        "random": (lambda: RandomOption(seed=0), ShieldConfig()),
        "random (per step)": (lambda: RandomOption(seed=0, per_step=True), ShieldConfig()),
        "untrained actor": (None, ShieldConfig()),
        "rule-based": (RuleBasedDriver, ShieldConfig()),
        "rule-based (no shield)": (RuleBasedDriver, ShieldConfig(enabled=False)),
    }
    rows = []
    t0 = time.perf_counter()
    for kind in KINDS:
        bank = load_set(folder, split="test", kinds=[kind])
        for name, (make, shield) in policies.items():
            policy = untrained_actor(make_env(bank)[0]) if make is None else make()
            r = evaluate(policy, bank, shield=shield)
            rows.append({"kind": kind, "policy": name, "episodes": r.episodes, "shares": r.shares,
                         "interventions_per_episode": float(r.interventions.float().mean())})
            print(f"{kind:>12} {name:>24}: " + ", ".join(f"{k} {v:.0%}" for k, v in r.shares.items()))
    out = ROOT / "results" / "baselines" / "default-test.json"
    info = machine_info("cpu")
    info["command"] = "python scripts/baselines.py"
    atomic_write_json(out, {"machine": info, "set": folder.name, "split": "test", "rows": rows,
                            "seconds": time.perf_counter() - t0})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
