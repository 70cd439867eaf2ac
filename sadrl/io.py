"""Small I/O helpers: atomic writes, so an interrupted run never leaves a half-written file; progress bars.

Files and folders made here get the permissions any other program's would: the kernel applies
the user's umask (``0o666 & ~umask`` for files, ``0o777 & ~umask`` for folders), so under the
usual umask 022 a written set or checkpoint is readable by the group and others. Nothing reads
or changes the process's umask (which would race with other threads).
"""

from __future__ import annotations

import gzip
import json
import os
import secrets
import sys
from pathlib import Path
from typing import Any

__all__ = ["atomic_write_bytes", "atomic_write_gzip", "atomic_write_text", "atomic_write_json", "make_temp_dir",
           "progress_bar", "STDOUT", "STDERR"]

_TRIES = 100


def _unique(parent: Path, prefix: str, suffix: str, make) -> Path:
    """``make(path)`` for a fresh random name ``parent/prefix<random>suffix``; the path it made."""
    for _ in range(_TRIES):
        path = parent / f"{prefix}{secrets.token_hex(6)}{suffix}"
        try:
            make(path)
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{parent}: no free temporary name {prefix}...{suffix} after {_TRIES} tries")


def make_temp_dir(parent: str | os.PathLike, prefix: str) -> Path:
    """A new empty folder ``parent/<prefix><random>``, mode ``0o777 & ~umask`` (unlike ``tempfile.mkdtemp``'s 0700)."""
    return _unique(Path(parent), prefix, "", lambda p: os.mkdir(p, 0o777))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, ``fsync`` and a rename.

    The file gets mode ``0o666 & ~umask``, as ``open(path, "wb")`` would give it (not
    ``tempfile.mkstemp``'s 0600); missing folders above it are made, ``0o777 & ~umask``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fds = []

    def create(tmp: Path) -> None:
        fds.append(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666))

    tmp = _unique(path.parent, f".{path.name}.", ".tmp", create)
    try:
        with os.fdopen(fds[0], "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_gzip(path: str | os.PathLike, data: bytes, level: int = 9) -> Path:
    """Write ``data`` gzip-compressed (at ``level``), atomically, as :func:`atomic_write_bytes` writes.

    The gzip header holds no file name and a modification time of 0, so the same data give the
    same file, byte for byte, whenever and wherever they are written.
    """
    return atomic_write_bytes(path, gzip.compress(data, compresslevel=level, mtime=0))


def atomic_write_json(path: str | os.PathLike, data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2) + "\n")


class _Current:
    """``sys.stdout`` or ``sys.stderr`` as it is when written to, not when a default was bound.

    Progress output defaults to these, so that a caller who swaps the stream after import (a
    notebook, pytest's capture) gets the writes, and never a closed file.
    """

    def __init__(self, name: str):
        self.name = name

    def write(self, text: str) -> int:
        return getattr(sys, self.name).write(text)

    def flush(self) -> None:
        getattr(sys, self.name).flush()

    def isatty(self) -> bool:
        return _isatty(getattr(sys, self.name))


STDOUT, STDERR = _Current("stdout"), _Current("stderr")

#: ``(delay, interval)`` of a progress bar: seconds before it first shows, and least seconds between
#: two redraws; on a terminal, and elsewhere (a log file, a pipe, a captured stream).
TERMINAL_REFRESH, LOG_REFRESH = (1.0, 0.1), (60.0, 60.0)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no such method, or a closed file
        return False


def progress_bar(total: int, desc: str, stream=STDERR, unit: str = "it", **options):
    """A ``tqdm`` bar on ``stream`` (None: no output): count, rate, elapsed time and time left.

    On a terminal it shows after a second and redraws at most ten times a second. On anything
    else (a log file, a pipe, a captured stream) it shows after a minute and redraws at most
    once a minute, and at the end: a log gets a line a minute, not one per update, and work
    shorter than a minute (an error at the start included) writes nothing. The timings are
    :data:`TERMINAL_REFRESH` and :data:`LOG_REFRESH`. Use it as a context manager (it ends its
    line when closed) and move it with ``update(n)``; ``options`` go to ``tqdm`` (e.g.
    ``initial``, ``unit_scale``).
    """
    from tqdm import tqdm

    if stream is None:
        return tqdm(total=total, disable=True, **options)
    delay, interval = TERMINAL_REFRESH if _isatty(stream) else LOG_REFRESH
    return tqdm(total=total, desc=desc, file=stream, unit=unit, delay=delay, mininterval=interval,
                maxinterval=max(interval, 10.0), dynamic_ncols=True, **options)
