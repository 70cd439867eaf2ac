"""Frames of the gymnasium views and of the TorchRL env: RecordVideo, pixels where the state says."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import RecordVideo

from sadrl.envs.highway import HighwayEnv
from sadrl.envs.render import EGO_RGB, TRAFFIC_RGB, FrameStyle, ego_pose, world_to_pixels
from sadrl.gym_views import GYM_ID, OPTIONS_GYM_ID, HighwayGymEnv, HighwayVectorEnv
from sadrl.modules.options import option_index
from sadrl.scenarios.builders import random_traffic_bank

from .scenarios import bank, free_road_goal


@pytest.fixture(scope="module")
def traffic():
    return random_traffic_bank(2, num_vehicles=9, horizon=60, seed=4)


def _frames(path) -> tuple[int, np.ndarray]:
    """The frames in a video file as ffmpeg counts them, and the first one."""
    import imageio

    with imageio.get_reader(path, "ffmpeg") as reader:
        return reader.count_frames(), reader.get_data(0)


def _traffic_in_view(frame, state, env: HighwayEnv, style: FrameStyle) -> int:
    """How many of the scenario's other vehicles at the state's step are painted where the bank puts them."""
    b, t = env.bank[int(state["scenario"][0])], int(state["t"][0])
    ego = ego_pose(state, 0, env.config)
    seen = 0
    for i in np.flatnonzero(b.veh_valid[:, t].numpy()):
        col, row = world_to_pixels(float(b.veh_x[i, t]), float(b.veh_y[i, t]), ego, style)
        if 2 <= col < style.width - 2 and 20 <= row < style.height - 2:  # below the text line
            assert tuple(frame[int(round(float(row))), int(round(float(col)))]) == TRAFFIC_RGB
            seen += 1
    return seen


@pytest.mark.parametrize("env_id", [GYM_ID, OPTIONS_GYM_ID])
def test_record_video_writes_every_step_of_an_episode(tmp_path, env_id):
    free = bank(free_road_goal(goal=(150.0, 250.0)))
    env = RecordVideo(gym.make(env_id, bank=free, render_mode="rgb_array"), str(tmp_path / "videos"),
                      episode_trigger=lambda e: True, disable_logger=True)
    assert env.metadata["render_fps"] == 10
    env.reset(seed=0)
    action = np.zeros(2, np.float32) if env_id == GYM_ID else option_index("keep_lane", "maintain")
    steps = 0
    while True:
        *_, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    assert len(env.recorded_frames) == steps + 1  # the first state and one frame per step
    env.close()
    assert info["termination"] == "goal_reached"
    (video,) = (tmp_path / "videos").glob("*.mp4")
    count, first = _frames(video)
    assert count in (steps, steps + 1)  # moviepy 2.1's writer drops a clip's last frame
    style = FrameStyle()
    centre = first[style.height // 2, int(style.behind * style.px_per_m)].astype(int)
    assert np.abs(centre - EGO_RGB).max() < 40  # the ego, through the codec
    # The options view draws one frame per decision, not per simulator step.
    assert env_id == GYM_ID or steps < 50


def test_the_frame_shows_the_ego_and_the_traffic_where_the_state_says(traffic):
    env = HighwayGymEnv(traffic, render_mode="rgb_array")
    env.reset(seed=0)
    sim, style = env.sim, FrameStyle()
    seen = 0
    for k in range(12):
        frame = env.render()
        assert frame.shape == style.shape and frame.dtype == np.uint8
        # The ego's box centre sits at the fixed pixel; the other vehicles at their places at this step.
        assert tuple(frame[style.height // 2, int(style.behind * style.px_per_m)]) == EGO_RGB
        seen += _traffic_in_view(frame, env._td["state"], sim, style)
        env.step(np.array([0.05, 0.5], np.float32))
    assert seen > 5 and int(env._td["state", "t"][0]) == 12


def test_the_vector_view_renders_every_sub_env_as_gymnasium_expects(traffic):
    venv = HighwayVectorEnv(3, traffic, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 3
    np.testing.assert_array_equal(frames[1], venv.frame(1))
    assert HighwayVectorEnv(2, traffic).reset(seed=0) and HighwayVectorEnv(2, traffic).render() is None


def test_human_rendering_needs_a_display(traffic, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(gym.error.Error, match="needs a display"):
        HighwayGymEnv(traffic, render_mode="human")
    with pytest.raises(ValueError, match="render_mode must be one of"):
        HighwayGymEnv(traffic, render_mode="rgb")


def test_torchrl_pixel_render_transform_and_video_recorder_draw_the_states_of_a_rollout(traffic, tmp_path):
    from torchrl.envs import TransformedEnv
    from torchrl.record import PixelRenderTransform, VideoRecorder
    from torchrl.record.loggers import CSVLogger

    # The env keeps no state: the transform passes the tensordict (index=None: every sub-env).
    base = HighwayEnv(traffic, batch_size=2, seed=0)
    env = TransformedEnv(base, PixelRenderTransform(pass_tensordict=True, index=None))
    logger = CSVLogger("run", log_dir=str(tmp_path), video_format="pt")
    env.append_transform(VideoRecorder(logger, tag="episode", in_keys=["pixels"]))
    td = env.rollout(6, break_when_any_done=False)
    style = FrameStyle()
    assert td["next", "pixels"].shape == (2, 6, *style.shape) and td["next", "pixels"].dtype == torch.uint8
    seen = 0
    for k in (0, 5):
        nxt = td["next"][:, k]
        assert (nxt["state", "t"] == k + 1).all()
        for i in range(2):
            frame = nxt["pixels"][i].numpy()
            np.testing.assert_array_equal(frame, base.render(nxt, i))
            assert tuple(frame[style.height // 2, int(style.behind * style.px_per_m)]) == EGO_RGB
            seen += _traffic_in_view(frame, nxt["state"][i:i + 1], base, style)
    assert seen > 0
    env.transform[-1].dump()
    (video,) = (tmp_path / "run" / "videos").glob("episode*.pt")
    assert torch.load(video).shape == (1, 7, 3, style.height, 2 * style.width)  # reset + 6 steps, side by side


def test_the_options_view_writes_the_option_and_the_shield_on_the_frame(traffic):
    from sadrl.gym_views import HighwayOptionsGymEnv

    env = HighwayOptionsGymEnv(traffic, render_mode="rgb_array")
    env.reset(seed=0)
    plain = env.render()  # before any decision: time and speed only
    np.testing.assert_array_equal(plain, env.env.base_env.render(env._td, 0))
    env.step(option_index("keep_lane", "maintain"))
    frame, bare = env.render(), env.env.base_env.render(env._td, 0)
    band = 16  # the text line
    np.testing.assert_array_equal(frame[band:], bare[band:])  # the same state drawn
    assert (frame[:band] != bare[:band]).any()  # and the option's text added to the line


def test_the_batched_options_view_renders_every_sub_env_with_its_option(traffic):
    venv = gym.make_vec(OPTIONS_GYM_ID, num_envs=2, bank=traffic, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.step(np.array([option_index("keep_lane", "maintain")] * 2))
    frames, base, td = venv.render(), venv.unwrapped.env.base_env, venv.unwrapped._td
    assert isinstance(frames, tuple) and len(frames) == 2
    for i, frame in enumerate(frames):
        bare = base.render(td, i)
        np.testing.assert_array_equal(frame[16:], bare[16:])  # sub-env i's state
        assert (frame[:16] != bare[:16]).any()  # with its option on the text line
