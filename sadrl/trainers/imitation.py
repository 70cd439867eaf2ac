"""A warm start from a teacher: behaviour cloning of the rule-based driver before A2C or PPO.

``pretrain.teacher=rule-based`` rolls the rule-based driver (deciding at every step, through
the same pilot and shield) on the training env for ``pretrain.frames`` frames, then fits the
option actor to the options the teacher executed at its decisions (cross-entropy under the
shield's mask) and the critic to the discounted returns of the teacher's finished episodes
(squared error), for ``pretrain.epochs`` shuffled passes of ``pretrain.minibatch_size`` steps.
Reinforcement learning then starts from those weights. The teacher's frames are not part of
``collector.total_frames``: a run reports both. With ``pretrain.dagger_rounds`` the fitted actor
then drives, the teacher labels the states it reaches, and the fit runs again on all the data
(DAgger: Ross, Gordon and Bagnell, 2011), which corrects the states a clone drifts into and its
teacher never visited. With ``pretrain.kl_coeff`` the reinforcement learning that follows keeps
near the clone: its loss adds that coefficient times the mean KL divergence of the actor's
options from those of a frozen copy of the fitted actor (:func:`clone_prior`,
:func:`kl_to_prior`) at the batch's decisions, so that the policy leaves its teacher where the
returns pay for it and not by drift. The rollouts and the fit use the trainer's random state, so
a seed gives the same warm start.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import Tensor

from sadrl.io import STDOUT, progress_bar

__all__ = ["TEACHERS", "SCENARIO_TEACHERS", "PretrainConfig", "discounted_returns", "teacher_rollout", "imitate", "warm_start",
           "clone_prior", "kl_to_prior"]

#: The teachers a run can start from (``none``: no warm start; ``rule-based+search``: the rule-based
#: driver where it solves a training scenario, the search's plan where it does not,
#: :func:`sadrl.trainers.teachers.rule_based_with_search`; ``rule-based+best-option``: the rule-based
#: driver where it solves one, the first constant option that does elsewhere; ``best-option-from-state``:
#: ``best-option`` drives, and each state is labelled with the first constant option that reaches the goal
#: from it, :class:`sadrl.trainers.teachers.StateOptionLabels`).
TEACHERS = ("none", "rule-based", "rule-based+search", "best-option", "rule-based+best-option",
            "best-option-from-state")
#: The teachers that solve the training set's scenarios before they drive (the search, the constant options).
SCENARIO_TEACHERS = ("rule-based+search", "best-option", "rule-based+best-option", "best-option-from-state")


@dataclass(frozen=True)
class PretrainConfig:
    """The warm start of A2C and PPO (``pretrain.*``).

    Attributes:
        teacher: ``none`` (the default: no warm start), ``rule-based``, ``rule-based+search``
            (the search's plans answer only along their own episodes: no DAgger with it) or
            ``best-option`` (per scenario the first constant option that reaches the goal,
            :func:`sadrl.trainers.teachers.best_constant_option`) or ``rule-based+best-option``
            (the rule-based driver where it solves the scenario, the best constant option elsewhere)
            or ``best-option-from-state`` (``best-option`` drives; a share ``label_share`` of the
            states of every rollout is kept, each labelled with the first constant option that
            reaches the goal from it, its own label where none does).
        frames: frames of the teacher's rollouts (a whole number >= 1; not counted in
            ``collector.total_frames``).
        epochs: passes over the teacher's decisions (and, with DAgger, over all decisions so far).
        dagger_rounds: rounds of DAgger after the first fit: the fitted actor drives ``frames``
            frames, the teacher labels the states it reached, and the fit runs again on all of them
            (0: behaviour cloning only).
        minibatch_size: decisions per gradient step.
        lr: Adam's learning rate for the fit.
        kl_coeff: weight of the KL divergence from the clone in the loss of the reinforcement
            learning that follows (0: none; needs a teacher).
        label_share: with ``best-option-from-state``, the share of each rollout's decisions kept
            and labelled from their state (each costs one episode's rest per constant option).
        any_option: with ``best-option``, every constant option that reaches the goal in a
            scenario is a right label for its states, not only the first: the fit maximises their
            summed probability, so that where several work the clone may pick the one its
            observation points to (the teacher still drives its first).
    """

    teacher: str = "none"
    frames: float = 200_000
    epochs: int = 20
    dagger_rounds: int = 0
    minibatch_size: int = 1024
    lr: float = 0.001
    kl_coeff: float = 0.0
    label_share: float = 0.1
    any_option: bool = False

    def __post_init__(self):
        if self.teacher not in TEACHERS:
            raise ValueError(f"PretrainConfig.teacher must be one of {', '.join(TEACHERS)}, got {self.teacher!r}")
        if isinstance(self.frames, bool) or not float(self.frames).is_integer() or self.frames < 1:
            raise ValueError(f"PretrainConfig.frames must be a whole number >= 1, got {self.frames!r}")
        object.__setattr__(self, "frames", int(self.frames))
        for name, least in (("epochs", 1), ("minibatch_size", 1), ("dagger_rounds", 0)):
            if getattr(self, name) < least:
                raise ValueError(f"PretrainConfig.{name} must be >= {least}, got {getattr(self, name)!r}")
        if self.dagger_rounds and self.teacher == "rule-based+search":
            raise ValueError("PretrainConfig.dagger_rounds must be 0 with teacher rule-based+search "
                             "(a plan cannot label the states another driver reaches)")
        if not self.lr > 0:
            raise ValueError(f"PretrainConfig.lr must be > 0, got {self.lr!r}")
        if not 0 < self.label_share <= 1:
            raise ValueError(f"PretrainConfig.label_share must be in (0, 1], got {self.label_share!r}")
        if self.any_option and self.teacher != "best-option":
            raise ValueError(f"PretrainConfig.any_option needs teacher best-option, got {self.teacher!r}")
        if not self.kl_coeff >= 0:
            raise ValueError(f"PretrainConfig.kl_coeff must be >= 0, got {self.kl_coeff!r}")
        if self.kl_coeff and self.teacher == "none":
            raise ValueError("PretrainConfig.kl_coeff needs a teacher (pretrain.teacher): there is no clone to keep near")


def discounted_returns(reward: Tensor, done: Tensor, gamma: float) -> tuple[Tensor, Tensor]:
    """``(returns, finished)`` of ``[B, T]`` rewards and done flags, row by row.

    ``returns[b, t]`` is ``sum_k gamma^k reward[b, t+k]`` up to the end of the episode step ``t``
    belongs to; ``finished[b, t]`` says whether that episode ended within the ``T`` steps (where it
    did not, the return lacks its rest).
    """
    returns, finished = torch.zeros_like(reward), torch.zeros_like(done)
    acc = torch.zeros_like(reward[:, 0])
    ended = torch.zeros_like(done[:, 0])
    for t in range(reward.shape[1] - 1, -1, -1):
        d = done[:, t]
        acc = reward[:, t] + gamma * acc * (~d)
        ended = d | ended
        returns[:, t], finished[:, t] = acc, ended
    return returns, finished


@torch.no_grad()
def teacher_rollout(env, pilot, teacher, frames: int, gamma: float, student=None,
                    stats: dict | None = None, relabel=None, share: float = 1.0,
                    any_option: bool = False) -> TensorDictBase:
    """The decision steps of ``frames`` frames on ``env`` (flat), with ``"label"``, ``"return"`` and
    ``"finished"`` (:func:`discounted_returns`).

    Without ``student`` the teacher drives and ``"label"`` is the option the env executed. With
    one (DAgger) the student drives, its most likely option at its own decisions, and ``"label"``
    is the option the teacher would choose in each state the student reached (the shield's
    nearest allowed one, :func:`~sadrl.modules.shield.safest_allowed`). ``stats``, if given,
    gets the driver's episodes that ended and the share of them that reached the goal
    (``pretrain/teacher_episodes``, ``pretrain/teacher_goal_share``). ``relabel`` (e.g.
    :class:`~sadrl.trainers.teachers.StateOptionLabels`): a random ``share`` of the decisions is
    kept, and ``relabel(states)`` (an option per state, -1: none) replaces their label where it
    names one (the shield's nearest allowed option); ``stats`` then also gets the share it named
    one for and the share of labels it changed (``pretrain/relabelled``, ``pretrain/relabel_changed``).
    ``any_option`` (a teacher with ``working`` options per scenario,
    :class:`~sadrl.trainers.teachers.ScenarioOption`): each decision also gets ``"label_set"``
    ``(12,)`` bool, the label and the shield's nearest allowed option to each option that works in
    its scenario (:func:`imitate` then takes any of them as right).
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from sadrl.modules.hierarchy import hierarchical_policy
    from sadrl.modules.shield import safest_allowed

    steps = max(1, -(-int(frames) // env.batch_size.numel()))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(steps, hierarchical_policy(student or teacher, pilot), break_when_any_done=False)
    nxt = td.get("next")
    ret, finished = discounted_returns(nxt.get("reward")[..., 0], nxt.get("done")[..., 0], gamma)
    if stats is not None:
        from sadrl.envs.metrics import Termination

        ended = nxt.get("done")[..., 0]
        goals = int((ended & (nxt.get("termination") == int(Termination.GOAL_REACHED))).sum())
        stats["pretrain/teacher_episodes"] = int(ended.sum())
        stats["pretrain/teacher_goal_share"] = goals / max(int(ended.sum()), 1)
    if student is None:
        td.set("label", nxt.get("executed_option"))
    else:
        mask = td.get("action_mask")
        asked = teacher(td.select("observation", "action_mask", "state").clone()).get("option").reshape(-1)
        td.set("label", safest_allowed(asked, mask.reshape(-1, mask.shape[-1])).reshape(td.shape))
    td.set("return", ret)
    td.set("finished", finished)
    flat = td.exclude("next").reshape(-1)
    decision = flat.get("decision", None)
    if decision is not None:
        flat = flat[decision]
    if relabel is not None:
        n = flat.shape[0]
        flat = flat[torch.randperm(n, device=flat.device)[:max(1, round(share * n))]]
        judged = relabel(flat)
        mask, label = flat.get("action_mask"), flat.get("label")
        judged = judged.to(label.device)
        better = safest_allowed(judged.clamp_min(0), mask)  # flat: (N,) options, (N, 12) masks
        new = torch.where(judged >= 0, better, label)
        if stats is not None:
            stats["pretrain/relabelled"] = float((judged >= 0).float().mean())
            stats["pretrain/relabel_changed"] = float((new != label).float().mean())
        flat.set("label", new)
    if any_option:
        flat.set("label_set", _label_sets(flat, teacher.working))
    return flat.select("observation", "action_mask", "label", "return", "finished", *(("label_set",) if any_option else ()))


def _label_sets(flat: TensorDictBase, working: Tensor) -> Tensor:
    """``(N, 12)`` bool: for each decision of ``flat``, its label and the shield's nearest allowed
    option to every option ``working`` ``(S, 12)`` names for the decision's scenario."""
    from sadrl.modules.shield import safest_allowed

    mask, label = flat.get("action_mask"), flat.get("label")
    works = working.to(mask.device)[flat.get(("state", "scenario")).reshape(-1)]  # (N, 12)
    sets = torch.nn.functional.one_hot(label, mask.shape[-1]).bool()
    for k in range(mask.shape[-1]):
        to = safest_allowed(torch.full_like(label, k), mask)
        sets |= torch.nn.functional.one_hot(to, mask.shape[-1]).bool() & works[:, k:k + 1]
    return sets


def imitate(actor, critic, data: TensorDictBase, epochs: int, minibatch_size: int, lr: float) -> dict:
    """Fit ``actor`` to ``data["label"]`` and ``critic`` to ``data["return"]`` (finished episodes),
    in place; returns the last pass's figures: the share of steps where the actor's most likely
    allowed option is the label, its cross-entropy and the critic's squared error. Where ``data``
    holds ``"label_set"`` (``(N, 12)`` bool), any option of it counts as right: the actor's loss is
    minus the log of their summed probability, and a hit is a most likely option among them."""
    params = list(actor.parameters()) + list(critic.parameters())
    optim = torch.optim.Adam(params, lr=lr)
    n = data.shape[0]
    figures = {}
    for _ in range(max(1, int(epochs))):
        hits = ce_sum = se_sum = 0.0
        seen = 0
        for idx in torch.randperm(n, device=data.device).split(int(minibatch_size)):
            part = data[idx].clone()
            dist = actor.get_dist(part)
            label = part.get("label")
            sets = part.get("label_set", None)
            if sets is None:
                ce = -dist.log_prob(label).mean()
            else:
                ce = -torch.where(sets, dist.logits, -torch.inf).logsumexp(-1).mean()
            value = critic(part).get("state_value")[..., 0]
            weight = part.get("finished").float()
            se = ((value - part.get("return")) ** 2 * weight).sum() / weight.sum().clamp_min(1.0)
            optim.zero_grad()
            (ce + 0.5 * se).backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            optim.step()
            with torch.no_grad():
                right = (dist.mode == label) if sets is None else sets.gather(-1, dist.mode[:, None])[:, 0]
                hits += float(right.float().sum())
                ce_sum += float(ce) * len(idx)
                se_sum += float(se) * len(idx)
                seen += len(idx)
        figures = {"pretrain/accuracy": hits / seen, "pretrain/cross_entropy": ce_sum / seen,
                   "pretrain/critic_error": se_sum / seen}
    return figures


def warm_start(cfg, env, pilot, actor, critic, stream=STDOUT) -> dict:
    """Behaviour cloning of ``cfg.pretrain.teacher`` into ``actor`` and ``critic`` (nothing for
    ``none``); returns the fit's figures and the teacher's frames, to log with the first batch.
    Its steps (the teacher's answers for the training scenarios, each rollout, each fit) move a
    progress bar on ``stream`` (None: none; :func:`sadrl.io.progress_bar`)."""
    p = cfg.pretrain
    if p.teacher == "none":
        return {}
    from sadrl.modules.baselines import RuleBasedDriver
    from sadrl.trainers.teachers import StateOptionLabels, best_constant_option, rule_based_with_search

    solves = p.teacher in SCENARIO_TEACHERS
    bar = progress_bar(int(solves) + 2 * (1 + p.dagger_rounds), "warm start", stream, unit="step")

    def step(now: str) -> None:
        bar.set_postfix_str(now, refresh=False)
        bar.update(1)

    known, relabel = {}, None
    with bar:
        if p.teacher == "rule-based+search":
            teacher, known = rule_based_with_search(env, pilot, cfg.shield)
        elif p.teacher in ("best-option", "rule-based+best-option", "best-option-from-state"):
            teacher, known = best_constant_option(env, pilot, cfg.shield, rule_first=p.teacher.startswith("rule"))
            if p.teacher == "best-option-from-state":
                base = env.base_env
                relabel = StateOptionLabels(base.bank, config=base.config, options=pilot.options, shield=cfg.shield,
                                            device=base.device)
        else:
            teacher = RuleBasedDriver()
        if solves:
            step("the teacher knows its scenarios")
        share, sets = p.label_share, p.any_option
        data = teacher_rollout(env, pilot, teacher, p.frames, cfg.loss.gamma, stats=known, relabel=relabel,
                               share=share, any_option=sets)
        step("the teacher drove")
        figures = imitate(actor, critic, data, p.epochs, p.minibatch_size, p.lr)
        step("fitted")
        for k in range(p.dagger_rounds):
            data = torch.cat([data, teacher_rollout(env, pilot, teacher, p.frames, cfg.loss.gamma, student=actor,
                                                    relabel=relabel, share=share, any_option=sets)])
            step(f"DAgger round {k + 1}: the clone drove")
            figures = imitate(actor, critic, data, p.epochs, p.minibatch_size, p.lr)
            step(f"DAgger round {k + 1}: fitted")
    frames = p.frames * (1 + p.dagger_rounds)
    return {**known, **figures, "pretrain/frames": frames, "pretrain/decisions": int(data.shape[0])}


def clone_prior(cfg, actor, resume: dict | None):
    """A frozen copy of ``actor`` as the warm start left it (``pretrain.kl_coeff`` > 0), or of the one a
    resumed run's checkpoint holds; None without a KL term."""
    if not cfg.pretrain.kl_coeff:
        return None
    prior = copy.deepcopy(actor)
    if resume:
        if "prior" not in resume:
            raise ValueError("the checkpoint holds no clone to keep near (it was saved with pretrain.kl_coeff=0)")
        prior.load_state_dict(resume["prior"])
    return prior.requires_grad_(False)


def kl_to_prior(prior, actor, decisions: TensorDictBase) -> Tensor:
    """The mean over ``decisions`` of ``KL(prior || actor)`` over the options the shield allows there."""
    with torch.no_grad():
        ref = prior.get_dist(decisions.select("observation", "action_mask").clone()).logits
    own = actor.get_dist(decisions.select("observation", "action_mask").clone()).logits
    mask = decisions.get("action_mask")
    kl = torch.where(mask, ref.exp() * (ref - own), 0.0).sum(-1)
    return kl.mean()
