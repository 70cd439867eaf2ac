"""Teachers for a warm start: drivers that know more than the policy will.

:class:`PlanDriver` drives, in each sub-env whose scenario has one, the plan the solvability
search found for it (:mod:`sadrl.scenarios.search`), and the fallback driver's option elsewhere.
:func:`rule_based_with_search` makes the teacher the warm start calls ``rule-based+search``: the
rule-based driver in the training scenarios it solves, the search's plan in those it does not,
so that the clone sees, beside its teacher's habits, what would have reached the goal where its
teacher fails. A plan is open loop (it knows the scenario's future): it answers only along its
own episode, so this teacher cannot label the states another driver reaches (no DAgger).

:func:`best_constant_option` makes the teacher called ``best-option``: in each training scenario
the first of :data:`CONSTANT_OPTIONS` that reaches the goal when asked for at every step (the
shield replacing it while it is not allowed), the rule-based driver where none does. Its answer
depends on the scenario alone, so it labels any state of it (DAgger works). The teacher
``rule-based+best-option`` keeps the rule-based driver in the training scenarios it solves and asks
for the first constant option that reaches the goal only in the others: the clone then learns a
reactive driver's habits, and where they fail, which option does.

:class:`StateOptionLabels` judges the constant options from any state instead of from the start:
it runs each of them on from the state, to the end of its episode, and names the first that
reaches the goal. The teacher ``best-option-from-state`` labels the states of its rollouts so:
where a driver has already changed lanes, keeping the lane may now be what works, and where it
drifted into a state its scenario's option no longer saves, another option may.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from sadrl.scenarios.search import PLANS

__all__ = ["PlanDriver", "rule_based_with_search", "CONSTANT_OPTIONS", "ScenarioOption", "constant_options_solved",
           "best_constant_option", "StateOptionLabels"]

#: The options :func:`best_constant_option` tries, in its order of preference: the lane kept where
#: that is enough, then the lane to the right (the slower lane, where traffic rules send a car),
#: then the left; maintaining the speed before accelerating.
CONSTANT_OPTIONS = ("keep_lane/maintain", "change_right/maintain", "change_left/maintain",
                    "change_right/accelerate", "change_left/accelerate", "keep_lane/accelerate")


class PlanDriver(TensorDictModuleBase):
    """Sub-env ``i`` drives plan ``plans[scenario_i]`` (an index into :data:`~sadrl.scenarios.search.PLANS`),
    or ``fallback``'s option where that is -1.

    A plan's lane change is requested from its start time until the pilot has begun it, the
    plan's longitudinal part throughout, as the search ran it. Which rows have begun their
    change is the module's own state, cleared where an episode starts (``("state", "t")`` 0):
    it follows one rollout of consecutive steps. It decides at every step (``decision_period = 0``).

    Args:
        plans: ``(S,)`` long, the plan of each scenario of the env's bank (-1: none).
        fallback: the high-level module for the rows without a plan.
        dt: the simulator's time step [s].
    """

    def __init__(self, plans: Tensor, fallback: TensorDictModuleBase, dt: float, out_key: str = "option"):
        super().__init__()
        self.plans, self.fallback, self.dt = plans.long(), fallback, float(dt)
        self.decision_period = 0.0
        self.keep = torch.tensor([p.option(False) for p in PLANS])
        self.change = torch.tensor([p.option(p.lane != 0) for p in PLANS])
        self.start = torch.tensor([p.start if p.lane != 0 else float("inf") for p in PLANS])
        self.in_keys = sorted({*fallback.in_keys, ("state", "scenario"), ("state", "t"), ("pilot", "direction")},
                              key=str)
        self.out_keys = [out_key]
        self._started: Tensor | None = None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        option = self.fallback(tensordict).get(self.out_keys[0])
        scen, t = tensordict.get(("state", "scenario")), tensordict.get(("state", "t"))
        plan = self.plans.to(scen.device)[scen]
        has = plan >= 0
        p = plan.clamp_min(0)
        if self._started is None or self._started.shape != t.shape or self._started.device != t.device:
            self._started = torch.zeros_like(t, dtype=torch.bool)
        started = (self._started & (t > 0)) | (tensordict.get(("pilot", "direction")).reshape(t.shape) != 0)
        self._started = started
        dev = scen.device
        request = ~started & (t * self.dt >= self.start.to(dev)[p] - 1e-6)
        planned = torch.where(request, self.change.to(dev)[p], self.keep.to(dev)[p])
        return tensordict.set(self.out_keys[0], torch.where(has, planned, option))


@torch.no_grad()
def rule_based_with_search(env, pilot, shield=None) -> tuple[PlanDriver, dict]:
    """The rule-based driver where it reaches the goal in ``env``'s scenarios, the search's plan
    where it does not (and the search finds one); returns it and its figures (the shares of the
    bank's scenarios the rule-based driver solves and that get a plan). ``shield``: the env's
    :class:`~sadrl.modules.shield.ShieldConfig` (None: the defaults), which both runs use."""
    from sadrl.evaluate import evaluate
    from sadrl.envs.metrics import Termination
    from sadrl.modules.baselines import RuleBasedDriver
    from sadrl.scenarios.search import search

    base = env.base_env
    rule = RuleBasedDriver(base.config.sensor_range)
    bank = base.bank
    result = evaluate(rule, bank, config=base.config, options=pilot.options, shield=shield, device=base.device)
    fails = (result.codes != int(Termination.GOAL_REACHED)).cpu()
    S = fails.numel()
    plans = torch.full((S,), -1, dtype=torch.long)
    if fails.any():
        found = search(bank.to("cpu"), options=pilot.options, shield=shield,
                       allowed=fails[:, None].expand(S, len(PLANS)))
        plans = torch.where(fails, found.plan, plans)
    figures = {"pretrain/teacher_rule_solved": float((~fails).float().mean()),
               "pretrain/teacher_planned": float((plans >= 0).float().mean())}
    return PlanDriver(plans, rule, pilot.dt), figures



class ScenarioOption(TensorDictModuleBase):
    """Sub-env ``i`` asks for option ``options[scenario_i]`` at every step, ``fallback``'s where that is -1.

    Args:
        options: ``(S,)`` long, an option index per scenario of the env's bank (-1: none).
        fallback: the high-level module for the scenarios without one.
        working: ``(S, 12)`` bool, every option that reaches the goal in each scenario when asked
            for at every step (None: not known); :func:`~sadrl.trainers.imitation.teacher_rollout`
            labels a state with all of them where ``any_option`` asks it to.
    """

    def __init__(self, options: Tensor, fallback: TensorDictModuleBase, out_key: str = "option",
                 working: Tensor | None = None):
        super().__init__()
        self.options, self.fallback, self.working = options.long(), fallback, working
        self.decision_period = 0.0
        self.in_keys = sorted({*fallback.in_keys, ("state", "scenario")}, key=str)
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        fallback = self.fallback(tensordict).get(self.out_keys[0])
        scen = tensordict.get(("state", "scenario"))
        chosen = self.options.to(scen.device)[scen].reshape(fallback.shape)
        return tensordict.set(self.out_keys[0], torch.where(chosen >= 0, chosen, fallback))


@torch.no_grad()
def constant_options_solved(bank, names: tuple[str, ...] = CONSTANT_OPTIONS, rule_based: bool = False,
                            **settings) -> Tensor:
    """``(len(names), S)`` bool: the scenarios of ``bank`` each constant option ``names`` reaches the goal in,
    asked for at every step (the shield replacing it while it is not allowed), all in one batch; with
    ``rule_based`` a last row, the rule-based driver's (deciding at every step, as a teacher's fallback does).
    ``settings``: :func:`~sadrl.evaluate.evaluate_policies`'s ``config``, ``options``, ``shield``, ``device``."""
    from sadrl.evaluate import evaluate_policies
    from sadrl.envs.metrics import Termination
    from sadrl.modules.baselines import ConstantOption, RuleBasedDriver

    policies = [ConstantOption(name) for name in names]
    for policy in policies:
        policy.decision_period = 0.0  # asked for at every step, as the teacher asks
    if rule_based:
        from sadrl.envs.config import HighwayConfig

        policies.append(RuleBasedDriver((settings.get("config") or HighwayConfig()).sensor_range))
    results = evaluate_policies(policies, bank, **settings)
    return torch.stack([r.codes.cpu() == int(Termination.GOAL_REACHED) for r in results])


def best_constant_option(env, pilot, shield=None, options: tuple[str, ...] = CONSTANT_OPTIONS,
                         rule_first: bool = False) -> tuple[ScenarioOption, dict]:
    """The first of ``options`` that reaches the goal in each of ``env``'s scenarios when asked for at
    every step, the rule-based driver where none does; returns the teacher and its figures (the
    share of the bank's scenarios each option is picked for, and the share none solves).
    ``rule_first``: the rule-based driver also in the scenarios it solves itself (the teacher
    ``rule-based+best-option``: a constant option only where the reactive driver fails).
    ``shield``: the env's :class:`~sadrl.modules.shield.ShieldConfig` (None: the defaults)."""
    from sadrl.modules.baselines import RuleBasedDriver
    from sadrl.modules.options import NUM_OPTIONS, option_index

    base = env.base_env
    solved = constant_options_solved(base.bank, options, rule_based=rule_first, config=base.config,
                                     options=pilot.options, shield=shield, device=base.device)  # (P [+1], S)
    rule = solved[-1] if rule_first else torch.zeros_like(solved[0])
    solved = solved[:len(options)] & ~rule
    first = solved.float().argmax(0)
    index = torch.tensor([option_index(*name.split("/")) for name in options])
    picked = torch.where(solved.any(0), index[first], -1)
    figures = {f"pretrain/teacher_picks/{name.replace('/', '_')}": float((solved.any(0) & (first == k)).float().mean())
               for k, name in enumerate(options)}
    if rule_first:
        figures["pretrain/teacher_picks/rule_based"] = float(rule.float().mean())
    figures["pretrain/teacher_unsolved"] = float((~solved.any(0) & ~rule).float().mean())
    working = torch.zeros(solved.shape[1], NUM_OPTIONS, dtype=torch.bool)
    working[:, index] = solved.t()
    figures["pretrain/teacher_working_options"] = float(solved.sum(0)[solved.any(0)].float().mean()) if solved.any() else 0.0
    return ScenarioOption(picked, RuleBasedDriver(base.config.sensor_range), working=working), figures


class StateOptionLabels:
    """The first of ``names`` that reaches the goal from each given state, asked for at every step
    from there on (the shield replacing it while it is not allowed); -1 where none does.

    A state is a rollout step's root entries (``"state"``, the pilot's and the decision rule's,
    the observation and the mask) on an env of ``bank``; each is run on once per option, in
    batches of ``batch_size`` rows (state-major), to the end of its episode.

    Args:
        bank: the scenarios the states belong to.
        names: the constant options, in order of preference.
        batch_size, config, options, shield, device: the env that runs them
            (:func:`~sadrl.modules.hierarchy.make_env`).
    """

    def __init__(self, bank, names: tuple[str, ...] = CONSTANT_OPTIONS, *, batch_size: int = 4096, config=None,
                 options=None, shield=None, device=None):
        from sadrl.modules.baselines import ConstantOption
        from sadrl.modules.hierarchy import PolicyMux, hierarchical_policy, make_env
        from sadrl.modules.options import option_index

        self.names, P = tuple(names), len(names)
        self.per_batch = max(1, int(batch_size) // P)
        self.env, pilot = make_env(bank, batch_size=self.per_batch * P, config=config, device=device, options=options,
                                   shield=shield)
        rows = torch.arange(P, device=self.env.device).repeat(self.per_batch)  # row r asks for option r % P
        mux = PolicyMux([ConstantOption(n) for n in self.names], rows, option_key=pilot.option_key)
        self.run = hierarchical_policy(mux, pilot, decision_period=0.0)
        self.keys = list(self.env.reset().keys(True, True))
        self.horizon = bank.horizon.to(self.env.device)
        self.index = torch.tensor([option_index(*n.split("/")) for n in self.names])

    @torch.no_grad()
    def solved(self, states: TensorDictBase) -> Tensor:
        """``(len(names), N)`` bool: which options reach the goal from each of the ``N`` ``states``."""
        from torchrl.envs.utils import step_mdp

        from sadrl.envs.metrics import Termination

        N, P, n, dev = states.shape[0], len(self.names), self.per_batch, self.env.device
        B = n * P
        states = states.select(*self.keys)
        out = torch.zeros(P, N, dtype=torch.bool)
        for start in range(0, N, n):
            idx = torch.arange(start, min(start + n, N))
            k = len(idx)
            chunk = torch.cat((idx, idx[-1].expand(n - k)))  # padded by repeating the last state
            td = states[chunk.repeat_interleave(P)].to(dev)
            t, scen = td.get(("state", "t")).reshape(B), td.get(("state", "scenario")).reshape(B)
            code = torch.zeros(B, dtype=torch.long, device=dev)
            for _ in range(int((self.horizon[scen] - t).max()) + 2):
                td = self.env.step(self.run(td))
                nxt = td.get("next")
                ended = nxt.get("done").reshape(B) & (code == 0)
                code = torch.where(ended, nxt.get("termination").reshape(B), code)
                if bool((code != 0).all()):
                    break
                td = step_mdp(td, keep_other=True)
            out[:, idx] = (code == int(Termination.GOAL_REACHED)).reshape(n, P)[:k].T.cpu()
        return out

    def __call__(self, states: TensorDictBase) -> Tensor:
        """``(N,)`` long: the option index of the first of ``names`` that reaches the goal from each state, -1 where none."""
        solved = self.solved(states)
        first = solved.float().argmax(0)
        return torch.where(solved.any(0), self.index[first], -1)
