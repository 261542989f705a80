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

from collections.abc import Sequence
from typing import Any

import numpy as np

from toolbox.avoidance.base import PassThrough
from toolbox.faults import fault_streams
from toolbox.model import Model, check_model
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams, ZoneParams
from toolbox.simulate.batch import _Batch, _stack_movers, _stack_obstacles, _stack_shapes
from toolbox.simulate.checks import (
    MAX_HEADING as MAX_HEADING,
)
from toolbox.simulate.checks import (
    RK4_LIMIT as RK4_LIMIT,
)
from toolbox.simulate.checks import (
    _batch_size,
    _broadcast,
    _check_bounds,
    _check_controller_matches,
    _check_filter_matches,
    _check_memory,
    _check_step_size,
    _check_types,
)
from toolbox.simulate.loop import _run
from toolbox.simulate.result import OUTCOMES, STAGES, RunResult
from toolbox.simulate.scans import _Scanner
from toolbox.simulate.tick import _tick_functions
from toolbox.world import Scenario, validate_scenario

__all__ = ["OUTCOMES", "STAGES", "RunResult", "simulate"]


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
    model: Model | None = None,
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
    model : Model, optional
        The dynamics the robots are stepped with (RK4 of its ``f``, SPEC (6)): a user's
        model, for example an identified robot, with the state ``[x, y, θ, v, ω]``, the
        input ``[v_cmd, ω_cmd]`` and the parameters ``[k_act, β_lin, β_ang]`` (filled from
        ``robot``); SPEC's :func:`toolbox.model.build_model` when omitted. The controller
        and the filter keep their own models (a filter that predicts, such as the qp
        filter, takes its own ``model``).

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
        On mismatched batch sizes, a controller discretised for another ``dt``, a controller
        or filter written for another robot (its ``robot``, or its params' ``robot``), a ``dt``
        beyond RK4's stability limit for the robot's actuator, a scan rate that is not a
        whole number of ticks, a start or goal inside an obstacle or beyond
        ``sim.position_bound``, a heading beyond ``MAX_HEADING``, or logs larger than this
        machine's memory.
    TypeError
        When ``controller``, ``avoidance``, ``scenario`` or ``model`` is not what it must
        be; a model of other sizes is a ValueError.
    """
    model = check_model(model, "simulate")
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
    _check_controller_matches(controller, robots)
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
    shapes, shape_world = _stack_shapes(scenarios)
    movers = _stack_movers(scenarios)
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
    tick_fns = _tick_functions(
        controller if symbolic else None, sim.dt, sim.clamp_before_filter, sim.backend, model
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
            shapes,
            shape_world,
            movers,
        ),
        shapes=shapes,
        shape_world=shape_world,
        movers=movers,
    )
    logs = _run(batch, controller, avoidance, tick_fns)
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
        shapes=shapes,
        shape_world=None if shapes is None else shape_world,
        movers=None if movers is None else tuple(movers.per_robot),
    )
