"""The benchmarks' helpers (the benchmarks themselves print figures and are not tests)."""

import sys
from pathlib import Path

from sadrl.bench import cold_and_warm


def test_cold_and_warm_runs_a_command_twice_on_one_compile_cache_of_its_own(tmp_path):
    """Both runs see the same cache folder, empty at the first run and holding what it wrote at the
    second; it is not the caller's, and it is gone afterwards."""
    script = ("import os, pathlib; d = pathlib.Path(os.environ['TORCHINDUCTOR_CACHE_DIR']); "
              "print(d, sorted(p.name for p in d.iterdir())); (d / 'artefact').write_text('x')")
    cold, warm, out = cold_and_warm([sys.executable, "-c", script], tmp_path,
                                    {"PATH": "", "TORCHINDUCTOR_CACHE_DIR": str(tmp_path / "mine")})
    folder, seen = out.split(" ", 1)
    assert seen.strip() == "['artefact']"  # the warm run found what the cold one left
    assert folder != str(tmp_path / "mine") and not (tmp_path / "mine").exists()
    assert not Path(folder).exists()
    assert cold > 0 and warm > 0


def test_script_machine_names_the_script_with_its_arguments_and_the_load_before(monkeypatch):
    """The record says how to run the script again, and the line it logs carries the load."""
    import os

    from sadrl.bench import script_machine

    monkeypatch.setattr(sys, "argv", ["scripts/x.py", "--batch", "64"])
    monkeypatch.setattr(os, "getloadavg", lambda: (3.25, 2.0, 1.0))
    lines = []
    info = script_machine("scripts/x.py", log=lines.append)
    assert info["command"] == "python scripts/x.py --batch 64"
    assert info["load_before"] == (3.25, 2.0, 1.0) and info["device"] == "cpu"
    assert len(lines) == 1 and lines[0].endswith("load 3.25")
