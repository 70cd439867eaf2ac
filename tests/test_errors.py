"""sadrl.errors: a user error is one line on stderr and an exit status; a bug keeps its traceback."""

import pytest

from sadrl.errors import UsageError, UserError, exits_on_user_error, is_user_error, run_main, user_error_message


def _raise(error):
    raise error


@pytest.fixture(autouse=True)
def no_debug(monkeypatch):
    monkeypatch.delenv("SADRL_DEBUG", raising=False)


@pytest.mark.parametrize("error, status, line", [
    (UserError("set.yaml: unknown key 'lr'"), 1, "set.yaml: unknown key 'lr'"),
    (UsageError("argument --batch: must be at least 1"), 2, "argument --batch: must be at least 1"),
    (ValueError("config: lr must be positive,\n  got -1"), 1, "config: lr must be positive, got -1"),
    (FileNotFoundError(2, "No such file or directory", "a/b.xml"), 1, "a/b.xml: No such file or directory"),
    (FileExistsError("sets/x: exists"), 1, "sets/x: exists"),
    (PermissionError(13, "Permission denied", "out.png"), 1, "out.png: Permission denied"),
])
def test_a_user_error_is_one_line_and_a_status(error, status, line, capsys):
    assert run_main(_raise, error, prog="tool") == status
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == f"tool: {line}\n"


def test_the_status_of_a_normal_return():
    assert run_main(lambda: None) == 0
    assert run_main(lambda x: x, 3) == 3


def test_other_exceptions_keep_their_traceback(capsys):
    with pytest.raises(ZeroDivisionError):
        run_main(lambda: 1 / 0)
    with pytest.raises(KeyError):
        run_main(_raise, KeyError("x"))
    assert capsys.readouterr().err == ""


def test_debug_shows_the_traceback_of_user_errors(monkeypatch):
    with pytest.raises(UserError):
        run_main(_raise, UserError("x"), debug=True)
    monkeypatch.setenv("SADRL_DEBUG", "1")
    with pytest.raises(ValueError):
        run_main(_raise, ValueError("x"))


def test_checkpoint_and_commonroad_errors_are_user_errors():
    from sadrl.scenarios.commonroad_types import CommonRoadError
    from sadrl.trainers.checkpoints import CheckpointError

    assert is_user_error(CheckpointError("a.pt: no such checkpoint"))
    assert is_user_error(CommonRoadError("f.xml:3: malformed XML"))
    assert not is_user_error(RuntimeError("a bug"))
    assert user_error_message(CheckpointError("a.pt: no such checkpoint")) == "a.pt: no such checkpoint"


def test_the_decorator_returns_or_exits(capsys):
    @exits_on_user_error("trainer")
    def train(value):
        if value < 0:
            raise ValueError(f"config: value must be positive, got {value}")
        return value * 2

    assert train(2) == 4
    with pytest.raises(SystemExit) as stop:
        train(-1)
    assert stop.value.code == 1
    assert capsys.readouterr().err == "trainer: config: value must be positive, got -1\n"


def _interrupted():
    raise KeyboardInterrupt


def test_ctrl_c_is_one_line_and_status_130(capsys, monkeypatch):
    monkeypatch.delenv("SADRL_DEBUG", raising=False)
    assert run_main(_interrupted) == 130
    assert capsys.readouterr().err == "sadrl: interrupted\n"
    with pytest.raises(KeyboardInterrupt):
        run_main(_interrupted, debug=True)


def test_an_interrupted_build_says_the_same_command_continues_it(tmp_path, capsys, monkeypatch):
    import sadrl.scenarios.building as ds
    from sadrl.cli import main

    monkeypatch.delenv("SADRL_DEBUG", raising=False)
    monkeypatch.setattr(ds, "build_synthetic_set", lambda *a, **k: _interrupted())
    assert main(["scenarios", "build", "A", "--train", "1", "--test", "0", "--out", str(tmp_path / "set")]) == 130
    assert capsys.readouterr().err.splitlines() == [
        f"sadrl: {tmp_path / 'set'}: build interrupted; the same command continues it", "sadrl: interrupted"]


def test_the_decorator_ends_ctrl_c_with_one_line(capsys, monkeypatch):
    monkeypatch.delenv("SADRL_DEBUG", raising=False)
    with pytest.raises(SystemExit) as stop:
        exits_on_user_error("sadrl.trainers.a2c")(_interrupted)()
    assert stop.value.code == 130 and capsys.readouterr().err == "sadrl.trainers.a2c: interrupted\n"
