"""Peer simulators timed on the arbiter's world: the wall time of one IR-SIM step.

IR-SIM (``pip`` package ``ir-sim``, module ``irsim``) is an optional dependency of the
benchmarks, imported only when :func:`irsim_step_seconds` runs. Its world is built to match
the arbiter's: a 50 Hz step, one differential-drive disc of radius 0.2 m and the 72-ray LiDAR
(``φ_k = -π + 2π k / 72``, SPEC's range limits, no noise) among static circles, driven toward the
goal by IR-SIM's own ``dash`` behaviour so that every step moves the robot and casts a scan.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import math
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.params import DT, LidarParams, RobotParams

# The arbiter's robot and LiDAR, read from its parameter sets (SPEC defaults).
STEP_TIME = DT  # [s], the 50 Hz tick
ROBOT_RADIUS = RobotParams().robot_radius  # [m]
V_MAX = RobotParams().v_max  # [m/s]
W_MAX = RobotParams().omega_max  # [rad/s]
N_BEAMS = LidarParams().n_rays
RANGE_MIN = LidarParams().range_min  # [m]
RANGE_MAX = LidarParams().range_max  # [m]
WARMUP_STEPS = 5
WORLD_MARGIN = 2.0  # [m] of free space around everything the world holds

_INSTALL_HINT = (
    "IR-SIM is not installed; install the optional 'bench' group: pip install -e '.[bench]'"
)


def _import_irsim() -> tuple[Any, Any]:
    """Import IR-SIM and PyYAML without opening a window or changing the plot backend.

    Returns
    -------
    irsim, yaml : module
        The IR-SIM package and the YAML library it reads its worlds with.

    Raises
    ------
    ImportError
        If IR-SIM is not installed.

    Notes
    -----
    On import, IR-SIM calls ``matplotlib.use`` with ``TkAgg``, then ``Qt5Agg``, then ``Agg``,
    whatever ``MPLBACKEND`` says, and prints every backend that fails. The prints are
    swallowed and the backend in use before the import is put back.
    """
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    backend = matplotlib.get_backend()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            irsim = importlib.import_module("irsim")
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc
    if matplotlib.get_backend() != backend:
        matplotlib.use(backend)
    return irsim, importlib.import_module("yaml")


def _world_config(obstacles: np.ndarray, start: np.ndarray, goal: np.ndarray) -> dict[str, Any]:
    """The IR-SIM world of the arbiter: its YAML document as a dictionary.

    Parameters
    ----------
    obstacles : ndarray, shape (m, 3)
        Circles ``[x, y, radius]``.
    start : ndarray, shape (3,)
        Start pose ``[x, y, θ]``.
    goal : ndarray, shape (2,)
        Goal position ``[x, y]``.

    Returns
    -------
    dict
        The ``world``, ``robot`` and ``obstacle`` blocks of an IR-SIM world file.
    """
    xs = np.concatenate(
        ([start[0], goal[0]], obstacles[:, 0] - obstacles[:, 2], obstacles[:, 0] + obstacles[:, 2])
    )
    ys = np.concatenate(
        ([start[1], goal[1]], obstacles[:, 1] - obstacles[:, 2], obstacles[:, 1] + obstacles[:, 2])
    )
    x_lo, x_hi = float(xs.min()) - WORLD_MARGIN, float(xs.max()) + WORLD_MARGIN
    y_lo, y_hi = float(ys.min()) - WORLD_MARGIN, float(ys.max()) + WORLD_MARGIN
    config: dict[str, Any] = {
        "world": {
            "width": x_hi - x_lo,
            "height": y_hi - y_lo,
            "offset": [x_lo, y_lo],
            "step_time": STEP_TIME,
            "sample_time": STEP_TIME,
            "control_mode": "auto",
            "collision_mode": "stop",
        },
        "robot": [
            {
                "kinematics": {"name": "diff"},
                "shape": {"name": "circle", "radius": ROBOT_RADIUS},
                "state": [float(v) for v in start],
                "goal": [float(goal[0]), float(goal[1]), 0.0],
                "vel_min": [-V_MAX, -W_MAX],
                "vel_max": [V_MAX, W_MAX],
                "behavior": {"name": "dash"},
                "sensors": [
                    {
                        "name": "lidar2d",
                        "number": N_BEAMS,
                        # IR-SIM spreads its beams from -span/2 to +span/2 inclusive, so a
                        # span of 2π would cast the ray at ±π twice; 71/72 of the circle with
                        # a mounting yaw of -π/72 gives the arbiter's -π + 2π k / 72.
                        "angle_range": 2.0 * math.pi * (N_BEAMS - 1) / N_BEAMS,
                        "offset": [0.0, 0.0, -math.pi / N_BEAMS],
                        "range_min": RANGE_MIN,
                        "range_max": RANGE_MAX,
                        "noise": False,
                    }
                ],
            }
        ],
    }
    if len(obstacles):
        config["obstacle"] = [
            {
                "number": len(obstacles),
                "distribution": {"name": "manual"},
                "state": [[float(x), float(y), 0.0] for x, y, _ in obstacles],
                "shape": [{"name": "circle", "radius": float(r)} for r in obstacles[:, 2]],
            }
        ]
    return config


def irsim_step_seconds(
    obstacles: np.ndarray,
    start: Sequence[float],
    goal: Sequence[float],
    steps: int = 300,
    repeats: int = 5,
) -> dict[str, float]:
    """Wall time of one ``env.step()`` of IR-SIM in a world equivalent to the arbiter's.

    The world file is written to a temporary directory and loaded headless (no figure, no
    window, no animation, errors-only logging). Each repeat resets the environment, runs
    a few warm-up steps, then times ``steps`` calls of ``env.step()`` one by one; when the
    robot arrives or collides the environment is reset (untimed) and timing goes on, so
    every repeat times exactly ``steps`` steps.

    Parameters
    ----------
    obstacles : ndarray, shape (m, 3)
        Static circles ``[x, y, radius]`` [m].
    start : sequence of float
        Start pose ``[x, y, θ]`` [m, m, rad].
    goal : sequence of float
        Goal ``[x, y]`` [m]; further entries are ignored.
    steps : int, optional
        Steps timed per repeat.
    repeats : int, optional
        Number of repeats.

    Returns
    -------
    dict of str to float
        ``median`` and ``p99``: the median and 99th percentile of the step time over all
        timed steps [s]; ``steps``: the number of timed steps; ``beams``: the beam count
        of the robot's LiDAR as IR-SIM configured it; ``lidar_hits``: beams of the first
        scan, at the start pose, shorter than the maximum range; ``resets``: resets after an
        arrival or a collision while timing.

    Raises
    ------
    ImportError
        If IR-SIM is not installed.
    ValueError
        If an argument has the wrong shape or is out of range.
    RuntimeError
        If the robot is done (arrived or in collision) right at the start.

    Notes
    -----
    One ``env.step()`` runs the ``dash`` behaviour of the robot, integrates its unicycle
    model, rebuilds the STRtree of all object geometries, casts the 72 beams against the
    circles the tree returns (each a 64-gon in IR-SIM), and tests every object for
    collision and arrival. It draws nothing.
    """
    circles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    pose = np.asarray(start, dtype=float)
    target = np.asarray(goal, dtype=float)[:2]
    if pose.shape != (3,):
        raise ValueError(f"start must be [x, y, theta], got shape {pose.shape}")
    if target.shape != (2,):
        raise ValueError(f"goal must be [x, y], got shape {target.shape}")
    if not (np.isfinite(circles).all() and np.isfinite(pose).all() and np.isfinite(target).all()):
        raise ValueError("obstacles, start and goal must be finite")
    if steps < 1 or repeats < 1:
        raise ValueError(f"steps and repeats must be >= 1, got {steps} and {repeats}")

    irsim, yaml = _import_irsim()
    samples: list[float] = []
    resets = 0
    with tempfile.TemporaryDirectory(prefix="irsim_peer_") as tmp:
        world_file = Path(tmp) / "arbiter_peer.yaml"  # names the world too
        world_file.write_text(
            yaml.safe_dump(
                _world_config(circles, pose, target), sort_keys=False, default_flow_style=None
            )
        )
        env = irsim.make(
            str(world_file),
            display=False,
            headless=True,
            save_ani=False,
            full=False,
            log_file=None,
            log_level="ERROR",
            seed=0,
        )
        try:
            lidar = env.robot.lidar
            beams = int(lidar.number)
            # The environment takes its first scan when it is built, before any step.
            lidar_hits = int(np.count_nonzero(lidar.range_data < lidar.range_max))
            for _ in range(repeats):
                env.reset()
                if env.done():
                    raise RuntimeError("the robot starts at its goal or in collision")
                for _ in range(WARMUP_STEPS):
                    env.step()
                    if env.done():
                        env.reset()
                for _ in range(steps):
                    t0 = time.perf_counter()
                    env.step()
                    samples.append(time.perf_counter() - t0)
                    if env.done():
                        env.reset()
                        resets += 1
        finally:
            env.end(ending_time=0.0)

    return {
        "median": float(np.median(samples)),
        "p99": float(np.percentile(samples, 99)),
        "steps": len(samples),
        "beams": beams,
        "lidar_hits": lidar_hits,
        "resets": resets,
    }
