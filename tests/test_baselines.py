"""Baselines and evaluation: maintain collides in type A, the rule-based driver does not."""

import pytest
import torch

from sadrl.envs.metrics import REASONS
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import ConstantOption, RandomOption, RuleBasedDriver, maintain_policy
from sadrl.modules.options import option_index
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import make_bank, random_traffic_bank
from sadrl.scenarios.synthetic import generate


@pytest.fixture(scope="module")
def type_a():
    g = torch.Generator().manual_seed(11)
    return make_bank([generate("A", g) for _ in range(12)])


def test_maintain_collides_in_type_a_and_the_rule_based_driver_does_not(type_a):
    maintain = evaluate(maintain_policy(), type_a, shield=ShieldConfig(enabled=False))
    assert maintain.counts["collision"] == type_a.batch_size[0]
    rule = evaluate(RuleBasedDriver(), type_a)
    assert rule.counts["collision"] == 0
    assert rule.goal_rate >= 0.75


def test_the_shield_turns_maintain_into_braking_and_counts_it(type_a):
    r = evaluate(maintain_policy(), type_a)
    assert (r.interventions > 0).all()  # maintain was replaced every time...
    assert r.counts["collision"] < type_a.batch_size[0]  # ...and some collisions avoided


def test_evaluate_plays_every_scenario_once_and_shares_sum_to_one():
    b = random_traffic_bank(10, seed=4)
    r = evaluate(RandomOption(seed=1), b, batch_size=4)  # 3 batches, the last one padded
    assert r.episodes == 10 and set(r.counts) == set(REASONS)
    assert sum(r.shares.values()) == pytest.approx(1.0)
    assert (r.steps > 0).all() and (r.codes > 0).all()
    again = evaluate(RandomOption(seed=1), b, batch_size=10)
    # Each scenario's first step is the same whatever the batch; the random draws differ, so
    # compare a deterministic policy instead.
    a = evaluate(ConstantOption("keep_lane/maintain"), b, batch_size=3)
    c = evaluate(ConstantOption("keep_lane/maintain"), b, batch_size=10)
    assert torch.equal(a.codes, c.codes) and torch.equal(a.steps, c.steps)
    assert again.episodes == 10
    assert "share/goal_reached" in r.summary()


def test_random_option_respects_the_mask_and_is_seeded():
    from tensordict import TensorDict

    mask = torch.zeros(1000, 12, dtype=torch.bool)
    mask[:, [1, 5]] = True
    td = TensorDict({"observation": {"ego": torch.zeros(1000, 12)}, "action_mask": mask}, batch_size=[1000])
    out = RandomOption(seed=0)(td.clone())["option"]
    assert set(out.tolist()) == {1, 5}
    assert torch.equal(out, RandomOption(seed=0)(td.clone())["option"])
    free = RandomOption(seed=0, respect_mask=False)(td.clone())["option"]
    assert len(set(free.tolist())) == 12


def test_rule_based_driver_brakes_for_a_slow_lead_and_passes_when_allowed():
    from tensordict import TensorDict

    from sadrl.envs.observation import EGO_FEATURES, NEIGHBOR_FEATURES, NEIGHBOR_SLOTS

    ego = torch.zeros(2, len(EGO_FEATURES))
    ego[:, EGO_FEATURES.index("speed")] = 30.0 / 40.0
    nb = torch.zeros(2, 6, 4)
    nb[..., NEIGHBOR_FEATURES.index("gap")] = 1.0
    lead = NEIGHBOR_SLOTS.index("lead")
    nb[:, lead] = torch.tensor([25.0 / 100.0, -15.0 / 40.0, 0.0, 1.0])  # 25 m ahead, 15 m/s slower
    mask = torch.ones(2, 12, dtype=torch.bool)
    mask[1, 4:] = False  # sub-env 1 may not change lanes
    td = TensorDict({"observation": {"ego": ego, "neighbors": nb}, "action_mask": mask}, batch_size=[2])
    out = RuleBasedDriver()(td)["option"].tolist()
    assert out[0] // 4 == 1  # passes on the left (brakes only if the lead is very close)
    assert out[1] == option_index("keep_lane", "hard_brake")  # 15^2 / (2 * 21) = 5.4 m/s^2 needed


def test_the_untrained_actor_samples_the_same_episodes_from_run_to_run():
    from sadrl.modules.baselines import untrained_actor
    from sadrl.modules.hierarchy import make_env

    bank = random_traffic_bank(6, horizon=60, seed=4)
    env = make_env(bank, batch_size=1)[0]
    runs = []
    for noise in (0, 1):
        torch.manual_seed(noise)  # whatever torch's random state, the same draws
        before = torch.get_rng_state()
        runs.append(evaluate(untrained_actor(env), bank, batch_size=3))
        assert torch.equal(torch.get_rng_state(), before)  # and torch's random state is left as it was
    assert torch.equal(runs[0].codes, runs[1].codes) and torch.equal(runs[0].steps, runs[1].steps)
    # It does sample: the same actor's greedy choices drive differently.
    greedy = evaluate(untrained_actor(env).module, bank, batch_size=3)
    assert not torch.equal(greedy.steps, runs[0].steps)


def test_the_search_oracle_reaches_the_goal_wherever_a_plan_or_the_rule_based_driver_does(type_a):
    from sadrl.envs.metrics import Termination
    from sadrl.evaluation_report import load_policy
    from sadrl.scenarios.search import search

    oracle, hierarchical = load_policy("search", type_a)
    goal = int(Termination.GOAL_REACHED)
    reached = evaluate(oracle, type_a).codes == goal
    solvable = search(type_a).solvable
    rule = evaluate(RuleBasedDriver(), type_a).codes == goal
    assert hierarchical and solvable.any() and not solvable.all()  # the bank tells the two apart
    # Each plan the search found reaches the goal again when the oracle drives it through the env;
    # elsewhere it drives as the rule-based driver does.
    assert torch.equal(reached, solvable | rule)
