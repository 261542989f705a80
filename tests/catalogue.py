"""The catalogue of bad inputs: each one, where it enters, and the error it gets.

Every row is a test (``tests/test_catalogue.py``) and a row of the README's table, which a
test renders from this list and compares with the README, so the two cannot drift apart.
A library row names the exception and a fragment of its message; a CLI row the exit code and
a fragment of the one line on stderr.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolbox.avoidance import make_filter
from toolbox.compare import clutter_worlds, monte_carlo
from toolbox.controllers import MPCController, PIDController, make_controller
from toolbox.faults import corrupt, fault_streams
from toolbox.model import BatchStep, build_model, linearize, linearize_discrete, rk4
from toolbox.params import (
    DWAClassicParams,
    FaultParams,
    LidarParams,
    MPCParams,
    PIDParams,
    QPParams,
    RobotParams,
    SimParams,
    VFHParams,
    ZoneParams,
)
from toolbox.sensors import lidar_scan, ray_index, scan_from_returns
from toolbox.simulate import simulate
from toolbox.world import Scenario, load_scenario

NAN, INF = math.nan, math.inf


@dataclass(frozen=True)
class Case:
    """One bad input.

    Attributes
    ----------
    surface : str
        Where it enters: ``library`` or ``CLI``.
    given : str
        The input, as a user would write it.
    run : callable or list of str
        A library call, or the ``arbiter`` arguments.
    error : type or int
        The exception type (library) or the exit code (CLI).
    message : str
        A fragment of the message (of the stderr line for the CLI).
    """

    surface: str
    given: str
    run: Callable[[], Any] | list[str]
    error: type[Exception] | int
    message: str

    @property
    def error_text(self) -> str:
        """How the README names the error."""
        return f"exit {self.error}" if isinstance(self.error, int) else self.error.__name__


def _open() -> Scenario:
    return load_scenario("open_field")


def _step(command: Any, scan: Any = None, name: str = "vfh") -> Any:
    f = make_filter(name)
    scan = scan_from_returns({}) if scan is None else scan
    return f.step(
        np.asarray(command, dtype=float), scan, np.zeros((1, 5)), np.ones((1, 2)), f.init(1)
    )


def _file(name: str, make: Callable[[str], object]) -> str:
    """A scenario file made by ``make(path)`` in a fresh temporary folder; its path."""
    path = os.path.join(tempfile.mkdtemp(prefix="catalogue-"), name)
    make(path)
    return path


def _sparse(path: str, size: int) -> None:
    with open(path, "wb") as f:  # a sparse file: its size on paper, nothing on the disk
        f.truncate(size)


def _deep(path: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write('name = "deep"\nstart = [0, 0, 0]\ngoal = [1, 0]\nx = ' + "[" * 10**5 + "]" * 10**5)


def _obstacles(n: int) -> Any:
    """``n`` small circles in a row well away from the start and the goal."""
    return np.column_stack([20.0 + 0.5 * np.arange(n), np.full(n, 5.0), np.full(n, 0.1)])


def _lib(given: str, run: Callable[[], Any], error: type[Exception], message: str) -> Case:
    return Case("library", given, run, error, message)


def _cli(given: str, argv: list[str], message: str, code: int = 2) -> Case:
    return Case("CLI", given, argv, code, message)


LIBRARY: list[Case] = [
    # Parameters: every field checked on construction, naming class, field, value, range.
    _lib(
        "`RobotParams(k_act=-1.0)`",
        lambda: RobotParams(k_act=-1.0),
        ValueError,
        "RobotParams.k_act must be finite and > 0, got -1.0",
    ),
    _lib(
        "`RobotParams(v_max=nan)`",
        lambda: RobotParams(v_max=NAN),
        ValueError,
        "RobotParams.v_max must be finite and > 0, got nan",
    ),
    _lib(
        "`RobotParams(robot_radius=inf)`",
        lambda: RobotParams(robot_radius=INF),
        ValueError,
        "RobotParams.robot_radius must be finite and > 0, got inf",
    ),
    _lib(
        '`RobotParams(v_max="1")`',
        lambda: RobotParams(v_max="1"),
        ValueError,  # type: ignore[arg-type]
        "RobotParams.v_max must be a real number, got str '1'",
    ),
    _lib(
        "`LidarParams(range_min=1.0, range_max=0.5)`",
        lambda: LidarParams(range_min=1.0, range_max=0.5),
        ValueError,
        "LidarParams.range_max must be > range_min = 1.0, got 0.5",
    ),
    _lib(
        "`LidarParams(n_rays=0)`",
        lambda: LidarParams(n_rays=0),
        ValueError,
        "LidarParams.n_rays must be >= 1, got 0",
    ),
    _lib(
        "`LidarParams(noise_std=-0.1)`",
        lambda: LidarParams(noise_std=-0.1),
        ValueError,
        "LidarParams.noise_std must be finite and >= 0, got -0.1",
    ),
    _lib(
        "`SimParams(dt=0)`",
        lambda: SimParams(dt=0.0),
        ValueError,
        "SimParams.dt must be finite and > 0, got 0.0",
    ),
    _lib(
        "`SimParams(stall_window=0.01)` (less than a tick)",
        lambda: SimParams(stall_window=0.01),
        ValueError,
        "SimParams.stall_window must be at least one tick (dt = 0.02 s), got 0.01",
    ),
    _lib(
        "`SimParams(log_every=-1)`",
        lambda: SimParams(log_every=-1),
        ValueError,
        "SimParams.log_every must be >= 0, got -1",
    ),
    _lib(
        '`SimParams(backend="gpu")`',
        lambda: SimParams(backend="gpu"),
        ValueError,  # type: ignore[arg-type]
        "SimParams.backend must be one of 'auto', 'c', 'vm', got 'gpu'",
    ),
    _lib(
        "`PIDParams(kp_lin=7.0)` (SPEC range 0.1–5)",
        lambda: PIDParams(kp_lin=7.0),
        ValueError,
        "PIDParams.kp_lin must be in [0.1, 5.0], got 7.0",
    ),
    _lib(
        "`ZoneParams(r_crit=1.0)` (above r_warn)",
        lambda: ZoneParams(r_crit=1.0),
        ValueError,
        "ZoneParams",
    ),
    _lib(
        '`VFHParams(gap_rule="random")`',
        lambda: VFHParams(gap_rule="random"),
        ValueError,  # type: ignore[arg-type]
        "VFHParams.gap_rule must be one of 'widest', 'nearest_to_target', got 'random'",
    ),
    _lib(
        "`QPParams(gamma=0)`",
        lambda: QPParams(gamma=0.0),
        ValueError,
        "QPParams.gamma must be in (0.0, 1.0], got 0.0",
    ),
    _lib(
        "`FaultParams(nan=1.5)`",
        lambda: FaultParams(nan=1.5),
        ValueError,
        "FaultParams.nan must be in [0.0, 1.0], got 1.5",
    ),
    _lib(
        "`FaultParams(dropout=0.6, nan=0.6)`",
        lambda: FaultParams(dropout=0.6, nan=0.6),
        ValueError,
        "dropout + nan + spurious must be <= 1",
    ),
    _lib(
        "`FaultParams(frozen_after=-1)`",
        lambda: FaultParams(frozen_after=-1.0),
        ValueError,
        "FaultParams.frozen_after must be None (never) or finite and >= 0 [s], got -1.0",
    ),
    _lib(
        "`FaultParams(delay=1.5)`",
        lambda: FaultParams(delay=1.5),
        ValueError,  # type: ignore[arg-type]
        "FaultParams.delay must be an integer, got 1.5",
    ),
    # The simulator's boundary.
    _lib(
        '`simulate(world, pid, "vfh")` (a name for a filter)',
        lambda: simulate(_open(), PIDController(), "vfh"),
        TypeError,
        "simulate: avoidance must be a filter from toolbox.avoidance (make_filter(name))",
    ),
    _lib(
        '`simulate(world, "pid")`',
        lambda: simulate(_open(), "pid"),
        TypeError,
        "simulate: controller must be a controller from toolbox.controllers",
    ),
    _lib(
        "`simulate([], pid)`",
        lambda: simulate([], PIDController()),
        ValueError,
        "simulate: scenario must hold at least one Scenario, got an empty list",
    ),
    _lib(
        '`simulate("open_field", pid)`',
        lambda: simulate("open_field", PIDController()),  # type: ignore[arg-type]
        TypeError,
        "simulate: scenario must be a Scenario (load_scenario(name))",
    ),
    _lib(
        '`simulate(world, pid, sim={"dt": 0.02})`',
        lambda: simulate(_open(), PIDController(), sim={"dt": 0.02}),
        TypeError,  # type: ignore[arg-type]
        "simulate: sim must be a SimParams, got dict",
    ),
    _lib(
        "`dt = 1000 s` (beyond RK4's stability limit)",
        lambda: simulate(
            _open(), PIDController(dt=1000.0), sim=SimParams(dt=1000.0, stall_window=5000.0)
        ),
        ValueError,
        "SimParams.dt = 1000.0 s is beyond RK4's stability limit for this robot",
    ),
    _lib(
        "a controller built for another `dt`",
        lambda: simulate(_open(), PIDController(dt=0.01)),
        ValueError,
        "controller 'pid' is discretised for dt=0.01",
    ),
    _lib(
        "`LidarParams(rate=7)` (not a whole number of ticks)",
        lambda: simulate(_open(), PIDController(), lidar=LidarParams(rate=7.0)),
        ValueError,
        "LidarParams.rate = 7.0 Hz must divide the control rate 50 Hz",
    ),
    _lib(
        "a start at x = 1e16 m",
        lambda: simulate(Scenario(name="far", start=[1e16, 0, 0], goal=[0, 0]), PIDController()),
        ValueError,
        "scenario 'far': the start (1e+16, 0) lies beyond SimParams.position_bound",
    ),
    _lib(
        "a start heading of 1e19 rad",
        lambda: simulate(Scenario(name="spun", start=[0, 0, 1e19], goal=[1, 0]), PIDController()),
        ValueError,
        "scenario 'spun': the start heading 1e+19 rad must be within ±10000 rad",
    ),
    _lib(
        "`t_max = 1e12 s` (logs of 1.78 PiB)",
        lambda: simulate(
            Scenario(name="long", start=[0, 0, 0], goal=[1, 0], t_max=1e12), PIDController()
        ),
        ValueError,
        "simulate: the logs of 1 robot(s) over 50,000,000,000,000 ticks would need",
    ),
    _lib(
        "a start inside an obstacle",
        lambda: simulate(
            Scenario(name="in", start=[0, 0, 0], goal=[3, 0], obstacles=[[0.1, 0, 0.3]]),
            PIDController(),
        ),
        ValueError,
        "scenario 'in': the robot disc (radius 0.2 m) at the start (0, 0) overlaps",
    ),
    _lib(
        "`noise_seeds` of the wrong length",
        lambda: simulate(_open(), PIDController(), noise_seeds=[1, 2]),
        ValueError,
        "simulate: noise_seeds must hold 1 seeds, got 2",
    ),
    _lib(
        "a LiDAR whose `range_min` lies beyond the filter's `r_crit`",
        lambda: simulate(
            _open(), PIDController(), make_filter("vfh"), lidar=LidarParams(range_min=0.3)
        ),
        ValueError,
        "LidarParams.range_min = 0.3 m must be < the filter's ZoneParams.r_crit = 0.3 m",
    ),
    _lib(
        "`simulate(world, pid, n=0)`",
        lambda: simulate(_open(), PIDController(), n=0),
        ValueError,
        "n must be an integer >= 1",
    ),
    # The sensor and the filters.
    _lib(
        "`lidar_scan` with a NaN pose",
        lambda: lidar_scan([[NAN, 0, 0]], []),
        ValueError,
        "poses must be finite",
    ),
    _lib(
        "`lidar_scan` poses of shape (3,)",
        lambda: lidar_scan([0.0, 0.0, 0.0], []),
        ValueError,
        "poses must have shape (n, 3) or (n, 5), got (3,)",
    ),
    _lib(
        "an obstacle at x = inf",
        lambda: lidar_scan([[0, 0, 0]], [[INF, 0, 1]]),
        ValueError,
        "obstacles must be finite",
    ),
    _lib(
        "an obstacle of radius -1",
        lambda: lidar_scan([[0, 0, 0]], [[1, 0, -1]]),
        ValueError,
        "obstacles radii must be >= 0 (0 marks padding), got -1.0",
    ),
    _lib(
        "LiDAR noise without a generator",
        lambda: lidar_scan([[0, 0, 0]], [], LidarParams(noise_std=0.1)),
        ValueError,
        "lidar_scan: rng is required when LidarParams.noise_std > 0",
    ),
    _lib(
        "`ray_index(3.0)` (between two rays)",
        lambda: ray_index(3.0),
        ValueError,
        "angle_deg must be a ray's angle (multiples of 5 deg from -180), got 3.0",
    ),
    _lib(
        "faults with too few generators",
        lambda: corrupt(scan_from_returns({}, {}), FaultParams(nan=0.1), fault_streams([1])),
        ValueError,
        "corrupt: rngs must hold one generator per robot (2), got 1",
    ),
    _lib(
        "a filter handed a command of shape (2,)",
        lambda: _step([0.5, 0.0]),
        ValueError,
        "VFH: command must have shape (n, 2), got (2,)",
    ),
    _lib(
        "a filter handed ranges instead of a Scan",
        lambda: _step([[0.5, 0.0]], np.ones((1, 72))),
        ValueError,
        "VFH: scan must be a toolbox.sensors.Scan, got ndarray",
    ),
    _lib(
        '`make_filter("nope")`',
        lambda: make_filter("nope"),
        ValueError,
        "filter must be one of none, pf, dwa, vfh, qp, dwa_classic, got 'nope'",
    ),
    _lib(
        '`make_filter("vfh", PIDParams())`',
        lambda: make_filter("vfh", PIDParams()),
        ValueError,
        "VFH params must be VFHParams, got PIDParams",
    ),
    _lib(
        '`make_controller("nope")`',
        lambda: make_controller("nope"),
        ValueError,
        "controller must be one of p, pid, pp, sm, mpc, got 'nope'",
    ),
    # The model.
    _lib(
        "`linearize_discrete(rk4(model, 0.02), ..., dt=0.1)`",
        lambda: linearize_discrete(rk4(build_model(), 0.02), [0] * 5, [0, 0], dt=0.1),
        ValueError,
        "dt = 0.1 s does not match the step, which advances 0.02 s",
    ),
    _lib(
        "`linearize_discrete` of a non-Function",
        lambda: linearize_discrete("rk4", [0] * 5, [0, 0]),
        TypeError,  # type: ignore[arg-type]
        "step must be a casadi.Function from rk4() or euler(), got 'rk4'",
    ),
    _lib(
        "`linearize_discrete` at a NaN state",
        lambda: linearize_discrete(rk4(build_model(), 0.02), [NAN] * 5, [0, 0]),
        ValueError,
        "x0 must be 5 finite numbers [x, y, theta, v, omega]",
    ),
    _lib(
        "`rk4(model, dt=-1)`",
        lambda: rk4(build_model(), -1.0),
        ValueError,
        "dt must be finite and > 0 [s], got -1.0",
    ),
    _lib(
        "the batched step handed a state of shape (3,)",
        lambda: BatchStep(rk4(build_model(), 0.02), 2)(np.zeros(3), np.zeros((2, 2)), np.zeros(3)),
        ValueError,
        "input 'x' must have shape (2, 5) (or (5,), shared by the batch), got (3,)",
    ),
    # Worlds and scenarios.
    _lib(
        '`load_scenario("nope")`',
        lambda: load_scenario("nope"),
        ValueError,
        "scenario must be one of clutter, corridor_crossing, goal_behind, narrow_gap, office, "
        "open_field, polygons, single_obstacle, slalom, swap, u_trap or a .toml file, got 'nope'",
    ),
    _lib(
        "`Scenario(start=[0, 0])`",
        lambda: Scenario(name="s", start=[0, 0], goal=[1, 0]),
        ValueError,
        "scenario 's': start",
    ),
    _lib(
        "`Scenario(t_max=-1)`",
        lambda: Scenario(name="s", start=[0, 0, 0], goal=[1, 0], t_max=-1.0),
        ValueError,
        "scenario 's': t_max must be finite and > 0 [s], got -1.0",
    ),
    _lib(
        "a scenario with both a goal and a path",
        lambda: Scenario(name="s", start=[0, 0, 0], goal=[1, 0], path=[[0, 0], [1, 0]]),
        ValueError,
        "scenario 's': give exactly one of goal and path",
    ),
    _lib(
        "a scenario seed of -1",
        lambda: load_scenario("clutter", seed=-1),
        ValueError,
        "seed must be an integer >= 0, got -1",
    ),
    _lib(
        "`qp` discretised for dt 0.04 s, run at 0.02 s",
        lambda: simulate(_open(), PIDController(), make_filter("qp", QPParams(dt=0.04))),
        ValueError,
        "filter 'qp' is discretised for dt=0.04, the simulation runs at dt=0.02",
    ),
    _lib(
        "`qp` written for a robot of radius 0.3 m, the simulated one 0.2 m",
        lambda: simulate(
            _open(),
            PIDController(),
            make_filter("qp", QPParams(robot=RobotParams(robot_radius=0.3))),
        ),
        ValueError,
        "pass the same RobotParams to both",
    ),
    _lib(
        "an obstacle of radius 2e200 m",
        lambda: lidar_scan([[0.0, 0.0, 0.0]], [[1.0, 0.0, 2e200]]),
        ValueError,
        "obstacles coordinates and radii must be within ±1e+06 m",
    ),
    _lib(
        "a LiDAR pose heading of 1e18 rad",
        lambda: lidar_scan([[0.0, 0.0, 1e18]], [[1.0, 0.0, 0.1]]),
        ValueError,
        "poses' headings must be within ±1e+06 rad",
    ),
    _lib(
        "`clutter_worlds([1.5])` (a float seed)",
        lambda: clutter_worlds([1.5]),
        ValueError,
        "clutter_worlds: seeds must be integers >= 0, got float 1.5",
    ),
    _lib(
        'a scenario `name = "../../x"` (it becomes a file name)',
        lambda: Scenario(name="../../x", start=[0, 0, 0], goal=[1, 0]),
        ValueError,
        "scenario name must be a string of letters, digits and _ - . + #",
    ),
    _lib(
        "a scenario `name = 7` (not a string)",
        lambda: Scenario(name=7, start=[0, 0, 0], goal=[1, 0]),  # type: ignore[arg-type]
        ValueError,
        "not starting with . or -), got int 7",
    ),
    # The controllers' and filters' public boundary: shapes and batch sizes checked before
    # NumPy's inner lines see them.
    _lib(
        "`PIDController().step(np.zeros(5), ...)` (a 1-D state)",
        lambda: PIDController().step(np.zeros(5), np.zeros(2), PIDController().init(1)),
        ValueError,
        "PIDController.step: state must have shape (n, 5), got (5,)",
    ),
    _lib(
        "a controller's target of 3 values",
        lambda: PIDController().step(np.zeros((1, 5)), np.zeros((1, 3)), PIDController().init(1)),
        ValueError,
        "PIDController.step: target must have shape (1, 2) or (2,), got (1, 3)",
    ),
    _lib(
        "a controller's memory for another batch size",
        lambda: PIDController().step(np.zeros((2, 5)), np.zeros(2), PIDController().init(3)),
        ValueError,
        "memory.integral is for 3 robots, the state for 2; call init(2) for this batch",
    ),
    _lib(
        "`PIDController().init(-1)`",
        lambda: PIDController().init(-1),
        ValueError,
        "PIDController.init n must be an integer >= 1 (robots in the batch), got -1",
    ),
    _lib(
        "a filter's memory for another batch size (`vfh`)",
        lambda: make_filter("vfh").step(
            np.zeros((2, 2)),
            lidar_scan(np.zeros((2, 3)), [[1.0, 0.0, 0.2]]),
            np.zeros((2, 5)),
            np.zeros((2, 2)),
            make_filter("vfh").init(3),
        ),
        ValueError,
        "VFH: memory.histogram is for 3 robots, the commands for 2; call init(2) for this batch",
    ),
    _lib(
        '`make_filter("dwa_classic").init(0)`',
        lambda: make_filter("dwa_classic").init(0),
        ValueError,
        "DWAClassic.init n must be an integer >= 1 (robots in the batch), got 0",
    ),
    # Sizes: a count that sizes an allocation or a loop is bounded where it is given, before
    # any array is made or any loop starts (issue 21).
    _lib(
        "`MPCController(MPCParams(horizon=10**9))` (once a hang)",
        lambda: MPCController(MPCParams(horizon=10**9)),
        ValueError,
        "MPCParams.horizon must be in [2, 1000] (a size bound), got 1000000000",
    ),
    _lib(
        "`SimParams(stall_window=1e12)` (once 364 TiB asked for)",
        lambda: simulate(_open(), PIDController(), sim=SimParams(stall_window=1e12)),
        ValueError,
        "SimParams.stall_window must be at most 86400 s (a day; a window longer than the run "
        "never fires), got 1000000000000.0",
    ),
    _lib(
        "`QPParams(held_scans=10**9)`",
        lambda: QPParams(held_scans=10**9),
        ValueError,
        "QPParams.held_scans must be in [1, 100] (a size bound), got 1000000000",
    ),
    _lib(
        "`VFHParams(n_bins=10**10)`",
        lambda: make_filter("vfh", VFHParams(n_bins=10**10)),
        ValueError,
        "VFHParams.n_bins must be in [4, 3600] (a size bound), got 10000000000",
    ),
    _lib(
        "`LidarParams(n_rays=10**9)`",
        lambda: LidarParams(n_rays=10**9),
        ValueError,
        "LidarParams.n_rays must be in [1, 3600] (a size bound), got 1000000000",
    ),
    _lib(
        "`DWAClassicParams(n_v=10**5, n_omega=10**5)`",
        lambda: make_filter("dwa_classic", DWAClassicParams(n_v=10**5, n_omega=10**5)),
        ValueError,
        "DWAClassicParams.n_v must be in [2, 101] (a size bound), got 100000",
    ),
    _lib(
        "`DWAClassicParams(horizon=1e5)` (a million rollout steps)",
        lambda: DWAClassicParams(horizon=1e5),
        ValueError,
        "DWAClassicParams.horizon must be at most 200 rollout_dt = 20 s, got 100000.0",
    ),
    _lib(
        "`DWAClassicParams(n_v=101, horizon=10.0)` (one expression of 10,100 RK4 steps)",
        lambda: DWAClassicParams(n_v=101, horizon=10.0),
        ValueError,
        "DWAClassicParams: n_v x horizon steps must be at most 2200",
    ),
    # A model given as a name.
    _lib(
        '`rk4("unicycle", 0.02)`',
        lambda: rk4("unicycle", 0.02),  # type: ignore[arg-type]
        TypeError,
        "rk4: model must be a toolbox.model.Model from build_model(), got str 'unicycle'",
    ),
    _lib(
        '`linearize("unicycle", ...)`',
        lambda: linearize("unicycle", [0] * 5, [0, 0]),  # type: ignore[arg-type]
        TypeError,
        "linearize: model must be a toolbox.model.Model from build_model(), got str",
    ),
    _lib(
        '`BatchStep("rk4", 2)`',
        lambda: BatchStep("rk4", 2),  # type: ignore[arg-type]
        TypeError,
        "BatchStep: step must be a casadi.Function (a step from rk4() or euler()), got str",
    ),
    # Worlds too big to run, and files that are no scenario.
    _lib(
        "a scenario of 2,000,000 obstacles (2,000 once meant 50 s of silent compiling)",
        lambda: Scenario(
            name="many", start=[0, 0, 0], goal=[5, 0], obstacles=_obstacles(2_000_000)
        ),
        ValueError,
        "scenario 'many': obstacles must hold at most 1000000 circles, got 2000000",
    ),
    _lib(
        "a FIFO as the scenario file (once a wait for a writer, forever)",
        lambda: load_scenario(_file("world.toml", os.mkfifo)),
        ValueError,
        "cannot be read: it is not a regular file",
    ),
    _lib(
        "a 50 MB scenario file",
        lambda: load_scenario(_file("big.toml", lambda p: _sparse(p, 50 * 10**6))),
        ValueError,
        "is 50,000,000 bytes, more than the 1,048,576 a scenario file may hold",
    ),
    _lib(
        "a scenario file of arrays nested 100,000 deep (once a RecursionError)",
        lambda: load_scenario(_file("deep.toml", _deep)),
        ValueError,
        "is not valid TOML for a scenario: its arrays or tables are nested too deeply",
    ),
    _lib(
        '`monte_carlo(range(10**9), ["pid"], ["qp"])` (once hours making worlds, silently)',
        lambda: monte_carlo(range(10**9), ["pid"], ["qp"]),
        ValueError,
        "monte_carlo over 1,000,000,000 seeds needs at most",
    ),
]

CLI: list[Case] = [
    _cli(
        "`arbiter sweep --gain kp_lin=0.3 --gain kp_lin=0.5` (a gain twice)",
        ["sweep", "--gain", "kp_lin=0.3", "--gain", "kp_lin=0.5"],
        "--gain kp_lin is given twice",
    ),
    _cli(
        "`arbiter simulate --scenario nope --controller pid`",
        ["simulate", "--scenario", "nope", "--controller", "pid"],
        "arbiter simulate: error: scenario must be one of clutter,",
    ),
    _cli(
        "`arbiter simulate --controller nope`",
        ["simulate", "--controller", "nope"],
        "arbiter simulate: error: argument --controller: invalid choice: 'nope'",
    ),
    _cli(
        "`arbiter report nope`",
        ["report", "nope"],
        "arbiter report: error: report must be one of simulation, compare, stability, bode, "
        "figure-eight, tuning or all, got 'nope'",
    ),
    _cli(
        "`arbiter simulate ... --noise -1`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--noise", "-1"],
        "LidarParams.noise_std must be finite and >= 0, got -1.0",
    ),
    _cli(
        "`arbiter simulate ... --nan 2`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--nan", "2"],
        "FaultParams.nan must be in [0.0, 1.0], got 2.0",
    ),
    _cli(
        "`arbiter simulate ... --delay -1`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--delay", "-1"],
        "FaultParams.delay must be >= 0, got -1",
    ),
    _cli(
        "`arbiter simulate ... --frozen-after -1`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--frozen-after", "-1"],
        "FaultParams.frozen_after must be None (never) or finite and >= 0",
    ),
    _cli(
        "`arbiter simulate ... --spurious 0.6 --dropout 0.6`",
        [
            "simulate",
            "--scenario",
            "open_field",
            "--controller",
            "p",
            "--spurious",
            "0.6",
            "--dropout",
            "0.6",
        ],
        "dropout + nan + spurious must be <= 1",
    ),
    _cli(
        "`arbiter simulate ... --animate run.avi`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--animate", "run.avi"],
        "--animate must end in .gif or .mp4, got 'run.avi'",
    ),
    _cli(
        "`arbiter simulate ... --html run.txt`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--html", "run.txt"],
        "--html must end in .html or .htm, got 'run.txt'",
    ),
    _cli(
        "`arbiter simulate ... --out /dev/null/x` (below a file)",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--out", "/dev/null/x"],
        "--out '/dev/null/x' is not a folder this user can write in",
    ),
    _cli(
        "`arbiter simulate --scenario /etc` (a folder)",
        ["simulate", "--scenario", "/etc", "--controller", "p"],
        "scenario file '/etc' cannot be read",
    ),
    _cli(
        "`arbiter simulate --scenario clutter --seed -1`",
        ["simulate", "--scenario", "clutter", "--controller", "p", "--seed", "-1"],
        "clutter seed must be an integer >= 0, got -1",
    ),
    _cli(
        "`arbiter simulate ... --max-memory 0`",
        ["simulate", "--scenario", "open_field", "--controller", "p", "--max-memory", "0"],
        "argument --max-memory: must be a number > 0, got '0'",
    ),
    _cli(
        "`arbiter compare --seeds 0`",
        ["compare", "--seeds", "0"],
        "--seeds must be >= 1 and --first-seed >= 0, got 0 and 0",
    ),
    _cli(
        "`arbiter compare --controllers pid,pid`",
        ["compare", "--controllers", "pid,pid"],
        "--controllers lists a name twice: 'pid,pid'",
    ),
    _cli(
        "`arbiter compare --filters fog`",
        ["compare", "--filters", "fog"],
        "--filters must be a comma-separated list of none, pf, dwa, vfh, qp, dwa_classic, "
        "got 'fog'",
    ),
    _cli(
        "`arbiter compare --seeds 100000` (weeks of work)",
        ["compare", "--seeds", "100000"],
        "more than the memory limit of",
    ),
    _cli(
        "`arbiter sweep --gain kp_lin`",
        ["sweep", "--gain", "kp_lin"],
        "--gain must look like NAME=V1,V2,..., got 'kp_lin'",
    ),
    _cli(
        "`arbiter sweep --seeds 0`",
        ["sweep", "--seeds", "0"],
        "--seeds must be >= 1 and --first-seed >= 0",
    ),
    _cli(
        "`arbiter sweep --workers 0`",
        ["sweep", "--workers", "0"],
        "argument --workers: must be an integer >= 1, got '0'",
    ),
    _cli(
        "`arbiter rerun /nonexistent.npz`",
        ["rerun", "/nonexistent.npz"],
        "'/nonexistent.npz' does not exist",
    ),
    _cli(
        "`arbiter simulate --scenario /dev/zero` (once read forever)",
        ["simulate", "--scenario", "/dev/zero", "--controller", "p"],
        "scenario file '/dev/zero' cannot be read: it is not a regular file",
    ),
    _cli(
        "`arbiter sweep --seeds 1000000000` (once a list of a billion seeds first)",
        ["sweep", "--seeds", "1000000000"],
        "a sweep of 1,000,000,000 runs needs",
    ),
    _cli(
        "`arbiter compare --seeds 1000000000` (once a list of a billion worlds first)",
        ["compare", "--seeds", "1000000000"],
        "comparing 30 combinations on 1000000000 world(s) needs",
    ),
    _cli(
        "`arbiter report compare --bogus`",
        ["report", "compare", "--bogus"],
        "unrecognized arguments: --bogus",
    ),
]

CATALOGUE: list[Case] = LIBRARY + CLI


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render() -> str:
    """The README's table of the catalogue (between its markers)."""
    lines = ["| # | where | input | error |", "|---|---|---|---|"]
    for i, case in enumerate(CATALOGUE, 1):
        lines.append(
            f"| {i} | {case.surface} | {_cell(case.given)} | {case.error_text}: "
            f"`{_cell(case.message)}` |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover - `python -m tests.catalogue` prints the table
    print(render(), end="")
