"""Sets stored as gzip-compressed CommonRoad XML: small files that read as the plain ones, bounded
decompression, clear errors for corrupt data, and plain XML exports that the schema accepts."""

import dataclasses
import gzip
import json
import tracemalloc
import zlib

import pytest
import torch

from sadrl.cli import main
from sadrl.envs.bank import ScenarioBank
from sadrl.scenarios.cache import load_set
from sadrl.scenarios.commonroad_files import commonroad_files, read_xml_bytes
from sadrl.scenarios.commonroad_limits import ReadLimits
from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_types import CommonRoadError
from sadrl.scenarios.commonroad_write import commonroad_xml, validate_commonroad_xml, write_commonroad
from sadrl.scenarios.export import export_set
from sadrl.scenarios.naturalistic import generate_naturalistic
from sadrl.scenarios.parts import write_scenarios
from sadrl.scenarios.synthetic import generate
from sadrl.scenarios.to_commonroad import commonroad_from_scenario

from .test_commonroad_read import MINIMAL, SHARED
from .test_io import mode, umask

XSD = SHARED / "schema" / "2020a" / "XML_commonRoad_XSD.xsd"
#: ``{split: {kind: count}}`` of the small set the tests write.
LAYOUT = {"train": {"A": 2, "naturalistic": 1}, "test": {"B": 1, "cutout": 1}}


def _scenarios(kind, n, seed):
    gen = torch.Generator().manual_seed(seed)
    return [generate_naturalistic(gen) if kind == "naturalistic" else generate(kind, gen) for _ in range(n)]


@pytest.fixture(scope="module")
def drawn():
    """``{split: {kind: scenarios}}`` after :data:`LAYOUT` (drawn, not selected: quick)."""
    return {split: {kind: _scenarios(kind, n, 7 + i) for i, (kind, n) in enumerate(kinds.items())}
            for split, kinds in LAYOUT.items()}


def _write_set(folder, drawn):
    """A set folder as a build writes its files (the build's own writer), and a manifest."""
    for split, kinds in drawn.items():
        for kind, scenarios in kinds.items():
            write_scenarios(folder / split / kind, kind, scenarios)
    (folder / "manifest.json").write_text(json.dumps({"kind": "synthetic", "splits": LAYOUT}))
    return folder


@pytest.fixture(scope="module")
def stored(drawn, tmp_path_factory):
    with umask(0o022):
        return _write_set(tmp_path_factory.mktemp("sets") / "small", drawn)


def _fields(bank: ScenarioBank) -> dict:
    return {f.name: getattr(bank, f.name) for f in dataclasses.fields(ScenarioBank)}


def _same_banks(a: ScenarioBank, b: ScenarioBank) -> bool:
    fa, fb = _fields(a), _fields(b)
    return a.batch_size == b.batch_size and fa.keys() == fb.keys() and all(
        torch.equal(fa[k], fb[k]) if isinstance(fa[k], torch.Tensor) else fa[k] == fb[k] for k in fa)


def test_set_files_are_gzip_xml_under_200_kb(stored):
    files = commonroad_files(stored, "*/*/*")
    assert [f.relative_to(stored).as_posix() for f in files] == sorted(
        f"{split}/{kind}/{kind}_{i:05d}.xml.gz" for split, kinds in LAYOUT.items() for kind, n in kinds.items()
        for i in range(n))
    for f in files:
        data = f.read_bytes()
        assert data[:2] == b"\x1f\x8b" and len(data) < 200_000 and mode(f) == 0o644
        assert len(gzip.decompress(data)) > 5 * len(data)  # the XML, compressed
        assert gzip.decompress(data).startswith(b"<?xml")


def test_the_same_scenario_gives_the_same_bytes(drawn, tmp_path):
    """No time stamp or name in the gzip header: a set rebuilt is the same, byte for byte."""
    sc = commonroad_from_scenario(drawn["train"]["A"][0], benchmark_id="A_00000")
    a, b = write_commonroad(sc, tmp_path / "a" / "A_00000.xml.gz"), write_commonroad(sc, tmp_path / "A_00000.xml.gz")
    assert a.read_bytes() == b.read_bytes() and a.read_bytes()[4:8] == b"\0\0\0\0"  # MTIME
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A_00000.xml.gz", "a"]  # no temporary left


def test_a_gz_file_reads_as_the_plain_one(stored, tmp_path):
    for f in commonroad_files(stored, "*/*/*"):
        plain = tmp_path / f.name.removesuffix(".gz")
        plain.write_bytes(gzip.decompress(f.read_bytes()))
        a, b = read_commonroad(f), read_commonroad(plain)
        assert commonroad_xml(a) == commonroad_xml(b)  # everything the reader keeps
        assert a.benchmark_id == b.benchmark_id == plain.stem and len(a.obstacles) > 1


def test_gzip_is_told_by_its_bytes_and_the_name_gives_the_benchmark_id(tmp_path):
    nameless = MINIMAL.replace(' benchmarkID="T"', "")
    (tmp_path / "zipped.xml").write_bytes(gzip.compress(nameless.encode()))
    (tmp_path / "plain.xml.gz").write_text(nameless)
    assert read_commonroad(tmp_path / "zipped.xml").obstacles[0].x.tolist() == [10.0, 12.0]
    assert read_commonroad(tmp_path / "plain.xml.gz").benchmark_id == "plain"
    (tmp_path / "S.cr.xml.gz").write_bytes(gzip.compress(nameless.encode()))
    assert read_commonroad(tmp_path / "S.cr.xml.gz").benchmark_id == "S.cr"  # as S.cr.xml gives


def test_the_byte_limit_holds_for_the_decompressed_xml(tmp_path):
    data = MINIMAL.encode()
    plain, packed = tmp_path / "m.xml", tmp_path / "m.xml.gz"
    plain.write_bytes(data)
    packed.write_bytes(gzip.compress(data))
    for f in (plain, packed):
        assert read_commonroad(f, limits=ReadLimits(max_bytes=len(data))).benchmark_id == "T"
        with pytest.raises(CommonRoadError, match=rf"^{f}: .*above the limit.*\(ReadLimits.max_bytes\)$"):
            read_commonroad(f, limits=ReadLimits(max_bytes=len(data) - 1))


def test_a_gzip_bomb_is_not_inflated(tmp_path):
    """64 MB of XML in 64 KB of gzip, read under a 1 MB limit: stopped with at most a few MB in memory."""
    packer = zlib.compressobj(9, zlib.DEFLATED, 31)
    chunks = [packer.compress(b"<commonRoad>")] + [packer.compress(b" " * 2**20) for _ in range(64)]
    bomb = tmp_path / "bomb.xml.gz"
    bomb.write_bytes(b"".join(chunks) + packer.compress(b"</commonRoad>") + packer.flush())
    assert bomb.stat().st_size < 2**17
    tracemalloc.start()
    try:
        with pytest.raises(CommonRoadError, match=rf"^{bomb}: more than {2**20} bytes once decompressed"):
            read_commonroad(bomb, limits=ReadLimits(max_bytes=2**20))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2**20
    assert len(read_xml_bytes(bomb, 2**27)) == 64 * 2**20 + 25  # within a limit it does read


def test_gzip_members_one_after_another_read_as_their_concatenation(tmp_path):
    """As ``gzip`` reads them: every member in turn, zero padding after one skipped; what follows
    a member and is no gzip member is corrupt data; gzip data larger than the limit are refused."""
    data = MINIMAL.encode()
    half = len(data) // 2
    members = gzip.compress(data[:half]) + gzip.compress(data[half:])
    f = tmp_path / "m.xml.gz"
    f.write_bytes(members + b"\x00" * 7)
    assert read_xml_bytes(f, len(data)) == data == gzip.decompress(members)
    assert read_commonroad(f).benchmark_id == "T"
    with pytest.raises(CommonRoadError, match=rf"^{f}: more than {len(data) - 1} bytes once decompressed"):
        read_xml_bytes(f, len(data) - 1)  # the limit counts both members
    f.write_bytes(members + b"trailing")
    with pytest.raises(CommonRoadError, match=rf"^{f}: corrupt gzip data: not a gzip member after the first$"):
        read_xml_bytes(f, len(data))
    f.write_bytes(gzip.compress(data, compresslevel=0))  # stored: larger than the XML it holds
    with pytest.raises(CommonRoadError, match=rf"^{f}: {f.stat().st_size} bytes of gzip data, above the limit"):
        read_xml_bytes(f, len(data))


def test_corrupt_or_cut_gzip_data_give_one_error_naming_the_file(stored, tmp_path, capsys):
    data = commonroad_files(stored / "train" / "A")[0].read_bytes()
    cut, crc, flipped = tmp_path / "cut.xml.gz", tmp_path / "crc.xml.gz", tmp_path / "flipped.xml.gz"
    cut.write_bytes(data[: len(data) // 2])
    crc.write_bytes(data[:-8] + bytes(b ^ 0xFF for b in data[-8:-4]) + data[-4:])
    flipped.write_bytes(data[:100] + bytes(b ^ 0xFF for b in data[100:140]) + data[140:])
    with pytest.raises(CommonRoadError, match=rf"^{cut}: gzip data cut short"):
        read_commonroad(cut)
    for f in (crc, flipped):
        with pytest.raises(CommonRoadError, match=rf"^{f}: corrupt gzip data: "):
            read_commonroad(f)
    assert main(["scenarios", "inspect", str(cut), str(crc)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[0].startswith(f"sadrl: {cut}: gzip data cut short") and str(crc) in err[1]


def test_inspect_and_render_take_gz_files(stored, tmp_path, capsys):
    f = commonroad_files(stored / "test" / "B")[0]
    assert main(["scenarios", "inspect", str(f)]) == 0
    assert capsys.readouterr().out.startswith(f"{f}: 2020a, ")
    out = tmp_path / "b.png"
    assert main(["scenarios", "render", str(f), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_set_pattern_finds_both_forms_and_nothing_else(tmp_path):
    for name in ("A_00001.xml", "A_00000.xml.gz", "B.XML", ".A_00002.xml.gz.1f2e.tmp", "notes.txt", "x.xml.gz.bak"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "folder.xml").mkdir()
    assert [p.name for p in commonroad_files(tmp_path)] == ["A_00000.xml.gz", "A_00001.xml", "B.XML"]


def test_a_set_of_plain_xml_loads_as_the_compressed_one(stored, drawn, tmp_path):
    """A set written before compression (an old cache) reads the same, as mixing both forms does."""
    for split, kinds in drawn.items():
        for kind, scenarios in kinds.items():
            for i, sc in enumerate(scenarios):
                name = f"{kind}_{i:05d}"
                write_commonroad(commonroad_from_scenario(sc, benchmark_id=name),
                                 tmp_path / split / kind / f"{name}.xml", source="sadrl synthetic scenarios")
    assert [f.read_bytes()[:5] for f in commonroad_files(tmp_path, "*/*/*")] == [b"<?xml"] * 5
    for split in LAYOUT:
        assert _same_banks(load_set(tmp_path, split), load_set(stored, split))


def test_export_writes_plain_xml_that_loads_as_the_set_and_validates(stored, tmp_path, capsys):
    out = tmp_path / "plain"
    assert main(["scenarios", "export", str(stored), "--out", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote 5 CommonRoad XML files to {out}\n"
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == sorted(["manifest.json"] + [f.relative_to(stored).as_posix().removesuffix(".gz")
                                                for f in commonroad_files(stored, "*/*/*")])
    assert (out / "manifest.json").read_text() == (stored / "manifest.json").read_text()
    for split in LAYOUT:
        assert _same_banks(load_set(out, split), load_set(stored, split))
    if not XSD.is_file():
        pytest.skip(f"no schema at {XSD}")
    for f in commonroad_files(out, "*/*/*"):
        assert validate_commonroad_xml(f.read_bytes(), XSD) == [], f


def test_export_of_one_split_into_an_empty_folder(stored, tmp_path):
    (tmp_path / "out").mkdir()
    written = export_set(stored, tmp_path / "out", split="test")
    assert [p.relative_to(tmp_path / "out").as_posix() for p in written] == ["test/B/B_00000.xml",
                                                                            "test/cutout/cutout_00000.xml"]
    assert not (tmp_path / "out" / "train").exists() and not [p for p in tmp_path.iterdir() if p.name != "out"]


def test_export_errors_are_one_line(stored, tmp_path, capsys):
    missing, full = tmp_path / "missing", tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    cases = [([str(missing), "--out", str(tmp_path / "a")], f"sadrl: {missing}: no such scenario set folder"),
             ([str(stored), "--out", str(full)], f"sadrl: {full}: exists and is not an empty folder"),
             ([str(full), "--out", str(tmp_path / "b")], f"sadrl: {full}: no split 'train'")]
    for args, start in cases:
        assert main(["scenarios", "export", *args, "--split", "train"]) == 1
        (line,) = capsys.readouterr().err.splitlines()
        assert line.startswith(start)
    assert (full / "keep.txt").read_text() == "mine" and not (tmp_path / "a").exists()
    assert main(["scenarios", "export", str(stored), "--out", str(tmp_path / "c"), "--split", "val"]) == 2


def test_a_real_road_build_reads_gz_recordings_and_writes_gz(tmp_path, capsys):
    if not SHARED.is_dir():
        pytest.skip(f"no shared scenarios at {SHARED}")
    source = SHARED / "commonroad" / "DEU_AachenBrand-1_43225_T-300.cr.xml"
    (tmp_path / "recordings").mkdir()
    (tmp_path / "recordings" / f"{source.name}.gz").write_bytes(gzip.compress(source.read_bytes()))
    assert main(["scenarios", "build", "real", "--from", str(tmp_path / "recordings"), "--out", str(tmp_path / "real"),
                 "--test-share", "0"]) == 0
    assert "real/train/real:" in capsys.readouterr().out
    manifest = json.loads((tmp_path / "real" / "manifest.json").read_text())
    files = commonroad_files(tmp_path / "real" / "train" / "real")
    assert manifest["skipped"] == [] and manifest["splits"]["train"]["real"]["recordings"] == [f"{source.name}.gz"]
    assert len(files) == manifest["splits"]["train"]["real"]["count"] > 0
    assert {f.name[-7:] for f in files} == {".xml.gz"} and load_set(tmp_path / "real").batch_size[0] == len(files)
