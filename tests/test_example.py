"""The custom-policy example: its policy composes with pilot and shield and evaluates."""

import importlib.util
from pathlib import Path

from tensordict.nn import TensorDictModule

from sadrl.envs.builders import follow_lane, make_bank
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.shield import ShieldConfig

from .scenarios import stopped_car_ahead

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_policy.py"


def load_example():
    spec = importlib.util.spec_from_file_location("custom_policy", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_example_policy_stops_behind_a_stopped_car_where_maintain_crashes():
    ex = load_example()
    policy = TensorDictModule(ex.cautious, in_keys=[("observation", "neighbors"), "action_mask"], out_keys=["option"])
    sc = stopped_car_ahead(gap=60.0, horizon=150)
    for lane in (0, 2):  # no way around it
        sc.tracks.append(follow_lane(sc.lanes[lane], 50.0, 20.0, sc.horizon + 1, sc.dt))
    bank = make_bank([sc]).validate()
    off = ShieldConfig(enabled=False)
    assert evaluate(maintain_policy(), bank, shield=off).counts["collision"] == 1
    result = evaluate(policy, bank, shield=off)
    assert result.counts["collision"] == 0 and result.counts["standstill"] == 1
    assert callable(ex.main)
