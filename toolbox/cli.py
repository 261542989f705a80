"""The ``arbiter`` command: simulate, compare, sweep, rerun, write or check reports.

One boundary policy for every subcommand: a user error (a bad argument, a missing,
unreadable or invalid scenario file, an ``--out`` that is a file or cannot be written, a
full disk, a run estimated beyond the memory or time limit) prints one line, ``arbiter CMD:
error: ...``, and exits with code 2; an interrupt (Ctrl-C) prints ``arbiter: interrupted``
and exits with code 130; a failed ``--check`` or a rerun that does not reproduce lists what
moved and exits with code 1. A traceback means a bug. Every file the command writes is
written beside its target and renamed into place, so a failure never leaves half a file.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import os
import signal
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.files import write_atomically
from toolbox.harness import OneLineParser, Progress

__all__ = ["main"]

#: Estimated runs longer than this get a note on stderr before they start [s]: a run of
#: one scenario has no progress bar of its own, so the note says it is working.
_NOTE_SECONDS = 10.0
#: Worlds from which ``compare --seeds`` shows the making of the worlds as progress (half
#: a millisecond each: a second's worth).
_WORLDS_PROGRESS = 2000


def _writable_folder(folder: Path, option: str) -> None:
    """Make ``folder`` (and its parents) and check a file can be made in it, before a run.

    A run may take minutes; an ``--out`` it cannot write should fail before it, not after.
    """
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option} must be a folder, got the file {str(folder)!r}")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ValueError(
            f"{option} {str(folder)!r} is not a folder this user can write in: "
            f"{exc.strerror or exc}"
        ) from None


def _writable_file(path: Path, option: str) -> None:
    """Check that the file ``path`` can be written (its folder made), before a run."""
    if path.is_dir():
        raise ValueError(f"{option} must be a file path, got the folder {str(path)!r}")
    _writable_folder(path.parent, f"{option}'s folder")


def _add_budget_arguments(parser: argparse.ArgumentParser) -> None:
    """The limits of :mod:`toolbox.budget` as options."""
    parser.add_argument(
        "--max-memory",
        type=_positive_float(),
        default=None,
        metavar="GIB",
        help="refuse a run whose logs are estimated above GIB GiB (default: 4, or half the "
        "available memory if less)",
    )
    parser.add_argument(
        "--max-time",
        type=_positive_float(),
        default=120.0,
        metavar="MIN",
        help="refuse a run estimated (as if every robot ran to its time limit) above MIN "
        "minutes (default: %(default)g)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="run whatever the estimate (the estimate is still printed for a long run)",
    )


def _positive_float() -> Callable[[str], float]:
    # An argparse type: argparse names the option in its message ("argument --max-time: ...").
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value > 0:  # NaN fails too
            raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
        return value

    return parse


def _integer_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
        return value

    return parse


def _within_budget(args: argparse.Namespace, budget: Any, what: str) -> None:
    """Refuse a run beyond the limits (one line, exit 2); note a long one on stderr."""
    from toolbox.budget import BudgetError, check_budget

    if not args.force:
        try:
            check_budget(
                budget,
                max_bytes=None if args.max_memory is None else args.max_memory * 2**30,
                max_seconds=args.max_time * 60.0,
                what=what,
            )
        except BudgetError as exc:
            raise ValueError(
                f"{exc}; raise the limits with --max-memory GIB and --max-time MIN, or pass --force"
            ) from None
    if budget.seconds > _NOTE_SECONDS:
        print(f"arbiter {args.command}: note: {what} needs {budget}", file=sys.stderr)


def _report_modules() -> dict[str, str]:
    from analysis import REPORTS

    return dict(REPORTS)


def _cmd_report(args: argparse.Namespace, rest: list[str]) -> int:
    modules = _report_modules()
    # A report is named as `arbiter report all` lists it or as its folder in reports/ (a
    # driver module's name): figure-eight and figure_eight are one report.
    folders = {m.rsplit(".", 1)[-1]: name for name, m in modules.items()}
    args.name = folders.get(args.name, args.name)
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


def _add_robot_argument(parser: argparse.ArgumentParser) -> None:
    """``--robot FILE``: a user's robot (SPEC §10) instead of SPEC's."""
    parser.add_argument(
        "--robot",
        type=Path,
        default=None,
        metavar="FILE",
        help="simulate the robot of a robot TOML instead of SPEC's: a [robot] table of "
        "RobotParams fields (k_act, beta_lin, beta_ang, v_max, omega_max, wheel_base, "
        "robot_radius, goal_tolerance; a field left out keeps SPEC's value), as "
        "RobotParams.to_toml writes it; the controllers and filters that use a robot (mpc, "
        "qp, dwa_classic) are built for it",
    )


def _robot(args: argparse.Namespace) -> Any:
    """The robot of ``--robot FILE`` (a ValueError naming the file on a bad one), or None."""
    if args.robot is None:
        return None
    from toolbox.params import RobotParams

    return RobotParams.from_toml(args.robot)


def _add_gains_argument(parser: argparse.ArgumentParser, several: bool) -> None:
    """``--gains FILE``: a gain file (``arbiter tune --out``) instead of SPEC's gains."""
    parser.add_argument(
        "--gains",
        type=Path,
        default=None,
        metavar="FILE",
        help="gains from a gain file instead of SPEC's: a table named after the controller "
        "([pid] with kp_lin = ..., a field left out keeps SPEC's value), as `arbiter tune "
        "--out` writes it"
        + (
            "; each controller listed takes its own table, and one at least must have one"
            if several
            else ""
        ),
    )


def _gains(args: argparse.Namespace, controllers: Sequence[str]) -> dict[str, Any]:
    """The gain sets of ``--gains FILE`` by controller (only those with a table), or none.

    A ValueError naming the file, the key, the value and what is allowed on a bad file; and
    where no listed controller has a table in it.
    """
    if args.gains is None:
        return {}
    from toolbox.tune import read_gains

    if len(controllers) == 1:  # its table must be there: read_gains says so if not
        return {controllers[0]: read_gains(args.gains, controllers[0])}
    out: dict[str, Any] = {}
    for name in controllers:
        try:
            out[name] = read_gains(args.gains, name)
        except ValueError as exc:
            if f"no table [{name}]" not in str(exc):
                raise
    if not out:
        raise ValueError(
            f"gain file {str(args.gains)!r} has no table for any of the controllers "
            f"{', '.join(controllers)}"
        )
    return out


def _add_fault_arguments(parser: argparse.ArgumentParser) -> None:
    """The sensor faults of SPEC §8 as options (toolbox.params.FaultParams)."""
    group = parser.add_argument_group(
        "sensor faults (SPEC §8)",
        "injected between the LiDAR and the filter, drawn from each world's seed; a filter "
        "reads a NaN or out-of-limits range as an obstacle, and a scan older than 0.3 s "
        "stops the robot",
    )
    for flag, what in (
        ("--dropout", "share of rays that return nothing (read range_max)"),
        ("--nan", "share of rays that read NaN"),
        ("--spurious", "share of rays that read a short random range"),
    ):
        group.add_argument(
            flag, type=float, default=0.0, metavar="SHARE", help=f"{what} (default: 0)"
        )
    group.add_argument(
        "--frozen-after",
        type=float,
        default=None,
        metavar="T",
        help="the scan stops updating at T seconds (default: never)",
    )
    group.add_argument(
        "--delay",
        type=int,
        default=0,
        metavar="K",
        help="each scan reaches the filter K scan periods late (default: 0)",
    )


def _faults(args: argparse.Namespace) -> Any:
    from toolbox.params import FaultParams

    return FaultParams(
        dropout=args.dropout,
        nan=args.nan,
        spurious=args.spurious,
        frozen_after=args.frozen_after,
        delay=args.delay,
    )


def _cmd_simulate(args: argparse.Namespace) -> int:
    from toolbox.avoidance import make_filter
    from toolbox.budget import estimate_simulate
    from toolbox.controllers import make_controller
    from toolbox.metrics import min_clearance, path_length
    from toolbox.params import LidarParams, SimParams
    from toolbox.runfile import META_KEY, run_arrays, run_meta
    from toolbox.simulate import simulate
    from toolbox.world import load_scenario

    if args.animate is not None and args.animate.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"--animate must end in .gif or .mp4, got {str(args.animate)!r}")
    if args.animate is not None and args.animate.suffix.lower() == ".mp4":
        from matplotlib.animation import writers

        # Before the run, not after it: an .mp4 needs ffmpeg.
        if not writers.is_available("ffmpeg"):
            raise ValueError(
                f"--animate {str(args.animate)!r}: an .mp4 needs ffmpeg on the PATH; "
                "write a .gif instead"
            )
    if args.html is not None and args.html.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"--html must end in .html or .htm, got {str(args.html)!r}")
    robot = _robot(args)
    scenario = load_scenario(args.scenario, seed=args.seed)
    lidar = LidarParams(noise_std=args.noise)
    sim = SimParams()
    faults = _faults(args)
    gains = _gains(args, [args.controller]).get(args.controller)
    controller = make_controller(args.controller, gains, robot=robot)
    avoidance = make_filter(args.filter, robot=robot)
    _within_budget(
        args,
        estimate_simulate(scenario, controller, avoidance, lidar=lidar, sim=sim),
        f"simulating {scenario.name} to t_max = {scenario.t_max:g} s",
    )
    if args.out is not None:
        _writable_folder(args.out, "--out")
    if args.animate is not None:
        _writable_folder(args.animate.parent, "--animate's folder")
    if args.html is not None:
        _writable_folder(args.html.parent, "--html's folder")
    result = simulate(
        scenario, controller, avoidance, robot=robot, lidar=lidar, sim=sim, faults=faults
    )
    lengths, gaps = path_length(result), min_clearance(result)
    for i in range(result.n):
        gap = "inf" if np.isinf(gaps[i]) else f"{gaps[i]:.3f} m"
        who = result.scenario_names[i]
        if result.fleet is not None:  # a world of several robots: which one
            who += f" robot {i - int(np.argmax(result.fleet == result.fleet[i]))}"
        print(
            f"{who} {result.controller}/{result.filter}: "
            f"{result.outcome[i]} at t = {result.end_time[i]:.2f} s, "
            f"path {lengths[i]:.2f} m, min clearance {gap}"
        )
    if args.out is not None:
        from toolbox.plotting import plot_run
        from toolbox.reporting import FIGURE_DPI, FIGURE_METADATA

        out: Path = args.out
        arrays: dict[str, Any] = run_arrays(result)
        # The record that rebuilds the run (`arbiter rerun`), as a string array: the file
        # loads without pickle.
        meta = run_meta(
            scenario,
            controller,
            avoidance,
            robot=robot,
            lidar=lidar,
            sim=sim,
            faults=faults,
            result=result,
            source=str(args.scenario),
        )
        arrays[META_KEY] = np.array(json.dumps(meta, sort_keys=True))
        stem = f"{scenario.name}_{result.controller}_{result.filter}"
        write_atomically(out / f"{stem}.npz", lambda f: np.savez_compressed(f, **arrays))
        fig = plot_run(result)
        write_atomically(
            out / f"{stem}.png",
            lambda f: fig.savefig(f, format="png", dpi=FIGURE_DPI, metadata=FIGURE_METADATA),
        )
        print(f"wrote {out / stem}.npz and {out / stem}.png")
    if args.animate is not None:
        from toolbox.plotting.animation import frame_ticks, save_animation

        stride = 5
        bar = Progress(len(frame_ticks(result, stride)), label="animate")
        try:  # written beside the target and renamed by save_animation itself
            frames = save_animation(
                result, args.animate, scenario.path, stride=stride, progress=bar
            )
        except OSError as exc:
            raise ValueError(f"cannot write {args.animate}: {exc.strerror or exc}") from exc
        print(f"wrote {args.animate} ({frames} frames)")
    if args.html is not None:
        from toolbox.replay import embedded_data, replay_html

        # The zones the filter works with, where it has them; SPEC's otherwise.
        zones = getattr(getattr(avoidance, "params", None), "zones", None)
        page = replay_html(result, path=scenario.path, zones=zones).encode("utf-8")
        write_atomically(args.html, lambda f: f.write(page))
        n_frames = len(embedded_data(page.decode("utf-8"))["frame_ticks"])
        print(f"wrote {args.html} ({n_frames} frames, {len(page) / 1e6:.2f} MB)")
    return 0


def _cmd_rerun(args: argparse.Namespace) -> int:
    import zipfile
    import zlib

    from toolbox.budget import estimate_simulate
    from toolbox.runfile import META_KEY, differing, rebuild, run_arrays, toolbox_version

    path: Path = args.file
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError("it holds one array, not the arrays of a run")
        with loaded as npz:
            recorded = {key: npz[key] for key in npz.files}
    except FileNotFoundError:
        raise ValueError(f"{str(path)!r} does not exist") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        # A file that cannot be read as a run is the user's input (exit 2), not a difference.
        raise ValueError(f"{str(path)!r} is not a run file (.npz): {_one_line(exc)}") from None
    if META_KEY not in recorded:
        raise ValueError(
            f"{str(path)!r} holds no {META_KEY} record of its run (files of `arbiter simulate "
            "--out` have one)"
        )
    try:
        meta = json.loads(str(recorded[META_KEY][()]))
    except (ValueError, IndexError, RecursionError) as exc:
        raise ValueError(f"{str(path)!r}: the {META_KEY} record is not JSON: {exc}") from None
    try:
        run = rebuild(meta)
    except (KeyError, TypeError, AttributeError, IndexError, RecursionError) as exc:
        # A hand-edited record: say what is wrong with it, in one line.
        raise ValueError(
            f"{str(path)!r}: the {META_KEY} record does not describe a run "
            f"({type(exc).__name__}: {_one_line(exc)})"
        ) from None
    if run.version != toolbox_version():
        print(
            f"arbiter rerun: warning: {path} was written by arbiter-toolbox {run.version}, "
            f"this is {toolbox_version()}; a difference may be the versions'",
            file=sys.stderr,
        )
    _within_budget(
        args,
        estimate_simulate(
            run.scenario, run.controller, run.avoidance, lidar=run.lidar, sim=run.sim
        ),
        f"rerunning {run.scenario.name} to t_max = {run.scenario.t_max:g} s",
    )
    differ, skipped = differing(recorded, run_arrays(run.run()))
    compared = len(recorded) - 1 - len(skipped)  # less the record itself
    if differ:
        print(
            f"{path}: {len(differ)} of {compared} arrays differ from the rerun: "
            f"{', '.join(differ)}",
            file=sys.stderr,
        )
        return 1
    note = f"; not compared, being wall time: {', '.join(skipped)}" if skipped else ""
    print(f"{path}: reproduced bit for bit ({compared} arrays{note})")
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from toolbox.serve import LiveSession, is_loopback, serve

    if not is_loopback(args.host) and not args.allow_remote:
        raise ValueError(
            f"--host {args.host!r} is not a loopback address: anyone who can reach it could "
            "drive the session and write files in --out; add --allow-remote to mean it"
        )
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in [0, 65535], got {args.port}")
    _writable_folder(args.out, "--out")
    session = LiveSession(args.scenario, args.controller, args.filter, args.out)

    def announce(url: str) -> None:
        print(url, flush=True)  # the first line on stdout: the tests and scripts read it
        print(f"serving the live page at {url} (Ctrl-C stops)", file=sys.stderr, flush=True)

    import signal

    # Stopped by Ctrl-C or SIGTERM, once every connection is closed: as any command is.
    if serve(session, args.host, args.port, announce) == signal.SIGTERM:
        print("arbiter: terminated", file=sys.stderr)
        return 143
    print("arbiter: interrupted", file=sys.stderr)
    return 130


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
    robot = _robot(args)
    lidar = LidarParams(noise_std=args.noise)
    sim = SimParams(record_scans=False, clamp_before_filter=args.pre_clamp)
    faults = _faults(args)
    if args.seeds is not None and (args.seeds < 1 or args.first_seed < 0):
        raise ValueError(
            f"--seeds must be >= 1 and --first-seed >= 0, got {args.seeds} and {args.first_seed}"
        )
    first = load_scenario(args.scenario, seed=None if args.seeds is None else args.first_seed)
    n = 1 if args.seeds is None else args.seeds
    # Estimated before the worlds are made: a seed picks a world, never its time limit, so
    # n copies of the first cost what the n worlds will (making 100 000 takes a minute).
    # From the count, as estimate_compare counts them: `--seeds 1000000000` must not make
    # a list of a billion copies first.
    from toolbox.budget import estimate_batch, total

    _within_budget(
        args,
        total(
            estimate_batch(
                n, first.t_max, c, f, lidar=lidar, sim=sim, n_obstacles=len(first.obstacles)
            )
            for c in controllers
            for f in filters
        ),
        f"comparing {len(controllers) * len(filters)} combinations on {n} world(s)",
    )
    if args.seeds is None:
        worlds = [first]
    else:
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        making = Progress(n, label="worlds") if n >= _WORLDS_PROGRESS else None
        worlds = clutter_worlds(seeds, args.scenario, progress=making)
        generated = worlds[0].name != worlds[-1].name or len(worlds) == 1
        if not generated and lidar.noise_std == 0:
            print(
                f"arbiter compare: note: {args.scenario!r} is a fixed world and --noise is off, "
                "so every seed repeats the same run",
                file=sys.stderr,
            )
    progress = Progress(len(controllers) * len(filters), label="compare")
    gains = _gains(args, controllers)
    chosen: Any = controllers
    if gains:
        from toolbox.controllers import make_controller

        # Every controller as an object, so that those with a table in the file take it.
        chosen = {c: make_controller(c, gains.get(c), robot=robot) for c in controllers}
    comparison = compare(
        worlds,
        chosen,
        filters,
        robot=robot,
        lidar=lidar,
        sim=sim,
        faults=faults,
        keep_results=False,
        progress=progress,
    )
    print(format_table(comparison))
    return 0


def _gain_axes(texts: Sequence[str]) -> list[tuple[str, list[float]]]:
    """``NAME=V1,V2 ...`` options to their axes ``(name, values)``, not yet multiplied out."""
    axes: list[tuple[str, list[float]]] = []
    for text in texts:
        name, sep, values = text.partition("=")
        try:
            numbers = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            numbers = []
        if not sep or not name.strip() or not numbers:
            raise ValueError(f"--gain must look like NAME=V1,V2,..., got {text!r}")
        if any(name.strip() == seen for seen, _ in axes):
            raise ValueError(
                f"--gain {name.strip()} is given twice; give its values once, "
                f"{name.strip()}=V1,V2,..."
            )
        axes.append((name.strip(), numbers))
    return axes


def _gain_grid(axes: Sequence[tuple[str, Sequence[float]]]) -> list[dict[str, float]]:
    """The gain sets of the axes' Cartesian product (``math.prod`` of their lengths)."""
    grid: list[dict[str, float]] = [{}]
    for name, numbers in axes:
        grid = [{**g, name: v} for g in grid for v in numbers]
    return grid


def _sweep_budget(
    args: argparse.Namespace,
    controllers: Sequence[str],
    filters: Sequence[str],
    per_pair: int,
    lidar: dict[str, Any],
) -> Any:
    """:func:`toolbox.sweep.estimate_sweep` of the CLI's specs, from their counts.

    The CLI's specs group by (controller, filter), ``per_pair`` runs each (gain sets ×
    seeds), cut into batches of ``--batch-size``; a seed never changes a time limit.
    """
    from toolbox.budget import Budget, estimate_batch, total
    from toolbox.params import LidarParams
    from toolbox.sweep import DEFAULT_SIM
    from toolbox.world import load_scenario

    t_max = load_scenario(args.scenario).t_max
    sensor = LidarParams(**lidar)
    full, rest = divmod(per_pair, args.batch_size)
    # The batches' sums from their counts: a sweep of a billion runs is millions of batches,
    # and only the `workers` largest of them count for the peak memory.
    peak: list[Any] = []
    seconds, robot_ticks, n_batches = 0.0, 0, 0
    for ctrl in controllers:
        for filt in filters:
            for size, count in ((args.batch_size, full), (rest, 1 if rest else 0)):
                if not count:
                    continue
                one = estimate_batch(size, t_max, ctrl, filt, lidar=sensor, sim=DEFAULT_SIM)
                peak += [one] * min(count, args.workers)
                seconds += one.seconds * count
                robot_ticks += one.robot_ticks * count
                n_batches += count
    bytes_ = total(peak, workers=args.workers).bytes
    return Budget(bytes_, seconds / max(min(args.workers, n_batches), 1), robot_ticks)


def _cmd_sweep(args: argparse.Namespace) -> int:
    import itertools

    from toolbox.avoidance import FILTERS
    from toolbox.controllers import CONTROLLERS
    from toolbox.sweep import RunSpec, sweep

    controllers = _csv(args.controllers, list(CONTROLLERS), "--controllers")
    filters = _csv(args.filters, list(FILTERS), "--filters")
    if args.seeds is not None and (args.seeds < 1 or args.first_seed < 0):
        raise ValueError(
            f"--seeds must be >= 1 and --first-seed >= 0, got {args.seeds} and {args.first_seed}"
        )
    robot = _robot(args)
    if args.out is not None:
        _writable_file(args.out, "--out")
    lidar = {"noise_std": args.noise} if args.noise else {}
    axes = _gain_axes(args.gain or [])
    # From the counts, before the seeds, the grid or the specs are made: checking a spec
    # takes tens of microseconds, and a refusal should not wait for a million of them (nor
    # `--seeds 1000000000` build a list of a billion seeds first).
    per_pair = math.prod(len(values) for _, values in axes) * (args.seeds or 1)
    _within_budget(
        args,
        _sweep_budget(args, controllers, filters, per_pair, lidar),
        f"a sweep of {len(controllers) * len(filters) * per_pair:,} runs",
    )
    seeds: list[int | None] = (
        [None] if args.seeds is None else list(range(args.first_seed, args.first_seed + args.seeds))
    )
    grid = _gain_grid(axes)
    # A gain file's fields that differ from SPEC's are each controller's base; --gain axes
    # override them.
    base: dict[str, dict[str, Any]] = {}
    for ctrl, params in _gains(args, controllers).items():
        defaults = type(params)()
        base[ctrl] = {
            f.name: getattr(params, f.name)
            for f in dataclasses.fields(params)
            if getattr(params, f.name) != getattr(defaults, f.name)
        }
    specs = [
        RunSpec(
            args.scenario,
            ctrl,
            gains={**base.get(ctrl, {}), **gains},
            filter=filt,
            seed=seed,
            lidar=lidar,
        )
        for ctrl, filt in itertools.product(controllers, filters)
        for gains in grid
        for seed in seeds
    ]
    bar = Progress(len(specs), label=f"sweep ({len(specs)} runs)")
    result = sweep(
        specs,
        seed=args.seed,
        workers=args.workers,
        dask=args.dask,
        batch_size=args.batch_size,
        progress=bar,
        robot=robot,
    )
    # The outcome counts per controller, filter and gain value (one line per grid point).
    outcomes: dict[tuple[str, str, str], dict[str, int]] = {}
    for spec, outcome in zip(result.specs, result.metrics["outcome"], strict=True):
        point = " ".join(f"{k}={v:g}" for k, v in spec.gains.items())
        counts = outcomes.setdefault((spec.controller, spec.filter, point), {})
        counts[str(outcome)] = counts.get(str(outcome), 0) + 1
    names = ("goal", "collision", "stalled", "timeout")
    width = max([5, *(len(k[2]) for k in outcomes)])
    print(
        f"{'controller':10s} {'filter':12s} {'gains':{width}s} "
        + " ".join(f"{n:>9s}" for n in names)
    )
    for (ctrl, filt, point), counts in outcomes.items():
        print(
            f"{ctrl:10s} {filt:12s} {point or '-':{width}s} "
            + " ".join(f"{counts.get(n, 0):9d}" for n in names)
        )
    print(f"{result.n} runs in {result.seconds:.1f} s ({result.executor})")
    if args.out is not None:
        out: Path = args.out
        text = result.to_csv().encode("utf-8")
        write_atomically(out, lambda f: f.write(text))
        print(f"wrote {out} (one row per run, every metric)")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from toolbox.tune import OBJECTIVES, gains_toml, tune

    if args.seeds < 1 or args.first_seed < 0:
        raise ValueError(
            f"--seeds must be >= 1 and --first-seed >= 0, got {args.seeds} and {args.first_seed}"
        )
    if args.out is not None:
        _writable_file(args.out, "--out")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    progress = Progress(args.generations + 1, label=f"tune {args.controller}")
    result = tune(
        args.controller,
        filter=args.filter,
        objective=args.objective,
        scenario=args.scenario,
        seeds=seeds,
        popsize=args.popsize,
        generations=args.generations,
        seed=args.seed,
        gain_margin_db=args.gain_margin,
        phase_margin_deg=args.phase_margin,
        progress=progress,
    )
    unit = OBJECTIVES[args.objective][0]
    print(
        f"{args.controller} with {args.filter} on {args.seeds} {args.scenario} world(s) "
        f"(seeds {seeds.start}..{seeds.stop - 1}), objective {args.objective} [{unit}]: "
        f"tuned {result.cost:.6g}, SPEC defaults {result.default_cost:.6g}"
    )
    for name, value in result.gains.items():
        print(f"  {name} = {value:.6g}")
    for ch, m in result.margins.items():
        print(
            f"  {ch} loop: gain margin {m.gain_margin_db:.3g} dB, phase margin "
            f"{m.phase_margin_deg:.3g} deg, crossover {m.crossover_rad_s:.3g} rad/s"
        )
    if args.out is not None:
        comment = (
            f"arbiter tune --controller {args.controller} --filter {args.filter} --objective "
            f"{args.objective} --scenario {args.scenario} --seeds {args.seeds} --first-seed "
            f"{args.first_seed} --popsize {args.popsize} --generations {args.generations} "
            f"--seed {args.seed}\nobjective on the tuning worlds: {result.cost:.6g} {unit} "
            f"(SPEC defaults: {result.default_cost:.6g} {unit})"
        )
        text = gains_toml(result.params, comment).encode("utf-8")
        write_atomically(args.out, lambda stream: stream.write(text))
        print(f"wrote {args.out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    from toolbox.avoidance import FILTERS
    from toolbox.controllers import CONTROLLERS
    from toolbox.runfile import toolbox_version
    from toolbox.world import scenario_names

    parser = OneLineParser(
        prog="arbiter",
        description="Analysis toolbox for the controllers of a differential-drive robot: "
        "closed-loop simulation with LiDAR and obstacle avoidance, comparison, stability and "
        "Bode reports. Every subcommand has its own --help.",
    )
    parser.add_argument(
        "--version", action="version", version=f"arbiter-toolbox {toolbox_version()}"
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
    _add_robot_argument(sim)
    _add_gains_argument(sim, several=False)
    _add_fault_arguments(sim)
    sim.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the run's arrays (.npz, with a record of scenario, seed and parameters that "
        "`arbiter rerun` rebuilds it from) and a figure of world, path and final scan (.png)",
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
    sim.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="write a replay of the run to open in any browser, offline: one self-contained "
        "FILE.html (below 5 MB) with play, pause, a scrubber and speeds 0.25x to 8x; the world "
        "in metres with the obstacles' detection, warning and critical zones, the robot, its "
        "path, target and held scan, and beside it the speeds, the controller's mode or plan, "
        "the filter's internals and the outcome",
    )
    _add_budget_arguments(sim)

    rerun = sub.add_parser(
        "rerun",
        help="run a saved run (.npz of simulate --out) again and check it reproduces bit for bit",
        description="Rebuild the run a file of `arbiter simulate --out` records (scenario, seed, "
        "controller, filter, robot, LiDAR and simulation parameters, the backend of the tick), "
        "run it again and compare every array bit for bit: prints 'reproduced bit for bit', or "
        "lists the arrays that differ and exits with code 1. OSQP solve times are wall time "
        "and are not compared. A file of another toolbox version is rerun with a warning.",
    )
    rerun.add_argument("file", type=Path, metavar="FILE", help="a .npz of simulate --out")
    _add_budget_arguments(rerun)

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
        "range]. Progress shows on stderr: a bar on a terminal, plain lines elsewhere. A run "
        "estimated beyond the memory or time limit is refused before it starts.",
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
    _add_robot_argument(cmp_)
    _add_gains_argument(cmp_, several=True)
    _add_fault_arguments(cmp_)
    cmp_.add_argument(
        "--pre-clamp",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="clamp each controller output to the robot's limits before the filter sees it, as "
        "SPEC §2 says of every controller output (default: on); --no-pre-clamp hands the "
        "filter the raw controller output",
    )
    _add_budget_arguments(cmp_)

    swp = sub.add_parser(
        "sweep",
        help="run a grid of gains × controllers × filters × seeded worlds on processes or Dask",
        description="Run every combination of the chosen controllers, filters, gain values "
        "(--gain, a Cartesian grid) and world seeds as plain run specifications, in batches, "
        "in this process, on a local process pool (--workers N) or on a Dask cluster (--dask "
        "ADDRESS, or --dask local for a LocalCluster of --workers processes). Every executor "
        "gives the same metrics, bit for bit; each run's LiDAR noise is its own child of "
        "SeedSequence(--seed). Prints outcome counts per combination; --out writes every "
        "run's metrics as CSV. Progress shows on stderr: a bar on a terminal, plain lines "
        "elsewhere. A sweep estimated beyond the memory or time limit is refused before it "
        "starts.",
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
    _add_robot_argument(swp)
    _add_gains_argument(swp, several=True)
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
        type=_integer_at_least(1),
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
        type=_integer_at_least(1),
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
    _add_budget_arguments(swp)

    tun = sub.add_parser(
        "tune",
        help="tune a controller's gains through the nonlinear closed loop on seeded worlds",
        description="Minimise an objective over the controller's gain box (SPEC's ranges) by "
        "differential evolution (SciPy, vectorised: one generation is one batch of the "
        "simulator), subject to the linear loops' margins (every channel, at the simulator's "
        "dt) and penalising collisions above any other failure. Objectives: time (mean time "
        "to goal, a failed run costs twice its time limit), tracking (RMS distance from the "
        "path, or from the straight line start to goal), effort (integrated squared wheel "
        "speeds). Reproducible: the same arguments give the same gains. Progress shows on "
        "stderr.",
    )
    tun.add_argument("--controller", required=True, choices=list(CONTROLLERS))
    tun.add_argument(
        "--filter",
        default="none",
        choices=list(FILTERS),
        help="obstacle-avoidance filter (default: %(default)s)",
    )
    tun.add_argument(
        "--objective",
        default="time",
        choices=["time", "tracking", "effort"],
        help="what to minimise (default: %(default)s)",
    )
    tun.add_argument(
        "--scenario",
        default="clutter",
        metavar="NAME|FILE",
        help="a shipped scenario or a scenario TOML file; its seeded worlds are the tuning "
        "worlds (default: %(default)s)",
    )
    tun.add_argument(
        "--seeds", type=int, default=8, metavar="N", help="tuning worlds (default: %(default)s)"
    )
    tun.add_argument(
        "--first-seed",
        type=int,
        default=0,
        metavar="S",
        help="first world seed: S .. S+N-1 (default: %(default)s)",
    )
    tun.add_argument(
        "--popsize",
        type=_integer_at_least(2),
        default=4,
        metavar="K",
        help="population per tuned gain (SciPy's popsize; default: %(default)s)",
    )
    tun.add_argument(
        "--generations",
        type=_integer_at_least(1),
        default=10,
        metavar="G",
        help="generations after the first population (default: %(default)s)",
    )
    tun.add_argument(
        "--seed",
        type=_integer_at_least(0),
        default=0,
        metavar="SEED",
        help="the optimiser's seed (default: %(default)s)",
    )
    tun.add_argument(
        "--gain-margin",
        type=float,
        default=6.0,
        metavar="DB",
        help="least gain margin of every channel's linear loop [dB] (default: %(default)s)",
    )
    tun.add_argument(
        "--phase-margin",
        type=float,
        default=45.0,
        metavar="DEG",
        help="least phase margin of every channel's linear loop [deg] (default: %(default)s)",
    )
    tun.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="write the tuned gains as a gain file ([controller] table) for --gains",
    )

    rep = sub.add_parser(
        "report",
        help="regenerate a report in reports/, or --check it against the committed one",
        description="Regenerate reports/NAME/ (report.md, numbers.json, manifest.json, figures, "
        "and timing.md where the report measures wall time), written to a temporary folder and "
        "swapped into place. With --check, regenerate in memory and compare numbers.json, "
        "report.md and the other text files with the committed ones (manifest.json and "
        "timing.md are not compared). Options after NAME go to the report's driver: `arbiter "
        "report NAME --help` lists them. `arbiter report stability --robot FILE --out DIR` "
        "computes the report for the robot of a robot TOML (SPEC §10) and writes it to "
        "DIR/stability/, never over the committed reports/ (--robot without --out is "
        "refused).",
        add_help=True,
    )
    rep.add_argument(
        "name", metavar="NAME", help="one of: " + ", ".join(_report_modules()) + ", all"
    )

    srv = sub.add_parser(
        "serve",
        help="run the closed loop live at 50 Hz and serve its page and JSON API (SPEC §11)",
        description="Run the pipeline of SPEC §7 live at 50 Hz and serve a page at / (the "
        "world in 2-D and 3-D, click to set the target, scenario, controller, filter and gains "
        "live, pause, step, speed, live plots of v and ω) and a JSON API under /api/ with a "
        "WebSocket at /ws (docs: the live page guide). The page's URL is the first line on "
        "stdout. Loopback only unless --host names another address and --allow-remote is given.",
    )
    srv.add_argument("--port", type=int, default=8050, help="0 picks a free port (%(default)s)")
    srv.add_argument("--host", default="127.0.0.1", help="address to listen on (%(default)s)")
    srv.add_argument(
        "--allow-remote",
        action="store_true",
        help="listen on a non-loopback --host: whoever reaches it drives the session and "
        "saves files into --out",
    )
    srv.add_argument("--scenario", default="single_obstacle", choices=scenario_names())
    srv.add_argument("--controller", default="pid", choices=list(CONTROLLERS))
    srv.add_argument("--filter", default="vfh", choices=list(FILTERS))
    srv.add_argument(
        "--out",
        type=Path,
        default=Path("."),
        metavar="DIR",
        help="folder the page's Save writes sessions to (.npz for arbiter rerun; %(default)s)",
    )

    sub.add_parser("scenarios", help="list the shipped scenarios")
    from toolbox.identify import _cli_parser as identify_parser

    identify_parser(sub)
    return parser


#: Where an internal error (exit code 3) is to be reported.
INTERNAL_ERROR_HINT = "the project's issue tracker; ARBITER_DEBUG=1 shows the traceback"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``arbiter`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments; ``sys.argv[1:]`` when omitted.

    Returns
    -------
    int
        Exit code, one meaning each: 0 done; 1 a check or a rerun that found a difference;
        2 a user error (a bad argument, a file that cannot be read, one line on stderr);
        3 an internal error (a bug: one line, to report); 130 interrupted; 141 the reader of
        stdout left.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = "arbiter"
    previous = _on_sigterm()
    try:
        parser = _parser()
        # `arbiter report NAME ...`: everything after NAME belongs to the driver.
        if argv[:1] == ["report"] and len(argv) >= 2 and not argv[1].startswith("-"):
            args, rest = parser.parse_args(argv[:2]), argv[2:]
        else:
            args, rest = parser.parse_args(argv), []
        prog = f"arbiter {args.command}"
        commands: dict[str, Callable[[], int]] = {
            "report": lambda: _cmd_report(args, rest),
            "simulate": lambda: _cmd_simulate(args),
            "rerun": lambda: _cmd_rerun(args),
            "compare": lambda: _cmd_compare(args),
            "sweep": lambda: _cmd_sweep(args),
            "tune": lambda: _cmd_tune(args),
            "scenarios": _cmd_scenarios,
            "identify": lambda: _cmd_identify(args),
            "serve": lambda: _cmd_serve(args),
        }
        if args.command not in commands:
            parser.error(f"unknown command {args.command!r}")
        return commands[args.command]()
    except KeyboardInterrupt:
        print("arbiter: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        # SIGTERM: the same unwinding as Ctrl-C (a pool's workers are ended on the way out).
        print("arbiter: terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:
        # The reader of stdout left (`arbiter scenarios | head -1`): nothing to tell it.
        # stdout is pointed at /dev/null so that the flush at exit does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (ValueError, OSError) as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # beyond what the estimate saw: still the user's input
        print(
            f"{prog}: error: out of memory ({_one_line(exc)}); a smaller run, or --max-memory",
            file=sys.stderr,
        )
        return 2
    except Exception as exc:
        # Not the user's error: a bug. One line and its own exit code (1 means a difference).
        if os.environ.get("ARBITER_DEBUG"):
            raise
        print(
            f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)}; please report "
            f"it with the command line ({INTERNAL_ERROR_HINT})",
            file=sys.stderr,
        )
        return 3
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class _Terminated(BaseException):
    """Raised in the main thread by SIGTERM, so that the command unwinds as on Ctrl-C."""


def _on_sigterm() -> Any:
    """Turn SIGTERM into :class:`_Terminated` for the command's duration; the old handler.

    None where signals cannot be set (not the main thread).
    """

    def terminated(signum: int, frame: Any) -> None:
        raise _Terminated

    try:
        return signal.signal(signal.SIGTERM, terminated)
    except ValueError:  # not the main thread
        return None


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (an OSError's reason and file, not its errno)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror if exc.filename is None else f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _cmd_identify(args: argparse.Namespace) -> int:
    from toolbox.identify import _cli_run

    return _cli_run(args)


def _cmd_scenarios() -> int:
    from toolbox.world import load_scenario, scenario_names

    for name in scenario_names():
        print(f"{name:16s} {load_scenario(name).description}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
