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

import numpy as np

from toolbox.avoidance import DWAClassic, SafetyFilter
from toolbox.codegen import find_compiler
from toolbox.controllers import MPCController, PIDController
from toolbox.model import BatchStep, build_model, rk4
from toolbox.params import DT, DWAClassicParams, MPCParams, PIDParams, RobotParams, SimParams
from toolbox.sensors import lidar_scan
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


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (default 5)")
    parser.add_argument("--batch", type=int, default=1000, help="batch size (default 1000)")
    args = parser.parse_args()
    world = world_20()
    open_field = load_scenario("open_field")
    step1 = bench_step(1, args.repeats)
    stepn = bench_step(args.batch, args.repeats)
    backends = ("c", "vm") if find_compiler() else ("vm",)
    print(
        "closed loop, PID and no filter; medians of "
        f"{args.repeats} repeats; CasADi Functions compiled to C ('c') or on CasADi's VM ('vm')"
    )
    print(f"{'measure':58s} {'value':>14s}")
    for path in backends:
        for label, w in (("open_field", open_field), ("20 circles", world)):
            single = bench_single_tick(w, path, args.repeats)
            print(
                f"{f'one tick, one robot, {label}, {path}':58s} "
                f"{single['tick'] * 1e6:11.1f} us (target 25)"
            )
    for path in backends:
        batch = bench_batch(open_field, args.batch, path, max(args.repeats // 2, 2))
        print(
            f"{f'batch of {args.batch}, open_field, {path}: live robot-ticks/s':58s} "
            f"{batch['live_robot_ticks_per_s']:14,.0f} (target 1,000,000)"
        )
        print(f"{'  first run in the process (fresh log pages)':58s} {batch['first']:14,.0f}")
        print(
            f"{'  every row until the last robot ends (old count)':58s} "
            f"{batch['every_row_per_s']:14,.0f} ({batch['live_share']:.0%} of rows live)"
        )
    print(
        f"{'RK4 step, 1 robot: buffer interface / DM call':58s} "
        f"{step1['buffer'] * 1e6:6.2f} / {step1['dm'] * 1e6:.2f} us"
    )
    print(
        f"{f'RK4 step, {args.batch} robots: buffer interface / DM call':58s} "
        f"{stepn['buffer'] * 1e6:6.0f} / {stepn['dm'] * 1e6:.0f} us"
    )
    big = DWAClassicParams(n_v=12, n_omega=20, horizon=3.0)  # PythonRobotics' default size
    for label, params in (("default", DWAClassicParams()), ("240 x 31", big)):
        for backend in ("c", "vm"):
            chosen = dataclasses.replace(params, backend=backend)
            try:
                d = bench_dwa_classic(world, chosen, 1, 10 * args.repeats)
            except RuntimeError as err:  # no C compiler: the VM alone
                print(f"dwa_classic {label} {backend}: {err}")
                continue
            what = (
                f"dwa_classic {label} ({d['samples']:.0f} samples, {d['steps']:.0f} steps), "
                f"{backend}: one plan"
            )
            print(
                f"{what:58s} {d['median'] * 1e3:6.2f} / {d['p99'] * 1e3:.2f} ms median / p99 "
                "(target 1 ms)"
            )
    mpc = bench_mpc()
    label = f"mpc, one robot, figure-eight, N = {mpc['horizon']:.0f}: update + solve"
    print(
        f"{label:58s} {mpc['median'] * 1e6:6.0f} / {mpc['p99'] * 1e6:.0f} us median / p99 "
        f"({mpc['ticks']:.0f} ticks; target 1000 / 5000)"
    )
    for n in (1, 100):
        qp = bench_qp(world, n)
        print(
            f"{f'qp filter, batch of {n}: update + solve per solve (median / p99)':58s} "
            f"{qp['solve_median'] * 1e6:6.1f} / {qp['solve_p99'] * 1e6:.1f} us "
            f"({qp['solves']:.0f} solves; target 60 / 400)"
        )
        print(
            f"{f'qp filter, batch of {n}: whole step per robot (median / p99)':58s} "
            f"{qp['step_median'] * 1e6:6.1f} / {qp['step_p99'] * 1e6:.1f} us (target 150)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
