"""The ``sadrl`` command (also ``python -m sadrl``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sadrl import __version__
from sadrl.arguments import COUNT, POSITIVE, Parser, device, share
from sadrl.errors import UsageError, UserError, report, run_main

__all__ = ["main", "build_parser"]


def _bench(args: argparse.Namespace) -> int:
    import torch

    from sadrl.bench import bench_env, machine_info
    from sadrl.io import atomic_write_json

    torch.set_num_threads(args.threads)
    info = machine_info(args.device)
    print(" | ".join(f"{k}: {v}" for k, v in info.items()))
    if args.what == "stack":
        from sadrl.bench import bench_stack

        rows = bench_stack(tuple(args.batch), vehicles=args.vehicles, steps=args.steps, device=args.device,
                           compile=not args.no_compile, policy=args.policy)
    else:
        rows = bench_env(tuple(args.batch), vehicles=args.vehicles, steps=args.steps, device=args.device,
                         compile=not args.no_compile)
    if args.json:
        atomic_write_json(args.json, {"machine": info, "what": args.what, "compile": not args.no_compile,
                                      "vehicles": args.vehicles, "rows": rows})
        print(f"wrote {args.json}")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    import warnings

    from sadrl.scenarios.commonroad_read import read_commonroad
    from sadrl.scenarios.commonroad_types import CommonRoadError
    from sadrl.scenarios.from_commonroad import time_step_of

    failed = 0
    for path in args.files:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                sc = read_commonroad(path)
        except (CommonRoadError, OSError) as e:
            report(e)  # one line on stderr per file that does not read
            failed += 1
            continue
        dyn = [o for o in sc.obstacles if o.role == "dynamic"]
        horizon = max((int(o.time[-1]) for o in dyn), default=0)
        goals = [g for p in sc.planning_problems for g in p.goals]
        goal = "none"
        if goals:
            g = goals[0]
            parts = [f"time {g.time[0]}-{g.time[1]}" if g.time else None,
                     f"{len(g.polygons)} shape(s)" if g.polygons else None,
                     f"lanelet(s) {g.lanelets}" if g.lanelets else None,
                     f"speed {g.velocity[0]:g}-{g.velocity[1]:g} m/s" if g.velocity else None]
            goal = ", ".join(p for p in parts if p)
        note = f"  ({len(caught)} warning(s))" if caught else ""
        motion = time_step_of(sc)
        dt = f"dt {sc.dt:g} s" + (f" (its vehicles move at their speeds {motion:g} s apart: read with {motion:g} s)"
                                  if motion != sc.dt else "")
        print(f"{path}: {sc.version}, {len(sc.lanelets)} lanelets, {len(dyn)} vehicles, horizon {horizon} steps, "
              f"{dt}, goal: {goal}{note}")
    return 1 if failed else 0


def _build(args: argparse.Namespace) -> int:
    from sadrl.scenarios import building as ds
    from sadrl.scenarios.commonroad_files import commonroad_files

    if args.from_dir:
        files = commonroad_files(args.from_dir)
        if not files:
            raise UserError(f"{args.from_dir}: no CommonRoad .xml or .xml.gz files")
        out = Path(args.out or args.name)
        manifest = ds.build_real_road_set(out, files, test_share=args.test_share, seed=args.seed,
                                          overwrite=args.overwrite, max_speed_change=args.max_speed_change,
                                          strict=args.strict)
    else:
        kinds = {"A": ["A"], "B": ["B"], "cutout": ["cutout"], "synthetic": ["A", "B", "cutout"],
                 "naturalistic": ["naturalistic"]}
        if args.name == "default":
            print(ds.ensure_default_set())
            return 0
        if args.name not in kinds:
            raise UserError(f"unknown set {args.name!r}: expected one of {sorted(kinds) + ['default']} or --from DIR")
        paper = {**ds.PAPER_SIZES, "naturalistic": (300, 50)}
        sizes = {k: (args.train if args.train is not None else paper[k][0],
                     args.test if args.test is not None else paper[k][1]) for k in kinds[args.name]}
        out = Path(args.out or args.name)
        try:
            manifest = ds.build_synthetic_set(out, sizes, seed=args.seed, overwrite=args.overwrite,
                                              easy_share=args.easy_share, workers=args.workers)
        except KeyboardInterrupt:
            print(f"sadrl: {out}: build interrupted; the same command continues it", file=sys.stderr)
            raise
    for split, per_kind in manifest["splits"].items():
        for kind, stats in per_kind.items():
            extra = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in stats.items()
                              if k not in ("count", "recordings", "per_recording"))
            print(f"{out}/{split}/{kind}: {stats['count']} scenarios ({extra})")
    return 0


def _export(args: argparse.Namespace) -> int:
    from sadrl.scenarios.export import export_set

    print(f"wrote {len(export_set(args.folder, args.out, args.split))} CommonRoad XML files to {args.out}")
    return 0


def _render(args: argparse.Namespace) -> int:
    import warnings

    from sadrl.scenarios.commonroad_read import read_commonroad
    from sadrl.scenarios.from_commonroad import extract_ego_scenarios, scenario_from_commonroad
    from sadrl.scenarios.render import render_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = read_commonroad(args.file)  # CommonRoadError and file errors: one line (sadrl.errors)
        if any(p.goals for p in rec.planning_problems):
            sc, what = scenario_from_commonroad(rec), "planning problem"
        else:
            egos = extract_ego_scenarios(rec)
            if not egos:
                raise UserError(f"{args.file}: no goal and no vehicle recorded long enough to be an ego")
            sc, what = egos[0], "first extracted ego"
    if args.video:
        return _render_video(sc, args)
    try:
        out = render_scenario(sc, args.output, title=f"{rec.benchmark_id} ({what})", at=args.at)
    except ValueError as e:
        raise UserError(f"{args.file}: {e}") from e
    print(f"wrote {out}")
    return 0


def _option_policy(spec: str, bank, what: str):
    """The option policy ``spec`` names (as ``sadrl evaluate`` takes it), or a one-line user error."""
    from sadrl.evaluation_report import load_policy

    try:
        policy, hierarchical = load_policy(spec, bank)
    except ValueError as e:
        raise UserError(str(e)) from e
    if not hierarchical:
        raise UserError(f"{spec}: a continuous-control checkpoint; {what} plays option policies")
    return policy


def _render_video(sc, args: argparse.Namespace) -> int:
    """The scenario replayed, the ego driven by ``--policy``, written as a video."""
    from sadrl.scenarios.builders import make_bank
    from sadrl.video import VIDEO_SUFFIXES, write_video
    from sadrl.watch import record_episodes

    if Path(args.output).suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"{args.output}: --video writes {' or '.join(VIDEO_SUFFIXES)}")
    bank = make_bank([sc])
    policy = _option_policy(args.policy, bank, "--video")
    episodes, ended = record_episodes(policy, bank, [0])
    try:
        out = write_video(episodes[0], args.output, fps=10.0)
    except ImportError as e:
        raise UserError(str(e)) from e
    print(f"wrote {out} ({len(episodes[0])} frames, {args.policy}: {ended[0]})")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from sadrl.envs.config import HighwayConfig
    from sadrl.envs.reactive import ReactiveConfig
    from sadrl.evaluation_report import evaluate_sets, load_splits, markdown_table, write_report

    for spec in args.policies:  # before the sets load (or the default set is built)
        if spec.endswith(".pt") and not Path(spec).is_file():
            raise UserError(f"{spec}: no such checkpoint")
    torch.set_num_threads(args.threads)
    banks, kinds = load_splits(args.sets, args.split)
    try:
        rows = evaluate_sets(args.policies, banks, kinds=kinds, batch_size=args.batch,
                             config=HighwayConfig(compile=args.compile, reactive=ReactiveConfig(vehicles=args.reactive)),
                             device=args.device)
    except RuntimeError as e:  # a checkpoint that does not fit its config (load_state_dict)
        raise UserError(f"evaluate: {e}") from e
    print(markdown_table(rows), end="")
    md, csv_path = write_report(rows, args.out)
    print(f"wrote {md} and {csv_path}")
    return 0


def _watch(args: argparse.Namespace) -> int:
    from sadrl.scenarios.building import ensure_default_set
    from sadrl.scenarios.cache import load_set
    from sadrl.video import VIDEO_SUFFIXES, write_video
    from sadrl.watch import record_episodes, tile

    out = Path(args.output)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"{out}: unknown video format {out.suffix!r}; expected one of {', '.join(VIDEO_SUFFIXES)}")
    if args.policy.endswith(".pt") and not Path(args.policy).is_file():
        raise UserError(f"{args.policy}: no such checkpoint")
    folder = ensure_default_set() if args.set == "default" else Path(args.set)
    if not (folder / args.split).is_dir():
        raise UserError(f"{folder}: no split {args.split!r} with scenarios")
    bank = load_set(folder, args.split, kinds=args.kinds)
    S = bank.batch_size[0]
    picks = list(range(args.scenario, args.scenario + args.grid))
    if picks[-1] >= S:
        raise UserError(f"--scenario {args.scenario} --grid {args.grid}: {folder.name}/{args.split} has {S} scenarios "
                        f"(indices 0 to {S - 1})")
    policy = _option_policy(args.policy, bank, "watch")
    from sadrl.envs.config import HighwayConfig
    from sadrl.envs.reactive import ReactiveConfig

    episodes, ended = record_episodes(policy, bank, picks, device=args.device, every=args.every,
                                      config=HighwayConfig(reactive=ReactiveConfig(vehicles=args.reactive)))
    frames = tile(episodes, args.columns) if len(episodes) > 1 else episodes[0]
    try:
        write_video(frames, out, fps=10.0 / args.every)
    except ImportError as e:
        raise UserError(str(e)) from e
    for k, how in zip(picks, ended):
        print(f"scenario {k}: {how}")
    print(f"wrote {out} ({len(frames)} frames)")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from sadrl.plots import plot_termination_shares

    out = plot_termination_shares(args.runs, args.output, title=args.title)
    print(f"wrote {out}")
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from sadrl.experiments import SUITE, run_experiment, write_table

    for name in SUITE if args.name == "all" else [args.name]:
        results = run_experiment(name, out_root=args.out, only=args.only, overrides=args.override)
        print(Path(write_table(results, Path(args.out) / results["name"] / "table.md")).read_text(), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="sadrl", description=__doc__,
                     epilog="A user error (a missing file, a bad value) ends with one line on stderr and exit "
                            "status 1 (2 for the command line); --debug or SADRL_DEBUG=1 shows its traceback.")
    parser.add_argument("--version", action="version", version=f"sadrl {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of a user error (as SADRL_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="throughput benchmarks (figures, not tests)")
    bench_sub = bench.add_subparsers(dest="what", required=True)
    env = bench_sub.add_parser("env", help="env-steps/s of env.rollout with random controls")
    env.add_argument("--batch", type=POSITIVE, nargs="+", default=[1, 256, 4096, 16384], help="batch sizes B")
    stack = bench_sub.add_parser("stack", help="env-steps/s of the hierarchical stack: policy, pilot, shield, env")
    stack.add_argument("--batch", type=POSITIVE, nargs="+", default=[256, 4096], help="batch sizes B")
    stack.add_argument("--policy", choices=["actor", "rule"], default="actor", help="high-level policy")
    for what in (env, stack):
        what.add_argument("--vehicles", type=COUNT, default=24, help="other vehicles per scenario")
        what.add_argument("--steps", type=POSITIVE, default=None, help="rollout length per row")
        what.add_argument("--device", type=device, default="cpu", help="torch device, e.g. cpu or cuda")
        what.add_argument("--threads", type=POSITIVE, default=1, help="torch threads (default 1)")
        what.add_argument("--no-compile", action="store_true", help="run the step eagerly")
        what.add_argument("--json", default=None, help="also write the rows to this JSON file")
        what.set_defaults(func=_bench)
    ev = sub.add_parser("evaluate", help="run policies once on every scenario of sets: G and termination shares")
    ev.add_argument("policies", nargs="+", help="maintain, random, rule-based, search (the oracle: each scenario's "
                                                "solving plan), an option (e.g. change_right/maintain: always that one), "
                                                "a checkpoint .pt, or module:attribute")
    ev.add_argument("--sets", nargs="+", default=["default"], help="scenario set folders (default: the embedded set)")
    ev.add_argument("--split", default="test", help="split to evaluate (default: test)")
    ev.add_argument("--out", default="results/evaluation", help="writes OUT.md and OUT.csv")
    ev.add_argument("--batch", type=POSITIVE, default=4096, help="sub-envs run at once, rows of policies x scenarios")
    ev.add_argument("--threads", type=POSITIVE, default=1, help="torch threads (default 1: more rarely pay here)")
    ev.add_argument("--compile", action="store_true", help="compile the step (takes minutes; pays for large sets only)")
    ev.add_argument("--device", type=device, default="cpu", help="torch device, e.g. cpu or cuda")
    ev.add_argument("--reactive", type=COUNT, default=0, metavar="N",
                    help="followers that would drive into the ego switch to IDM, up to N at once per episode "
                         "(default 0: open-loop replay, as in the paper)")
    ev.set_defaults(func=_evaluate)
    exp = sub.add_parser("experiment", help="run (or continue) one of the paper's experiments, configs/experiments/NAME.yaml")
    exp.add_argument("name", help="overfitting, generalisation, seeds, ablation_no_hierarchy, a .yaml, "
                                  "or all (the four in that order, each continued where it stopped)")
    exp.add_argument("--out", default="results/experiments", help="results root (default: results/experiments)")
    exp.add_argument("--only", nargs="+", default=None, help="run only these labels")
    exp.add_argument("--override", nargs="+", default=None, metavar="KEY=VALUE",
                     help="trainer config overrides added to every run's, e.g. device=cuda")
    exp.set_defaults(func=_experiment)
    watch = sub.add_parser("watch", help="play a policy on scenarios of a set and write the episode as a video")
    watch.add_argument("policy", help="maintain, random, rule-based, untrained, a checkpoint .pt, or module:attribute")
    watch.add_argument("--set", default="default", help="a scenario set folder (default: the embedded set)")
    watch.add_argument("--split", default="test", help="split (default: test)")
    watch.add_argument("--kinds", nargs="+", default=None, help="only these scenario types of the set, e.g. cutout")
    watch.add_argument("--scenario", type=COUNT, default=0, help="index of the scenario in the split (default 0)")
    watch.add_argument("--grid", type=POSITIVE, default=1, help="tile this many scenarios from --scenario on")
    watch.add_argument("--columns", type=POSITIVE, default=None, help="columns of the grid (default: 1 up to 3, else 2)")
    watch.add_argument("--every", type=POSITIVE, default=1, help="keep every k-th frame (smaller files)")
    watch.add_argument("--device", type=device, default="cpu", help="torch device, e.g. cpu or cuda")
    watch.add_argument("--reactive", type=COUNT, default=0, metavar="N",
                       help="followers that would drive into the ego switch to IDM, up to N at once (default 0: replay)")
    watch.add_argument("-o", "--output", required=True, help="the video to write: .gif, or .mp4 (needs moviepy)")
    watch.set_defaults(func=_watch)
    plot = sub.add_parser("plot", help="training curves of CSV runs: termination shares per seed and over seeds")
    plot.add_argument("runs", nargs="+", help="run folders (logger.backend=csv), grouped by the name before __seed")
    plot.add_argument("-o", "--output", required=True, help="the PNG to write")
    plot.add_argument("--title", default=None)
    plot.set_defaults(func=_plot)
    scen = sub.add_parser("scenarios", help="scenario files")
    scen_sub = scen.add_subparsers(dest="what", required=True)
    inspect = scen_sub.add_parser("inspect", help="one summary line per CommonRoad file; exit 1 if any fails")
    inspect.add_argument("files", nargs="+", help="CommonRoad XML files (.xml or .xml.gz)")
    inspect.set_defaults(func=_inspect)
    build = scen_sub.add_parser("build", help="generate or extract a scenario set with train/test splits")
    build.add_argument("name", help="A, B, cutout, synthetic (all three), naturalistic, default, or a name for --from")
    build.add_argument("--from", dest="from_dir", default=None, help="extract real-road scenarios from the "
                       "CommonRoad recordings (.xml, .xml.gz) in this folder (split by recording)")
    build.add_argument("--out", default=None, help="the set's folder (default: NAME)")
    build.add_argument("--train", type=COUNT, default=None, help="train scenarios per type (paper: 1000)")
    build.add_argument("--test", type=COUNT, default=None, help="test scenarios per type (paper: 200)")
    build.add_argument("--test-share", type=share, default=0.15, help="share of recordings for test (--from)")
    build.add_argument("--strict", action="store_true",
                       help="--from: stop at a recording that does not read (default: skip it, naming it on stderr "
                            "and in the manifest)")
    build.add_argument("--max-speed-change", type=float, default=None,
                       help="--from: only egos whose recorded speed varies by at most this many m/s (free flow)")
    build.add_argument("--seed", type=int, default=0)
    build.add_argument("--easy-share", type=share, default=0.0,
                       help="a set with easy scenarios (WES): this share of each critical type solved by maintain")
    build.add_argument("--workers", type=POSITIVE, default=None,
                       help="processes building the (split, type) parts side by side (default: one per core)")
    build.add_argument("--overwrite", action="store_true", help="replace an existing set")
    build.set_defaults(func=_build)
    export = scen_sub.add_parser("export", help="plain CommonRoad XML copies of a set's scenarios (stored as .xml.gz)")
    export.add_argument("folder", help="the set's folder")
    export.add_argument("--out", required=True, help="a new or empty folder: SPLIT/KIND/NAME.xml, and the manifest")
    export.add_argument("--split", choices=["train", "test", "all"], default="all", help="which split (default: all)")
    export.set_defaults(func=_export)
    render = scen_sub.add_parser("render", help="draw a CommonRoad scenario as PNG, or replay it as a video")
    render.add_argument("file", help="a CommonRoad XML file (.xml or .xml.gz)")
    render.add_argument("-o", "--output", required=True, help="the PNG to write (with --video: .gif or .mp4)")
    render.add_argument("--at", type=float, default=0.0, help="draw the other vehicles at this time [s] (default 0)")
    render.add_argument("--video", action="store_true", help="the whole scenario replayed, the ego driven by --policy")
    render.add_argument("--policy", default="maintain", help="--video: the ego's policy (as for sadrl watch)")
    render.set_defaults(func=_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); the exit status.

    A user error (:mod:`sadrl.errors`) ends with one line ``sadrl: MESSAGE`` on stderr and status 1,
    a command line that does not parse with status 2; ``--debug`` or ``SADRL_DEBUG=1`` re-raises.
    """
    try:
        args = build_parser().parse_args(argv)
    except UsageError as e:
        return report(e)
    return run_main(args.func, args, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
