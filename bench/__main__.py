"""Benchmarks of the closed loop, printed side by side from one run: `make bench`.

Speed targets live here, never in tests. The machine is shared and noisy, so every figure is
the median of several repeats measured in the same process, and ratios are quoted between
figures measured side by side.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bench import scale
from toolbox.avoidance import DWAClassic, SafetyFilter
from toolbox.codegen import find_compiler
from toolbox.controllers import MPCController, PIDController
from toolbox.model import BatchStep, build_model, rk4
from toolbox.params import DT, DWAClassicParams, MPCParams, PIDParams, RobotParams, SimParams
from toolbox.sensors import lidar_scan
from toolbox.shapes import OccupancyGrid, check_polygon, pack_shapes
from toolbox.simulate import simulate
from toolbox.trajectories import figure_eight
from toolbox.world import Scenario, clutter, load_scenario


def world_20() -> Scenario:
    """A cluttered world of exactly 20 circles, 10 m from start to goal."""
    w = clutter(0, n_obstacles=20, goal=(10.0, 0.0), area=(1.0, 9.0, -4.0, 4.0), t_max=30.0)
    assert w.obstacles.shape[0] == 20, w.obstacles.shape
    return w


def repeat(fn: Callable[[], float], n: int) -> list[float]:
    return [fn() for _ in range(n)]


def bench_single_tick(world: Scenario, backend: str, repeats: int) -> dict[str, float]:
    """Median wall time of one tick for one robot, PID and no filter, in ``world``.

    No filter reads the scan, so none is taken; the collision check against the world's
    circles is in the tick.
    """
    sim = SimParams(record_scans=False, backend=backend)  # type: ignore[arg-type]
    simulate(world, PIDController(), sim=sim)  # build and compile once
    medians = []
    for _ in range(repeats):
        r = simulate(world, PIDController(), sim=sim)
        medians.append(float(np.median(r.tick_seconds)))
    return {"tick": statistics.median(medians), "ticks": float(r.tick_seconds.size)}


def bench_batch(world: Scenario, n: int, backend: str, repeats: int) -> dict[str, float]:
    """Live robot-ticks per second for a batch of n PID robots with different gains.

    Each robot's ticks are counted only until its own run ends (``end_tick``), over the wall
    time of the whole ``simulate`` call, logs included. The first run in a process pays the
    page faults of its fresh log arrays (about 300 MB for this batch); it is reported beside
    the median of the runs that follow it, each after the previous result was released.
    """
    rng = np.random.default_rng(0)
    sets = [PIDParams(kp_lin=rng.uniform(0.1, 5.0), kp_ang=rng.uniform(0.5, 8.0)) for _ in range(n)]
    ctrl = PIDController(sets)
    sim = SimParams(record_scans=False, backend=backend)  # type: ignore[arg-type]
    rates: list[float] = []
    every_row: list[float] = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        r = simulate(world, ctrl, sim=sim)
        elapsed = time.perf_counter() - t0
        rates.append(float(r.end_tick.sum()) / elapsed)
        every_row.append(r.tick_seconds.size * n / elapsed)
        live, rows = float(r.end_tick.sum()), r.tick_seconds.size * n
        # A sweep keeps metrics, not every log: the result is released before the next run
        # (otherwise each run pays the page faults of ~300 MB of fresh logs, see "first").
        del r
        gc.collect()
    return {
        "first": rates[0],
        "live_robot_ticks_per_s": statistics.median(rates[1:]),
        "every_row_per_s": statistics.median(every_row[1:]),
        "live_share": live / rows,
    }


def bench_step(n: int, repeats: int) -> dict[str, float]:
    """The RK4 step alone: CasADi's buffer interface against a plain call with conversions."""
    step = rk4(build_model(), DT)
    batch = BatchStep(step, n)
    mapped = step.map(n)
    x = np.zeros((n, 5))
    u = np.ones((n, 2))
    p = np.tile(RobotParams().model_parameters, (n, 1))

    def timed(fn: Callable[[], object], calls: int = 200) -> float:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - t0) / calls

    buffered = statistics.median(repeat(lambda: timed(lambda: batch(x, u, p)), repeats))
    converted = statistics.median(
        repeat(lambda: timed(lambda: np.asarray(mapped(x.T, u.T, p.T)).T), repeats)
    )
    return {"buffer": buffered, "dm": converted}


class TimedFilter:
    """A filter wrapped so that each ``step`` call's wall time and batch size are kept."""

    def __init__(self, inner: SafetyFilter) -> None:
        self.inner, self.name, self.dt = inner, inner.name, inner.dt
        self.calls: list[tuple[float, int]] = []

    def init(self, n: int) -> object:
        return self.inner.init(n)

    def step(self, command, scan, state, target, memory):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = self.inner.step(command, scan, state, target, memory)
        self.calls.append((time.perf_counter() - t0, command.shape[0]))
        return out


def bench_qp(world: Scenario, n: int) -> dict[str, float]:
    """The qp filter: update plus solve per solve, and the whole step per robot and tick.

    The batch's step time is shared among the robots still running (a finished robot's row is
    still computed, so counting it would flatter the figure).
    """
    rng = np.random.default_rng(1)
    sets = [PIDParams(kp_lin=rng.uniform(0.5, 2.0), kp_ang=rng.uniform(1.0, 4.0)) for _ in range(n)]
    timed = TimedFilter(SafetyFilter())
    r = simulate(world, PIDController(sets), timed, sim=SimParams(record_scans=False))
    solve = r.filter_memory["solve_time"]
    solves = solve[solve > 0]
    live = (np.arange(r.commands.shape[0])[:, None] < r.end_tick[None, :]).sum(axis=1)
    per_robot = np.array([t for t, _ in timed.calls]) / np.maximum(live, 1)
    return {
        "solve_median": float(np.median(solves)),
        "solve_p99": float(np.percentile(solves, 99)),
        "solves": float(solves.size),
        "step_median": float(np.median(per_robot)),
        "step_p99": float(np.percentile(per_robot, 99)),
    }


def bench_import(repeats: int) -> dict[str, float]:
    """Wall time of ``import toolbox`` and of loading the command line, each in a new process.

    Each is a fresh interpreter running the import alone, less the interpreter's own start
    (``python -c pass``), the three measured in alternation; medians [s].
    """
    import subprocess
    import sys

    def run(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - t0

    bare, package, cli = [], [], []
    for _ in range(repeats):
        bare.append(run("pass"))
        package.append(run("import toolbox"))
        cli.append(run("import toolbox.cli"))
    start = statistics.median(bare)
    return {
        "toolbox": statistics.median(package) - start,
        "cli": statistics.median(cli) - start,
        "interpreter": start,
    }


def bench_mpc() -> dict[str, float]:
    """The MPC's OSQP update + solve per tick, one robot on two laps of the figure-eight."""
    points, _ = figure_eight()
    path = np.concatenate([points, points, points[:1]])
    start = np.array([0.0, 0.0, math.atan2(1.0, 2.0)])  # on the curve, along its tangent
    world = Scenario(name="eight", start=start, path=path, t_max=150.0)
    r = simulate(world, MPCController(path=path), sim=SimParams(record_scans=False))
    solve = r.controller_memory["solve_time"][:, 0]
    return {
        "median": float(np.median(solve)),
        "p99": float(np.percentile(solve, 99)),
        "ticks": float(solve.size),
        "horizon": float(MPCParams().horizon),
    }


def bench_dwa_classic(
    world: Scenario, params: DWAClassicParams, n: int, repeats: int
) -> dict[str, float]:
    """One plan of dwa_classic per robot, every robot due (median and p99 per robot) [s].

    Robots moving at 0.6 m/s near the start of the 20-circle world, so returns are in reach
    and every plan is a full one.
    """
    rng = np.random.default_rng(1)
    state = np.zeros((n, 5))
    state[:, 0] = rng.uniform(0.5, 2.0, n)
    state[:, 1] = rng.uniform(-0.3, 0.3, n)
    state[:, 2] = rng.uniform(-0.3, 0.3, n)
    state[:, 3] = 0.6
    scan = lidar_scan(state[:, :3], world.obstacles)
    target = np.tile(world.final_point, (n, 1))
    command = np.tile([1.0, 0.0], (n, 1))
    f = DWAClassic(params)
    f.step(command, scan, state, target, f.init(n))  # compile and map once
    times = []
    for _ in range(repeats):
        memory = f.init(n)  # nothing planned yet: every robot plans
        t0 = time.perf_counter()
        f.step(command, scan, state, target, memory)
        times.append((time.perf_counter() - t0) / n)
    return {
        "median": float(np.median(times)),
        "p99": float(np.percentile(times, 99)),
        "samples": float(f.n_samples),
        "steps": float(f.n_hold),
    }


def bench_shape_scans(world: Scenario, repeats: int) -> dict[str, float]:
    """Median wall time of one 72-ray scan of one robot: 20 circles, a map, polygons.

    The map is 400 × 400 cells of 5 cm (20 m square) with a border and 40 random blocks;
    the polygon world is ten non-convex polygons of 20 edges (200 edges) about the robot.
    Each is a whole ``lidar_scan`` call, as the simulator makes it.
    """
    rng = np.random.default_rng(0)
    cells = np.zeros((400, 400), dtype=np.int8)
    cells[[0, -1], :] = cells[:, [0, -1]] = 1
    for _ in range(40):
        i, j = rng.integers(10, 380, 2)
        cells[j : j + rng.integers(4, 20), i : i + rng.integers(4, 20)] = 1
    cells[190:210, 190:210] = 0  # the robot's spot, free
    grid = OccupancyGrid(cells, 0.05, np.array([-10.0, -10.0, 0.0]))
    polygons = []
    for k in range(10):
        centre = 6.0 * np.array([np.cos(0.63 * k), np.sin(0.63 * k)])
        ang = np.linspace(0, 2 * np.pi, 20, endpoint=False)
        r = rng.uniform(0.4, 1.2, 20)
        polygons.append(check_polygon(centre + np.c_[r * np.cos(ang), r * np.sin(ang)]))
    no_walls = np.zeros((0, 5))
    map_shapes = pack_shapes([((), no_walls, grid)])
    poly_shapes = pack_shapes([(polygons, no_walls, None)])
    pose = np.array([[0.0, 0.0, 0.3]])
    none = np.zeros((0, 3))
    cases: dict[str, Callable[[], object]] = {
        "circles": lambda: lidar_scan(np.array([[*world.start]]), world.obstacles),
        "map": lambda: lidar_scan(pose, none, shapes=map_shapes),
        "polygons": lambda: lidar_scan(pose, none, shapes=poly_shapes),
    }
    out = {}
    calls = 2000
    for name, fn in cases.items():
        fn()  # compile or load the kernels once

        def timed(fn: Callable[[], object] = fn) -> float:
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            return (time.perf_counter() - t0) / calls

        out[name] = statistics.median(repeat(timed, repeats))
    return out


class Figures:
    """Every figure of one run: printed as it is measured, then written to results.json."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        print(f"{'measure':64s} {'value':>22s}  target")

    def add(
        self,
        name: str,
        value: float,
        unit: str,
        *,
        target: float | None = None,
        at_least: bool = False,
        scale: float = 1.0,
        shown: str = "",
        **extra: Any,
    ) -> None:
        """Record ``value`` (SI units; shown times ``scale`` in ``unit``) and its target."""
        met = None if target is None else (value >= target if at_least else value <= target)
        text = shown or f"{value * scale:,.3g} {unit}"
        goal = "" if target is None else ("≥ " if at_least else "≤ ") + f"{target * scale:,.3g}"
        verdict = "" if met is None else ("met" if met else "MISSED")
        print(f"{name:64s} {text:>22s}  {goal} {verdict}")
        self.rows.append(
            {
                "name": name,
                "value": value,
                "unit_si": unit if scale == 1.0 else "",
                "shown": text,
                "target": target,
                "at_least": at_least,
                "met": met,
                **extra,
            }
        )


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (default 5)")
    parser.add_argument("--batch", type=int, default=1000, help="batch size (default 1000)")
    parser.add_argument(
        "--quick", action="store_true", help="skip the slow figures (workers, memory, 10,000)"
    )
    parser.add_argument(
        "--out", default="bench/results.json", help="results file (default %(default)s)"
    )
    args = parser.parse_args()
    world = world_20()
    open_field = load_scenario("open_field")
    fig = Figures()

    # Issue 25 item 4: the package imports its names on first use.
    imports = bench_import(max(args.repeats, 5))
    fig.add(
        "import toolbox (a new process, less the interpreter's start)",
        imports["toolbox"],
        "s",
        target=0.4,
        interpreter_s=imports["interpreter"],
    )
    fig.add("  import toolbox.cli (numpy, the harness)", imports["cli"], "s")

    # One robot, PID + VFH + LiDAR, beside an IR-SIM step on the same world, same run.
    tick = scale.vfh_tick(world, args.repeats)
    fig.add(
        "one tick, one robot, PID + VFH + LiDAR, 20 circles: median",
        tick["median"],
        "us",
        target=40e-6,
        scale=1e6,
    )
    fig.add("  mean over the run (with the 10 Hz scans)", tick["mean"], "us", scale=1e6)
    try:
        from bench.peers import irsim_step_seconds

        peer = irsim_step_seconds(
            world.obstacles, list(world.start), list(world.final_point), repeats=3
        )
        fig.add(
            "IR-SIM 2.12 step, same world, 72-ray LiDAR: median",
            peer["median"],
            "us",
            scale=1e6,
            beams=peer["beams"],
        )
        fig.add(
            "  ratio IR-SIM step / arbiter tick (medians)",
            peer["median"] / tick["median"],
            "x",
            target=40.0,
            at_least=True,
            shown=f"{peer['median'] / tick['median']:.0f} x",
        )
    except ImportError as err:
        print(f"IR-SIM: not installed ({err}); `make bench` installs the optional bench group")

    # The filters' per-tick costs, measured before the figures that fill memory with large
    # batches (a solve of a few microseconds is sensitive to a cold cache).
    # The plans of both sizes in interleaved rounds, so that a passing burst of load on this
    # shared machine falls on both and on few samples: the median of the round medians.
    big = DWAClassicParams(n_v=12, n_omega=20, horizon=3.0)  # PythonRobotics' default size
    grids = (("default", DWAClassicParams()), ("240 x 31", big))
    for backend in ("c", "vm"):
        rounds: dict[str, list[dict[str, float]]] = {label: [] for label, _ in grids}
        try:
            for _ in range(5):
                for label, params in grids:
                    chosen = dataclasses.replace(params, backend=backend)
                    rounds[label].append(bench_dwa_classic(world, chosen, 1, 2 * args.repeats))
        except RuntimeError as err:  # no C compiler: the VM alone
            print(f"dwa_classic {backend}: {err}")
            continue
        for label, runs in rounds.items():
            d = runs[0]
            fig.add(
                f"dwa_classic {label} ({d['samples']:.0f} samples, {d['steps']:.0f} steps), "
                f"{backend}: one plan",
                statistics.median(r["median"] for r in runs),
                "ms",
                scale=1e3,
                target=1e-3 if backend == "c" else None,
                p99=max(r["p99"] for r in runs),
                rounds=len(runs),
            )
    mpc = bench_mpc()
    fig.add(
        f"mpc, one robot, figure-eight, N = {mpc['horizon']:.0f}: update + solve",
        mpc["median"],
        "us",
        scale=1e6,
        target=1e-3,
        p99=mpc["p99"],
    )
    for n in (1, 100):
        # Three closed-loop runs: the median of their medians, the largest p99.
        qps = [bench_qp(world, n) for _ in range(3 if n == 1 else 1)]
        qp = {
            "solve_median": statistics.median(q["solve_median"] for q in qps),
            "solve_p99": max(q["solve_p99"] for q in qps),
            "solves": sum(q["solves"] for q in qps),
            "step_median": statistics.median(q["step_median"] for q in qps),
        }
        fig.add(
            f"qp filter, batch of {n}: update + solve, median",
            qp["solve_median"],
            "us",
            scale=1e6,
            target=60e-6 if n == 1 else None,
            solves=qp["solves"],
        )
        fig.add(
            f"qp filter, batch of {n}: update + solve, p99",
            qp["solve_p99"],
            "us",
            scale=1e6,
            target=400e-6 if n == 1 else None,
        )
        fig.add(
            f"qp filter, batch of {n}: whole step per robot, median",
            qp["step_median"],
            "us",
            scale=1e6,
            target=150e-6,
        )

    # Issue 24: worlds beyond circles; a scan of a map or of polygons beside one of circles.
    scans = bench_shape_scans(world, args.repeats)
    fig.add("72-ray scan, one robot, 20 circles: median", scans["circles"], "us", scale=1e6)
    for key, label in (("map", "400 x 400-cell map"), ("polygons", "200-edge polygon world")):
        fig.add(f"72-ray scan, one robot, {label}: median", scans[key], "us", scale=1e6)
        fig.add(
            f"  ratio {label} / 20 circles",
            scans[key] / scans["circles"],
            "x",
            target=3.0,
            shown=f"{scans[key] / scans['circles']:.2f} x",
        )
    # Issue 26: the live loop of `arbiter serve` (PID + VFH on single_obstacle) streaming to
    # four WebSocket clients: it must hold 50 Hz.
    from bench.live import live_loop

    live = live_loop(clients=4, seconds=10.0)
    fig.add(
        "arbiter serve, 4 WebSocket clients: loop rate over 10 s",
        live["rate_hz"],
        "Hz",
        target=49.5,
        at_least=True,
        tick_ms=live.get("tick_ms"),
    )
    fig.add(
        "  period jitter (standard deviation of the 20 ms periods)",
        live["jitter_ms"] / 1e3,
        "ms",
        scale=1e3,
        target=5e-3,
        p99_ms=live["p99_ms"],
        late_ms=live["late_ms"],
    )
    fig.add(
        "  states streamed to the slowest client",
        live["stream_hz_min"],
        "Hz",
        target=25.0 * 0.95,
        at_least=True,
    )

    # Throughput against batch size, each robot counted while its run lasts.
    sizes = (1, 10, 100, 1000) if args.quick else (1, 10, 100, 1000, 10000)
    for n, rate in scale.vfh_batches(world, sizes).items():
        fig.add(
            f"batch of {n:,}, PID + VFH + LiDAR, metrics only: live robot-ticks/s",
            rate,
            "/s",
            target=1e6 if n == 1000 else None,
            at_least=True,
        )

    rollout = scale.plant_rollout(args.repeats)
    fig.add("60 s plant rollout (RK4 mapaccum)", rollout["ours"], "ms", scale=1e3)
    fig.add(
        "  python-control input_output_response, same step",
        rollout["control"],
        "ms",
        scale=1e3,
        max_state_difference=rollout["max_state_difference"],
    )
    fig.add(
        "  ratio python-control / arbiter",
        rollout["control"] / rollout["ours"],
        "x",
        target=20.0,
        at_least=True,
        shown=f"{rollout['control'] / rollout['ours']:.0f} x",
    )

    if not args.quick:
        w = scale.workers(2000)
        fig.add("sweep of 2,000 runs (PID + VFH, clutter), one process", w["one"], "s")
        fig.add("  two processes", w["two"], "s", identical=bool(w["identical"]))
        fig.add(
            "  ratio one / two",
            w["one"] / w["two"],
            "x",
            target=1.7,
            at_least=True,
            shown=f"{w['one'] / w['two']:.2f} x",
        )
        for name in ("none", "vfh"):
            mem = scale.light_log_memory(10000, name)
            fig.add(
                f"10,000 robots x 60 s, PID + {name}, metrics only: peak memory",
                mem["peak_bytes"],
                "MiB",
                target=2 * 2**30,
                scale=2**-20,
                robot_ticks=mem["robot_ticks"],
                seconds=mem["seconds"],
            )

    # Issue 28: geometry as data. The tick's Functions hold no world; a large one starts
    # as fast as a small one, on a fresh compile cache, and runs a minute of PID + VFH.
    for n in (10, 10_000) if args.quick else (10, 10_000, 200_000):
        for cold in ("all", "warm-kernels"):
            world_run = scale.big_world(n, cold)
            what = "everything cold" if cold == "all" else "numba kernels cached"
            fig.add(
                f"{n:,} circles, PID + VFH: simulate to its first tick, fresh cache, {what}",
                world_run["start"],
                "s",
                target=2.0 if n == 10_000 else None,
            )
        fig.add(
            f"  then a 60 s run, {world_run['circles']:,.0f} circles",
            world_run["run"],
            "s",
            target=60.0 if n == 10_000 else None,
            ticks=world_run["ticks"],
        )

    # The closed loop with no filter: one fused CasADi Function per tick.
    for path in ("c", "vm") if find_compiler() else ("vm",):
        for label, w_ in (("open_field", open_field), ("20 circles", world)):
            single = bench_single_tick(w_, path, args.repeats)
            fig.add(
                f"one tick, one robot, PID, no filter, {label}, {path}",
                single["tick"],
                "us",
                scale=1e6,
            )
        batch = bench_batch(open_field, args.batch, path, max(args.repeats // 2, 2))
        fig.add(
            f"batch of {args.batch}, PID, no filter, open_field, {path}: live robot-ticks/s",
            batch["live_robot_ticks_per_s"],
            "/s",
            target=1e6,
            at_least=True,
        )
    step1 = bench_step(1, args.repeats)
    stepn = bench_step(args.batch, args.repeats)
    fig.add(
        "RK4 step, 1 robot: buffer interface", step1["buffer"], "us", scale=1e6, dm_call=step1["dm"]
    )
    fig.add(
        f"RK4 step, {args.batch} robots: buffer interface",
        stepn["buffer"],
        "us",
        scale=1e6,
        dm_call=stepn["dm"],
    )

    scale.write_results(args.out, fig.rows)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
