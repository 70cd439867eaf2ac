"""The batched gymnasium view: make_vec, both autoreset modes, bounded observations, vector wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import FlattenObservation

from sadrl.envs import observation as ob
from sadrl.envs.config import HighwayConfig
from sadrl.gym_views import GYM_ID, OPTIONS_GYM_ID, HighwayVectorEnv
from sadrl.scenarios.builders import random_traffic_bank


@pytest.fixture(scope="module")
def traffic():
    return random_traffic_bank(6, horizon=80, seed=1)


def _roll(venv, steps, actions):
    """Every step's results; ``actions(k)`` gives the batch of actions of step ``k``."""
    out = [venv.reset(seed=0)]
    for k in range(steps):
        out.append(venv.step(actions(k)))
    return out


def test_make_vec_builds_the_batched_view_with_its_autoreset_mode(traffic):
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        venv = gym.make_vec(GYM_ID, num_envs=4, vectorization_mode="vector_entry_point", bank=traffic,
                            autoreset_mode=mode)
        assert isinstance(venv.unwrapped, HighwayVectorEnv) and venv.num_envs == 4
        assert venv.metadata["autoreset_mode"] == mode
    assert gym.make_vec(GYM_ID, num_envs=2, bank=traffic).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


def test_same_step_autoreset_reports_the_last_step_as_gymnasium_does(traffic):
    venv = HighwayVectorEnv(8, traffic, seed=0, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = venv.reset(seed=0)
    venv.action_space.seed(0)
    finished = 0
    for _ in range(120):
        obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)
        assert rew.shape == term.shape == trunc.shape == (8,)
        done = term | trunc
        if done.any():
            assert (infos["_final_obs"] == done).all() and (infos["_final_info"] == done).all()
            for i in np.flatnonzero(done):
                assert venv.single_observation_space.contains(infos["final_obs"][i])
                assert infos["final_info"]["termination"][i] > 0  # how it ended
                assert infos["termination"][i] == 0  # the new episode runs
            assert infos["final_obs"][~done].tolist() == [None] * int((~done).sum())
            assert (venv._td["state", "t"][done] == 0).all()  # the returned one is the new episode's first
            finished += int(done.sum())
        else:
            assert "final_obs" not in infos and "final_info" not in infos
    assert finished > 8


def test_next_step_autoreset_returns_the_last_obs_then_the_first_of_the_next_episode(traffic):
    # Both modes on the same seed and actions: NEXT_STEP returns what SAME_STEP puts in final_obs,
    # and one step later (action ignored, reward 0) what SAME_STEP returned as the new first.
    full = np.tile(np.array([[1.0, 1.0]], np.float32), (4, 1))  # steer hard: off the road soon
    same = _roll(HighwayVectorEnv(4, traffic, autoreset_mode="SameStep"), 60, lambda k: full)
    nxt = _roll(HighwayVectorEnv(4, traffic), 61, lambda k: full)
    first_done = next(k for k in range(1, 61) if (same[k][2] | same[k][3]).any())
    done = same[first_done][2] | same[first_done][3]
    for i in np.flatnonzero(done):
        for key in ("ego", "neighbors", "goal"):
            np.testing.assert_array_equal(nxt[first_done][0][key][i], same[first_done][4]["final_obs"][i][key])
            np.testing.assert_array_equal(nxt[first_done + 1][0][key][i], same[first_done][0][key][i])
        assert nxt[first_done][2][i] or nxt[first_done][3][i]
        assert nxt[first_done + 1][1][i] == 0.0 and not (nxt[first_done + 1][2][i] or nxt[first_done + 1][3][i])
        assert nxt[first_done + 1][4]["termination"][i] == 0
    # The others stepped on as usual in both.
    for key in ("ego", "neighbors", "goal"):
        np.testing.assert_array_equal(nxt[first_done + 1][0][key][~done], same[first_done + 1][0][key][~done])


def test_bounded_features_have_finite_bounds_and_rollouts_stay_inside(traffic):
    venv = HighwayVectorEnv(8, traffic, seed=0, autoreset_mode="SameStep")
    space = venv.single_observation_space
    vp = HighwayConfig().vehicle
    ego = ob.EGO_INDEX
    assert space["ego"].high[ego["speed"]] == pytest.approx(vp.v_max / ob.SPEED_SCALE)
    assert space["ego"].low[ego["speed"]] == pytest.approx(0.0, abs=1e-6)
    assert np.isfinite(space["ego"].low[ego["steering_angle"]]) and np.isinf(space["ego"].high[ego["lane_curvature"]])
    assert (space["neighbors"].high[:, ob.NEIGHBOR_INDEX["gap"]] == pytest.approx(1.0))
    assert not space["ego"].contains(np.where(np.arange(12) == ego["speed"], 2.0, 0.0).astype(np.float32))
    # Extreme controls (the corners of the action box) and random ones push the features to their ends.
    rng = np.random.default_rng(0)
    obs, _ = venv.reset(seed=0)
    speeds = [obs["ego"][:, ego["speed"]]]
    for k in range(150):
        a = rng.choice([-1.0, 1.0], size=(8, 2)).astype(np.float32) if k % 2 else venv.action_space.sample()
        obs, _, _, _, infos = venv.step(a)
        assert venv.observation_space.contains(obs)
        for i in np.flatnonzero(infos.get("_final_obs", [])):
            assert space.contains(infos["final_obs"][i])
        speeds.append(obs["ego"][:, ego["speed"]])
    speeds = np.concatenate(speeds)
    assert speeds.max() - speeds.min() > 0.2  # a wide range was visited


def test_flatten_observation_wraps_the_batched_view(traffic):
    venv = FlattenObservation(gym.make_vec(GYM_ID, num_envs=3, bank=traffic))
    obs, _ = venv.reset(seed=0)
    size = len(ob.EGO_FEATURES) + len(ob.NEIGHBOR_SLOTS) * len(ob.NEIGHBOR_FEATURES) + len(ob.GOAL_FEATURES)
    assert obs.shape == (3, size) and venv.observation_space.contains(obs)
    raw = venv.unwrapped._obs(venv.unwrapped._td)
    np.testing.assert_array_equal(obs, np.concatenate([raw["ego"], raw["goal"], raw["neighbors"].reshape(3, -1)], 1))
    obs, *_ = venv.step(venv.action_space.sample())
    assert obs.shape == (3, size) and venv.observation_space.contains(obs)


def test_make_vec_of_the_options_view_steps_decisions_with_both_autoreset_modes(traffic):
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        venv = gym.make_vec(OPTIONS_GYM_ID, num_envs=2, bank=traffic, autoreset_mode=mode)
        assert venv.metadata["autoreset_mode"] == mode and venv.action_space.shape == (2,)
        obs, infos = venv.reset(seed=0)
        assert venv.observation_space.contains(obs)
        ended = 0
        for _ in range(40):
            obs, rew, term, trunc, infos = venv.step(np.zeros(2, np.int64))
            assert venv.observation_space.contains(obs)
            assert (infos["steps"][infos["_steps"]] >= 1).all()  # a decision ran (NEXT_STEP: not on a reset)
            if mode == AutoresetMode.SAME_STEP and (term | trunc).any():
                assert (infos["_final_info"] == (term | trunc)).all()
                ended += 1
        assert mode == AutoresetMode.NEXT_STEP or ended > 0
