"""Watching episodes: frames per step until the episode ends, videos on disk, `sadrl watch`."""

import numpy as np
import pytest
import torch
from PIL import Image

from sadrl.scenarios.builders import make_bank
from sadrl.envs.render import EGO_RGB, FrameStyle
from sadrl.evaluate import evaluate
from sadrl.modules.baselines import RuleBasedDriver, maintain_policy
from sadrl.scenarios.synthetic import generate
from sadrl.video import write_video
from sadrl.watch import record_episodes, tile


@pytest.fixture(scope="module")
def bank():
    gen = torch.Generator().manual_seed(3)
    return make_bank([generate(kind, gen) for kind in ("A", "cutout")])


def test_an_episode_has_a_frame_per_step_and_ends_as_evaluation_says(bank):
    frames, ended = record_episodes(maintain_policy(), bank, [0, 1], style=FrameStyle(text=False))
    result = evaluate(maintain_policy(), bank)
    for k in range(2):
        # The first state, then one frame after each step, up to the step the episode ended on.
        assert len(frames[k]) == int(result.steps[k]) + 1
        assert ended[k] == list(result.shares)[int(result.codes[k]) - 1]
        # The ego stays where the frame is centred on it (rear of the window's middle row).
        style = FrameStyle()
        assert tuple(frames[k][-1][style.height // 2, int(style.behind * style.px_per_m)]) == EGO_RGB


def test_tiles_keep_the_last_frame_of_an_episode_that_ended():
    a = [np.full((4, 6, 3), v, np.uint8) for v in (1, 2)]
    b = [np.full((4, 6, 3), v, np.uint8) for v in (5, 6, 7)]
    grid = tile([a, b], columns=2)
    assert len(grid) == 3 and grid[0].shape == (4, 12, 3)
    assert grid[2][0, 0, 0] == 2 and grid[2][0, 6, 0] == 7


def test_a_gif_has_every_frame(tmp_path):
    frames = [np.full((16, 24, 3), 40 * k, np.uint8) for k in range(5)]
    path = write_video(frames, tmp_path / "v.gif", fps=10)
    with Image.open(path) as im:
        assert im.n_frames == 5
        im.seek(3)
        assert np.asarray(im.convert("RGB"))[0, 0, 0] == 120


def test_a_gif_of_at_most_256_colours_keeps_every_pixel(tmp_path):
    palette = np.random.default_rng(0).integers(0, 256, size=(200, 3), dtype=np.uint8)
    picks = np.random.default_rng(1).integers(0, 200, size=(6, 30, 40))
    frames = [palette[p] for p in picks]
    path = write_video(frames, tmp_path / "v.gif", fps=10)
    with Image.open(path) as im:
        assert im.n_frames == 6
        for k, frame in enumerate(frames):
            im.seek(k)
            assert np.array_equal(np.asarray(im.convert("RGB")), frame)


def test_a_gif_of_more_colours_stays_close_to_its_frames(tmp_path):
    ramp = np.arange(64 * 64, dtype=np.int64).reshape(64, 64)  # 4096 colours
    frames = [np.stack([ramp % 256, (ramp // 16 + 40 * k) % 256, np.full_like(ramp, 9 * k)], -1).astype(np.uint8)
              for k in range(3)]
    path = write_video(frames, tmp_path / "v.gif", fps=10)
    with Image.open(path) as im:
        assert im.n_frames == 3
        im.seek(2)
        assert np.abs(np.asarray(im.convert("RGB")).astype(int) - frames[2]).mean() < 8


def test_an_unknown_video_format_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown video format '.avi'"):
        write_video([np.zeros((2, 2, 3), np.uint8)], tmp_path / "v.avi")


@pytest.mark.slow
def test_sadrl_watch_writes_a_video_for_a_baseline_and_a_checkpoint(tmp_path, capsys):
    from sadrl.cli import main
    from sadrl.scenarios.building import build_synthetic_set
    from sadrl.trainers import a2c
    from sadrl.trainers.compose import compose_config

    build_synthetic_set(tmp_path / "set", {"A": (1, 2)}, seed=0, stream=None, workers=1)
    assert main(["watch", "rule-based", "--set", str(tmp_path / "set"), "--grid", "2", "-o",
                 str(tmp_path / "rule.gif")]) == 0
    out = capsys.readouterr().out
    assert "scenario 0:" in out and "scenario 1:" in out
    with Image.open(tmp_path / "rule.gif") as im:
        assert im.n_frames > 10 and im.size == (960, 2 * FrameStyle().height)
    a2c.main(compose_config("a2c_scratch", [f"scenarios.source={tmp_path / 'set'}", "env.batch_size=4", "env.compile=false",
                                    "collector.frames_per_batch=64", "collector.total_frames=64",
                                    "logger.backend=none", f"checkpoint.path={tmp_path}/a2c.pt"]))
    assert main(["watch", str(tmp_path / "a2c.pt"), "--set", str(tmp_path / "set"), "--scenario", "1",
                 "--every", "2", "-o", str(tmp_path / "a2c.gif")]) == 0
    with Image.open(tmp_path / "a2c.gif") as im:
        assert im.n_frames > 5 and im.size == (960, FrameStyle().height)


def test_sadrl_watch_names_a_scenario_past_the_end(tmp_path, capsys):
    from sadrl.cli import main
    from sadrl.scenarios.building import build_synthetic_set

    build_synthetic_set(tmp_path / "set", {"A": (1, 1)}, seed=0, stream=None, workers=1)
    assert main(["watch", "maintain", "--set", str(tmp_path / "set"), "--scenario", "3", "-o",
                 str(tmp_path / "x.gif")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has 1 scenarios" in err[0]
    assert not (tmp_path / "x.gif").exists()


def test_an_mp4_has_every_frame(tmp_path):
    moviepy = pytest.importorskip("moviepy", reason="MP4 needs the video extra (moviepy)")
    frames = [np.full((32, 48, 3), 40 * k, np.uint8) for k in range(6)]
    path = write_video(frames, tmp_path / "v.mp4", fps=10)
    with moviepy.VideoFileClip(str(path)) as clip:
        assert clip.fps == 10 and round(clip.duration * clip.fps) == 6
        assert abs(int(clip.get_frame(0.35)[8, 8, 0]) - 120) < 12  # frame 3, lossy codec


def test_the_training_tests_video_is_the_episode_watch_draws():
    """The video drawn from the test batch's greedy row is the episode of that policy played alone."""
    from sadrl.modules.hierarchy import make_env
    from sadrl.modules.networks import make_option_actor
    from sadrl.trainers.compose import compose_config, typed
    from sadrl.trainers.config import A2CConfig
    from sadrl.trainers.evaluation import EVERY, test_figures, test_settings
    from sadrl.trainers.setup import scenario_banks

    cfg = typed(compose_config("a2c_scratch", ["logger.video_scenario=3", "env.batch_size=16"]), A2CConfig)
    _, test = scenario_banks(cfg.scenarios)
    torch.manual_seed(0)
    actor = make_option_actor(make_env(test, batch_size=2)[0], (16,))
    _, greedy, video = test_figures(actor, test, cfg, video=True)
    (alone,), (ended,) = record_episodes(actor, test, [3], every=EVERY, **test_settings(cfg))
    assert len(video) == len(alone) == -(-int(greedy.steps[3]) // EVERY) + 1
    assert all(np.array_equal(a, b) for a, b in zip(video, alone))
    assert ended == list(greedy.shares)[int(greedy.codes[3]) - 1]
    assert test_figures(actor, test, cfg)[2] is None
