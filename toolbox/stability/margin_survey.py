"""Margins of many loops side by side: both computations, their extremes, and ``dt → 0``.

:func:`check_margins` computes one loop's margins by the sweep and by python-control;
:func:`worst_difference`, :func:`sensitivity_peak`, :func:`weakest_delay_margin` and
:func:`spurious_crossovers` summarise a set of loops; :func:`dt_convergence` follows a
controller's discrete margins as the sample time shrinks, and :func:`python_control_drift`
finds where python-control's phase margin strays furthest from the sweep's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import control

from toolbox.linear import Channel, loop_tf
from toolbox.params import ControllerParams, RobotParams
from toolbox.stability.margins import Margins, compare_margins, margins_control, margins_sweep

__all__ = [
    "MarginCheck",
    "check_margins",
    "dt_convergence",
    "python_control_drift",
    "sensitivity_peak",
    "spurious_crossovers",
    "weakest_delay_margin",
    "worst_difference",
]

#: The margins a convergence study follows.
_HEADLINE = ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s")


@dataclass(frozen=True)
class MarginCheck:
    """One loop's margins computed two ways.

    Attributes
    ----------
    sweep : Margins
        From the dense sweep (:func:`~toolbox.stability.margins.margins_sweep`).
    python_control : Margins
        From python-control (:func:`~toolbox.stability.margins.margins_control`).
    relative_difference : dict of str to float
        :func:`~toolbox.stability.margins.compare_margins` of the two.
    """

    sweep: Margins
    python_control: Margins
    relative_difference: dict[str, float]

    @property
    def warnings(self) -> tuple[str, ...]:
        """python-control's warnings, caught while it computed its margins."""
        return tuple(n for n in self.python_control.notes if n.startswith("python-control warned"))

    @property
    def exclusions(self) -> tuple[str, ...]:
        """python-control's phase crossovers left out of the gain margin (``|L| >= 1``)."""
        return tuple(n for n in self.python_control.notes if n.startswith("phase crossover"))

    def as_dict(self) -> dict[str, Any]:
        """The sweep's margins, python-control's beside them, and what python-control excluded.

        Returns
        -------
        dict
            The numbers, by their report names.
        """
        return {
            **self.sweep.as_dict(),
            "python_control": self.python_control.as_dict(),
            "relative_difference": self.relative_difference,
            "python_control_excluded_crossovers": [
                {"omega_rad_s": w, "abs_L": a} for w, a in self.python_control.excluded
            ],
            "python_control_warnings": len(self.warnings),
        }


def check_margins(loop: control.TransferFunction) -> MarginCheck:
    """A loop's margins by the sweep and by python-control, and how far they differ.

    Parameters
    ----------
    loop : control.TransferFunction
        SISO loop, continuous or discrete.

    Returns
    -------
    MarginCheck
        Both computations and their relative difference per margin.

    Examples
    --------
    >>> c = check_margins(control.tf([1.0], [1.0, 1.0, 0.0]))  # 1 / (s (s + 1))
    >>> round(c.sweep.phase_margin_deg, 3), c.relative_difference["phase_margin_deg"] < 1e-9
    (51.827, True)
    """
    sweep = margins_sweep(loop)
    pc = margins_control(loop)
    return MarginCheck(sweep, pc, compare_margins(sweep, pc))


def worst_difference(checks: Iterable[MarginCheck]) -> float:
    """The largest relative difference between the two computations over a set of loops.

    Parameters
    ----------
    checks : iterable of MarginCheck
        At least one.

    Returns
    -------
    float
        The largest ``relative_difference`` of any margin [-].

    Examples
    --------
    >>> worst_difference([check_margins(control.tf([1.0], [1.0, 1.0, 0.0]))]) < 1e-9
    True
    """
    values = [v for c in checks for v in c.relative_difference.values()]
    if not values:
        raise ValueError("checks must hold at least one MarginCheck")
    return max(values)


def sensitivity_peak(margins: Mapping[str, Margins]) -> tuple[str, float]:
    """The loop with the highest sensitivity peak, and the peak [dB].

    Parameters
    ----------
    margins : mapping of str to Margins
        By loop label; the first of equal peaks wins.

    Returns
    -------
    label : str
        The loop's label.
    peak_db : float
        :attr:`Margins.sensitivity_peak_db` of that loop.

    Examples
    --------
    >>> loops = {"a": margins_sweep(control.tf([1.0], [1.0, 1.0, 0.0])),
    ...          "b": margins_sweep(control.tf([4.0], [1.0, 1.0, 0.0]))}
    >>> sensitivity_peak(loops)[0]  # the larger gain, the less damped loop
    'b'
    """
    if not margins:
        raise ValueError("margins must not be empty")
    peaks = {label: m.sensitivity_peak_db for label, m in margins.items()}
    top = max(peaks, key=lambda k: peaks[k])
    return top, peaks[top]


def weakest_delay_margin(margins: Mapping[str, Margins]) -> tuple[str, float]:
    """The loop with the smallest delay margin, and that margin [s].

    Parameters
    ----------
    margins : mapping of str to Margins
        By loop label; the first of equal margins wins.

    Returns
    -------
    label : str
        The loop's label.
    delay_margin_s : float
        Its delay margin [s].

    Examples
    --------
    >>> loops = {"a": margins_sweep(control.tf([1.0], [1.0, 1.0, 0.0])),
    ...          "b": margins_sweep(control.tf([4.0], [1.0, 1.0, 0.0]))}
    >>> weakest_delay_margin(loops)[0]
    'b'
    """
    if not margins:
        raise ValueError("margins must not be empty")
    delays = {label: m.delay_margin_s for label, m in margins.items()}
    weakest = min(delays, key=lambda k: delays[k])
    return weakest, delays[weakest]


def spurious_crossovers(margins: Iterable[Margins]) -> dict[str, Any]:
    """What python-control's excluded phase crossovers (``|L| >= 1``) have in common.

    Parameters
    ----------
    margins : iterable of Margins
        From :func:`~toolbox.stability.margins.margins_control`.

    Returns
    -------
    dict
        ``count``; ``lowest_omega_rad_s`` and ``highest_omega_rad_s`` of the crossovers
        (``inf`` and 0 when there are none); ``smallest_abs_L`` (``inf`` when none).

    Examples
    --------
    >>> spurious_crossovers([margins_control(control.tf([1.0], [1.0, 1.0, 0.0]))])["count"]
    0
    """
    excluded = [x for m in margins for x in m.excluded]
    return {
        "count": len(excluded),
        "lowest_omega_rad_s": min((w for w, _ in excluded), default=math.inf),
        "highest_omega_rad_s": max((w for w, _ in excluded), default=0.0),
        "smallest_abs_L": min((a for _, a in excluded), default=math.inf),
    }


def dt_convergence(
    params: ControllerParams,
    channel: Channel,
    dts: Sequence[float],
    *,
    robot: RobotParams | None = None,
    mode: Literal["drive", "turn"] | None = None,
) -> dict[str, Any]:
    """A loop's discrete margins at each sample time beside its continuous ones.

    The sweep's margins (:func:`~toolbox.stability.margins.margins_sweep`) at every ``dt``,
    with python-control's phase margin beside them: its crossovers are roots of a polynomial
    with a multiple root at ``z = 1``, which loses digits as ``dt`` shrinks.

    Parameters
    ----------
    params : ControllerParams
        Gains.
    channel : {"linear", "angular"}
        Which loop.
    dts : sequence of float
        Sample times [s].
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    mode : {"drive", "turn"}, optional
        State machine mode (see :func:`toolbox.linear.loop_tf`).

    Returns
    -------
    dict
        ``continuous``: gain margin [dB], phase margin [deg], crossover [rad/s] and delay
        margin [s] of the continuous loop; ``discrete``: the same at each ``dt`` (keyed by
        ``dt``) and ``python_control_phase_margin_deg``.

    Examples
    --------
    >>> from toolbox.params import PIDParams
    >>> conv = dt_convergence(PIDParams(), "angular", [0.02, 0.01])
    >>> pm = [conv["discrete"][dt]["phase_margin_deg"] for dt in (0.02, 0.01)]
    >>> pm[0] < pm[1] < conv["continuous"]["phase_margin_deg"]  # the hold's lag shrinks
    True
    """
    if len(dts) == 0:
        raise ValueError("dts must hold at least one sample time")
    cont = margins_sweep(loop_tf(params, channel, robot, mode=mode))
    rows: dict[float, dict[str, float]] = {}
    for dt in dts:
        loop = loop_tf(params, channel, robot, dt, mode=mode)
        m = margins_sweep(loop)
        rows[dt] = {k: v for k, v in m.as_dict().items() if k in _HEADLINE}
        rows[dt]["python_control_phase_margin_deg"] = margins_control(loop).phase_margin_deg
    return {
        "continuous": {k: v for k, v in cont.as_dict().items() if k in _HEADLINE},
        "discrete": rows,
    }


def python_control_drift(convergence: Mapping[str, Mapping[str, Any]]) -> tuple[float, str, Any]:
    """Where python-control's phase margin strays furthest from the sweep's.

    Parameters
    ----------
    convergence : mapping of str to dict
        :func:`dt_convergence` results by channel (their ``discrete`` rows may be keyed by
        ``dt`` or by any label of it).

    Returns
    -------
    gap : float
        ``|PM_python-control - PM_sweep|`` [deg], the largest (the first of equal ones).
    channel : str
        The channel of that row.
    dt : key
        The ``discrete`` key of that row.

    Examples
    --------
    >>> rows = {"linear": {"discrete": {
    ...     0.1: {"phase_margin_deg": 40.0, "python_control_phase_margin_deg": 40.0},
    ...     0.01: {"phase_margin_deg": 45.0, "python_control_phase_margin_deg": 44.5}}}}
    >>> python_control_drift(rows)
    (0.5, 'linear', 0.01)
    """
    gaps = [
        (abs(r["python_control_phase_margin_deg"] - r["phase_margin_deg"]), ch, dt)
        for ch, c in convergence.items()
        for dt, r in c["discrete"].items()
    ]
    if not gaps:
        raise ValueError("convergence must hold at least one discrete row")
    return max(gaps, key=lambda t: t[0])
