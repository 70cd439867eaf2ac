"""Mutated CommonRoad files, and what reading and converting each one ends in (for the fuzz test and script).

:func:`mutate` makes one hostile copy of a file: flipped bytes, a truncation, a deleted or
duplicated (or many times repeated) element, a non-finite, huge or malformed number in a text
or an attribute, invalid UTF-8, deep nesting, or a hostile document type declaration (entity
expansion, external entities, an external DTD, XInclude). :func:`check` reads a file, converts
it into a bank as the set builds do and validates it, and says how that ended: ``CommonRoadError``,
``loaded``, ``nothing to convert`` (read, but no goal and no vehicle long enough to be an ego),
or ``other`` (any other exception, a numpy warning, a bank above the stated bound, or the
content of a file that an entity or XInclude pointed at showing up in what was read).
:func:`fuzz` runs many: input ``i`` is a mutation of base file ``i mod B`` with its own seeded
generator, so that any one of them can be made again from the seed and its index.
"""

from __future__ import annotations

import copy
import random
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS, ReadLimits
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError

__all__ = ["HOSTILE_NUMBERS", "KINDS", "MARKER", "Outcome", "hostile_doctypes", "xinclude", "mutate", "check", "fuzz"]

HOSTILE_NUMBERS = [
    "inf", "-inf", "nan", "-NaN", "1e309", "-1e309", "1e308", "-1e308", "1e30", "3.5e38", "1e18", "-1e18", "1e9",
    "9" * 400, "-" + "9" * 400, "1" * 100_000, "1e-320", "5e-324", "0", "-0", "-1", "0.5", "", " ", "abc", "0x10",
    "1_0", "1e", "--1", "\u0661\u0662", "1,5",
]
#: What an external entity or XInclude points at; it must never show up in what is read.
MARKER = "FUZZ-MARKER-7f3a"
_BAD_UTF8 = [b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xf0\x28\x8c\x28", b"\x80", b"\xc0\xaf", b"\x00"]
_NUMERIC = etree.XPath("//*[not(*) and string(number(normalize-space(text()))) != 'NaN']")
_ATTRS = ("timeStepSize", "id", "ref", "commonRoadVersion", "drivingDir", "benchmarkID")


def hostile_doctypes(marker: Path) -> list[tuple[bytes, bytes]]:
    """Hostile document type declarations, each with what a ``<type>`` then holds."""
    uri = marker.resolve().as_uri()
    laughs = "".join(f'<!ENTITY l{i} "{f"&l{i - 1};" * 10}">' for i in range(1, 10))
    return [
        (f'<!DOCTYPE commonRoad [<!ENTITY l0 "lol">{laughs}]>'.encode(), b"&l9;"),  # a billion laughs
        (f'<!DOCTYPE commonRoad [<!ENTITY x SYSTEM "{uri}">]>'.encode(), b"&x;"),  # an external entity
        (f'<!DOCTYPE commonRoad [<!ENTITY % p SYSTEM "{uri}"> %p;]>'.encode(), b""),  # an external parameter entity
        (b'<!DOCTYPE commonRoad SYSTEM "http://127.0.0.1:9/commonroad.dtd">', b""),  # an external DTD, network
        (f'<!DOCTYPE commonRoad SYSTEM "{uri}">'.encode(), b""),  # an external DTD, a local file
    ]


def xinclude(marker: Path) -> bytes:
    """An XInclude of the marker file as text."""
    return (f'<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="{marker.resolve().as_uri()}" '
            'parse="text"/>').encode()


def _root_start(data: bytes) -> int:
    at = data.find(b"<commonRoad")
    return max(at, 0)


def _tree_mutation(data: bytes, rng: random.Random, kind: str) -> bytes:
    root = etree.fromstring(data, etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False))
    elements = [el for el in root.iter() if isinstance(el.tag, str) and el is not root]
    if kind == "number":
        numeric = _NUMERIC(root)
        el = rng.choice(numeric or elements)
        el.text = rng.choice(HOSTILE_NUMBERS)
    elif kind == "attribute":
        holders = [el for el in [root] + elements if any(a in el.attrib for a in _ATTRS)]
        el = rng.choice(holders)
        name = rng.choice([a for a in _ATTRS if a in el.attrib])
        el.set(name, rng.choice(HOSTILE_NUMBERS[:-1]) if rng.random() < 0.9 else rng.choice(["", "x" * 1000]))
    else:
        el = rng.choice(elements)
        parent = el.getparent()
        if kind == "delete":
            parent.remove(el)
        else:  # duplicate once, or repeat many times
            times = 1 if kind == "duplicate" else rng.choice([10, 100, 1000])
            for _ in range(times):
                el.addnext(copy.deepcopy(el))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def _deep(data: bytes, rng: random.Random) -> bytes:
    depth = rng.choice([5, 20, 40, 300, 10_000])
    at = data.find(b"<", _root_start(data) + 1)
    at = data.find(b"<", rng.randrange(at, len(data)))  # a tag at random, after the root's
    at = at if at > 0 else len(data) // 2
    end = data.find(b">", at) + 1
    return data[:end] + b"<n>" * depth + b"1" + b"</n>" * depth + data[end:]


def mutate(data: bytes, rng: random.Random, marker: Path) -> tuple[str, bytes]:
    """One mutated copy of ``data``, and the kind of mutation (one of :data:`KINDS`)."""
    kind = rng.choice(KINDS)
    if kind == "flip":
        out = bytearray(data)
        for _ in range(rng.choice([1, 2, 4, 16])):
            out[rng.randrange(len(out))] = rng.randrange(256)
        return kind, bytes(out)
    if kind == "truncate":
        return kind, data[:rng.randrange(len(data))]
    if kind == "utf8":
        at = rng.randrange(len(data))
        return kind, data[:at] + rng.choice(_BAD_UTF8) + data[at:]
    if kind == "deep":
        return kind, _deep(data, rng)
    if kind == "dtd":
        start = _root_start(data)
        dtd, ref = rng.choice(hostile_doctypes(marker))
        return kind, (data[:start] + dtd + b"\n" + data[start:]).replace(b"<type>", b"<type>" + ref, 1)
    if kind == "xinclude":
        return kind, data.replace(b"<type>", b"<type>" + xinclude(marker), 1)
    return kind, _tree_mutation(data, rng, kind)


KINDS = ("flip", "truncate", "delete", "duplicate", "repeat", "number", "attribute", "utf8", "deep", "dtd", "xinclude")


@dataclass
class Outcome:
    """How reading and converting one file ended."""

    outcome: str  # CommonRoadError, loaded, nothing to convert, other
    detail: str  # the error message, or what was loaded
    seconds: float
    bank_bytes: int = 0


def check(path: Path, limits: ReadLimits = DEFAULT_LIMITS) -> Outcome:
    """Read ``path``, convert it into a bank as the set builds do, validate it; say how that ended."""
    from sadrl.scenarios.builders import make_bank
    from sadrl.scenarios.from_commonroad import extract_ego_scenarios, scenario_from_commonroad

    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sc = read_commonroad(path, limits=limits)
            if any(p.goals for p in sc.planning_problems):
                scenarios = [scenario_from_commonroad(sc)]
            else:
                scenarios = extract_ego_scenarios(sc)
            bank = make_bank(scenarios).validate() if scenarios else None
        seconds = time.perf_counter() - t0
        odd = [w for w in caught if issubclass(w.category, RuntimeWarning)]  # numpy overflow, invalid values
        if odd:
            return Outcome("other", f"{odd[0].category.__name__}: {odd[0].message}", seconds)
        texts = [sc.benchmark_id] + [o.type for o in sc.obstacles]
        if any(MARKER in t for t in texts):
            return Outcome("other", "the content of a file an entity or XInclude points at was read", seconds)
        if bank is None:
            return Outcome("nothing to convert", "no goal and no vehicle long enough to be an ego", seconds)
        nbytes = sum(v.numel() * v.element_size() for v in bank.values())
        if nbytes > limits.max_bank_bytes:
            return Outcome("other", f"bank of {nbytes} bytes, above ReadLimits.max_bank_bytes", seconds, nbytes)
        return Outcome("loaded", f"{len(scenarios)} scenario(s), {nbytes} bytes", seconds, nbytes)
    except CommonRoadError as e:
        return Outcome("CommonRoadError", str(e), time.perf_counter() - t0)
    except Exception as e:  # noqa: BLE001 - what the fuzzing looks for
        where = traceback.extract_tb(e.__traceback__)[-1]
        return Outcome("other", f"{type(e).__name__}: {str(e)[:300]} (at {Path(where.filename).name}:{where.lineno})",
                       time.perf_counter() - t0)


def fuzz(bases: dict[str, bytes], count: int, seed: int, workdir: Path, limits: ReadLimits = DEFAULT_LIMITS):
    """Yield ``(i, file, base name, kind, Outcome)`` for ``count`` mutated inputs, written under ``workdir``.

    Each input is removed once checked; ``workdir`` also holds the marker file that external
    entities and XIncludes point at.
    """
    workdir = Path(workdir)
    marker = workdir / "marker.txt"
    marker.write_text(MARKER)
    names = sorted(bases)
    for i in range(count):
        name = names[i % len(names)]
        kind, data = mutate(bases[name], random.Random(f"{seed}-{i}"), marker)
        f = workdir / f"{i}-{name}"
        f.write_bytes(data)
        yield i, f, name, kind, check(f, limits)
        f.unlink()
