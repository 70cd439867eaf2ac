"""CommonRoad files on disk: plain ``.xml`` or gzip-compressed ``.xml.gz``.

A set stores its scenarios as ``NAME.xml.gz``; recordings and exported copies are plain
``NAME.xml``. :func:`commonroad_files` finds both forms in a folder, :func:`read_xml_bytes` gives
a file's XML (decompressed when the file is gzip data) within a byte limit, holding at most the
limit of gzip data and the limit of XML in memory: a small file that inflates to gigabytes stops
at the limit.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path

from sadrl.scenarios.commonroad_types import CommonRoadError

__all__ = ["SUFFIXES", "commonroad_files", "is_commonroad_file", "plain_name", "read_xml_bytes"]

#: Names a CommonRoad file may end with: plain XML, and XML compressed with gzip.
SUFFIXES = (".xml", ".xml.gz")
#: The first two bytes of gzip data (RFC 1952).
GZIP_MAGIC = b"\x1f\x8b"


def is_commonroad_file(path: str | os.PathLike) -> bool:
    """Whether ``path``'s name is that of a CommonRoad file (:data:`SUFFIXES`; hidden names are not)."""
    name = Path(path).name
    return name.lower().endswith(SUFFIXES) and not name.startswith(".")


def commonroad_files(folder: str | os.PathLike, pattern: str = "*") -> list[Path]:
    """The CommonRoad files (``.xml`` and ``.xml.gz``) that ``folder.glob(pattern)`` finds, sorted.

    ``pattern`` picks the depth: ``"*"`` the files of one folder (a set's ``SPLIT/KIND``),
    ``"*/*"`` those of a split, ``"*/*/*"`` those of a whole set.
    """
    return sorted(p for p in Path(folder).glob(pattern) if is_commonroad_file(p) and p.is_file())


def plain_name(path: str | os.PathLike) -> str:
    """The file name of ``path`` as plain XML: ``A_00000.xml.gz`` gives ``A_00000.xml``."""
    name = Path(path).name
    return name[:-3] if name.lower().endswith(".gz") else name


def read_xml_bytes(path: str | os.PathLike, max_bytes: int) -> bytes:
    """The XML bytes of a CommonRoad file: its bytes, or, for gzip data (by the magic bytes), their decompression.

    Args:
        path: a plain or gzip-compressed file.
        max_bytes: at most this many bytes of XML (``ReadLimits.max_bytes``), and of gzip data;
            decompression stops at the limit.

    Raises:
        CommonRoadError: more than ``max_bytes`` bytes of XML, or gzip data that are corrupt or
            cut short; the message names the file.
        OSError: the file cannot be opened.
    """
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(2) != GZIP_MAGIC:
            f.seek(0)
            data = f.read(max_bytes + 1)
            if len(data) > max_bytes:
                raise CommonRoadError(f"{path}: {path.stat().st_size} bytes, above the limit of {max_bytes} bytes "
                                      "(ReadLimits.max_bytes)")
            return data
        f.seek(0)
        data = f.read(max_bytes + 1)  # the gzip of at most max_bytes of XML is smaller than that
        if len(data) > max_bytes:
            raise CommonRoadError(f"{path}: {path.stat().st_size} bytes of gzip data, above the limit of {max_bytes} "
                                  "bytes of XML (ReadLimits.max_bytes)")
    try:
        return _gunzip(data, max_bytes, path)
    except zlib.error as e:
        raise CommonRoadError(f"{path}: corrupt gzip data: {e}") from None


def _gunzip(data: bytes, max_bytes: int, path: Path) -> bytes:
    """The decompression of gzip ``data`` (every member, as ``gzip`` reads them; zero padding
    after one is skipped), at most ``max_bytes`` of it: zlib stops there, so nothing past the
    limit is made. One member gives its bytes as zlib made them, without a copy."""
    parts, size = [], 0
    while True:
        member = zlib.decompressobj(wbits=31)  # one gzip member, its header and CRC checked
        parts.append(member.decompress(data, max_bytes + 1 - size))
        size += len(parts[-1])
        if size > max_bytes:
            raise CommonRoadError(f"{path}: more than {max_bytes} bytes once decompressed, above the "
                                  "limit (ReadLimits.max_bytes)")
        if not member.eof:
            raise CommonRoadError(f"{path}: gzip data cut short (the file ends before its end-of-stream "
                                  "marker)")
        data = member.unused_data.lstrip(b"\x00")
        if not data:
            return parts[0] if len(parts) == 1 else b"".join(parts)
        if not data.startswith(GZIP_MAGIC):
            raise CommonRoadError(f"{path}: corrupt gzip data: not a gzip member after the first")
