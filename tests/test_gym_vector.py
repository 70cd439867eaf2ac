"""The batched gymnasium view: make_vec, both autoreset modes, bounded observations, vector wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import FlattenObservation

from sadrl.envs import observation as ob
from sadrl.envs.config import HighwayConfig
from sadrl.envs.metrics import Termination
from sadrl.gym_views import GYM_ID, OPTIONS_GYM_ID, HighwayOptionsVectorEnv, HighwayVectorEnv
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


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_batched_options_view_decides_like_single_views_in_turn(traffic, mode):
    # One batched simulator against gymnasium's SyncVectorEnv of single views (seeds 3 + i):
    # the same observations, rewards, ends, steps per decision and final observations.
    batched = gym.make_vec(OPTIONS_GYM_ID, num_envs=3, bank=traffic, autoreset_mode=mode)
    assert isinstance(batched.unwrapped, HighwayOptionsVectorEnv) and batched.metadata["autoreset_mode"] == mode
    single = gym.make_vec(OPTIONS_GYM_ID, num_envs=3, vectorization_mode="sync", bank=traffic,
                          vector_kwargs={"autoreset_mode": mode})
    code = {t.label: int(t) for t in Termination}
    ob_b, _ = batched.reset(seed=3)
    ob_s, _ = single.reset(seed=3)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(40):
        a = rng.integers(12, size=3)
        ob_b, rew_b, term_b, trunc_b, info_b = batched.step(a)
        ob_s, rew_s, term_s, trunc_s, info_s = single.step(a)
        assert batched.observation_space.contains(ob_b)
        for key in ob_s:
            np.testing.assert_allclose(ob_b[key], ob_s[key], atol=1e-5)
        np.testing.assert_allclose(rew_b, rew_s, atol=1e-4)
        assert (term_b == term_s).all() and (trunc_b == trunc_s).all()
        for key in ("steps", "executed_option", "shield_intervened"):
            assert (info_b[f"_{key}"] == info_s[f"_{key}"]).all()
            assert (info_b[key][info_b[f"_{key}"]] == info_s[key][info_s[f"_{key}"]]).all()
        assert [code[t] for t in info_s["termination"]] == info_b["termination"].tolist()
        if "final_obs" in info_s:
            ended += 1
            assert (info_b["_final_obs"] == info_s["_final_obs"]).all()
            for i in np.flatnonzero(info_s["_final_obs"]):
                for key in ob_s:
                    np.testing.assert_allclose(info_b["final_obs"][i][key], info_s["final_obs"][i][key], atol=1e-5)
                fin = info_s["final_info"]
                assert info_b["final_info"]["steps"][i] == fin["steps"][i]
                assert info_b["final_info"]["termination"][i] == code[fin["termination"][i]] > 0
        else:
            assert "final_obs" not in info_b
    assert mode == AutoresetMode.NEXT_STEP or ended > 0
