"""The ``arbiter`` command: simulate, compare, sweep, write or check reports.

Bad arguments and bad input files print one line and exit with code 2; a failed ``--check``
lists what moved and exits with code 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.harness import OneLineParser, Progress

__all__ = ["main"]


def _report_modules() -> dict[str, str]:
    from analysis import REPORTS

    return dict(REPORTS)


def _cmd_report(args: argparse.Namespace, rest: list[str]) -> int:
    modules = _report_modules()
    names = list(modules) if args.name == "all" else [args.name]
    if args.name != "all" and args.name not in modules:
        print(
            f"arbiter report: error: report must be one of {', '.join(modules)} or all, "
            f"got {args.name!r}",
            file=sys.stderr,
        )
        return 2
    worst = 0
    for name in names:
        module = importlib.import_module(modules[name])
        worst = max(worst, int(module.main(rest)))
    return worst


def _cmd_simulate(args: argparse.Namespace) -> int:
    from toolbox.avoidance import make_filter
    from toolbox.controllers import make_controller
    from toolbox.metrics import min_clearance, path_length
    from toolbox.params import LidarParams, SimParams
    from toolbox.plotting import plot_run
    from toolbox.reporting import FIGURE_DPI, FIGURE_METADATA
    from toolbox.simulate import simulate
    from toolbox.world import load_scenario

    if args.animate is not None and args.animate.suffix.lower() not in (".gif", ".mp4"):
        print(
            "arbiter simulate: error: --animate must end in .gif or .mp4, "
            f"got {str(args.animate)!r}",
            file=sys.stderr,
        )
        return 2
    scenario = load_scenario(args.scenario, seed=args.seed)
    lidar = LidarParams(noise_std=args.noise)
    result = simulate(
        scenario,
        make_controller(args.controller),
        make_filter(args.filter),
        lidar=lidar,
        sim=SimParams(),
    )
    lengths, gaps = path_length(result), min_clearance(result)
    for i in range(result.n):
        gap = "inf" if np.isinf(gaps[i]) else f"{gaps[i]:.3f} m"
        print(
            f"{result.scenario_names[i]} {result.controller}/{result.filter}: "
            f"{result.outcome[i]} at t = {result.end_time[i]:.2f} s, "
            f"path {lengths[i]:.2f} m, min clearance {gap}"
        )
    if args.out is not None:
        out: Path = args.out
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {
            "t": result.t,
            "states": result.states,
            "targets": result.targets,
            "commands_raw": result.commands_raw,
            "commands_filtered": result.commands_filtered,
            "commands": result.commands,
            "target_index": result.target_index,
            "scan_ticks": result.scan_ticks,
            "outcome": result.outcome,
            "end_tick": result.end_tick,
            "obstacles": result.obstacles,
            "goals": result.goals,
        }
        if result.scans is not None:
            arrays["scans"] = result.scans
        arrays |= {f"controller_memory.{k}": v for k, v in result.controller_memory.items()}
        arrays |= {f"filter_memory.{k}": v for k, v in result.filter_memory.items()}
        stem = f"{scenario.name}_{result.controller}_{result.filter}"
        np.savez_compressed(out / f"{stem}.npz", **arrays)
        fig = plot_run(result)
        fig.savefig(out / f"{stem}.png", dpi=FIGURE_DPI, metadata=FIGURE_METADATA)
        print(f"wrote {out / stem}.npz and {out / stem}.png")
    if args.animate is not None:
        from toolbox.plotting.animation import frame_ticks, save_animation

        stride = 5
        bar = Progress(len(frame_ticks(result, stride)), label="animate")
        frames = save_animation(result, args.animate, scenario.path, stride=stride, progress=bar)
        print(f"wrote {args.animate} ({frames} frames)")
    return 0


def _csv(text: str, allowed: Sequence[str], option: str) -> list[str]:
    items = [item.strip() for item in text.split(",") if item.strip()]
    bad = [item for item in items if item not in allowed]
    if not items or bad:
        raise ValueError(
            f"{option} must be a comma-separated list of {', '.join(allowed)}, got {text!r}"
        )
    if len(set(items)) != len(items):
        raise ValueError(f"{option} lists a name twice: {text!r}")
    return items


def _cmd_compare(args: argparse.Namespace) -> int:
    from toolbox.avoidance import FILTERS
    from toolbox.compare import clutter_worlds, compare, format_table
    from toolbox.controllers import CONTROLLERS
    from toolbox.params import LidarParams, SimParams
    from toolbox.world import load_scenario

    controllers = _csv(args.controllers, list(CONTROLLERS), "--controllers")
    filters = _csv(args.filters, list(FILTERS), "--filters")
    lidar = LidarParams(noise_std=args.noise)
    if args.seeds is None:
        worlds = [load_scenario(args.scenario)]
    else:
        if args.seeds < 1 or args.first_seed < 0:
            raise ValueError(
                f"--seeds must be >= 1 and --first-seed >= 0, got {args.seeds} and "
                f"{args.first_seed}"
            )
        worlds = clutter_worlds(range(args.first_seed, args.first_seed + args.seeds), args.scenario)
        generated = worlds[0].name != worlds[-1].name or len(worlds) == 1
        if not generated and lidar.noise_std == 0:
            print(
                f"arbiter compare: note: {args.scenario!r} is a fixed world and --noise is off, "
                "so every seed repeats the same run",
                file=sys.stderr,
            )
    progress = Progress(len(controllers) * len(filters), label="compare")
    comparison = compare(
        worlds,
        controllers,
        filters,
        lidar=lidar,
        sim=SimParams(record_scans=False, clamp_before_filter=args.pre_clamp),
        keep_results=False,
        progress=progress,
    )
    print(format_table(comparison))
    return 0


def _gain_grid(texts: Sequence[str]) -> list[dict[str, float]]:
    """``NAME=V1,V2 ...`` options to the list of gain sets of their Cartesian product."""
    axes: list[tuple[str, list[float]]] = []
    for text in texts:
        name, sep, values = text.partition("=")
        try:
            numbers = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            numbers = []
        if not sep or not name.strip() or not numbers:
            raise ValueError(f"--gain must look like NAME=V1,V2,..., got {text!r}")
        axes.append((name.strip(), numbers))
    grid: list[dict[str, float]] = [{}]
    for name, numbers in axes:
        grid = [{**g, name: v} for g in grid for v in numbers]
    return grid


def _cmd_sweep(args: argparse.Namespace) -> int:
    import itertools
    import os
    import tempfile

    from toolbox.avoidance import FILTERS
    from toolbox.controllers import CONTROLLERS
    from toolbox.sweep import RunSpec, sweep

    controllers = _csv(args.controllers, list(CONTROLLERS), "--controllers")
    filters = _csv(args.filters, list(FILTERS), "--filters")
    if args.seeds is not None and (args.seeds < 1 or args.first_seed < 0):
        raise ValueError(
            f"--seeds must be >= 1 and --first-seed >= 0, got {args.seeds} and {args.first_seed}"
        )
    seeds: list[int | None] = (
        [None] if args.seeds is None else list(range(args.first_seed, args.first_seed + args.seeds))
    )
    lidar = {"noise_std": args.noise} if args.noise else {}
    specs = [
        RunSpec(args.scenario, ctrl, gains=gains, filter=filt, seed=seed, lidar=lidar)
        for ctrl, filt in itertools.product(controllers, filters)
        for gains in _gain_grid(args.gain or [])
        for seed in seeds
    ]
    if args.out is not None and args.out.is_dir():
        raise ValueError(f"--out must be a file path, got the folder {str(args.out)!r}")
    bar = Progress(len(specs), label=f"sweep ({len(specs)} runs)")
    result = sweep(
        specs,
        seed=args.seed,
        workers=args.workers,
        dask=args.dask,
        batch_size=args.batch_size,
        progress=bar,
    )
    outcomes: dict[tuple[str, str], dict[str, int]] = {}
    for spec, outcome in zip(result.specs, result.metrics["outcome"], strict=True):
        counts = outcomes.setdefault((spec.controller, spec.filter), {})
        counts[str(outcome)] = counts.get(str(outcome), 0) + 1
    names = ("goal", "collision", "stalled", "timeout")
    print(f"{'controller':10s} {'filter':12s} " + " ".join(f"{n:>9s}" for n in names))
    for (ctrl, filt), counts in outcomes.items():
        print(f"{ctrl:10s} {filt:12s} " + " ".join(f"{counts.get(n, 0):9d}" for n in names))
    print(f"{result.n} runs in {result.seconds:.1f} s ({result.executor})")
    if args.out is not None:
        out: Path = args.out
        out.parent.mkdir(parents=True, exist_ok=True)
        # Written beside the target and renamed into place: a failed run leaves nothing half.
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as stream:
                stream.write(result.to_csv())
            os.replace(tmp, out)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        print(f"wrote {out} (one row per run, every metric)")
    return 0


def _parser() -> argparse.ArgumentParser:
    from toolbox.avoidance import FILTERS
    from toolbox.controllers import CONTROLLERS
    from toolbox.world import scenario_names

    parser = OneLineParser(
        prog="arbiter",
        description="Analysis toolbox for the controllers of a differential-drive robot: "
        "closed-loop simulation with LiDAR and obstacle avoidance, comparison, stability and "
        "Bode reports. Every subcommand has its own --help.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True

    sim = sub.add_parser(
        "simulate",
        help="run one controller on one scenario and print its outcome",
        description="Run the closed loop of SPEC §7 (controller → filter → clamp → RK4 at 50 Hz, "
        "LiDAR at 10 Hz) and print one line per robot: outcome, time, path length, minimum "
        "clearance between the robot disc and any obstacle.",
    )
    sim.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a scenario TOML file",
    )
    sim.add_argument(
        "--controller",
        required=True,
        choices=list(CONTROLLERS),
        help="p: proportional; pid: PID with anti-windup; pp: pure pursuit; sm: TURN/DRIVE "
        "state machine (SPEC §3); mpc: model-predictive tracking with OSQP (SPEC §6); default "
        "gains",
    )
    sim.add_argument(
        "--filter",
        default="none",
        choices=list(FILTERS),
        help="obstacle-avoidance filter between controller and clamp (default: %(default)s)",
    )
    sim.add_argument(
        "--seed",
        type=int,
        default=None,
        help="override the scenario's seed (for clutter it picks the world; it also seeds the "
        "LiDAR noise)",
    )
    sim.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="STD",
        help="Gaussian LiDAR range noise, standard deviation in m (default: off)",
    )
    sim.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the run's arrays (.npz) and a figure of world, path and final scan (.png)",
    )
    sim.add_argument(
        "--animate",
        type=Path,
        default=None,
        metavar="FILE",
        help="write an animation of the run: FILE.gif (always) or FILE.mp4 (with ffmpeg); the "
        "robot and its heading, the rays of the held scan, the obstacles, the zones r_crit "
        "and r_warn about the robot, the path so far, the goal and the target; one frame per "
        "scan (every 5 ticks), in real time",
    )

    cmp_ = sub.add_parser(
        "compare",
        help="run controllers × avoidance filters on a scenario or many seeded worlds; print "
        "the table",
        description="Run every chosen controller with every chosen obstacle-avoidance filter "
        "(SPEC §4) on the same world(s), each combination as one batch, and print a table. One "
        "world: outcome, time to goal, path length and its ratio to the straight line, minimum "
        "clearance, mean and peak jerk and angular acceleration, control effort, the share of "
        "ticks the filter changed the command, and wall time per tick. With --seeds N: N "
        "seeded worlds (for clutter, N random worlds), outcome rates and medians [interquartile "
        "range]. A progress bar on stderr shows the sweep when stderr is a terminal.",
    )
    cmp_.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        metavar="LIST",
        help=f"comma-separated controllers among {', '.join(CONTROLLERS)} (default: all)",
    )
    cmp_.add_argument(
        "--filters",
        default=",".join(FILTERS),
        metavar="LIST",
        help=f"comma-separated filters among {', '.join(FILTERS)} (default: all)",
    )
    cmp_.add_argument(
        "--scenario",
        default="clutter",
        metavar="NAME|FILE",
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a scenario TOML file "
        "(default: %(default)s)",
    )
    cmp_.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help="run N seeded variants of the scenario as one batch per combination (for clutter "
        "each seed is a new random world; for a fixed world the seed only drives --noise) and "
        "print rates and medians; default: the scenario's own seed, one run per combination",
    )
    cmp_.add_argument(
        "--first-seed",
        type=int,
        default=0,
        metavar="S",
        help="first seed of --seeds: seeds S .. S+N-1 (default: %(default)s)",
    )
    cmp_.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="STD",
        help="Gaussian LiDAR range noise, standard deviation in m (default: off)",
    )
    cmp_.add_argument(
        "--pre-clamp",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="clamp each controller output to the robot's limits before the filter sees it, as "
        "SPEC §2 says of every controller output (default: on); --no-pre-clamp hands the "
        "filter the raw controller output",
    )

    swp = sub.add_parser(
        "sweep",
        help="run a grid of gains × controllers × filters × seeded worlds on processes or Dask",
        description="Run every combination of the chosen controllers, filters, gain values "
        "(--gain, a Cartesian grid) and world seeds as plain run specifications, in batches, "
        "in this process, on a local process pool (--workers N) or on a Dask cluster (--dask "
        "ADDRESS, or --dask local for a LocalCluster of --workers processes). Every executor "
        "gives the same metrics, bit for bit; each run's LiDAR noise is its own child of "
        "SeedSequence(--seed). Prints outcome counts per combination; --out writes every "
        "run's metrics as CSV. A progress bar on stderr shows the sweep when stderr is a "
        "terminal.",
    )
    swp.add_argument(
        "--scenario",
        default="clutter",
        metavar="NAME|FILE",
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a scenario TOML file "
        "(default: %(default)s)",
    )
    swp.add_argument(
        "--controllers",
        default="pid",
        metavar="LIST",
        help=f"comma-separated controllers among {', '.join(CONTROLLERS)} (default: %(default)s)",
    )
    swp.add_argument(
        "--filters",
        default="none",
        metavar="LIST",
        help=f"comma-separated filters among {', '.join(FILTERS)} (default: %(default)s)",
    )
    swp.add_argument(
        "--gain",
        action="append",
        metavar="NAME=V1,V2,...",
        help="a gain (a field of the controller's parameters, e.g. kp_lin) and its values; "
        "repeat for a grid; default: SPEC's gains",
    )
    swp.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help="N world seeds (for clutter, N random worlds); default: the scenario's own",
    )
    swp.add_argument(
        "--first-seed",
        type=int,
        default=0,
        metavar="S",
        help="first world seed: S .. S+N-1 (default: %(default)s)",
    )
    swp.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="STD",
        help="Gaussian LiDAR range noise, standard deviation in m (default: off)",
    )
    swp.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="ROOT",
        help="root of the noise streams, numpy.random.SeedSequence(ROOT) (default: %(default)s)",
    )
    swp.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="processes: a local pool, or the size of --dask local (default: %(default)s)",
    )
    swp.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (tcp://host:8786), or 'local' to start a "
        "LocalCluster of --workers processes",
    )
    swp.add_argument(
        "--batch-size",
        type=int,
        default=256,
        metavar="B",
        help="most runs stepped together in one batch (default: %(default)s)",
    )
    swp.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.csv",
        help="write one CSV row per run: its label and every metric",
    )

    rep = sub.add_parser(
        "report",
        help="regenerate a report in reports/, or --check it against the committed one",
        description="Regenerate reports/NAME/ (report.md, numbers.json, manifest.json, figures, "
        "and timing.md where the report measures wall time), written to a temporary folder and "
        "swapped into place. With --check, regenerate in memory and compare numbers.json, "
        "report.md and the other text files with the committed ones (manifest.json and "
        "timing.md are not compared). Options after NAME go to the report's driver: `arbiter "
        "report NAME --help` lists them.",
        add_help=True,
    )
    rep.add_argument(
        "name", metavar="NAME", help="one of: " + ", ".join(_report_modules()) + ", all"
    )

    sub.add_parser("scenarios", help="list the shipped scenarios")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``arbiter`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments; ``sys.argv[1:]`` when omitted.

    Returns
    -------
    int
        Exit code: 0 success, 1 failed check, 2 bad input.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    # `arbiter report NAME ...`: everything after NAME belongs to the driver.
    if argv[:1] == ["report"] and len(argv) >= 2 and not argv[1].startswith("-"):
        args, rest = parser.parse_args(argv[:2]), argv[2:]
    else:
        args, rest = parser.parse_args(argv), []
    try:
        if args.command == "report":
            return _cmd_report(args, rest)
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "scenarios":
            from toolbox.world import load_scenario, scenario_names

            for name in scenario_names():
                print(f"{name:16s} {load_scenario(name).description}")
            return 0
    except ValueError as exc:
        print(f"arbiter {args.command}: error: {exc}", file=sys.stderr)
        return 2
    parser.error(f"unknown command {args.command!r}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
