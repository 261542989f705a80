"""Every controller beside every filter on the same worlds: batched runs, metrics, summaries.

:func:`compare` runs each (controller, filter) combination as one batch over a list of worlds
(the shipped scenarios, or many seeded clutter worlds) and keeps each robot's metrics;
:func:`monte_carlo` is that over ``clutter`` worlds, one batch of all worlds per combination;
:func:`summarize` turns a combination's metrics into outcome rates and medians with their
spread; :func:`winners` picks the fastest combination per world; :func:`format_table` renders
a comparison as text. Why runs fail is :mod:`toolbox.diagnostics`. Nothing here prints.

The simulator clamps each controller output before the filter sees it and again after
(:attr:`toolbox.params.SimParams.clamp_before_filter`); turning that off is the ablation the
comparison report shows.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance import FILTERS, make_filter
from toolbox.budget import Budget, available_memory, check_budget, estimate_batch, total
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.metrics import METRICS, run_metrics
from toolbox.model import Model, check_model
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams
from toolbox.simulate import OUTCOMES, RunResult, simulate
from toolbox.sweep import execute
from toolbox.world import Scenario, load_scenarios

__all__ = [
    "RESULT_OUTCOMES",
    "Comparison",
    "clutter_worlds",
    "compare",
    "estimate_compare",
    "format_table",
    "mean_tick_time",
    "monte_carlo",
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
        """:func:`summarize` of every combination, ``[controller][filter]``.

        Returns
        -------
        dict
            ``summary[controller][filter]``: the :func:`summarize` of that combination's
            runs (rates, the Wilson interval of the goal rate, medians).
        """
        return {
            c: {f: summarize(self.metrics[(c, f)]) for f in self.filters} for c in self.controllers
        }


def _typed(value: Any) -> str:
    """``str 'vfh'``: a value with its type, for messages about a wrong type."""
    return f"{type(value).__name__} {value!r}"


#: What a mapping's values must be, per argument: the attributes :func:`simulate` reads, and
#: where such an object comes from (for the message).
_OBJECTS = {
    "controllers": (
        ("name", "dt", "init", "step"),
        "a controller from toolbox.controllers (make_controller(name))",
    ),
    "filters": (("name", "init", "step"), "a filter from toolbox.avoidance (make_filter(name))"),
}


def _check_object(value: Any, what: str, label: str) -> None:
    """Refuse a value of ``{label: object}`` that is not a controller or filter object.

    Checked here, where the mapping is given: a name in place of the object would otherwise
    fail deep inside :func:`~toolbox.simulate.simulate` on its first attribute.
    """
    needs, expected = _OBJECTS[what]
    if isinstance(value, str) or not all(hasattr(value, attr) for attr in needs):
        raise TypeError(f"compare: {what}[{label!r}] must be {expected}, got {_typed(value)}")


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
        for label, value in items.items():
            _check_object(value, what, label)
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
    faults: FaultParams | None = None,
    keep_results: bool = True,
    extra: Callable[[RunResult], dict[str, Any]] | None = None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
    dask: str | None = None,
    model: Model | None = None,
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
        The robot; SPEC defaults when omitted. Controllers and filters named from the
        registries are built for it (:func:`~toolbox.controllers.make_controller`,
        :func:`~toolbox.avoidance.make_filter`); objects passed in must have been.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    sim : SimParams, optional
        Tick, stall detection and the clamp before the filter; SPEC defaults with
        ``record_scans`` off when omitted.
    faults : FaultParams, optional
        Sensor faults of SPEC §8 in every run (seeded by each world's seed); none when
        omitted.
    keep_results : bool
        Keep every batch's :class:`~toolbox.simulate.RunResult` (for figures); turn off for
        large sweeps, which then keep only the metrics.
    extra : callable, optional
        ``extra(result) -> dict``, called on every batch before it is dropped (for example
        :func:`failure_diagnostics`); kept in :attr:`Comparison.extras`.
    progress : callable, optional
        Called with ``1`` after each combination (a :class:`toolbox.harness.Progress` fits).
    workers : int
        Processes that run the combinations (1: in this process), through
        :func:`toolbox.sweep.execute`. Each combination is the same batch whichever process
        runs it, so the metrics do not depend on ``workers``; ``extra`` must then be a
        module-level function (it is sent to the workers).
    dask : str, optional
        Run the combinations on the Dask scheduler at this address, or ``"local"`` for a
        :class:`distributed.LocalCluster` of ``workers`` processes.
    model : Model, optional
        The dynamics the robots are stepped with (:mod:`toolbox.model`), also handed to the
        registry controllers and filters that predict; SPEC's when omitted.

    Returns
    -------
    Comparison
        Every combination's metrics per world, and its results when ``keep_results``.

    Raises
    ------
    ValueError
        On no scenarios, an unknown or repeated name, an invalid scenario, or ``workers < 1``.
    TypeError
        On a scenario that is not a :class:`~toolbox.world.Scenario`, a value of a
        ``{label: object}`` mapping that is not a controller or filter object (a registry name
        in its place, say), or a parameter set of the wrong class.

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> c = compare(load_scenario("single_obstacle"), ["pid"], ["none", "dwa"])
    >>> c.run("pid", "none")["outcome"], c.run("pid", "dwa")["outcome"]
    ('collision', 'goal')
    """
    if isinstance(scenarios, (str, Path)) or not isinstance(scenarios, (Scenario, Iterable)):
        raise TypeError(
            "compare: scenarios must be a Scenario or a non-empty list of them "
            f"(load_scenario(name)), got {_typed(scenarios)}"
        )
    worlds = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    if not worlds:
        raise ValueError(
            "compare: scenarios must be a Scenario or a non-empty list of them, got []"
        )
    for i, w in enumerate(worlds):
        if not isinstance(w, Scenario):
            raise TypeError(
                f"compare: scenarios[{i}] must be a Scenario (load_scenario(name)), got {_typed(w)}"
            )
    for name, value, params_type in (
        ("robot", robot, RobotParams),
        ("lidar", lidar, LidarParams),
        ("sim", sim, SimParams),
    ):
        if value is not None and not isinstance(value, params_type):
            raise TypeError(
                f"compare: {name} must be a {params_type.__name__} or None, got {_typed(value)}"
            )
    robot = robot or RobotParams()
    model = None if model is None else check_model(model, "compare")
    sim = sim or SimParams(record_scans=False)
    ctrls = _resolve(
        controllers,
        CONTROLLERS,
        lambda name: make_controller(name, robot=robot, model=model),
        "controllers",
    )
    filts = _resolve(
        filters, FILTERS, lambda name: make_filter(name, robot=robot, model=model), "filters"
    )
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"compare: workers must be an integer >= 1, got {workers!r}")
    metrics: dict[tuple[str, str], dict[str, NDArray[Any]]] = {}
    results: dict[tuple[str, str], RunResult] = {}
    seconds: dict[tuple[str, str], float] = {}
    extras: dict[tuple[str, str], dict[str, Any]] = {}
    jobs = [
        (worlds, ctrl, filt, robot, lidar, sim, faults, keep_results, extra, model)
        for ctrl in ctrls.values()
        for filt in filts.values()
    ]
    keys = [(c, f) for c in ctrls for f in filts]

    def store(key: tuple[str, str], done: _Done) -> None:
        seconds[key], metrics[key] = done.seconds, done.metrics
        if done.result is not None:
            results[key] = done.result
        if done.extras is not None:
            extras[key] = done.extras

    # Each combination is one job of the sweep executor: this process, a pool or Dask.
    for key, done in zip(
        keys,
        execute(_run_combination, jobs, workers=workers, dask=dask, progress=progress),
        strict=True,
    ):
        store(key, done)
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


def estimate_compare(
    scenarios: Scenario | Sequence[Scenario],
    controllers: Sequence[str] | Mapping[str, Any] | None = None,
    filters: Sequence[str] | Mapping[str, Any] | None = None,
    *,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    workers: int = 1,
) -> Budget:
    """What :func:`compare` with the same arguments will cost: one batch per combination.

    Parameters
    ----------
    scenarios, controllers, filters, lidar, sim, workers : as for :func:`compare`
        As :func:`compare` takes them. Only the number of worlds and their time limits
        count, so ``[world] * n`` estimates ``n`` seeded variants of ``world`` before they
        are made.

    Returns
    -------
    Budget
        See :mod:`toolbox.budget`.

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> estimate_compare([load_scenario("clutter")] * 100, ["pid"], ["vfh", "qp"]).robot_ticks
    400000
    """
    worlds = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    if not worlds:
        raise ValueError("estimate_compare: scenarios must not be empty")
    sim = sim or SimParams(record_scans=False)
    ctrls = list(controllers.values()) if isinstance(controllers, Mapping) else controllers
    filts = list(filters.values()) if isinstance(filters, Mapping) else filters
    t_max = max(float(w.t_max) for w in worlds)
    return total(
        (
            estimate_batch(len(worlds), t_max, c, f, lidar=lidar, sim=sim)
            for c in (ctrls if ctrls is not None else list(CONTROLLERS))
            for f in (filts if filts is not None else list(FILTERS))
        ),
        workers=workers,
    )


@dataclass(frozen=True, eq=False)
class _Done:
    seconds: float
    metrics: dict[str, NDArray[Any]]
    result: RunResult | None
    extras: dict[str, Any] | None


def _run_combination(job: tuple[Any, ...]) -> _Done:
    """One (controller, filter) batch: its metrics, and the run and extras when asked."""
    worlds, ctrl, filt, robot, lidar, sim, faults, keep_results, extra, model = job
    t0 = time.perf_counter()
    res = simulate(
        worlds, ctrl, filt, robot=robot, lidar=lidar, sim=sim, faults=faults, model=model
    )
    seconds = time.perf_counter() - t0
    return _Done(
        seconds=seconds,
        metrics=run_metrics(res, robot.wheel_base),
        result=res if keep_results else None,
        extras=None if extra is None else extra(res),
    )


def clutter_worlds(
    seeds: Sequence[int] | range,
    scenario: str = "clutter",
    progress: Callable[[int], object] | None = None,
) -> list[Scenario]:
    """The seeded worlds of a scenario: for ``clutter``, one random world per seed.

    Parameters
    ----------
    seeds : sequence of int
        Seeds, each an integer >= 0.
    scenario : str
        Shipped name or TOML file; its generator settings are kept, only the seed changes.
    progress : callable, optional
        Called with the number of worlds made, every few hundred worlds (a clutter world
        takes about half a millisecond, so ten thousand take seconds).

    Returns
    -------
    list of Scenario
        One world per seed, named ``{scenario}-{seed}``.

    Examples
    --------
    >>> [w.name for w in clutter_worlds(range(3))]
    ['clutter-0', 'clutter-1', 'clutter-2']
    """
    seeds = list(seeds)
    if not seeds:
        raise ValueError("clutter_worlds: seeds must not be empty")
    bad = next(
        (s for s in seeds if isinstance(s, bool) or not isinstance(s, (int, np.integer))), None
    )
    if bad is not None:
        # int() would make 1.5 world 1 without a word.
        raise ValueError(
            f"clutter_worlds: seeds must be integers >= 0, got {type(bad).__name__} {bad!r}"
        )
    worlds: list[Scenario] = []
    for first in range(0, len(seeds), _WORLDS_PER_READ):
        chunk = [int(s) for s in seeds[first : first + _WORLDS_PER_READ]]
        worlds += load_scenarios(scenario, chunk)
        if progress is not None:
            progress(len(chunk))
    return worlds


#: Worlds made from one read of the scenario file (and between two progress calls).
_WORLDS_PER_READ = 500


def monte_carlo(
    seeds: Sequence[int] | range = range(100),
    controllers: Sequence[str] | Mapping[str, Any] | None = None,
    filters: Sequence[str] | Mapping[str, Any] | None = None,
    *,
    scenario: str = "clutter",
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    faults: FaultParams | None = None,
    extra: Callable[[RunResult], dict[str, Any]] | None = None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
    dask: str | None = None,
    model: Model | None = None,
) -> Comparison:
    """The Monte-Carlo sweep: every combination on many seeded worlds, one batch each.

    Each (controller, filter) combination steps all worlds of :func:`clutter_worlds` together
    as one batch; only the metrics are kept.

    Parameters
    ----------
    seeds : sequence of int
        World seeds, each an integer >= 0 (``clutter`` world ``N`` is always the same).
    controllers : sequence of str or mapping, optional
        As for :func:`compare`: registry names (all when omitted) or ``{label: controller}``.
    filters : sequence of str or mapping, optional
        As for :func:`compare`: registry names (all when omitted) or ``{label: filter}``.
    scenario : str
        The seeded scenario, a shipped name or a TOML file (see :func:`clutter_worlds`).
    robot : RobotParams, optional
        The robot; SPEC defaults when omitted.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    sim : SimParams, optional
        Simulation settings, as for :func:`compare`.
    faults : FaultParams, optional
        Sensor faults of SPEC §8 (seeded by each world's seed); none when omitted.
    extra : callable, optional
        ``extra(result) -> dict`` on every batch, as for :func:`compare`.
    progress : callable, optional
        Called with ``1`` after each combination.
    workers : int
        Processes that run the combinations (1: this process).
    dask : str, optional
        A Dask scheduler's address, or ``"local"``, as for :func:`compare`.
    model : Model, optional
        The dynamics, as for :func:`compare`; SPEC's when omitted.

    Returns
    -------
    Comparison
        With ``results`` empty; :meth:`Comparison.summary` gives the rates and medians.

    Examples
    --------
    >>> mc = monte_carlo(range(4), ["pid"], ["none"])
    >>> mc.n, sorted(mc.summary()["pid"]["none"]["counts"])
    (4, ['collision', 'diverged', 'goal', 'stalled', 'timeout'])

    Raises
    ------
    BudgetError
        A ``ValueError``, in about a millisecond and before any world is made, when the
        batches of ``len(seeds)`` robots would need more memory than this process could
        still take (:func:`toolbox.budget.available_memory`; a billion seeds, say): it
        quotes the estimate.
    """
    # The estimate from the count and the first world (a seed picks a world, never its time
    # limit), before the worlds are made: `range(10**9)` would otherwise take hours to make.
    count = len(seeds)
    if count:
        first = clutter_worlds([seeds[0]], scenario)[0]
        labels_c = list(CONTROLLERS) if controllers is None else controllers
        labels_f = list(FILTERS) if filters is None else filters
        per_combination = [
            estimate_batch(
                count, first.t_max, c, f, lidar=lidar, sim=sim, n_obstacles=len(first.obstacles)
            )
            for c in (labels_c.values() if isinstance(labels_c, Mapping) else labels_c)
            for f in (labels_f.values() if isinstance(labels_f, Mapping) else labels_f)
        ]
        # The library refuses only what cannot fit (the memory this process could still
        # take); the command line's limits are tighter and can be raised.
        available = available_memory()
        check_budget(
            total(per_combination, workers=workers),
            max_bytes=math.inf if available is None else available,
            max_seconds=None,
            what=f"monte_carlo over {count:,} seeds",
        )
    return compare(
        clutter_worlds(seeds, scenario),
        controllers,
        filters,
        robot=robot,
        lidar=lidar,
        sim=sim,
        faults=faults,
        keep_results=False,
        extra=extra,
        progress=progress,
        workers=workers,
        dask=dask,
        model=model,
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
        Bounds of the interval, within ``[0, 1]``.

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

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare` or :func:`monte_carlo`.

    Returns
    -------
    dict
        ``[controller][filter]``: mean wall time per tick and robot [s].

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
        The table, aligned columns, a header and a rule first.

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


# ------------------------------------------------------------------ findings of a comparison


def run_numbers(
    comparison: Comparison, metrics: Iterable[str] | None = None
) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """Every run's metrics as plain values, ``[world][controller][filter][metric]``.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare`.
    metrics : iterable of str, optional
        The metrics to keep (names of :data:`toolbox.metrics.METRICS`); all when omitted.

    Returns
    -------
    dict
        ``[world][controller][filter]``: metric name to value, as :meth:`Comparison.run`.

    Examples
    --------
    >>> c = Comparison(("w",), ("pid",), ("none",),
    ...                {("pid", "none"): {"outcome": np.array(["goal"]),
    ...                                   "path_ratio": np.array([1.25])}})
    >>> run_numbers(c, ["outcome"])
    {'w': {'pid': {'none': {'outcome': 'goal'}}}}
    """
    keep = None if metrics is None else set(metrics)
    return {
        w: {
            c: {
                f: {k: v for k, v in comparison.run(c, f, w).items() if keep is None or k in keep}
                for f in comparison.filters
            }
            for c in comparison.controllers
        }
        for w in comparison.scenarios
    }


def summary_numbers(
    comparison: Comparison,
    metrics: Iterable[str] | None = None,
    leave_out: Iterable[str] = ("timing",),
) -> dict[str, dict[str, dict[str, Any]]]:
    """The summary of every combination with its extras, ``[controller][filter]``.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare` or :func:`monte_carlo`.
    metrics : iterable of str, optional
        The metrics whose medians are kept; all when omitted.
    leave_out : iterable of str
        Keys of the extras left out (wall-clock values, which are not deterministic).

    Returns
    -------
    dict
        ``[controller][filter]``: ``n``, ``counts``, ``rates`` and ``success_ci95`` of
        :func:`summarize`, its ``medians`` of ``metrics``, and ``diagnostics``, the batch's
        extras without ``leave_out`` (only where the comparison has extras for it).

    Examples
    --------
    >>> c = Comparison(("a", "b"), ("pid",), ("none",),
    ...                {("pid", "none"): {"outcome": np.array(["goal", "collision"]),
    ...                                   "path_ratio": np.array([1.0, 2.0])}})
    >>> s = summary_numbers(c)["pid"]["none"]
    >>> s["counts"]["goal"], s["medians"]["path_ratio"]["median"], "diagnostics" in s
    (1, 1.0, False)
    """
    keep = None if metrics is None else set(metrics)
    drop = set(leave_out)
    summary = comparison.summary()
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for c in comparison.controllers:
        out[c] = {}
        for f in comparison.filters:
            s = summary[c][f]
            entry = {k: s[k] for k in ("n", "counts", "rates", "success_ci95")}
            entry["medians"] = {k: v for k, v in s["medians"].items() if keep is None or k in keep}
            if (c, f) in comparison.extras:
                extras = comparison.extras[(c, f)]
                entry["diagnostics"] = {k: v for k, v in extras.items() if k not in drop}
            out[c][f] = entry
    return out


def timing_numbers(comparison: Comparison) -> dict[str, dict[str, dict[str, float | None]]]:
    """The wall times of a comparison in milliseconds and seconds, to two significant digits.

    Two significant digits are enough for a reader; wall times are not deterministic, so
    these belong to a report's timing, not its numbers.

    Parameters
    ----------
    comparison : Comparison
        From :func:`compare` or :func:`monte_carlo`; with the extras of
        :func:`toolbox.diagnostics.batch_diagnostics` (``timing``), the ticks' and solves'
        medians and 99th percentiles are added.

    Returns
    -------
    dict
        ``tick_ms_per_robot`` (:func:`mean_tick_time` [ms]) and ``batch_s`` (each batch's
        wall time [s]), ``[controller][filter]``; with extras also ``tick_median_ms``,
        ``tick_p99_ms``, ``solve_median_ms`` and ``solve_p99_ms`` (None where the batch has
        no such time).

    Examples
    --------
    >>> c = Comparison(("a", "b"), ("pid",), ("none",),
    ...                {("pid", "none"): {"tick_time_s": np.array([1.234e-4, 1.234e-4])}},
    ...                seconds={("pid", "none"): 12.34})
    >>> timing_numbers(c)
    {'tick_ms_per_robot': {'pid': {'none': 0.12}}, 'batch_s': {'pid': {'none': 12.0}}}
    """

    def two(x: float) -> float:
        return float(f"{x:.2g}")

    tick = mean_tick_time(comparison)
    cs, fs = comparison.controllers, comparison.filters

    def ms(c: str, f: str, key: str) -> float | None:
        value = comparison.extras.get((c, f), {}).get("timing", {}).get(key)
        return None if value is None else two(1e3 * value)

    out: dict[str, dict[str, dict[str, float | None]]] = {
        "tick_ms_per_robot": {c: {f: two(1e3 * tick[c][f]) for f in fs} for c in cs},
        "batch_s": {c: {f: two(comparison.seconds[(c, f)]) for f in fs} for c in cs},
    }
    if comparison.extras:
        for key in ("tick_median", "tick_p99", "solve_median", "solve_p99"):
            out[f"{key}_ms"] = {c: {f: ms(c, f, f"{key}_s") for f in fs} for c in cs}
    return out


def rank_controllers(summary: Mapping[str, Mapping[str, Any]], filter: str) -> dict[str, Any]:
    """The controllers that reach the goal most often behind one filter, and its ties.

    The best is the controller with the most runs at the goal (the earlier one of a tie);
    every controller whose goal rate lies inside the best's 95 % (Wilson) interval is named
    with it: the batch cannot tell those apart.

    Parameters
    ----------
    summary : mapping
        ``[controller][filter]`` with ``n``, ``counts``, ``rates`` and ``success_ci95``, as
        :meth:`Comparison.summary` or :func:`summary_numbers`.
    filter : str
        The filter's label.

    Returns
    -------
    dict
        ``best`` (a controller), ``near`` (the controllers inside its interval, the best
        among them, in the summary's order), ``goals`` (runs at the goal per controller of
        ``near``), ``rate`` (the best's goal rate) and ``worlds`` (its runs).

    Raises
    ------
    ValueError
        When ``filter`` is not in the summary.

    Examples
    --------
    >>> s = {c: {"vfh": {"n": 100, "counts": {"goal": g}, "rates": {"goal": g / 100},
    ...                  "success_ci95": wilson_interval(g, 100)}}
    ...      for c, g in (("p", 60), ("pid", 90), ("pp", 88))}
    >>> r = rank_controllers(s, "vfh")
    >>> r["best"], r["near"], r["goals"]
    ('pid', ['pid', 'pp'], {'pid': 90, 'pp': 88})
    """
    controllers = list(summary)
    missing = [c for c in controllers if filter not in summary[c]]
    if not controllers or missing:
        known = sorted(set().union(*(summary[c] for c in controllers))) if controllers else []
        raise ValueError(f"rank_controllers: filter={filter!r} is not in the summary ({known})")
    goals = {c: int(summary[c][filter]["counts"]["goal"]) for c in controllers}
    best = max(goals, key=lambda c: goals[c])
    low = float(summary[best][filter]["success_ci95"][0])
    near = [c for c in controllers if float(summary[c][filter]["rates"]["goal"]) >= low]
    return {
        "best": best,
        "near": near,
        "goals": {c: goals[c] for c in near},
        "rate": float(summary[best][filter]["rates"]["goal"]),
        "worlds": int(summary[best][filter]["n"]),
    }


def never_collide(
    summary: Mapping[str, Mapping[str, Any]],
    runs: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]],
    filters: Sequence[str],
) -> list[str]:
    """The combinations that collided in none of their runs: the sweep's and every world's.

    Parameters
    ----------
    summary : mapping
        ``[controller][filter]`` with ``counts``, as :func:`summary_numbers`.
    runs : mapping
        ``[world][controller][filter]`` with ``outcome``, as :func:`run_numbers`.
    filters : sequence of str
        The filters to consider.

    Returns
    -------
    list of str
        ``"controller/filter"`` in the summary's order of controllers, then ``filters``.

    Examples
    --------
    >>> s = {"pid": {"qp": {"counts": {"collision": 0}}, "pf": {"counts": {"collision": 3}}}}
    >>> r = {"w": {"pid": {"qp": {"outcome": "goal"}, "pf": {"outcome": "goal"}}}}
    >>> never_collide(s, r, ["pf", "qp"])
    ['pid/qp']
    """
    return [
        f"{c}/{f}"
        for c in summary
        for f in filters
        if summary[c][f]["counts"]["collision"] == 0
        and all(runs[w][c][f]["outcome"] != "collision" for w in runs)
    ]
