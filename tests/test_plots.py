"""Training curves: CSV runs read back, the mean and spread over seeds, the PNG."""

import numpy as np
import pytest

from sadrl.cli import main
from sadrl.envs.metrics import REASONS
from sadrl.plots import group_runs, mean_and_spread, read_scalar


def _run(root, name, steps, goal):
    run = root / name
    (run / "scalars" / "train").mkdir(parents=True)
    for reason in REASONS:
        values = goal if reason == "goal_reached" else [(1 - g) / (len(REASONS) - 1) for g in goal]
        (run / "scalars" / "train" / f"share_{reason}.csv").write_text(
            "".join(f"{s},{v}\n" for s, v in zip(steps, values)))
    return run


def test_mean_and_spread_on_a_common_grid():
    a = (np.array([0.0, 10.0]), np.array([0.0, 1.0]))
    b = (np.array([0.0, 5.0, 12.0]), np.array([0.5, 0.5, 0.5]))
    grid, mean, low, high = mean_and_spread([a, b], points=3)
    assert grid.tolist() == [0.0, 5.0, 10.0]  # only the steps both cover
    assert mean.tolist() == pytest.approx([0.25, 0.5, 0.75])
    assert low.tolist() == pytest.approx([0.0, 0.5, 0.5]) and high.tolist() == pytest.approx([0.5, 0.5, 1.0])


def test_plot_command_groups_seeds_and_writes_a_png(tmp_path, capsys):
    runs = [_run(tmp_path, "a2c__seed0__t", [100, 200, 300], [0.1, 0.4, 0.8]),
            _run(tmp_path, "a2c__seed1__t", [100, 200, 300], [0.2, 0.5, 0.6]),
            _run(tmp_path, "dqn__seed0__t", [100, 200, 300], [0.0, 0.1, 0.2])]
    assert {k: len(v) for k, v in group_runs(runs).items()} == {"a2c": 2, "dqn": 1}
    steps, values = read_scalar(runs[0], "train/share_goal_reached")
    assert steps.tolist() == [100, 200, 300] and values.tolist() == [0.1, 0.4, 0.8]
    out = tmp_path / "curves.png"
    assert main(["plot", *map(str, runs), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(tmp_path / "missing"), "-o", str(out)]) == 1
    assert "no scalar 'train/share_goal_reached'" in capsys.readouterr().err


def test_a_resumed_run_is_one_curve(tmp_path):
    from sadrl.plots import seed_curve

    # One folder: the resumed run logged 300 and 400 again after its checkpoint at 200; its rows count.
    run = _run(tmp_path, "a2c__seed0__t1", [100, 200, 300, 400, 300, 400, 500], [0.1, 0.2, 0.9, 0.9, 0.3, 0.4, 0.5])
    steps, values = seed_curve([run], "train/share_goal_reached")
    assert steps.tolist() == [100, 200, 300, 400, 500] and values.tolist() == [0.1, 0.2, 0.3, 0.4, 0.5]
    # Two folders of one seed (a resumed run logged apart), one of them too short to hold the share: one curve.
    second = _run(tmp_path, "a2c__seed0__t2", [600, 700], [0.6, 0.7])
    (tmp_path / "a2c__seed0__t3" / "scalars").mkdir(parents=True)
    steps, values = seed_curve([second, run, tmp_path / "a2c__seed0__t3"], "train/share_goal_reached")
    assert steps.tolist() == [100, 200, 300, 400, 500, 600, 700] and values[-1] == 0.7
    out = tmp_path / "curves.png"
    assert main(["plot", str(run), str(second), str(tmp_path / "a2c__seed0__t3"), "-o", str(out)]) == 0


def test_test_g_and_losses_get_panels_of_their_own(tmp_path):
    from sadrl.plots import extra_panels

    plain = _run(tmp_path, "a2c__seed0__t", [100, 200], [0.1, 0.4])
    assert extra_panels([plain]) == []
    rich = _run(tmp_path, "a2c__seed1__t", [100, 200], [0.2, 0.5])
    (rich / "scalars" / "test" / "share").mkdir(parents=True)
    (rich / "scalars" / "test" / "share" / "goal_reached.csv").write_text("100,0.5\n200,0.75\n")
    (rich / "scalars" / "train" / "loss_critic.csv").write_text("100,2.0\n200,1.0\n")
    names = [name for name, _, _ in extra_panels([plain, rich])]
    assert names == ["test/share/goal_reached", "train/loss_critic"]
    out = tmp_path / "curves.png"
    assert main(["plot", str(plain), str(rich), "-o", str(out)]) == 0
    from PIL import Image

    with Image.open(out) as im, Image.open(main_only(tmp_path, plain)) as one_row:
        assert im.size[1] > 1.8 * one_row.size[1]  # a second row of panels


def main_only(tmp_path, run):
    out = tmp_path / "one_row.png"
    assert main(["plot", str(run), "-o", str(out)]) == 0
    return out
