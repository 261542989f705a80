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

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import PassThrough
from toolbox.controllers.base import clamp
from toolbox.model import BatchStep, build_model, rk4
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


_STEP_CACHE: dict[tuple[float, int], BatchStep] = {}


def _batch_step(dt: float, n: int) -> BatchStep:
    # Building the mapped CasADi function costs milliseconds; sweeps reuse one per (dt, n).
    key = (dt, n)
    if key not in _STEP_CACHE:
        if len(_STEP_CACHE) > 16:
            _STEP_CACHE.clear()
        _STEP_CACHE[key] = BatchStep(rk4(build_model(), dt), n)
    return _STEP_CACHE[key]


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

    step = _batch_step(sim.dt, size)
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

    c_mem = controller.init(size)
    f_mem = avoidance.init(size)
    index = np.zeros(size, dtype=int)

    def distance_to_go(st: NDArray[np.float64]) -> NDArray[np.float64]:
        d_goal = np.hypot(*(goals - st[:, :2]).T)
        if not is_path:
            return d_goal
        assert path is not None
        return remaining_length(path, index) + np.hypot(*(path[index] - st[:, :2]).T)

    outcome = np.full(size, _RUNNING, dtype=np.int8)  # codes into OUTCOMES
    end_tick = np.zeros(size, dtype=int)
    togo[0] = distance_to_go(state)
    # A point-to-point run may start inside the goal tolerance; a path run never ends at k = 0.
    if not is_path:
        outcome[np.hypot(*(goals - state[:, :2]).T) < tolerance] = _GOAL
    active = outcome == _RUNNING
    scan = lidar_scan(state, obstacles, lidar, rngs)

    k = 0
    while k < ticks and active.any():
        t0 = time.perf_counter()
        if k % scan_every == 0:
            scan = lidar_scan(state, obstacles, lidar, rngs)
            scan_ticks.append(k)
            if sim.record_scans:
                scans.append(scan.ranges)
        if is_path:
            assert path is not None
            index = np.where(active, lookahead_index(path, state, index, lookahead), index)
            target = path[index]
        else:
            target = goals
        raw, c_mem = controller.step(state, target, c_mem)
        # SPEC §2: every controller output goes through the clamp, so the filter works on a
        # command the robot can execute; SPEC §7: the filter's output is clamped again.
        seen = clamp(raw, v_max, omega_max) if sim.clamp_before_filter else raw
        filtered, f_mem = avoidance.step(seen, scan, state, target, f_mem)
        command = clamp(filtered, v_max, omega_max)
        live = active[:, None]
        command = np.where(live, command, 0.0)
        state = np.where(live, step(state, command, p_model), state)

        # Checks on the new state, in order of precedence: collision, goal, stall, time limit.
        k += 1
        togo[k] = np.where(active, distance_to_go(state), togo[k - 1])
        collided = clearance(state, obstacles, radius) < 0
        reached = np.hypot(*(goals - state[:, :2]).T) < tolerance
        if is_path:
            assert path is not None
            reached &= index == path.shape[0] - 1
        if k >= window:
            progress = togo[k - window] - togo[k]
            stalled = (progress < sim.stall_progress) & (
                progress < sim.stall_fraction * togo[k - window]
            )
        else:
            stalled = np.zeros(size, dtype=bool)
        timeout = k >= limit_ticks
        new = np.where(
            collided,
            _COLLISION,
            np.where(
                reached, _GOAL, np.where(stalled, _STALLED, np.where(timeout, _TIMEOUT, _RUNNING))
            ),
        )
        ended = active & (new != _RUNNING)
        outcome[ended] = new[ended]
        end_tick[ended] = k

        states[k] = state
        targets[k - 1] = np.where(live, target, 0.0)
        raw_log[k - 1] = np.where(live, raw, 0.0)
        filt_log[k - 1] = np.where(live, filtered, 0.0)
        cmd_log[k - 1] = command
        index_log[k - 1] = index
        c_log.put(k - 1, c_mem)
        f_log.put(k - 1, f_mem)
        active = outcome == _RUNNING
        tick_seconds[k - 1] = time.perf_counter() - t0

    return RunResult(
        t=np.arange(k + 1, dtype=float) * sim.dt,
        states=states[: k + 1],
        targets=targets[:k],
        commands_raw=raw_log[:k],
        commands_filtered=filt_log[:k],
        commands=cmd_log[:k],
        controller_memory=c_log.trimmed(k),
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
        limits=np.column_stack([v_max, omega_max]),
        clamp_before_filter=sim.clamp_before_filter,
        tick_seconds=tick_seconds[:k],
        scenario_names=tuple(s.name for s in scenarios),
        controller=str(controller.name),
        filter=str(avoidance.name),
        dt=sim.dt,
        range_max=lidar.range_max,
    )
