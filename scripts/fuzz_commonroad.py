"""Fuzz the CommonRoad reader and the conversion to a bank with mutated copies of the shared recordings.

    python scripts/fuzz_commonroad.py [--count 10000] [--seed 0] [--shared ../shared/scenarios]
                                      [--json results/fuzz/commonroad.json]

Input ``i`` is a mutation (:func:`sadrl.scenarios.commonroad_fuzz.mutate`) of recording ``i mod R``
of ``commonroad/`` and ``commonroad-synthetic/``, with its own generator seeded from ``seed``
and ``i``. Each is read, converted into a bank and validated; the counts per outcome
(CommonRoadError, loaded, nothing to convert, other) are printed per kind of mutation, with a
sample of each "other", the slowest input and the largest bank, the machine and the command.
Exits 1 if any input ended in "other". Not a test (the test runs a few hundred).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "scenarios")
    parser.add_argument("--json", default=None, help="also write the counts to this JSON file")
    args = parser.parse_args()
    import torch

    from sadrl.bench import machine_info
    from sadrl.scenarios.commonroad_fuzz import fuzz

    torch.set_num_threads(1)
    files = sorted(p for d in ("commonroad", "commonroad-synthetic") for p in (args.shared / d).glob("*.xml"))
    if not files:
        print(f"no recordings under {args.shared}", file=sys.stderr)
        return 2
    bases = {p.name: p.read_bytes() for p in files}
    counts, per_kind, samples = Counter(), Counter(), {}
    slowest, largest, t0 = (0.0, ""), (0, ""), time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sadrl-fuzz-") as work:
        for i, _, name, kind, out in fuzz(bases, args.count, args.seed, Path(work)):
            counts[out.outcome] += 1
            per_kind[kind, out.outcome] += 1
            label = f"input {i} ({kind} of {name})"
            if out.outcome == "other" and len(samples) < 20:
                samples.setdefault(out.detail.split(":")[0] + f" [{kind}]", f"{label}: {out.detail}")
            slowest = max(slowest, (out.seconds, label))
            largest = max(largest, (out.bank_bytes, label))
            if (i + 1) % 500 == 0:
                print(f"{i + 1}/{args.count} inputs, {time.perf_counter() - t0:.0f} s: {dict(counts)}", flush=True)
    wall = time.perf_counter() - t0
    info = machine_info("cpu")
    info["command"] = " ".join(["python", "scripts/fuzz_commonroad.py"] + sys.argv[1:])
    print(f"\n{args.count} inputs (seed {args.seed}, {len(files)} recordings) in {wall:.0f} s")
    for outcome in ("CommonRoadError", "loaded", "nothing to convert", "other"):
        print(f"  {outcome:<20} {counts[outcome]:>6}")
    kinds = sorted({k for k, _ in per_kind})
    print("per mutation: " + ", ".join(
        f"{k} {per_kind[k, 'CommonRoadError']}/{per_kind[k, 'loaded'] + per_kind[k, 'nothing to convert']}"
        f"/{per_kind[k, 'other']}" for k in kinds) + "  (CommonRoadError/loaded/other)")
    for sample in samples.values():
        print(f"  other: {sample}")
    print(f"slowest: {slowest[0]:.2f} s ({slowest[1]}); largest bank: {largest[0]} bytes ({largest[1]})")
    print(f"machine: {info['cpu']}, {info['cores']} cores, 1 thread, torch {info['torch']}, python {info['python']}")
    print(f"command: {info['command']}")
    if args.json:
        from sadrl.io import atomic_write_json

        atomic_write_json(args.json, {
            "machine": info, "seed": args.seed, "count": args.count, "recordings": [p.name for p in files],
            "wall_s": wall, "outcomes": dict(counts),
            "per_kind": {k: {o: n for (kk, o), n in per_kind.items() if kk == k} for k in kinds},
            "other_samples": list(samples.values()), "slowest_s": slowest[0], "slowest": slowest[1],
            "largest_bank_bytes": largest[0]})
        print(f"wrote {args.json}")
    return 1 if counts["other"] else 0


if __name__ == "__main__":
    sys.exit(main())
