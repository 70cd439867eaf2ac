"""A2C end to end (collect, loss, update): sadrl's TorchRL trainer beside Stable-Baselines3's A2C.

    python scripts/bench_a2c.py [--frames 1000000] [--threads 2] [--sb3-frames 20000] [--device cuda]
                                [--json results/bench/a2c-cpu.json]

Both train on the embedded default set's train split. sadrl: ``python -m sadrl.trainers.a2c
--config-name a2c_scratch`` (A2C from scratch, no warm start) for ``--frames`` with its defaults and
with the settings it had before options ran until they end (:data:`SETTINGS`), and the default run,
``python -m sadrl.trainers.a2c`` as it is (the clone of the best-option teacher, then 200,000 frames
of A2C); each as a whole command: wall clock from start to exit with an empty torch compile cache
and again with the cache the first run left, and the steady-state frames/s over the last 10 updates.
SB3: ``A2C("MultiInputPolicy")`` (its defaults: 5 steps per update) on 8 gymnasium views
``sadrl/HighwayOptions-v0`` in a ``DummyVecEnv``, the paper's own stack (SB3 needs ``pip install
stable-baselines3``; without it that row is skipped). Prints the figures with the machine and the
command; not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


#: The trainer's settings measured: its defaults, and the settings it had before options ran until they end.
SETTINGS = {
    "defaults": [],
    "before: a decision every step, 1,024 sub-envs x 16 steps per batch":
        ["options.decision_period=0.1", "env.batch_size=1024", "collector.frames_per_batch=16384"],
}


def bench_sadrl(label: str, overrides: list[str], frames: int | None, threads: int, device: str = "cpu",
                config: str | None = "a2c_scratch") -> dict:
    """One setting of ``python -m sadrl.trainers.a2c --config-name CONFIG`` (``config`` None: the
    command as it is, the default run, with its own frame budget when ``frames`` is None too): wall
    clock of the whole command, from start to exit (a subprocess: imports, set loading, the warm
    start, compilation included), with an empty torch compile cache (cold) and again with the cache
    it left (warm, :func:`sadrl.bench.cold_and_warm`), and the warm run's steady-state rate over its
    last 10 updates (read from its CSV log)."""
    import csv
    import tempfile

    from sadrl.bench import cold_and_warm
    from sadrl.trainers.compose import compose_config

    named = ["--config-name", config] if config else []
    budget = [] if frames is None else [f"collector.total_frames={frames}", f"eval.interval_frames={10 * frames}",
                                        f"checkpoint.interval_frames={10 * frames}"]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "sadrl.trainers.a2c", *named, *overrides, *budget, f"threads={threads}",
               f"device={device}", "logger.backend=csv", f"logger.dir={tmp}/runs", f"checkpoint.path={tmp}/a2c.pt",
               f"hydra.run.dir={tmp}/hydra"]
        wall, warm, _ = cold_and_warm(cmd, ROOT)
        log = max(Path(tmp, "runs").rglob("time/frames_per_s_recent.csv"), key=lambda f: f.stat().st_mtime)
        rows = list(csv.reader(log.open()))
        recent, total = float(rows[-1][-1]), int(float(rows[-1][0]))
    envs = int(compose_config(config or "a2c", overrides).env.batch_size)
    return {"stack": f"sadrl A2C, {label}", "envs": envs, "frames": total, "frames_per_s": recent,
            "wall_s": wall, "wall_warm_s": warm,
            "command": " ".join(["python -m sadrl.trainers.a2c", *named, *overrides])}


def bench_sb3(frames: int, threads: int) -> dict | None:
    try:
        from stable_baselines3 import A2C
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        print("stable-baselines3 not installed: its row is skipped", file=sys.stderr)
        return None
    import torch

    from sadrl.gym_views import HighwayOptionsGymEnv
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    torch.set_num_threads(threads)
    bank = load_set(ensure_default_set(), "train")
    vec = DummyVecEnv([lambda i=i: HighwayOptionsGymEnv(bank, seed=i) for i in range(8)])
    model = A2C("MultiInputPolicy", vec, device="cpu", seed=0, verbose=0)
    model.learn(total_timesteps=min(2000, frames))  # warm-up
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    return {"stack": "Stable-Baselines3 A2C, MultiInputPolicy, gymnasium view", "envs": 8, "frames": frames,
            "frames_per_s": frames / wall, "wall_s": wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--sb3-frames", type=int, default=20_000)
    parser.add_argument("--device", default="cpu", help="where the trainer runs, e.g. cuda (SB3 stays on the CPU)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    import torch

    from sadrl.bench import machine_info

    rows = [bench_sadrl(label, overrides, args.frames, args.threads, args.device) for label, overrides in SETTINGS.items()]
    rows.append(bench_sadrl("the default run (the clone, then 200,000 frames of A2C)", [], None, args.threads,
                            args.device, config=None))
    sb3 = bench_sb3(args.sb3_frames, args.threads)
    if sb3:
        rows.append(sb3)
    torch.set_num_threads(args.threads)
    info = machine_info(args.device)
    info["command"] = " ".join(["python", "scripts/bench_a2c.py"] + sys.argv[1:])
    for row in rows:
        print(f"{row['stack']:<58} envs {row['envs']:>5}  {row['frames_per_s']:>10,.0f} frames/s (steady)  "
              f"{row['wall_s']:>7.1f} s wall, start to exit"
              + (f" ({row['wall_warm_s']:.1f} s warm)" if "wall_warm_s" in row else ""))
    print(f"machine: {info['cpu']}, {info['cores']} cores, {args.threads} threads, torch {info['torch']}")
    if args.json:
        from sadrl.io import atomic_write_text

        atomic_write_text(args.json, json.dumps({"machine": info, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
