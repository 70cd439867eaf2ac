"""Regenerate the scenario pictures in docs/ shown by README.md.

    python scripts/render_examples.py [SHARED_SCENARIOS_DIR]
"""

import sys
import warnings
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sadrl.scenarios.commonroad_read import read_commonroad  # noqa: E402
from sadrl.scenarios.from_commonroad import scenario_from_commonroad  # noqa: E402
from sadrl.scenarios.render import render_scenario  # noqa: E402
from sadrl.scenarios.synthetic import generate  # noqa: E402


def main() -> int:
    gen = torch.Generator().manual_seed(1)
    for kind in ("A", "B", "cutout"):
        print(render_scenario(generate(kind, gen), ROOT / "docs" / f"synthetic-{kind}.png",
                              title=f"synthetic type {kind} (seed 1)"))
    shared = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "scenarios"
    rec = shared / "commonroad" / "DEU_LocationAUpper26-1_263685_T-3760.cr.xml"
    if rec.exists():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = scenario_from_commonroad(read_commonroad(rec))
        print(render_scenario(sc, ROOT / "docs" / "highd-example.png", title=f"{rec.name} (planning problem)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
