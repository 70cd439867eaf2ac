"""Options at decision level: the decision rule, returns over decisions, and replay transitions."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import step_mdp
from torchrl.objectives.value.functional import generalized_advantage_estimate

from sadrl.modules.baselines import ConstantOption, RandomOption
from sadrl.modules.decisions import DecisionRule, decide, open_lanes
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.modules.options import NUM_OPTIONS, OptionConfig, option_index
from sadrl.scenarios.builders import random_traffic_bank
from sadrl.trainers.returns import decision_transitions, smdp_gae

DT = 0.1
KEEP_ACC, KEEP_BRAKE = option_index("keep_lane", "accelerate"), option_index("keep_lane", "brake")
LEFT_MAINTAIN = option_index("change_left", "maintain")


def run_rule(proposals, directions, masks=None, period=1.0):
    """Feed ``decide`` a sequence of proposals (and the pilot's lane change at each step); the options run."""
    running, remaining = torch.zeros(1, dtype=torch.long), torch.zeros(1)
    ran, decided = [], []
    for t, (p, d) in enumerate(zip(proposals, directions)):
        mask = None if masks is None else masks[t][None]
        running, decision, remaining = decide(torch.tensor([p]), running, remaining, torch.tensor([d]), mask, period, DT)
        ran.append(int(running)), decided.append(bool(decision))
    return ran, decided


def test_an_option_holds_for_its_period():
    proposals = [KEEP_ACC if t % 2 else KEEP_BRAKE for t in range(25)]  # a proposal that changes every step
    ran, decided = run_rule(proposals, [0] * 25, period=1.0)
    assert [t for t, d in enumerate(decided) if d] == [0, 10, 20]
    assert ran[:10] == [KEEP_BRAKE] * 10 and ran[10:20] == [KEEP_BRAKE] * 10


def test_a_lane_change_holds_until_the_pilot_ends_it():
    # Chosen at step 0, the pilot runs the change (+1) for steps 1..39, then it is over.
    directions = [0] + [1] * 39 + [0, 0]
    ran, decided = run_rule([LEFT_MAINTAIN] + [KEEP_ACC] * 41, directions, period=1.0)
    assert [t for t, d in enumerate(decided) if d] == [0, 40]
    assert ran[:40] == [LEFT_MAINTAIN] * 40 and ran[40] == KEEP_ACC


def test_an_aborted_lane_change_is_a_decision():
    directions = [0] + [1] * 5 + [-1] * 5  # the shield turns the change back at step 6
    _, decided = run_rule([LEFT_MAINTAIN] + [option_index("change_right", "maintain")] * 10, directions)
    assert [t for t, d in enumerate(decided) if d] == [0, 6]


def test_a_masked_option_ends_at_once():
    masks = torch.ones(15, NUM_OPTIONS, dtype=torch.bool)
    masks[4:, KEEP_BRAKE] = False  # the running option becomes unsafe at step 4
    ran, decided = run_rule([KEEP_BRAKE] * 4 + [KEEP_ACC] * 11, [0] * 15, masks, period=1.0)
    assert [t for t, d in enumerate(decided) if d] == [0, 4, 14]
    assert ran[4] == KEEP_ACC


def test_a_period_of_one_step_decides_every_step():
    ran, decided = run_rule([LEFT_MAINTAIN, KEEP_ACC, KEEP_BRAKE] * 5, [0] + [1] * 14, period=DT)
    assert all(decided) and ran == [LEFT_MAINTAIN, KEEP_ACC, KEEP_BRAKE] * 5


def test_a_period_of_one_step_reproduces_the_flat_policy():
    # The policy before options held: the high-level module straight in front of the pilot.
    bank = random_traffic_bank(16, seed=3, horizon=60)
    outcomes = []
    for compose in ("flat", "rule"):
        env, pilot = make_env(bank, batch_size=16, seed=4)
        high = RandomOption(seed=5)
        policy = TensorDictSequential(high, pilot) if compose == "flat" else hierarchical_policy(high, pilot, DT)
        data = env.rollout(80, policy, break_when_any_done=False)
        outcomes.append((data["option"], data["next", "termination"], data["next", "state", "ego"]))
    for a, b in zip(*outcomes):
        assert (a == b).all()


def test_rollouts_mark_decisions_and_hold_options():
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    data = env.rollout(60, hierarchical_policy(RandomOption(seed=0), pilot), break_when_any_done=False)
    decision, option = data["decision"], data["option"]
    assert decision[:, 0].all()
    # Between decisions the option does not change.
    held = ~decision[:, 1:]
    assert torch.equal(option[:, 1:][held], option[:, :-1][held])
    assert decision.float().mean() < 0.5  # options hold for seconds, not one step
    assert data["action_mask"].gather(-1, option[..., None]).all()  # what runs is always allowed


def gae_by_hand(rewards, values, last_value, k_steps, gamma, lmbda):
    """Semi-MDP GAE of decisions whose options run ``k_steps`` each, bootstrapped from ``last_value``."""
    advantages, start = [], 0
    starts = [sum(k_steps[:i]) for i in range(len(k_steps))]
    deltas = []
    for i, (s, k) in enumerate(zip(starts, k_steps)):
        ret = sum(gamma ** j * rewards[s + j] for j in range(k))
        nxt = values[starts[i + 1]] if i + 1 < len(starts) else last_value
        deltas.append(ret + gamma ** k * nxt - values[s])
    running = 0.0
    for i in reversed(range(len(k_steps))):
        k = k_steps[i]
        running = deltas[i] + (gamma ** k * lmbda * running if i + 1 < len(k_steps) else 0.0)
        advantages.insert(0, running)
    return dict(zip(starts, advantages))


def test_smdp_gae_matches_a_hand_computation():
    gamma, lmbda = 0.9, 0.8
    rewards = [0.5, -1.0, 0.25, 2.0, 0.0, 1.0, -0.5]
    values = [0.3, 0.1, -0.2, 0.7, 0.4, -0.1, 0.6]
    last = 0.9
    decision = [True, False, False, True, False, True, False]  # options of 3, 2 and 2 steps
    T = len(rewards)
    r, v = torch.tensor([rewards]), torch.tensor([values])
    nv = torch.tensor([values[1:] + [last]])
    nd = torch.tensor([decision[1:] + [True]])
    no = torch.zeros(1, T, dtype=torch.bool)
    adv, target = smdp_gae(r, v, nv, no, no, nd, gamma, lmbda)
    expected = gae_by_hand(rewards, values, last, [3, 2, 2], gamma, lmbda)
    for t, a in expected.items():
        assert adv[0, t].item() == pytest.approx(a, rel=1e-5, abs=1e-6)
        assert target[0, t].item() == pytest.approx(a + values[t], rel=1e-5, abs=1e-6)


def test_smdp_gae_with_a_decision_every_step_is_gae():
    g = torch.Generator().manual_seed(0)
    B, T = 4, 12
    r, v, nv = (torch.randn(B, T, generator=g) for _ in range(3))
    done = torch.rand(B, T, generator=g) < 0.15
    terminated = done & (torch.rand(B, T, generator=g) < 0.5)
    adv, target = smdp_gae(r, v, nv, done, terminated, torch.ones(B, T, dtype=torch.bool), 0.97, 0.9)
    ref_adv, ref_target = generalized_advantage_estimate(0.97, 0.9, v[..., None], nv[..., None], r[..., None],
                                                         done[..., None], terminated[..., None], time_dim=-2)
    assert torch.allclose(adv, ref_adv[..., 0], atol=1e-5) and torch.allclose(target, ref_target[..., 0], atol=1e-5)


def test_smdp_gae_does_not_bootstrap_across_episodes():
    r = torch.tensor([[0.0, 1.0, 5.0]])
    v = torch.zeros(1, 3)
    done = torch.tensor([[False, True, False]])
    next_value = torch.tensor([[0.0, 10.0, 10.0]])  # V(s_1) = v[1]; the state after the end is worth 10
    adv, _ = smdp_gae(r, v, next_value, done, done, torch.tensor([[False, True, True]]), 0.5, 1.0)
    # Step 0's option ends with the episode at step 1 (terminal): 0 + 0.5 * 1; nothing of step 2.
    assert adv[0, 0].item() == pytest.approx(0.5)


def test_replay_transitions_run_from_decision_to_decision():
    gamma = 0.9
    T = 6
    decision = torch.tensor([[True, False, False, True, False, True]])
    done = torch.tensor([[False, False, False, False, True, False]])
    reward = torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])
    obs = torch.arange(T, dtype=torch.float32)[None, :, None]
    batch = TensorDict({
        "obs": obs, "decision": decision, "option": torch.tensor([[3, 3, 3, 7, 7, 1]]),
        "next": TensorDict({"obs": obs + 1, "reward": reward[..., None], "done": done[..., None],
                            "terminated": done[..., None]}, batch_size=[1, T]),
    }, batch_size=[1, T])
    out = decision_transitions(batch, gamma)
    assert out.batch_size == (3,)
    assert out["option"].tolist() == [3, 7, 1]
    assert out["steps_to_next_obs"][:, 0].tolist() == [3, 2, 1]
    expected = [1 + gamma * 2 + gamma ** 2 * 3, 4 + gamma * 5, 6.0]
    assert out["next", "reward"][:, 0].tolist() == pytest.approx(expected)
    # Where each option ended: the next decision's state, the episode's end, the batch's end.
    assert out["next", "obs"][:, 0].tolist() == [3.0, 5.0, 6.0]
    assert out["next", "done"][:, 0].tolist() == [False, True, False]


def test_each_row_holds_for_its_own_period():
    # Row 0 decides at every step (period 0), row 1 holds for 1 s; each as the float period gives it alone.
    proposals = [KEEP_ACC if t % 2 else KEEP_BRAKE for t in range(25)]
    running, remaining = torch.zeros(2, dtype=torch.long), torch.zeros(2)
    period = torch.tensor([0.0, 1.0])
    decided = []
    for p in proposals:
        running, decision, remaining = decide(torch.tensor([p, p]), running, remaining, torch.zeros(2, dtype=torch.long),
                                              None, period, DT)
        decided.append(decision.tolist())
    for row, alone in ((0, 0.0), (1, 1.0)):
        assert [d[row] for d in decided] == run_rule(proposals, [0] * 25, period=alone)[1]
    assert all(d[0] for d in decided) and [t for t, d in enumerate(decided) if d[1]] == [0, 10, 20]


def run_module(proposals, masks, directions=None, period=1.0, on_lane_open=True):
    """Feed :class:`DecisionRule` a sequence of proposals and masks, its state passed on as a rollout does."""
    rule = DecisionRule(period, DT, on_lane_open=on_lane_open)
    hold = TensorDict({"option": torch.zeros(1, dtype=torch.long), "remaining": torch.zeros(1)}, batch_size=[1])
    if on_lane_open:
        hold["lanes_open"] = torch.zeros(1, dtype=torch.long)
    ran, decided = [], []
    for p, m, d in zip(proposals, masks, directions or [0] * len(proposals)):
        td = TensorDict({"option": torch.tensor([p]), "pilot": {"direction": torch.tensor([d])},
                         "action_mask": m[None], "option_hold": hold}, batch_size=[1])
        td = rule(td)
        ran.append(int(td["option"])), decided.append(bool(td["decision"]))
        hold = td["next", "option_hold"]
    return ran, decided


def test_a_lane_that_opens_is_a_decision():
    masks = torch.ones(25, NUM_OPTIONS, dtype=torch.bool)
    masks[:5, 4:12] = False  # no lane change allowed until step 5
    masks[12:, 8:12] = False  # right closes at step 12: no decision
    proposals = [KEEP_ACC] * 5 + [LEFT_MAINTAIN] + [KEEP_BRAKE] * 19
    ran, decided = run_module(proposals, masks, [0] * 6 + [1] * 19)  # the pilot runs the change from step 6
    assert [t for t, d in enumerate(decided) if d] == [0, 5]  # the change holds; the lane closing is no decision
    assert ran[5] == LEFT_MAINTAIN
    # Keeping the lane, the opening at step 5 starts a new hold of the period.
    ran, decided = run_module([KEEP_ACC] * 5 + [KEEP_BRAKE] * 20, masks)
    assert [t for t, d in enumerate(decided) if d] == [0, 5, 15]
    # Off (the default), the same masks leave the holds as they were.
    _, decided = run_module([KEEP_ACC] * 5 + [KEEP_BRAKE] * 20, masks, on_lane_open=False)
    assert [t for t, d in enumerate(decided) if d] == [0, 10, 20]


def test_rollouts_decide_when_a_lane_opens():
    bank = random_traffic_bank(16, seed=2, horizon=120)
    decisions = {}
    for flag in (False, True):
        env, pilot = make_env(bank, batch_size=16, seed=0, options=OptionConfig(decide_when_lane_opens=flag))
        data = env.rollout(120, hierarchical_policy(ConstantOption("keep_lane/maintain"), pilot),
                           break_when_any_done=False)
        decisions[flag] = data["decision"]
        lanes = open_lanes(data["action_mask"].reshape(-1, NUM_OPTIONS)).reshape(data.shape)
        opened = (lanes[:, 1:] & ~lanes[:, :-1]) != 0
    assert opened.any()  # the premise: lanes open in these rollouts
    assert decisions[True][:, 1:][opened].all()
    assert not decisions[False][:, 1:][opened].all()
