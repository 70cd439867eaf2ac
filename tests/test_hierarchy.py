"""The hierarchical env and policy in TorchRL: specs, collectors with partial resets, losses."""

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs
from torchrl.objectives import A2CLoss, ClipPPOLoss, DQNLoss
from torchrl.objectives.value import GAE

from .conftest import devices
from sadrl.envs import HighwayEnv
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.scenarios.builders import random_traffic_bank
from sadrl.modules.networks import (
    ObservationFlattener, make_continuous_actor, make_option_actor, make_q_network, make_value_network,
)
from sadrl.modules.options import NUM_OPTIONS


@pytest.mark.parametrize("device", devices())
def test_hierarchical_env_passes_check_env_specs(device):
    env, _ = make_env(random_traffic_bank(8), batch_size=4, device=device)
    check_env_specs(env)
    assert env.full_action_spec["option"].space.n == NUM_OPTIONS
    assert env.observation_spec["action_mask"].shape == (4, NUM_OPTIONS)


def test_flattener_reads_every_observation_entry():
    env, _ = make_env(random_traffic_bank(4), batch_size=3)
    flat = ObservationFlattener.from_env(env)
    assert [k[1] for k in flat.in_keys] == ["ego", "goal", "neighbors"]
    td = flat(env.reset())
    assert td["features"].shape == (3, 12 + 2 + 24)
    assert torch.equal(td["features"][:, -24:], td["observation", "neighbors"].reshape(3, 24))


def test_hierarchy_in_a_collector_with_partial_resets():
    # Short scenarios end at different steps, so the collector resets some sub-envs while
    # others run on; the pilot state of a reset sub-env must start afresh.
    env, pilot = make_env(random_traffic_bank(16, seed=5, horizon=30), batch_size=8, seed=0)
    policy = hierarchical_policy(make_option_actor(env, hidden=(32,)), pilot)
    collector = Collector(env, policy, frames_per_batch=8 * 50, total_frames=8 * 100,
                          auto_register_policy_transforms=True)
    seen_resets = 0
    for batch in collector:
        assert batch.shape == (8, 50)
        done = batch["next", "done"][..., 0]
        seen_resets += int(done[:, :-1].sum())
        # After a done, the next step is a fresh episode: step 0, no maneuver, no interventions.
        b, t = done[:, :-1].nonzero(as_tuple=True)
        assert (batch["state", "t"][b, t + 1] == 0).all()
        for key in ("direction", "elapsed"):
            assert (batch["pilot", key][b, t + 1] == 0).all()
        assert (batch["shield_interventions"][b, t + 1] == 0).all()
        # Within an episode the pilot's state is carried from one step's "next" to the next step.
        keep = ~done[:, :-1]
        assert torch.equal(batch["pilot", "elapsed"][:, 1:][keep], batch["next", "pilot", "elapsed"][:, :-1][keep])
        assert batch["action_mask"].gather(-1, batch["option"][..., None]).all()
    collector.shutdown()
    assert seen_resets > 0


def test_actor_critic_and_value_losses_run_on_collected_data():
    env, pilot = make_env(random_traffic_bank(8, seed=2), batch_size=4)
    actor = make_option_actor(env, hidden=(32,))
    critic = make_value_network(env, hidden=(32,))
    with torch.no_grad():
        data = env.rollout(20, hierarchical_policy(actor, pilot), break_when_any_done=False)
    GAE(gamma=0.99, lmbda=0.95, value_network=critic)(data)
    for loss_cls in (A2CLoss, ClipPPOLoss):
        loss = loss_cls(actor, critic)
        loss.set_keys(action="option")
        out = loss(data.clone())
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        total.backward()
        assert torch.isfinite(total)
    q = make_q_network(env, hidden=(32,))
    dqn = DQNLoss(q, action_space=env.full_action_spec["option"], delay_value=False)
    dqn.set_keys(action="option")
    out = dqn(data.clone())
    assert torch.isfinite(out["loss"])
    # The greedy option respects the mask.
    td = q(env.reset())
    assert td["action_mask"].gather(-1, td["option"][..., None]).all()
    qr = make_q_network(env, hidden=(32,), num_outputs_per_option=5)
    assert qr(env.reset())["quantiles"].shape == (4, 5, NUM_OPTIONS)


def test_continuous_actor_for_the_no_hierarchy_ablation_stays_within_the_bounds():
    env = HighwayEnv(random_traffic_bank(8), batch_size=16)
    actor = make_continuous_actor(env, hidden=(32,))
    with torch.no_grad():
        r = env.rollout(30, actor, break_when_any_done=False)
    low, high = env.action_spec.space.low[0], env.action_spec.space.high[0]
    assert (r["action"] >= low).all() and (r["action"] <= high).all()
    assert r["action"][..., 1].std() > 0.1  # it explores
