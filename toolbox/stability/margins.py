"""Classical margins of a loop, two ways: python-control's polynomial method and a dense sweep.

:func:`margins_control` calls python-control's ``stability_margins`` and handles its known
trouble with discrete integrators; :func:`margins_sweep` evaluates the loop on a dense grid and
refines every crossing; :func:`compare_margins` sets the two side by side.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Margins",
    "compare_margins",
    "margins_control",
    "margins_control_default",
    "margins_sweep",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Margins:
    """Classical margins of a loop ``L`` (unity negative feedback).

    Attributes
    ----------
    gain_margin_db : float
        ``-20 log10 |L|`` at the phase crossover with ``|L| < 1`` nearest instability: the
        factor by which the loop gain may grow [dB]; ``inf`` when the phase never crosses
        -180° below unit gain. Crossings where ``|L| > 1`` (the ``ω → 0`` limit of loops with
        two integrators) bound a gain *decrease* and are not this margin.
    phase_margin_deg : float
        ``180° + ∠L`` at the gain crossover (the smallest over several) [deg].
    crossover_rad_s : float
        Gain crossover frequency ``|L(jω)| = 1`` [rad/s] of the phase margin.
    phase_crossover_rad_s : float
        Frequency of the gain margin [rad/s]; ``inf`` when there is none.
    delay_margin_s : float
        Smallest pure delay that destabilises the loop, ``PM / ω_c`` (radians over rad/s) [s],
        minimised over the gain crossovers; for a discrete loop a delay of
        ``delay_margin_s / dt`` samples.
    stability_margin : float
        ``min |1 + L|`` over the frequencies examined (``1 / ‖S‖∞``); NaN-free: ``inf`` when
        not computed.
    method : str
        ``"python-control"`` or ``"sweep"``.
    notes : tuple of str
        What was excluded or caught on the way.
    excluded : tuple of (float, float)
        Phase crossovers ``(ω [rad/s], |L|)`` left out of the gain margin because ``|L| >= 1``.
    """

    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_margin_s: float
    stability_margin: float
    method: str
    notes: tuple[str, ...] = ()
    excluded: tuple[tuple[float, float], ...] = ()

    @property
    def sensitivity_peak_db(self) -> float:
        """Peak of the sensitivity, ``‖S‖∞ = 1 / stability_margin``, in decibels [dB]."""
        return -20.0 * math.log10(self.stability_margin)

    def as_dict(self) -> dict[str, float]:
        """The numbers, by their report names.

        Returns
        -------
        dict of str to float
            Gain [dB] and phase [deg] margins, the crossovers [rad/s], the delay margin [s]
            and the stability margin.
        """
        return {
            "gain_margin_db": self.gain_margin_db,
            "phase_margin_deg": self.phase_margin_deg,
            "crossover_rad_s": self.crossover_rad_s,
            "phase_crossover_rad_s": self.phase_crossover_rad_s,
            "delay_margin_s": self.delay_margin_s,
            "stability_margin": self.stability_margin,
        }


def _check_siso(loop: Any) -> control.TransferFunction:
    if not isinstance(loop, control.TransferFunction) or loop.ninputs != 1 or loop.noutputs != 1:
        raise ValueError(f"loop must be a SISO control.TransferFunction, got {type(loop).__name__}")
    return loop


def _response(loop: control.TransferFunction, omega: Array) -> NDArray[np.complex128]:
    """``L(jω)`` or ``L(e^{jω dt})`` from the loop's own polynomials."""
    num, den = loop.num[0][0], loop.den[0][0]
    x = 1j * omega if loop.isctime() else np.exp(1j * omega * loop.dt)
    return np.asarray(np.polyval(num, x) / np.polyval(den, x))


def _select(
    w180: Array,
    h180: NDArray[np.complex128],
    wc: Array,
    hc: NDArray[np.complex128],
) -> tuple[float, float, float, float, float]:
    """GM [dB], PM [deg], ω_c, ω_pc, delay margin from crossings and the loop's values there."""
    below = np.abs(h180) < 1.0
    if np.any(below):
        i = int(np.argmax(np.where(below, np.abs(h180), -1.0)))
        gm_db = float(-20.0 * np.log10(np.abs(h180[i])))
        w_pc = float(w180[i])
    else:
        gm_db, w_pc = math.inf, math.inf
    if wc.size == 0:
        return gm_db, math.inf, math.inf, w_pc, math.inf
    pm = np.degrees(np.angle(hc)) + 180.0
    pm = np.where(pm > 180.0, pm - 360.0, pm)
    j = int(np.argmin(pm))
    delay = np.where(pm > 0, np.radians(pm) / wc, 0.0)
    return gm_db, float(pm[j]), float(wc[j]), w_pc, float(np.min(delay))


def margins_control(loop: control.TransferFunction) -> Margins:
    """Margins by python-control's ``stability_margins`` (its polynomial method).

    Known trouble, handled: for discrete loops with poles at ``z = 1`` (integrators) the
    polynomial root finder returns scattered copies of the multiple root near ``z = 1``, i.e.
    spurious phase crossovers at ``ω ≈ 0`` where ``|L|`` is huge (and evaluating ``L`` at
    ``z = 1`` divides by zero); the ``"best"`` method instead falls back to a coarse
    interpolated frequency response with a warning. Here the polynomial method is asked for
    every crossing (``returnall``), warnings are caught and recorded in ``notes``, and only
    phase crossovers with ``|L| < 1`` define the gain margin, as in :func:`margins_sweep`.

    Parameters
    ----------
    loop : control.TransferFunction
        SISO loop transfer function, continuous or discrete.

    Returns
    -------
    Margins
        Gain, phase and delay margins with their crossovers, and what was excluded.

    Examples
    --------
    >>> m = margins_control(control.tf([1.0], [1.0, 1.0, 0.0]))  # 1 / (s (s + 1))
    >>> round(m.phase_margin_deg, 3), m.gain_margin_db
    (51.827, inf)
    """
    loop = _check_siso(loop)
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        _, _, sm, w180, wc, _ = control.stability_margins(loop, returnall=True, method="poly")
    for w in caught:
        notes.append(f"python-control warned: {w.category.__name__}: {str(w.message)[:120]}")
    w180 = np.asarray(w180, dtype=float).reshape(-1)
    wc = np.asarray(wc, dtype=float).reshape(-1)
    h180 = _response(loop, w180) if w180.size else np.zeros(0, complex)
    hc = _response(loop, wc) if wc.size else np.zeros(0, complex)
    with np.errstate(all="ignore"):
        dropped = ~(np.abs(h180) < 1.0)
    for w, h in zip(w180[dropped], h180[dropped], strict=True):
        notes.append(
            f"phase crossover at {w:.4g} rad/s with |L| = {abs(h):.3g} >= 1 excluded from the "
            "gain margin"
        )
    gm_db, pm_deg, w_c, w_pc, delay = _select(w180, h180, wc, hc)
    sm_arr = np.asarray(sm, dtype=float).reshape(-1)
    s_margin = float(np.min(sm_arr)) if sm_arr.size else math.inf
    excluded = tuple(
        (float(w), float(abs(h))) for w, h in zip(w180[dropped], h180[dropped], strict=True)
    )
    return Margins(
        gm_db, pm_deg, w_c, w_pc, delay, s_margin, "python-control", tuple(notes), excluded
    )


def margins_sweep(
    loop: control.TransferFunction,
    *,
    omega_min: float = 1e-3,
    omega_max: float | None = None,
    points: int = 20001,
) -> Margins:
    """Margins from a dense logarithmic frequency sweep, crossings refined by Brent's method.

    The loop is evaluated on ``points`` frequencies from ``omega_min`` to ``omega_max``
    (for a discrete loop up to the Nyquist frequency ``π/dt``, included: there ``L`` is real,
    a phase crossover if negative). Every sign change of ``log|L|`` (gain crossover) and of
    ``Im L`` with ``Re L < 0`` (phase crossover) is refined to machine precision.

    Parameters
    ----------
    loop : control.TransferFunction
        SISO loop, continuous or discrete.
    omega_min, omega_max : float
        Sweep range [rad/s]. ``omega_max`` defaults to 1e3 for a continuous loop and to the
        Nyquist frequency ``π/dt`` for a discrete one (where a discrete loop's phase crossover
        sits at small dt), and is capped at ``π/dt``.
    points : int
        Number of frequencies.

    Returns
    -------
    Margins
        Gain, phase and delay margins with their crossovers, and what was excluded.

    Examples
    --------
    >>> m = margins_sweep(control.tf([1.0], [1.0, 1.0, 0.0]))
    >>> round(m.phase_margin_deg, 3), round(m.crossover_rad_s, 4)  # ω_c² = (√5 - 1)/2
    (51.827, 0.7862)
    """
    from scipy.optimize import brentq

    loop = _check_siso(loop)
    if omega_max is None:
        omega_max = 1e3 if loop.isctime() else math.pi / loop.dt
    if not (0 < omega_min < omega_max and math.isfinite(omega_max)):
        raise ValueError(
            f"omega_min and omega_max must satisfy 0 < omega_min < omega_max < inf, got "
            f"{omega_min!r}, {omega_max!r}"
        )
    if isinstance(points, bool) or not isinstance(points, int) or points < 16:
        raise ValueError(f"points must be an integer >= 16, got {points!r}")
    top = omega_max if loop.isctime() else min(omega_max, math.pi / loop.dt)
    w = np.geomspace(omega_min, top, points)
    h = _response(loop, w)

    def logmag(x: float) -> float:
        return float(np.log(np.abs(_response(loop, np.array([x]))[0])))

    def imag(x: float) -> float:
        return float(_response(loop, np.array([x]))[0].imag)

    lm = np.log(np.abs(h))
    idx = np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    wc = np.array([brentq(logmag, w[i], w[i + 1], xtol=1e-14, rtol=1e-14) for i in idx])
    im = h.imag
    idx = np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (im[:-1] != 0))
    w180 = [brentq(imag, w[i], w[i + 1], xtol=1e-14, rtol=1e-14) for i in idx]
    if not loop.isctime() and top == math.pi / loop.dt:
        w180.append(top)  # z = -1: L is real there
    w180_arr = np.asarray(w180, dtype=float)
    h180 = _response(loop, w180_arr) if w180_arr.size else np.zeros(0, complex)
    keep = h180.real < 0
    w180_arr, h180 = w180_arr[keep], h180[keep]
    hc = _response(loop, wc) if wc.size else np.zeros(0, complex)
    gm_db, pm_deg, w_c, w_pc, delay = _select(w180_arr, h180, wc, hc)
    s_margin = float(np.min(np.abs(1.0 + h)))
    notes = (f"{points} frequencies from {omega_min:g} to {top:.6g} rad/s",)
    return Margins(gm_db, pm_deg, w_c, w_pc, delay, s_margin, "sweep", notes)


def compare_margins(a: Margins, b: Margins) -> dict[str, float]:
    """Relative differences ``|a - b| / max(|a|, |b|)`` of each margin (0 when both infinite).

    Parameters
    ----------
    a, b : Margins
        The two computations of one loop's margins.

    Returns
    -------
    dict of str to float
        By margin name (gain, phase, crossover, delay); ``inf`` when one is infinite and the
        other not.

    Examples
    --------
    >>> m = margins_sweep(control.tf([1.0], [1.0, 1.0, 0.0]))
    >>> compare_margins(m, m)["phase_margin_deg"]
    0.0
    """
    out = {}
    da, db = a.as_dict(), b.as_dict()
    for key in ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s"):
        x, y = da[key], db[key]
        if math.isinf(x) or math.isinf(y):
            out[key] = 0.0 if x == y else math.inf
        else:
            scale = max(abs(x), abs(y))
            out[key] = 0.0 if scale == 0 else abs(x - y) / scale
    return out


def margins_control_default(loop: control.TransferFunction) -> dict[str, Any]:
    """python-control's ``stability_margins`` called as a user would, with its warnings.

    For the record of its behaviour on discrete loops: the default ``method="best"`` falls
    back to an interpolated frequency response (and warns) when it expects the polynomial
    method to be inaccurate, which it does for loops with poles at ``z = 1``.

    Parameters
    ----------
    loop : control.TransferFunction
        SISO loop.

    Returns
    -------
    dict
        ``gain_margin_db``, ``phase_margin_deg``, ``phase_crossover_rad_s``,
        ``crossover_rad_s`` as returned (``inf`` where python-control gives none) and
        ``warnings`` (count).

    Examples
    --------
    >>> margins_control_default(control.tf([1.0], [1.0, 1.0, 0.0]))["warnings"]
    0
    """
    loop = _check_siso(loop)
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)

    def num(x: Any) -> float:
        v = float(x)
        return math.inf if not math.isfinite(v) else v

    g = num(gm)
    return {
        "gain_margin_db": 20.0 * math.log10(g) if 0 < g < math.inf else math.inf,
        "phase_margin_deg": num(pm),
        "phase_crossover_rad_s": num(wpc),
        "crossover_rad_s": num(wgc),
        "warnings": len(caught),
    }
