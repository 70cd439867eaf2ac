"""User errors: one line on stderr and an exit status, not a traceback.

A user error is one the person running a command can fix: a missing or unreadable file, an
existing output folder, an unknown key, a value out of range. The commands report it as one line,
``PROG: MESSAGE``, on stderr and exit non-zero (2 for usage errors, 1 otherwise); any other
exception is a bug and keeps its traceback. ``SADRL_DEBUG=1`` in the environment (or
``sadrl --debug``) shows the traceback of user errors too.

What counts as a user error (:func:`is_user_error`): :class:`UserError` and its subclasses,
``ValueError`` (config checks, :class:`~sadrl.scenarios.commonroad_types.CommonRoadError`), the file errors
``FileNotFoundError``, ``FileExistsError``, ``IsADirectoryError``, ``NotADirectoryError`` and
``PermissionError``, and :class:`~sadrl.trainers.checkpoints.CheckpointError`.

Use in a command's entry point::

    from sadrl.errors import run_main, exits_on_user_error

    def main(argv=None) -> int:
        return run_main(real_main, argv, prog="sadrl")      # the exit status

    @exits_on_user_error("sadrl.trainers.a2c")              # raises SystemExit on a user error
    def train(cfg): ...
"""

from __future__ import annotations

import functools
import os
import sys
from typing import Any, Callable

__all__ = ["UserError", "UsageError", "is_user_error", "user_error_message", "debug_requested", "report",
           "run_main", "exits_on_user_error"]

#: The environment variable that asks for tracebacks of user errors (``1``, ``true``, ``yes``).
DEBUG_VARIABLE = "SADRL_DEBUG"

_FILE_ERRORS = (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError)


class UserError(Exception):
    """An error the user can fix; its message names the file, key or value and what is wrong."""

    #: The exit status a command ends with.
    exit_status = 1


class UsageError(UserError):
    """A command line that does not parse (unknown option, a value of the wrong kind)."""

    exit_status = 2


def _user_error_types() -> tuple[type[BaseException], ...]:
    types: tuple[type[BaseException], ...] = (UserError, ValueError, *_FILE_ERRORS)
    # Only a loaded module can have raised its error: no import (of torch) just to check.
    checkpoints = sys.modules.get("sadrl.trainers.checkpoints")
    if checkpoints is not None and hasattr(checkpoints, "CheckpointError"):
        types += (checkpoints.CheckpointError,)
    return types


def is_user_error(error: BaseException) -> bool:
    """Whether ``error`` is reported as one line (see the module's documentation)."""
    return isinstance(error, _user_error_types())


def user_error_message(error: BaseException) -> str:
    """``error`` as one line: a file error as ``FILE: reason``, any newline folded into a space."""
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        text = f"{error.filename}: {error.strerror}"
        if error.filename2 is not None:
            text = f"{error.filename} -> {error.filename2}: {error.strerror}"
    else:
        text = str(error) or type(error).__name__
    return " ".join(text.split())


def debug_requested() -> bool:
    """Whether ``SADRL_DEBUG`` asks for tracebacks (``1``, ``true``, ``yes``, ``on``)."""
    return os.environ.get(DEBUG_VARIABLE, "").strip().lower() in ("1", "true", "yes", "on")


#: The exit status after Ctrl-C (128 + SIGINT).
INTERRUPTED = 130


def report(error: BaseException, prog: str = "sadrl", stream=None) -> int:
    """Write ``PROG: MESSAGE`` (one line) to ``stream`` (default: the current stderr); the exit status."""
    print(f"{prog}: {user_error_message(error)}", file=stream if stream is not None else sys.stderr, flush=True)
    return getattr(error, "exit_status", 1)


def _interrupted(prog: str, debug: bool) -> int:
    """Within an ``except KeyboardInterrupt``: re-raise under the debug switch, else ``PROG: interrupted``
    on stderr; the exit status."""
    if debug or debug_requested():
        raise
    print(f"{prog}: interrupted", file=sys.stderr, flush=True)
    return INTERRUPTED


def _reported(error: BaseException, debug: bool) -> bool:
    return is_user_error(error) and not (debug or debug_requested())


def run_main(fn: Callable[..., Any], *args: Any, prog: str = "sadrl", debug: bool = False, **kwargs: Any) -> int:
    """Call ``fn(*args, **kwargs)`` and return its exit status (None counts as 0).

    A user error is reported as one line (:func:`report`) and its status returned, unless
    ``debug`` or ``SADRL_DEBUG`` asks for the traceback; other exceptions propagate. Ctrl-C
    (``KeyboardInterrupt``) ends it with the line ``PROG: interrupted`` and status 130, as a shell
    reports SIGINT (the traceback only with the debug switch).
    """
    try:
        status = fn(*args, **kwargs)
    except KeyboardInterrupt:
        return _interrupted(prog, debug)
    except Exception as e:
        if not _reported(e, debug):
            raise
        return report(e, prog)
    return 0 if status is None else int(status)


def exits_on_user_error(prog: str, debug: bool = False) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: the function's result as usual; on a user error, one line and ``SystemExit``; on
    Ctrl-C, ``PROG: interrupted`` and ``SystemExit(130)`` (both with the traceback under the debug switch)."""

    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except KeyboardInterrupt:
                raise SystemExit(_interrupted(prog, debug)) from None
            except Exception as e:
                if not _reported(e, debug):
                    raise
                raise SystemExit(report(e, prog)) from None

        return wrapper

    return decorate
