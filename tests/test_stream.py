"""The scenario stream: reproducible for its seed, a new scenario at every reset, resumable, in the trainers."""

import dataclasses
import subprocess
import sys

import pytest
import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.refill import refill, widen
from sadrl.scenarios.builders import random_traffic_bank
from sadrl.scenarios.naturalistic import generate_naturalistic
from sadrl.scenarios.stream import ScenarioStream, pad_bank, stream_sizes
from sadrl.scenarios.synthetic import TYPES, generate
from sadrl.trainers.a2c import main as train
from sadrl.trainers.checkpoints import load_checkpoint
from sadrl.trainers.compose import SCRATCH_CONFIGS, compose_config


def fields(bank: ScenarioBank) -> dict:
    return {f.name: getattr(bank, f.name) for f in dataclasses.fields(ScenarioBank)}


def same(a: ScenarioBank, b: ScenarioBank) -> bool:
    return all(torch.equal(x, fields(b)[name]) for name, x in fields(a).items())


@pytest.mark.slow
def test_a_stream_is_the_same_for_its_seed_wherever_it_is_generated():
    # In this process and in a worker, taken in different chunks: bit-equal banks; another seed differs.
    here = ScenarioStream(5, workers=0, block=2)
    ks, a = here.take(3)
    there = ScenarioStream(5, workers=1, block=2)
    (k0,), b0 = there.take(1)
    k12, b12 = there.take(2)
    there.close()
    assert ks == [0, 1, 2] and [k0, *k12] == ks
    assert same(a, torch.cat([b0, b12]))
    _, other = ScenarioStream(6, workers=0, block=2).take(3)
    assert not same(a, other)
    # Three different scenarios, and none easy, unsolvable or too short to react counted as taken.
    assert len({(float(v), float(x)) for v, x in zip(a.ego_v, a.veh_x.sum((1, 2)))}) == 3
    assert here.dropped["generated"] >= 4


def test_the_padded_sizes_hold_the_largest_drafts():
    sizes = stream_sizes()
    gen = torch.Generator().manual_seed(0)
    drafts = [generate(kind, gen) for kind in TYPES for _ in range(15)] + [generate_naturalistic(gen)]
    assert max(len(sc.lanes) for sc in drafts) <= sizes.L
    assert max(len(lane) for sc in drafts for lane in sc.lanes) <= sizes.P
    assert max(len(sc.tracks) for sc in drafts) <= sizes.N
    assert max(sc.horizon + 1 for sc in drafts) <= sizes.T


def _roll(env: HighwayEnv, steps: int):
    td, seen = env.reset(), []
    for _ in range(steps):
        td = env.step(td.set("action", torch.tensor([[0.0, 0.5]]).expand(3, 2)))["next"]
        seen.append(torch.cat((td["observation", "ego"], td["observation", "neighbors"].flatten(1),
                               td["termination"][:, None].float()), -1))
    return torch.stack(seen)


def test_a_refilled_row_steps_like_an_env_built_on_the_scenario():
    # Built on the padded bank (the lane feature is the lane index over the bank's lanes).
    sizes = stream_sizes()
    scenarios = pad_bank(random_traffic_bank(3, seed=7), sizes)
    direct = HighwayEnv(scenarios, batch_size=3)
    direct.fix_scenarios([0, 1, 2])
    refilled = HighwayEnv(pad_bank(random_traffic_bank(1, seed=0), sizes)[torch.zeros(3, dtype=torch.long)],
                          batch_size=3)
    widen(refilled)
    refilled.fix_scenarios([0, 1, 2])
    before = _roll(refilled, 5)
    refill(refilled, torch.tensor([2, 0, 1]), scenarios)
    refilled.fix_scenarios([2, 0, 1])  # sub-env i plays scenario i
    torch.testing.assert_close(_roll(refilled, 120), _roll(direct, 120))
    assert not torch.equal(before, _roll(direct, 5))


def config(tmp_path, *overrides, name="a2c"):
    return compose_config(SCRATCH_CONFIGS[name], [
        "scenarios.source=stream", "scenarios.test_source=random", "scenarios.stream_workers=0",
        "env.batch_size=4", "env.compile=false", "collector.frames_per_batch=160", "eval.interval_frames=640",
        "checkpoint.interval_frames=640", f"checkpoint.path={tmp_path}/a2c.pt", f"logger.dir={tmp_path}/runs",
        "logger.backend=none", *overrides])


@pytest.mark.slow
def test_every_reset_of_a_training_run_plays_a_new_scenario(tmp_path, monkeypatch):
    played = []  # (k, row, fingerprint of the row's new scenario) at every reset
    draw = ScenarioStream.draw

    def spy(self, env, which):
        rows = draw(self, env, which)
        bank = env.bank
        played.extend((int(self.rows[i]), i, (float(bank.ego_v[i]), float(bank.veh_x[i].sum()), int(bank.horizon[i])))
                      for i in rows.tolist())
        return rows

    closed = []
    monkeypatch.setattr(ScenarioStream, "draw", spy)
    monkeypatch.setattr(ScenarioStream, "close", lambda self: closed.append(self.position))
    last = train(config(tmp_path, "collector.total_frames=960"))
    assert closed and closed[0] == len(played)  # the run's end stopped the stream (its workers)
    assert last["frames"] == 960 and "test/share/goal_reached" in last
    ks = [k for k, _, _ in played]
    # The collector's first reset, then one per finished episode (more than one each on average).
    assert ks == list(range(len(ks))) and len(ks) >= 4 + last["train/episodes"] and last["train/episodes"] > 4
    assert len({fp for _, _, fp in played}) == len(played)  # the scenarios differ, not only their numbers
    state = load_checkpoint(tmp_path / "a2c.pt")["env"]["source"]
    latest = {row: k for k, row, _ in played}
    assert state["position"] == len(ks) and state["rows"].tolist() == [latest[row] for row in range(4)]


@pytest.mark.slow
def test_a_resumed_run_continues_the_stream(tmp_path):
    def run(name, frames, *more):  # evaluated where cut (the sampled evaluation draws random numbers)
        cfg = config(tmp_path, f"collector.total_frames={frames}", f"checkpoint.path={tmp_path}/{name}.pt",
                     "eval.interval_frames=480", "checkpoint.interval_frames=480", *more)
        return train(cfg)

    whole = run("whole", 960)
    run("cut", 480)
    cut = load_checkpoint(tmp_path / "cut.pt")["env"]["source"]
    resumed = run("cut", 960, f"resume={tmp_path}/cut.pt")
    untimed = lambda last: {k: v for k, v in last.items() if not k.startswith("time/")}  # noqa: E731
    assert untimed(resumed) == untimed(whole)
    a, b = load_checkpoint(tmp_path / "whole.pt"), load_checkpoint(tmp_path / "cut.pt")
    assert a["env"]["source"]["position"] == b["env"]["source"]["position"] > cut["position"]
    assert torch.equal(a["env"]["source"]["rows"], b["env"]["source"]["rows"])
    assert all(torch.equal(a["actor"][k], b["actor"][k]) for k in a["actor"])


@pytest.mark.parametrize("override, message", [
    ("scenarios.stream_workers=-1", "config: scenarios.stream_workers must be >= 0, got -1"),
    pytest.param("scenarios.stream_workers=1.5", "config: scenarios.stream_workers must be a whole number, got 1.5",
                 marks=pytest.mark.slow),  # the same kind of error as the case before, in a subprocess of its own
    ("scenarios.test_source=/nonexistent/set", "/nonexistent/set is not a scenario set folder"),
])
def test_bad_stream_settings_end_with_one_line(tmp_path, override, message):
    proc = subprocess.run([sys.executable, "-m", "sadrl.trainers.a2c", "scenarios.source=stream", "pretrain.teacher=none", override,
                           "logger.backend=none", f"checkpoint.path={tmp_path}/x.pt"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode != 0 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert message in proc.stderr


_WORKER_RUN = """
import multiprocessing, sys, time
from sadrl.scenarios.stream import ScenarioStream
stream = ScenarioStream(0, workers=1, block=6)
stream.take(1)  # made by the worker, which goes on with the blocks ahead (seconds each)
print(*[p.pid for p in multiprocessing.active_children()], flush=True)
if sys.argv[1] == "raise":
    raise RuntimeError("the run fails")
time.sleep(300)
"""


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"  # a zombie waiting for its new parent to reap it
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("end", ["raise", "ctrl-c", "killed"])
@pytest.mark.slow
def test_the_workers_end_with_the_process_however_it_ends(end):
    import os
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-c", _WORKER_RUN, end], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        workers = [int(pid) for pid in proc.stdout.readline().split()]
        assert len(workers) == 1 and not _gone(workers[0])
        if end == "ctrl-c":  # the terminal's Ctrl-C reaches the whole process group
            os.killpg(proc.pid, signal.SIGINT)
        elif end == "killed":  # no clean-up runs in the process itself
            proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=60) != 0
        deadline = time.monotonic() + 3  # not after the block it is making
        while not all(_gone(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(_gone(pid) for pid in workers), proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in locals().get("workers", []):
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)
