"""Why closed-loop runs fail: what the comparison report reads off the runs.

Per-run diagnostics of the avoidance filters (VFH's gap turning away from the goal, the
contact at the end of a collision, DWA's left-right reversals), what the emergency stop has
to work with (:func:`braking_distance`, :func:`emergency_stop_budget`), and the collision and
stall tallies of a :class:`~toolbox.compare.Comparison`, including :func:`stall_check`, which
runs stalled runs again without stall detection to see what they would have become.
Nothing here prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.compare import RESULT_OUTCOMES, Comparison, compare
from toolbox.geometry import tracking_errors, wrap_angle
from toolbox.params import DT, LidarParams, RobotParams, SimParams, ZoneParams
from toolbox.simulate import RunResult
from toolbox.world import Scenario

__all__ = [
    "batch_diagnostics",
    "braking_distance",
    "collision_totals",
    "emergency_stop_budget",
    "end_contact",
    "failure_diagnostics",
    "fewest_admissible_tick",
    "filter_statistics",
    "gap_turn_away_share",
    "qp_stall_hold",
    "side_reversals",
    "stall_check",
    "stall_totals",
    "tick_time_stats",
]


def gap_turn_away_share(result: RunResult, threshold: float = math.pi / 2) -> NDArray[np.float64]:
    """Share of VFH's active ticks whose chosen gap points away from the target [-], (n,).

    A tick counts when avoidance was active and the chosen gap's centre ``θ_gap`` is more than
    ``threshold`` from the target direction (both in the body frame): the widest-gap rule
    turning the robot away from its goal. 0 for a run without an active tick.

    Parameters
    ----------
    result : RunResult
        A run with the VFH filter (memory ``active`` and ``gap_angle``).
    threshold : float
        Angle from the target direction beyond which a gap counts as "away" [rad].

    Returns
    -------
    ndarray, shape (n,)
        Per run, the away ticks over the active ticks before its end, in ``[0, 1]`` [-].

    Raises
    ------
    ValueError
        When the run's filter memory lacks ``gap_angle`` or ``active`` (not a VFH run).
    """
    mem = result.filter_memory
    if "gap_angle" not in mem or "active" not in mem:
        raise ValueError(f"gap_turn_away_share needs a VFH run, got filter {result.filter!r}")
    _, beta = tracking_errors(result.states[:-1], result.targets)
    away = np.abs(wrap_angle(mem["gap_angle"] - beta)) > threshold
    ticks = np.arange(beta.shape[0])[:, None] < result.end_tick[None, :]
    active = mem["active"] & ticks
    return np.asarray(np.sum(active & away, axis=0) / np.maximum(np.sum(active, axis=0), 1))


def end_contact(result: RunResult) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Speed and the bearing of the nearest obstacle at the end of each run.

    For a collision this is the impact: how fast the robot was going and where, relative to
    its heading, the obstacle it hit lay (the direction to the nearest circle's centre, which
    is the direction to the nearest surface point).

    Parameters
    ----------
    result : RunResult
        A simulation result.

    Returns
    -------
    speed : ndarray, shape (n,)
        ``v`` at the end [m/s].
    bearing : ndarray, shape (n,)
        Body-frame bearing of the nearest obstacle, wrapped to ``[-π, π)`` [rad]; 0 in a world
        without obstacles.

    Examples
    --------
    >>> from toolbox import load_scenario, make_controller, simulate
    >>> r = simulate(load_scenario("single_obstacle"), make_controller("pid"))
    >>> speed, bearing = end_contact(r)  # no filter: straight into the circle ahead
    >>> round(float(speed[0]), 2), round(float(np.degrees(bearing[0])), 1)
    (1.0, 0.0)
    """
    n = result.n
    end = result.states[result.end_tick, np.arange(n)]  # (n, 5)
    obs = result.obstacles if result.obstacles.ndim == 3 else result.obstacles[None]
    obs = np.broadcast_to(obs, (n, *obs.shape[1:]))
    dx, dy = obs[..., 0] - end[:, 0, None], obs[..., 1] - end[:, 1, None]
    gap = np.where(obs[..., 2] > 0, np.hypot(dx, dy) - obs[..., 2], np.inf)
    if gap.shape[1] == 0:
        return end[:, 3].copy(), np.zeros(n)
    j = np.argmin(gap, axis=1)
    rows = np.arange(n)
    bearing = wrap_angle(np.arctan2(dy[rows, j], dx[rows, j]) - end[:, 2])
    has = np.isfinite(gap[rows, j])
    return end[:, 3].copy(), np.where(has, bearing, 0.0)


def side_reversals(result: RunResult) -> NDArray[np.int_]:
    """How often DWA's turn term switched between left and right during each run, (n,).

    Counts the ticks whose chosen side is the opposite of the last nonzero side before them
    (inactive ticks in between do not reset it).

    Parameters
    ----------
    result : RunResult
        A run with the DWA filter (memory ``side``).

    Returns
    -------
    ndarray of int, shape (n,)
        Per run, the ticks before its end whose side reversed the last nonzero one; 0 for a
        run that never turned, or always to one side.

    Raises
    ------
    ValueError
        When the run's filter memory lacks ``side`` (not a DWA run).
    """
    if "side" not in result.filter_memory:
        raise ValueError(f"side_reversals needs a DWA run, got filter {result.filter!r}")
    side = result.filter_memory["side"].astype(int)  # (T, n)
    ticks = np.arange(side.shape[0])[:, None] < result.end_tick[None, :]
    side = np.where(ticks, side, 0)
    index = np.where(side != 0, np.arange(side.shape[0])[:, None], -1)
    last = np.maximum.accumulate(index, axis=0)  # last nonzero tick at or before k
    previous = np.vstack([np.full((1, side.shape[1]), -1), last[:-1]])
    prev_side = np.where(
        previous >= 0, np.take_along_axis(side, np.maximum(previous, 0), axis=0), 0
    )
    return np.asarray(np.sum((side != 0) & (prev_side == -side), axis=0))


def braking_distance(robot: RobotParams | None = None, dt: float = DT) -> float:
    """Distance the robot rolls from ``v_max`` after its command drops to zero [m].

    Integrates the model's own RK4 step (SPEC (4), (6)) with ``u = 0`` until the speed is
    below ``1e-9 v_max``. The emergency stop can only act on the latest scan, so at worst the
    robot also covers ``v_max / rate`` between a scan and the next.

    Parameters
    ----------
    robot : RobotParams, optional
        SPEC defaults when omitted.
    dt : float
        Step [s].

    Returns
    -------
    float
        Distance covered along the heading until the robot is at rest [m], ``v_max /
        (k_act + β_lin)`` up to the RK4 step's error.

    Examples
    --------
    >>> round(braking_distance(), 4)  # v_max / (k_act + beta_lin) = 1 / 5.1
    0.1961
    """
    from toolbox.model import default_model, rk4

    robot = robot or RobotParams()
    step = rk4(default_model(), dt)
    x = np.array([0.0, 0.0, 0.0, robot.v_max, 0.0])
    u, p = np.zeros(2), robot.model_parameters
    for _ in range(100_000):
        if x[3] < 1e-9 * robot.v_max:
            break
        x = np.asarray(step(x, u, p)).ravel()
    else:  # pragma: no cover - only with a drag-free, actuator-free robot
        raise ValueError("braking_distance: the robot does not come to rest")
    return float(x[0])


def _median(values: NDArray[np.float64]) -> float | None:
    return float(np.median(values)) if values.size else None


def failure_diagnostics(result: RunResult, zones: ZoneParams | None = None) -> dict[str, Any]:
    """Numbers that explain how one batch of runs failed, for :func:`compare`'s ``extra``.

    Always: the number of collisions, the median speed at impact, and the share of collisions
    whose obstacle lay outside the emergency-stop cone ``|φ| <= stop_half_angle`` (a flank or
    sideswipe contact the stop never sees). With a potential-field run (memory
    ``speed_factor``): the share of stalled runs whose final speed factor is 0 (stuck inside
    ``r_crit``) and the median ``|ω|`` applied on their last tick (the controller's turn and
    the repulsive steering cancelling). With DWA (memory ``side``): the median number of
    left-right reversals in stalled runs. With VFH (memory ``gap_angle``): the median share of
    active ticks whose chosen gap pointed more than 90° from the target
    (:func:`gap_turn_away_share`). A median of no run is None.

    Parameters
    ----------
    result : RunResult
        One batch.
    zones : ZoneParams, optional
        Supplies the cone; SPEC defaults when omitted.

    Returns
    -------
    dict
        ``collisions`` and ``stalled`` (counts), ``impact_speed_median_m_s`` (median ``|v|``
        at impact [m/s]), ``impact_outside_stop_cone`` (count) and
        ``impact_outside_stop_cone_share`` (of the collisions); with a potential-field run
        also ``stalled_speed_factor_zero_share`` and ``stalled_final_abs_omega_median_rad_s``
        [rad/s], with DWA ``stalled_side_reversals_median``, with VFH
        ``gap_away_share_median``. Medians and shares of no run are None.
    """
    zones = zones or ZoneParams()
    outcome = np.asarray(result.outcome)
    collided, stalled = outcome == "collision", outcome == "stalled"
    speed, bearing = end_contact(result)
    out: dict[str, Any] = {
        "collisions": int(collided.sum()),
        "stalled": int(stalled.sum()),
        "impact_speed_median_m_s": _median(np.abs(speed[collided])),
        "impact_outside_stop_cone": int(
            np.sum(collided & (np.abs(bearing) > zones.stop_half_angle))
        ),
        "impact_outside_stop_cone_share": (
            float(np.mean(np.abs(bearing[collided]) > zones.stop_half_angle))
            if collided.any()
            else None
        ),
    }
    mem = result.filter_memory
    last = np.maximum(result.end_tick - 1, 0)
    rows = np.arange(result.n)
    if "speed_factor" in mem and "force" in mem and mem["speed_factor"].shape[0]:
        factor = mem["speed_factor"][last, rows]
        omega = np.abs(result.commands[last, rows, 1])
        out["stalled_speed_factor_zero_share"] = (
            float(np.mean(factor[stalled] <= 0.0)) if stalled.any() else None
        )
        out["stalled_final_abs_omega_median_rad_s"] = _median(omega[stalled])
    if "side" in mem:
        out["stalled_side_reversals_median"] = _median(
            side_reversals(result)[stalled].astype(float)
        )
    if "gap_angle" in mem:
        share = gap_turn_away_share(result)
        had_active = np.any(mem["active"], axis=0)
        out["gap_away_share_median"] = _median(share[had_active])
    return out


def emergency_stop_budget(
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    zones: ZoneParams | None = None,
    dt: float = DT,
) -> dict[str, float]:
    """What the emergency stop has to work with, and the fastest speed it can stop from.

    The stop trips at ``r_crit`` from the sensor, which leaves ``r_crit - R`` between the robot
    disc (radius ``R``) and the obstacle. From speed ``v`` the robot rolls ``v / (k_act +
    β_lin)`` after the command drops to zero (the exponential braking of SPEC (4), which
    scales with ``v``; its size from ``v_max`` is measured with the model by
    :func:`braking_distance`, not retyped), and the scan it acts on may be up to
    ``v / rate`` of travel old; the stop prevents a collision only when both fit the margin.
    Looking only within ``±stop_half_angle``, it misses every point of the robot's swept
    corridor (half-width ``R``) nearer than ``R / sin(stop_half_angle)``.

    Parameters
    ----------
    robot : RobotParams, optional
        SPEC defaults when omitted.
    lidar : LidarParams, optional
        Supplies the scan rate; SPEC defaults when omitted.
    zones : ZoneParams, optional
        Supplies ``r_crit`` and the cone; SPEC defaults when omitted.
    dt : float
        Step of the braking integration [s].

    Returns
    -------
    dict
        ``stop_margin_m`` (``r_crit - R``), ``braking_distance_m`` (from ``v_max``),
        ``scan_latency_distance_m`` (``v_max / rate``), ``stop_safe_speed_m_s`` (the largest
        ``v`` with ``v / (k_act + β_lin) + v / rate <= r_crit - R``) and
        ``corridor_outside_cone_m`` (``R / sin(stop_half_angle)``).

    Examples
    --------
    >>> b = emergency_stop_budget()
    >>> round(b["stop_margin_m"], 3), round(b["stop_safe_speed_m_s"], 3)  # 0.1 / (1/5.1 + 1/10)
    (0.1, 0.338)
    """
    robot = robot or RobotParams()
    lidar = lidar or LidarParams()
    zones = zones or ZoneParams()
    braking = braking_distance(robot, dt)
    margin = zones.r_crit - robot.robot_radius
    return {
        "stop_margin_m": margin,
        "braking_distance_m": braking,
        "scan_latency_distance_m": robot.v_max / lidar.rate,
        # Largest speed v whose stop fits the margin: v / (k_act + beta_lin) + v / rate <=
        # margin; the braking distance scales with v, so braking / v_max is the model's ratio.
        "stop_safe_speed_m_s": margin / (braking / robot.v_max + 1.0 / lidar.rate),
        "corridor_outside_cone_m": robot.robot_radius / math.sin(zones.stop_half_angle),
    }


def stall_check(
    comparison: Comparison,
    worlds: Sequence[Scenario],
    pairs: Sequence[tuple[str, str]] | None = None,
    *,
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    progress: Callable[[int], object] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Run the stalled runs again with stall detection off, to see what they would become.

    For each (controller, filter) pair, the worlds whose run ended ``stalled`` are run again
    as one batch with a stall window longer than any time limit (the clamp before the filter
    as in the comparison): each then ends at the goal, in a collision or at its time limit.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare` or :func:`monte_carlo`, with registry names as labels.
    worlds : sequence of Scenario
        The comparison's worlds, by name (``comparison.scenarios``).
    pairs : sequence of (str, str), optional
        ``(controller, filter)`` pairs to check; all combinations when omitted.
    robot, lidar : optional
        As the comparison ran them; SPEC defaults when omitted.
    progress : callable, optional
        Called with ``1`` after each pair.

    Returns
    -------
    dict
        ``[controller][filter]``: ``stalled`` (count); where any stalled also
        ``without_stall_detection`` (outcome to count, :data:`RESULT_OUTCOMES`),
        ``stalled_at_median_s`` (median end time of the stalled runs) and
        ``ended_without_median_s`` (median end time of their reruns) [s].

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> world = load_scenario("open_field")
    >>> c = compare(world, ["pid"], ["none"], keep_results=False)
    >>> stall_check(c, [world])  # nothing stalled, nothing to rerun
    {'pid': {'none': {'stalled': 0}}}
    """
    by_name = {w.name: w for w in worlds}
    missing = [name for name in comparison.scenarios if name not in by_name]
    if missing:
        raise ValueError(f"stall_check: worlds must include every scenario, missing {missing[0]!r}")
    if pairs is None:
        pairs = [(c, f) for c in comparison.controllers for f in comparison.filters]
    never = SimParams(  # a stall window longer than any time limit
        record_scans=False, stall_window=1e4, clamp_before_filter=comparison.saturate
    )
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for c, f in pairs:
        m = comparison.metrics[(c, f)]
        stalled = np.flatnonzero(m["outcome"] == "stalled")
        entry: dict[str, Any] = {"stalled": int(stalled.size)}
        if stalled.size:
            again = compare(
                [by_name[comparison.scenarios[i]] for i in stalled],
                [c],
                [f],
                robot=robot,
                lidar=lidar,
                sim=never,
                keep_results=False,
            )
            outcome = again.metrics[(c, f)]["outcome"]
            entry["without_stall_detection"] = {
                o: int(np.sum(outcome == o)) for o in RESULT_OUTCOMES
            }
            entry["stalled_at_median_s"] = float(np.median(m["end_time_s"][stalled]))
            entry["ended_without_median_s"] = float(np.median(again.metrics[(c, f)]["end_time_s"]))
        out.setdefault(c, {})[f] = entry
        if progress is not None:
            progress(1)
    return out


def stall_totals(checks: Iterable[Mapping[str, Mapping[str, Mapping[str, Any]]]]) -> dict[str, int]:
    """What all stalled runs of several :func:`stall_check` results became, in total.

    Parameters
    ----------
    checks : iterable of dict
        :func:`stall_check` results.

    Returns
    -------
    dict
        ``stalled_runs``, and the count of each outcome other than ``stalled`` (the reruns can
        no longer stall).

    Examples
    --------
    >>> a = {"pid": {"pf": {"stalled": 2, "without_stall_detection": {"goal": 1, "collision": 0,
    ...      "stalled": 0, "timeout": 1}}}}
    >>> stall_totals([a, {"pid": {"none": {"stalled": 0}}}])
    {'stalled_runs': 2, 'goal': 1, 'collision': 0, 'timeout': 1, 'diverged': 0}
    """
    totals = {"stalled_runs": 0, **{o: 0 for o in RESULT_OUTCOMES if o != "stalled"}}
    for per in checks:
        for fs in per.values():
            for e in fs.values():
                totals["stalled_runs"] += e["stalled"]
                for o, k in e.get("without_stall_detection", {}).items():
                    if o != "stalled":
                        totals[o] += k
    return totals


def collision_totals(
    comparison: Comparison, filters: Sequence[str] | None = None
) -> dict[str, Any]:
    """Collisions of some filters' runs, and the share with an obstacle outside the stop cone.

    Parameters
    ----------
    comparison : Comparison
        Run with ``extra=failure_diagnostics``.
    filters : sequence of str, optional
        Filter labels counted; every filter but ``"none"`` when omitted.

    Returns
    -------
    dict
        ``collisions``, ``outside`` (of those, the obstacle outside the emergency-stop cone)
        and ``outside_share`` (0 without collisions).

    Examples
    --------
    >>> c = Comparison(("w",), ("pid",), ("dwa",), {}, extras={("pid", "dwa"): {
    ...     "collisions": 4, "impact_outside_stop_cone": 3}})
    >>> collision_totals(c)
    {'collisions': 4, 'outside': 3, 'outside_share': 0.75}
    """
    if not comparison.extras:
        raise ValueError("collision_totals needs a comparison run with extra=failure_diagnostics")
    chosen = [f for f in comparison.filters if f != "none"] if filters is None else filters
    hits = outside = 0
    for (_, f), d in comparison.extras.items():
        if f in chosen:
            hits += d["collisions"]
            outside += d["impact_outside_stop_cone"]
    return {"collisions": hits, "outside": outside, "outside_share": outside / max(hits, 1)}


def _live(result: RunResult) -> NDArray[np.bool_]:
    """``(T, n)``: the ticks each robot's run lasted."""
    return np.arange(result.commands.shape[0])[:, None] < result.end_tick[None, :]


def filter_statistics(result: RunResult) -> dict[str, Any]:
    """What the filter did over a batch, pooled over every live tick of every run.

    ``intervention_share``: the share of ticks on which the filter changed the command it was
    handed. For the ``qp`` safety filter (memory ``status`` and ``min_h``) also the histogram
    of its statuses (:data:`toolbox.avoidance.safety_filter.STATUSES`), the smallest barrier
    value met, and the share of ticks the symmetry rule's side was set. Deterministic.

    Parameters
    ----------
    result : RunResult
        One batch.

    Returns
    -------
    dict
        ``ticks`` (live ticks pooled) and ``intervention_share``; for the ``qp`` filter also
        ``status_counts`` (status name to count), ``min_h_m`` (smallest finite barrier value
        [m], None when there is none) and ``rule_share``.
    """
    from toolbox.avoidance.safety_filter import STATUSES

    live = _live(result)
    changed = np.any(result.commands_filtered != result.filter_inputs, axis=2)
    out: dict[str, Any] = {
        "ticks": int(live.sum()),
        "intervention_share": float(np.sum(changed & live) / max(int(live.sum()), 1)),
    }
    mem = result.filter_memory
    if "status" in mem and "min_h" in mem:
        status = mem["status"][live]
        out["status_counts"] = {s: int(np.sum(status == i)) for i, s in enumerate(STATUSES)}
        min_h = mem["min_h"][live]
        finite = np.isfinite(min_h)
        out["min_h_m"] = float(min_h[finite].min()) if finite.any() else None
        held = mem["held"][live] | (mem["back_ticks"][live] > 0)
        out["rule_share"] = float(held.mean()) if held.size else 0.0
    return out


def tick_time_stats(result: RunResult) -> dict[str, Any]:
    """Wall time per tick and robot of a batch: median and 99th percentile [s].

    Each batch tick's time is shared among the robots still running on it (a robot counts
    only while its run lasts). For the ``qp`` filter also its update-and-solve time per solve.
    Not deterministic.

    Parameters
    ----------
    result : RunResult
        One batch.

    Returns
    -------
    dict
        ``tick_median_s`` and ``tick_p99_s`` [s]; for the ``qp`` filter (memory
        ``solve_time``) also ``solve_median_s`` and ``solve_p99_s`` [s], over the ticks that
        solved. None where there is no tick to take them of.
    """
    live = _live(result).sum(axis=1)
    per_robot = result.tick_seconds[live > 0] / live[live > 0]
    out: dict[str, Any] = {
        "tick_median_s": float(np.median(per_robot)) if per_robot.size else None,
        "tick_p99_s": float(np.percentile(per_robot, 99)) if per_robot.size else None,
    }
    solve = result.filter_memory.get("solve_time")
    if solve is not None:
        t = solve[solve > 0]
        out["solve_median_s"] = float(np.median(t)) if t.size else None
        out["solve_p99_s"] = float(np.percentile(t, 99)) if t.size else None
    return out


def batch_diagnostics(result: RunResult) -> dict[str, Any]:
    """What a comparison keeps of each batch besides its metrics (``extra`` of ``compare``).

    Parameters
    ----------
    result : RunResult
        One batch.

    Returns
    -------
    dict
        :func:`failure_diagnostics`, with ``filter`` (:func:`filter_statistics`) and
        ``timing`` (:func:`tick_time_stats`, wall-clock, not deterministic).
    """
    return {
        **failure_diagnostics(result),
        "filter": filter_statistics(result),
        "timing": tick_time_stats(result),
    }


def qp_stall_hold(
    comparison: Comparison,
    seeds: Sequence[int],
    controllers: Sequence[str],
    label: str = "qp",
    sim: SimParams | None = None,
) -> dict[str, Any]:
    """How held the ``qp`` filter's stalled clutter runs were over their last stall window.

    The stalled runs of each controller's batch under the filter are run again (the same
    seeded ``clutter`` worlds, the filter with its default parameters) to read the filter's
    memory: on each tick of the last stall window, whether the filter held the robot (its
    symmetry rule's ``held`` or a back-off), and the robot's speed.

    Parameters
    ----------
    comparison : Comparison
        A Monte-Carlo comparison over ``clutter`` worlds (:func:`~toolbox.compare.monte_carlo`).
    seeds : sequence of int
        The seeds of its worlds, in order.
    controllers : sequence of str
        The controllers whose stalled runs are run again (registry names).
    label : str
        The filter's label in the comparison.
    sim : SimParams, optional
        The stall window's length and the tick; SPEC defaults when omitted.

    Returns
    -------
    dict
        ``stalled_held_share``: the smallest and largest share of held ticks over the runs
        (empty when none stalled); ``stalled_mean_speed_m_s``: the mean ``|v|`` over their
        windows [m/s] (None when none stalled).

    Raises
    ------
    ValueError
        When ``seeds`` does not give one seed per world of the comparison.
    """
    from toolbox.avoidance import SafetyFilter
    from toolbox.compare import clutter_worlds
    from toolbox.controllers import make_controller
    from toolbox.simulate import simulate

    if len(seeds) != comparison.n:
        raise ValueError(
            f"qp_stall_hold: seeds has {len(seeds)} seeds; allowed: one per world ({comparison.n})"
        )
    sim = sim or SimParams()
    window = round(sim.stall_window / sim.dt)
    shares, speeds = [], []
    for c in controllers:
        stalled = np.flatnonzero(comparison.metrics[(c, label)]["outcome"] == "stalled")
        if not stalled.size:
            continue
        r = simulate(
            clutter_worlds([seeds[int(i)] for i in stalled]), make_controller(c), SafetyFilter()
        )
        for i in range(r.n):
            k = int(r.end_tick[i])
            last = slice(max(k - window, 0), k)
            held = r.filter_memory["held"][last, i] | (r.filter_memory["back_ticks"][last, i] > 0)
            shares.append(float(held.mean()))
            speeds.append(float(np.abs(r.states[last, i, 3]).mean()))
    return {
        "stalled_held_share": [min(shares), max(shares)] if shares else [],
        "stalled_mean_speed_m_s": float(np.mean(speeds)) if speeds else None,
    }


def fewest_admissible_tick(result: RunResult, robot: int = 0) -> int:
    """The tick of a ``dwa_classic`` run whose plan left the fewest admissible samples, but some.

    Parameters
    ----------
    result : RunResult
        A run of the :class:`~toolbox.avoidance.DWAClassic` filter (memory ``replanned``,
        ``active`` and ``n_admissible``).
    robot : int
        The robot of the batch.

    Returns
    -------
    int
        The tick of the plan, among those where the filter replanned while active and kept at
        least one sample.

    Raises
    ------
    ValueError
        When the run holds no such memory, or no such plan.
    """
    mem = result.filter_memory
    if not {"replanned", "active", "n_admissible"} <= set(mem):
        raise ValueError(
            "fewest_admissible_tick: result is not a dwa_classic run (its filter memory has "
            f"{sorted(mem)}; allowed: one with replanned, active and n_admissible)"
        )
    n = mem["n_admissible"][:, robot]
    planned = np.flatnonzero(mem["replanned"][:, robot] & mem["active"][:, robot] & (n > 0))
    if not planned.size:
        raise ValueError(f"fewest_admissible_tick: robot={robot} never planned with a sample left")
    return int(planned[np.argmin(n[planned])])
