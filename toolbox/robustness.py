"""Every filter against every sensor fault of SPEC §8 at several severities: the fault table.

:func:`fault_table` runs one controller with every filter that reads scans on the same worlds,
once healthy and once per (fault, severity), each combination one batch
(:func:`toolbox.compare.compare`); a row holds the outcome counts and the smallest clearance
over the worlds. :func:`format_fault_table` renders it as Markdown. Nothing here prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from toolbox.avoidance import FILTERS
from toolbox.compare import RESULT_OUTCOMES, compare
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams
from toolbox.world import Scenario

__all__ = [
    "FAULTS",
    "FaultRow",
    "FaultTable",
    "fault_numbers",
    "fault_setting",
    "fault_table",
    "format_fault_table",
    "worst_fault",
]

#: The faults of SPEC §8 and the severities the table tries, mildest first: shares of rays for
#: dropout, NaN and spurious returns; the time the scan freezes at [s] (earlier is worse: the
#: robot is blind for longer); scan periods of delay; the range noise σ [m] (SPEC: up to 0.5).
FAULTS: dict[str, tuple[float, ...]] = {
    "dropout": (0.1, 0.3, 0.5),
    "nan": (0.05, 0.2, 0.5),
    "spurious": (0.02, 0.1, 0.3),
    "frozen": (5.0, 2.0, 0.5),
    "delay": (1, 2, 3),
    "noise": (0.05, 0.2, 0.5),
}
_UNITS = {"dropout": "", "nan": "", "spurious": "", "frozen": " s", "delay": " periods"}


def fault_setting(
    fault: str, severity: float, lidar: LidarParams | None = None
) -> tuple[FaultParams, LidarParams]:
    """The fault and sensor parameters of one row of the table.

    Parameters
    ----------
    fault : str
        A key of :data:`FAULTS`, or ``"healthy"`` (severity ignored).
    severity : float
        The fault's severity (see :data:`FAULTS`).
    lidar : LidarParams, optional
        The sensor without noise; SPEC defaults when omitted.

    Returns
    -------
    faults : FaultParams
    lidar : LidarParams

    Raises
    ------
    ValueError
        On an unknown fault or a severity its parameters refuse.

    Examples
    --------
    >>> fault_setting("frozen", 2.0)[0].frozen_after, fault_setting("noise", 0.2)[1].noise_std
    (2.0, 0.2)
    """
    lidar = lidar or LidarParams()
    if fault == "healthy":
        return FaultParams(), lidar
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of healthy, {', '.join(FAULTS)}, got {fault!r}")
    if fault == "noise":
        return FaultParams(), replace(lidar, noise_std=float(severity))
    if fault == "frozen":
        return FaultParams(frozen_after=float(severity)), lidar
    if fault == "delay":
        if float(severity) != int(severity):
            raise ValueError(f"delay severity must be a whole number of periods, got {severity!r}")
        return FaultParams(delay=int(severity)), lidar
    share = float(severity)
    if fault == "dropout":
        return FaultParams(dropout=share), lidar
    if fault == "nan":
        return FaultParams(nan=share), lidar
    return FaultParams(spurious=share), lidar


@dataclass(frozen=True)
class FaultRow:
    """One (fault, severity, filter) cell of the table.

    Attributes
    ----------
    fault : str
        ``healthy`` or a key of :data:`FAULTS`.
    severity : float
        The fault's severity (0 for healthy).
    filter : str
        Registry name.
    counts : dict of str to int
        Runs per outcome (:data:`toolbox.compare.RESULT_OUTCOMES`).
    min_clearance_m : float
        Smallest gap between robot disc and obstacle over every run [m]; negative after a
        collision.
    """

    fault: str
    severity: float
    filter: str
    counts: dict[str, int]
    min_clearance_m: float

    @property
    def runs(self) -> int:
        """Number of runs in the cell."""
        return sum(self.counts.values())


@dataclass(frozen=True)
class FaultTable:
    """The fault table: one controller, every filter, every fault at every severity.

    Attributes
    ----------
    controller : str
        Registry name of the controller.
    filters : tuple of str
        The filters, in table order.
    worlds : tuple of str
        The worlds every cell ran.
    rows : tuple of FaultRow
        Healthy first, then fault by fault, severity by severity, filter by filter.
    """

    controller: str
    filters: tuple[str, ...]
    worlds: tuple[str, ...]
    rows: tuple[FaultRow, ...]

    def numbers(self) -> dict[str, Any]:
        """The table as nested numbers: ``{fault: {severity: {filter: {...}}}}``.

        Returns
        -------
        dict
            For each cell its outcome counts and smallest clearance [m], for ``numbers.json``.
        """
        out: dict[str, Any] = {}
        for r in self.rows:
            cell = {**r.counts, "min_clearance_m": r.min_clearance_m}
            out.setdefault(r.fault, {}).setdefault(f"{r.severity:g}", {})[r.filter] = cell
        return out

    def collisions(self, filter_name: str) -> int:
        """Collisions of one filter summed over every fault and severity (healthy included).

        Parameters
        ----------
        filter_name : str
            A filter of the table.

        Returns
        -------
        int
            The number of runs that ended in a collision.
        """
        return sum(r.counts["collision"] for r in self.rows if r.filter == filter_name)


def fault_table(
    worlds: Sequence[Scenario],
    controller: str = "pid",
    filters: Sequence[str] | None = None,
    *,
    faults: Mapping[str, Sequence[float]] | None = None,
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
    healthy: bool = True,
) -> FaultTable:
    """Run the fault table: every filter that reads scans under every fault and severity.

    Parameters
    ----------
    worlds : sequence of Scenario
        The worlds of every cell (one batch per cell; each robot's faults are seeded by its
        world's seed).
    controller : str
        Registry name of the controller.
    filters : sequence of str, optional
        Registry names; every registered filter but ``none`` (which reads no scan) when
        omitted.
    faults : mapping of str to sequence of float, optional
        Faults and severities; :data:`FAULTS` when omitted.
    robot, lidar, sim : optional
        As for :func:`toolbox.compare.compare`.
    progress : callable, optional
        Called with ``1`` after each (fault, severity, filter) cell.
    workers : int
        Processes, as for :func:`toolbox.compare.compare`.
    healthy : bool
        Run the healthy row first (default); off for a table of extra faults beside one
        that has it.

    Returns
    -------
    FaultTable
        Outcome counts and smallest clearance of every (fault, severity, filter) cell.

    Examples
    --------
    >>> from toolbox.world import load_scenario
    >>> t = fault_table([load_scenario("single_obstacle")], filters=["qp"], faults={"nan": [0.2]})
    >>> [(r.fault, r.severity, r.counts["collision"]) for r in t.rows]
    [('healthy', 0.0, 0), ('nan', 0.2, 0)]
    """
    names = [f for f in FILTERS if f != "none"] if filters is None else list(filters)
    settings = [("healthy", 0.0)] * healthy + [
        (kind, float(sev))
        for kind, sevs in (FAULTS if faults is None else faults).items()
        for sev in sevs
    ]
    rows = []
    for kind, severity in settings:
        fp, lp = fault_setting(kind, severity, lidar)
        comp = compare(
            worlds,
            [controller],
            names,
            robot=robot,
            lidar=lp,
            sim=sim,
            faults=fp,
            keep_results=False,
            progress=progress,
            workers=workers,
        )
        for f in names:
            m = comp.metrics[(controller, f)]
            counts = {o: int(np.sum(m["outcome"] == o)) for o in RESULT_OUTCOMES}
            rows.append(FaultRow(kind, severity, f, counts, float(np.min(m["min_clearance_m"]))))
    return FaultTable(controller, tuple(names), tuple(w.name for w in worlds), tuple(rows))


def format_fault_table(numbers: Mapping[str, Any], filters: Sequence[str]) -> str:
    """The fault table as Markdown: a row per (fault, severity), a cell per filter.

    A cell reads the ``goal/collision/stalled/timeout/diverged`` counts and the smallest
    clearance in cm. It is rendered from :meth:`FaultTable.numbers` (as a report stores
    them), so the text is what the numbers say.

    Parameters
    ----------
    numbers : mapping
        ``{fault: {severity: {filter: {outcome: count, "min_clearance_m": m}}}}``.
    filters : sequence of str
        The filters, in column order.

    Returns
    -------
    str

    Examples
    --------
    >>> cell = {"goal": 3, "collision": 0, "stalled": 1, "timeout": 0, "diverged": 0,
    ...         "min_clearance_m": 0.042}
    >>> print(format_fault_table({"nan": {"0.2": {"qp": cell}}}, ["qp"]), end="")
    | fault | severity | qp |
    |---|---|---|
    | nan | 0.2 | 3/0/1/0/0, 4.2 |
    """
    order = ("goal", "collision", "stalled", "timeout", "diverged")
    header = ["fault", "severity", *filters]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    # Rows in the order of FAULTS (healthy first), whatever order the mapping has (a
    # numbers.json sorts its keys).
    known = ["healthy", *FAULTS]
    kinds = sorted(numbers, key=lambda k: known.index(k) if k in known else len(known))
    for kind in kinds:
        by_severity = numbers[kind]
        rank = [f"{float(v):g}" for v in FAULTS.get(kind, ())]
        severities = sorted(by_severity, key=lambda v: rank.index(v) if v in rank else len(rank))
        for severity in severities:
            cells = by_severity[severity]
            unit = _UNITS.get(kind, " m")
            if kind == "delay" and float(severity) == 1:
                unit = " period"
            sev = "—" if kind == "healthy" else f"{severity}{unit}"
            out = [kind, sev]
            for f in filters:
                c = cells[f]
                gap = c["min_clearance_m"]
                gap_text = "∞" if gap in ("inf", math.inf) else f"{100 * float(gap):.1f}"
                out.append("/".join(str(c[o]) for o in order) + f", {gap_text}")
            lines.append("| " + " | ".join(out) + " |")
    return "\n".join(lines) + "\n"


def fault_numbers(
    table: FaultTable,
    seeds: Sequence[int],
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    qp: Any = None,
) -> dict[str, Any]:
    """A fault table's numbers with the settings a report quotes beside them.

    Parameters
    ----------
    table : FaultTable
        From :func:`fault_table`.
    seeds : sequence of int
        The seeds of its worlds.
    lidar : LidarParams, optional
        The sensor the runs used (its ``range_min`` and scan rate); SPEC defaults when omitted.
    sim : SimParams, optional
        The runs' simulator settings (the scan age that stops the robot); SPEC defaults.
    qp : QPParams, optional
        The ``qp`` filter's parameters (held scans, noise margin); its defaults when omitted.

    Returns
    -------
    dict
        ``controller``, ``filters``, ``worlds``, ``seeds`` (first and last),
        ``runs_per_filter``, ``table`` (:meth:`FaultTable.numbers`), ``collisions`` per
        filter, ``spurious_range_m``, ``range_min_m``, ``max_scan_age_s``,
        ``stale_delay_periods`` (the delay in scan periods that is stale) and ``qp``:
        ``held_scans``, ``noise_margin`` and ``min_clearance_m`` (its smallest clearance over
        every cell, ``inf`` when the table has no ``qp``).

    Raises
    ------
    ValueError
        When ``seeds`` does not give one seed per world of the table.
    """
    from toolbox.params import QPParams

    if len(seeds) != len(table.worlds):
        raise ValueError(
            f"fault_numbers: seeds has {len(seeds)} seeds; allowed: one per world "
            f"({len(table.worlds)})"
        )
    lidar, sim, q = lidar or LidarParams(), sim or SimParams(), qp or QPParams()
    cells = table.numbers()
    qp_cells = [by_filter["qp"] for by_sev in cells.values() for by_filter in by_sev.values()]
    return {
        "controller": table.controller,
        "filters": list(table.filters),
        "worlds": len(table.worlds),
        "seeds": [seeds[0], seeds[-1]],
        "runs_per_filter": len(table.worlds) * sum(len(v) for v in cells.values()),
        "table": cells,
        "collisions": {f: table.collisions(f) for f in table.filters},
        "spurious_range_m": FaultParams().spurious_range,
        "range_min_m": lidar.range_min,
        "max_scan_age_s": sim.max_scan_age,
        "stale_delay_periods": math.ceil(sim.max_scan_age * lidar.rate),
        "qp": {
            "held_scans": q.held_scans,
            "noise_margin": q.noise_margin,
            "min_clearance_m": min(c["min_clearance_m"] for c in qp_cells)
            if "qp" in table.filters
            else math.inf,
        },
    }


def worst_fault(numbers: Mapping[str, Any], filter_name: str) -> tuple[str, str]:
    """The fault and severity under which a filter collided most (the first such cell).

    Parameters
    ----------
    numbers : mapping
        :meth:`FaultTable.numbers`: ``{fault: {severity: {filter: {...}}}}``.
    filter_name : str
        A filter of the table.

    Returns
    -------
    tuple of str
        The fault and the severity (as its key), of the faulted cells (``healthy`` left out),
        in the table's order.

    Raises
    ------
    ValueError
        When the table has no faulted cell of ``filter_name``.

    Examples
    --------
    >>> t = {"healthy": {"0": {"pf": {"collision": 9}}},
    ...      "nan": {"0.05": {"pf": {"collision": 1}}, "0.2": {"pf": {"collision": 3}}}}
    >>> worst_fault(t, "pf")
    ('nan', '0.2')
    """
    cells = [
        (kind, sev)
        for kind in numbers
        if kind != "healthy"
        for sev in numbers[kind]
        if filter_name in numbers[kind][sev]
    ]
    if not cells:
        raise ValueError(f"worst_fault: filter_name={filter_name!r} has no faulted cell")
    return max(cells, key=lambda ks: int(numbers[ks[0]][ks[1]][filter_name]["collision"]))
