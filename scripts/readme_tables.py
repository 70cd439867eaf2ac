"""Regenerate the figure tables of README.md and docs/PERFORMANCE.md from the JSON files under results/.

    python scripts/readme_tables.py

Each table sits between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` markers; only
those parts of README.md change. The benchmark JSON files come from
``sadrl bench env --json results/bench/<file>.json``.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sadrl.io import atomic_write_text  # noqa: E402


def bench_table(what: str) -> str:
    """The rows of every ``results/bench/<what>-*.json``, with the machines and commands."""
    files = sorted((ROOT / "results" / "bench").glob(f"{what}-*.json"))
    if not files:
        return f"_No benchmark results yet: run `sadrl bench {what} --json results/bench/{what}-cpu.json`._"
    policy = what == "stack"  # the stack rows name their high-level policy
    lines = ["| file | device | threads | compiled | " + ("policy | " if policy else "") + "vehicles | B | env-steps/s | ms/step |",
             "|---|---|---|---|" + ("---|" if policy else "") + "---:|---:|---:|---:|"]
    machines, cmds = {}, set()
    for f in files:
        data = json.loads(f.read_text())
        m = data["machine"]
        machines[f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}"] = True
        cmds.add(m["command"])
        for row in data["rows"]:
            lines.append(
                f"| `{f.name}` | {m['device']} | {m['threads']} | {'yes' if data['compile'] else 'no'} | "
                + (f"{row['policy']} | " if policy else "")
                + f"{data.get('vehicles', 24)} | {row['B']:,} | {row['env_steps_per_s']:,.0f} | {row['ms_per_step']:.3f} |")
    lines.append("")
    lines.append("Measured on: " + "; ".join(machines) + ". Commands: " + "; ".join(f"`{c}`" for c in sorted(cmds))
                 + ". A file named with a commit holds that commit's code.")
    return "\n".join(lines)


def evaluate_table() -> str:
    """``scripts/bench_evaluate.py``'s figures: every ``results/bench/evaluate-*.json``."""
    files = sorted((ROOT / "results" / "bench").glob("evaluate-*.json"))
    if not files:
        return "_No results yet: run `python scripts/bench_evaluate.py --json results/bench/evaluate-cpu.json`._"
    lines = ["| file | command, start to exit | stepping, 120 rows | stepping, about 4,096 rows | the same, compiled "
             "| load before / after |", "|---|---:|---:|---:|---:|---|"]
    machines = {}
    for f in files:
        data = json.loads(f.read_text())
        m, c = data["machine"], data["command"]
        machines[f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}"] = True
        steps = {(r["rows"] <= 256, r.get("compiled", False)): r for r in data.get("stepping", [])}
        cell = lambda r: (f"{r['env_steps_per_s']:,.0f} env-steps/s" + (f" (first call {r['first_wall_s']:.0f} s)"  # noqa: E731
                          if "first_wall_s" in r and r["rows"] > 256 else "")) if r else "–"
        lines.append(f"| `{f.name}` | {c['wall_s']:.1f} s (median of {c['repeats']}) | {cell(steps.get((True, False)))} | "
                     f"{cell(steps.get((False, False)))} | {cell(steps.get((False, True)))} | "
                     f"{m['load_average_before'][0]:.2f} / {m['load_average_after'][0]:.2f} |")
    lines.append("")
    lines.append(f"Measured on: {'; '.join(machines)}. The command: `{c['command']}`; a file named with a commit "
                 "holds that commit's code, timed on the same machine (`--tree`), on the day the text above says.")
    return "\n".join(lines)


def build_table() -> str:
    """``scripts/bench_build.py``'s builds: every ``results/bench/build-*.json``."""
    files = sorted((ROOT / "results" / "bench").glob("build-*.json"))
    if not files:
        return "_No results yet: run `python scripts/bench_build.py --json results/bench/build-cpu.json`._"
    lines = ["| file | command | scenarios | wall, start to exit | scenarios/min | kB per scenario | load before / after |",
             "|---|---|---:|---:|---:|---:|---|"]
    machines = {}
    for f in files:
        data = json.loads(f.read_text())
        m = data["machine"]
        machines[f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}"] = True
        for b in data["builds"]:
            lines.append(f"| `{f.name}` | `{b['command']}` | {b['scenarios']} | {b['wall_s']:.0f} s | "
                         f"{b['scenarios_per_min']:.0f} | {b['bytes_per_scenario'] / 1e3:.0f} | "
                         f"{m['load_average_before'][0]:.2f} / {m['load_average_after'][0]:.2f} |")
    lines.append("")
    lines.append(f"Measured on: {'; '.join(machines)}; `python scripts/bench_build.py`. A file named with a commit "
                 "holds that commit's command, timed the same day on the same machine (`--tree`).")
    return "\n".join(lines)


def bare_loop_table() -> str:
    """``scripts/bench_bare_loop.py``'s figures: the trainer beside a bare TorchRL loop."""
    path = ROOT / "results" / "bench" / "bare-loop-cpu.json"
    if not path.exists():
        return "_No results yet: run `python scripts/bench_bare_loop.py --frames 1e6 --json results/bench/bare-loop-cpu.json`._"
    data = json.loads(path.read_text())
    m = data["machine"]
    lines = ["| what | frames | wall, start to exit: cold compile cache | warm | steady frames/s (warm run) |",
             "|---|---:|---:|---:|---:|"]
    for name, label in (("bare", "bare TorchRL loop: Collector, GAE at every step, A2CLoss, Adam"),
                        ("trainer", "`sadrl.trainers.a2c`, A2C from scratch (`a2c_scratch`) at its defaults (no logger)")):
        r = data[name]
        warm = f"{r['wall_warm_s']:.0f} s" if "wall_warm_s" in r else "–"
        lines.append(f"| {label} | {r['frames']:,} | {r['wall_s']:.0f} s | {warm} | {r['steady_frames_per_s']:,.0f} |")
    lines += ["", f"Measured on {m['cpu']}, {m['cores']} cores, torch {m['torch']}, load before / after "
              f"{m['load_average_before'][0]:.2f} / {m['load_average_after'][0]:.2f}; `{m['command']}`."]
    return "\n".join(lines)


def build_phases_table() -> str:
    """Where a selection's time goes: the ``phases`` of ``results/bench/build-cpu.json``."""
    path = ROOT / "results" / "bench" / "build-cpu.json"
    phases = json.loads(path.read_text()).get("phases") if path.exists() else None
    if not phases:
        return "_No profile yet: run `python scripts/bench_build.py --phases 40 --json results/bench/build-cpu.json`._"
    names = list(phases[0]["phases_s"])
    lines = ["| type | scenarios | drafts | wall [s] | " + " | ".join(names) + " |",
             "|---|---:|---:|---:|" + "---:|" * len(names)]
    for p in phases:
        lines.append(f"| {p['kind']} | {p['scenarios']} | {p['drafts']} | {p['wall_s']:.1f} | "
                     + " | ".join(f"{p['phases_s'][n]:.1f} s ({100 * p['phases_s'][n] / p['wall_s']:.0f} %)"
                                  for n in names) + " |")
    return "\n".join(lines + ["", "One process, one thread; `python scripts/bench_build.py --phases N`."])


def _profile() -> dict | None:
    f = ROOT / "results" / "bench" / "profile-cpu.json"
    return json.loads(f.read_text()) if f.exists() else None


def profile_stack_table() -> str:
    data = _profile()
    if data is None:
        return "_No profile yet: run `python scripts/profile_stack.py --json results/bench/profile-cpu.json`._"
    st, m = data["stack"], data["machine"]
    lines = ["| part | ms per step | share |", "|---|---:|---:|"]
    lines += [f"| {r['part']} | {r['ms_per_step']:.2f} | {100 * r['share']:.0f} % |" for r in st["parts"]]
    lines.append(f"| the step, in all | {st['ms_per_step']:.2f} | {st['env_steps_per_s']:,.0f} env-steps/s |")
    lines.append("")
    lines.append(f"B = {st['B']:,}, {st['steps']} steps, compiled: {'yes' if st['compiled'] else 'no'}; {m['cpu']}, "
                 f"{m['cores']} cores, {m['threads']} threads, torch {m['torch']}, load {m['load_before'][0]:.2f} before; "
                 f"`{m['command']}`.")
    return "\n".join(lines)


def profile_a2c_table() -> str:
    data = _profile()
    if data is None or "a2c" not in data:
        return "_No profile yet: run `python scripts/profile_stack.py --json results/bench/profile-cpu.json`._"
    a = data["a2c"]
    lines = ["| phase | seconds | share of the run |", "|---|---:|---:|"]
    lines += [f"| {r['phase']} | {r['seconds']:.2f} | {100 * r['seconds'] / a['wall_s_in_process']:.0f} % |"
              for r in a["phases"]]
    lines.append(f"| the run, in all (imports excluded) | {a['wall_s_in_process']:.2f} | |")
    lines.append("")
    lines.append(f"{a['frames']:,} frames; same machine and command as above.")
    return "\n".join(lines)


def default_set_table() -> str:
    f = ROOT / "results" / "default-set" / "manifest.json"
    if not f.exists():
        return "_No manifest yet: copy `$SADRL_DATA/default-v6/manifest.json` to `results/default-set/`._"
    m = json.loads(f.read_text())
    lines = ["| split | kind | scenarios | drafts | infeasible | easy | unsolvable | < 6.5 s | maintain goal share |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for split, kinds in m["splits"].items():
        for kind, st in kinds.items():
            lines.append(f"| {split} | {kind} | {st['count']} | {st['generated']} | {st['infeasible']} | {st['easy']} "
                         f"| {st['unsolvable']} | {st['too_little_time']} | {100 * st['maintain_goal_share_of_feasible']:.0f} % |")
    lines.append("")
    lines.append(f"Seed {m['seed']}; easy scenarios excluded: {m['exclude_easy']} (naturalistic ones are kept); "
                 "\"easy\" and \"maintain goal share\" (over the feasible drafts) count the drafts that \"maintain\" solves, "
                 "alone or under the shield for the critical types, alone for naturalistic traffic.")
    return "\n".join(lines)


def baselines_table() -> str:
    f = ROOT / "results" / "baselines" / "default-test.json"
    if not f.exists():
        return "_No results yet: run `python scripts/baselines.py`._"
    data = json.loads(f.read_text())
    reasons = list(data["rows"][0]["shares"])
    lines = ["| kind | policy | episodes | " + " | ".join(reasons) + " | interventions / episode |",
             "|---|---|---:|" + "---:|" * len(reasons) + "---:|"]
    for row in data["rows"]:
        shares = " | ".join(f"{100 * row['shares'][r]:.0f} %" for r in reasons)
        lines.append(f"| {row['kind']} | {row['policy']} | {row['episodes']} | {shares} "
                     f"| {row['interventions_per_episode']:.1f} |")
    lines.append("")
    lines.append(f"Set `{data['set']}`, split `{data['split']}`; command `{data['machine']['command']}`.")
    return "\n".join(lines)


def real_road_table() -> str:
    f = ROOT / "results" / "real-road" / "manifest.json"
    if not f.exists():
        return ("_No manifest yet: run `sadrl scenarios build real --from ../shared/scenarios/commonroad --out "
                "/tmp/real` and copy its `manifest.json` to `results/real-road/`._")
    m = json.loads(f.read_text())
    lines = ["| split | recording | egos | mean initial speed | maintain: goal | collision | time-out |",
             "|---|---|---:|---:|---:|---:|---:|"]
    def shares(sh: dict) -> str:
        return " | ".join(f"{100 * sh[r]:.0f} %" for r in ("goal_reached", "collision", "timeout"))

    for split, kinds in m["splits"].items():
        for name, r in kinds["real"].get("per_recording", {}).items():
            lines.append(f"| {split} | `{name}` | {r['egos']} | {r['mean_speed']:.1f} m/s | {shares(r['maintain_shares'])} |")
        total = kinds["real"]
        if "maintain_shares" in total:
            lines.append(f"| {split} | all | {total['count']} | | {shares(total['maintain_shares'])} |")
    filt = m.get("max_speed_change")
    lines.append("")
    lines.append(f"Seed {m['seed']}, egos filtered by speed change: {'no' if filt is None else f'at most {filt} m/s'}.")
    return "\n".join(lines)


def reactive_table() -> str:
    """``scripts/reactive_replay.py``'s rows: each policy and set with open-loop replay and with reactive followers."""
    f = ROOT / "results" / "real-road" / "reactive.json"
    if not f.exists():
        return "_No results yet: run `python scripts/reactive_replay.py --sets SET ...`._"
    data = json.loads(f.read_text())
    by = {(r["policy"], r["set"], r["reactive"]): r for r in data["rows"]}
    pct = lambda r, k: f"{100 * r[k]:.1f}"  # noqa: E731
    lines = ["| policy | set | egos | G, replay | G, reactive | collision, replay | collision, reactive "
             "| at fault, replay | at fault, reactive | time-out, replay | time-out, reactive |",
             "|---|---|---:|" + "---:|" * 8]
    for (policy, name, slots), r in by.items():
        if slots:
            continue
        q = by[policy, name, data["slots"]]
        lines.append(f"| {policy} | `{name}` | {r['scenarios']} | {r['G_percent']:.1f} | {q['G_percent']:.1f} "
                     f"| {pct(r, 'collision')} | {pct(q, 'collision')} | {pct(r, 'collision_at_fault')} "
                     f"| {pct(q, 'collision_at_fault')} | {pct(r, 'timeout')} | {pct(q, 'timeout')} |")
    m = data["machine"]
    lines.append("")
    lines.append(f"Shares in %; reactive: up to {data['slots']} followers per episode switch to IDM. "
                 f"Command: `{m['command']}` ({data['seconds']:.0f} s on {m['cpu']}).")
    return "\n".join(lines)


def a2c_bench_table() -> str:
    """``scripts/bench_a2c.py``'s rows: ``results/bench/a2c-cpu.json``, then those of ``a2c-cpu-<commit>.json``."""
    files = sorted((ROOT / "results" / "bench").glob("a2c-cpu*.json"), key=lambda f: (f.stem != "a2c-cpu", f.name))
    if not files:
        return "_No results yet: run `python scripts/bench_a2c.py --json results/bench/a2c-cpu.json`._"
    lines = ["| stack | code | envs | frames run | frames/s, steady | wall clock, start to exit | the same, compile cache warm |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for f in files:
        data = json.loads(f.read_text())
        m = data["machine"]
        code = "this commit" if f.stem == "a2c-cpu" else f"`{f.stem.removeprefix('a2c-cpu-')}`"
        for row in data["rows"]:
            wall = f"{row['wall_s']:,.0f} s" if "wall_s" in row else ""
            warm = f"{row['wall_warm_s']:,.0f} s" if "wall_warm_s" in row else "–"
            lines.append(f"| {row['stack']} | {code} | {row['envs']:,} | {row['frames']:,} | {row['frames_per_s']:,.0f} "
                         f"| {wall} | {warm} |")
    lines.append("")
    lines.append(f"Measured on: {m['cpu']}, {m['cores']} cores, {m['threads']} threads, torch {m['torch']}. "
                 "Command: `python scripts/bench_a2c.py --json results/bench/a2c-cpu.json` (a commit's code: the "
                 "same script in a checkout of it). sadrl's steady rate is over its last 10 "
                 "updates (of the warm run where there is one); its wall clock is the whole `python -m sadrl.trainers.a2c` command of A2C "
                 "from scratch (`--config-name a2c_scratch`, which the command ran without the name before its default "
                 "became the warm start; imports, set loading, compilation, the test evaluations), first with an empty torch compile cache, then "
                 "with the cache the first run left.")
    return "\n".join(lines)


def _collision_share(test: dict, kinds: list[str]) -> float:
    """The collision share (%) over all episodes of ``kinds`` in one evaluation (``{kind: {"episodes",
    "shares"}}``, as the sweep writes it)."""
    return 100 * sum(test[k]["shares"]["collision"] * test[k]["episodes"] for k in kinds) / sum(
        test[k]["episodes"] for k in kinds)


def _spread(values: list[float], digits: int = 0) -> str:
    """``mean (lowest–highest)`` of ``values``, the mean to ``digits`` decimals."""
    return f"{sum(values) / len(values):.{digits}f} ({min(values):.0f}–{max(values):.0f})"


def learner_table(name: str = "sweep", also: tuple[str, str] | None = None, drop: tuple[str, ...] = (),
                  note: str = "") -> str:
    """G per test type: each trainer setting's mean and min-max over seeds, the baselines beside them.

    ``also``: ``(file, setting)``, that setting's runs from another results file first (with its label
    and ", trained on the default set" appended). ``drop``: test types left out; ``note``: appended
    to the caption.
    """
    f = ROOT / "results" / "learner" / f"{name}.json"
    if not f.exists():
        return f"_No results yet: run `python scripts/learner_sweep.py --json results/learner/{name}.json`._"
    data = json.loads(f.read_text())
    if also:
        other = json.loads((ROOT / "results" / "learner" / f"{also[0]}.json").read_text())
        data["runs"] = [{**r, "setting": f"{r['setting']}, trained on the default set"}
                        for r in other["runs"] if r["setting"] == also[1]] + data["runs"]
    kinds = [k for k in next(iter(data["baselines"].values())) if k not in drop]
    episodes = {k: v["episodes"] for k, v in next(iter(data["baselines"].values())).items()}
    lines = ["| policy | seeds | " + " | ".join(f"{k} ({episodes[k]})" for k in kinds)
             + " | collisions, all types | optimiser steps | wall [s] |",
             "|---|---:|" + "---:|" * len(kinds) + "---:|---:|---:|"]
    settings: dict[str, list] = {}
    for run in data["runs"]:
        settings.setdefault(run["setting"], []).append(run)
    for label, runs in settings.items():
        cells = [_spread([100 * r["test"][k]["shares"]["goal_reached"] for r in runs]) for k in kinds]
        coll = [_collision_share(r["test"], kinds) for r in runs]
        steps = sum(r["optimiser_steps"] for r in runs) / len(runs)
        wall = sum(r["wall_s"] for r in runs) / len(runs)
        if label.startswith("defaults"):  # A2C from scratch (a2c_scratch) at its defaults
            label = "from scratch, " + label
        name = label if runs[0].get("trainer", "a2c") != "a2c" else f"A2C, {label}"
        lines.append(f"| {name} | {len(runs)} | " + " | ".join(cells)
                     + f" | {sum(coll) / len(coll):.1f} % | {steps:,.0f} | {wall:.0f} |")
    for policy, result in data["baselines"].items():
        cells = [f"{100 * result[k]['shares']['goal_reached']:.0f}" for k in kinds]
        lines.append(f"| {policy} | | " + " | ".join(cells) + f" | {_collision_share(result, kinds):.1f} % | | |")
    m = data["machine"]
    lines.append("")
    lines.append(f"G in % on the test sets `{'`, `'.join(Path(s).name for s in data['sets'])}` (scenarios per type in "
                 f"brackets); trained rows: mean (lowest–highest) over the seeds, 10^6 frames each, on the embedded "
                 f"default set (30 scenarios per type and 30 naturalistic) unless the label names another; wall "
                 f"clock per run from start to exit, evaluation excluded (other jobs shared the machine during the "
                 f"sweep: the wall times are not benchmark figures). Measured on {m['cpu']}, {m['cores']} cores, torch "
                 f"{m['torch']}; command `python scripts/learner_sweep.py`." + note)
    return "\n".join(lines)


def return_hold_table() -> str:
    """``scripts/return_hold.py``'s rows: the same policies with the shield's return hold and without."""
    f = ROOT / "results" / "learner" / "return-hold.json"
    if not f.exists():
        return "_No results yet: run `python scripts/return_hold.py`._"
    data = json.loads(f.read_text())
    kinds = list(data["rows"][0]["types"])
    lines = ["| policy | return hold [s] | " + " | ".join(f"{k} ({data['rows'][0]['types'][k]['episodes']})" for k in kinds)
             + " | collisions, all types |", "|---|---:|" + "---:|" * len(kinds) + "---:|"]
    for r in data["rows"]:
        t = r["types"]
        coll = 100 * sum(t[k]["collision"] * t[k]["episodes"] for k in kinds) / sum(t[k]["episodes"] for k in kinds)
        lines.append(f"| {r['policy']} | {r['hold']:g} | " + " | ".join(f"{100 * t[k]['goal']:.0f}" for k in kinds)
                     + f" | {coll:.1f} % |")
    m = data["machine"]
    lines += ["", f"G in % on the test sets `{'`, `'.join(data['sets'])}` (scenarios per type in brackets), greedy, "
              f"each policy with its own weights, options and shield but the return hold; commit "
              f"{(data['commit'] or '?')[:7]}, {m['cpu']}; command `{data['command']}`."]
    return "\n".join(lines)


def top_speeds_table() -> str:
    """``scripts/top_speeds.py``'s rows: how fast each policy drives on each test type."""
    f = ROOT / "results" / "learner" / "top-speeds.json"
    if not f.exists():
        return "_No results yet: run `python scripts/top_speeds.py`._"
    data = json.loads(f.read_text())
    lines = [f"| policy | type | episodes | top speed, median [m/s] | 90th percentile | highest | above {data['above']:g} m/s | G |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in data["rows"]:
        lines.append(f"| {r['policy']} | {r['kind']} | {r['episodes']} | {r['median']:.1f} | {r['p90']:.1f} | {r['max']:.1f} "
                     f"| {100 * r['share_above']:.0f} % | {100 * r['goal']:.0f} % |")
    m = data["machine"]
    lines += ["", f"Greedy episodes on the test split of `{data['set']}`, the top speed of each; commit "
              f"{data['commit'][:7]}, {m['cpu']}; command `{data['command']}`."]
    return "\n".join(lines)


def failure_modes_table() -> str:
    """``scripts/failure_modes.py``'s rows: the episodes that miss the goal, by ending and by their lane changes."""
    f = ROOT / "results" / "learner" / "failure-modes.json"
    if not f.exists():
        return "_No results yet: run `python scripts/failure_modes.py`._"
    data = json.loads(f.read_text())
    endings = ("collision", "standstill", "timeout", "offroad")
    patterns = ("kept the lane", "two or more changes", "an abort", "ended during a change", "collision after an abort")
    lines = ["| policy | type | episodes | G | missed | " + " | ".join(endings) + " | " + " | ".join(patterns) + " |",
             "|---|---|---:|---:|---:|" + "---:|" * (len(endings) + len(patterns))]
    for r in data["rows"]:
        cells = [str(r["endings"][e]) for e in endings] + [str(r["patterns"][p]) for p in patterns]
        lines.append(f"| {r['policy']} | {r['kind']} | {r['episodes']} | {100 * r['goal']:.0f} % | {r['failures']} | "
                     + " | ".join(cells) + " |")
    m = data["machine"]
    lines += ["", f"Greedy episodes on the test split of `{data['set']}`; the columns after \"missed\" count the "
              f"episodes that missed the goal: by ending, then by their lane changes (none started; two or more "
              f"started; one aborted by the shield; a change or its return still running at the end; a collision "
              f"after an abort). Commit {data['commit'][:7]}, {m['cpu']}; command `{data['command']}`."]
    return "\n".join(lines)


def constant_options_table() -> str:
    """``scripts/constant_options.py``'s rows: each constant option's G per test type, and their union."""
    f = ROOT / "results" / "learner" / "constant-options.json"
    if not f.exists():
        return "_No results yet: run `python scripts/constant_options.py`._"
    data = json.loads(f.read_text())
    names = [*data["options"], "rule-based"]
    lines = ["| type | episodes | " + " | ".join(f"`{n}`" if "/" in n else n for n in names)
             + " | one of the six | one of the six or rule-based |",
             "|---|---:|" + "---:|" * (len(names) + 2)]
    for r in data["rows"]:
        lines.append(f"| {r['kind']} | {r['episodes']} | " + " | ".join(f"{100 * r['goal'][n]:.0f}" for n in names)
                     + f" | {100 * r['union']:.0f} | {100 * r['union_with_rule']:.0f} |")
    m = data["machine"]
    lines += ["", f"G in % on the test splits (each option asked for at every step, the shield replacing it while it "
              f"is not allowed); \"one of the six\": the share of scenarios at least one constant option solves. "
              f"Commit {data['commit'][:7]}, {m['cpu']}; command `{data['command']}`."]
    return "\n".join(lines)


BEFORE_RETIMING = (" Measured before the real-road egos were read at their recordings' true time step: their column"
                   " is left out (see the table of the following-distance rule for real-road egos); the shield"
                   " had no following-distance rule then.")


def default_run_table() -> str:
    """The default run's seeds (rows "the default run" of results/learner/warm.json) beside the
    rule-based driver, random and the paper's best policy and random (configs/experiments/generalisation.yaml)."""
    import yaml

    data = json.loads((ROOT / "results" / "learner" / "warm.json").read_text())
    runs = [r for r in data["runs"] if r["setting"] == "the default run"]
    if not runs:
        return "_No results yet: run `python scripts/learner_sweep.py ... --only \"the default run\"`._"
    kinds = ["A", "B", "cutout", "real"]
    lines = ["| policy | A | B | cut-out | real-road recordings | collisions, all types |", "|---|---:|---:|---:|---:|---:|"]
    cells = [_spread([100 * r["test"][k]["shares"]["goal_reached"] for r in runs], 1) for k in kinds]
    coll = [_collision_share(r["test"], kinds) for r in runs]
    lines.append(f"| the default run, {len(runs)} seeds: mean (lowest–highest) | " + " | ".join(cells)
                 + f" | {sum(coll) / len(coll):.2f} % |")
    for name in ("rule-based", "random"):
        b = data["baselines"][name]
        lines.append(f"| {name} | " + " | ".join(f"{100 * b[k]['shares']['goal_reached']:.0f}" for k in kinds)
                     + f" | {_collision_share(b, kinds):.1f} % |")
    paper = yaml.safe_load((ROOT / "configs" / "experiments" / "generalisation.yaml").read_text())["paper"]
    for label, row in (("the paper's best policy (WES + real-road)", paper["WES + real-road"]),
                       ("the paper's random", paper["random"])):
        lines.append(f"| {label} | " + " | ".join(f"{v:g}" for v in row.values()) + " | |")
    commits = sorted({r["commit"] for r in runs})
    walls = [r["wall_s"] for r in runs]
    lines += ["", f"G in % on the test sets `{'`, `'.join(Path(s).name for s in data['sets'])}` (100 per type, the "
              f"paper's real-road column from highD); each run `{runs[0]['command'].split(' seed=')[0]} seed=K` on "
              f"commit {', '.join(c[:7] for c in commits)}, {min(walls):.0f} to {max(walls):.0f} s from start to exit "
              f"(two runs sharing the machine); {data['machine']['cpu']}; command `python scripts/learner_sweep.py "
              f"--only \"the default run\"` and `python scripts/readme_tables.py`."]
    return "\n".join(lines)


def second_set_table() -> str:
    """The default run's five checkpoints, and those of the same recipe without the cut-in rule, on a
    second fresh test set (results/learner/second-set.csv, written by ``sadrl evaluate``)."""
    import csv

    path = ROOT / "results" / "learner" / "second-set.csv"
    if not path.exists():
        return "_No results yet: see the command below._"
    rows = list(csv.DictReader(path.open()))
    groups = {"thedefaultrun": "the default run",
              "flat_warmstartfromthebestconstantoptionwith2DAggerrounds_learningrate0.0001_2x10^5frames_noreturnwithin6s":
              "the same without the cut-in rule"}
    kinds = ["A", "B", "cutout"]
    table: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for r in rows:
        parts = Path(r["policy"]).parts
        name = groups.get(parts[-2], parts[-2]) if r["policy"].endswith(".pt") else r["policy"]
        table.setdefault(name, {}).setdefault(r["set"].rsplit("/", 1)[-1], []).append(
            (float(r["G_percent"]), 100 * float(r["collision"])))
    lines = ["| policy | seeds | A (100) | B (100) | cut-out (100) | collisions, all types |", "|---|---:|---:|---:|---:|---:|"]
    for name, by_kind in table.items():
        g = {k: [x for x, _ in by_kind[k]] for k in kinds}
        coll = [c for k in kinds for _, c in by_kind[k]]
        cell = lambda v: _spread(v, 1) if len(v) > 1 else f"{v[0]:.0f}"  # noqa: E731
        lines.append(f"| {name} | {len(g['A']) if len(g['A']) > 1 else ''} | " + " | ".join(cell(g[k]) for k in kinds)
                     + f" | {sum(coll) / len(coll):.1f} % |")
    lines += ["", "G in % on `fresh-synthetic-2` (`sadrl scenarios build synthetic --train 0 --test 100 --seed 20261224`, "
              "a seed no training, tuning or choice of a setting used); the checkpoints are the sweep's rows of the warm "
              "table (kept with `--keep`); command `sadrl evaluate maintain random rule-based CKPT.pt ... --sets "
              "sets/fresh-synthetic-2 --out results/learner/second-set`, then `python scripts/readme_tables.py`."]
    return "\n".join(lines)


#: The rows of the warm table run before gaps between adjacent lanes counted as road.
BEFORE_SEAMS = (" The rows above \"the default run\" ran before gaps of up to 0.2 m between two lanes"
                " side by side counted as road: a lane change across such a seam of a recorded road ended off"
                " the road, so their real column is up to 4 points below what the same policy scores now"
                " (two clones measured both ways: 91 -> 95 and 89 -> 91 %); the synthetic columns do not"
                " change (their lanes leave no gaps). The baselines are measured on the current code.")


TABLES = {"learner": lambda: learner_table(drop=("real",), note=BEFORE_RETIMING),
          "learner-scenarios": lambda: learner_table("scenarios", ("sweep", "1 s, 256x8"), drop=("real",),
                                                     note=BEFORE_RETIMING),
          "learner-current": lambda: learner_table("current"),
          "learner-features": lambda: learner_table("safety", ("current", "defaults")),
          "learner-scale": lambda: learner_table("scale", ("current", "defaults")),
          "learner-discount": lambda: learner_table("discount", ("current", "defaults")),
          "learner-algorithms": lambda: learner_table("algorithms", ("current", "defaults")),
          "learner-default-run": default_run_table, "learner-second-set": second_set_table,
          "learner-warm": lambda: learner_table("warm", ("current", "defaults"), note=BEFORE_SEAMS),
          "learner-shield": lambda: learner_table("shield"), "learner-speeds": top_speeds_table,
          "learner-failures": failure_modes_table, "learner-return-hold": return_hold_table, "learner-constant-options": constant_options_table,
          "learner-cutout": lambda: learner_table("cutout", ("shield", "defaults: 1 s, 256x8, following-distance rule")), "real-road": real_road_table, "reactive": reactive_table, "bench-a2c": a2c_bench_table, "bench-env": lambda: bench_table("env"), "default-set": default_set_table,
          "bench-stack": lambda: bench_table("stack"), "baselines": baselines_table, "bench-evaluate": evaluate_table,
          "bench-build": build_table, "bench-bare-loop": bare_loop_table}


def set_size_table() -> str:
    """``scripts/bench_set_size.py``'s rows: loading a split, building the env on it and a step, by the set's size."""
    files = sorted((ROOT / "results" / "bench").glob("set-size-cpu*.json"))
    if not files:
        return "_No results yet: run `python scripts/bench_set_size.py`._"
    lines = ["| file | code | set | scenarios | vehicles x steps (padded) | load | env build | step at B = 256 |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    commands = []
    for f in files:
        data = json.loads(f.read_text())
        for r in data["rows"]:
            lines.append(f"| `{f.name}` | {(data['commit'] or '?')[:7]} | {r['set']}/{r['split']} | {r['scenarios']:,} | "
                         f"{r['vehicles']} x {r['steps']} | {r['load_s']:.1f} s | {r['env_build_s']:.1f} s | "
                         f"{r['step_ms']:.1f} ms |")
        commands.append(f"`{data['machine']['command']}` (load {data['load_before']:.2f} before, "
                        f"{data['load_after']:.2f} after)")
    m = data["machine"]
    lines += ["", f"Measured on {m['cpu']}, {m['cores']} cores, {m['threads']} thread, torch {m['torch']}; "
              + "; ".join(commands) + ". Each set in a fresh process, eager (no compilation)."]
    return "\n".join(lines)


#: Tables of docs/PERFORMANCE.md.
PERFORMANCE_TABLES = {"profile-stack": profile_stack_table, "profile-a2c": profile_a2c_table,
                      "profile-build": build_phases_table, "set-size": set_size_table}


def regenerate(path: Path, tables: dict) -> None:
    text = path.read_text()
    for name, make in tables.items():
        pattern = re.compile(rf"(<!-- {name}:start -->).*?(<!-- {name}:end -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"{path.name}: markers <!-- {name}:start --> / <!-- {name}:end --> not found")
        text = pattern.sub(lambda m: m.group(1) + "\n" + make() + "\n" + m.group(2), text)
    atomic_write_text(path, text)
    print(f"{path.relative_to(ROOT)} tables regenerated:", ", ".join(tables))


def main() -> int:
    regenerate(ROOT / "README.md", TABLES)
    regenerate(ROOT / "docs" / "PERFORMANCE.md", PERFORMANCE_TABLES)
    return 0


if __name__ == "__main__":
    sys.exit(main())
