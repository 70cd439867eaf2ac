"""The gymnasium views: env checker, registration, the default bank, the hierarchical view."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from sadrl.gym_views import GYM_ID, OPTIONS_GYM_ID, HighwayGymEnv, HighwayOptionsGymEnv
from sadrl.scenarios.builders import random_traffic_bank

from .scenarios import bank, free_road_goal


@pytest.fixture(scope="module")
def traffic():
    return random_traffic_bank(6, horizon=80, seed=1)


def test_gymnasium_env_checker(traffic):
    check_env(HighwayGymEnv(traffic, render_mode="rgb_array"))


def test_registered_id_makes_the_env_on_the_default_sets_train_split():
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set

    env = gym.make(GYM_ID)
    train = load_set(ensure_default_set(stream=None), "train")
    played = env.unwrapped.sim.bank
    assert played.batch_size == train.batch_size
    torch.testing.assert_close(played.ego_x, train.ego_x) and torch.testing.assert_close(played.veh_x, train.veh_x)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and info["termination"] == "running"
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


def test_a_module_qualified_id_imports_the_views_first(traffic):
    for env_id in (GYM_ID, OPTIONS_GYM_ID):
        env = gym.make(f"sadrl.gym_views:{env_id}", bank=traffic)
        assert env.spec.id == env_id and env.observation_space.contains(env.reset(seed=0)[0])


def test_single_env_episode_ends_with_reason():
    env = HighwayGymEnv(bank(free_road_goal(goal=(150.0, 250.0))))
    env.reset(seed=0)
    for k in range(200):
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            break
    assert info["termination"] == "goal_reached" and reward == 1.0 and terminated and k + 1 == 50


def test_normalized_actions_map_onto_the_control_bounds():
    raw = HighwayGymEnv(bank(free_road_goal()), normalized_actions=False)
    norm = HighwayGymEnv(bank(free_road_goal()))
    raw.reset(seed=0), norm.reset(seed=0)
    a = raw.step(np.array([0.2, -5.75], np.float32))[0]
    b = norm.step(np.array([0.5, -0.5], np.float32))[0]
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-6)


def test_hierarchical_view_passes_the_checker_and_publishes_the_mask(traffic):
    check_env(HighwayOptionsGymEnv(traffic, render_mode="rgb_array"))
    env = gym.make(OPTIONS_GYM_ID, bank=traffic)
    obs, info = env.reset(seed=0)
    assert env.action_space.n == 12 and obs["action_mask"].shape == (12,)
    assert np.array_equal(obs["action_mask"].astype(bool), info["action_mask"])
    # Each simulator step: the control it receives, the pilot's for the executed and for the
    # requested option (same observation and maneuver state), and the acceleration it applied.
    base, pilot = env.unwrapped.env.base_env, env.unwrapped.pilot
    steps, step = [], base._step

    def spy(td):
        out = step(td)
        executed, requested = td["next", "executed_option"], td["option"]
        steps.append((td["action"][0], pilot.control(td, executed)[0][0], pilot.control(td, requested)[0][0],
                      bool(td["next", "shield_intervened"][0]), out["state", "accel"][0]))
        return out

    base._step = spy
    rng = np.random.default_rng(0)
    intervened = 0
    for _ in range(100):
        a = int(rng.integers(12))  # ignores the mask on purpose
        mask = env.unwrapped.action_masks()
        obs, reward, terminated, truncated, info = env.step(a)
        # A masked request is replaced; an allowed one runs unless the mask changes under it
        # during the decision (the following distance shrinks, a gap closes).
        assert info["shield_intervened"] or (mask[a] and info["executed_option"] == a)
        intervened += info["shield_intervened"]
        if terminated or truncated:
            obs, info = env.reset()
    assert intervened > 0
    redirected = 0
    for received, for_executed, for_requested, replaced, applied in steps:
        torch.testing.assert_close(received, for_executed)  # the simulator drives the replacement
        redirected += replaced and bool((received - for_requested).abs().max() > 1e-3)
        assert abs(float(applied - received[1])) < 1e-4  # and the ego follows that control
    assert redirected > 0  # where the masked option would have driven otherwise


def test_a_hierarchical_gym_step_is_one_decision():
    from sadrl.modules.options import OptionConfig, option_index

    free = bank(free_road_goal(speed=20.0, goal=(800.0, 900.0), horizon=200))
    keep, left = option_index("keep_lane", "maintain"), option_index("change_left", "maintain")
    env = HighwayOptionsGymEnv(free, options=OptionConfig(decision_period=1.0))
    env.reset(seed=0)
    assert env.step(keep)[4]["steps"] == 10  # held for its 1 s period
    obs, _, _, _, info = env.step(left)  # a lane change runs until the pilot ends it: 4 s
    assert info["steps"] == 40 and info["executed_option"] == left
    assert round(float(obs["ego"][3]) * 2) == 0  # in the left lane now (lane index 0 of 3)
    flat = HighwayOptionsGymEnv(free, options=OptionConfig(decision_period=0.1))
    flat.reset(seed=0)
    assert flat.step(left)[4]["steps"] == 1


def test_views_return_the_neighbor_motion_an_env_config_asks_for(traffic):
    from sadrl.envs.config import HighwayConfig

    config = HighwayConfig(neighbor_motion=True)
    for view in (HighwayGymEnv(traffic, config=config), HighwayOptionsGymEnv(traffic, config=config)):
        check_env(view, skip_render_check=True)
        obs, _ = view.reset(seed=0)
        assert obs["neighbor_motion"].shape == (6, 2) and view.observation_space.contains(obs)
    assert "neighbor_motion" not in HighwayGymEnv(traffic).reset(seed=0)[0]
