"""RESULTS.md is made from the results files: every table of ours is a results.json, formatted."""

import copy
import importlib.util
import json
from pathlib import Path

import pytest

from sadrl.experiments import write_table

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "results" / "experiments"


def _script():
    spec = importlib.util.spec_from_file_location("results_md", ROOT / "scripts" / "results_md.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_results_md_is_what_the_script_makes_of_the_results_files():
    text, count = _script().render()
    assert count >= 1
    assert (ROOT / "RESULTS.md").read_text() == text, "RESULTS.md differs from python scripts/results_md.py"


@pytest.mark.parametrize("name", sorted(p.name for p in EXPERIMENTS.iterdir() if (p / "table.md").exists()))
def test_each_table_of_ours_is_its_results_file_formatted(name, tmp_path):
    results = json.loads((EXPERIMENTS / name / "results.json").read_text())
    table = (EXPERIMENTS / name / "table.md").read_text()
    assert write_table(results, tmp_path / "table.md").read_text() == table
    # A different figure in the results file gives a different table: the table is not free text.
    changed = copy.deepcopy(results)
    first = next(iter(changed["runs"].values()))
    next(iter(first["eval"].values()))["G"] += 10.0
    assert write_table(changed, tmp_path / "changed.md").read_text() != table


def test_the_paper_beside_ours_takes_ours_from_the_results_and_the_paper_from_the_config():
    script = _script()
    results = json.loads((EXPERIMENTS / "generalisation" / "results.json").read_text())
    paper = script.paper_figures("generalisation")
    lines = script.side_by_side(results, paper)
    row = next(line for line in lines if line.startswith("| WES + real-road |"))
    ours = [r["eval"]["A"]["G"] for r in results["runs"].values() if r["label"] == "WES + real-road"]
    assert row.split("|")[2].strip() == f"{sum(ours) / len(ours):.1f} / {paper['WES + real-road']['A']:.1f}"
    assert paper["WES + real-road"]["A"] == 94.5  # the paper's best policy on A (PAPER-FIGURES)
