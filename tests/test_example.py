"""The custom-policy example: its policy brakes near a lead, composes with pilot and shield and evaluates."""

import importlib.util
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule

from sadrl.evaluate import evaluate
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.modules.shield import ShieldConfig
from sadrl.scenarios.builders import follow_lane, make_bank

from .scenarios import stopped_car_ahead

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_policy.py"


def load_example():
    spec = importlib.util.spec_from_file_location("custom_policy", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def boxed_in():
    """A stopped car 60 m ahead in the middle lane, with cars beside the ego in both other lanes."""
    sc = stopped_car_ahead(gap=60.0, horizon=150)
    for lane in (0, 2):  # no way around it
        sc.tracks.append(follow_lane(sc.lanes[lane], 50.0, 20.0, sc.horizon + 1, sc.dt))
    return make_bank([sc]).validate()


def example_policy(ex):
    return TensorDictModule(ex.cautious, in_keys=[("observation", "neighbors"), "action_mask"], out_keys=["option"])


def test_the_example_policy_brakes_hard_within_20_m_of_the_lead():
    ex = load_example()
    env, pilot = make_env(boxed_in(), shield=ShieldConfig(enabled=False))
    received, step = [], env.base_env._step

    def spy(td):
        received.append(td["action"][0].clone())
        return step(td)

    env.base_env._step = spy
    r = env.rollout(60, hierarchical_policy(example_policy(ex), pilot, decision_period=0.0))[0]
    received = torch.stack(received)  # the controls the simulator got
    gap = r["observation", "neighbors"][:, ex.LEAD, ex.GAP] * ex.SENSOR_RANGE
    speed, next_speed = r["state", "ego", "v"], r["next", "state", "ego", "v"]
    near = (gap < 20.0) & (speed > 1.0)
    far = gap >= 40.0
    assert near.sum() >= 5 and far.sum() >= 5
    hard_brake = pilot.options.accelerations[3]
    assert torch.allclose(received[near, 1], torch.tensor(hard_brake))
    assert (speed[near] - next_speed[near] > 0.7).all()  # -8 m/s^2 for 0.1 s
    assert (received[far, 1] == 0.0).all()  # far from the lead it keeps its speed


def test_the_example_policy_stops_behind_a_stopped_car_where_maintain_crashes():
    ex = load_example()
    bank = boxed_in()
    off = ShieldConfig(enabled=False)
    assert evaluate(maintain_policy(), bank, shield=off).counts["collision"] == 1
    result = evaluate(example_policy(ex), bank, shield=off)
    assert result.counts["collision"] == 0 and result.counts["standstill"] == 1


def test_the_example_runs_on_a_small_set(monkeypatch, capsys):
    ex = load_example()
    monkeypatch.setattr(ex, "ensure_default_set", lambda: "unused")
    monkeypatch.setattr(ex, "load_set", lambda root, split: boxed_in())
    ex.main()
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].strip() for line in lines] == ["cautious", "maintain", "rule-based"]
    assert all(line.endswith("(1 episodes)") for line in lines)
