"""A stream of fresh scenarios for training (``scenarios.source=stream``): no scenario comes twice.

Scenario ``k`` of the stream of seed ``seed`` is drawn by :func:`stream_block` from a generator
seeded with a hash of ``(seed, k)``: first its type (A, B, cut-out or naturalistic traffic, in the
shares of the embedded default set), then drafts of that type until one passes the default set's
selection (feasible, a free start and, for the critical types, not easy for "maintain", solvable
by the search, time enough to react; :func:`sadrl.scenarios.selection.select_scenarios`) and
fits the stream's padded sizes. Rejected drafts come from the same generator. Scenarios are made
in blocks of :data:`BLOCK` consecutive ``k`` whose drafts are checked in one batch, so scenario
``k`` depends on ``(seed, k)`` and its block's number, nothing else.

:class:`ScenarioStream` is the env's scenario source: each reset of sub-env ``i`` takes the next
``k`` (sub-envs in index order within a reset) and writes scenario ``k`` into bank row ``i``.
Worker processes generate ahead; a reset waits for scenario ``k`` when it is not ready, so a run
never depends on timing. They end with the stream (:meth:`ScenarioStream.close`, which the env's
``close`` calls), when the process that started them exits however it ends (an exception, Ctrl-C),
and when it is killed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import multiprocessing
import os
import pickle
import signal
import threading

import torch
from torch import Tensor

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.refill import refill, widen
from sadrl.scenarios.builders import make_bank, random_traffic_bank
from sadrl.scenarios.building import DEFAULT_SIZES
from sadrl.scenarios.naturalistic import TrafficConfig, generate_naturalistic
from sadrl.scenarios.selection import critical_verdicts
from sadrl.scenarios.synthetic import SyntheticConfig, generate
from sadrl.scenarios.types import Scenario
from sadrl.scenarios.verify import feasibility_problems, unavoidable_at_start

__all__ = ["KIND_SHARES", "Sizes", "stream_sizes", "scenario_seed", "stream_block", "pad_bank", "ScenarioStream"]

#: Types of the stream and their weights: the embedded default set's train counts.
KIND_SHARES = {kind: train for kind, (train, _) in DEFAULT_SIZES.items()}
#: Drafts each open scenario draws per round of checks (critical drafts pass about half the time).
DRAFTS = {"A": 2, "B": 2, "cutout": 1, "naturalistic": 1}
#: Scenarios generated together, their drafts checked in one batch: the unit of work of a worker.
BLOCK = 16
_SPACING = 5.0  # [m] centre-line points of the generators' straight roads


@dataclasses.dataclass(frozen=True)
class Sizes:
    """Padded sizes of a stream's bank: lanes, points per lane, other vehicles, steps (``T``)."""

    L: int
    P: int
    N: int
    T: int


def stream_sizes(synthetic: SyntheticConfig = SyntheticConfig(), traffic: TrafficConfig = TrafficConfig()) -> Sizes:
    """The largest scenarios the generators can draw with these ranges (see their modules)."""
    # Synthetic: the longest lane change starts last and is slowest; the road and its background follow.
    t_event = synthetic.brake_start[1] + 2.0 * synthetic.lane_width[1] / synthetic.lateral_speed[0]
    steps = round((t_event + synthetic.time_after_event) / synthetic.dt) + 1
    length = 100.0 + synthetic.ego_speed[1] * (steps - 1) * synthetic.dt * 1.3 + 300.0
    per_lane = math.floor((100.0 + 0.6 * length) / (0.5 * 1000.0 / synthetic.density)) + 2
    lanes = max(synthetic.num_lanes[1], traffic.num_lanes[1])
    n_synthetic = 2 + (synthetic.num_lanes[1] - 1) * per_lane
    # Traffic: the widest start spacing, then every car at its top desired speed.
    v_top, gap = traffic.desired_speed[1], 1.8 * (0.8 * traffic.desired_speed[1] * traffic.time_headway[1] + 14.0)
    t_traffic = traffic.duration + 2.0
    road = 60.0 + (traffic.vehicles_per_lane - 1) * gap + v_top * t_traffic + 300.0
    points = math.floor(max(length, road) / _SPACING) + 2
    n_traffic = traffic.num_lanes[1] * traffic.vehicles_per_lane - 1
    return Sizes(L=lanes, P=points, N=max(n_synthetic, n_traffic),
                 T=max(steps, round(t_traffic / traffic.dt) + 1))


def scenario_seed(seed: int, k: int) -> int:
    """The generator seed of scenario ``k`` of the stream ``seed`` (63 bits of a SHA-256)."""
    return int.from_bytes(hashlib.sha256(f"sadrl-stream:{seed}:{k}".encode()).digest()[:8], "little") >> 1


def _fits(sc: Scenario, sizes: Sizes) -> bool:
    return (len(sc.lanes) <= sizes.L and max(len(lane) for lane in sc.lanes) <= sizes.P
            and len(sc.tracks) <= sizes.N and sc.horizon + 1 <= sizes.T)


def stream_block(seed: int, block: int, sizes: Sizes | None = None, size: int = BLOCK) -> list[tuple[str, Scenario, dict]]:
    """Scenarios ``k`` in ``[block * size, (block + 1) * size)`` of the stream ``seed``: ``(type,
    scenario, counts of its drafts dropped by reason)`` each.

    Each ``k`` draws its type and its drafts from its own generator (:func:`scenario_seed`); the
    drafts of the block's open scenarios are checked together, round after round, and each keeps
    its first draft that passes.
    """
    sizes = sizes or stream_sizes()
    ks = range(block * size, (block + 1) * size)
    kinds, weights = list(KIND_SHARES), torch.tensor([float(n) for n in KIND_SHARES.values()])
    gens = {k: torch.Generator().manual_seed(scenario_seed(seed, k)) for k in ks}
    kind = {k: kinds[int(torch.multinomial(weights, 1, generator=gens[k]))] for k in ks}
    stats = {k: dict.fromkeys(("generated", "infeasible", "unavoidable_start", "too_large", "easy", "unsolvable",
                               "too_little_time"), 0) for k in ks}
    done: dict[int, Scenario] = {}
    while len(done) < len(ks):
        owner = [k for k in ks if k not in done for _ in range(DRAFTS[kind[k]])]
        drafts = [generate_naturalistic(gens[k]) if kind[k] == "naturalistic" else generate(kind[k], gens[k])
                  for k in owner]
        for i, (k, reason) in enumerate(zip(owner, _verdicts([kind[k] for k in owner], drafts, sizes))):
            stats[k]["generated"] += 1
            if reason is not None:
                stats[k][reason] += 1
            elif k not in done:
                done[k] = drafts[i]
    return [(kind[k], done[k], stats[k]) for k in ks]


def _verdicts(kinds: list[str], drafts: list[Scenario], sizes: Sizes) -> list[str | None]:
    """Why each draft fails the selection (a key of the dropped counts), or None where it passes."""
    out: list[str | None] = [None] * len(drafts)
    feasible_of = [i for i, sc in enumerate(drafts) if not feasibility_problems(sc)]
    for i in set(range(len(drafts))) - set(feasible_of):
        out[i] = "infeasible"
    if not feasible_of:
        return out
    bank = make_bank([drafts[i] for i in feasible_of]).validate()
    free = ~unavoidable_at_start(bank)
    critical = []
    for j, i in enumerate(feasible_of):
        if not free[j]:
            out[i] = "unavoidable_start"
        elif not _fits(drafts[i], sizes):
            out[i] = "too_large"
        elif kinds[i] != "naturalistic":  # everyday traffic is kept when feasible, easy or not
            critical.append(j)
    if critical:  # checked on the whole bank, whose env set-up the start check cached
        tried = torch.zeros(len(feasible_of), dtype=torch.bool)
        tried[critical] = True
        dt = torch.tensor([drafts[i].dt for i in feasible_of], dtype=torch.float64)
        verdicts, _ = critical_verdicts(bank, dt, tried)
        for j in critical:
            out[feasible_of[j]] = verdicts[j]
    return out


def pad_bank(bank: ScenarioBank, sizes: Sizes) -> ScenarioBank:
    """``bank`` padded to ``sizes`` (validated); ``pad_bank(make_bank(scenarios), sizes)``."""
    S, out = bank.batch_size[0], {}
    for field in dataclasses.fields(ScenarioBank):
        value = getattr(bank, field.name)
        shape = list(value.shape)
        dims = {"lane_xy": (sizes.L, sizes.P), "lane_width": (sizes.L, sizes.P), "lane_valid": (sizes.L, sizes.P),
                "goal_lanes": (sizes.L,), "veh_length": (sizes.N,), "veh_width": (sizes.N,)}.get(
            field.name, (sizes.N, sizes.T) if field.name.startswith("veh_") else ())
        shape[1 : 1 + len(dims)] = dims
        padded = value.new_zeros(shape)
        padded[tuple(slice(0, n) for n in value.shape)] = value
        out[field.name] = padded
    return ScenarioBank(**out, batch_size=[S]).validate()


def _worker_start() -> None:
    """A worker: one thread; Ctrl-C is the trainer's to handle; it ends when the trainer is gone."""
    torch.set_num_threads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    if parent is not None:  # killed (SIGTERM, SIGKILL): no clean-up of its own runs
        threading.Thread(target=lambda: (parent.join(), os._exit(0)), daemon=True).start()


def _block_bytes(seed: int, block: int, sizes: Sizes, size: int) -> bytes:
    """:func:`stream_block` pickled in a worker: plain bytes, not tensors shared through file
    descriptors (a process runs out of those with many tensors in flight)."""
    return pickle.dumps(stream_block(seed, block, sizes, size))


def _default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class ScenarioStream:
    """The scenarios of the stream ``seed``, for the resets of an env (its ``source``).

    Args:
        seed: the stream's seed.
        workers: processes generating ahead (None: one per available core; 0: none, each block
            is generated when a reset asks for it).
        ahead: blocks generated ahead of the one taken last (default: 2 per worker).
        sizes: the bank's padded sizes (default: :func:`stream_sizes`).
        block: scenarios per block (:data:`BLOCK`; part of the stream's definition).

    Attributes:
        position: the next ``k`` a reset takes.
        rows: ``(B,)`` long, the ``k`` of the scenario in each bank row (-1: none yet).
        dropped: counts of the drafts dropped by reason, over the blocks generated.
    """

    def __init__(self, seed: int, workers: int | None = None, ahead: int | None = None, sizes: Sizes | None = None,
                 block: int = BLOCK):
        self.seed, self.sizes, self.position, self.block = int(seed), sizes or stream_sizes(), 0, int(block)
        workers = _default_workers() if workers is None else int(workers)
        self.ahead = 2 * workers if ahead is None else int(ahead)
        # Daemonic workers: multiprocessing terminates them when this process exits, however it ends.
        self._pool = (multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_start)
                      if workers > 0 else None)
        self._pending: dict = {}  # block -> its AsyncResult
        self._ready: dict[int, Scenario] = {}  # k -> scenario, of the blocks generated and not passed yet
        self.rows: Tensor | None = None
        self.dropped: dict[str, int] = {}

    def placeholder(self, rows: int) -> ScenarioBank:
        """A bank of ``rows`` rows of the stream's sizes, for the env until its first reset refills them."""
        return pad_bank(random_traffic_bank(1, seed=0), self.sizes)[torch.zeros(rows, dtype=torch.long)]

    def _submit(self, blocks) -> None:
        for b in blocks if self._pool is not None else ():
            if b not in self._pending and b * self.block not in self._ready:
                self._pending[b] = self._pool.apply_async(_block_bytes, (self.seed, b, self.sizes, self.block))

    def scenarios(self, ks: list[int]) -> list[Scenario]:
        """Scenarios ``ks`` of the stream, waiting for the blocks being generated."""
        blocks = sorted({k // self.block for k in ks})
        self._submit(blocks)
        for b in blocks:
            if b * self.block in self._ready:
                continue
            pending = self._pending.pop(b, None)
            if pending is not None:
                results = pickle.loads(pending.get())  # made by our own worker
            else:  # here, as in a worker: one thread, and the run's random state untouched by the checks
                threads = torch.get_num_threads()
                torch.set_num_threads(1)
                try:
                    with torch.random.fork_rng(devices=[]):
                        results = stream_block(self.seed, b, self.sizes, self.block)
                finally:
                    torch.set_num_threads(threads)
            for i, (_, sc, stats) in enumerate(results):
                self._ready[b * self.block + i] = sc
                for reason, count in stats.items():
                    self.dropped[reason] = self.dropped.get(reason, 0) + count
        return [self._ready[k] for k in ks]

    def take(self, n: int) -> tuple[list[int], ScenarioBank]:
        """The next ``n`` scenarios as a bank of the stream's sizes, and their ``k``."""
        ks = list(range(self.position, self.position + n))
        scenarios = self.scenarios(ks)
        # Kept: the blocks of this take (a resumed run's first reset takes them again).
        first = ks[0] // self.block * self.block
        self._ready = {k: sc for k, sc in self._ready.items() if k >= first}
        self.position += n
        b = self.position // self.block
        self._submit(range(b, b + 1 + self.ahead))
        return ks, pad_bank(make_bank(scenarios), self.sizes)

    def attach(self, env) -> None:
        """Make ``env`` (its bank of the stream's sizes, one row per sub-env) take its scenarios from here."""
        if env.bank.batch_size[0] != env.batch_size[0]:
            raise ValueError(f"scenario stream: the env's bank has {env.bank.batch_size[0]} rows, "
                             f"one per sub-env ({env.batch_size[0]}) expected")
        widen(env)
        env.source = self
        self.rows = torch.full(env.batch_size, -1, dtype=torch.long)

    def draw(self, env, which: Tensor) -> Tensor:
        """The env's hook at a reset of the sub-envs ``which``: row ``i`` gets the next scenario."""
        ks, bank = self.take(len(which))
        refill(env, which, bank)
        self.rows[which.cpu()] = torch.tensor(ks)
        return which

    def state_dict(self) -> dict:
        """The position and the scenario of each row, to save with a checkpoint."""
        return {"seed": self.seed, "position": self.position, "rows": self.rows.clone()}

    def load_state_dict(self, state: dict, env) -> None:
        """Continue where :meth:`state_dict` left off: the rows get the scenarios they held again."""
        if int(state["seed"]) != self.seed:
            raise ValueError(f"scenario stream: the saved stream has seed {int(state['seed'])}, this one {self.seed}")
        rows = state["rows"].to(torch.long)
        playing = (rows >= 0).nonzero()[:, 0]
        if len(playing):
            bank = pad_bank(make_bank(self.scenarios(rows[playing].tolist())), self.sizes)
            refill(env, playing.to(env.device), bank)
        self.rows, self.position = rows.clone(), int(state["position"])
        b = self.position // self.block
        self._submit(range(b, b + 1 + self.ahead))

    def close(self) -> None:
        """Stop the workers now (blocks being generated are dropped); the stream generates here after it."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool, self._pending = None, {}
