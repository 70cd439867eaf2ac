"""Evaluation of several policies in one batch: each gets what it gets alone; the report per kind."""

import pytest
import torch

from .conftest import devices
from sadrl.envs import road
from sadrl.evaluate import evaluate, evaluate_policies
from sadrl.evaluation_report import evaluate_sets
from sadrl.modules.baselines import RandomOption, RuleBasedDriver, maintain_policy
from sadrl.modules.hierarchy import make_env
from sadrl.modules.networks import make_q_network
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import make_bank, random_traffic_bank
from sadrl.scenarios.synthetic import generate


def _greedy_q(bank):
    torch.manual_seed(4)
    policy = make_q_network(make_env(bank, batch_size=1)[0], hidden=(16,))
    policy.decision_period = 0.5  # holds its options, unlike the rule-based driver
    return policy


def test_policies_together_get_what_each_gets_alone():
    bank = random_traffic_bank(5, horizon=40, seed=3)
    policies = [maintain_policy(), RuleBasedDriver(), _greedy_q(bank)]
    heard = []
    # 7 rows at a time: batches that mix policies, the last one padded.
    together = evaluate_policies(policies, bank, batch_size=7, progress=heard.append)
    assert sum(heard) == 15
    for policy, result in zip(policies, together):
        alone = evaluate(policy, bank)
        for field in ("codes", "steps", "interventions", "at_fault"):
            assert torch.equal(getattr(result, field), getattr(alone, field)), field
    assert not torch.equal(together[0].steps, together[1].steps)  # the policies did drive differently


def test_the_random_baseline_together_is_reproducible():
    bank = random_traffic_bank(4, horizon=40, seed=5)
    runs = [evaluate_policies([maintain_policy(), RandomOption(seed=0)], bank)[1] for _ in range(2)]
    assert torch.equal(runs[0].codes, runs[1].codes) and torch.equal(runs[0].steps, runs[1].steps)


def test_the_report_per_kind_is_what_a_bank_per_kind_gives():
    bank = random_traffic_bank(6, horizon=40, seed=7)
    kinds = ["A", "A", "B", "B", "B", "cutout"]
    policies = ["maintain", "rule-based"]
    one = evaluate_sets(policies, {"set": bank}, stream=None, kinds={"set": kinds})
    parts = {"set/A": bank[0:2], "set/B": bank[2:5], "set/cutout": bank[5:6]}
    apart = evaluate_sets(policies, parts, stream=None)
    assert [r["set"] for r in one] == ["set/A", "set/B", "set/cutout"] * 2
    assert one == apart


def test_a_cached_split_brings_the_lane_coordinates_of_its_vehicles(tmp_path):
    import sadrl.scenarios.building as ds
    from sadrl.scenarios.cache import load_set

    ds.build_synthetic_set(tmp_path / "set", {"A": (1, 2)}, seed=0, stream=None, workers=1)
    load_set(tmp_path / "set", "test")
    road._LANE_COORDS.clear()
    bank = load_set(tmp_path / "set", "test")  # from the cache: no tracking needed
    assert len(road._LANE_COORDS) == 1
    (_, kept), = road._LANE_COORDS.values()
    lanes = road.Road.from_lanes(bank.lane_xy, bank.lane_width, bank.lane_valid)
    fresh = road.track_lane_coordinates(lanes, bank.ref_lane, bank.veh_x, bank.veh_y, bank.veh_valid,
                                        road.tracking_window(lanes, bank))
    for a, b in zip(kept, fresh):
        assert a.dtype == b.dtype and torch.equal(a, b)


def unshielded_maintain():
    """Maintain as a checkpoint trained without the shield would come back from load_policy."""
    policy = maintain_policy()
    policy.shield_config = ShieldConfig(enabled=False)
    return policy


def test_a_policy_trained_with_another_shield_is_evaluated_with_its_own():
    gen = torch.Generator().manual_seed(2)
    bank = make_bank([generate("A", gen) for _ in range(4)])
    rows = evaluate_sets(["maintain", "tests.test_evaluate:unshielded_maintain"], {"a": bank}, stream=None)
    shielded = evaluate(maintain_policy(), bank).shares
    bare = evaluate(maintain_policy(), bank, shield=ShieldConfig(enabled=False)).shares
    assert shielded != bare  # the lead brakes: the shield makes a difference
    assert {k: rows[0][k] for k in shielded} == shielded and {k: rows[1][k] for k in bare} == bare


@pytest.mark.parametrize("device", devices())
def test_the_report_runs_on_the_device_it_is_given(device):
    bank = random_traffic_bank(4, horizon=30, seed=9)
    policies = ["maintain", "rule-based", "random"]
    on_device = evaluate_sets(policies, {"set": bank}, stream=None, device=device)
    on_cpu = evaluate_sets(policies, {"set": bank}, stream=None)
    # The deterministic policies end every episode as on the CPU; every row counts the 4 scenarios.
    assert on_device[:2] == on_cpu[:2] and all(r["scenarios"] == 4 for r in on_device)


def test_sadrl_evaluate_takes_a_device_and_refuses_a_bad_one(capsys):
    from sadrl.cli import main

    assert main(["evaluate", "maintain", "--device", "tpu:x"]) == 2
    assert "not a torch device: 'tpu:x'" in capsys.readouterr().err
    if not torch.cuda.is_available():  # one line, not a traceback from the first CUDA call
        assert main(["evaluate", "maintain", "--device", "cuda"]) == 2
        assert capsys.readouterr().err.count("\n") == 1


def test_an_option_name_is_the_policy_that_always_asks_for_it():
    from sadrl.evaluation_report import load_policy
    from sadrl.modules.baselines import ConstantOption
    from sadrl.modules.options import option_index

    bank = random_traffic_bank(4, horizon=30, seed=11)
    policy, picks_options = load_policy("change_right/maintain", bank)
    assert picks_options and isinstance(policy, ConstantOption) and policy.option == option_index("change_right", "maintain")
    by_name, maintain = (evaluate_sets([spec], {"set": bank}, stream=None)[0] for spec in ("keep_lane/maintain", "maintain"))
    assert {k: v for k, v in by_name.items() if k != "policy"} == {k: v for k, v in maintain.items() if k != "policy"}
    with pytest.raises(ValueError, match="an option such as change_right/maintain"):
        load_policy("change_up/maintain", bank)
