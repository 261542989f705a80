"""The standard validation run of the nonlinear closed loop, simulated and classified.

:func:`standard_scenario` is the start, :func:`validation_params` turns gain points into
parameter sets, and :func:`classify_runs` sorts a batch of runs into converged, overshooting,
oscillating and diverged, with the diagnostics that explain them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.controllers import analysed_law
from toolbox.params import RobotParams

__all__ = ["RunClasses", "classify_runs", "standard_scenario", "validation_params"]

Array = NDArray[np.float64]


def standard_scenario(distance: float = 3.0, bearing_deg: float = 60.0, t_max: float = 90.0) -> Any:
    """The validation start: at rest at the origin heading +x, the goal ``distance`` away.

    Parameters
    ----------
    distance : float
        Distance to the goal [m] (3).
    bearing_deg : float
        Bearing of the goal from the initial heading [deg] (60: the initial heading error).
    t_max : float
        Time limit [s].

    Returns
    -------
    toolbox.world.Scenario
        The point-to-point scenario, without obstacles.

    Examples
    --------
    >>> sc = standard_scenario()
    >>> sc.goal.round(4), sc.t_max
    (array([1.5   , 2.5981]), 90.0)
    """
    from toolbox.world import Scenario

    b = math.radians(bearing_deg)
    return Scenario(
        name="validation",
        start=np.zeros(3),
        goal=np.array([distance * math.cos(b), distance * math.sin(b)]),
        t_max=t_max,
        description=f"goal {distance:g} m away, {bearing_deg:g} deg off the initial heading",
    )


def validation_params(controller: str, points: Mapping[str, ArrayLike]) -> list[Any]:
    """One parameter set per point (defaults for every field not in ``points``).

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"} or str
        Which analysed law (:func:`toolbox.controllers.analysed_laws`; the variant, pure
        pursuit's steering, from the name).
    points : mapping of str to array_like
        Gains by name, one entry per point, broadcast together.

    Returns
    -------
    list of ControllerParams
        One parameter set per point.

    Examples
    --------
    >>> validation_params("pp_curvature", {"lookahead": [1.0], "kp": [0.5]})[0].steering
    'curvature'
    """
    law = analysed_law(controller)
    cols = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in points.items()}
    n = next(iter(cols.values())).size
    rows = [{k: float(v[i]) for k, v in cols.items()} for i in range(n)]
    return [law.params(**r) for r in rows]


@dataclass(frozen=True)
class RunClasses:
    """Classes and diagnostics of a batch of nonlinear runs.

    Attributes
    ----------
    cls : ndarray of str
        One of :data:`CLASSES` per run.
    passed_m : ndarray
        Largest distance beyond the goal along the heading, ``max(-d cos α)`` [m].
    final_distance_m : ndarray
        Distance to the goal at the end [m].
    arrival_heading_rad : ndarray
        ``|α|`` when the robot first came within 0.5 m of the goal [rad] (π if never).
    saturated_v, saturated_omega : ndarray
        Share of ticks whose raw command exceeded ``v_max`` / ``ω_max``.
    saturated_late : ndarray
        Share of the last 10 s with either command clamped.
    integral_clamped : ndarray
        Share of ticks with the PID distance integral at its limit (0 for other controllers).
    final_integral : ndarray
        The PID distance integral at the end [m s] (0 for other controllers).
    reached : ndarray of bool
        Came within ``tolerance`` of the goal at some time: where a run with SPEC's goal
        tolerance would have ended as ``goal``.
    near_goal_heading_rad : ndarray
        Largest ``|α|`` while 1 mm < d < 0.1 m [rad] (0 if never there): how far the heading
        error grew in the final approach.
    """

    cls: NDArray[np.str_]
    passed_m: Array
    final_distance_m: Array
    arrival_heading_rad: Array
    saturated_v: Array
    saturated_omega: Array
    saturated_late: Array
    integral_clamped: Array
    final_integral: Array
    reached: NDArray[np.bool_]
    near_goal_heading_rad: Array


def classify_runs(
    result: Any,
    *,
    d0: float = 3.0,
    tolerance: float = 0.05,
    window: float = 10.0,
    robot: RobotParams | None = None,
    integral_limit: float | None = None,
) -> RunClasses:
    """Classify nonlinear runs: converged, overshooting, oscillating or diverged.

    Over the last ``window`` seconds of a run (or at a run that reached the goal): *settled*
    when the distance stayed below ``tolerance``, *approaching* when it only decreased;
    *passed* when the robot went more than ``tolerance`` beyond the goal along its heading
    (``-d cos α``). Diverged: farther than ``d0`` on average over the window. Converged:
    settled or approaching, never passed. Overshooting: settled or approaching after passing.
    Oscillating: everything else (orbits and limit cycles around the goal).

    Parameters
    ----------
    result : RunResult
        From :func:`toolbox.simulate.simulate`, point-to-point runs.
    d0 : float
        Initial distance [m].
    tolerance : float
        Distance that counts as at the goal and overshoot that counts [m].
    window : float
        Final window [s].
    robot : RobotParams, optional
        Supplies the clamps ``v_max``, ``ω_max``.
    integral_limit : float, optional
        The PID's anti-windup limit, to measure how long the distance integral sat on it.

    Returns
    -------
    RunClasses
        The class of each run and the diagnostics behind it.

    Examples
    --------
    >>> from toolbox.controllers import PController
    >>> from toolbox.params import PParams, SimParams
    >>> from toolbox.simulate import simulate
    >>> sc = standard_scenario(bearing_deg=0.0, t_max=20.0)
    >>> res = simulate(sc, PController([PParams(kp_lin=0.5)]), sim=SimParams(record_scans=False))
    >>> classify_runs(res).cls
    array(['converged'], dtype='<U12')
    """
    from toolbox.geometry import tracking_errors

    robot = robot or RobotParams()
    d, alpha = tracking_errors(result.states, result.goals[None])
    n = result.n
    k_win = max(1, round(window / result.dt))
    out: dict[str, list[Any]] = {k: [] for k in RunClasses.__dataclass_fields__}
    raw = result.commands_raw
    mem = result.controller_memory.get("integral")
    for i in range(n):
        k = int(result.end_tick[i])
        di, ai = d[: k + 1, i], alpha[: k + 1, i]
        finite = bool(np.all(np.isfinite(di)))
        last = di[max(0, k + 1 - k_win) :]
        reached = result.outcome[i] == "goal"
        settled = reached or bool(np.max(last) < tolerance)
        approaching = bool(np.all(np.diff(last) <= 0.0))
        passed = float(np.max(-di * np.cos(ai)))
        if not finite or float(np.mean(last)) > d0:
            cls = "diverged"
        elif settled or approaching:
            cls = "overshooting" if passed > tolerance else "converged"
        else:
            cls = "oscillating"
        near = np.flatnonzero(di < 0.5)
        out["reached"].append(bool(np.min(di) < tolerance))
        close = (di > 1e-3) & (di < 0.1)
        out["near_goal_heading_rad"].append(
            float(np.max(np.abs(ai[close]))) if close.any() else 0.0
        )
        out["cls"].append(cls)
        out["passed_m"].append(max(passed, 0.0))
        out["final_distance_m"].append(float(di[-1]))
        out["arrival_heading_rad"].append(float(abs(ai[near[0]])) if near.size else math.pi)
        rv, rw = raw[:k, i, 0], raw[:k, i, 1]
        sat_v = np.abs(rv) > robot.v_max
        sat_w = np.abs(rw) > robot.omega_max
        out["saturated_v"].append(float(np.mean(sat_v)) if k else 0.0)
        out["saturated_omega"].append(float(np.mean(sat_w)) if k else 0.0)
        late = (sat_v | sat_w)[max(0, k - k_win) :]
        out["saturated_late"].append(float(np.mean(late)) if late.size else 0.0)
        if mem is not None and integral_limit is not None and k:
            out["integral_clamped"].append(
                float(np.mean(np.abs(mem[:k, i, 0]) >= integral_limit * (1 - 1e-12)))
            )
            out["final_integral"].append(float(mem[k - 1, i, 0]))
        else:
            out["integral_clamped"].append(0.0)
            out["final_integral"].append(0.0)
    return RunClasses(
        cls=np.array(out["cls"], dtype="<U12"),
        reached=np.array(out["reached"], dtype=bool),
        **{k: np.array(v, dtype=float) for k, v in out.items() if k not in ("cls", "reached")},
    )


def _run_classes(
    controller: str,
    params: Sequence[Any],
    robot: RobotParams,
    *,
    t_max: float,
    tolerance: float,
    aligned: bool = False,
) -> RunClasses:
    """Simulate parameter sets in one batch from the standard start and classify the runs."""
    import dataclasses

    from toolbox.controllers import make_controller
    from toolbox.params import SimParams
    from toolbox.simulate import simulate

    scenario = standard_scenario(t_max=t_max)
    if aligned:
        scenario = dataclasses.replace(
            scenario, start=[0.0, 0.0, math.atan2(scenario.goal[1], scenario.goal[0])]
        )
    # Nothing ends a run early: a 1 µm goal tolerance and no stall detection, so an
    # overshoot or an orbit is seen rather than cut off when the robot first nears the goal.
    run_robot = dataclasses.replace(robot, goal_tolerance=1e-6)
    sim = SimParams(record_scans=False, stall_window=t_max)
    name = analysed_law(controller).controller
    result = simulate(scenario, make_controller(name, list(params)), robot=run_robot, sim=sim)
    # A law with an anti-windup limit: how long its distance integral sat on it.
    limit = getattr(params[0], "integral_limit", None)
    return classify_runs(result, tolerance=tolerance, robot=robot, integral_limit=limit)
