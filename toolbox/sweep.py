"""Sweeps: many runs, as plain data, through one executor: in process, a process pool, Dask.

A sweep is a list of :class:`RunSpec` (scenario, controller and gains, filter and its
parameters, world seed, LiDAR settings), plain data that pickles and prints. :func:`sweep`
groups the specs into batches (the runs that share a controller, a filter and a sensor, at
most ``batch_size`` of them; each robot keeps its own gains and world) and runs the batches
through an executor:

- in this process (the default),
- a local process pool (``workers=N``),
- a Dask cluster (``dask="tcp://host:8786"``, or ``dask="local"`` to start a
  :class:`distributed.LocalCluster` of ``workers`` processes).

The batches do not depend on the executor, and every CasADi and OSQP object is built inside
the process that runs a batch, from the plain specs. A run's LiDAR noise comes from its own
child of one :class:`numpy.random.SeedSequence` (:meth:`~numpy.random.SeedSequence.spawn`),
so it does not depend on the batch or the process either: every executor gives the same
metrics, bit for bit (tested; the wall time per tick excepted). :func:`execute` is the
executor layer alone, which :func:`toolbox.compare.compare` uses for its combinations.

Example, a 3 x 3 gain grid of PID on ``slalom`` and on two clutter worlds, on two processes::

    specs = [
        RunSpec(scenario, "pid", gains={"kp_lin": kp, "kp_ang": ka}, seed=seed)
        for kp in (0.3, 0.6, 0.9) for ka in (1.0, 2.0, 3.0)
        for scenario, seed in (("slalom", None), ("clutter", 0), ("clutter", 1))
    ]
    result = sweep(specs, workers=2)
    result.metrics["outcome"]  # one entry per spec, in spec order

On a cluster, start ``dask scheduler`` on one machine and ``dask worker tcp://HOST:8786
--nthreads 1`` on each of the others (each worker needs this package installed), then pass
``dask="tcp://HOST:8786"`` (``arbiter sweep --dask tcp://HOST:8786``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from toolbox.budget import Budget, estimate_batch, total
from toolbox.metrics import METRICS, run_metrics
from toolbox.model import Model, check_model
from toolbox.params import LidarParams, RobotParams, SimParams
from toolbox.world import Scenario, load_scenario

__all__ = [
    "DEFAULT_BATCH",
    "DEFAULT_SIM",
    "RunSpec",
    "SweepResult",
    "WorkerDiedError",
    "estimate_sweep",
    "execute",
    "sweep",
]

#: Most runs in one batch: large enough that the per-tick overhead is shared, small enough
#: that a sweep splits into work for every process.
DEFAULT_BATCH = 256
#: A sweep's simulation settings unless told otherwise: it keeps metrics only, and light logs
#: (``log_every=0``) give the same metrics in a fraction of the memory.
DEFAULT_SIM = SimParams(record_scans=False, log_every=0)

_T = TypeVar("_T")
_R = TypeVar("_R")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep, as plain data.

    Attributes
    ----------
    scenario : str or Scenario
        A shipped scenario's name or a scenario TOML file (or a :class:`Scenario` object).
    controller : str
        Registry name of :data:`toolbox.controllers.CONTROLLERS`.
    gains : mapping of str to float
        Fields of the controller's parameter class that differ from SPEC's defaults.
    filter : str
        Registry name of :data:`toolbox.avoidance.FILTERS`.
    filter_params : mapping of str to Any
        Fields of the filter's parameter class that differ from its defaults.
    seed : int, optional
        World seed (for ``clutter`` it picks the world); the scenario's own when omitted.
    lidar : mapping of str to Any
        Fields of :class:`~toolbox.params.LidarParams` that differ from SPEC's (``noise_std``).

    Examples
    --------
    >>> RunSpec("clutter", "pid", gains={"kp_lin": 0.4}, seed=3).label
    'clutter#3 pid(kp_lin=0.4) none'
    """

    scenario: str | Scenario
    controller: str
    gains: Mapping[str, float] = field(default_factory=dict)
    filter: str = "none"
    filter_params: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None
    lidar: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from toolbox.avoidance import FILTERS
        from toolbox.controllers import CONTROLLERS

        if not isinstance(self.scenario, (str, Scenario)):
            raise ValueError(
                f"RunSpec.scenario must be a scenario name, file or Scenario, got {self.scenario!r}"
            )
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"RunSpec.controller must be one of {', '.join(CONTROLLERS)}, got "
                f"{self.controller!r}"
            )
        if self.filter not in FILTERS:
            raise ValueError(
                f"RunSpec.filter must be one of {', '.join(FILTERS)}, got {self.filter!r}"
            )
        if self.seed is not None and (
            isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0
        ):
            raise ValueError(f"RunSpec.seed must be an integer >= 0 or None, got {self.seed!r}")
        filter_defaults = _filter_defaults(self.filter)
        allowed = {
            "gains": CONTROLLERS[self.controller][1],
            "filter_params": type(filter_defaults),
            "lidar": LidarParams,
        }
        for name, params_type in allowed.items():
            values = getattr(self, name)
            if not isinstance(values, Mapping):
                raise ValueError(f"RunSpec.{name} must be a mapping of field names, got {values!r}")
            fields = (
                {f.name for f in dataclasses.fields(params_type)}
                if dataclasses.is_dataclass(params_type)
                else set()
            )
            unknown = sorted(set(values) - fields)
            if unknown:
                raise ValueError(
                    f"RunSpec.{name} has no field {unknown[0]!r}; allowed: "
                    f"{', '.join(sorted(fields)) or 'none'}"
                )
        # The values are checked here, where the spec is written, not in a worker.
        CONTROLLERS[self.controller][1](**dict(self.gains))
        LidarParams(**dict(self.lidar))
        if self.filter_params:
            dataclasses.replace(filter_defaults, **self.filter_params)

    @property
    def label(self) -> str:
        """A short readable name: ``world#seed controller(gains) filter(params)``."""
        world = self.scenario if isinstance(self.scenario, str) else self.scenario.name
        world += "" if self.seed is None else f"#{self.seed}"

        def args(values: Mapping[str, Any]) -> str:
            return (
                "" if not values else "(" + ", ".join(f"{k}={v}" for k, v in values.items()) + ")"
            )

        return (
            f"{world} {self.controller}{args(self.gains)} {self.filter}{args(self.filter_params)}"
        )

    def group(self) -> str:
        """The batch key: runs with equal keys can share a batch (same filter and sensor).

        Returns
        -------
        str
            The controller, filter and its parameters, and the LiDAR settings, as JSON.
        """
        return json.dumps(
            [self.controller, self.filter, dict(self.filter_params), dict(self.lidar)],
            sort_keys=True,
            default=repr,
        )


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The metrics of every run of a sweep, in the order of its specs.

    Attributes
    ----------
    specs : tuple of RunSpec
        The runs.
    metrics : dict of str to ndarray, shape (n,)
        :data:`toolbox.metrics.METRICS`, one entry per spec.
    seconds : float
        Wall time of the whole sweep [s].
    executor : str
        ``"inline"``, ``"processes:N"`` or ``"dask:ADDRESS"``.
    """

    specs: tuple[RunSpec, ...]
    metrics: dict[str, NDArray[Any]]
    seconds: float
    executor: str

    @property
    def n(self) -> int:
        """Number of runs."""
        return len(self.specs)

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run: its label, what it ran and every metric, as plain Python values.

        The keys are ``run`` (the label), ``scenario``, ``controller``, ``filter``, ``seed``
        (empty for a scenario's own), one per swept gain (:meth:`gain_names`; empty where a
        run's controller has no such gain) and then the metrics: tidy data, one column each.

        Returns
        -------
        list of dict
            In spec order.
        """
        out = []
        gains = self.gain_names()
        for i, spec in enumerate(self.specs):
            scenario = spec.scenario if isinstance(spec.scenario, str) else spec.scenario.name
            row: dict[str, Any] = {
                "run": spec.label,
                "scenario": scenario,
                "controller": spec.controller,
                "filter": spec.filter,
                "seed": "" if spec.seed is None else spec.seed,
            }
            for g in gains:
                row[g] = spec.gains.get(g, "")
            for name, values in self.metrics.items():
                value = values[i]
                row[name] = value.item() if hasattr(value, "item") else value
            out.append(row)
        return out

    def gain_names(self) -> list[str]:
        """The gains any run sets, in first-appearance order.

        Returns
        -------
        list of str
            Field names of the controllers' parameter sets.
        """
        names: dict[str, None] = {}
        for spec in self.specs:
            names.update(dict.fromkeys(spec.gains))
        return list(names)

    def to_csv(self) -> str:
        """The rows as CSV text, a header line first.

        Returns
        -------
        str
            The CSV text (``arbiter sweep --out``).
        """
        rows = self.rows()
        header = list(rows[0]) if rows else ["run", *self.metrics]
        lines = [",".join(header)]
        for row in rows:
            cells = []
            for name in header:
                value = row[name]
                text = f"{value:.9g}" if isinstance(value, float) else str(value)
                cells.append(f'"{text}"' if "," in text else text)
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def _filter_defaults(name: str) -> Any:
    """A registry filter's default parameter set (None for one without), once per factory.

    Building some filters (dwa_classic steps the model) costs milliseconds, once per spec
    before; the parameter sets are frozen, so one instance serves every spec. Kept in
    :mod:`toolbox.cache` under the registered factory, not the name (a name registered
    again is another key).
    """
    from toolbox.avoidance import FILTERS, make_filter
    from toolbox.cache import cached

    factory = FILTERS.get(name, name)
    return cached(("filter_defaults", factory), lambda: getattr(make_filter(name), "params", None))


def _batches(specs: Sequence[RunSpec], batch_size: int) -> list[list[int]]:
    """Spec indices in batches: by group, in first-appearance order, chunks of batch_size."""
    groups: dict[str, list[int]] = {}
    for i, spec in enumerate(specs):
        groups.setdefault(spec.group(), []).append(i)
    out = []
    for members in groups.values():
        for start in range(0, len(members), batch_size):
            out.append(members[start : start + batch_size])
    return out


def estimate_sweep(
    specs: Iterable[RunSpec],
    *,
    batch_size: int = DEFAULT_BATCH,
    sim: SimParams | None = None,
    workers: int = 1,
) -> Budget:
    """What :func:`sweep` with the same arguments will cost, batch by batch.

    Parameters
    ----------
    specs : iterable of RunSpec
        The runs; a named scenario is read once, for its time limit.
    batch_size, sim, workers : as for :func:`sweep`
        As :func:`sweep` takes them.

    Returns
    -------
    Budget
        See :mod:`toolbox.budget`.

    Examples
    --------
    >>> specs = [RunSpec("clutter", "pid", seed=s) for s in range(300)]
    >>> estimate_sweep(specs).robot_ticks  # two batches, 300 runs of 2000 ticks
    600000
    """
    specs = tuple(specs)
    sim = sim or DEFAULT_SIM
    limits: dict[str, float] = {}

    def t_max(spec: RunSpec) -> float:
        if isinstance(spec.scenario, Scenario):
            return float(spec.scenario.t_max)
        if spec.scenario not in limits:  # the seed picks a world, never its time limit
            limits[spec.scenario] = float(load_scenario(spec.scenario).t_max)
        return limits[spec.scenario]

    budgets = []
    for batch in _batches(specs, batch_size):
        first = specs[batch[0]]
        budgets.append(
            estimate_batch(
                len(batch),
                max(t_max(specs[i]) for i in batch),
                first.controller,
                first.filter,
                lidar=LidarParams(**dict(first.lidar)),
                sim=sim,
            )
        )
    return total(budgets, workers=workers)


def _world(spec: RunSpec) -> Scenario:
    if isinstance(spec.scenario, Scenario):
        if spec.seed is None:
            return spec.scenario
        return dataclasses.replace(spec.scenario, seed=spec.seed)
    return load_scenario(spec.scenario, seed=spec.seed)


def _run_batch(
    job: tuple[list[RunSpec], list[np.random.SeedSequence], SimParams, RobotParams, Model | None],
) -> dict[str, Any]:
    """Run one batch of specs that share a group; built from plain data in this process."""
    from toolbox.avoidance import make_filter
    from toolbox.controllers import CONTROLLERS, make_controller
    from toolbox.simulate import simulate

    specs, seeds, sim, robot, model = job
    first = specs[0]
    params_type = CONTROLLERS[first.controller][1]
    gains = [params_type(**dict(spec.gains)) for spec in specs]
    controller = make_controller(first.controller, gains, dt=sim.dt, robot=robot, model=model)
    filter_params = None
    if first.filter_params:
        defaults = _filter_defaults(first.filter)
        filter_params = dataclasses.replace(defaults, **first.filter_params)
    filt = make_filter(first.filter, filter_params, robot=robot, model=model)
    lidar = LidarParams(**dict(first.lidar))
    result = simulate(
        [_world(spec) for spec in specs],
        controller,
        filt,
        robot=robot,
        lidar=lidar,
        sim=sim,
        noise_seeds=seeds,
        model=model,
    )
    return run_metrics(result, robot.wheel_base)


def execute(
    function: Callable[[_T], _R],
    jobs: Sequence[_T],
    *,
    workers: int = 1,
    dask: str | None = None,
    progress: Callable[[int], object] | None = None,
    weights: Sequence[int] | None = None,
    labels: Sequence[str] | None = None,
) -> list[_R]:
    """``[function(job) for job in jobs]`` in this process, a process pool or on Dask.

    A pool's workers end with the call: on an interrupt or an exception here they are
    terminated, and each ends itself within a second of this process's death (SIGKILL
    included). A worker that dies (the out-of-memory killer, say) is a
    :class:`WorkerDiedError` naming the job it was running.

    Parameters
    ----------
    function : callable
        A module-level function (it is sent to the workers by reference).
    jobs : sequence
        Its arguments, picklable.
    workers : int
        Processes of the local pool (1: this process); with ``dask="local"``, the processes
        of the :class:`distributed.LocalCluster` started for the call.
    dask : str, optional
        A Dask scheduler's address (``tcp://host:8786``), or ``"local"``.
    progress : callable, optional
        Called after each job with its weight (:class:`toolbox.harness.Progress` fits).
    weights : sequence of int, optional
        Each job's share of the progress (its runs, say); 1 each when omitted.
    labels : sequence of str, optional
        Each job's name for the message of a dead worker; ``job i`` when omitted.

    Returns
    -------
    list
        The results in the order of ``jobs``, whatever order they finished in.

    Examples
    --------
    >>> execute(abs, [-1, 2, -3])
    [1, 2, 3]
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"execute: workers must be an integer >= 1, got {workers!r}")
    if dask is not None and (not isinstance(dask, str) or not dask):
        raise ValueError(f"execute: dask must be a scheduler address or 'local', got {dask!r}")
    if weights is not None and len(weights) != len(jobs):
        raise ValueError(f"execute: weights must hold {len(jobs)} values, got {len(weights)}")
    share = list(weights) if weights is not None else [1] * len(jobs)

    def finished(i: int) -> None:
        if progress is not None:
            progress(share[i])

    if dask is not None:
        return _execute_dask(function, jobs, workers, dask, finished)
    if workers == 1 or len(jobs) <= 1:
        out = []
        for i, job in enumerate(jobs):
            out.append(function(job))
            finished(i)
        return out
    results: dict[int, _R] = {}
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), initializer=_worker_init, initargs=(os.getpid(),)
    )
    try:
        futures = {pool.submit(function, job): i for i, job in enumerate(jobs)}
        for future in as_completed(futures):
            try:
                results[futures[future]] = future.result()
            except BrokenProcessPool:
                i = min(j for f, j in futures.items() if not f.done() or f is future)
                name = labels[i] if labels is not None else f"job {i}"
                raise WorkerDiedError(
                    f"a worker process died while running {name} (killed, perhaps by the "
                    f"out-of-memory killer); {len(jobs) - len(results)} of {len(jobs)} jobs "
                    "did not finish"
                ) from None
            finished(futures[future])
    except BaseException:
        # An interrupt, or a job that failed: end the workers now. A plain shutdown would
        # wait for the batches they are running (minutes, for a large sweep), and the
        # workers ignore SIGINT themselves so that they print no traceback of their own.
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        raise
    pool.shutdown(wait=True)
    return [results[i] for i in range(len(jobs))]


class WorkerDiedError(ChildProcessError):
    """A worker process of :func:`execute`'s pool died while running a job."""


#: How often a pool worker checks that the process that started it is alive [s].
_PARENT_POLL = 0.5


def _worker_init(parent: int) -> None:
    """Set a pool worker up to end with its parent.

    SIGINT is ignored (Ctrl-C reaches the whole process group; the parent then ends the
    workers, which would otherwise each print a traceback); SIGTERM ends the worker at once.
    Where the parent dies without ending it (SIGKILL, a crash), the worker ends itself: on
    Linux the kernel sends it SIGTERM (``PR_SET_PDEATHSIG``), and everywhere a daemon thread
    sees the parent gone within :data:`_PARENT_POLL` seconds.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the thread suffices
            pass

    def watch() -> None:
        while True:
            time.sleep(_PARENT_POLL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="arbiter-parent-watch", daemon=True).start()


def _execute_dask(
    function: Callable[[_T], _R],
    jobs: Sequence[_T],
    workers: int,
    address: str,
    finished: Callable[[int], None],
) -> list[_R]:
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ValueError("execute: dask needs the 'distributed' package") from exc
    cluster: Any = None
    client: Any = None
    try:
        if address == "local":
            with _interrupts_ignored():
                cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                )
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=10)
            except OSError as exc:
                raise ValueError(f"execute: no Dask scheduler at {address!r} ({exc})") from exc
        futures = client.map(function, list(jobs), pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        results: dict[int, _R] = {}
        for future in dask_completed(futures):
            results[index[future.key]] = future.result()
            finished(index[future.key])
        return [results[i] for i in range(len(jobs))]
    finally:
        # After an interrupt or a failure, closing with tasks running logs each
        # cancellation as a warning; the caller hears of it from the exception instead.
        log = logging.getLogger("distributed")
        level = log.level
        if sys.exc_info()[0] is not None:
            log.setLevel(logging.ERROR)
        try:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        finally:
            log.setLevel(level)


@contextlib.contextmanager
def _interrupts_ignored() -> Iterator[None]:
    """Ignore SIGINT while a local cluster starts its processes, which inherit it ignored.

    A Ctrl-C reaches the whole process group, and it is this process's to handle: it closes
    the cluster. A disposition of SIG_IGN survives fork and exec (a handler or a blocked
    mask does not reach a spawned process), so the cluster's processes never see the
    interrupt and print no traceback of their own. The price: a Ctrl-C during the start
    itself (seconds) is lost; one after it ends the sweep.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread sets signal handlers
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def sweep(
    specs: Iterable[RunSpec],
    *,
    seed: int = 0,
    workers: int = 1,
    dask: str | None = None,
    batch_size: int = DEFAULT_BATCH,
    sim: SimParams | None = None,
    progress: Callable[[int], object] | None = None,
    robot: RobotParams | None = None,
    model: Model | None = None,
) -> SweepResult:
    """Run every spec and keep its metrics; the same numbers on every executor.

    Parameters
    ----------
    specs : iterable of RunSpec
        The runs.
    seed : int
        Root of the LiDAR noise streams: run ``i`` draws from child ``i`` of
        ``SeedSequence(seed)``.
    workers : int
        Processes (1: this process), or the size of a ``dask="local"`` cluster.
    dask : str, optional
        A Dask scheduler's address, or ``"local"``.
    batch_size : int
        Most runs in one batch.
    sim : SimParams, optional
        Tick and stall rules; :data:`DEFAULT_SIM` (SPEC defaults with ``record_scans`` off
        and metrics only, ``log_every=0``) when omitted.
    progress : callable, optional
        Called with the number of runs of each finished batch.
    robot : RobotParams, optional
        The robot of every run (a user's, :meth:`~toolbox.params.RobotParams.from_toml`):
        simulated, handed to the controllers and filters that use one (the MPC; ``qp`` and
        ``dwa_classic``), and its wheel base in the metrics; SPEC's when omitted.
    model : Model, optional
        The dynamics of every run (:mod:`toolbox.model`), for the simulation and the
        controllers and filters that predict (sent to every worker); SPEC's when omitted.

    Returns
    -------
    SweepResult
        The specs, their metrics in spec order, the wall time and the executor used.

    Raises
    ------
    ValueError
        On no specs, or a bad seed, batch size, worker count or Dask address.
    TypeError
        On a spec that is not a :class:`RunSpec`, ``sim`` not a
        :class:`~toolbox.params.SimParams`, ``robot`` not a
        :class:`~toolbox.params.RobotParams` or ``model`` not a :class:`~toolbox.model.Model`.

    Examples
    --------
    >>> specs = [RunSpec("open_field", "pid", gains={"kp_lin": k}) for k in (0.5, 1.0)]
    >>> sweep(specs).metrics["outcome"].tolist()
    ['goal', 'goal']
    """
    if isinstance(specs, (str, RunSpec)):
        raise TypeError(f"sweep: specs must be a list of RunSpec, got {type(specs).__name__}")
    specs = tuple(specs)
    if not specs:
        raise ValueError("sweep: specs must be a non-empty list of RunSpec, got none")
    for i, spec in enumerate(specs):
        if not isinstance(spec, RunSpec):
            raise TypeError(
                f"sweep: specs[{i}] must be a RunSpec, got {type(spec).__name__} {spec!r}"
            )
    if sim is not None and not isinstance(sim, SimParams):
        raise TypeError(f"sweep: sim must be a SimParams or None, got {type(sim).__name__}")
    if robot is not None and not isinstance(robot, RobotParams):
        raise TypeError(f"sweep: robot must be a RobotParams or None, got {type(robot).__name__}")
    robot = robot or RobotParams()
    model = None if model is None else check_model(model, "sweep")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"sweep: seed must be an integer >= 0, got {seed!r}")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"sweep: batch_size must be an integer >= 1, got {batch_size!r}")
    sim = sim or DEFAULT_SIM
    children = np.random.SeedSequence(seed).spawn(len(specs))
    batches = _batches(specs, batch_size)
    jobs = [([specs[i] for i in b], [children[i] for i in b], sim, robot, model) for b in batches]
    t0 = time.perf_counter()
    done = execute(
        _run_batch,
        jobs,
        workers=workers,
        dask=dask,
        progress=progress,
        weights=[len(b) for b in batches],
        labels=[
            specs[b[0]].label + (f" and {len(b) - 1} more runs" if len(b) > 1 else "")
            for b in batches
        ],
    )
    seconds = time.perf_counter() - t0
    metrics: dict[str, NDArray[Any]] = {}
    for name in METRICS:
        first = done[0][name]
        values = np.empty(len(specs), dtype=first.dtype if first.dtype.kind != "U" else object)
        for batch, out in zip(batches, done, strict=True):
            values[batch] = out[name]
        metrics[name] = values.astype(str) if first.dtype.kind == "U" else values
    if dask is not None:
        executor = f"dask:{dask}"
    else:
        executor = "inline" if workers == 1 else f"processes:{workers}"
    return SweepResult(specs=specs, metrics=metrics, seconds=seconds, executor=executor)
