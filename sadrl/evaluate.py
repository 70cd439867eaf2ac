"""Evaluate a policy on a scenario set: every scenario once, the share of each termination reason.

``G(policy, set)``, the goal-reaching rate, is ``result.shares["goal_reached"]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.fault import collision_at_fault
from sadrl.envs.reactive import overlay, recorded_at
from sadrl.envs.highway import HighwayEnv
from sadrl.envs.metrics import REASONS, Termination
from sadrl.modules.hierarchy import PolicyMux, hierarchical_policy, make_env, policy_period
from sadrl.modules.options import OptionConfig
from sadrl.modules.shield import ShieldConfig

__all__ = ["observing", "EvalResult", "evaluate", "evaluate_policies"]


@dataclass
class EvalResult:
    """Outcome of :func:`evaluate`.

    Attributes:
        codes: ``(S,)`` long :class:`~sadrl.envs.metrics.Termination` of each scenario's episode.
        steps: ``(S,)`` long length of each episode [steps].
        interventions: ``(S,)`` long options the shield replaced in each episode.
        at_fault: ``(S,)`` bool, the episode ended in a collision the ego caused
            (:func:`~sadrl.envs.fault.collision_at_fault`); False for every other ending.
    """

    codes: Tensor
    steps: Tensor
    interventions: Tensor
    at_fault: Tensor | None = None
    counts: dict[str, int] = field(init=False)

    def __post_init__(self):
        if self.at_fault is None:
            self.at_fault = torch.zeros_like(self.codes, dtype=torch.bool)
        self.counts = {r: int((self.codes == int(Termination[r.upper()])).sum()) for r in REASONS}

    def subset(self, index: slice | Tensor) -> "EvalResult":
        """The episodes at ``index`` (a slice, long indices or a bool mask) as a result of their own."""
        return EvalResult(codes=self.codes[index], steps=self.steps[index], interventions=self.interventions[index],
                          at_fault=self.at_fault[index])

    @property
    def at_fault_share(self) -> float:
        """Share of episodes that ended in a collision the ego caused (part of the collision share)."""
        return int(self.at_fault.sum()) / max(self.episodes, 1)

    @property
    def episodes(self) -> int:
        return int(self.codes.numel())

    @property
    def shares(self) -> dict[str, float]:
        """Share of episodes ending in each way (the five reasons sum to 1)."""
        n = max(self.episodes, 1)
        return {r: c / n for r, c in self.counts.items()}

    @property
    def goal_rate(self) -> float:
        """``G``: the share of episodes that reached the goal."""
        return self.shares["goal_reached"]

    def summary(self) -> dict[str, float]:
        """Shares, episode count and mean interventions per episode, for logs and tables."""
        out = {f"share/{r}": s for r, s in self.shares.items()}
        out["at_fault_collision"] = self.at_fault_share
        out["episodes"] = self.episodes
        out["shield_interventions_per_episode"] = float(self.interventions.float().mean()) if self.episodes else 0.0
        return out


@torch.no_grad()
def evaluate(
    policy: TensorDictModuleBase,
    bank: ScenarioBank,
    *,
    hierarchical: bool = True,
    batch_size: int = 1024,
    config: HighwayConfig | None = None,
    options: OptionConfig | None = None,
    shield: ShieldConfig | None = None,
    device: torch.device | str | None = None,
    deterministic: bool = True,
    progress: Callable[[int], None] | None = None,
) -> EvalResult:
    """Run ``policy`` once on every scenario of ``bank``.

    Args:
        policy: with ``hierarchical=True``, a high-level policy that writes ``"option"``
            (learned or a baseline); it runs in front of a pilot built for this bank, with the
            shield on the env. With ``hierarchical=False``, a policy that writes the control
            ``"action"`` on a plain :class:`~sadrl.envs.HighwayEnv`.
        bank: the scenarios.
        batch_size: scenarios run at once.
        config, options, shield: environment, option and shield settings; None for options and
            shield: the policy's ``option_config`` and ``shield_config`` where it has them (a
            checkpoint's, see :func:`sadrl.evaluation_report.load_policy`), else the defaults.
        device: where to run (default: CPU).
        deterministic: run stochastic policies in their deterministic mode.
        progress: hears ``progress(k)`` as ``k`` more episodes end (``S`` in all).

    Returns:
        The termination reason, length and shield interventions of every episode, and whether
        its collision (if it ended in one) was the ego's fault.
    """
    options = options or getattr(policy, "option_config", None)  # a checkpoint's own (see load_policy)
    shield = shield or getattr(policy, "shield_config", None)
    config = observing(config, [policy])
    S = bank.batch_size[0]
    B = max(1, min(S, batch_size))
    if hierarchical:
        env, pilot = make_env(bank, batch_size=B, config=config, device=device, options=options, shield=shield)
        run = hierarchical_policy(policy, pilot)
    else:
        env, run = HighwayEnv(bank, batch_size=B, config=config, device=device), policy
    scenarios = torch.arange(S, device=env.device)
    return _run_rows(env, run, bank, scenarios, hierarchical=hierarchical, config=config,
                     deterministic=deterministic, progress=progress)


def observing(config: HighwayConfig | None, policies: list) -> HighwayConfig | None:
    """``config`` with the observation the ``policies`` read: ``neighbor_motion`` on where one of
    them has a true ``neighbor_motion`` attribute (a checkpoint trained with it, see
    :func:`sadrl.evaluation_report.load_policy`); the others read only their own entries."""
    if not any(getattr(p, "neighbor_motion", False) for p in policies) or (config and config.neighbor_motion):
        return config
    return dataclasses.replace(config or HighwayConfig(), neighbor_motion=True)


@torch.no_grad()
def evaluate_policies(
    policies: list[TensorDictModuleBase],
    bank: ScenarioBank,
    *,
    batch_size: int = 4096,
    config: HighwayConfig | None = None,
    options: OptionConfig | None = None,
    shield: ShieldConfig | None = None,
    device: torch.device | str | None = None,
    deterministic: bool = True,
    progress: Callable[[int], None] | None = None,
    on_step: Callable | None = None,
) -> list[EvalResult]:
    """Run several high-level policies once on every scenario of ``bank``, in one batch on one env.

    The sub-envs are the rows ``policies x scenarios`` (policy-major), ``batch_size`` at a time;
    a :class:`~sadrl.modules.hierarchy.PolicyMux` gives each row its policy's option, and each
    row holds options for its own policy's period (:func:`~sadrl.modules.hierarchy.policy_period`).
    A deterministic policy (maintain, the rule-based driver, a greedy checkpoint) gets the
    result :func:`evaluate` gives it alone; a stochastic one (the random baseline) draws for the
    whole batch, so its episodes differ from running alone, but are the same for the same seed
    and ``batch_size``.

    Args:
        policies: high-level policies that write ``"option"`` (none for continuous control).
        bank: the scenarios.
        batch_size: rows run at once.
        config, options, shield, device, deterministic: as for :func:`evaluate`.
        progress: hears ``progress(k)`` as ``k`` more episodes end (``len(policies) * S`` in all).
        on_step: hears ``on_step(env, rows, t, td)`` after each step (``rows``: each sub-env's row,
            policy ``p`` on scenario ``s`` being row ``p * S + s``; ``t``: the step within the
            episode; ``td``: what the step returned), e.g. a :class:`~sadrl.watch.EpisodeRecorder`.

    Returns:
        One :class:`EvalResult` per policy, in order.
    """
    S, P = bank.batch_size[0], len(policies)
    B = max(1, min(S * P, batch_size))
    config = observing(config, policies)
    env, pilot = make_env(bank, batch_size=B, config=config, device=device, options=options, shield=shield)
    dev = env.device
    periods = torch.tensor([policy_period(p, pilot) for p in policies], device=dev)
    rows = torch.arange(P, device=dev).repeat_interleave(S)
    mux = PolicyMux(policies, rows[:B], option_key=pilot.option_key)
    run = hierarchical_policy(mux, pilot, decision_period=periods[rows[:B]])
    rule = run.module[1]

    def select(chunk: Tensor) -> None:  # the policy and period of each sub-env in this batch
        mux.rows, rule.period = rows[chunk], periods[rows[chunk]]

    result = _run_rows(env, run, bank, torch.arange(S, device=dev).repeat(P), config=config,
                       deterministic=deterministic, progress=progress, select=select, on_step=on_step)
    return [result.subset(slice(i * S, (i + 1) * S)) for i in range(P)]


def _run_rows(env, run, bank: ScenarioBank, scenarios: Tensor, *, hierarchical: bool = True,
              config: HighwayConfig | None = None, deterministic: bool = True,
              progress: Callable[[int], None] | None = None,
              select: Callable[[Tensor], None] | None = None, on_step: Callable | None = None) -> EvalResult:
    """One episode of each row, row ``r`` on scenario ``scenarios[r]``, ``env.batch_size`` rows at a time.

    ``select(chunk)`` hears the row indices of each batch (padded by repeating its last row) before
    it runs, ``on_step(env, chunk, t, td)`` each step's result.
    """
    R, B, dev = len(scenarios), env.batch_size[0], env.device
    codes = torch.zeros(R, dtype=torch.long, device=dev)
    steps = torch.zeros(R, dtype=torch.long, device=dev)
    interventions = torch.zeros(R, dtype=torch.long, device=dev)
    at_fault = torch.zeros(R, dtype=torch.bool, device=dev)
    vehicle = (config or HighwayConfig()).vehicle
    limit = int(bank.horizon.max()) + 1
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    base = getattr(env, "base_env", env)
    with set_exploration_type(mode):
        for start in range(0, R, B):
            idx = torch.arange(start, min(start + B, R), device=dev)
            n = len(idx)
            chunk = torch.cat((idx, idx[-1].expand(B - n)))
            if select is not None:
                select(chunk)
            base.fix_scenarios(scenarios[chunk])
            td = env.reset()
            code = torch.zeros(B, dtype=torch.long, device=dev)
            length = torch.zeros(B, dtype=torch.long, device=dev)
            count = torch.zeros(B, dtype=torch.long, device=dev)
            fault = torch.zeros(B, dtype=torch.bool, device=dev)
            for t in range(limit):
                td = env.step(run(td))
                if on_step is not None:
                    on_step(env, chunk, t, td)
                nxt = td["next"]
                ended = nxt["done"].reshape(B) & (code == 0)
                code = torch.where(ended, nxt["termination"].reshape(B), code)
                length = torch.where(ended, t + 1, length)
                if hierarchical:
                    count = torch.where(ended, nxt["shield_interventions"].reshape(B), count)
                crashed = ended & (code == int(Termination.COLLISION))
                if bool(crashed.any()):
                    fault = fault | (crashed & _at_fault(nxt["state"], bank, vehicle, base._traffic))
                if progress is not None and (k := int(ended[:n].sum())):
                    progress(k)
                if bool((code != 0).all()):
                    break
                td = step_mdp(td, keep_other=True)
            codes[idx], steps[idx], interventions[idx], at_fault[idx] = code[:n], length[:n], count[:n], fault[:n]
            if progress is not None and (k := int((code[:n] == 0).sum())):  # still running at the limit
                progress(k)
    base.fix_scenarios(None)
    return EvalResult(codes=codes.cpu(), steps=steps.cpu(), interventions=interventions.cpu(), at_fault=at_fault.cpu())


def _at_fault(state: TensorDictBase, bank: ScenarioBank, vehicle, traffic=None) -> Tensor:
    """``(B,)`` whether the ego, in the env's ``"state"`` after a step, is at fault in a collision there.

    Reactive vehicles (``state["reactive"]``, with the env's traffic index ``traffic``) are
    where their state puts them, not where their recordings are.
    """
    ego = state["ego"]  # the rear axle; the box is centred ``b`` ahead of it
    x, y, v, yaw = ego["x"], ego["y"], ego["v"], ego["yaw"]
    scen, t = state["scenario"], state["t"].clamp_max(bank.veh_x.shape[-1] - 1)
    at = lambda a: a[scen, :, t] if a.dim() == 3 else a[scen]  # noqa: E731
    vx, vy, vyaw, valid = at(bank.veh_x), at(bank.veh_y), at(bank.veh_yaw), at(bank.veh_valid)
    if "reactive" in state.keys():
        slots = state["reactive"]
        moved = recorded_at(traffic, scen, slots["vehicle"], slots["tau"])
        vx, vy = overlay(vx, slots["vehicle"], moved.x), overlay(vy, slots["vehicle"], moved.y)
        vyaw = overlay(vyaw, slots["vehicle"], torch.atan2(moved.sin_yaw, moved.cos_yaw))
        valid = overlay(valid, slots["vehicle"], moved.valid)
    _, fault = collision_at_fault(x + vehicle.b * torch.cos(yaw), y + vehicle.b * torch.sin(yaw), yaw, v,
                                  state["accel"], vehicle.length, vehicle.width, vx, vy, vyaw,
                                  at(bank.veh_length), at(bank.veh_width), valid)
    return fault
