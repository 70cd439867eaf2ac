"""What we write is what commonroad-io's CommonRoadFileReader reads.

commonroad-io pins protobuf 3.20, wandb needs protobuf >= 5: it lives in a second virtual
environment, named by SADRL_COMMONROAD_IO_PYTHON (``bash .ci/run`` makes one).
"""

import json
import os
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from sadrl.scenarios.commonroad_read import read_commonroad
from sadrl.scenarios.commonroad_write import write_commonroad
from sadrl.scenarios.export import export_set
from sadrl.scenarios.parts import write_scenarios
from sadrl.scenarios.synthetic import generate
from sadrl.scenarios.to_commonroad import commonroad_from_scenario

from .test_commonroad_read import SHARED, _files

PYTHON = os.environ.get("SADRL_COMMONROAD_IO_PYTHON")
READER = Path(__file__).parent / "interop" / "read_with_commonroad_io.py"
pytestmark = pytest.mark.skipif(
    not PYTHON, reason="SADRL_COMMONROAD_IO_PYTHON is not set: no interpreter with commonroad-io "
                       "(bash .ci/run makes one; its protobuf pin conflicts with wandb's)")


def read_with_commonroad_io(paths):
    out = subprocess.run([PYTHON, str(READER), *map(str, paths)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def check_same(ours, theirs, where):
    assert theirs["dt"] == pytest.approx(ours.dt)
    assert set(theirs["lanelets"]) == {str(i) for i in ours.lanelets}, where
    for lid, ll in ours.lanelets.items():
        t = theirs["lanelets"][str(lid)]
        assert np.allclose(t["left"], ll.left) and np.allclose(t["right"], ll.right), f"{where}: lanelet {lid}"
        assert t["successors"] == sorted(ll.successors) and t["predecessors"] == sorted(ll.predecessors)
        assert t["adjacent_left"] == (ll.adjacent_left[0] if ll.adjacent_left else None)
        assert t["adjacent_right"] == (ll.adjacent_right[0] if ll.adjacent_right else None)
    dynamic = [o for o in ours.obstacles if o.role == "dynamic"]
    assert set(theirs["obstacles"]) == {str(o.id) for o in dynamic}, where
    for o in dynamic:
        t = theirs["obstacles"][str(o.id)]
        assert t["length"] == pytest.approx(o.length) and t["width"] == pytest.approx(o.width)
        assert t["time"] == o.time.tolist(), f"{where}: obstacle {o.id}"
        assert np.allclose(t["x"], o.x) and np.allclose(t["y"], o.y) and np.allclose(t["yaw"], o.yaw)
    assert set(theirs["planning_problems"]) == {str(p.id) for p in ours.planning_problems}
    for p in ours.planning_problems:
        t = theirs["planning_problems"][str(p.id)]
        assert (t["x"], t["y"], t["yaw"], t["v"]) == pytest.approx((p.x, p.y, p.yaw, p.v))
        assert t["goals"] == len(p.goals)


def test_commonroad_io_reads_our_synthetic_scenarios(tmp_path):
    gen = torch.Generator().manual_seed(5)
    paths = []
    for i, kind in enumerate(("A", "B", "cutout")):
        sc = commonroad_from_scenario(generate(kind, gen), benchmark_id=f"ZAM_Sadrl-{i + 1}_1_T-1")
        paths.append(write_commonroad(sc, tmp_path / f"{kind}.xml"))
    theirs = read_with_commonroad_io(paths)
    for p in paths:
        check_same(read_commonroad(p), theirs[str(p)], p.name)


def test_commonroad_io_reads_an_exported_set(tmp_path):
    """A set stores .xml.gz (as a build writes them); its plain export is what commonroad-io reads."""
    gen = torch.Generator().manual_seed(6)
    for split, kind in (("train", "A"), ("train", "cutout"), ("test", "B")):
        write_scenarios(tmp_path / "set" / split / kind, kind, [generate(kind, gen)])
    paths = export_set(tmp_path / "set", tmp_path / "plain")
    assert [p.name for p in paths] == ["A_00000.xml", "cutout_00000.xml", "B_00000.xml"]
    theirs = read_with_commonroad_io(paths)
    for p in paths:
        check_same(read_commonroad(p), theirs[str(p)], p.name)


@pytest.mark.skipif(not SHARED.exists(), reason=f"{SHARED} is absent: no shared CommonRoad files")
def test_commonroad_io_reads_what_we_write_of_every_shared_file(tmp_path):
    written = {}
    for path in _files():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = read_commonroad(path)
        written[write_commonroad(sc, tmp_path / path.name)] = sc
    assert written
    theirs = read_with_commonroad_io(list(written))
    for p, sc in written.items():
        check_same(sc, theirs[str(p)], p.name)
