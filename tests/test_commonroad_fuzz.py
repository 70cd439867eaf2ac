"""Fuzzing the CommonRoad reader: every mutated file is refused with a CommonRoadError or becomes a valid bank."""

import re
from collections import Counter

from sadrl.scenarios.commonroad_fuzz import KINDS, MARKER, check, fuzz, hostile_doctypes, xinclude
from sadrl.scenarios.commonroad_limits import DEFAULT_LIMITS

from .test_commonroad_read import MINIMAL, SHARED, needs_shared

#: Small shared recordings with a goal (both formats; a real highD one and a real US101 one).
BASES = ["commonroad-synthetic/ZAM_Tutorial-1_2_T-1.xml", "commonroad-synthetic/ZAM_Zip-1_56_T-1.xml",
         "commonroad/USA_US101-12_2_T-1.xml", "commonroad/DEU_AachenBrand-1_43225_T-300.cr.xml"]


def _fuzz(bases: dict[str, bytes], count: int, seed: int, tmp_path) -> Counter:
    outcomes = Counter()
    for i, f, name, kind, out in fuzz(bases, count, seed, tmp_path):
        where = f"input {i} ({kind} of {name}): {out.outcome}: {out.detail}"
        assert out.outcome in ("CommonRoadError", "loaded"), where
        assert out.seconds < 5.0, where
        assert out.bank_bytes <= DEFAULT_LIMITS.max_bank_bytes, where
        if out.outcome == "CommonRoadError":
            assert str(f) in out.detail, where
        outcomes[kind, out.outcome] += 1
    return outcomes


def test_fuzzed_minimal_files(tmp_path):
    outcomes = _fuzz({"minimal.xml": MINIMAL.encode()}, 110, seed=1, tmp_path=tmp_path)
    assert {k for k, _ in outcomes} == set(KINDS)  # every kind of mutation was tried
    assert sum(n for (_, o), n in outcomes.items() if o == "loaded") > 10  # and some still load


@needs_shared
def test_fuzzed_shared_recordings(tmp_path):
    bases = {p.split("/")[1]: (SHARED / p).read_bytes() for p in BASES}
    outcomes = _fuzz(bases, 300, seed=0, tmp_path=tmp_path)
    assert {k for k, _ in outcomes} == set(KINDS)
    assert sum(n for (_, o), n in outcomes.items() if o == "loaded") > 30


def test_hostile_declarations_are_refused_and_includes_read_nothing(tmp_path):
    marker, f = tmp_path / "marker.txt", tmp_path / "h.xml"
    marker.write_text(MARKER)
    for dtd, ref in hostile_doctypes(marker):
        f.write_bytes(dtd + b"\n" + MINIMAL.encode().replace(b"<type>", b"<type>" + ref))
        out = check(f)
        assert out.outcome == "CommonRoadError" and str(f) in out.detail, out
        assert re.search("document type declaration is not allowed|entity amplification", out.detail), out
    f.write_bytes(MINIMAL.encode().replace(b"<type>", b"<type>" + xinclude(marker)))
    assert check(f).outcome == "loaded"  # the include is left as an unknown element; nothing is read from it
