"""Where the time of a step and of an A2C run goes: per-phase timings, printed and written as JSON.

    python scripts/profile_stack.py --json results/bench/profile-cpu.json [--batch 4096] [--threads 2]

Part 1, the hierarchical stack (the setting of ``sadrl bench stack``: 24 other vehicles, the masked
actor, the decision rule, the pilot, the shield, the env, compiled), ``env.rollout`` at one batch
size: each part's own time per step, measured by timers around it (``perf_counter``), and the
rest of the step (TorchRL's ``rollout``/``step`` machinery: spec checks, tensordict copies,
``step_mdp``) as the difference to the rollout's wall time.

Part 2, ``python -m sadrl.trainers.a2c --config-name a2c_scratch`` (A2C from scratch) with its
defaults for ``--frames`` frames, under cProfile in this process: the cumulative time of the trainer's phases (imports and set loading, building
and compiling, collecting, the advantages, the loss and its backward pass, the optimiser, the
test evaluations), each a named function of the code.

The figures depend on the load of the machine: the script prints the load average before and
after; measure with nothing else running.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from sadrl.bench import Timer, script_machine  # noqa: E402
from sadrl.io import atomic_write_json  # noqa: E402


@torch.no_grad()
def profile_stack(B: int, steps: int, compile: bool) -> dict:
    from sadrl.envs.config import HighwayConfig
    from sadrl.modules.hierarchy import hierarchical_policy, make_env
    from sadrl.modules.networks import make_option_actor
    from sadrl.scenarios.builders import random_traffic_bank

    bank = random_traffic_bank(64, num_vehicles=24, horizon=300, seed=0)
    env, pilot = make_env(bank, batch_size=B, config=HighwayConfig(compile=compile), seed=0)
    actor = make_option_actor(env)
    run = hierarchical_policy(actor, pilot)
    base, shield = env.base_env, env.transform[-1]
    parts = {
        "actor (MLP, masked sampling)": (run.module[0], "forward"),
        "decision rule": (run.module[1], "forward"),
        "pilot": (run.module[2], "forward"),
        "shield: mask of the next state": (shield, "_step"),
        "shield: replacing masked options": (shield, "_inv_call"),
        "env core (dynamics, geometry, collisions, observation)": (base, "_step"),
        "env: partial resets": (base, "_reset"),
    }
    env.rollout(5, run, break_when_any_done=False)  # warm-up and compilation
    timers = {}
    for name, (obj, attr) in parts.items():
        timers[name] = Timer()
        setattr(obj, attr, timers[name].wrap(getattr(obj, attr)))
    t0 = time.perf_counter()
    env.rollout(steps, run, break_when_any_done=False)
    wall = time.perf_counter() - t0
    rows = [{"part": name, "ms_per_step": 1e3 * t.seconds / steps, "share": t.seconds / wall} for name, t in timers.items()]
    inner = sum(t.seconds for t in timers.values())
    rows.append({"part": "TorchRL rollout/step machinery (the rest)", "ms_per_step": 1e3 * (wall - inner) / steps,
                 "share": (wall - inner) / wall})
    return {"B": B, "steps": steps, "compiled": compile, "ms_per_step": 1e3 * wall / steps,
            "env_steps_per_s": B * steps / wall, "parts": rows}


#: Phases of an A2C run: (label, file fragment, function name) of the code that runs each.
A2C_PHASES = (
    ("set loading", "scenarios/cache.py", "load_set"),
    ("env and policy building", "trainers/setup.py", None),
    ("collecting (policy, pilot, shield, env)", "torchrl/collectors", "iterator"),
    ("advantages over decisions", "trainers/returns.py", "decision_advantages"),
    ("loss forward", "torchrl/objectives/a2c.py", "forward"),
    ("backward", "torch/_tensor.py", "backward"),
    ("optimiser step", "torch/optim/adam.py", "step"),
    ("test evaluations", "trainers/evaluation.py", None),
    ("checkpoints", "trainers/checkpoints.py", "save_checkpoint"),
)


def profile_a2c(frames: int) -> dict:
    from sadrl.trainers import a2c
    from sadrl.trainers.compose import compose_config

    cfg = compose_config("a2c_scratch", [f"collector.total_frames={frames}", "logger.backend=none",
                                 "checkpoint.path=/tmp/sadrl-profile-a2c.pt"])
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.runcall(a2c.main, cfg)
    wall = time.perf_counter() - t0
    stats = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    rows = []
    for label, fragment, name in A2C_PHASES:
        hits = [v[3] for (f, _, n), v in stats.items() if fragment in f and (name is None or n == name)]
        # The outermost call holds the phase: the largest cumulative time among the matches.
        rows.append({"phase": label, "seconds": max(hits, default=0.0)})
    return {"frames": frames, "wall_s_in_process": wall, "phases": rows}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=200_000, help="A2C frames for part 2 (0: skip it)")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    info = script_machine("scripts/profile_stack.py")
    stack = profile_stack(args.batch, args.steps, not args.no_compile)
    print(f"\nstack, B = {stack['B']}: {stack['ms_per_step']:.2f} ms/step, {stack['env_steps_per_s']:,.0f} env-steps/s")
    for r in stack["parts"]:
        print(f"  {r['part']:<58} {r['ms_per_step']:8.3f} ms  {100 * r['share']:5.1f} %")
    out = {"machine": info, "stack": stack}
    if args.frames:
        a2c = profile_a2c(args.frames)
        print(f"\nA2C, {a2c['frames']:,} frames: {a2c['wall_s_in_process']:.1f} s in this process (imports excluded)")
        for r in a2c["phases"]:
            print(f"  {r['phase']:<45} {r['seconds']:7.2f} s")
        out["a2c"] = a2c
    out["machine"]["load_after"] = os.getloadavg()
    if args.json:
        atomic_write_json(ROOT / args.json, out)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
