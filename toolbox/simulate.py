"""The closed loop of SPEC §7 for a batch of robots in lockstep.

Each tick (dt = 0.02 s)::

    target → controller → clamp → avoidance filter → clamp → RK4 step → collision, goal, stall
    LiDAR scan every ``1 / (rate dt)`` ticks (every fifth at 10 Hz), held in between

A batch may mix gain sets (a controller built from a sequence of parameter sets), worlds (a
sequence of scenarios) and robots (a sequence of :class:`~toolbox.params.RobotParams`); every
robot's run is exactly what a run of that robot alone gives.

Examples
--------
>>> from toolbox.controllers import PIDController
>>> from toolbox.world import load_scenario
>>> result = simulate(load_scenario("open_field"), PIDController())
>>> result.outcome.tolist(), bool(result.end_time[0] < 20.0)
(['goal'], True)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import PassThrough
from toolbox.codegen import compile_function
from toolbox.controllers.base import clamp
from toolbox.controllers.law import clamp_expression
from toolbox.model import MappedFunction, build_model, rk4
from toolbox.params import LidarParams, RobotParams, SimParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.trajectories import lookahead_index, remaining_length
from toolbox.world import Scenario, clearance, validate_scenario

__all__ = ["OUTCOMES", "RunResult", "simulate"]

#: Outcome of a run; ``running`` only inside the loop.
OUTCOMES = ("running", "goal", "collision", "stalled", "timeout")
_RUNNING, _GOAL, _COLLISION, _STALLED, _TIMEOUT = range(len(OUTCOMES))


@dataclass(frozen=True, eq=False)
class RunResult:
    """Time-major logs and outcome of a batch of closed-loop runs.

    ``T`` is the number of ticks simulated (until every robot ended), ``n`` the batch size.
    After a robot's run ends its state is frozen and its commands read zero.

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Time of each logged state [s].
    states : ndarray, shape (T + 1, n, 5)
        States ``[x, y, θ, v, ω]``.
    targets : ndarray, shape (T, n, 2)
        Target handed to the controller on each tick (goal or look-ahead point) [m].
    commands_raw, commands_filtered, commands : ndarray, shape (T, n, 2)
        Controller output (before any clamp), avoidance output, and the clamped command
        applied to the plant.
    controller_memory, filter_memory : dict of str to ndarray
        Each memory field logged after every tick, shape ``(T, n, ...)`` (for example the state
        machine's ``mode``).
    target_index : ndarray of int, shape (T, n)
        Look-ahead waypoint index of path runs (zeros for point-to-point runs).
    scan_ticks : ndarray of int, shape (S,)
        Ticks at which a new scan was taken.
    scans : ndarray, shape (S, n, n_rays), or None
        The ranges of those scans (None when ``SimParams.record_scans`` is off).
    final_scan : Scan
        The last scan of the run.
    outcome : ndarray of str, shape (n,)
        ``goal``, ``collision``, ``stalled`` or ``timeout`` per robot.
    end_tick : ndarray of int, shape (n,)
        Ticks each robot ran; its run ends at ``end_tick * dt``.
    obstacles : ndarray, shape (m, 3) or (n, m, 3)
        The worlds (radius 0 is padding).
    goals : ndarray, shape (n, 2)
        Final goal of each robot [m].
    robot_radius : ndarray, shape (n,)
        Disc radius per robot [m].
    limits : ndarray, shape (n, 2)
        ``[v_max, omega_max]`` per robot, the clamp's limits [m/s, rad/s].
    clamp_before_filter : bool
        Whether the filter was handed the clamped controller output
        (``SimParams.clamp_before_filter``); see :attr:`filter_inputs`.
    tick_seconds : ndarray, shape (T,)
        Wall time of each batch tick [s] (not deterministic; not part of the result's identity).
    scenario_names : tuple of str
        One per robot.
    controller, filter : str
        Registry names.
    dt : float
        Tick [s].
    range_max : float
        The LiDAR's ``range_max`` [m]: a recorded range there had no return.
    backend : {"c", "vm"}
        How the tick's CasADi Functions ran: compiled C or CasADi's virtual machine.
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    targets: NDArray[np.float64]
    commands_raw: NDArray[np.float64]
    commands_filtered: NDArray[np.float64]
    commands: NDArray[np.float64]
    controller_memory: dict[str, NDArray[Any]]
    filter_memory: dict[str, NDArray[Any]]
    target_index: NDArray[np.int_]
    scan_ticks: NDArray[np.int_]
    scans: NDArray[np.float64] | None
    final_scan: Scan
    outcome: NDArray[np.str_]
    end_tick: NDArray[np.int_]
    obstacles: NDArray[np.float64]
    goals: NDArray[np.float64]
    robot_radius: NDArray[np.float64]
    limits: NDArray[np.float64]
    clamp_before_filter: bool
    tick_seconds: NDArray[np.float64]
    scenario_names: tuple[str, ...]
    controller: str
    filter: str
    dt: float
    range_max: float = 10.0
    backend: str = "vm"

    @property
    def n(self) -> int:
        """Batch size."""
        return int(self.states.shape[1])

    @property
    def filter_inputs(self) -> NDArray[np.float64]:
        """The commands the avoidance filter was handed, shape (T, n, 2).

        The controller's output clamped to :attr:`limits` (or as it was, when the run did not
        clamp before the filter); compare with :attr:`commands_filtered` to see what the
        filter changed.
        """
        if not self.clamp_before_filter:
            return self.commands_raw
        return np.clip(self.commands_raw, -self.limits[None], self.limits[None])

    @property
    def end_time(self) -> NDArray[np.float64]:
        """Time at which each robot's run ended [s], shape (n,)."""
        return np.asarray(self.end_tick * self.dt)

    def scan_at(self, tick: int, robot: int = 0) -> Scan:
        """The scan robot ``robot``'s filter was handed at ``tick`` (held since it was taken).

        Parameters
        ----------
        tick : int
            Tick, ``0 <= tick < T``.
        robot : int
            Robot index.

        Returns
        -------
        Scan
            A batch of one, with the pose it was taken from.

        Raises
        ------
        ValueError
            When the run did not record its scans (``SimParams.record_scans``) or the tick is
            out of range.
        """
        if self.scans is None:
            raise ValueError("scan_at needs a run with SimParams.record_scans on")
        if not 0 <= tick < self.commands.shape[0]:
            raise ValueError(f"tick must be in [0, {self.commands.shape[0]}), got {tick}")
        held = int(np.searchsorted(self.scan_ticks, tick, side="right") - 1)
        ranges = self.scans[held, robot][None]
        pose = self.states[int(self.scan_ticks[held]), robot, :3][None]
        return Scan(ranges, ranges >= self.range_max, self.final_scan.angles, pose)

    def robot(self, i: int) -> RunResult:
        """The run of robot ``i`` alone: a batch of one, trimmed to its own end.

        Parameters
        ----------
        i : int
            Robot index.

        Returns
        -------
        RunResult
        """
        if not -self.n <= i < self.n:
            raise ValueError(f"robot index must be in [0, {self.n}), got {i}")
        i = i % self.n
        k = int(self.end_tick[i])
        s = slice(i, i + 1)
        scan_sel = self.scan_ticks < max(k, 1)
        return replace(
            self,
            t=self.t[: k + 1],
            states=self.states[: k + 1, s],
            targets=self.targets[:k, s],
            commands_raw=self.commands_raw[:k, s],
            commands_filtered=self.commands_filtered[:k, s],
            commands=self.commands[:k, s],
            controller_memory={key: v[:k, s] for key, v in self.controller_memory.items()},
            filter_memory={key: v[:k, s] for key, v in self.filter_memory.items()},
            target_index=self.target_index[:k, s],
            scan_ticks=self.scan_ticks[scan_sel],
            scans=None if self.scans is None else self.scans[scan_sel][:, s],
            final_scan=Scan(
                self.final_scan.ranges[s],
                self.final_scan.no_return[s],
                self.final_scan.angles,
                self.final_scan.poses[s],
            ),
            outcome=self.outcome[s],
            end_tick=self.end_tick[s],
            obstacles=self.obstacles if self.obstacles.ndim == 2 else self.obstacles[s],
            goals=self.goals[s],
            robot_radius=self.robot_radius[s],
            limits=self.limits[s],
            tick_seconds=self.tick_seconds[:k],
            scenario_names=(self.scenario_names[i],),
        )


def _broadcast(items: Any, n: int, who: str) -> list[Any]:
    if isinstance(items, Sequence) and not isinstance(items, str):
        if len(items) not in (1, n):
            raise ValueError(f"{who} must be one or {n} items to match the batch, got {len(items)}")
        return list(items) * (n if len(items) == 1 else 1)
    return [items] * n


def _batch_size(scenario: Any, controller: Any, robot: Any, n: int | None) -> int:
    sizes = {
        "scenario": len(scenario) if isinstance(scenario, Sequence) else None,
        "controller": getattr(controller, "batch_size", None),
        "robot": len(robot) if isinstance(robot, Sequence) else None,
    }
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        sizes["n"] = int(n)
    known = {k: v for k, v in sizes.items() if v is not None and v != 1}
    if len(set(known.values())) > 1:
        raise ValueError(f"batch sizes disagree: {', '.join(f'{k}={v}' for k, v in known.items())}")
    return next(iter(known.values()), 1)


def _stack_obstacles(scenarios: list[Scenario]) -> NDArray[np.float64]:
    first = scenarios[0].obstacles
    if all(s.obstacles is first or np.array_equal(s.obstacles, first) for s in scenarios):
        return first
    m = max(s.obstacles.shape[0] for s in scenarios)
    out = np.zeros((len(scenarios), m, 3))  # radius 0 rows are padding
    for i, s in enumerate(scenarios):
        out[i, : s.obstacles.shape[0]] = s.obstacles
    return out


class _Log:
    """Preallocated time-major logs of NamedTuple memories."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self.arrays: dict[str, NDArray[Any]] = {}

    def put(self, k: int, memory: Any) -> None:
        # A memory may carry fields that are not per-tick data (a solver's workspace); its
        # ``unlogged()`` names them.
        skip = memory.unlogged() if hasattr(memory, "unlogged") else ()
        for key, value in memory._asdict().items():
            if key in skip:
                continue
            value = np.asarray(value)
            if key not in self.arrays:
                self.arrays[key] = np.zeros((self.ticks, *value.shape), dtype=value.dtype)
            self.arrays[key][k] = value

    def trimmed(self, k: int) -> dict[str, NDArray[Any]]:
        return {key: v[:k] for key, v in self.arrays.items()}


class _TickFunctions:
    """The tick's CasADi Functions for one controller law, sample time and backend.

    ``fused`` is the whole tick when no filter sits in the loop: law and clamp, the identity
    filter, the clamp again and the RK4 step, and the distance to the goal from the new state,
    in one call: ``(x, target, memory, gains, limits, p, goal) -> [raw, seen, command,
    x_next, memory_next, d_goal]`` stacked in one row per robot. With a filter the tick is
    split around it: ``pre`` ``(x, target, memory, gains, limits) -> [raw, seen,
    memory_next]`` and ``post`` ``(filtered, limits, x, p, goal) -> [command, x_next,
    d_goal]``. ``seen`` is the command the filter is handed: the clamped law output, or the
    raw one when ``SimParams.clamp_before_filter`` is off.
    """

    def __init__(
        self, law: ca.Function | None, memory_size: int, dt: float, clamp_first: bool, backend: str
    ) -> None:
        step = rk4(build_model(), dt)
        x, target = ca.SX.sym("x", 5), ca.SX.sym("target", 2)
        limits, p, goal = ca.SX.sym("limits", 2), ca.SX.sym("p", 3), ca.SX.sym("goal", 2)
        filtered = ca.SX.sym("filtered", 2)
        post_command = clamp_expression(filtered, limits)
        post_x = step(x, post_command, p)
        post_goal = ca.hypot(goal[0] - post_x[0], goal[1] - post_x[1])
        functions = {
            "post": ca.Function(
                "tick_post",
                [filtered, limits, x, p, goal],
                [ca.densify(ca.vertcat(post_command, post_x, post_goal))],
            ),
        }
        if law is not None:  # a controller written in CasADi; a hand-written one runs as is
            memory = ca.SX.sym("memory", memory_size)
            gains = ca.SX.sym("gains", law.size1_in(3))
            raw, clamped, memory_next = law(x, target, memory, gains, limits)
            seen = clamped if clamp_first else raw
            command = clamp_expression(seen, limits)
            x_next = step(x, command, p)
            d_goal = ca.hypot(goal[0] - x_next[0], goal[1] - x_next[1])
            functions["fused"] = ca.Function(
                "tick_fused",
                [x, target, memory, gains, limits, p, goal],
                [ca.densify(ca.vertcat(raw, seen, command, x_next, memory_next, d_goal))],
            )
            functions["pre"] = ca.Function(
                "tick_pre",
                [x, target, memory, gains, limits],
                [ca.densify(ca.vertcat(raw, seen, memory_next))],
            )
        self.path = "vm"
        if backend != "vm":
            compiled = {k: compile_function(f) for k, f in functions.items()}
            if all(f is not None for f in compiled.values()):
                functions = {k: f for k, f in compiled.items() if f is not None}
                self.path = "c"
            elif backend == "c":
                raise ValueError("SimParams.backend = 'c' needs a C compiler; none was found")
        self.functions = functions
        self._mapped: dict[tuple[str, int], MappedFunction] = {}

    def mapped(self, kind: str, n: int) -> MappedFunction:
        """``kind`` mapped over ``n`` robots (built once per size)."""
        key = (kind, n)
        if key not in self._mapped:
            self._mapped[key] = MappedFunction(self.functions[kind], n)
        return self._mapped[key]


_TICKS: dict[tuple[Any, ...], _TickFunctions] = {}
_FUSED_INPUTS = ("x", "target", "memory", "gains", "limits", "p", "goal")


def _tick_functions(controller: Any, dt: float, clamp_first: bool, backend: str) -> _TickFunctions:
    # Building and compiling the Functions costs milliseconds to a second; sweeps reuse them.
    law_key = None if controller is None else controller.law_key
    key = (law_key, dt, clamp_first, backend)
    if key not in _TICKS:
        if len(_TICKS) > 32:
            _TICKS.clear()
        _TICKS[key] = (
            _TickFunctions(None, 0, dt, clamp_first, backend)
            if controller is None
            else _TickFunctions(controller.law, controller.memory_size, dt, clamp_first, backend)
        )
    return _TICKS[key]


def _bucket(n: int, size: int) -> int:
    """Rows a compacted batch of ``n`` live robots is computed on.

    ``n`` rounded up to a multiple of an eighth of its power of two (at most 12.5 % of the
    rows are padding), and at most ``size``: a sweep builds a few dozen mapped Functions,
    not one per count of live robots.
    """
    grain = max(1 << max(n.bit_length() - 4, 0), 1)
    return min(size, -(-n // grain) * grain)


def simulate(
    scenario: Scenario | Sequence[Scenario],
    controller: Any,
    avoidance: Any = None,
    *,
    robot: RobotParams | Sequence[RobotParams] | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    n: int | None = None,
) -> RunResult:
    """Simulate the closed loop of SPEC §7 for a batch of robots in lockstep.

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        One world for every robot, or one per robot (point-to-point and path runs are not
        mixed; path runs share one path).
    controller : Controller
        From :mod:`toolbox.controllers`; built from a sequence of gain sets it defines the
        batch size.
    avoidance : Filter, optional
        From :mod:`toolbox.avoidance`; the identity filter when omitted.
    robot : RobotParams or sequence of RobotParams, optional
        Physical parameters, shared or per robot; SPEC defaults when omitted.
    lidar : LidarParams, optional
        Sensor; SPEC defaults when omitted.
    sim : SimParams, optional
        Tick, stall detection and logging; SPEC defaults when omitted.
    n : int, optional
        Batch size when nothing else sets it (for identical robots).

    Returns
    -------
    RunResult
        Logs and outcome; each robot's run ends at the goal, at a collision, when it stalls
        (less than ``stall_progress`` closer to the goal over ``stall_window``), or at its
        scenario's ``t_max``.

    Raises
    ------
    ValueError
        On mismatched batch sizes, a controller discretised for another ``dt``, a scan rate
        that is not a whole number of ticks, or a start or goal inside an obstacle.
    """
    sim = sim or SimParams()
    lidar = lidar or LidarParams()
    avoidance = avoidance or PassThrough()
    robot = robot or RobotParams()
    if abs(controller.dt - sim.dt) > 1e-12:
        raise ValueError(
            f"controller {controller.name!r} is discretised for dt={controller.dt!r}, "
            f"the simulation runs at dt={sim.dt!r}"
        )
    scan_every_f = 1.0 / (lidar.rate * sim.dt)
    scan_every = round(scan_every_f)
    if scan_every < 1 or abs(scan_every_f - scan_every) > 1e-9:
        raise ValueError(
            f"LidarParams.rate = {lidar.rate!r} Hz must divide the control rate {1 / sim.dt:g} Hz "
            "into a whole number of ticks"
        )
    size = _batch_size(scenario, controller, robot, n)
    scenarios = _broadcast(scenario, size, "scenario")
    robots = _broadcast(robot, size, "robot")
    for s, r in zip(scenarios, robots, strict=True):
        validate_scenario(s, r)
    paths = [s.path for s in scenarios]
    is_path = paths[0] is not None
    if any((p is not None) != is_path for p in paths):
        raise ValueError("scenario: a batch cannot mix point-to-point and path runs")
    path = paths[0]
    if is_path and any(not np.array_equal(p, path) for p in paths):
        raise ValueError("scenario: path runs in one batch must share the same path")

    obstacles = _stack_obstacles(scenarios)
    goals = np.array([s.final_point for s in scenarios])
    p_model = np.array([r.model_parameters for r in robots])
    v_max = np.array([r.v_max for r in robots])
    omega_max = np.array([r.omega_max for r in robots])
    radius = np.array([r.robot_radius for r in robots])
    tolerance = np.array([r.goal_tolerance for r in robots])
    limit_ticks = np.array([int(np.ceil(s.t_max / sim.dt - 1e-9)) for s in scenarios])
    ticks = int(limit_ticks.max())
    lookahead = getattr(controller, "lookahead", None)
    if lookahead is None:
        lookahead = np.array([s.lookahead for s in scenarios])
    rngs = [np.random.default_rng(s.seed) for s in scenarios] if lidar.noise_std > 0 else None
    window = round(sim.stall_window / sim.dt)

    symbolic = hasattr(controller, "law_key")  # a law written in CasADi (every built-in)
    # With the identity filter and a CasADi law the whole tick is one Function call, and the
    # batch is compacted to the robots still running (a finished robot costs nothing).
    fused = symbolic and isinstance(avoidance, PassThrough)
    needs_scan = sim.record_scans or getattr(avoidance, "needs_scan", True)
    tick_fns = _tick_functions(
        controller if symbolic else None, sim.dt, sim.clamp_before_filter, sim.backend
    )
    limits = np.ascontiguousarray(np.column_stack([v_max, omega_max]))
    p_model = np.ascontiguousarray(p_model)
    goals = np.ascontiguousarray(goals, dtype=float)
    m = 0
    memory = memory0 = gain_matrix = np.zeros((size, 0))
    mem_log = np.zeros((ticks, size, 0))
    if symbolic:
        gain_matrix = np.ascontiguousarray(
            np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
        )
        memory = controller.pack(controller.init(size), size)
        memory0 = memory.copy()
        m = controller.memory_size
        mem_log = np.zeros((ticks, size, m))
    state = np.zeros((size, 5))
    state[:, :3] = [s.start for s in scenarios]
    states = np.zeros((ticks + 1, size, 5))
    states[0] = state
    targets = np.zeros((ticks, size, 2))
    raw_log, filt_log, cmd_log = (np.zeros((ticks, size, 2)) for _ in range(3))
    index_log = np.zeros((ticks, size), dtype=int)
    togo = np.zeros((ticks + 1, size))
    tick_seconds = np.zeros(ticks)
    scan_ticks: list[int] = []
    scans: list[NDArray[np.float64]] = []
    c_log, f_log = _Log(ticks), _Log(ticks)

    c_mem = None if symbolic else controller.init(size)
    f_mem = avoidance.init(size)
    index = np.zeros(size, dtype=int)
    lookahead_rows = np.broadcast_to(np.asarray(lookahead, dtype=float), (size,))
    has_obstacles = obstacles.shape[-2] > 0
    last_waypoint = path.shape[0] - 1 if path is not None else 0

    def distance_to_go(st: NDArray[np.float64], rows: NDArray[np.int_], d_goal: Any) -> Any:
        if not is_path:
            return d_goal
        assert path is not None
        i = index[rows]
        return remaining_length(path, i) + np.hypot(*(path[i] - st[:, :2]).T)

    outcome = np.full(size, _RUNNING, dtype=np.int8)  # codes into OUTCOMES
    end_tick = np.zeros(size, dtype=int)
    everyone = np.arange(size)
    togo[0] = distance_to_go(state, everyone, np.hypot(*(goals - state[:, :2]).T))
    # A point-to-point run may start inside the goal tolerance; a path run never ends at k = 0.
    if not is_path:
        outcome[np.hypot(*(goals - state[:, :2]).T) < tolerance] = _GOAL
    active = outcome == _RUNNING
    scan = lidar_scan(state, obstacles, lidar, rngs) if needs_scan else None
    rows = np.flatnonzero(active)

    # Working rows of the fused tick: the live robots, padded to a power of two.
    work: dict[str, NDArray[np.float64]] = {}
    out = np.zeros((0, 0))
    fn: Any = None

    def gather() -> None:
        # The working rows live in the mapped Function's own buffers: a tick writes nothing
        # into it and copies nothing out but the logs.
        nonlocal out, fn
        b = _bucket(rows.size, size)
        pad = np.concatenate([rows, np.full(b - rows.size, rows[0])]) if rows.size < b else rows
        fn = tick_fns.mapped("fused", b)
        sources = (state, goals, memory, gain_matrix, limits, p_model, goals)
        for key, buffer, full in zip(_FUSED_INPUTS, fn.inputs, sources, strict=True):
            buffer[...] = full[pad]
            work[key] = buffer
        out = fn.outputs[0]

    if fused and rows.size:
        gather()

    k = 0
    while k < ticks and rows.size:
        t0 = time.perf_counter()
        if needs_scan and k % scan_every == 0:
            scan = lidar_scan(state, obstacles, lidar, rngs)
            scan_ticks.append(k)
            if sim.record_scans:
                scans.append(scan.ranges)
        full = rows.size == size
        n_live = rows.size
        if is_path:
            assert path is not None
            index[rows] = lookahead_index(path, state[rows], index[rows], lookahead_rows[rows])
            target = path[index]
        else:
            target = goals
        if fused:
            if is_path:
                work["target"][:n_live] = target[rows]
            fn.evaluate()
            raw = out[:n_live, 0:2]
            filtered = out[:n_live, 2:4]
            command = out[:n_live, 4:6]
            new_state = out[:n_live, 6:11]
            d_goal = out[:n_live, 11 + m]
            work["x"][...] = out[:, 6:11]
            work["memory"][...] = out[:, 11 : 11 + m]
            memory_rows = out[:n_live, 11 : 11 + m]
        else:
            live = active[:, None]
            if symbolic:
                pre = tick_fns.mapped("pre", size)(state, target, memory, gain_matrix, limits)[0]
                raw, seen = pre[:, 0:2], pre[:, 2:4]
                memory = np.where(live, pre[:, 4:], memory)
                memory_rows = memory
            else:
                raw, c_mem = controller.step(state, target, c_mem)
                # SPEC §2: every controller output goes through the clamp, so the filter works
                # on a command the robot can execute; SPEC §7: the filter's output is clamped
                # again (in the post Function).
                seen = clamp(raw, v_max, omega_max) if sim.clamp_before_filter else raw
            filtered, f_mem = avoidance.step(np.ascontiguousarray(seen), scan, state, target, f_mem)
            post = tick_fns.mapped("post", size)(
                np.ascontiguousarray(filtered, dtype=float), limits, state, p_model, goals
            )[0]
            command = np.where(live, post[:, 0:2], 0.0)
            state = np.where(live, post[:, 2:7], state)
            new_state = state
            d_goal = post[:, 7]
            raw = np.where(live, raw, 0.0)
            filtered = np.where(live, filtered, 0.0)

        # Checks on the new state, in order of precedence: collision, goal, stall, time limit.
        k += 1
        togo_rows = distance_to_go(new_state, rows if fused else everyone, d_goal)
        reached = d_goal < (tolerance if full or not fused else tolerance[rows])
        if is_path:
            reached &= (
                (index == last_waypoint) if full or not fused else (index[rows] == last_waypoint)
            )
        if fused:
            sel: Any = slice(None) if full else rows
            state[sel] = new_state
            togo[k, sel] = togo_rows
            states[k, sel] = new_state
            targets[k - 1, sel] = target[sel]
            raw_log[k - 1, sel] = raw
            filt_log[k - 1, sel] = filtered
            cmd_log[k - 1, sel] = command
            index_log[k - 1, sel] = index[sel]
            mem_log[k - 1, sel] = memory_rows
            live_radius = radius if full else radius[rows]
            live_limit = limit_ticks if full else limit_ticks[rows]
            obs = obstacles if obstacles.ndim == 2 or full else obstacles[rows]
        else:
            sel = slice(None)
            togo[k] = np.where(active, togo_rows, togo[k - 1])
            states[k] = state
            targets[k - 1] = np.where(active[:, None], target, 0.0)
            raw_log[k - 1] = raw
            filt_log[k - 1] = filtered
            cmd_log[k - 1] = command
            index_log[k - 1] = index
            if symbolic:
                mem_log[k - 1] = memory
            else:
                c_log.put(k - 1, c_mem)
            f_log.put(k - 1, f_mem)
            live_radius, live_limit, obs = radius, limit_ticks, obstacles
        collided = (
            clearance(new_state, obs, live_radius) < 0
            if has_obstacles
            else np.zeros(reached.shape, bool)
        )
        if k >= window:
            past = togo[k - window, sel]
            progress = past - togo_rows
            stalled = (progress < sim.stall_progress) & (progress < sim.stall_fraction * past)
        else:
            stalled = np.zeros(reached.shape, dtype=bool)
        timeout = k >= live_limit
        ended = collided | reached | stalled | timeout
        if not fused:
            ended &= active
        if ended.any():  # each ended run takes the first that holds, in order of precedence
            who = rows[ended] if fused else np.flatnonzero(ended)
            outcome[who] = np.select(
                [collided[ended], reached[ended], stalled[ended]],
                [_COLLISION, _GOAL, _STALLED],
                _TIMEOUT,
            )
            end_tick[who] = k
            active[who] = False
            if fused:
                memory[rows] = work["memory"][: rows.size]  # the live rows' memory, kept
                rows = rows[~ended]
                if rows.size:
                    gather()
            else:
                rows = np.flatnonzero(active)
        tick_seconds[k - 1] = time.perf_counter() - t0

    if fused and np.any(end_tick < k):
        # A finished robot's state, memory and waypoint stay as they were at its end (the
        # fused tick never computed its rows again).
        last = np.maximum(end_tick - 1, 0)
        frozen = np.arange(k + 1)[:, None] > end_tick[None, :]
        np.copyto(states[: k + 1], states[end_tick, everyone][None], where=frozen[..., None])
        np.copyto(index_log[:k], index_log[last, everyone][None], where=frozen[1:])
        final_memory = np.where((end_tick > 0)[:, None], mem_log[last, everyone], memory0)
        np.copyto(mem_log[:k], final_memory[None], where=frozen[1:, :, None])
    if scan is None:
        scan = lidar_scan(state, obstacles, lidar, rngs)
    controller_memory = (
        dict(controller.unpack(mem_log[:k])._asdict()) if symbolic else c_log.trimmed(k)
    )

    return RunResult(
        t=np.arange(k + 1, dtype=float) * sim.dt,
        states=states[: k + 1],
        targets=targets[:k],
        commands_raw=raw_log[:k],
        commands_filtered=filt_log[:k],
        commands=cmd_log[:k],
        controller_memory=controller_memory,
        filter_memory=f_log.trimmed(k),
        target_index=index_log[:k],
        scan_ticks=np.array(scan_ticks, dtype=int),
        scans=np.array(scans).reshape(-1, size, lidar.n_rays) if sim.record_scans else None,
        final_scan=scan,
        outcome=np.array(OUTCOMES)[outcome],
        end_tick=end_tick,
        obstacles=obstacles,
        goals=goals,
        robot_radius=radius,
        limits=limits,
        clamp_before_filter=sim.clamp_before_filter,
        tick_seconds=tick_seconds[:k],
        scenario_names=tuple(s.name for s in scenarios),
        controller=str(controller.name),
        filter=str(avoidance.name),
        dt=sim.dt,
        range_max=lidar.range_max,
        backend=tick_fns.path,
    )
