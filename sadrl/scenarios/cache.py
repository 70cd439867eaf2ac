"""A split of a set as one bank, through a cache of the padded tensors beside the files.

``SPLIT/.bank-<kinds>.pt.gz`` holds the bank of the split's files of those kinds, keyed by the
files' names, sizes and modification times and by the time step; :func:`load_set` reads it
(``torch.load(weights_only=True)``) when it matches the files and rebuilds it otherwise. The
cache also keeps the other vehicles' lane coordinates, which every env on the bank needs
(:func:`~sadrl.envs.road.bank_lane_coordinates`), so that building an env skips tracking them.
It is gzip-compressed (level 1: a ninth of the tensors' size, a tenth of a second for the
default set's training split) and decompressed up to ``MAX_INFLATION`` times its size; a cache
that inflates further, is corrupt or is foreign is never trusted, but rebuilt from the files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
from pathlib import Path

import torch

from sadrl.envs.bank import ScenarioBank
from sadrl.envs.road import bank_lane_coordinates, remember_lane_coordinates
from sadrl.io import atomic_write_gzip
from sadrl.scenarios.builders import make_bank
from sadrl.scenarios.commonroad_files import commonroad_files, read_xml_bytes
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.from_commonroad import scenario_from_commonroad

__all__ = ["load_set", "split_kinds", "write_cache"]

MAX_INFLATION = 256  # decompressed / compressed bytes of a cache that is still read


def _fingerprint(files: list[Path]) -> str:
    h = hashlib.sha256()
    for f in files:
        st = f.stat()
        h.update(f"{f.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def load_set(folder: str | os.PathLike, split: str = "train", kinds: list[str] | None = None,
             dt: float = 0.1) -> ScenarioBank:
    """The scenarios of one split (all types, or ``kinds``) as one validated bank, via the cache."""
    folder = Path(folder)
    root = folder / split
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such split in the set {folder}")
    kinds = sorted(kinds or [p.name for p in root.iterdir() if p.is_dir()])
    files = _split_files(root, kinds)
    if not files:
        raise FileNotFoundError(f"{root}: no scenario files for {kinds}")
    cache = _cache_path(root, kinds)
    if cache.exists():
        bank = None
        try:
            raw = read_xml_bytes(cache, max_bytes=MAX_INFLATION * cache.stat().st_size)
            data = torch.load(io.BytesIO(raw), weights_only=True)
            if data.get("fingerprint") == _fingerprint(files) and data.get("dt") == dt:
                bank = ScenarioBank(**data["fields"], batch_size=[len(files)]).validate()
                coords = data.get("lane_coordinates")
                known = coords is not None and remember_lane_coordinates(
                    bank, int(coords["window"]), (coords["s"], coords["d"], coords["lane"]))
        except Exception:  # a corrupt or foreign cache is rebuilt, never trusted
            bank = None
        if bank is not None:
            if not known:  # a cache from before it kept the lane coordinates: add them
                try:
                    write_cache(root, kinds, bank, dt)
                except OSError:
                    pass
            return bank
    bank = make_bank([scenario_from_commonroad(read_commonroad(f), dt=dt) for f in files]).validate()
    write_cache(root, kinds, bank, dt)
    return bank


def split_kinds(folder: str | os.PathLike, split: str = "train", kinds: list[str] | None = None) -> list[str]:
    """The scenario type of each scenario of the bank :func:`load_set` reads (same arguments), in its order."""
    root = Path(folder) / split
    kinds = sorted(kinds or [p.name for p in root.iterdir() if p.is_dir()])
    return [f.parent.name for f in _split_files(root, kinds)]


def _split_files(root: Path, kinds: list[str]) -> list[Path]:
    return [f for kind in kinds for f in commonroad_files(root / kind)]


def _cache_path(root: Path, kinds: list[str]) -> Path:
    return root / f".bank-{'-'.join(kinds)}.pt.gz"


def write_cache(root: Path, kinds: list[str], bank: ScenarioBank, dt: float) -> None:
    """Save ``bank`` (read from the files of ``kinds`` under ``root``) as their cache, atomically, with
    the other vehicles' lane coordinates (:func:`~sadrl.envs.road.bank_lane_coordinates`)."""
    fields = {f.name: getattr(bank, f.name) for f in dataclasses.fields(ScenarioBank)}
    window, (s, d, lane) = bank_lane_coordinates(bank)
    coords = {"window": window, "s": s.cpu(), "d": d.cpu(), "lane": lane.to("cpu", torch.int16)}
    buf = io.BytesIO()
    torch.save({"fingerprint": _fingerprint(_split_files(root, kinds)), "dt": dt, "fields": fields,
                "lane_coordinates": coords}, buf)
    path = _cache_path(root, kinds)
    atomic_write_gzip(path, buf.getvalue(), level=1)
    path.with_suffix("").unlink(missing_ok=True)  # an uncompressed cache of earlier versions
