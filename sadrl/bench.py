"""Throughput benchmarks. Each prints its figures with the machine and the command; none is a test."""

from __future__ import annotations

import os
import platform
import sys
import time

import torch

from sadrl.envs.config import HighwayConfig
from sadrl.envs.highway import HighwayEnv
from sadrl.scenarios.builders import random_traffic_bank

__all__ = ["Timer", "machine_info", "script_machine", "cold_and_warm", "bench_env", "bench_stack"]


class Timer:
    """Accumulates the wall time of calls to a wrapped callable."""

    def __init__(self):
        self.seconds, self.calls = 0.0, 0

    def wrap(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
                self.calls += 1
        return timed


def machine_info(device: str) -> dict:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    info = {
        "cpu": cpu, "cores": os.cpu_count(), "torch": torch.__version__, "threads": torch.get_num_threads(),
        "python": platform.python_version(), "device": device, "command": " ".join(["sadrl"] + sys.argv[1:]),
    }
    if device.startswith("cuda"):
        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    return info


def script_machine(script: str, device: str = "cpu", log=print) -> dict:
    """:func:`machine_info` of a script run as ``python SCRIPT ARGS``, with the load average before
    it (``"load_before"``), also logged as one line."""
    load = os.getloadavg()
    info = machine_info(device) | {"command": " ".join([f"python {script}", *sys.argv[1:]]), "load_before": load}
    log(f"{info['cpu']}, {info['cores']} cores, {info['threads']} threads, torch {info['torch']}; load {load[0]:.2f}")
    return info


def cold_and_warm(cmd: list[str], cwd: str | os.PathLike, env: dict | None = None) -> tuple[float, float, str]:
    """``cmd`` run twice with a torch compile cache of its own (``TORCHINDUCTOR_CACHE_DIR``): first
    empty (cold: everything is compiled), then with what the first run left (warm). Returns both
    wall clocks from start to exit [s] and the warm run's stdout; a failing run raises."""
    import subprocess
    import tempfile

    walls, out = [], ""
    with tempfile.TemporaryDirectory() as cache:
        for _ in range(2):
            t0 = time.perf_counter()
            done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=True,
                                  env={**(os.environ if env is None else env), "TORCHINDUCTOR_CACHE_DIR": cache})
            walls.append(time.perf_counter() - t0)
            out = done.stdout
    return walls[0], walls[1], out


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


@torch.no_grad()
def _timed_rollouts(env, policy, B: int, n: int, repeats: int, device: str) -> dict:
    """A warm-up rollout (and compilation), then the median of ``repeats`` timed ``n``-step rollouts."""
    env.rollout(5, policy, break_when_any_done=False)
    times = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        env.rollout(n, policy, break_when_any_done=False)
        _sync(device)
        times.append(time.perf_counter() - t0)
    dt = sorted(times)[len(times) // 2]
    return {"B": B, "steps": n, "repeats": repeats, "env_steps_per_s": B * n / dt, "ms_per_step": 1e3 * dt / n}


def bench_env(batch_sizes=(1, 256, 4096, 16384), vehicles: int = 24, steps: int | None = None,
              device: str = "cpu", compile: bool = True, scenarios: int = 64, repeats: int = 3,
              log=print) -> list[dict]:
    """Env-steps per second of ``env.rollout`` with random controls.

    Args:
        batch_sizes: numbers of sub-envs ``B`` to measure.
        vehicles: other vehicles per scenario.
        steps: rollout length (default: about 200,000 env-steps per row, at least 20 steps).
        device: torch device.
        compile: run the step core through ``torch.compile`` (compile time is excluded).
        scenarios: scenarios in the bank.
        repeats: timed rollouts per row; the median is reported.
        log: where progress lines go.

    Returns:
        One row per batch size: ``B``, ``steps``, ``repeats``, ``env_steps_per_s``, ``ms_per_step``.
    """
    bank = random_traffic_bank(scenarios, num_vehicles=vehicles, horizon=300, seed=0)
    rows = []
    for B in batch_sizes:
        env = HighwayEnv(bank, batch_size=B, config=HighwayConfig(compile=compile), device=device, seed=0)
        n = steps or max(20, min(2000, 200_000 // B))
        row = _timed_rollouts(env, None, B, n, repeats, device)
        log(f"B={B:>6}  {row['env_steps_per_s']:>12,.0f} env-steps/s  {row['ms_per_step']:8.3f} ms/step")
        rows.append(row)
    return rows


def bench_stack(batch_sizes=(256, 4096), vehicles: int = 24, steps: int | None = None, device: str = "cpu",
                compile: bool = True, scenarios: int = 64, repeats: int = 3, policy: str = "actor",
                log=print) -> list[dict]:
    """Env-steps per second of the full hierarchical stack: high-level policy, pilot, shield, env.

    Args:
        batch_sizes, vehicles, steps, device, compile, scenarios, repeats, log: as for :func:`bench_env`
            (``compile`` also compiles the pilot and the shield's mask).
        policy: ``"actor"`` (the masked categorical actor's MLP, 64 x 64, sampling) or
            ``"rule"`` (the rule-based driver).

    Returns:
        One row per batch size, as :func:`bench_env`'s, with ``"policy"``.
    """
    from sadrl.modules.baselines import RuleBasedDriver
    from sadrl.modules.hierarchy import hierarchical_policy, make_env
    from sadrl.modules.networks import make_option_actor

    bank = random_traffic_bank(scenarios, num_vehicles=vehicles, horizon=300, seed=0)
    rows = []
    for B in batch_sizes:
        env, pilot = make_env(bank, batch_size=B, config=HighwayConfig(compile=compile), device=device, seed=0)
        high = make_option_actor(env).to(env.device) if policy == "actor" else RuleBasedDriver(env.base_env.config.sensor_range)
        run = hierarchical_policy(high, pilot)
        n = steps or max(20, min(1000, 100_000 // B))
        row = {**_timed_rollouts(env, run, B, n, repeats, device), "policy": policy}
        log(f"B={B:>6}  {row['env_steps_per_s']:>12,.0f} env-steps/s  {row['ms_per_step']:8.3f} ms/step  ({policy})")
        rows.append(row)
    return rows
