"""Gains tuned through the nonlinear closed loop, by differential evolution over the gain box.

One generation of the optimiser is one batch of the simulator: every member of the population
on every tuning world, stepped together (a controller built from a list of gain sets, as the
sweeps do). The objective of a gain set is the mean over the tuning worlds of a per-run cost
(:data:`OBJECTIVES`); a collision costs more than any run that ends without one
(``collision_penalty``, ten times the world's time limit in the time objective's units), so the
optimiser first avoids collisions and then minimises the objective. A gain set whose linear
loops (:func:`toolbox.linear.loop_tf` at the simulator's ``dt``, margins by
:func:`toolbox.stability.margins_control`) miss the gain or phase margin is not simulated: it
costs :data:`INFEASIBLE` plus its shortfall, so the search is pushed back into the feasible
set, and the result always meets the margins.

The optimiser is SciPy's ``differential_evolution`` with ``vectorized=True`` (each call is a
whole population), seeded, with SPEC's default gains as one member of the first population.
Its result depends only on its arguments: the simulator is deterministic and the worlds are
chosen by their seeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance import make_filter
from toolbox.compare import clutter_worlds
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.linear import loop_tf
from toolbox.metrics import run_metrics
from toolbox.params import DT, ControllerParams, RobotParams, SimParams, gain_box
from toolbox.simulate import RunResult, simulate
from toolbox.stability.margins import Margins, margins_control
from toolbox.world import Scenario

__all__ = [
    "INFEASIBLE",
    "OBJECTIVES",
    "TuneResult",
    "batch_costs",
    "cross_track_rms",
    "linear_margins",
    "margin_shortfall",
    "path_distance",
    "run_costs",
    "tune",
]

Objective = Literal["time", "tracking", "effort"]
#: The objectives: name -> (unit, what one run costs). A run that does not reach its goal
#: (or the end of its path) costs its failure value; a collision adds ``collision_penalty``.
OBJECTIVES: dict[str, tuple[str, str]] = {
    "time": ("s", "time to the goal; a run that fails costs twice its world's time limit"),
    "tracking": (
        "m",
        "RMS distance of the robot's positions from the path (or from the straight line start "
        "to goal of a point-to-point world); a run that fails adds 1 m",
    ),
    "effort": (
        "m²/s",
        "∫ (v_L² + v_R²)/2 dt of the applied wheel-speed commands (toolbox.metrics); a run "
        "that fails adds 10 m²/s",
    ),
}
#: Cost of a gain set whose linear loops miss the margins (plus the shortfall in dB and deg).
INFEASIBLE = 1e6
_TRACKING_FAILURE_M = 1.0
_EFFORT_FAILURE_M2_S = 10.0


def _controller_class(controller: str) -> Any:
    if controller not in CONTROLLERS:
        raise ValueError(
            f"controller must be one of {', '.join(map(repr, CONTROLLERS))}, got {controller!r}"
        )
    return CONTROLLERS[controller]


def linear_margins(
    params: ControllerParams, robot: RobotParams | None = None, dt: float = DT
) -> dict[str, Margins]:
    """The margins of every channel loop a controller closes, as the simulator samples it.

    Parameters
    ----------
    params : ControllerParams
        The gains.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float
        Sample time [s] of the loop (the simulator's tick).

    Returns
    -------
    dict of str to Margins
        By channel (``"linear"``, ``"angular"``), python-control's margins of ``L = C P``
        (:func:`toolbox.stability.margins_control`); a law with modes (the state machine) in
        its first mode.

    Examples
    --------
    >>> from toolbox.params import PIDParams
    >>> m = linear_margins(PIDParams())
    >>> sorted(m), round(m["linear"].phase_margin_deg, 1)
    (['angular', 'linear'], 84.6)
    """
    cls, _ = _controller_class(params.name)
    modes = getattr(cls, "modes", ())
    mode = modes[0] if modes else None
    # L(z) at z = 1 divides by zero where python-control reports a spurious crossover at
    # ω ≈ 0 (the known pitfall margins_control sets aside): that warning is expected here.
    with np.errstate(divide="ignore", invalid="ignore"):
        return {
            ch: margins_control(loop_tf(params, ch, robot, dt, mode=mode)) for ch in cls.channels
        }


def margin_shortfall(
    margins: Mapping[str, Margins], gain_margin_db: float = 6.0, phase_margin_deg: float = 45.0
) -> float:
    """How far a set of loops falls short of the margins [dB + deg].

    Parameters
    ----------
    margins : mapping of str to Margins
        Per channel (:func:`linear_margins`).
    gain_margin_db, phase_margin_deg : float
        The least gain [dB] and phase [deg] margins.

    Returns
    -------
    float
        0 when every loop meets both; otherwise the sum of the shortfalls (a non-finite margin
        of an unstable loop counts as a shortfall of 180).

    Examples
    --------
    >>> from toolbox.params import PIDParams
    >>> margin_shortfall(linear_margins(PIDParams()))
    0.0
    """
    out = 0.0
    for m in margins.values():
        for value, least in (
            (m.gain_margin_db, gain_margin_db),
            (m.phase_margin_deg, phase_margin_deg),
        ):
            if math.isnan(value):
                out += 180.0
            else:
                out += max(0.0, least - value)
    return out


def path_distance(points: NDArray[np.float64], path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from each point to a polyline (its segments, ends included) [m].

    Parameters
    ----------
    points : ndarray, shape (T, 2)
        Positions [m].
    path : ndarray, shape (K, 2)
        Vertices of the polyline [m], ``K >= 2``.

    Returns
    -------
    ndarray, shape (T,)
        The smallest distance to any segment [m].

    Examples
    --------
    >>> path_distance(np.array([[0.5, 1.0], [2.0, 0.0]]), np.array([[0.0, 0.0], [1.0, 0.0]]))
    array([1., 1.])
    """
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(rel * ab[None], axis=2) / length2, 0.0, 1.0)
    foot = a[None] + t[..., None] * ab[None]
    return np.asarray(np.min(np.linalg.norm(points[:, None, :] - foot, axis=2), axis=1))


def _reference(world: Scenario) -> NDArray[np.float64]:
    if world.path is not None:
        return np.asarray(world.path, dtype=float)
    return np.stack([np.asarray(world.start[:2], dtype=float), np.asarray(world.goal, float)])


def cross_track_rms(result: RunResult, worlds: Sequence[Scenario]) -> NDArray[np.float64]:
    """RMS distance of each run's positions from its world's path or start-goal line [m].

    Parameters
    ----------
    result : RunResult
        A batch, one robot per world.
    worlds : sequence of Scenario
        The world of each robot.

    Returns
    -------
    ndarray, shape (n,)
        Per robot, over the ticks of its run [m].
    """
    out = np.empty(result.n)
    for i, w in enumerate(worlds):
        end = int(result.end_tick[i])
        xy = result.states[: end + 1, i, :2]
        out[i] = float(np.sqrt(np.mean(path_distance(xy, _reference(w)) ** 2)))
    return out


def run_costs(
    result: RunResult,
    worlds: Sequence[Scenario],
    objective: Objective,
    collision_penalty: float | None = None,
) -> dict[str, NDArray[Any]]:
    """Each run's cost under an objective, and the metrics it is made of.

    Parameters
    ----------
    result : RunResult
        A batch, one robot per world.
    worlds : sequence of Scenario
        The world of each robot.
    objective : {"time", "tracking", "effort"}
        :data:`OBJECTIVES`.
    collision_penalty : float, optional
        Added to the cost of a run that collides; ten times the world's time limit for
        ``"time"``, 10 m for ``"tracking"``, 100 m²/s for ``"effort"`` when omitted.

    Returns
    -------
    dict of str to ndarray, shape (n,)
        ``cost``, ``outcome``, ``time_to_goal_s``, ``min_clearance_m``, ``effort_m2_s``,
        ``cross_track_rms_m``.
    """
    if objective not in OBJECTIVES:
        raise ValueError(
            f"objective must be one of {', '.join(map(repr, OBJECTIVES))}, got {objective!r}"
        )
    m = run_metrics(result)
    outcome = np.asarray(m["outcome"])
    goal = outcome == "goal"
    collided = outcome == "collision"
    t_max = np.array([w.t_max for w in worlds], dtype=float)
    track = cross_track_rms(result, worlds)
    effort = np.asarray(m["effort_m2_s"], dtype=float)
    if objective == "time":
        cost = np.where(goal, np.asarray(m["time_to_goal_s"], dtype=float), 2.0 * t_max)
        penalty = 10.0 * t_max if collision_penalty is None else collision_penalty
    elif objective == "tracking":
        cost = track + np.where(goal, 0.0, _TRACKING_FAILURE_M)
        penalty = 10.0 if collision_penalty is None else collision_penalty
    else:
        cost = effort + np.where(goal, 0.0, _EFFORT_FAILURE_M2_S)
        penalty = 100.0 if collision_penalty is None else collision_penalty
    cost = cost + np.where(collided, penalty, 0.0)
    return {
        "cost": cost,
        "outcome": outcome,
        "time_to_goal_s": np.asarray(m["time_to_goal_s"], dtype=float),
        "min_clearance_m": np.asarray(m["min_clearance_m"], dtype=float),
        "effort_m2_s": effort,
        "cross_track_rms_m": track,
    }


@dataclass(frozen=True)
class TuneResult:
    """The tuned gains, what they cost, and how the search went.

    Attributes
    ----------
    controller, filter : str
        Registry names.
    objective : str
        One of :data:`OBJECTIVES`.
    names : tuple of str
        The gains tuned (the controller's gain box).
    box : dict of str to (float, float)
        Their ranges.
    params : ControllerParams
        The best gain set found.
    default : ControllerParams
        SPEC's defaults, a member of the first population.
    cost : float
        The objective of ``params`` on the tuning worlds (mean run cost).
    default_cost : float
        The same for the defaults.
    history : ndarray, shape (G + 1,)
        The best cost after the first population and after each generation.
    evaluations : int
        Gain sets costed (simulated, or refused by the margins).
    simulated : int
        Runs simulated.
    margins : dict of str to Margins
        The linear margins of ``params`` per channel.
    seeds : tuple of int
        The tuning worlds' seeds.
    seed : int
        The optimiser's seed.
    settings : dict
        Population, generations, margins asked, filter, scenario.
    """

    controller: str
    filter: str
    objective: str
    names: tuple[str, ...]
    box: dict[str, tuple[float, float]]
    params: ControllerParams
    default: ControllerParams
    cost: float
    default_cost: float
    history: NDArray[np.float64]
    evaluations: int
    simulated: int
    margins: dict[str, Margins]
    seeds: tuple[int, ...]
    seed: int
    settings: dict[str, Any]

    @property
    def gains(self) -> dict[str, float]:
        """The tuned gains by name."""
        return {n: float(getattr(self.params, n)) for n in self.names}


def batch_costs(
    params: Sequence[ControllerParams],
    controller: str,
    worlds: Sequence[Scenario],
    objective: Objective,
    *,
    filter: str = "none",
    robot: RobotParams | None = None,
) -> dict[str, NDArray[Any]]:
    """Every gain set on every world, as one batch of the simulator.

    Parameters
    ----------
    params : sequence of ControllerParams
        ``S`` gain sets of the controller.
    controller : str
        Registry name.
    worlds : sequence of Scenario
        ``W`` worlds.
    objective : {"time", "tracking", "effort"}
        :data:`OBJECTIVES`.
    filter : str
        Registry name of the avoidance filter.
    robot : RobotParams, optional
        The robot; SPEC defaults when omitted.

    Returns
    -------
    dict of str to ndarray, shape (S, W)
        As :func:`run_costs`, per gain set and world.
    """
    sets = [p for p in params for _ in worlds]
    batch = [w for _ in params for w in worlds]
    result = simulate(
        batch,
        make_controller(controller, sets),
        make_filter(filter),
        robot=robot,
        sim=SimParams(record_scans=False),
    )
    costs = run_costs(result, batch, objective)
    return {k: v.reshape(len(params), len(worlds)) for k, v in costs.items()}


def tune(
    controller: str,
    *,
    filter: str = "none",
    objective: Objective = "time",
    scenario: str = "clutter",
    seeds: Sequence[int] = range(8),
    popsize: int = 4,
    generations: int = 10,
    seed: int = 0,
    gain_margin_db: float = 6.0,
    phase_margin_deg: float = 45.0,
    robot: RobotParams | None = None,
    progress: Callable[[int], object] | None = None,
) -> TuneResult:
    """Minimise an objective over a controller's gain box through the nonlinear closed loop.

    Parameters
    ----------
    controller : str
        Registry name (:data:`toolbox.controllers.CONTROLLERS`); its parameter class's ranged
        fields (:func:`toolbox.params.gain_box`) are tuned, the others kept at SPEC's values.
    filter : str
        Avoidance filter (:data:`toolbox.avoidance.FILTERS`).
    objective : {"time", "tracking", "effort"}
        :data:`OBJECTIVES`.
    scenario : str
        A shipped scenario or TOML file; its seeded worlds (:func:`toolbox.compare.clutter_worlds`)
        are the tuning worlds.
    seeds : sequence of int
        The tuning worlds' seeds.
    popsize : int
        Population per tuned gain (SciPy's ``popsize``): ``popsize × len(box)`` members, >= 2.
    generations : int
        Generations after the first population, >= 1.
    seed : int
        The optimiser's seed, >= 0: the same seed gives the same gains.
    gain_margin_db, phase_margin_deg : float
        Least margins of every channel's linear loop [dB], [deg] (6 and 45 by default).
    robot : RobotParams, optional
        The robot; SPEC defaults when omitted.
    progress : callable, optional
        Called with ``1`` after the first population and after each generation (a
        :class:`toolbox.harness.Progress` of ``generations + 1`` steps fits).

    Returns
    -------
    TuneResult
        The best gains, their cost and margins, and the search's history.

    Raises
    ------
    ValueError
        On an unknown controller, filter or objective, a controller without a gain box, a
        population or generation count below its least, or a negative seed.
    """
    from scipy.optimize import differential_evolution

    from toolbox.avoidance import FILTERS

    _, params_type = _controller_class(controller)
    if filter not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(map(repr, FILTERS))}, got {filter!r}")
    if objective not in OBJECTIVES:
        raise ValueError(
            f"objective must be one of {', '.join(map(repr, OBJECTIVES))}, got {objective!r}"
        )
    for name, value, least in (("popsize", popsize, 2), ("generations", generations, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    box = gain_box(params_type)
    if not box:
        raise ValueError(f"controller {controller!r} has no ranged gain to tune")
    names = tuple(box)
    default = params_type()
    worlds = clutter_worlds(list(seeds), scenario)
    counts = {"evaluations": 0, "simulated": 0}
    history: list[float] = []
    best: dict[str, Any] = {"cost": math.inf, "params": default}

    # A gain whose range excludes 0 is a scale: searched in its logarithm, so that the
    # population spreads over its decades (P's kp_ang: 0.5-0.8 is a sixth of the log range,
    # a twenty-fifth of the linear one). A range from 0 is searched as it is.
    lo = np.array([box[n][0] for n in names])
    hi = np.array([box[n][1] for n in names])
    logs = lo > 0.0
    search_lo = np.where(logs, np.log(np.where(logs, lo, 1.0)), lo)
    search_hi = np.where(logs, np.log(np.where(logs, hi, 1.0)), hi)

    def make(x: NDArray[np.float64]) -> ControllerParams:
        values = np.clip(np.where(logs, np.exp(x), x), lo, hi)  # the clip absorbs rounding
        return dataclasses.replace(
            default, **{n: float(v) for n, v in zip(names, values, strict=True)}
        )

    def costs(population: NDArray[np.float64]) -> NDArray[np.float64]:
        members = [make(population[:, j]) for j in range(population.shape[1])]
        out = np.empty(len(members))
        feasible = []
        for j, p in enumerate(members):
            short = margin_shortfall(linear_margins(p, robot), gain_margin_db, phase_margin_deg)
            out[j] = INFEASIBLE + short
            if short == 0.0:
                feasible.append(j)
        if feasible:
            c = batch_costs(
                [members[j] for j in feasible],
                controller,
                worlds,
                objective,
                filter=filter,
                robot=robot,
            )["cost"]
            out[feasible] = c.mean(axis=1)
            counts["simulated"] += c.size
        counts["evaluations"] += len(members)
        j = int(np.argmin(out))
        if out[j] < best["cost"]:
            best["cost"], best["params"] = float(out[j]), members[j]
        # With updating="deferred" and no polish, each call is one population: the first,
        # then one per generation.
        history.append(best["cost"])
        if progress is not None:
            progress(1)
        return out

    x0 = np.array([getattr(default, n) for n in names], dtype=float)
    x0 = np.where(logs, np.log(np.where(logs, x0, 1.0)), x0)
    differential_evolution(
        costs,
        list(zip(search_lo.tolist(), search_hi.tolist(), strict=True)),
        popsize=popsize,
        maxiter=generations,
        tol=0.0,
        atol=0.0,
        seed=seed,
        polish=False,
        x0=x0,
        init="latinhypercube",
        updating="deferred",
        vectorized=True,
    )
    default_cost = float(
        batch_costs([default], controller, worlds, objective, filter=filter, robot=robot)[
            "cost"
        ].mean()
    )
    params = best["params"]
    if best["cost"] >= INFEASIBLE:
        raise ValueError(
            f"tune: no gain set of {controller!r} tried ({counts['evaluations']}) met gain margin "
            f">= {gain_margin_db:g} dB and phase margin >= {phase_margin_deg:g} deg on every "
            f"channel (the nearest fell {best['cost'] - INFEASIBLE:.3g} dB + deg short); a "
            "larger population or more generations, or smaller margins"
        )
    return TuneResult(
        controller=controller,
        filter=filter,
        objective=objective,
        names=names,
        box=box,
        params=params,
        default=default,
        cost=float(best["cost"]),
        default_cost=default_cost,
        history=np.asarray(history, dtype=float),
        evaluations=counts["evaluations"],
        simulated=counts["simulated"],
        margins=linear_margins(params, robot),
        seeds=tuple(int(s) for s in seeds),
        seed=seed,
        settings={
            "popsize": popsize,
            "population": popsize * len(names),
            "generations": generations,
            "gain_margin_db": gain_margin_db,
            "phase_margin_deg": phase_margin_deg,
            "scenario": scenario,
        },
    )
