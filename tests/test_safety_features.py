"""The networks' safety features: closing, needed deceleration and time gap from the observation."""

import pytest
import torch
from torch import nn

from sadrl.envs import observation as ob
from sadrl.modules.hierarchy import make_env
from sadrl.modules.networks import make_option_actor, make_q_network, make_value_network, safety_features
from sadrl.scenarios.builders import random_traffic_bank

RANGE = 100.0


def _observation(speed: float, slots: dict[str, tuple[float, float]]):
    """An ego at ``speed`` and neighbours ``slot -> (gap [m], their speed [m/s])``; the rest empty."""
    zero = torch.zeros(())
    ego = ob.encode_ego(ob.EgoReading(
        speed=torch.tensor(speed), acceleration=zero, steering_angle=zero, lane_index=torch.tensor(1),
        lane_left_exists=torch.tensor(True), lane_right_exists=torch.tensor(True), lateral_offset=zero,
        heading_error=zero, left_edge_distance=zero + 5, right_edge_distance=zero + 5, lane_width=zero + 3.5,
        lane_curvature=zero), num_lanes=3)
    neighbors = torch.tensor([[1.0, 0.0, 0.0, 0.0]] * 6)
    for slot, (gap, their_speed) in slots.items():
        neighbors[ob.SLOT_INDEX[slot]] = torch.tensor([gap / RANGE, (their_speed - speed) / ob.SPEED_SCALE, 0.0, 1.0])
    return ego, neighbors


def test_safety_features_match_a_hand_computation():
    # Ego at 30 m/s; the lead 42 m ahead at 20 m/s, the left follower 10 m behind at 34 m/s,
    # the right lead 60 m ahead at 35 m/s (pulling away); the other slots empty.
    ego, nb = _observation(30.0, {"lead": (42.0, 20.0), "left_follower": (10.0, 34.0), "right_lead": (60.0, 35.0)})
    f = safety_features(ego, nb, RANGE)
    assert f.shape == (6, 3)
    lead = f[ob.SLOT_INDEX["lead"]]
    # closing 10 m/s over 42 m: 1/TTC = 0.238 1/s (halved); 100 / (2 * 40) = 1.25 m/s^2 (/10); 42 / 30 s (/10)
    torch.testing.assert_close(lead, torch.tensor([10 / 42 / 2, 1.25 / 10, 1.4 / 10]), rtol=1e-5, atol=1e-6)
    follower = f[ob.SLOT_INDEX["left_follower"]]
    # the follower closes at 4 m/s over 10 m: 0.4 1/s (halved); 16 / 16 = 1 m/s^2; 10 m at its 34 m/s
    torch.testing.assert_close(follower, torch.tensor([0.2, 0.1, 10 / 34 / 10]), rtol=1e-5, atol=1e-6)
    # Pulling away: nothing closes; 60 m at the ego's 30 m/s.
    torch.testing.assert_close(f[ob.SLOT_INDEX["right_lead"]], torch.tensor([0.0, 0.0, 0.2]), rtol=1e-5, atol=1e-6)
    for slot in ("left_lead", "follower", "right_follower"):  # empty: nothing closing, the longest gap
        assert f[ob.SLOT_INDEX[slot]].tolist() == [0.0, 0.0, 1.0]


def test_safety_features_are_bounded_when_the_gap_closes():
    ego, nb = _observation(30.0, {"lead": (0.5, 0.0), "follower": (-1.0, 40.0)})  # near and overlapping
    f = safety_features(ego, nb, RANGE)
    for slot, time_gap in (("lead", 0.5 / 30 / 10), ("follower", 0.0)):  # an overlap counts as no gap
        assert f[ob.SLOT_INDEX[slot]].tolist() == pytest.approx([1.0, 2.0, time_gap])


def test_networks_read_the_safety_features_beside_the_observation():
    env, _ = make_env(random_traffic_bank(4), batch_size=3)
    td = env.reset()
    plain, safe = make_option_actor(env), make_option_actor(env, safety_features=True)
    first = [next(m for m in a.modules() if isinstance(m, nn.Linear)) for a in (plain, safe)]
    assert [layer.in_features for layer in first] == [38, 38 + 18]  # the observation, and the 6 x 3 beside it
    out = safe(td.clone())
    expect = safety_features(td["observation", "ego"], td["observation", "neighbors"], env.base_env.config.sensor_range)
    assert torch.equal(out["features"][:, -18:], expect.flatten(-2))
    # The critic and the Q-network take the same features.
    assert make_value_network(env, safety_features=True)(td.clone())["features"].shape == (3, 56)
    assert make_q_network(env, safety_features=True)(td.clone())["features"].shape == (3, 56)


def test_a_checkpoint_with_safety_features_is_evaluated_with_them(tmp_path):
    from tensordict.nn import InteractionType, set_interaction_type

    from sadrl.evaluation_report import checkpoint_policy
    from sadrl.trainers.checkpoints import save_checkpoint

    bank = random_traffic_bank(4, seed=3)
    env, _ = make_env(bank, batch_size=1)
    torch.manual_seed(0)
    actor = make_option_actor(env, hidden=(8,), safety_features=True)
    ckpt = save_checkpoint(tmp_path / "a.pt", {"actor": actor.state_dict(),
                                               "config": "network:\n  hidden: [8]\n  safety_features: true\n"})
    loaded, picks_options = checkpoint_policy(str(ckpt), bank)
    assert picks_options
    td = env.reset()
    with set_interaction_type(InteractionType.DETERMINISTIC):
        torch.testing.assert_close(loaded(td.clone())["logits"], actor(td.clone())["logits"])
