"""sadrl.io: atomic writes whose files and folders follow the user's umask; progress bars."""

import contextlib
import io
import os
import stat
import time

import pytest
import torch

import sadrl.io
from sadrl.io import atomic_write_bytes, atomic_write_json, make_temp_dir, progress_bar


@contextlib.contextmanager
def umask(mask):
    """Run the block under ``mask`` (the process's umask), then restore the old one."""
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask, file_mode, folder_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700),
                                                          (0o002, 0o664, 0o775)])
def test_written_files_and_folders_follow_the_umask(tmp_path, mask, file_mode, folder_mode):
    from sadrl.scenarios.building import _Staging
    from sadrl.trainers.checkpoints import load_checkpoint, save_checkpoint

    with umask(mask):
        written = atomic_write_bytes(tmp_path / "new" / "a.bin", b"abc")
        report = atomic_write_json(tmp_path / "r.json", {"a": 1})
        ckpt = save_checkpoint(tmp_path / "ckpt" / "a.pt", {"weights": torch.ones(2), "frames": 3})
        with _Staging(tmp_path / "set", overwrite=False) as stage:
            assert mode(stage) == folder_mode
            atomic_write_json(stage / "manifest.json", {})
        folder = make_temp_dir(tmp_path, ".scratch-")
    assert written.read_bytes() == b"abc" and load_checkpoint(ckpt)["frames"] == 3
    for f in (written, report, ckpt, tmp_path / "set" / "manifest.json"):
        assert mode(f) == file_mode, f
    for d in (tmp_path / "new", tmp_path / "ckpt", tmp_path / "set", folder):
        assert mode(d) == folder_mode, d
    assert folder.name.startswith(".scratch-")  # and no temporary file or partial set is left
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([folder.name, "ckpt", "new", "r.json", "set"])


def test_an_atomic_write_replaces_and_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def _save_checkpoint(path, data):
    from sadrl.trainers.checkpoints import save_checkpoint

    return save_checkpoint(path, {"weights": torch.full((4,), float(len(data)))})


@pytest.mark.parametrize("write", [atomic_write_bytes, _save_checkpoint], ids=["bytes", "checkpoint"])
@pytest.mark.parametrize("fails", ["fsync", "replace"])  # mid-write (data in the temporary file) or at the rename
def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch, write, fails):
    from sadrl.trainers.checkpoints import load_checkpoint

    target = tmp_path / "a.pt"
    _save_checkpoint(target, b"good")
    old = target.read_bytes()

    def refuse(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, fails, refuse)
    with pytest.raises(OSError, match="No space"):
        write(target, b"new bytes")
    monkeypatch.undo()
    assert target.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["a.pt"]
    assert load_checkpoint(target)["weights"].tolist() == [4.0] * 4


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _run(bar_stream, updates, pause):
    with progress_bar(updates, "work", bar_stream, unit="item") as bar:
        for _ in range(updates):
            time.sleep(pause)
            bar.update()
    return bar_stream.getvalue().count("\r")


def test_a_progress_bar_in_a_log_draws_at_most_once_an_interval_and_at_the_end(monkeypatch):
    log = io.StringIO()
    _run(log, 2000, 0.0)
    assert log.getvalue() == ""  # shorter than the first interval: nothing at all
    monkeypatch.setattr(sadrl.io, "LOG_REFRESH", (0.25, 0.25))
    log = io.StringIO()
    draws = _run(log, 40, 0.025)  # one second of work
    assert 1 <= draws <= 5 and "40/40" in log.getvalue() and log.getvalue().endswith("\n")


def test_a_progress_bar_on_a_terminal_redraws_often_with_elapsed_time_and_eta(monkeypatch):
    monkeypatch.setattr(sadrl.io, "TERMINAL_REFRESH", (0.0, 0.05))
    terminal = _Terminal()
    assert _run(terminal, 20, 0.025) >= 6
    last = terminal.getvalue().split("\r")[-1]
    assert last.startswith("work: 100%") and "20/20 [00:00<00:00" in last  # elapsed<left
    assert _run(io.StringIO(), 20, 0.025) == 0  # the same work, in a log: nothing
    assert progress_bar(3, "none", None).disable

