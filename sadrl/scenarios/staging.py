"""Where a set is written before it is whole: a folder beside its target, renamed into place at the end.

A plain staging folder has a random name and goes away when the build fails. A resumable one
(``resume_key``: what the build is, as JSON) is ``.NAME.partial`` beside the target; it stays when
the build is interrupted, and the next build with the same key continues in it: the parts it
finished (:meth:`Staging.mark_done`) are kept, the rest are built again. A build with another key
starts afresh. While a resumable build runs, it holds an exclusive lock on ``.NAME.partial.lock``
(``flock``; where there is none, no lock), so that a second build of the same target stops at
once instead of writing into the same folder.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from sadrl.io import atomic_write_json, make_temp_dir

try:
    import fcntl
except ImportError:  # no flock on this platform: no lock
    fcntl = None

__all__ = ["Staging"]

_KEY, _PARTS = "build.json", ".parts"


def _empty_folder(path: Path) -> bool:
    return path.is_dir() and next(path.iterdir(), None) is None


class Staging:
    """A temporary folder beside ``target`` that becomes ``target`` on success (``target`` may be an empty folder).

    Args:
        target: the set's folder.
        overwrite: replace ``target`` where it exists (else it must not, or be an empty folder).
        resume_key: None: a fresh folder, removed when the build fails. A JSON-able description of
            the build: the resumable folder ``.NAME.partial``, continued if an interrupted build
            with an equal key left it (:attr:`resumed`), else started afresh; kept when the build fails.
    """

    def __init__(self, target: Path, overwrite: bool, resume_key: dict | None = None):
        self.target = Path(target)
        if self.target.exists() and not overwrite and not _empty_folder(self.target):
            raise FileExistsError(f"{self.target}: exists (pass overwrite=True, or --overwrite, to replace it)")
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.resumable, self.resumed, self._lock = resume_key is not None, False, None
        if not self.resumable:
            self.path = make_temp_dir(self.target.parent, f".{self.target.name}.partial-")  # umask's mode, not 0700
            return
        self.path = self.target.with_name(f".{self.target.name}.partial")
        self._take_lock()
        key = json.loads(json.dumps(resume_key))  # tuples as lists, as the file holds them
        try:
            self.resumed = json.loads((self.path / _KEY).read_text()) == key
        except (OSError, ValueError):
            self.resumed = False
        if not self.resumed:
            shutil.rmtree(self.path, ignore_errors=True)
            os.mkdir(self.path, 0o777)  # the umask's mode
            atomic_write_json(self.path / _KEY, key)

    def _take_lock(self) -> None:
        if fcntl is None:
            return
        lock_path = self.target.with_name(f".{self.target.name}.partial.lock")
        self._lock = open(lock_path, "a")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            self._lock = None
            raise FileExistsError(f"{self.target}: another build of it is running (it holds {lock_path})") from None

    def _release(self) -> None:
        if self._lock is not None:
            Path(self._lock.name).unlink(missing_ok=True)
            self._lock.close()
            self._lock = None

    def done_parts(self) -> dict[str, dict]:
        """``{name: entry}`` of the parts an interrupted build finished (empty for a fresh folder)."""
        folder = self.path / _PARTS
        return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))} if folder.is_dir() else {}

    def mark_done(self, name: str, entry: dict) -> None:
        """Record that the part ``name`` is written whole, with its manifest ``entry``."""
        if self.resumable:
            atomic_write_json(self.path / _PARTS / f"{name}.json", entry)

    def commit(self) -> Path:
        if self.resumable:
            shutil.rmtree(self.path / _PARTS, ignore_errors=True)
            (self.path / _KEY).unlink(missing_ok=True)
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
            os.replace(self.target, old)
        os.replace(self.path, self.target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self._release()
        return self.target

    def abort(self) -> None:
        if not self.resumable:
            shutil.rmtree(self.path, ignore_errors=True)
        self._release()

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
