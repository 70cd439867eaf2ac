"""The A2C trainer against a bare TorchRL loop over the same env, policy and batch.

    python scripts/bench_bare_loop.py [--frames 3e5] [--device cuda] [--json results/bench/bare-loop-cpu.json]

Both run in fresh processes, each timed from start to exit: the A2C trainer from scratch
(``python -m sadrl.trainers.a2c --config-name a2c_scratch``) at its defaults
(``collector.total_frames=FRAMES``, no logger, no test evaluation before the end), and a bare loop
that builds the same env and policy (the trainer's own set-up functions:
:func:`sadrl.trainers.setup.scenario_banks`, ``train_env``, the option actor, the decision rule, the
pilot, the shield, ``make_collector``) and then only collects, computes TorchRL's GAE at every step
and takes one ``A2CLoss`` + Adam step per batch: no decisions, no statistics, no logging, no
checkpoints. The steady rate is over the batches after the first tenth of the run. Each command runs
twice with a compile cache of its own (``TORCHINDUCTOR_CACHE_DIR``, empty at first): cold (torch
compiles everything) and then warm (torch's caches from the cold run), so neither profits from the
other's compilation. Prints the machine, the commands and the load average before and after; not a
test.
"""

from __future__ import annotations

import time

T0 = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def bare(frames: int, device: str = "cpu") -> dict:
    """The bare loop in this process; its figures."""
    import torch
    from torchrl.objectives import A2CLoss
    from torchrl.objectives.value import GAE

    from sadrl.modules.hierarchy import hierarchical_policy
    from sadrl.modules.networks import make_option_actor, make_value_network
    from sadrl.trainers.compose import compose_config, typed
    from sadrl.trainers.config import A2CConfig
    from sadrl.trainers.setup import make_collector, scenario_banks, start, train_env

    cfg = typed(compose_config("a2c_scratch", [f"collector.total_frames={frames}", "logger.backend=none", f"device={device}"]),
                A2CConfig)
    start(cfg)
    train_bank, _ = scenario_banks(cfg.scenarios)
    env, pilot = train_env(cfg, train_bank, None)
    actor = make_option_actor(env, cfg.network.hidden).to(env.device)
    critic = make_value_network(env, cfg.network.hidden).to(env.device)
    loss = A2CLoss(actor, critic, entropy_coeff=cfg.loss.entropy_coeff, critic_coeff=cfg.loss.critic_coeff)
    loss.set_keys(action="option")
    gae = GAE(gamma=cfg.loss.gamma, lmbda=cfg.loss.gae_lambda, value_network=critic)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr)
    collector = make_collector(env, hierarchical_policy(actor, pilot), cfg.collector, 0)
    done, marks = 0, []
    for batch in collector:
        with torch.no_grad():
            gae(batch)
        out = loss(batch)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        optim.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.optim.max_grad_norm)
        optim.step()
        collector.update_policy_weights_()
        done += batch.numel()
        marks.append((time.perf_counter(), done))
    collector.shutdown()
    (t_a, f_a), (t_b, f_b) = marks[len(marks) // 10], marks[-1]
    return {"frames": done, "steady_frames_per_s": (f_b - f_a) / (t_b - t_a), "updates": len(marks)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=float, default=3e5)
    parser.add_argument("--device", default="cpu", help="where both run, e.g. cuda")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    parser.add_argument("--bare-only", action="store_true", help=argparse.SUPPRESS)  # the child process
    args = parser.parse_args()
    frames = int(args.frames)
    if args.bare_only:
        print(json.dumps(bare(frames, args.device)))
        return

    import torch

    from sadrl.bench import cold_and_warm, machine_info
    from sadrl.io import atomic_write_json

    info = machine_info(args.device)
    info["command"] = " ".join(["python", "scripts/bench_bare_loop.py", *sys.argv[1:]])
    info["load_average_before"] = os.getloadavg()
    print(f"machine: {info}", flush=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "offline"}
    cold, warm, out = cold_and_warm([sys.executable, __file__, "--frames", str(frames), "--device", args.device,
                                     "--bare-only"], ROOT, env)
    bare_run = {"command": f"bare loop ({Path(__file__).name} --bare-only)", "wall_s": cold, "wall_warm_s": warm,
                **json.loads(out.strip().splitlines()[-1])}
    print(f"bare loop: {bare_run['frames']:,} frames, {cold:.1f} s start to exit cold, {warm:.1f} s warm, "
          f"{bare_run['steady_frames_per_s']:,.0f} frames/s steady", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-c", "import json, sys; from sadrl.trainers import a2c; "
               "from sadrl.trainers.compose import compose_config; "
               "log = a2c.main(compose_config('a2c_scratch', sys.argv[1:])); "
               "print(json.dumps({k: float(v) for k, v in log.items() if k.startswith(('time/', 'frames'))}))",
               f"collector.total_frames={frames}", f"device={args.device}", "logger.backend=none",
               f"eval.interval_frames={frames}",
               f"checkpoint.interval_frames={frames}", f"checkpoint.path={tmp}/a2c.pt"]
        cold, warm, out = cold_and_warm(cmd, ROOT, env)
    last = json.loads(out.strip().splitlines()[-1])
    trainer = {"command": f"sadrl.trainers.a2c.main (a2c_scratch) collector.total_frames={frames} logger.backend=none "
                          f"eval.interval_frames={frames}", "wall_s": cold, "wall_warm_s": warm,
               "frames": int(last["frames"]), "steady_frames_per_s": last["time/frames_per_s_recent"]}
    print(f"trainer: {trainer['frames']:,} frames, {cold:.1f} s start to exit cold, {warm:.1f} s warm, "
          f"{trainer['steady_frames_per_s']:,.0f} frames/s over its last 10 updates", flush=True)
    info["load_average_after"] = os.getloadavg()
    print(f"load average before {info['load_average_before']}, after {info['load_average_after']}; "
          f"threads {torch.get_num_threads()}")
    if args.json:
        atomic_write_json(args.json, {"machine": info, "bare": bare_run, "trainer": trainer})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
