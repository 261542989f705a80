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

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import PassThrough, stale_stop
from toolbox.codegen import compile_function
from toolbox.controllers.base import clamp
from toolbox.controllers.law import clamp_expression
from toolbox.faults import corrupt, fault_streams, unknown_scan
from toolbox.model import MappedFunction, build_model, rk4
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams, ZoneParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.trajectories import lookahead_index, remaining_length
from toolbox.world import Scenario, validate_scenario

__all__ = ["OUTCOMES", "STAGES", "RunResult", "simulate"]

#: Outcome of a run; ``running`` only inside the loop. ``diverged``: the state or a command
#: went non-finite, or the state left :attr:`SimParams.position_bound` or twice the clamp's
#: speeds (:attr:`RunResult.diverged_in` names the stage).
OUTCOMES = ("running", "goal", "collision", "stalled", "timeout", "diverged")
_RUNNING, _GOAL, _COLLISION, _STALLED, _TIMEOUT, _DIVERGED = range(len(OUTCOMES))
#: The stages of a tick that can diverge, as :attr:`RunResult.diverged_in` names them.
STAGES = ("", "controller", "filter", "step")
#: RK4's stability limit on the negative real axis, |λ dt| < 2.785 (the real root of
#: 1 + z + z²/2 + z³/6 + z⁴/24 = ±1 nearest 0 is z ≈ -2.7853).
RK4_LIMIT = 2.785
#: Beyond this many times the clamp's speeds the velocity states have left the physics: a
#: first-order lag driven by a clamped command never exceeds the clamp.
SPEED_BOUND = 2.0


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
        ``goal``, ``collision``, ``stalled``, ``timeout`` or ``diverged`` per robot.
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
    log_every : int
        ``SimParams.log_every`` of the run: 1 for full logs. Otherwise the logs hold only
        the ticks ``0, k, 2k, ...`` and the last (``t`` says which; ``commands[r]`` is the
        command of the tick that led to ``states[r + 1]``), or with 0 only the first and
        last states.
    metrics : dict of str to ndarray, or None
        With light logs, every metric of :data:`toolbox.metrics.METRICS` accumulated tick by
        tick as the run ran (:func:`toolbox.metrics.run_metrics` returns them); None with
        full logs.
    scan_poses : ndarray, shape (S, n, 3), or None
        The pose each of :attr:`scans` was taken from (with a delay fault, earlier than its
        scan tick: the scan reached the filter late); None when ``scans`` is.
    diverged_in : ndarray of str, shape (n,), or None
        For a ``diverged`` run the stage of its last tick that produced the bad value
        (:data:`STAGES`: ``controller``, ``filter`` or ``step``), else ``""``; its
        ``end_tick`` is that tick (1-based, as every end).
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
    log_every: int = 1
    metrics: dict[str, NDArray[Any]] | None = None
    diverged_in: NDArray[np.str_] | None = None
    scan_poses: NDArray[np.float64] | None = None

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
        if self.scan_poses is not None:
            pose = self.scan_poses[held, robot][None]
        else:  # a result saved before scan poses were kept: taken when handed over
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
            A new result of one robot, its logs ending at its own ``end_tick``.
        """
        if not -self.n <= i < self.n:
            raise ValueError(f"robot index must be in [0, {self.n}), got {i}")
        i = i % self.n
        k = int(self.end_tick[i])
        if self.log_every != 1:  # rows are the logged ticks, not every tick
            logged = np.rint(self.t / self.dt).astype(int)
            k = max(int(np.searchsorted(logged, k, side="right")) - 1, 0)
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
            scan_poses=None if self.scan_poses is None else self.scan_poses[scan_sel][:, s],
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
            tick_seconds=self.tick_seconds[: int(self.end_tick[i])],
            scenario_names=(self.scenario_names[i],),
            metrics=None
            if self.metrics is None
            else {key: v[s].copy() for key, v in self.metrics.items()},
            diverged_in=None if self.diverged_in is None else self.diverged_in[s],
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
        self._logged: list[int] = []  # positions of the logged fields in the memory

    def put(self, k: int, memory: Any) -> None:
        # A memory may carry fields that are not per-tick data (a solver's workspace); its
        # ``unlogged()`` names them.
        if not self.arrays:
            skip = memory.unlogged() if hasattr(memory, "unlogged") else ()
            for key, value in zip(memory._fields, memory, strict=True):
                if key not in skip:
                    value = np.asarray(value)
                    self.arrays[key] = np.zeros((self.ticks, *value.shape), dtype=value.dtype)
            self._logged = [i for i, key in enumerate(memory._fields) if key in self.arrays]
        for i, log in zip(self._logged, self.arrays.values(), strict=True):
            log[k] = memory[i]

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
        self,
        law: ca.Function | None,
        memory_size: int,
        dt: float,
        clamp_first: bool,
        backend: str,
        n_obstacles: int = 0,
    ) -> None:
        step = rk4(build_model(), dt)
        x, target = ca.SX.sym("x", 5), ca.SX.sym("target", 2)
        limits, p, goal = ca.SX.sym("limits", 2), ca.SX.sym("p", 3), ca.SX.sym("goal", 2)
        filtered = ca.SX.sym("filtered", 2)

        def after_filter(cmd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            # SPEC §7 after the filter: the clamp, the RK4 step, the distance to the goal.
            clamped_cmd = clamp_expression(cmd, limits)
            nxt = step(x, clamped_cmd, p)
            return clamped_cmd, nxt, ca.hypot(goal[0] - nxt[0], goal[1] - nxt[1])

        world = ca.SX.sym("world", 3 * n_obstacles)
        radius = ca.SX.sym("radius")

        def gap(x_next: ca.SX) -> ca.SX:
            # The collision check: the clearance of SPEC §7, as toolbox.world computes it
            # (radius-0 circles are padding).
            c = ca.reshape(world, 3, n_obstacles)
            gaps = [
                ca.if_else(
                    c[2, j] > 0,
                    ca.hypot(c[0, j] - x_next[0], c[1, j] - x_next[1]) - c[2, j],
                    math.inf,
                )
                for j in range(n_obstacles)
            ]
            return ca.mmin(ca.vertcat(*gaps)) - radius

        post_in, post_out = [filtered, limits, x, p, goal], list(after_filter(filtered))
        if n_obstacles:
            post_in += [world, radius]
            post_out.append(gap(post_out[1]))
        functions = {
            "post": ca.Function("tick_post", post_in, [ca.densify(ca.vertcat(*post_out))]),
        }
        if law is not None:  # a controller written in CasADi; a hand-written one runs as is
            memory = ca.SX.sym("memory", memory_size)
            gains = ca.SX.sym("gains", law.size1_in(3))
            raw, clamped, memory_next = law(x, target, memory, gains, limits)
            seen = clamped if clamp_first else raw
            command, x_next, d_goal = after_filter(seen)  # the identity filter
            inputs = [x, target, memory, gains, limits, p, goal]
            outputs = [raw, seen, command, x_next, memory_next, d_goal]
            if n_obstacles:
                inputs += [world, radius]
                outputs.append(gap(x_next))
            functions["fused"] = ca.Function(
                "tick_fused", inputs, [ca.densify(ca.vertcat(*outputs))]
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


def _tick_functions(
    controller: Any, dt: float, clamp_first: bool, backend: str, n_obstacles: int = 0
) -> _TickFunctions:
    # Building and compiling the Functions costs milliseconds to a second; sweeps reuse them.
    law_key = None if controller is None else controller.law_key
    key = (law_key, dt, clamp_first, backend, n_obstacles)
    if key not in _TICKS:
        if len(_TICKS) > 32:
            _TICKS.clear()
        _TICKS[key] = (
            _TickFunctions(None, 0, dt, clamp_first, backend, n_obstacles)
            if controller is None
            else _TickFunctions(
                controller.law, controller.memory_size, dt, clamp_first, backend, n_obstacles
            )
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
    noise_seeds: Sequence[np.random.SeedSequence | int] | None = None,
    faults: FaultParams | None = None,
) -> RunResult:
    """Simulate the closed loop of SPEC §7 for a batch of robots in lockstep.

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        One world for every robot, or one per robot (point-to-point and path runs are not
        mixed; path runs share one path).
    controller : Controller
        From :mod:`toolbox.controllers`; built from a sequence of gain sets it defines the
        batch size. On a path run, one with a ``with_path`` method (the MPC) is handed the
        path and runs as the controller that returns; the others get the look-ahead point.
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
    noise_seeds : sequence of numpy.random.SeedSequence or int, optional
        One seed per robot for its LiDAR noise stream (used when ``lidar.noise_std > 0``);
        each robot's scenario seed when omitted. :func:`toolbox.sweep.sweep` passes children
        of one :class:`numpy.random.SeedSequence`, so a run's noise does not depend on the
        batch or the process it runs in. The same seeds, through another stream, draw the
        sensor faults.
    faults : FaultParams, optional
        Sensor faults between the LiDAR and the filter (SPEC §8); none when omitted. Every
        filter that reads scans is handed them stamped, and a scan older than
        ``sim.max_scan_age`` stops the robot (:func:`toolbox.avoidance.stale_stop`).

    Returns
    -------
    RunResult
        Logs and outcome; each robot's run ends at the goal, at a collision, when it stalls
        (less than ``stall_progress`` closer to the goal over ``stall_window``), at its
        scenario's ``t_max``, or when it diverges (a non-finite command or state, or a state
        beyond ``sim.position_bound`` or twice the clamp's speeds), whichever comes first.

    Raises
    ------
    ValueError
        On mismatched batch sizes, a controller discretised for another ``dt``, a ``dt``
        beyond RK4's stability limit for the robot's actuator, a scan rate that is not a
        whole number of ticks, a start or goal inside an obstacle or beyond
        ``sim.position_bound``, a heading beyond ``MAX_HEADING``, or logs larger than this
        machine's memory.
    TypeError
        When ``controller``, ``avoidance`` or ``scenario`` is not what it must be.
    """
    sim = sim or SimParams()
    lidar = lidar or LidarParams()
    avoidance = PassThrough() if avoidance is None else avoidance
    robot = robot or RobotParams()
    faults = faults or FaultParams()
    _check_types(scenario, controller, avoidance, robot, sim, lidar, faults)
    if abs(controller.dt - sim.dt) > 1e-12:
        raise ValueError(
            f"controller {controller.name!r} is discretised for dt={controller.dt!r}, "
            f"the simulation runs at dt={sim.dt!r}"
        )
    size = _batch_size(scenario, controller, robot, n)
    scenarios = _broadcast(scenario, size, "scenario")
    robots = _broadcast(robot, size, "robot")
    _check_filter_matches(avoidance, robots, sim.dt)
    _check_step_size(sim.dt, robots)
    scan_every_f = 1.0 / (lidar.rate * sim.dt)
    scan_every = round(scan_every_f)
    if scan_every < 1 or abs(scan_every_f - scan_every) > 1e-9:
        raise ValueError(
            f"LidarParams.rate = {lidar.rate!r} Hz must divide the control rate {1 / sim.dt:g} Hz "
            "into a whole number of ticks"
        )
    zones = getattr(getattr(avoidance, "params", None), "zones", None)
    if isinstance(zones, ZoneParams) and lidar.range_min >= zones.r_crit:
        # SPEC §8: a range the filter cannot trust reads as a return at range_min, which must
        # lie inside the critical zone for the emergency stop to act on it.
        raise ValueError(
            f"LidarParams.range_min = {lidar.range_min!r} m must be < the filter's "
            f"ZoneParams.r_crit = {zones.r_crit!r} m (an untrusted range reads as a return at "
            "range_min, which must lie in the stop's zone)"
        )
    _check_bounds(scenarios, sim.position_bound)
    # Once per distinct (world, robot): a broadcast batch shares the same objects.
    for s, r in {(id(s), id(r)): (s, r) for s, r in zip(scenarios, robots, strict=True)}.values():
        validate_scenario(s, r)
    paths = [s.path for s in scenarios]
    is_path = paths[0] is not None
    if any((p is not None) != is_path for p in paths):
        raise ValueError("scenario: a batch cannot mix point-to-point and path runs")
    path = paths[0]
    if is_path and any(not np.array_equal(p, path) for p in paths):
        raise ValueError("scenario: path runs in one batch must share the same path")
    if is_path and hasattr(controller, "with_path"):
        # A controller that tracks the path itself (the MPC) is handed the scenario's.
        controller = controller.with_path(path)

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
    if noise_seeds is not None and len(noise_seeds) != size:
        raise ValueError(f"simulate: noise_seeds must hold {size} seeds, got {len(noise_seeds)}")
    seeds = [s.seed for s in scenarios] if noise_seeds is None else list(noise_seeds)
    rngs = [np.random.default_rng(seed) for seed in seeds] if lidar.noise_std > 0 else None
    # The stall check compares tick k with tick k - window, and k never passes `ticks`: a
    # longer window never fires, so ticks + 1 is the same rule and bounds its ring of
    # distances to the run (stall_window 1e12 s once asked for 364 TiB here).
    window = min(round(sim.stall_window / sim.dt), ticks + 1)
    _check_memory(ticks, size, sim, getattr(avoidance, "needs_scan", True), lidar.n_rays)

    symbolic = hasattr(controller, "law_key")  # a law written in CasADi (every built-in)
    # With the identity filter and a CasADi law the whole tick is one Function call, and the
    # batch is compacted to the robots still running (a finished robot costs nothing).
    fused = symbolic and isinstance(avoidance, PassThrough)
    tick_fns = _tick_functions(
        controller if symbolic else None,
        sim.dt,
        sim.clamp_before_filter,
        sim.backend,
        obstacles.shape[-2],
    )
    start = np.zeros((size, 5))
    start[:, :3] = [s.start for s in scenarios]
    batch = _Batch(
        size=size,
        ticks=ticks,
        start=start,
        goals=np.ascontiguousarray(goals, dtype=float),
        p_model=np.ascontiguousarray(p_model),
        limits=np.ascontiguousarray(np.column_stack([v_max, omega_max])),
        radius=radius,
        tolerance=tolerance,
        limit_ticks=limit_ticks,
        obstacles=obstacles,
        path=path,
        lookahead=np.broadcast_to(np.asarray(lookahead, dtype=float), (size,)),
        window=window,
        sim=sim,
        scanner=_Scanner(
            obstacles,
            lidar,
            rngs,
            scan_every,
            sim.record_scans or getattr(avoidance, "needs_scan", True),
            sim.record_scans,
            sim.dt,
            faults,
            fault_streams(seeds) if faults.per_ray else None,
        ),
    )
    if fused:
        logs = _run_fused(batch, controller, tick_fns)
    else:
        logs = _run_general(batch, controller, avoidance, tick_fns)
    return RunResult(
        t=logs.logged.astype(float) * sim.dt,
        states=logs.states,
        targets=logs.targets,
        commands_raw=logs.raw,
        commands_filtered=logs.filtered,
        commands=logs.commands,
        controller_memory=logs.controller_memory,
        filter_memory=logs.filter_memory,
        target_index=logs.target_index,
        scan_ticks=np.array(batch.scanner.ticks, dtype=int),
        scans=batch.scanner.recorded(size),
        scan_poses=batch.scanner.recorded_poses(size),
        final_scan=batch.scanner.final(logs.states[-1]),
        outcome=np.array(OUTCOMES)[logs.outcome],
        end_tick=logs.end_tick,
        obstacles=obstacles,
        goals=batch.goals,
        robot_radius=radius,
        limits=batch.limits,
        clamp_before_filter=sim.clamp_before_filter,
        tick_seconds=logs.tick_seconds,
        scenario_names=tuple(s.name for s in scenarios),
        controller=str(controller.name),
        filter=str(avoidance.name),
        dt=sim.dt,
        range_max=lidar.range_max,
        backend=tick_fns.path,
        log_every=sim.log_every,
        metrics=None
        if logs.accumulator is None
        else logs.accumulator.result(np.array(OUTCOMES)[logs.outcome], logs.end_tick),
        diverged_in=np.array(STAGES)[logs.stage],
    )


#: Largest start heading accepted [rad]: beyond it float64 cannot resolve one tick's turn
#: (at 1e4 rad its spacing is 2e-12 rad); a heading is an angle, so wrap it first.
MAX_HEADING = 1e4


def _check_types(
    scenario: Any,
    controller: Any,
    avoidance: Any,
    robot: Any,
    sim: Any,
    lidar: Any,
    faults: Any,
) -> None:
    """The boundary's type checks: each argument is what the loop will call or read."""
    for value, want, name in (
        (sim, SimParams, "sim"),
        (lidar, LidarParams, "lidar"),
        (faults, FaultParams, "faults"),
    ):
        if not isinstance(value, want):
            raise TypeError(
                f"simulate: {name} must be a {want.__name__}, got {type(value).__name__}"
            )
    if not (hasattr(controller, "step") and hasattr(controller, "dt")):
        raise TypeError(
            "simulate: controller must be a controller from toolbox.controllers "
            f"(make_controller(name)), got {type(controller).__name__} {controller!r:.60}"
        )
    if not (hasattr(avoidance, "step") and hasattr(avoidance, "init")):
        raise TypeError(
            "simulate: avoidance must be a filter from toolbox.avoidance (make_filter(name)) "
            f"or None, got {type(avoidance).__name__} {avoidance!r:.60}"
        )
    items = [scenario] if isinstance(scenario, Scenario) else scenario
    if isinstance(scenario, (str, bytes)) or not isinstance(items, Sequence):
        raise TypeError(
            "simulate: scenario must be a Scenario (load_scenario(name)) or a sequence of them, "
            f"got {type(scenario).__name__}"
        )
    if len(items) == 0:
        raise ValueError("simulate: scenario must hold at least one Scenario, got an empty list")
    bad = next((s for s in items if not isinstance(s, Scenario)), None)
    if bad is not None:
        raise TypeError(f"simulate: every scenario must be a Scenario, got {type(bad).__name__}")
    robots = [robot] if isinstance(robot, RobotParams) else robot
    if not isinstance(robots, Sequence) or not all(isinstance(r, RobotParams) for r in robots):
        raise TypeError("simulate: robot must be a RobotParams or a sequence of them")


def _check_filter_matches(avoidance: Any, robots: list[RobotParams], dt: float) -> None:
    """A filter written for a tick or a robot must be run at that tick, on that robot."""
    f_dt = getattr(avoidance, "dt", None)
    if isinstance(f_dt, float) and abs(f_dt - dt) > 1e-12:
        raise ValueError(
            f"filter {avoidance.name!r} is discretised for dt={f_dt!r}, the simulation runs "
            f"at dt={dt!r}"
        )
    own = getattr(getattr(avoidance, "params", None), "robot", None)
    if isinstance(own, RobotParams):
        other = next((r for r in robots if r != own), None)
        if other is not None:
            raise ValueError(
                f"filter {avoidance.name!r} is written for {own!r}, the simulated robot is "
                f"{other!r}; pass the same RobotParams to both"
            )


def _check_step_size(dt: float, robots: list[RobotParams]) -> None:
    """Refuse a tick beyond RK4's stability limit for the fastest actuator pole."""
    for r in {id(r): r for r in robots}.values():
        pole = r.k_act + max(r.beta_lin, r.beta_ang)  # the velocity states' pole [1/s]
        if pole * dt >= RK4_LIMIT:
            raise ValueError(
                f"SimParams.dt = {dt!r} s is beyond RK4's stability limit for this robot: the "
                f"actuator pole k_act + beta = {pole:g} 1/s needs dt < {RK4_LIMIT / pole:.4g} s "
                f"({RK4_LIMIT} / pole)"
            )


def _check_bounds(scenarios: list[Scenario], bound: float) -> None:
    """Refuse starts and goals beyond the position bound, and headings beyond MAX_HEADING."""
    for sc in {id(sc): sc for sc in scenarios}.values():
        points = [("start", sc.start[:2]), ("goal", sc.final_point)]
        for what, point in points:
            if np.any(np.abs(point) > bound):
                raise ValueError(
                    f"scenario {sc.name!r}: the {what} ({point[0]:g}, {point[1]:g}) lies beyond "
                    f"SimParams.position_bound = {bound:g} m"
                )
        if abs(sc.start[2]) > MAX_HEADING:
            raise ValueError(
                f"scenario {sc.name!r}: the start heading {sc.start[2]:g} rad must be within "
                f"±{MAX_HEADING:g} rad (wrap it to [-π, π))"
            )


def _check_memory(ticks: int, size: int, sim: SimParams, scans: bool, n_rays: int) -> None:
    """Refuse logs that cannot fit in this machine's memory, before allocating them."""
    rows = _light_rows(ticks, sim.log_every)
    per_row = 5 + 2 * 4 + 1  # state, target and three commands, the waypoint index
    n_bytes = 8.0 * rows * size * per_row
    if scans and sim.record_scans:
        n_bytes += 8.0 * (ticks / 5 + 1) * size * n_rays
    from toolbox.budget import available_memory

    ram = available_memory()  # within a container's limit
    if ram is None:  # it cannot be told here: no check
        return
    if n_bytes > ram:
        raise ValueError(
            f"simulate: the logs of {size} robot(s) over {ticks:,} ticks would need "
            f"{n_bytes / 2**30:,.3g} GiB, more than the {ram / 2**30:.3g} GiB this process can "
            "still take; shorten t_max, or keep light logs (SimParams(log_every=0), "
            "record_scans=False)"
        )


@dataclass(frozen=True, eq=False)
class _Batch:
    """What every robot of a batch run is: per-robot arrays ``(n, ...)`` and the settings."""

    size: int
    ticks: int
    start: NDArray[np.float64]
    goals: NDArray[np.float64]
    p_model: NDArray[np.float64]
    limits: NDArray[np.float64]
    radius: NDArray[np.float64]
    tolerance: NDArray[np.float64]
    limit_ticks: NDArray[np.int_]
    obstacles: NDArray[np.float64]
    path: NDArray[np.float64] | None
    lookahead: NDArray[np.float64]
    window: int
    sim: SimParams
    scanner: _Scanner

    @cached_property
    def state_bounds(self) -> NDArray[np.float64]:
        """Bounds of ``|x|`` per robot, shape (n, 5).

        ``position_bound`` on the position, none on the heading (but it must be a number),
        ``SPEED_BOUND`` times the clamp's limits on the speeds.
        """
        bound = self.sim.position_bound
        out = np.empty((self.size, 5))
        out[:, :2], out[:, 2] = bound, np.inf
        out[:, 3:] = self.limits * SPEED_BOUND
        return out

    @cached_property
    def first_limit(self) -> int:
        """The earliest time limit of the batch [ticks]."""
        return int(self.limit_ticks.min())

    def initial(self) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
        """Outcome codes at ``k = 0`` and the distance to go from the start."""
        outcome = np.full(self.size, _RUNNING, dtype=np.int8)  # codes into OUTCOMES
        d_goal = np.hypot(*(self.goals - self.start[:, :2]).T)
        if self.path is None:
            # A point-to-point run may start inside the goal tolerance; a path run never
            # ends at k = 0.
            outcome[d_goal < self.tolerance] = _GOAL
            return outcome, d_goal
        zero = np.zeros(self.size, dtype=int)
        return outcome, self.to_go(self.start, zero, d_goal)

    def diverged(
        self,
        raw: NDArray[np.float64],
        filtered: NDArray[np.float64] | None,
        new_x: NDArray[np.float64],
        rows: Any,
    ) -> tuple[NDArray[np.bool_], NDArray[np.int8]] | None:
        """Rows whose tick went non-finite or out of bounds, and the first stage that did.

        ``controller``: its output is not finite; ``filter``: the filter's is not; ``step``:
        the new state is not, or lies beyond ``position_bound`` or ``SPEED_BOUND`` times the
        clamp's speeds. None when every row is sound (the common case, one pass each).
        """
        # The common case in a few whole-array calls (this runs every tick): a sum is finite
        # only if every term is (an overflow falls through to the detailed test), and NaN
        # fails every comparison (the heading's bound is inf: it only has to be a number).
        total = raw.sum() + (0.0 if filtered is None else filtered.sum())
        inside = np.abs(new_x) <= self.state_bounds[rows]
        if math.isfinite(total) and bool(inside.all()):
            return None
        sound_x = inside.all(axis=1)
        sound_c = np.isfinite(raw).all(axis=1)
        sound_f = np.isfinite(filtered).all(axis=1) if filtered is not None else sound_c
        if sound_x.all() and sound_c.all() and sound_f.all():
            return None
        stage = np.where(~sound_c, 1, np.where(~sound_f, 2, np.where(~sound_x, 3, 0)))
        return stage > 0, stage.astype(np.int8)

    def to_go(
        self, state: NDArray[np.float64], index: NDArray[np.int_], d_goal: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Distance still to go: to the goal, or along the path from the look-ahead point."""
        if self.path is None:
            return d_goal
        return remaining_length(self.path, index) + np.hypot(*(self.path[index] - state[:, :2]).T)

    def ends(
        self,
        k: int,
        d_goal: NDArray[np.float64],
        to_go: NDArray[np.float64],
        past: NDArray[np.float64] | None,
        collided: NDArray[np.bool_],
        tolerance: NDArray[np.float64],
        limit_ticks: NDArray[np.int_],
        index: NDArray[np.int_],
        diverged: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.bool_], NDArray[np.int8] | None]:
        """Which robots end after tick ``k`` and how: divergence, collision, goal, stall, limit.

        Each that ends takes the first that holds, in that order of precedence. ``past`` is
        the distance to go one stall window ago (None before a window has passed); the
        per-robot arrays are those of the rows checked. The codes are None when none ends.
        """
        reached = d_goal < tolerance
        if self.path is not None:
            reached &= index == self.path.shape[0] - 1
        # A new array: the flags below are read again for the codes.
        ended = collided | reached if self.obstacles.shape[-2] else reached.copy()
        if diverged is not None:
            ended |= diverged
        if k >= self.first_limit:
            ended |= k >= limit_ticks
        stalled = None
        if past is not None:
            progress = past - to_go
            stalled = (progress < self.sim.stall_progress) & (
                progress < self.sim.stall_fraction * past
            )
            ended |= stalled
        if not ended.any():
            return ended, None
        codes = np.full(int(ended.sum()), _TIMEOUT, dtype=np.int8)
        for flags, code in (
            (stalled, _STALLED),
            (reached, _GOAL),
            (collided, _COLLISION),
            (diverged, _DIVERGED),
        ):
            if flags is not None:
                codes[flags[ended]] = code  # later ones take precedence
        return ended, codes


class _Scanner:
    """The LiDAR of a run as its filter sees it: a scan every ``every`` ticks, held between.

    None is taken when no filter reads them (and none is recorded). Each scan is stamped
    with its time and passes the sensor faults of SPEC §8 on its way to the filter: the
    per-ray ones (:func:`toolbox.faults.corrupt`) as it is taken, then a freeze (no new scans
    after ``frozen_after``) and a delay (the filter is handed the scan of ``delay`` periods
    ago; before one has arrived, :func:`toolbox.faults.unknown_scan`). :attr:`scan` is the
    whole batch's held scan; with compaction (``rows``), :attr:`live` is the live robots'.
    """

    def __init__(
        self,
        obstacles: NDArray[np.float64],
        lidar: LidarParams,
        rngs: Any,
        every: int,
        needed: bool,
        record: bool,
        dt: float = 0.02,
        faults: FaultParams | None = None,
        fault_rngs: list[np.random.Generator] | None = None,
    ) -> None:
        self.obstacles, self.lidar, self.rngs, self.every = obstacles, lidar, rngs, every
        self.needed, self.record, self.dt = needed, record, dt
        self.faults = faults or FaultParams()
        self.fault_rngs = fault_rngs
        self.ticks: list[int] = []
        self.kept: list[NDArray[np.float64]] = []
        self.kept_poses: list[NDArray[np.float64]] = []
        self.scan: Scan | None = None  # what the whole batch's filter holds
        self.latest: Scan | None = None  # the newest scan taken, before any delay
        self.queue: deque[Scan] = deque()  # taken, not yet delivered (with a delay)
        self.live: Scan | None = None

    def _take(self, k: int, state: NDArray[np.float64], rows: Any) -> Scan | None:
        """A new scan at tick ``k`` of the robots ``rows`` (all when None); None if frozen."""
        t = k * self.dt
        frozen = self.faults.frozen_after
        if frozen is not None and t >= frozen - 1e-12:
            return None
        if rows is None:
            obs, rngs, f_rngs, x = self.obstacles, self.rngs, self.fault_rngs, state
        else:
            obs = self.obstacles if self.obstacles.ndim == 2 else self.obstacles[rows]
            rngs = None if self.rngs is None else [self.rngs[i] for i in rows]
            f_rngs = None if self.fault_rngs is None else [self.fault_rngs[i] for i in rows]
            x = state[rows]
        new = lidar_scan(x, obs, self.lidar, rngs, time=t)
        if self.faults.per_ray:
            assert f_rngs is not None
            new = corrupt(new, self.faults, f_rngs)
        return new

    def _deliver(self, new: Scan, rows: Any) -> None:
        """Merge a new scan into the batch's and hand the filter what has arrived by now."""
        if rows is None or self.latest is None:
            latest = new
        else:
            held = self.latest
            assert held.stamp is not None
            assert new.stamp is not None
            ranges, no_return = held.ranges.copy(), held.no_return.copy()
            poses, stamp = held.poses.copy(), held.stamp.copy()
            ranges[rows], no_return[rows], poses[rows], stamp[rows] = (
                new.ranges,
                new.no_return,
                new.poses,
                new.stamp,
            )
            latest = replace(held, ranges=ranges, no_return=no_return, poses=poses, stamp=stamp)
        self.latest = latest
        delay = self.faults.delay
        if not delay:
            self.scan = latest
            return
        self.queue.append(latest)
        if len(self.queue) > delay:
            self.scan = self.queue.popleft()
        elif self.scan is None:
            self.scan = unknown_scan(latest)

    def first(self, state: NDArray[np.float64]) -> None:
        """The scan before the first tick (a filter may be handed it at ``k = 0``)."""
        if self.needed:
            new = self._take(0, state, None)
            if new is None:  # frozen from the start: the filter never sees a scan
                new = lidar_scan(state, self.obstacles, self.lidar, self.rngs, time=0.0)
                self.latest, self.scan = new, unknown_scan(new)
            elif self.faults.delay:
                # Nothing has reached the filter yet; the scan of tick 0 arrives `delay`
                # periods late.
                self.latest, self.scan = new, unknown_scan(new)
            else:
                self._deliver(new, None)

    def at(self, k: int, state: NDArray[np.float64], rows: Any = None) -> Scan | None:
        """The scan the filter is handed at tick ``k``: new on every ``every``-th tick.

        With ``rows`` (the robots still running), only their scans are taken and handed
        back; the held scan of a finished robot stays as it was at its end.
        """
        if rows is None:
            if self.needed and k % self.every == 0:
                new = self._take(k, state, None)
                if new is not None:
                    self._deliver(new, None)
                    self.ticks.append(k)
                    if self.record:
                        assert self.scan is not None
                        self.kept.append(self.scan.ranges)
                        self.kept_poses.append(self.scan.poses)
            return self.scan
        if not self.needed:
            return None
        assert self.scan is not None  # taken by first()
        if k % self.every == 0:
            new = self._take(k, state, rows)
            if new is not None:
                self._deliver(new, rows)
                self.ticks.append(k)
                if self.record:
                    self.kept.append(self.scan.ranges)
                    self.kept_poses.append(self.scan.poses)
                self.live = self.scan.rows(rows)
        assert self.live is not None
        return self.live

    def rows(self, rows: NDArray[np.int_]) -> None:
        """The robots of the next ticks changed: hand back their rows of the held scan."""
        if not self.needed:
            return
        assert self.scan is not None  # taken by first()
        self.live = self.scan.rows(rows)

    def recorded(self, n: int) -> NDArray[np.float64] | None:
        """The recorded ranges ``(S, n, n_rays)``, or None when not recording."""
        if not self.record:
            return None
        return np.array(self.kept).reshape(-1, n, self.lidar.n_rays)

    def recorded_poses(self, n: int) -> NDArray[np.float64] | None:
        """The poses the recorded scans were taken from ``(S, n, 3)``, or None."""
        if not self.record:
            return None
        return np.array(self.kept_poses).reshape(-1, n, 3)

    def final(self, state: NDArray[np.float64]) -> Scan:
        """The last scan of the run; one from the final state if none was needed."""
        if self.scan is None:
            self.scan = lidar_scan(state, self.obstacles, self.lidar, self.rngs)
        return self.scan


@dataclass(frozen=True, eq=False)
class _Logs:
    """What a run loop hands back for :class:`RunResult`, trimmed to its ``ticks``."""

    ticks: int
    states: NDArray[np.float64]
    targets: NDArray[np.float64]
    raw: NDArray[np.float64]
    filtered: NDArray[np.float64]
    commands: NDArray[np.float64]
    controller_memory: dict[str, NDArray[Any]]
    filter_memory: dict[str, NDArray[Any]]
    target_index: NDArray[np.int_]
    outcome: NDArray[np.int8]
    end_tick: NDArray[np.int_]
    tick_seconds: NDArray[np.float64]
    logged: NDArray[np.int_]
    stage: NDArray[np.int8]
    accumulator: Any = None


def _light_rows(ticks: int, every: int) -> int:
    """State rows of a log: every tick, every ``every``-th and the last, or first and last."""
    if every == 1:
        return ticks + 1
    return ticks // every + 2 if every else 2


def _accumulator(b: _Batch) -> Any:
    """The tick-by-tick metrics of a light-log run (None with full logs)."""
    if b.sim.log_every == 1:
        return None
    from toolbox.metrics import MetricAccumulator  # metrics imports this module

    return MetricAccumulator(
        b.start, b.goals, b.obstacles, b.radius, b.limits, b.sim.clamp_before_filter, b.sim.dt
    )


def _run_fused(b: _Batch, controller: Any, tick_fns: _TickFunctions) -> _Logs:
    """The loop with the identity filter: one fused Function call per tick, on live rows.

    The working rows live in the mapped Function's own buffers, padded to a bucket size
    (:func:`_bucket`). Each tick copies the live rows of its output, ``[raw, seen, command,
    x_next, memory_next, d_goal, clearance]``, into the chunk of the current set of live
    robots (one contiguous copy); at the end the chunks are scattered into one robot-major
    log, of which the result's time-major arrays are views. A robot that ends leaves the
    working rows; its log rows then hold its final state and memory and zero commands.
    """
    size, ticks, m = b.size, b.ticks, controller.memory_size
    every = b.sim.log_every
    n_rows = _light_rows(ticks, every)
    logged = [0]  # the tick of each state row
    acc = _accumulator(b)
    has_obstacles = b.obstacles.shape[-2] > 0
    width = 12 + m + has_obstacles
    x_slot, mem_slot, goal_slot, clear_slot = slice(6, 11), slice(11, 11 + m), 11 + m, 12 + m
    no_collision = np.zeros(size, dtype=bool)
    live_rows: dict[str, NDArray[Any]] = {}
    # The worlds as the fused Function's input: [x, y, r] of each circle, one row per robot.
    worlds = np.ascontiguousarray(
        np.broadcast_to(b.obstacles, (size, *b.obstacles.shape[-2:])).reshape(size, -1)
    )
    # (first log row, robots, rows written so far, array): one per set of live robots.
    chunks: list[tuple[int, NDArray[np.int_], list[int], NDArray[np.float64]]] = []
    gains = np.ascontiguousarray(
        np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
    )
    memory = controller.pack(controller.init(size), size)
    memory0 = memory.copy()
    state = b.start.copy()
    is_path = b.path is not None
    index = np.zeros(size, dtype=int)
    index_log = np.zeros((n_rows - 1, size), dtype=int)
    targets = np.zeros((n_rows - 1, size, 2)) if is_path else None
    outcome, to_go0 = b.initial()
    # The distance still to go, kept for the stall window only: a ring of window + 1 rows.
    ring = b.window + 1
    togo = np.zeros((ring, size))
    togo[0] = to_go0
    end_tick = np.zeros(size, dtype=int)
    tick_seconds = np.zeros(ticks)
    b.scanner.first(state)
    stage = np.zeros(size, dtype=np.int8)  # codes into STAGES
    rows = np.flatnonzero(outcome == _RUNNING)
    work: list[NDArray[np.float64]] = []
    out = np.zeros((0, width))
    fn: Any = None

    def gather() -> None:
        nonlocal out, fn, work
        n_rows = _bucket(rows.size, size)
        pad = np.concatenate([rows, np.full(n_rows - rows.size, rows[0])])
        fn = tick_fns.mapped("fused", n_rows)
        sources = [state, b.goals, memory, gains, b.limits, b.p_model, b.goals]
        if has_obstacles:
            sources += [worlds, b.radius[:, None]]
        for buffer, full in zip(fn.inputs, sources, strict=True):
            buffer[...] = full[pad]
        live_rows["tolerance"] = b.tolerance[rows]
        live_rows["limit"] = b.limit_ticks[rows]
        work = fn.inputs
        out = fn.outputs[0]
        # Untouched pages cost nothing: the chunk may reach to the time limit.
        left = ticks - k if every == 1 else _light_rows(ticks - k, every)
        chunks.append((len(logged), rows, [0], np.empty((left, rows.size, width))))

    k = 0
    if rows.size:
        gather()
    while k < ticks and rows.size:
        t0 = time.perf_counter()
        n_live = rows.size
        who_ran = rows
        full = n_live == size
        sel: Any = slice(None) if full else rows
        if b.scanner.needed:
            state[sel] = work[0][:n_live]
            b.scanner.at(k, state)
        if is_path:
            assert b.path is not None
            live_x = work[0][:n_live]
            index[sel] = lookahead_index(b.path, live_x, index[sel], b.lookahead[sel])
            work[1][:n_live] = target_now = b.path[index[sel]]
        fn.evaluate()
        k += 1
        live = out[:n_live]
        div = b.diverged(live[:, 0:2], None, live[:, x_slot], sel)
        if div is not None:
            # A diverged tick is not executed: the robot keeps its state, its commands read
            # zero (no NaN reaches the logs or the metrics), and its run ends here.
            bad, codes_now = div
            stage[rows[bad]] = codes_now[bad]
            live[bad, 0:6] = 0.0
            live[bad, x_slot] = work[0][:n_live][bad]
            live[bad, mem_slot] = work[2][:n_live][bad]
            if has_obstacles:
                live[bad, clear_slot] = np.inf
        if acc is not None:
            gap = live[:, clear_slot] if has_obstacles else None
            acc.tick(
                rows,
                work[0][:n_live],
                live[:, x_slot],
                live[:, 0:2],
                live[:, 2:4],
                live[:, 4:6],
                gap,
            )
        work[0][...] = out[:, x_slot]
        work[2][...] = out[:, mem_slot]
        new_state, d_goal = live[:, x_slot], live[:, goal_slot]
        to_go = b.to_go(new_state, index[sel], d_goal) if is_path else d_goal
        togo[k % ring, sel] = to_go
        past = togo[(k - b.window) % ring, sel] if k >= b.window else None
        collided = live[:, clear_slot] < 0 if has_obstacles else no_collision[:n_live]
        ended, codes = b.ends(
            k,
            d_goal,
            to_go,
            past,
            collided,
            live_rows["tolerance"],
            live_rows["limit"],
            index[sel],
            None if div is None else div[0],
        )
        last = k >= ticks or (codes is not None and bool(ended.all()))
        # Full logs keep every tick; light logs every `every`-th and the last.
        if every == 1 or (every and k % every == 0) or last:
            r = len(logged)
            logged.append(k)
            written = chunks[-1][2]
            chunks[-1][3][written[0]] = live
            written[0] += 1
            if is_path:
                assert targets is not None
                targets[r - 1, sel] = target_now
                index_log[r - 1, sel] = index[sel]
        if codes is not None:
            who = rows[ended]
            outcome[who] = codes
            end_tick[who] = k
            state[rows] = work[0][:n_live]
            memory[rows] = work[2][:n_live]  # the live rows' memory, kept
            rows = rows[~ended]
            if rows.size:
                gather()
        tick_seconds[k - 1] = time.perf_counter() - t0
        if acc is not None:
            acc.tick_time(who_ran, tick_seconds[k - 1])

    # Robot-major, so that each robot's rows are contiguous (the scatter of the chunks and
    # the frozen tail are block copies); the result's arrays are time-major views of it.
    ticks_logged = np.array(logged)
    n_rows = ticks_logged.size
    log = np.zeros((size, n_rows, width))
    log[:, 0, x_slot] = b.start
    for first, who, written, chunk in chunks:
        log[who, first : first + written[0]] = chunk[: written[0]].transpose(1, 0, 2)
    # A finished robot's log rows: its state and memory at its end, zero commands. Point-to-
    # point runs log the goal as the target while the run lasts.
    held = slice(6, 11 + m)  # state and memory, side by side
    point_targets = np.zeros((size, n_rows - 1, 2)) if targets is None else None
    for i in range(size):
        e = int(end_tick[i])
        after = int(np.searchsorted(ticks_logged, e, side="right"))  # first row past its end
        if point_targets is not None:
            point_targets[i, : after - 1] = b.goals[i]
        if after < n_rows:
            log[i, after:, held] = (
                np.r_[state[i], memory[i]] if e > 0 else np.r_[b.start[i], memory0[i]]
            )
            if is_path:
                index_log[after - 1 :, i] = index[i] if e > 0 else 0
    if point_targets is not None:
        targets = point_targets.transpose(1, 0, 2)
    assert targets is not None
    by_time = log.transpose(1, 0, 2)
    return _Logs(
        ticks=k,
        states=by_time[:, :, x_slot],
        targets=targets[: n_rows - 1],
        raw=by_time[1:, :, 0:2],
        filtered=by_time[1:, :, 2:4],
        commands=by_time[1:, :, 4:6],
        controller_memory=dict(controller.unpack(by_time[1:, :, mem_slot])._asdict()),
        filter_memory={},
        target_index=index_log[: n_rows - 1],
        outcome=outcome,
        end_tick=end_tick,
        tick_seconds=tick_seconds[:k],
        logged=ticks_logged,
        stage=stage,
        accumulator=acc,
    )


def _per_robot(field: Any, n: int) -> bool:
    return isinstance(field, np.ndarray) and field.shape[:1] == (n,)


def _subset(memory: Any, rows: NDArray[np.int_], n: int) -> Any:
    """A filter memory (a NamedTuple) for the robots ``rows`` of ``n``.

    Its per-robot arrays are indexed; any other field (a solver cache) is shared.
    """
    return type(memory)(*(v[rows] if _per_robot(v, n) else v for v in memory))


def _scatter(full: Any, part: Any, rows: NDArray[np.int_], n: int) -> Any:
    """``full`` with the robots ``rows`` of ``n`` set from ``part``.

    Per-robot arrays are copied and written; any other field is taken from ``part``.
    """
    fields = []
    for whole, some in zip(full, part, strict=True):
        if _per_robot(whole, n):
            whole = np.array(whole)
            whole[rows] = some
            fields.append(whole)
        else:
            fields.append(some)
    return type(full)(*fields)


def _run_general(b: _Batch, controller: Any, avoidance: Any, tick_fns: _TickFunctions) -> _Logs:
    """The loop with a filter (or a hand-written controller).

    Controller and clamp in one Function (or the controller's own ``step``), the numeric
    filter, then clamp and RK4 in another. With a CasADi law and a filter whose memory is
    per-robot arrays (``compactable``, the default), the batch is compacted to the robots
    still running, as in :func:`_run_fused`: the Functions run on buckets of live rows
    (:func:`_bucket`), the filter and the LiDAR on the live robots only. Otherwise (the MPC's
    and the safety filter's OSQP problems are one per robot row) every row is computed and a
    finished robot's rows are masked. Either way a finished robot's log rows keep its state
    and memory and zero commands.
    """
    size, ticks = b.size, b.ticks
    every = b.sim.log_every
    n_rows = _light_rows(ticks, every)  # state rows; a tick's logs go with the state after it
    symbolic = hasattr(controller, "law_key")
    if symbolic:
        gains = np.ascontiguousarray(
            np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
        )
        memory = controller.pack(controller.init(size), size)
        mem_log = np.zeros((n_rows - 1, size, controller.memory_size))
        c_mem = None
    else:
        c_mem = controller.init(size)
    state = b.start.copy()
    states = np.zeros((n_rows, size, 5))
    states[0] = state
    targets = np.zeros((n_rows - 1, size, 2))
    raw_log, filt_log, cmd_log = (np.zeros((n_rows - 1, size, 2)) for _ in range(3))
    index_log = np.zeros((n_rows - 1, size), dtype=int)
    # The distance still to go, kept for the stall window only: a ring of window + 1 rows.
    ring = b.window + 1
    togo = np.zeros((ring, size))
    tick_seconds = np.zeros(ticks)
    c_log, f_log = _Log(n_rows - 1), _Log(n_rows - 1)
    f_mem = avoidance.init(size)
    # Compacted when the law is CasADi's and the filter's memory is per-robot arrays (or the
    # filter says so with `compactable`): then a robot's rows can be dropped when it ends.
    per_robot = all(_per_robot(v, size) for v in f_mem)  # (a filter may say otherwise)
    compact = symbolic and bool(getattr(avoidance, "compactable", per_robot))
    index = np.zeros(size, dtype=int)
    outcome, togo[0] = b.initial()
    acc = _accumulator(b)
    logged = [0]
    end_tick = np.zeros(size, dtype=int)
    active = outcome == _RUNNING
    b.scanner.first(state)
    stage = np.zeros(size, dtype=np.int8)  # codes into STAGES
    # SPEC §8's stale-scan stop. A healthy scanner's scan is at most (every - 1) ticks old,
    # so the check only runs when a fault or the settings can make one older.
    faults = b.scanner.faults
    check_stale = getattr(avoidance, "needs_scan", True) and (
        faults.frozen_after is not None
        or faults.delay > 0
        or (b.scanner.every - 1) * b.sim.dt > b.sim.max_scan_age
    )
    has_obstacles = b.obstacles.shape[-2] > 0
    worlds = np.broadcast_to(b.obstacles, (size, *b.obstacles.shape[-2:])).reshape(size, -1)
    rows = np.flatnonzero(active)  # the robots computed each tick
    n_live = rows.size
    # The Functions' own buffers, for the rows of the current bucket: the constant inputs are
    # written when the rows change, the rest every tick.
    post_fn: Any = None
    pre_fn: Any = None
    f_live = f_mem  # the filter's memory of the rows computed

    def gather() -> None:
        nonlocal post_fn, pre_fn, f_live, n_live
        n_live = rows.size
        bucket = _bucket(n_live, size) if compact else size
        pad = np.concatenate([rows, np.full(bucket - n_live, rows[0])])
        post_fn = tick_fns.mapped("post", bucket)
        constants = [b.limits, None, b.p_model, b.goals]
        if has_obstacles:
            constants += [worlds, b.radius[:, None]]
        for buffer, value in zip(post_fn.inputs[1:], constants, strict=True):
            if value is not None:
                buffer[...] = value[pad]
        if symbolic:
            pre_fn = tick_fns.mapped("pre", bucket)
            pre_fn.inputs[3][...], pre_fn.inputs[4][...] = gains[pad], b.limits[pad]
            pre_fn.inputs[1][...] = b.goals[pad]
            pre_fn.inputs[2][...] = memory[pad]
        if compact and n_live < size:
            f_live = _subset(f_mem, rows, size)
            b.scanner.rows(rows)

    if not compact:
        rows = np.arange(size)  # every row, finished ones masked
    if rows.size:
        gather()
    no_collision = np.zeros(size, dtype=bool)
    k = 0
    while k < ticks and active.any():
        t0 = time.perf_counter()
        full = n_live == size
        sel: Any = slice(None) if full else rows
        scan = b.scanner.at(k, state, None if full else rows)
        x = state if full else state[sel]
        if b.path is not None:
            index[sel] = np.where(
                active[sel], lookahead_index(b.path, x, index[sel], b.lookahead[sel]), index[sel]
            )
            target = b.path[index[sel]]
        else:
            target = b.goals if full else b.goals[sel]
        live = active[sel][:, None]
        if symbolic:
            pre = pre_fn.outputs[0]
            pre_fn.inputs[0][:n_live] = x
            pre_fn.inputs[2][:n_live] = memory[sel]
            if b.path is not None:
                pre_fn.inputs[1][:n_live] = target
            pre_fn.evaluate()
            raw, seen = pre[:n_live, 0:2], pre[:n_live, 2:4]
            memory[sel] = np.where(live, pre[:n_live, 4:], memory[sel])
        else:
            raw, c_mem = controller.step(state, target, c_mem)
            # SPEC §2: every controller output goes through the clamp, so the filter works on
            # a command the robot can execute; SPEC §7: the filter's output is clamped again
            # (in the post Function).
            seen = clamp(raw, b.limits[:, 0], b.limits[:, 1]) if b.sim.clamp_before_filter else raw
        filtered, f_live = avoidance.step(np.ascontiguousarray(seen), scan, x, target, f_live)
        if check_stale and scan is not None:
            filtered, _ = stale_stop(filtered, scan, k * b.sim.dt, b.sim.max_scan_age)
        post = post_fn.outputs[0]
        post_fn.inputs[0][:n_live], post_fn.inputs[2][:n_live] = filtered, x
        post_fn.evaluate()
        command = np.where(live, post[:n_live, 0:2], 0.0)
        new_x = np.where(live, post[:n_live, 2:7], x)
        k += 1
        gaps = post[:n_live, 8] if has_obstacles else None
        div = b.diverged(raw, filtered, new_x, sel)
        if div is not None:
            # A diverged tick is not executed: the robot keeps its state, its commands read
            # zero (no NaN reaches the logs or the metrics), and its run ends here.
            bad = div[0] & active[sel]
            who_bad = np.flatnonzero(bad) if full else rows[bad]
            stage[who_bad] = div[1][bad]
            raw, filtered = np.where(bad[:, None], 0.0, raw), np.where(bad[:, None], 0.0, filtered)
            command = np.where(bad[:, None], 0.0, command)
            new_x = np.where(bad[:, None], x, new_x)
            if gaps is not None:
                gaps = np.where(bad, np.inf, gaps)
            div = (bad, div[1])
        if acc is not None:
            who = np.flatnonzero(active[sel])
            ran = who if full else rows[who]
            gap = gaps[who] if gaps is not None else None
            acc.tick(ran, x[who], new_x[who], raw[who], filtered[who], command[who], gap)
        d_goal = post[:n_live, 7]
        to_go = np.where(active[sel], b.to_go(new_x, index[sel], d_goal), togo[(k - 1) % ring, sel])
        togo[k % ring, sel] = to_go
        past = togo[(k - b.window) % ring, sel] if k >= b.window else None
        # The clearance of the new state, from the post Function (a finished robot's row is
        # its frozen state's, which `ended &= active` below ignores).
        collided = gaps < 0 if gaps is not None else no_collision[:n_live]
        ended, codes = b.ends(
            k,
            d_goal,
            to_go,
            past,
            collided,
            b.tolerance[sel],
            b.limit_ticks[sel],
            index[sel],
            None if div is None else div[0],
        )
        if full:
            state = new_x
        else:
            state[sel] = new_x
        was_active = active
        if codes is not None:
            new = np.full(n_live, _RUNNING, dtype=np.int8)
            new[ended] = codes
            ended &= active[sel]  # a finished robot's rows are not checked again
            who_ended = np.flatnonzero(ended) if full else rows[ended]
            outcome[who_ended] = new[ended]
            end_tick[who_ended] = k
            active = outcome == _RUNNING
        # Full logs keep every tick; light logs every `every`-th and the last.
        last = k >= ticks or not active.any()
        logging = every == 1 or (every and k % every == 0) or last
        regather = compact and codes is not None and not last
        if logging or regather:  # the whole batch's filter memory, current
            f_mem = f_live if full else _scatter(f_mem, f_live, rows, size)
        if logging:
            r = len(logged)
            logged.append(k)
            states[r] = state
            targets[r - 1, sel] = np.where(live, target, 0.0)
            raw_log[r - 1, sel] = np.where(live, raw, 0.0)
            filt_log[r - 1, sel] = np.where(live, filtered, 0.0)
            cmd_log[r - 1, sel] = command
            index_log[r - 1] = index
            if symbolic:
                mem_log[r - 1] = memory
            else:
                c_log.put(r - 1, c_mem)
            f_log.put(r - 1, f_mem)
        if regather:
            rows = np.flatnonzero(active)
            gather()
        tick_seconds[k - 1] = time.perf_counter() - t0
        if acc is not None:
            acc.tick_time(np.flatnonzero(was_active), tick_seconds[k - 1])
    n = len(logged) - 1
    memory_logs = dict(controller.unpack(mem_log[:n])._asdict()) if symbolic else c_log.trimmed(n)
    return _Logs(
        ticks=k,
        states=states[: n + 1],
        targets=targets[:n],
        raw=raw_log[:n],
        filtered=filt_log[:n],
        commands=cmd_log[:n],
        controller_memory=memory_logs,
        filter_memory=f_log.trimmed(n),
        target_index=index_log[:n],
        outcome=outcome,
        end_tick=end_tick,
        tick_seconds=tick_seconds[:k],
        logged=np.array(logged),
        stage=stage,
        accumulator=acc,
    )
