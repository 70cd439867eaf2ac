"""Where the high-level actor's time goes at one batch size: printed, and written as JSON.

    python scripts/profile_actor.py --json results/bench/profile-actor-cpu.json [--batch 4096] [--threads 2]

The actor of ``sadrl bench stack`` (the observation flattened, the MLP 64 x 64, ``MaskedCategorical``
over the twelve options, a sample and its log-probability) on the reset states of the benchmark's
env, each part timed alone (the median of five rounds of ``--calls`` calls). Sampling is split
into what ``torch.multinomial`` does for one sample a row: one exponential variate per option
(``Tensor.exponential_``), then the argmax of the probabilities divided by them. The last row is
not the actor: the inverse-CDF draw (one uniform variate a row against the cumulative
probabilities) that a sampler could use instead; it draws other samples from the same seed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from sadrl.bench import script_machine  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402


def ms_per_call(fn, calls: int) -> float:
    for _ in range(10):
        fn()
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        rounds.append((time.perf_counter() - t0) / calls * 1e3)
    return statistics.median(rounds)


@torch.no_grad()
def profile_actor(B: int, calls: int) -> dict[str, float]:
    from torchrl.modules import MaskedCategorical

    from sadrl.envs.config import HighwayConfig
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.networks import make_option_actor
    from sadrl.scenarios.builders import random_traffic_bank

    bank = random_traffic_bank(64, num_vehicles=24, horizon=300, seed=0)
    env, _ = make_env(bank, batch_size=B, config=HighwayConfig(compile=False), seed=0)
    actor = make_option_actor(env)
    td = env.reset()
    logits_of = actor.module[0]
    flatten, mlp = logits_of.module[0], logits_of.module[1].module
    out = logits_of(td.clone(False))
    features, logits, mask = out["features"], out["logits"], out["action_mask"]
    dist = MaskedCategorical(logits=logits, mask=mask)
    probs, option = dist.probs, dist.sample()
    noise = torch.empty_like(probs).exponential_(1)
    return {
        "the actor, in all": ms_per_call(lambda: actor(td.clone(False)), calls),
        "flattening the observation": ms_per_call(lambda: flatten(td.clone(False)), calls),
        "MLP": ms_per_call(lambda: mlp(features), calls),
        "MaskedCategorical (masked logits)": ms_per_call(lambda: MaskedCategorical(logits=logits, mask=mask), calls),
        "probabilities (softmax)": ms_per_call(lambda: torch.softmax(dist.logits, -1), calls),
        "sample: one exponential variate per option": ms_per_call(lambda: torch.empty_like(probs).exponential_(1),
                                                                   calls),
        "sample: argmax of probabilities / variates": ms_per_call(lambda: (probs / noise).argmax(-1), calls),
        "log-probability": ms_per_call(lambda: dist.log_prob(option), calls),
        "(not used) inverse-CDF draw, one uniform variate a row": ms_per_call(
            lambda: (probs.cumsum(-1) < torch.rand(B, 1, dtype=probs.dtype)).sum(-1), calls),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    info = script_machine("scripts/profile_actor.py")
    parts = profile_actor(args.batch, args.calls)
    for name, ms in parts.items():
        print(f"{ms:8.3f} ms  {name}")
    info["load_after"] = os.getloadavg()
    print(f"B = {args.batch}; load {info['load_after'][0]:.2f} after; {info['command']}")
    if args.json:
        atomic_write_json(args.json, {"machine": info, "B": args.batch, "ms_per_call": parts})


if __name__ == "__main__":
    main()
