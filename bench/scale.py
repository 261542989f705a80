"""The figures of speed and scale (issue 10): the PID + VFH + LiDAR pipeline, the plant rollout
beside python-control, workers, and the peak memory of a light-log sweep."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

from toolbox.avoidance import make_filter
from toolbox.controllers import PIDController
from toolbox.integration import rollout
from toolbox.model import build_model, rk4
from toolbox.params import DT, PIDParams, RobotParams, SimParams
from toolbox.simulate import simulate
from toolbox.sweep import RunSpec, sweep
from toolbox.world import Scenario


def corridor(t_max: float = 60.0) -> Scenario:
    """20 circles in two rows beside a straight 200 m run: every robot runs until ``t_max``."""
    xs = np.arange(5.0, 100.0, 10.0)
    rows = [np.c_[xs, np.full(xs.size, y), np.full(xs.size, 0.3)] for y in (2.0, -2.0)]
    return Scenario(
        name="corridor",
        start=np.zeros(3),
        goal=np.array([200.0, 0.0]),
        obstacles=np.concatenate(rows),
        t_max=t_max,
    )


def forest(n: int, t_max: float = 60.0, seed: int = 0) -> Scenario:
    """About ``n`` random circles in a 200 m square, a free lane 3 m wide along the x axis.

    The robot drives down the lane toward a goal 1 km away: it runs until ``t_max``.
    """
    rng = np.random.default_rng(seed)
    c = np.column_stack(
        [rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), rng.uniform(0.1, 0.3, n)]
    )
    return Scenario(
        name="forest",
        start=np.zeros(3),
        goal=np.array([1000.0, 0.0]),
        obstacles=c[np.abs(c[:, 1]) - c[:, 2] > 1.5],
        t_max=t_max,
    )


_BIG_WORLD = """
import os, sys, tempfile, time, json
cache = tempfile.mkdtemp()
os.environ["XDG_CACHE_HOME"] = cache
if sys.argv[2] == "warm-kernels":  # the numba kernels cached, the tick's Functions not
    os.environ["NUMBA_CACHE_DIR"] = sys.argv[3]
else:  # every cache fresh (the toolbox puts numba's under XDG_CACHE_HOME)
    os.environ.pop("NUMBA_CACHE_DIR", None)
from bench.scale import forest
from toolbox.avoidance import make_filter
from toolbox.controllers import PIDController
from toolbox.params import SimParams
from toolbox.simulate import simulate
sim = SimParams(record_scans=False)
world = forest(int(sys.argv[1]), t_max=0.02)
t0 = time.perf_counter()
simulate(world, PIDController(), make_filter("vfh"), sim=sim)  # starts and runs one tick
start = time.perf_counter() - t0
world = forest(int(sys.argv[1]) + 1, t_max=60.0)  # one more circle, a full minute
t0 = time.perf_counter()
r = simulate(world, PIDController(), make_filter("vfh"), sim=sim)
run = time.perf_counter() - t0
print(json.dumps({"start": start, "run": run, "circles": world.obstacles.shape[0],
                  "ticks": int(r.end_tick[0])}))
"""


def big_world(n: int, cold: str) -> dict[str, float]:
    """A world of about ``n`` circles, PID + VFH, in a new process on a fresh compile cache.

    ``start``: from the call of ``simulate`` to the end of a run of one tick (the tick's
    Functions built and compiled, the numba kernels compiled with ``cold="all"`` or loaded
    from their cache with ``cold="warm-kernels"``); ``run``: then a 60 s run in a world of
    one circle more [s].
    """
    from toolbox.codegen import cache_dir

    kernels_cache = str(cache_dir() / "numba")  # where this process's kernels are cached
    code = subprocess.run(
        [sys.executable, "-c", _BIG_WORLD, str(n), cold, kernels_cache],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    return dict(json.loads(code.stdout.strip().splitlines()[-1]))


def vfh_tick(world: Scenario, repeats: int) -> dict[str, float]:
    """One robot, PID + VFH + the 72-ray LiDAR at 10 Hz: median and mean tick [s].

    The median tick is one without a new scan (four ticks in five); the mean includes the
    scans. Full logs, as a single run keeps them.
    """
    sim = SimParams(record_scans=False)
    simulate(world, PIDController(), make_filter("vfh"), sim=sim)  # compile, JIT, warm up
    medians, means = [], []
    for _ in range(repeats):
        r = simulate(world, PIDController(), make_filter("vfh"), sim=sim)
        medians.append(float(np.median(r.tick_seconds)))
        means.append(float(np.mean(r.tick_seconds)))
    return {
        "median": statistics.median(medians),
        "mean": statistics.median(means),
        "ticks": float(r.tick_seconds.size),
    }


def vfh_batches(world: Scenario, sizes: tuple[int, ...]) -> dict[int, float]:
    """Live robot-ticks per second of PID + VFH + LiDAR against batch size, light logs.

    Each robot has its own gains and counts only while its run lasts (``end_tick``), over
    the wall time of the whole ``simulate`` call; a sweep's logs (metrics only).
    """
    rng = np.random.default_rng(0)
    sim = SimParams(record_scans=False, log_every=0)
    out = {}
    for n in sizes:
        gains = [
            PIDParams(kp_lin=rng.uniform(0.2, 1.0), kp_ang=rng.uniform(1.0, 4.0)) for _ in range(n)
        ]
        ctrl = PIDController(gains)
        simulate(world, ctrl, make_filter("vfh"), sim=sim)  # the mapped Functions of this size
        rates = []
        for _ in range(2 if n >= 1000 else 3):
            t0 = time.perf_counter()
            r = simulate(world, ctrl, make_filter("vfh"), sim=sim)
            rates.append(float(r.end_tick.sum()) / (time.perf_counter() - t0))
        out[n] = statistics.median(rates)
    return out


def plant_rollout(repeats: int) -> dict[str, float]:
    """60 s of the plant at 50 Hz: the model's RK4 step by mapaccum, and by python-control.

    python-control runs the same CasADi step as the update function of a discrete-time
    ``nlsys`` through ``input_output_response``; both start at rest under a constant command.
    """
    import control

    step = rk4(build_model(), DT)
    p = RobotParams().model_parameters
    n = round(60.0 / DT)
    u = np.array([0.8, 0.5])
    x0 = np.zeros(5)

    def update(t: float, x: np.ndarray, uu: np.ndarray, params: Any) -> np.ndarray:
        return np.asarray(step(x, uu, p)).ravel()

    plant = control.nlsys(update, None, inputs=2, outputs=5, states=5, dt=DT, name="plant")
    times = np.arange(n + 1) * DT
    inputs = np.tile(u[:, None], (1, n + 1))
    ours = rollout(step, x0, u, p, n)
    theirs = control.input_output_response(plant, times, inputs, x0).states.T
    gap = float(np.max(np.abs(ours - theirs)))
    t_ours, t_theirs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rollout(step, x0, u, p, n)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        control.input_output_response(plant, times, inputs, x0)
        t_theirs.append(time.perf_counter() - t0)
    return {
        "ours": statistics.median(t_ours),
        "control": statistics.median(t_theirs),
        "max_state_difference": gap,
    }


def workers(n_runs: int) -> dict[str, float]:
    """Wall time of one sweep of ``n_runs`` runs on one process and on two."""
    specs = [
        RunSpec("clutter", "pid", gains={"kp_lin": 0.3 + 0.5 * (i % 7) / 7}, filter="vfh", seed=i)
        for i in range(n_runs)
    ]
    sweep(specs[:4], workers=2, batch_size=2)  # warm: JIT caches and compiled libraries
    sweep(specs[:250], workers=1, batch_size=125)
    times: dict[int, list[float]] = {1: [], 2: []}
    results = {}
    for _ in range(2):  # interleaved, the median of each
        for w in (1, 2):
            t0 = time.perf_counter()
            results[w] = sweep(specs, workers=w, batch_size=125)
            times[w].append(time.perf_counter() - t0)
    one, two = results[1], results[2]
    same = all(
        np.array_equal(one.metrics[k], two.metrics[k]) for k in one.metrics if k != "tick_time_s"
    )
    return {
        "one": statistics.median(times[1]),
        "two": statistics.median(times[2]),
        "identical": float(same),
    }


def light_log_memory(n: int, filter_name: str) -> dict[str, float]:
    """Peak resident memory of ``n`` robots for 60 s with metrics only, in a fresh process."""
    code = f"""
import resource, time, numpy as np
from bench.scale import corridor
from toolbox.avoidance import make_filter
from toolbox.controllers import PIDController
from toolbox.params import PIDParams, SimParams
from toolbox.simulate import simulate
rng = np.random.default_rng(0)
gains = [PIDParams(kp_lin=float(k)) for k in rng.uniform(0.2, 0.3, {n})]
t0 = time.perf_counter()
r = simulate(corridor(), PIDController(gains), make_filter({filter_name!r}),
             sim=SimParams(record_scans=False, log_every=0))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter() - t0,
      int(r.end_tick.sum()))
"""
    env = dict(os.environ, MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    ).stdout.split()
    return {
        "peak_bytes": float(out[0]) * 1024,
        "seconds": float(out[1]),
        "robot_ticks": float(out[2]),
    }


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    import platform
    from importlib.metadata import version

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    memory = 0.0
    try:
        with open("/proc/meminfo") as f:
            memory = (
                float(next(line.split()[1] for line in f if line.startswith("MemTotal"))) * 1024
            )
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_bytes": memory,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numpy": np.__version__,
        "casadi": version("casadi"),
        "numba": version("numba"),
        "osqp": version("osqp"),
    }


def write_results(path: str, rows: list[dict[str, Any]]) -> None:
    """``bench/results.json``: the machine and every figure, written atomically."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump({"machine": machine(), "figures": rows}, f, indent=1, default=float)
        f.write("\n")
    os.replace(tmp, path)


__all__ = [
    "corridor",
    "light_log_memory",
    "machine",
    "plant_rollout",
    "vfh_batches",
    "vfh_tick",
    "workers",
    "write_results",
]
