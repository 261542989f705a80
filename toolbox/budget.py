"""What a run will cost, estimated before it runs: the memory of its logs and its wall time.

The simulator preallocates its logs for every tick up to the time limit, so a ``t_max`` of
``1e12`` s asks for petabytes at once and a comparison over a hundred thousand worlds for
tens of gigabytes; :func:`estimate_batch` says so in microseconds, from the numbers alone,
before anything is built. :func:`check_budget` turns an estimate over a limit into a
``ValueError`` that quotes it; the ``arbiter`` command refuses such runs unless its limits
are raised.

Both numbers are upper bounds of a kind:

- memory: what each robot needs besides (:data:`ROBOT_BYTES`: the solvers' problems), and
  the logs of every robot to its time limit (``T × n`` rows of state, target,
  commands, look-ahead index and the memories of controller and filter, twice over where
  the simulator stacks a log from chunks), the LiDAR scans when they are recorded, and one
  float per tick of wall time. Light logs (``SimParams.log_every``) keep a fraction of the
  rows. Temporaries of a tick, the scenario and the parameters are small beside them.
- time: ``T × (TICK_SECONDS + n × cost)`` per batch, where ``cost`` is the controller's and
  the filter's per robot and tick (:data:`ROBOT_TICK_SECONDS`), as if every robot ran to
  its time limit; most runs end well before it (at the goal, a collision or a stall), so a
  run usually takes a third to a tenth of the estimate.

Examples
--------
>>> b = estimate_batch(1, 1e12, "pid")
>>> b.bytes > 2**50, b.seconds > 100 * 365 * 86400  # a petabyte, and a century
(True, True)
>>> check_budget(estimate_batch(1, 40.0, "pid", "vfh"), max_bytes=2**30, max_seconds=60)
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.params import LidarParams, SimParams

__all__ = [
    "DEFAULT_MAX_BYTES",
    "DEFAULT_MAX_SECONDS",
    "OBSTACLE_TICK_SECONDS",
    "ROBOT_BYTES",
    "ROBOT_TICK_SECONDS",
    "TICK_SECONDS",
    "Budget",
    "BudgetError",
    "available_memory",
    "check_budget",
    "estimate_batch",
    "estimate_simulate",
    "format_bytes",
    "format_seconds",
    "memory_limit",
    "total",
]

#: Wall time of one batch tick whatever the batch size [s]: the Python around the tick's
#: Function calls, the goal, collision and stall checks, the logging. Measured 7-200 µs with
#: a batch of one (the fused tick without a filter, the loop with the dearest filters) on
#: the development machine (2 shared cores); the per-robot costs below cover the rest.
TICK_SECONDS = 100e-6


class _DeclaredCosts(Mapping[str, Any]):
    """Registry name -> the cost its class declares (``tick_seconds``, ``robot_bytes``).

    Read from :data:`toolbox.controllers.CONTROLLERS` (``kind="controller"``) or
    :data:`toolbox.avoidance.FILTERS` (``kind="filter"``, whose entries are the filter
    classes, or factories that may carry the attributes) on every access, so the costs live
    where each controller and filter is defined and one registered at run time is costed
    from its class; one that declares none is not here (and is taken at the dearest).
    """

    def __init__(self, kind: str, attribute: str) -> None:
        self.kind, self.attribute = kind, attribute

    def _costs(self) -> dict[str, Any]:
        if self.kind == "controller":
            from toolbox.controllers import CONTROLLERS

            classes = {k: cls for k, (cls, _) in CONTROLLERS.items()}
        else:
            from toolbox.avoidance import FILTERS

            classes = dict(FILTERS)
        found = {k: getattr(cls, self.attribute, None) for k, cls in classes.items()}
        return {k: v for k, v in found.items() if v is not None}

    def __getitem__(self, name: str) -> Any:
        return self._costs()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._costs())

    def __len__(self) -> int:
        return len(self._costs())

    def __repr__(self) -> str:
        return repr(self._costs())


#: Wall time per robot and tick of each registry controller and filter [s]: measured on the
#: development machine (2 cores shared by several jobs, so about 3 times slower than
#: alone) with 16 robots that all run to their time limit (``pid`` 14 µs, ``mpc`` 2 ms;
#: with ``pid``: ``vfh`` 70 µs, ``qp`` 190 µs more) and rounded up. A controller's or a
#: filter's is its class's ``tick_seconds`` (read from the registry); an object outside the
#: registries, or a class that declares none, is taken at the dearest of its kind.
ROBOT_TICK_SECONDS: dict[str, Mapping[str, float]] = {
    "controller": _DeclaredCosts("controller", "tick_seconds"),
    "filter": _DeclaredCosts("filter", "tick_seconds"),
}
#: Wall time per robot, tick and obstacle circle [s]: the collision check of the new state
#: against each circle (:func:`toolbox.kernels.clearances`) and the LiDAR's ray casts at
#: 10 Hz. Measured 3.6 ns on the development machine (1.8 ns each) with 10,000 and 200,000
#: circles, rounded up. The tick's Functions hold no world: no cost of building them grows
#: with it.
OBSTACLE_TICK_SECONDS = 5e-9
#: Memory per robot that is not the logs [bytes]: working arrays and the solvers' problems
#: (the MPC's OSQP problem per robot is the big one). Measured with tracemalloc as the
#: peak of runs of 4 and 16 robots less their logs (``mpc`` 150-230 KiB, ``qp`` 29-35 KiB:
#: its (held_scans + 2) x n_rays held world points, their copy when a scan arrives, and the
#: temporaries of the points in use; ``vfh`` 5 KiB), rounded up. A controller's or a
#: filter's is its class's ``robot_bytes`` (read from the registry); an object outside the
#: registries, or a class that declares none, takes the dearest.
ROBOT_BYTES: dict[str, Mapping[str, int]] = {
    "controller": _DeclaredCosts("controller", "robot_bytes"),
    "filter": _DeclaredCosts("filter", "robot_bytes"),
}
#: Default limit of the estimated wall time [s]: two hours. The estimate is an upper bound
#: (every robot to its time limit), so a refused run is a long one; the limit is there for
#: the runs of days or years that a typo in ``t_max`` or ``--seeds`` asks for, not to stop a
#: long comparison (``arbiter compare --seeds 100`` of every combination is estimated at
#: about an hour and a quarter).
DEFAULT_MAX_SECONDS = 7200.0
#: Most memory the logs may take by default [bytes], unless half the available memory is
#: less (:func:`memory_limit`).
DEFAULT_MAX_BYTES = 4 * 2**30
_FLOAT = 8  # bytes of a float64 or int64


@dataclass(frozen=True)
class Budget:
    """The estimated cost of a run.

    Attributes
    ----------
    bytes : int
        Peak memory of the logs [bytes].
    seconds : float
        Wall time, an upper bound of a kind (see the module) [s].
    robot_ticks : int
        Robots × ticks to their time limits, summed over the batches.
    """

    bytes: int
    seconds: float
    robot_ticks: int

    def __str__(self) -> str:
        return (
            f"at most {format_bytes(self.bytes)} of logs and {format_seconds(self.seconds)} "
            f"({self.robot_ticks:.3g} robot-ticks)"
        )


class BudgetError(ValueError):
    """An estimated run beyond the memory or time limit (:func:`check_budget`)."""


def format_bytes(n: float) -> str:
    """A size in binary units.

    Parameters
    ----------
    n : float
        Size [bytes], >= 0.

    Returns
    -------
    str
        Whole bytes below 1 KiB (``'512 B'``), else one decimal of the largest binary unit
        up to EiB that keeps the number at 1 or more (``'3.0 GiB'``).

    Examples
    --------
    >>> format_bytes(512), format_bytes(3 * 2**30), format_bytes(2e15)
    ('512 B', '3.0 GiB', '1.8 PiB')
    """
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    i = 0
    while n >= 1024 and i < len(units) - 1:
        n, i = n / 1024, i + 1
    return f"{n:.0f} B" if i == 0 else f"{n:.1f} {units[i]}"


def format_seconds(s: float) -> str:
    """A duration in the unit that reads best.

    Parameters
    ----------
    s : float
        Duration [s].

    Returns
    -------
    str
        ``'under 1 s'`` below a second, else ``'about'`` and the duration in the largest of
        years, days, hours, minutes or seconds it reaches (one decimal below 100 of the
        unit, three significant digits from 100 up).

    Examples
    --------
    >>> format_seconds(0.2), format_seconds(75), format_seconds(7200), format_seconds(3e10)
    ('under 1 s', 'about 1.2 min', 'about 2.0 h', 'about 951 years')
    """
    if s < 1:
        return "under 1 s"
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            value = s / size
            return f"about {value:.3g} {unit}" if value >= 100 else f"about {value:.1f} {unit}"
    return f"about {s:.0f} s"


def _name(obj: Any) -> str:
    return obj if isinstance(obj, str) else str(getattr(obj, "name", ""))


def _lookup(table: Mapping[str, Mapping[str, Any]], obj: Any, kind: str) -> Any:
    """A registry name's entry of ``table[kind]``; the dearest for anything else."""
    entries = dict(table[kind])
    return entries.get(_name(obj), max(entries.values()))


def _registry_log_bytes(name: str, kind: str) -> int:
    from toolbox.avoidance import FILTERS, make_filter
    from toolbox.cache import cached
    from toolbox.controllers import CONTROLLERS, make_controller

    if kind == "controller":
        # Keyed by the registered class, not the name: a name registered again is another key.
        cls = CONTROLLERS[name][0] if name in CONTROLLERS else name
        return cached(("log_bytes", kind, cls), lambda: _log_bytes(make_controller(name), kind))
    factory = FILTERS.get(name, name)
    return cached(("log_bytes", kind, factory), lambda: _log_bytes(make_filter(name), kind))


def _log_bytes(obj: Any, kind: str) -> int:
    """Bytes per robot and tick of the memory the simulator logs for a controller or filter.

    A CasADi law's memory is its ``memory_size`` floats; any other memory is a NamedTuple
    whose fields are logged but those its ``unlogged()`` names (a solver's workspace).
    """
    if isinstance(obj, str):
        return _registry_log_bytes(obj, kind)
    if kind == "controller" and hasattr(obj, "law_key"):
        return _FLOAT * int(obj.memory_size)
    memory = obj.init(1)
    skip = memory.unlogged() if hasattr(memory, "unlogged") else ()
    return sum(int(np.asarray(v).nbytes) for k, v in memory._asdict().items() if k not in skip)


def estimate_batch(
    n: int,
    t_max: float,
    controller: Any,
    avoidance: Any = "none",
    *,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    n_obstacles: int = 0,
) -> Budget:
    """The cost of one batch of ``n`` robots run to the time limit ``t_max``.

    Parameters
    ----------
    n : int
        Robots in the batch, >= 1.
    t_max : float
        The batch's longest time limit [s], finite and > 0 (the logs are allocated for it).
    controller : str or Controller
        A registry name of :data:`toolbox.controllers.CONTROLLERS` or a controller object.
    avoidance : str or Filter
        A registry name of :data:`toolbox.avoidance.FILTERS` or a filter object.
    lidar : LidarParams, optional
        Rays and rate of the recorded scans; SPEC defaults when omitted.
    sim : SimParams, optional
        Tick, light logs, recorded scans; SPEC defaults when omitted.
    n_obstacles : int
        Obstacle circles of the batch's largest world: each costs
        :data:`OBSTACLE_TICK_SECONDS` per robot and tick.

    Returns
    -------
    Budget
        Peak memory of the batch's logs and of what each robot needs besides [bytes], its
        wall time as if every robot ran to ``t_max`` [s], and its robot-ticks.

    Raises
    ------
    ValueError
        On ``n < 1``, a ``t_max`` that is not finite and > 0, or ``n_obstacles < 0``.

    Examples
    --------
    >>> b = estimate_batch(100, 40.0, "pid", "vfh", sim=SimParams(record_scans=False))
    >>> b.robot_ticks, format_bytes(b.bytes)
    (200000, '90.1 MiB')
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"estimate_batch: n must be an integer >= 1, got {n!r}")
    if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"estimate_batch: t_max must be finite and > 0 [s], got {t_max!r}")
    if (
        isinstance(n_obstacles, bool)
        or not isinstance(n_obstacles, (int, np.integer))
        or n_obstacles < 0
    ):
        raise ValueError(
            f"estimate_batch: n_obstacles must be an integer >= 0, got {n_obstacles!r}"
        )
    sim = sim or SimParams()
    lidar = lidar or LidarParams()
    n = int(n)
    ticks = math.ceil(t_max / sim.dt - 1e-9)  # as the simulator counts them
    every = sim.log_every
    rows = ticks + 1 if every == 1 else (ticks // every + 2 if every else 2)
    c_bytes = _log_bytes(controller, "controller")
    f_bytes = _log_bytes(avoidance, "filter")
    # A row per robot: the loop logs state 5, target 2, three commands 6 and the look-ahead
    # index 1, beside the memories.
    row = _FLOAT * 14 + c_bytes + f_bytes
    fixed = _lookup(ROBOT_BYTES, controller, "controller") + _lookup(
        ROBOT_BYTES, avoidance, "filter"
    )
    # The logs, the wall time of each tick, what each robot needs besides.
    total_bytes = rows * n * row + ticks * _FLOAT + n * fixed
    if sim.record_scans:
        scan_every = max(round(1.0 / (lidar.rate * sim.dt)), 1)
        # Kept as a list of scans, then stacked into one array: twice.
        total_bytes += 2 * (ticks // scan_every + 1) * n * lidar.n_rays * _FLOAT
    per_robot = (
        _lookup(ROBOT_TICK_SECONDS, controller, "controller")
        + _lookup(ROBOT_TICK_SECONDS, avoidance, "filter")
        + int(n_obstacles) * OBSTACLE_TICK_SECONDS
    )
    return Budget(
        bytes=int(total_bytes),
        seconds=ticks * (TICK_SECONDS + n * per_robot),
        robot_ticks=ticks * n,
    )


def total(budgets: Iterable[Budget], workers: int = 1) -> Budget:
    """The cost of batches run one after another on ``workers`` processes.

    Parameters
    ----------
    budgets : iterable of Budget
        One per batch.
    workers : int
        Processes running batches at once: the peak memory is that of the ``workers``
        largest batches together, the time is shared among them.

    Returns
    -------
    Budget
        The peak memory of the ``workers`` largest batches together [bytes], the summed wall
        time shared among the workers (no more of them than batches) [s], and the summed
        robot-ticks; all zero for no batches.

    Examples
    --------
    >>> total([Budget(3, 10.0, 5), Budget(5, 20.0, 5), Budget(4, 30.0, 5)], workers=2)
    Budget(bytes=9, seconds=30.0, robot_ticks=15)
    """
    items = list(budgets)
    if not items:
        return Budget(0, 0.0, 0)
    peak = sum(sorted((b.bytes for b in items), reverse=True)[: max(int(workers), 1)])
    return Budget(
        bytes=peak,
        seconds=sum(b.seconds for b in items) / max(min(int(workers), len(items)), 1),
        robot_ticks=sum(b.robot_ticks for b in items),
    )


def estimate_simulate(
    scenario: Any,
    controller: Any,
    avoidance: Any = None,
    *,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    n: int | None = None,
) -> Budget:
    """The cost of ``simulate(scenario, controller, avoidance, ...)``: one batch.

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        As :func:`toolbox.simulate.simulate` takes it.
    controller : Controller
        Its ``batch_size`` sets the batch, when the scenarios do not.
    avoidance : Filter, optional
        The identity filter when omitted.
    lidar, sim : optional
        As :func:`toolbox.simulate.simulate` takes them.
    n : int, optional
        Batch size when nothing else sets it.

    Returns
    -------
    Budget
        As :func:`estimate_batch` gives it for a batch of the largest of the number of
        scenarios, the controller's ``batch_size`` and ``n``, run to the longest of the
        scenarios' ``t_max``, with the most obstacles of any scenario.

    Examples
    --------
    >>> from toolbox.controllers import make_controller
    >>> from toolbox.world import load_scenario
    >>> b = estimate_simulate(load_scenario("open_field"), make_controller("pid"))
    >>> b.robot_ticks  # 30 s at 50 Hz
    1500
    """
    worlds = list(scenario) if isinstance(scenario, Sequence) else [scenario]
    size = max(len(worlds), getattr(controller, "batch_size", None) or 1, n or 1)
    return estimate_batch(
        size,
        max(float(w.t_max) for w in worlds),
        controller,
        "none" if avoidance is None else avoidance,
        lidar=lidar,
        sim=sim,
        n_obstacles=max(len(w.obstacles) for w in worlds),
    )


def memory_limit() -> int:
    """The default memory limit [bytes]: 4 GiB, or half the available memory if less.

    The available memory is the kernel's estimate (``MemAvailable``), within the
    control group's limit when there is one (a container's); 4 GiB when neither is known.

    Returns
    -------
    int
        The limit [bytes]: ``min(DEFAULT_MAX_BYTES, available_memory() // 2)``, or
        :data:`DEFAULT_MAX_BYTES` when the available memory is not known.

    Examples
    --------
    >>> 0 < memory_limit() <= 4 * 2**30
    True
    """
    available = available_memory()
    return DEFAULT_MAX_BYTES if available is None else min(DEFAULT_MAX_BYTES, available // 2)


def available_memory() -> int | None:
    """Memory this process could still take [bytes], or None when it cannot be told.

    The kernel's ``MemAvailable`` (or the free pages), within the control group's limit
    less its use when there is one (a container's).

    Returns
    -------
    int or None
        The smaller of the two that are known [bytes], >= 0; None when neither
        ``/proc/meminfo`` nor ``sysconf`` nor the control group tells it.

    Examples
    --------
    >>> m = available_memory()
    >>> m is None or m >= 0
    True
    """
    found: list[int] = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    try:  # cgroup v2: the container's limit, less what it uses
        cap = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if cap != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            found.append(max(int(cap) - used, 0))
    except (OSError, ValueError):
        pass
    return min(found) if found else None


def check_budget(
    budget: Budget,
    *,
    max_bytes: float | None = None,
    max_seconds: float | None = DEFAULT_MAX_SECONDS,
    what: str = "this run",
) -> None:
    """Refuse an estimate beyond the limits, quoting it.

    Parameters
    ----------
    budget : Budget
        The estimate.
    max_bytes : float, optional
        Memory limit [bytes]; :func:`memory_limit` when omitted; ``inf`` for none.
    max_seconds : float, optional
        Time limit [s]; None or ``inf`` for none.
    what : str
        The subject of the message.

    Raises
    ------
    BudgetError
        A ``ValueError``: ``"this run needs at most 1.8 PiB of logs and about 1.6e+05 years
        (...), more than the memory limit of 4.0 GiB and the time limit of about 2.0 h"``.
    """
    limit_bytes = memory_limit() if max_bytes is None else max_bytes
    over = []
    if budget.bytes > limit_bytes:
        over.append(f"the memory limit of {format_bytes(limit_bytes)}")
    if max_seconds is not None and budget.seconds > max_seconds:
        over.append(f"the time limit of {format_seconds(max_seconds)}")
    if over:
        raise BudgetError(f"{what} needs {budget}, more than {' and '.join(over)}")
