"""Write RESULTS.md from the experiments' results: ``python scripts/results_md.py``.

Each experiment run by ``sadrl experiment NAME`` leaves ``results/experiments/NAME/`` (results.json,
table.md, curves.png, configs/); this sets every table beside the paper's numbers from the
experiment's config (``configs/experiments/NAME.yaml``, its ``paper:`` entry; where it gives a
policy's G per evaluation set, ours and the paper's stand side by side, row by row), with the notes
written by hand in ``results/experiments/NAME/notes.md``. ``tests/test_results_md.py`` checks that
RESULTS.md is what this script writes, and that every number of ours in it is one of a results file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sadrl.experiments import SUITE, load_experiment  # noqa: E402
from sadrl.io import atomic_write_text  # noqa: E402

ORDER = list(SUITE)


def paper_figures(name: str) -> dict:
    """The paper's figures for experiment ``name``: its config's ``paper:`` entry ({} when none)."""
    return load_experiment(name).get("paper") or {}


def ours_g(results: dict) -> dict[str, dict[str, list[float]]]:
    """G (%) of every baseline and run label per evaluation set, as listed in ``results``: label -> set -> values."""
    out: dict[str, dict[str, list[float]]] = {}
    for policy, per_set in results.get("baselines", {}).items():
        out[policy] = {s: [v["G"]] for s, v in per_set.items()}
    for run in results["runs"].values():
        for s, v in run["eval"].items():
            out.setdefault(run["label"], {}).setdefault(s, []).append(v["G"])
    return out


def side_by_side(results: dict, paper: dict) -> list[str]:
    """Ours (mean over seeds) and the paper's G per evaluation set, for the rows the paper has."""
    ours = ours_g(results)
    rows = [label for label in ours if isinstance(paper.get(label), dict)]
    if not rows:
        return []
    sets = list(next(iter(ours.values())))
    lines = ["Ours beside the paper, G (%), ours / the paper's (the paper's training and test sets are its own; "
             "ours mean over seeds):", "", "| policy | " + " | ".join(sets) + " |", "|---|" + "---:|" * len(sets)]
    for label in rows:
        cells = []
        for s in sets:
            g = ours[label].get(s)
            mine = f"{sum(g) / len(g):.1f}" if g else "–"
            theirs = paper[label].get(s)
            cells.append(f"{mine} / {theirs:.1f}" if isinstance(theirs, (int, float)) else f"{mine} / –")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def commits(results: dict) -> str:
    """Which commit the runs and the baselines ran on, as ``results.json`` records it."""
    runs = sorted({r.get("commit") or "not recorded" for r in results.get("runs", {}).values()})
    base = results.get("baselines_commit") or "not recorded"
    short = lambda c: c if c == "not recorded" else c[:7] + ("+dirty" if c.endswith("+dirty") else "")  # noqa: E731
    unrecorded = " (`not recorded`: runs older than the commit record)" if "not recorded" in [*runs, base] else ""
    return f"Commit of the runs: {', '.join(short(c) for c in runs) or 'none'}; of the baselines: {short(base)}{unrecorded}."


def section(folder: Path) -> str:
    results = json.loads((folder / "results.json").read_text())
    lines = [f"## {folder.name}", "", results.get("description", "").strip(), "",
             f"Command: `sadrl experiment {folder.name}`; configs of every run in "
             f"[`{folder.relative_to(ROOT)}/configs`]({folder.relative_to(ROOT)}/configs). {commits(results)}", "",
             "Ours, G (%) on each evaluation set (mean over seeds, min-max in brackets):", "",
             (folder / "table.md").read_text().strip(), ""]
    paper = paper_figures(folder.name)
    beside = side_by_side(results, paper)
    lines += beside
    rest = {k: v for k, v in paper.items() if not (beside and isinstance(v, dict))}
    if rest:
        lines += ["The paper:", "", "| policy | paper |", "|---|---|"]
        for policy, value in rest.items():
            text = ", ".join(f"{k} {v}" for k, v in value.items()) if isinstance(value, dict) else str(value)
            lines.append(f"| {policy} | {text} |")
        lines.append("")
    if (folder / "curves.png").exists():
        lines += [f"![training curves]({folder.relative_to(ROOT)}/curves.png)", ""]
    notes = folder / "notes.md"
    if notes.exists():
        lines += [notes.read_text().strip(), ""]
    return "\n".join(lines)


def render(root: Path = ROOT / "results" / "experiments") -> tuple[str, int]:
    """RESULTS.md's text from the experiments under ``root``, and how many experiments it holds."""
    done = [root / n for n in ORDER if (root / n / "table.md").exists()]  # written when an experiment ends
    missing = [n for n in ORDER if not (root / n / "table.md").exists()]
    parts = ["# Results", "",
             "The paper's experiments on our scenario sets, regenerated by `sadrl experiment NAME` (one per "
             "section) and `python scripts/results_md.py`. The paper: M. Y. Abdelhamid, L. Vater, Z. Ajanovic, "
             "*Scenario-Based Hierarchical Reinforcement Learning for Automated Driving Decision Making*, "
             "arXiv:2506.23023 (2025). Every number states its test scenarios, frames, "
             "wall time, seeds and machine. The paper's figures beside ours come from each experiment's config "
             "(`configs/experiments/NAME.yaml`, its `paper:` entry); where the paper's number for a policy is "
             "not given, only ours is shown. Each section states its sets: the generalisation table and the "
             "algorithm comparison are at the paper's scale (1000 training and 200 test scenarios per synthetic "
             "type, ten seeds per row, 10^6 frames per run); the overfitting test and the continuous-control "
             "ablation train and test on one scenario, as the paper does, with ten seeds per row. Every figure "
             "stands with G's 95 % interval; the fresh sets are built with a seed used nowhere else.", ""]
    if missing:
        parts += ["Not run yet: " + ", ".join(f"`{n}`" for n in missing) + ".", ""]
    parts += [section(f) for f in done]
    return "\n".join(parts).rstrip() + "\n", len(done)


def main() -> int:
    text, count = render()
    atomic_write_text(ROOT / "RESULTS.md", text)
    print(f"RESULTS.md: {count} experiment(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
