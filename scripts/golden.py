"""The behaviour record: what fixed seeds give today, so a change that should not alter results can be checked.

It records, for scenarios generated in memory with a fixed seed, the termination code of every
episode under three baselines (maintain, random, rule-based), and, for a short run of each
trainer on a fixed seed, the last logged losses and a checksum of the trained actor.
``tests/test_behaviour.py`` recomputes the same and compares with ``tests/golden/behaviour.json``.

    python scripts/golden.py            # print the record
    python scripts/golden.py --write    # overwrite tests/golden/behaviour.json (only after a change
                                        # that is meant to alter results, saying so in the commit)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from pathlib import Path

import torch

RECORD = Path(__file__).resolve().parents[1] / "tests" / "golden" / "behaviour.json"
TRAINERS = ("a2c", "ppo", "dqn", "qrdqn")
LOSSES = ("train/loss_objective", "train/loss_critic", "train/loss", "train/loss_entropy")


def episodes() -> dict[str, list[int]]:
    """Termination code and length of each episode of the baselines on 8 scenarios per synthetic type (seed 7)."""
    from sadrl.evaluate import evaluate
    from sadrl.modules.baselines import RandomOption, RuleBasedDriver, maintain_policy
    from sadrl.scenarios.builders import make_bank
    from sadrl.scenarios.synthetic import generate

    gen = torch.Generator().manual_seed(7)
    bank = make_bank([generate(kind, gen) for kind in ("A", "B", "cutout") for _ in range(8)])
    policies = {"maintain": maintain_policy(), "random": RandomOption(seed=3), "rule-based": RuleBasedDriver()}
    out = {}
    for name, policy in policies.items():
        result = evaluate(policy, bank)
        out[name] = {"codes": result.codes.tolist(), "steps": result.steps.tolist()}
    return out


def training(folder: Path) -> dict[str, dict[str, float]]:
    """Last losses and actor checksum of 1280 frames of each trainer (seed 5, random traffic)."""
    from sadrl.trainers.checkpoints import load_checkpoint
    from sadrl.trainers.compose import SCRATCH_CONFIGS, compose_config

    out = {}
    for algo in TRAINERS:
        overrides = ["seed=5", "scenarios.source=random", "env.batch_size=4", "env.compile=false",
                     "collector.frames_per_batch=320", "collector.total_frames=1280", "eval.interval_frames=640",
                     "checkpoint.interval_frames=1280", f"checkpoint.path={folder}/{algo}.pt", "logger.backend=none"]
        if algo in ("dqn", "qrdqn"):
            overrides += ["buffer.learn_start=320", "buffer.batch_size=64", "loss.updates_per_batch=2"]
        last = train(compose_config(SCRATCH_CONFIGS[algo], overrides), algo)
        state = load_checkpoint(folder / f"{algo}.pt")
        actor = state["actor"] if "actor" in state else state["qnet"]
        row = {k: float(last[k]) for k in LOSSES if k in last}
        row.update({k: float(v) for k, v in last.items() if k.startswith(("train/share", "train/episodes", "test/share"))})
        row["actor_abs_sum"] = float(sum(v.double().abs().sum() for v in actor.values()))
        out[algo] = row
    return out


def train(cfg, algo: str) -> dict:
    """One training run; returns the last logged values (the trainers' entry, in one place)."""
    import importlib

    return importlib.import_module(f"sadrl.trainers.{algo}").main(cfg)


def record() -> dict:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        return {"episodes": episodes(), "training": training(Path(tmp))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"overwrite {RECORD.name}")
    args = parser.parse_args(argv)
    data = record()
    text = json.dumps(data, indent=1, sort_keys=True)
    text = re.sub(r"\[\s*([-0-9.,\s]+?)\s*\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text) + "\n"
    if args.write:
        RECORD.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
