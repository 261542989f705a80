"""Per-run metrics computed from a :class:`~toolbox.simulate.RunResult`, vectorised over the batch.

Every function returns one value per robot, shape ``(n,)``, over that robot's own run (ticks
``0 .. end_tick``; the frozen states after a robot's end never count). Derivatives are finite
differences of the logged states at the control period ``dt``: the acceleration is the forward
difference ``(v[k+1] - v[k]) / dt``, the jerk the second difference
``(v[k+2] - 2 v[k+1] + v[k]) / dt²``, the angular acceleration ``(ω[k+1] - ω[k]) / dt``.
:func:`run_metrics` gathers them all.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from toolbox.geometry import Input, State, wheel_speeds
from toolbox.kernels import accumulate_tick, shape_clearances
from toolbox.params import RobotParams
from toolbox.shapes import mover_circles
from toolbox.simulate import RunResult
from toolbox.world import clearance

__all__ = [
    "METRICS",
    "MetricAccumulator",
    "angular_acceleration",
    "compute_time_per_tick",
    "control_effort",
    "filter_share",
    "jerk",
    "min_clearance",
    "path_length",
    "path_ratio",
    "run_metrics",
    "straight_line",
    "time_to_goal",
]

#: Metric name -> (unit, one-line definition), in table order; the keys of :func:`run_metrics`.
METRICS: dict[str, tuple[str, str]] = {
    "outcome": ("", "goal, collision, stalled or timeout"),
    "time_to_goal_s": ("s", "time the goal was reached; inf when it was not"),
    "end_time_s": ("s", "time the run ended, whatever its outcome"),
    "path_length_m": ("m", "distance travelled"),
    "path_ratio": ("-", "path length over the straight line from start to goal"),
    "min_clearance_m": ("m", "smallest gap between robot disc and obstacle surface"),
    "jerk_mean_m_s3": ("m/s³", "mean |d²v/dt²|"),
    "jerk_peak_m_s3": ("m/s³", "peak |d²v/dt²|"),
    "ang_acc_mean_rad_s2": ("rad/s²", "mean |dω/dt|"),
    "ang_acc_peak_rad_s2": ("rad/s²", "peak |dω/dt|"),
    "effort_m2_s": ("m²/s", "∫ (v_L² + v_R²)/2 dt of the applied wheel-speed commands"),
    "filter_share": ("-", "share of ticks in which the filter changed the command"),
    "tick_time_s": ("s", "wall time per tick, the batch's tick shared among its robots"),
}

#: A filter "changed" the command when an entry moved by more than this [m/s or rad/s]; exact
#: pass-through is bit-identical, so this only absorbs rounding in factors that are 1.
_CHANGE_TOL = 1e-12


def _full_logs(result: RunResult) -> None:
    if result.log_every != 1:
        raise ValueError(
            "this metric needs the logs of every tick (SimParams.log_every=1); a run with light "
            f"logs (log_every={result.log_every}) carries its metrics: use run_metrics(result)"
        )


def _alive(result: RunResult) -> NDArray[np.bool_]:
    """Mask ``(T + 1, n)``: the states up to and including each robot's last one."""
    _full_logs(result)
    return np.arange(result.states.shape[0])[:, None] <= result.end_tick[None, :]


def _ticks(result: RunResult) -> NDArray[np.bool_]:
    """Mask ``(T, n)``: the ticks each robot ran (commands ``0 .. end_tick - 1``)."""
    _full_logs(result)
    return np.arange(result.commands.shape[0])[:, None] < result.end_tick[None, :]


def _mean_peak(
    values: NDArray[np.float64], mask: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and maximum of ``|values|`` over ``mask`` along axis 0; 0 where nothing counts."""
    a = np.where(mask, np.abs(values), 0.0)
    count = mask.sum(axis=0)
    mean = a.sum(axis=0) / np.maximum(count, 1)
    peak = a.max(axis=0, initial=0.0)
    return np.asarray(mean), np.asarray(peak)


def path_length(result: RunResult) -> NDArray[np.float64]:
    """Distance travelled by each robot until its run ended [m], shape (n,).

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("open_field"), PIDController())
    >>> bool(4.9 < path_length(r)[0] < 5.5)  # the straight line is 5 m
    True
    """
    steps = np.hypot(*np.diff(result.states[:, :, :2], axis=0).transpose(2, 0, 1))
    return np.asarray(np.where(_alive(result)[1:], steps, 0.0).sum(axis=0))


def straight_line(result: RunResult) -> NDArray[np.float64]:
    """Straight-line distance from each robot's start to its final goal [m], shape (n,).

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> straight_line(simulate(load_scenario("open_field"), PIDController()))
    array([5.])
    """
    return np.asarray(np.hypot(*(result.goals - result.states[0, :, :2]).T))


def path_ratio(result: RunResult) -> NDArray[np.float64]:
    """Path length over the straight line from start to goal [-], shape (n,).

    1 is the shortest possible; a run that ended early (collision, stall) has travelled less,
    so compare ratios of runs that reached the goal. For a path-following run the straight
    line to the last waypoint is a lower bound, not the path's own length. A start on the goal
    gives 1.

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("open_field"), PIDController())
    >>> bool(0.99 < path_ratio(r)[0] < 1.1)  # it stops within the 0.05 m goal tolerance
    True
    """
    straight = straight_line(result)
    length = path_length(result)
    return np.asarray(np.where(straight > 0, length / np.where(straight > 0, straight, 1.0), 1.0))


def time_to_goal(result: RunResult) -> NDArray[np.float64]:
    """Time at which each robot reached its goal [s], ``inf`` when it did not, shape (n,).

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("single_obstacle"), PIDController())  # no filter: it hits
    >>> time_to_goal(r)
    array([inf])
    """
    return np.asarray(np.where(result.outcome == "goal", result.end_time, np.inf))


def min_clearance(result: RunResult) -> NDArray[np.float64]:
    """Smallest gap between the robot disc and any obstacle surface over each run [m], (n,).

    ``inf`` in a world without obstacles; negative after a collision.

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("narrow_gap"), PIDController())
    >>> round(float(min_clearance(r)[0]), 2)  # straight through the 0.70 m gap: 0.15 m spare
    0.15
    """
    ticks, n = result.states.shape[:2]
    obs = result.obstacles
    flat = result.states.reshape(ticks * n, 5)
    if obs.ndim == 3:
        obs = np.broadcast_to(obs[None], (ticks, *obs.shape)).reshape(ticks * n, *obs.shape[1:])
    gaps = clearance(flat, obs, 0.0)
    if result.shapes is not None:  # SPEC §9: polygons, walls and maps too
        assert result.shape_world is not None
        world = np.broadcast_to(result.shape_world, (ticks, n)).reshape(-1)
        gaps = shape_clearances(flat, world, result.shapes, gaps)
    gaps = gaps.reshape(ticks, n)
    if result.movers is not None:  # where each robot's movers were at each logged time
        for i, movers in enumerate(result.movers):
            if movers:
                circles = np.stack([mover_circles(movers, t) for t in result.t])
                pos = result.states[:, i, :2]
                d = np.hypot(*(circles[..., :2] - pos[:, None, :]).transpose(2, 0, 1))
                gaps[:, i] = np.minimum(gaps[:, i], (d - circles[..., 2]).min(axis=1))
    gaps = gaps - result.robot_radius[None, :]
    return np.asarray(np.where(_alive(result), gaps, np.inf).min(axis=0))


def jerk(result: RunResult) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and peak absolute jerk of the linear speed ``v`` over each run [m/s³].

    The jerk is the second finite difference of the logged speed,
    ``(v[k+2] - 2 v[k+1] + v[k]) / dt²``, for the ``end_tick - 1`` triples inside the run. With
    the first-order actuator of SPEC (4) it is about ``k_act Δv_cmd / dt``: a measure of how
    abruptly the applied command changes (a start from rest or an emergency stop shows as a
    peak). A run shorter than two ticks has jerk 0.

    Returns
    -------
    mean, peak : ndarray, shape (n,)

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("open_field"), PIDController())
    >>> mean, peak = jerk(r)
    >>> bool(0 < mean[0] < peak[0])
    True
    """
    v = result.states[:, :, State.V]
    second = (v[2:] - 2.0 * v[1:-1] + v[:-2]) / result.dt**2
    mask = np.arange(second.shape[0])[:, None] + 2 <= result.end_tick[None, :]
    return _mean_peak(second, mask)


def angular_acceleration(result: RunResult) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and peak absolute angular acceleration over each run [rad/s²].

    Forward difference of the logged turn rate, ``(ω[k+1] - ω[k]) / dt``, over the run's
    ``end_tick`` ticks; 0 for a run of no tick.

    Returns
    -------
    mean, peak : ndarray, shape (n,)

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("open_field"), PIDController())
    >>> mean, peak = angular_acceleration(r)
    >>> bool(0 < mean[0] < peak[0])
    True
    """
    w = result.states[:, :, State.OMEGA]
    first = np.diff(w, axis=0) / result.dt
    return _mean_peak(first, _ticks(result))


def control_effort(result: RunResult, wheel_base: float | None = None) -> NDArray[np.float64]:
    """Integrated squared wheel-speed command, ``∫ (v_L² + v_R²) / 2 dt`` [m²/s], shape (n,).

    ``v_L, v_R = v ∓ ω b / 2`` of the applied (clamped) commands, so the integrand is
    ``v² + (ω b / 2)²`` and both channels carry the same unit. Commands are held over each tick
    (zero-order hold), so the rectangle sum ``Σ (...) dt`` is the exact integral.

    Parameters
    ----------
    result : RunResult
        A simulation result.
    wheel_base : float, optional
        ``b`` [m]; the SPEC default robot's 0.30 m when omitted.

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    Half a second at ``v ≈ 0.1`` m/s (``0.1 d``, ``d ≈ 1`` m) while ``ω`` is clamped at 2 rad/s:
    ``0.5 s × (0.1² + (2 × 0.15)²) = 0.05`` m²/s.

    >>> from toolbox import PController, PParams, Scenario, simulate
    >>> turn = Scenario(name="turn", start=[0.0, 0.0, 0.0], goal=[0.0, 1.0], t_max=0.5)
    >>> r = simulate(turn, PController(PParams(kp_lin=0.1, kp_ang=8.0)))
    >>> float(r.commands[-1, 0, 1]), round(float(control_effort(r)[0]), 3)
    (2.0, 0.05)
    """
    b = RobotParams().wheel_base if wheel_base is None else float(wheel_base)
    left, right = wheel_speeds(
        result.commands[..., Input.V_CMD], result.commands[..., Input.OMEGA_CMD], b
    )
    integrand = 0.5 * (left**2 + right**2)
    return np.asarray(np.where(_ticks(result), integrand, 0.0).sum(axis=0) * result.dt)


def filter_share(result: RunResult) -> NDArray[np.float64]:
    """Share of each run's ticks in which the filter changed the command [-], shape (n,).

    A tick counts when the filter's output differs from its input (the controller's output,
    clamped first unless the run turned that off: :attr:`RunResult.filter_inputs`) by more
    than 1e-12 in ``v`` or ``ω``. 0 for the identity filter and for a run of no tick.

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> filter_share(simulate(load_scenario("open_field"), PIDController()))
    array([0.])
    """
    changed = np.any(np.abs(result.commands_filtered - result.filter_inputs) > _CHANGE_TOL, axis=2)
    ticks = _ticks(result)
    count = np.where(ticks, changed, False).sum(axis=0)
    return np.asarray(count / np.maximum(ticks.sum(axis=0), 1))


def compute_time_per_tick(result: RunResult) -> NDArray[np.float64]:
    """Wall time per tick of each robot's run [s], shape (n,).

    The simulator times whole batch ticks (scan, controller, filter, clamp, RK4, checks) and
    computes every robot of the batch on every tick, so each robot is charged ``1/n`` of each
    tick of its run: the amortised cost of one robot. Wall time is not deterministic.

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> bool(compute_time_per_tick(simulate(load_scenario("open_field"), PIDController()))[0] > 0)
    True
    """
    ticks = _ticks(result)
    per_robot = result.tick_seconds[:, None] / result.n
    total = np.where(ticks, per_robot, 0.0).sum(axis=0)
    return np.asarray(total / np.maximum(ticks.sum(axis=0), 1))


def run_metrics(
    result: RunResult, wheel_base: float | None = None
) -> dict[str, NDArray[np.float64] | NDArray[np.str_]]:
    """Every metric of :data:`METRICS` for each robot of a batch.

    Parameters
    ----------
    result : RunResult
        A simulation result.
    wheel_base : float, optional
        For :func:`control_effort` [m]; the SPEC default robot's when omitted.

    Returns
    -------
    dict of str to ndarray, shape (n,)
        Keys and units as in :data:`METRICS`. A run with light logs
        (``SimParams.log_every != 1``) returns the metrics it accumulated as it ran.

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> m = run_metrics(simulate(load_scenario("open_field"), PIDController()))
    >>> list(m) == list(METRICS), m["outcome"].tolist()
    (True, ['goal'])
    """
    if result.metrics is not None:  # light logs: accumulated while the run ran
        return {name: result.metrics[name].copy() for name in METRICS}
    jerk_mean, jerk_peak = jerk(result)
    acc_mean, acc_peak = angular_acceleration(result)
    out: dict[str, NDArray[np.float64] | NDArray[np.str_]] = {
        "outcome": np.asarray(result.outcome),
        "time_to_goal_s": time_to_goal(result),
        "end_time_s": np.asarray(result.end_time, dtype=float),
        "path_length_m": path_length(result),
        "path_ratio": path_ratio(result),
        "min_clearance_m": min_clearance(result),
        "jerk_mean_m_s3": jerk_mean,
        "jerk_peak_m_s3": jerk_peak,
        "ang_acc_mean_rad_s2": acc_mean,
        "ang_acc_peak_rad_s2": acc_peak,
        "effort_m2_s": control_effort(result, wheel_base),
        "filter_share": filter_share(result),
        "tick_time_s": compute_time_per_tick(result),
    }
    return out


class MetricAccumulator:
    """The metrics of :func:`run_metrics`, accumulated tick by tick while a batch runs.

    For light logs (``SimParams.log_every != 1``), where the logs that :func:`run_metrics`
    reads are not kept. Each tick the simulator hands over the robots that ran it with their
    states before and after and the tick's commands; sums, minima and maxima are the same
    expressions as the functions above, element by element, so the numbers agree with those
    from full logs (tested, to the rounding of a different summation order).

    Parameters
    ----------
    start : ndarray, shape (n, 5)
        Initial states.
    goals : ndarray, shape (n, 2)
        Final goals [m].
    obstacles : ndarray, shape (m, 3) or (n, m, 3)
        The worlds.
    radius : ndarray, shape (n,)
        Robot radii [m].
    limits : ndarray, shape (n, 2)
        The clamp's ``[v_max, omega_max]``.
    clamp_before_filter : bool
        Whether the filter was handed the clamped controller output.
    dt : float
        Tick [s].
    wheel_base : float, optional
        For the effort [m]; the SPEC default robot's when omitted.
    """

    def __init__(
        self,
        start: NDArray[np.float64],
        goals: NDArray[np.float64],
        obstacles: NDArray[np.float64],
        radius: NDArray[np.float64],
        limits: NDArray[np.float64],
        clamp_before_filter: bool,
        dt: float,
        wheel_base: float | None = None,
    ) -> None:
        n = start.shape[0]
        self.n, self.dt = n, float(dt)
        self.b = RobotParams().wheel_base if wheel_base is None else float(wheel_base)
        self.goals, self.start = np.asarray(goals, float), np.asarray(start, float).copy()
        self.obstacles, self.radius = obstacles, np.asarray(radius, float)
        self.limits = np.ascontiguousarray(limits, dtype=float)
        self.clamp_before_filter = bool(clamp_before_filter)
        # Per robot: path, smallest gap, v two states back, jerk sum and peak, angular
        # acceleration sum and peak, effort sum, changed ticks, wall time.
        self.totals = np.zeros((n, 10))
        self.totals[:, 1] = clearance(self.start, obstacles, 0.0) - self.radius
        self.ticks = np.zeros(n, dtype=np.int64)

    def tick(
        self,
        who: NDArray[np.int_],
        before: NDArray[np.float64],
        after: NDArray[np.float64],
        raw: NDArray[np.float64],
        filtered: NDArray[np.float64],
        command: NDArray[np.float64],
        gap: NDArray[np.float64] | None = None,
    ) -> None:
        """Add one tick of the robots ``who`` (rows of the other arrays, in that order).

        Parameters
        ----------
        who : ndarray of int, shape (r,)
            The robots that ran this tick.
        before, after : ndarray, shape (r, 5)
            Their states before and after it.
        raw, filtered, command : ndarray, shape (r, 2)
            The controller's output, the filter's, and the command applied.
        gap : ndarray, shape (r,), optional
            The clearance of ``after`` when the caller has it (the simulator's tick computes
            it for the collision check, with :func:`toolbox.world.clearance`'s formula);
            computed here when omitted.
        """
        if gap is None:
            obs = self.obstacles if self.obstacles.ndim == 2 else self.obstacles[who]
            gap = clearance(after, obs, 0.0) - self.radius[who]
        accumulate_tick(
            np.asarray(who, dtype=np.int64),
            np.ascontiguousarray(before, dtype=float),
            np.ascontiguousarray(after, dtype=float),
            np.ascontiguousarray(raw, dtype=float),
            np.ascontiguousarray(filtered, dtype=float),
            np.ascontiguousarray(command, dtype=float),
            np.ascontiguousarray(gap, dtype=float),
            self.limits,
            self.clamp_before_filter,
            self.dt,
            self.b,
            _CHANGE_TOL,
            self.totals,
            self.ticks,
        )

    def tick_time(self, who: NDArray[np.int_], seconds: float) -> None:
        """Charge each robot of ``who`` its ``1 / n`` share of a batch tick of ``seconds``."""
        self.totals[who, 9] += seconds / self.n

    def result(
        self, outcome: NDArray[np.str_], end_tick: NDArray[np.int_]
    ) -> dict[str, NDArray[np.float64] | NDArray[np.str_]]:
        """Every metric of :data:`METRICS`, once the runs have ended.

        Parameters
        ----------
        outcome : ndarray of str, shape (n,)
            Each run's outcome.
        end_tick : ndarray of int, shape (n,)
            Ticks each robot ran.

        Returns
        -------
        dict of str to ndarray, shape (n,)
        """
        end_time = np.asarray(end_tick * self.dt, dtype=float)
        t = self.totals
        path = t[:, 0].copy()
        straight = np.hypot(*(self.goals - self.start[:, :2]).T)
        ratio = np.where(straight > 0, path / np.where(straight > 0, straight, 1.0), 1.0)
        ticks = np.maximum(self.ticks, 1)
        triples = np.maximum(self.ticks - 1, 1)
        return {
            "outcome": np.asarray(outcome),
            "time_to_goal_s": np.where(outcome == "goal", end_time, np.inf),
            "end_time_s": end_time,
            "path_length_m": path,
            "path_ratio": ratio,
            "min_clearance_m": t[:, 1].copy(),
            "jerk_mean_m_s3": t[:, 3] / triples,
            "jerk_peak_m_s3": t[:, 4].copy(),
            "ang_acc_mean_rad_s2": t[:, 5] / ticks,
            "ang_acc_peak_rad_s2": t[:, 6].copy(),
            "effort_m2_s": t[:, 7] * self.dt,
            "filter_share": t[:, 8] / ticks,
            "tick_time_s": t[:, 9] / ticks,
        }
