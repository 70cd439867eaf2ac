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
