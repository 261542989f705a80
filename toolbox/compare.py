"""Every controller beside every filter on the same worlds: batched runs, metrics, summaries.

:func:`compare` runs each (controller, filter) combination as one batch over a list of worlds
(the shipped scenarios, or many seeded clutter worlds) and keeps each robot's metrics;
:func:`monte_carlo` is that over ``clutter`` worlds, one batch of all worlds per combination;
:func:`summarize` turns a combination's metrics into outcome rates and medians with their
spread; :func:`format_table` renders either as text. What the comparison report reads off the
runs is here too: the fastest combination per world (:func:`winners`), collision and stall
tallies (:func:`collision_totals`, :func:`stall_check`, :func:`stall_totals`), and what the
emergency stop has to work with (:func:`emergency_stop_budget`). Nothing here prints.

The simulator clamps each controller output before the filter sees it and again after
(:attr:`toolbox.params.SimParams.clamp_before_filter`); turning that off is the ablation the
comparison report shows.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance import FILTERS, make_filter
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.geometry import tracking_errors, wrap_angle
from toolbox.metrics import METRICS, run_metrics
from toolbox.params import LidarParams, RobotParams, SimParams, ZoneParams
from toolbox.simulate import OUTCOMES, RunResult, simulate
from toolbox.world import Scenario, load_scenario

__all__ = [
    "RESULT_OUTCOMES",
    "Comparison",
    "braking_distance",
    "clutter_worlds",
    "collision_totals",
    "compare",
    "emergency_stop_budget",
    "end_contact",
    "failure_diagnostics",
    "format_table",
    "gap_turn_away_share",
    "mean_tick_time",
    "monte_carlo",
    "side_reversals",
    "stall_check",
    "stall_totals",
    "summarize",
    "wilson_interval",
    "winners",
]

#: Outcomes a finished run can have, in table order.
RESULT_OUTCOMES = tuple(o for o in OUTCOMES if o != "running")
#: Metrics whose medians are taken over the runs that reached the goal only: a run that hit
#: something after 1 m has a short path, which says nothing about detours.
_GOAL_ONLY = ("time_to_goal_s", "path_length_m", "path_ratio")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Runs of every (controller, filter) combination on the same batch of worlds.

    Attributes
    ----------
    scenarios : tuple of str
        World names, one per robot of every batch.
    controllers, filters : tuple of str
        Labels in table order (registry names unless given otherwise).
    metrics : dict
        ``metrics[(controller, filter)][name]``: one value per world, shape ``(n,)``; names as
        :data:`toolbox.metrics.METRICS`.
    results : dict
        ``results[(controller, filter)]``: the :class:`~toolbox.simulate.RunResult` of each
        batch; empty when the runs were not kept.
    seconds : dict
        Wall time of each combination's batch [s] (not deterministic).
    saturate : bool
        Whether controller outputs were clamped before the filter
        (``SimParams.clamp_before_filter`` of the runs).
    extras : dict
        ``extras[(controller, filter)]``: what the ``extra`` callable of :func:`compare`
        returned for that batch (empty without one).
    """

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    filters: tuple[str, ...]
    metrics: dict[tuple[str, str], dict[str, NDArray[Any]]]
    results: dict[tuple[str, str], RunResult] = field(default_factory=dict)
    seconds: dict[tuple[str, str], float] = field(default_factory=dict)
    saturate: bool = True
    extras: dict[tuple[str, str], dict[str, Any]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Worlds per combination."""
        return len(self.scenarios)

    def run(self, controller: str, filter: str, world: int | str = 0) -> dict[str, Any]:
        """The metrics of one run as plain Python values.

        Parameters
        ----------
        controller, filter : str
            Labels.
        world : int or str
            Index or name of the world.

        Returns
        -------
        dict
            Metric name to value (``outcome`` a string, the rest floats).
        """
        i = self.scenarios.index(world) if isinstance(world, str) else int(world)
        m = self.metrics[(controller, filter)]
        return {k: (str(v[i]) if k == "outcome" else float(v[i])) for k, v in m.items()}

    def summary(self) -> dict[str, dict[str, dict[str, Any]]]:
        """:func:`summarize` of every combination, ``[controller][filter]``."""
        return {
            c: {f: summarize(self.metrics[(c, f)]) for f in self.filters} for c in self.controllers
        }


def _resolve(
    items: Sequence[str] | Mapping[str, Any] | None,
    registry: Mapping[str, Any],
    make: Callable[[str], Any],
    what: str,
) -> dict[str, Any]:
    """Labels to objects: registry names are built, a mapping is taken as given."""
    if items is None:
        items = list(registry)
    if isinstance(items, Mapping):
        if not items:
            raise ValueError(f"compare: {what} must not be empty")
        return dict(items)
    if isinstance(items, str) or not items:
        raise ValueError(f"compare: {what} must be a non-empty list of names, got {items!r}")
    unknown = [name for name in items if name not in registry]
    if unknown:
        raise ValueError(f"compare: {what} must be among {', '.join(registry)}, got {unknown[0]!r}")
    if len(set(items)) != len(items):
        raise ValueError(f"compare: {what} must not repeat, got {list(items)!r}")
    return {name: make(name) for name in items}


def compare(
    scenarios: Scenario | Sequence[Scenario],
    controllers: Sequence[str] | Mapping[str, Any] | None = None,
    filters: Sequence[str] | Mapping[str, Any] | None = None,
    *,
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    keep_results: bool = True,
    extra: Callable[[RunResult], dict[str, Any]] | None = None,
    progress: Callable[[int], object] | None = None,
) -> Comparison:
    """Run every controller with every filter on the same worlds, one batch per combination.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        The worlds; each combination runs all of them as one batch of robots (point-to-point
        and path runs are not mixed).
    controllers : sequence of str or mapping, optional
        Registry names (all of :data:`toolbox.controllers.CONTROLLERS` when omitted), or
        ``{label: controller}``.
    filters : sequence of str or mapping, optional
        Registry names (all of :data:`toolbox.avoidance.FILTERS` when omitted, so a filter that
        registers itself joins every comparison), or ``{label: filter}``.
    robot : RobotParams, optional
        The robot; SPEC defaults when omitted.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    sim : SimParams, optional
        Tick, stall detection and the clamp before the filter; SPEC defaults with
        ``record_scans`` off when omitted.
    keep_results : bool
        Keep every batch's :class:`~toolbox.simulate.RunResult` (for figures); turn off for
        large sweeps, which then keep only the metrics.
    extra : callable, optional
        ``extra(result) -> dict``, called on every batch before it is dropped (for example
        :func:`failure_diagnostics`); kept in :attr:`Comparison.extras`.
    progress : callable, optional
        Called with ``1`` after each combination (a :class:`toolbox.cli.Progress` fits).

    Returns
    -------
    Comparison

    Raises
    ------
    ValueError
        On an unknown or repeated name, or an invalid scenario.

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> c = compare(load_scenario("single_obstacle"), ["pid"], ["none", "dwa"])
    >>> c.run("pid", "none")["outcome"], c.run("pid", "dwa")["outcome"]
    ('collision', 'goal')
    """
    worlds = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    if not worlds or not all(isinstance(w, Scenario) for w in worlds):
        raise ValueError("compare: scenarios must be a Scenario or a non-empty list of them")
    robot = robot or RobotParams()
    sim = sim or SimParams(record_scans=False)
    ctrls = _resolve(controllers, CONTROLLERS, make_controller, "controllers")
    filts = _resolve(filters, FILTERS, make_filter, "filters")
    metrics: dict[tuple[str, str], dict[str, NDArray[Any]]] = {}
    results: dict[tuple[str, str], RunResult] = {}
    seconds: dict[tuple[str, str], float] = {}
    extras: dict[tuple[str, str], dict[str, Any]] = {}
    for c_label, ctrl in ctrls.items():
        for f_label, filt in filts.items():
            t0 = time.perf_counter()
            res = simulate(worlds, ctrl, filt, robot=robot, lidar=lidar, sim=sim)
            seconds[(c_label, f_label)] = time.perf_counter() - t0
            metrics[(c_label, f_label)] = run_metrics(res, robot.wheel_base)
            if keep_results:
                results[(c_label, f_label)] = res
            if extra is not None:
                extras[(c_label, f_label)] = extra(res)
            if progress is not None:
                progress(1)
    return Comparison(
        scenarios=tuple(w.name for w in worlds),
        controllers=tuple(ctrls),
        filters=tuple(filts),
        metrics=metrics,
        results=results,
        seconds=seconds,
        saturate=sim.clamp_before_filter,
        extras=extras,
    )


def clutter_worlds(seeds: Sequence[int] | range, scenario: str = "clutter") -> list[Scenario]:
    """The seeded worlds of a scenario: for ``clutter``, one random world per seed.

    Parameters
    ----------
    seeds : sequence of int
        Seeds, each an integer >= 0.
    scenario : str
        Shipped name or TOML file; its generator settings are kept, only the seed changes.

    Returns
    -------
    list of Scenario

    Examples
    --------
    >>> [w.name for w in clutter_worlds(range(3))]
    ['clutter-0', 'clutter-1', 'clutter-2']
    """
    seeds = list(seeds)
    if not seeds:
        raise ValueError("clutter_worlds: seeds must not be empty")
    return [load_scenario(scenario, seed=int(s)) for s in seeds]


def monte_carlo(
    seeds: Sequence[int] | range = range(100),
    controllers: Sequence[str] | Mapping[str, Any] | None = None,
    filters: Sequence[str] | Mapping[str, Any] | None = None,
    *,
    scenario: str = "clutter",
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    extra: Callable[[RunResult], dict[str, Any]] | None = None,
    progress: Callable[[int], object] | None = None,
) -> Comparison:
    """The Monte-Carlo sweep: every combination on many seeded worlds, one batch each.

    Each (controller, filter) combination steps all worlds of :func:`clutter_worlds` together
    as one batch; only the metrics are kept (see :func:`compare` for the parameters).

    Returns
    -------
    Comparison
        With ``results`` empty; :meth:`Comparison.summary` gives the rates and medians.

    Examples
    --------
    >>> mc = monte_carlo(range(4), ["pid"], ["none"])
    >>> mc.n, sorted(mc.summary()["pid"]["none"]["counts"])
    (4, ['collision', 'goal', 'stalled', 'timeout'])
    """
    return compare(
        clutter_worlds(seeds, scenario),
        controllers,
        filters,
        robot=robot,
        lidar=lidar,
        sim=sim,
        keep_results=False,
        extra=extra,
        progress=progress,
    )


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default).

    Parameters
    ----------
    successes, n : int
        Successes out of ``n`` trials, ``n >= 1``.
    z : float
        Standard-normal quantile (1.96 for 95 %).

    Returns
    -------
    low, high : float

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(50, 100)]
    [0.4038, 0.5962]
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(
            f"wilson_interval needs 0 <= successes <= n and n >= 1, got {successes}/{n}"
        )
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(metrics: Mapping[str, NDArray[Any]]) -> dict[str, Any]:
    """Outcome rates and medians with spread of one combination's runs.

    Parameters
    ----------
    metrics : mapping
        One combination's :func:`~toolbox.metrics.run_metrics`.

    Returns
    -------
    dict
        ``n``; ``counts`` and ``rates`` of each outcome; ``success_ci95``, the Wilson interval
        of the goal rate; ``medians[name] = {"median", "q25", "q75", "n"}`` for every numeric
        metric over the runs where it is finite, and for time to goal, path length and path
        ratio over the runs that reached the goal only (None where no run counts).

    Examples
    --------
    >>> m = {"outcome": np.array(["goal", "goal", "collision"]),
    ...      "path_ratio": np.array([1.0, 1.2, 0.3])}
    >>> s = summarize(m)
    >>> s["rates"]["goal"], s["medians"]["path_ratio"]
    (0.6667, {'median': 1.1, 'q25': 1.05, 'q75': 1.15, 'n': 2})
    """
    outcome = np.asarray(metrics["outcome"])
    n = int(outcome.size)
    if n == 0:
        raise ValueError("summarize: no runs")
    counts = {o: int(np.sum(outcome == o)) for o in RESULT_OUTCOMES}
    goal = outcome == "goal"
    medians: dict[str, dict[str, float | int | None]] = {}
    for key, values in metrics.items():
        if key == "outcome":
            continue
        v = np.asarray(values, dtype=float)
        sel = np.isfinite(v) & (goal if key in _GOAL_ONLY else True)
        chosen = v[sel]
        if chosen.size:
            q25, med, q75 = (float(x) for x in np.quantile(chosen, [0.25, 0.5, 0.75]))
            medians[key] = {"median": med, "q25": q25, "q75": q75, "n": int(chosen.size)}
        else:
            medians[key] = {"median": None, "q25": None, "q75": None, "n": 0}
    lo, hi = wilson_interval(counts["goal"], n)
    return {
        "n": n,
        "counts": counts,
        "rates": {o: round(c / n, 4) for o, c in counts.items()},
        "success_ci95": [round(lo, 4), round(hi, 4)],
        "medians": medians,
    }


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
    >>> from toolbox.world import load_scenario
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


def braking_distance(robot: RobotParams | None = None, dt: float = 0.02) -> float:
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

    Examples
    --------
    >>> round(braking_distance(), 4)  # v_max / (k_act + beta_lin) = 1 / 5.1
    0.1961
    """
    from toolbox.model import build_model, rk4

    robot = robot or RobotParams()
    step = rk4(build_model(), dt)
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
    dt: float = 0.02,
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
    {'stalled_runs': 2, 'goal': 1, 'collision': 0, 'timeout': 1}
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


def winners(comparison: Comparison) -> dict[str, dict[str, Any]]:
    """Per world: how many combinations reached the goal, and the fastest of them.

    Equal times (a filter that never acted) go to the earlier controller and filter in the
    comparison's order, so ``"none"`` (first in the registry) wins a tie with a filter that
    changed nothing.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare`.

    Returns
    -------
    dict
        ``[world]``: ``goal_count`` of ``combinations``; ``without_filter``, the controllers
        that arrive with filter ``"none"``; ``filters_never_acted`` (no filter changed a
        command there); ``fastest`` (``"controller/filter"``), ``fastest_time_s`` and
        ``fastest_clearance_m`` (None where nothing arrived); ``with_filter``, the
        combinations with a filter that arrive.

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> c = compare(load_scenario("single_obstacle"), ["pid"], ["none", "dwa"])
    >>> w = winners(c)["single_obstacle"]
    >>> w["goal_count"], w["fastest"], w["without_filter"]
    (1, 'pid/dwa', [])
    """
    out: dict[str, dict[str, Any]] = {}
    for w in comparison.scenarios:
        per = {
            c: {f: comparison.run(c, f, w) for f in comparison.filters}
            for c in comparison.controllers
        }
        ctrl_order = {c: i for i, c in enumerate(per)}
        filt_order = {f: i for i, f in enumerate(comparison.filters)}
        goal = [
            (r["time_to_goal_s"], ctrl_order[c], filt_order[f], c, f)
            for c, fs in per.items()
            for f, r in fs.items()
            if r["outcome"] == "goal"
        ]
        entry: dict[str, Any] = {
            "goal_count": len(goal),
            "combinations": sum(len(fs) for fs in per.values()),
        }
        entry["without_filter"] = sorted(
            c for c, fs in per.items() if "none" in fs and fs["none"]["outcome"] == "goal"
        )
        entry["filters_never_acted"] = all(
            r["filter_share"] == 0 for fs in per.values() for r in fs.values()
        )
        if goal:
            t, _, _, c, f = min(goal)
            entry |= {
                "fastest": f"{c}/{f}",
                "fastest_time_s": t,
                "fastest_clearance_m": per[c][f]["min_clearance_m"],
            }
            entry["with_filter"] = sorted(f"{c}/{f}" for *_, c, f in goal if f != "none")
        else:
            entry |= {"fastest": None, "fastest_time_s": None, "fastest_clearance_m": None}
            entry["with_filter"] = []
        out[w] = entry
    return out


def mean_tick_time(comparison: Comparison) -> dict[str, dict[str, float]]:
    """Mean wall time per tick and robot of each combination's batch [s], ``[controller][filter]``.

    The batch's tick shared among its robots (the metric ``tick_time_s``), averaged over the
    worlds: the whole closed loop, not the filter alone. Not deterministic.

    Examples
    --------
    >>> c = Comparison(("a", "b"), ("pid",), ("none",),
    ...                {("pid", "none"): {"tick_time_s": np.array([1e-4, 3e-4])}})
    >>> mean_tick_time(c)
    {'pid': {'none': 0.0002}}
    """
    return {
        c: {
            f: float(np.mean(comparison.metrics[(c, f)]["tick_time_s"])) for f in comparison.filters
        }
        for c in comparison.controllers
    }


#: Column headers of :func:`format_table` (units in brackets).
_HEADERS = {
    "outcome": "outcome",
    "time_to_goal_s": "t_goal [s]",
    "end_time_s": "t_end [s]",
    "path_length_m": "path [m]",
    "path_ratio": "path/line",
    "min_clearance_m": "clearance [m]",
    "jerk_mean_m_s3": "jerk [m/s³]",
    "jerk_peak_m_s3": "peak jerk",
    "ang_acc_mean_rad_s2": "|dω/dt| [rad/s²]",
    "ang_acc_peak_rad_s2": "peak |dω/dt|",
    "effort_m2_s": "effort [m²/s]",
    "filter_share": "filtered",
}


def _cell(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    x = float(value)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def _align(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    body = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join([line, "  ".join("-" * w for w in widths), *body])


def format_table(comparison: Comparison, world: int | str | None = None) -> str:
    """The comparison as a text table, one row per combination.

    With one world (or ``world`` given): that run's metrics. With several: outcome rates in
    percent and the median and interquartile range of the main metrics.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare` or :func:`monte_carlo`.
    world : int or str, optional
        Show this world's runs only.

    Returns
    -------
    str

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> c = compare(load_scenario("open_field"), ["pid"], ["none"])
    >>> print(format_table(c).splitlines()[2].split()[:3])
    ['pid', 'none', 'goal']
    """
    if world is not None or comparison.n == 1:
        cols = [k for k in METRICS if k != "tick_time_s"]
        header = ["controller", "filter", *(_HEADERS.get(k, k) for k in cols), "tick [ms]"]
        rows = []
        for c in comparison.controllers:
            for f in comparison.filters:
                run = comparison.run(c, f, 0 if world is None else world)
                rows.append(
                    [c, f, *(_cell(run[k]) for k in cols), _cell(1e3 * run["tick_time_s"], 2)]
                )
        return _align(header, rows)
    header = ["controller", "filter", *(f"{o} %" for o in RESULT_OUTCOMES)]
    shown = ("time_to_goal_s", "path_ratio", "min_clearance_m", "jerk_mean_m_s3", "filter_share")
    header += [f"{_HEADERS[k]} median [IQR]" for k in shown]
    rows = []
    summary = comparison.summary()
    for c in comparison.controllers:
        for f in comparison.filters:
            s = summary[c][f]
            row = [c, f, *(f"{100 * s['rates'][o]:.0f}" for o in RESULT_OUTCOMES)]
            for k in shown:
                m = s["medians"][k]
                row.append(
                    "-"
                    if m["median"] is None
                    else f"{_cell(m['median'])} [{_cell(m['q25'])}, {_cell(m['q75'])}]"
                )
            rows.append(row)
    return _align(header, rows) + f"\n({comparison.n} worlds per combination)"
