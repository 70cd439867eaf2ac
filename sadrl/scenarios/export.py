"""Plain CommonRoad XML copies of a set, for tools that read ``.xml`` only (commonroad-io, the XSD).

A set stores its scenarios gzip-compressed (:mod:`sadrl.scenarios.building`); :func:`export_set`
writes each as ``SPLIT/KIND/NAME.xml``, the set's layout, with its manifest. The bank caches are
left out: :func:`~sadrl.scenarios.cache.load_set` makes them again on first use.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Literal

from sadrl.io import atomic_write_bytes
from sadrl.scenarios.building import SPLITS
from sadrl.scenarios.staging import Staging as _Staging
from sadrl.scenarios.commonroad_files import commonroad_files, plain_name, read_xml_bytes
from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits

__all__ = ["export_set"]


def export_set(folder: str | os.PathLike, out: str | os.PathLike, split: Literal["train", "test", "all"] = "all",
               limits: ReadLimits = DEFAULT_LIMITS) -> list[Path]:
    """Write the scenarios of ``split`` (or both) of the set ``folder`` as plain XML under ``out``.

    Each file's XML is written as it is stored (decompressed, within ``limits.max_bytes``); the
    copies go to a temporary folder beside ``out`` that becomes ``out`` at the end, so an
    interrupted export leaves nothing that looks whole.

    Args:
        folder: a set folder (``SPLIT/KIND/NAME.xml.gz`` or ``.xml``).
        out: a new or empty folder.
        split: ``"train"``, ``"test"`` or ``"all"`` (those of the two the set has).
        limits: the byte limit on one file's XML.

    Returns:
        The files written, under ``out``.

    Raises:
        FileNotFoundError: no such set folder, no such split, or no scenario files in it.
        FileExistsError: ``out`` exists and is not an empty folder.
        CommonRoadError: a file is corrupt gzip data or its XML is above the byte limit.
    """
    folder, out = Path(folder), Path(out)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such scenario set folder")
    splits = [s for s in SPLITS if (folder / s).is_dir()] if split == "all" else [split]
    for name in splits:
        if not (folder / name).is_dir():
            raise FileNotFoundError(f"{folder}: no split {name!r} in the set")
    files = [f for name in splits for f in commonroad_files(folder / name, "*/*")]
    if not files:
        where = " or ".join(splits) or "it"
        raise FileNotFoundError(f"{folder}: no scenario files (SPLIT/KIND/NAME.xml.gz) in {where}")
    if out.exists() and not (out.is_dir() and next(out.iterdir(), None) is None):
        raise FileExistsError(f"{out}: exists and is not an empty folder (export writes into a new or empty one)")
    written = []
    with _Staging(out, overwrite=False) as stage:
        for f in files:
            rel = f.parent.relative_to(folder) / plain_name(f)
            atomic_write_bytes(stage / rel, read_xml_bytes(f, limits.max_bytes))
            written.append(out / rel)
        if (folder / "manifest.json").is_file():
            shutil.copyfile(folder / "manifest.json", stage / "manifest.json")
    return written
