"""Stability maps, the coupled approach phase, margins, robustness and nonlinear validation.

Every loop comes from :mod:`toolbox.linear`, so from the CasADi model. The maps classify gain
points with closed-form tests on characteristic-polynomial coefficients, vectorised over the
grid: Routh-Hurwitz in continuous time (:func:`hurwitz_stable`), the Schur-Cohn-Jury reduction
in discrete time (:func:`schur_stable`); batched eigenvalues of stacked companion matrices
(:func:`polynomial_roots`) cross-check them. The unstable share of a gain box is integrated
line by line: along one gain the stability boundary is located by bisection, so each line's
unstable length is exact to rounding, and the outer grid is refined until the estimate holds
three significant digits (:func:`box_fraction`).

Examples
--------
>>> hurwitz_stable(np.array([[1.0, 2.0, 1.0], [1.0, -1.0, 2.0]]))
array([ True, False])
>>> schur_stable(np.array([[1.0, -0.5], [1.0, 1.5]]))
array([ True, False])
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.linear import (
    CHANNELS,
    Channel,
    approach_model,
    closed_loop_polynomial,
    pid_polynomials,
    plant_polynomials,
)
from toolbox.params import RobotParams, check_dt

__all__ = [
    "AT_GOAL",
    "CLASSES",
    "COUNTERFACTUAL",
    "DRAG_RANGE",
    "EXPLANATIONS",
    "K_ACT_RANGE",
    "LABELS",
    "VALIDATED",
    "ApproachResult",
    "FractionEstimate",
    "FrequencyData",
    "Locus",
    "Margins",
    "Prediction",
    "RunClasses",
    "Slice",
    "StabilityMap",
    "Validation",
    "approach_equilibrium",
    "approach_map",
    "box_fraction",
    "classify_runs",
    "compare_margins",
    "frequency_data",
    "hurwitz_stable",
    "margins_control",
    "margins_control_default",
    "margins_sweep",
    "parameter_loci",
    "pid_characteristic",
    "pid_map",
    "pid_measure",
    "pid_slices",
    "pid_stable",
    "polynomial_roots",
    "predict",
    "robustness_map",
    "sample_gain_points",
    "schur_stable",
    "stability_measure",
    "standard_scenario",
    "validate",
    "validation_box",
    "validation_params",
]

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Closed-form tests on polynomial coefficients, batched
# --------------------------------------------------------------------------------------------


def _coefficients(coeffs: ArrayLike, who: str = "coeffs") -> Array:
    c = np.asarray(coeffs, dtype=float)
    if c.ndim < 1 or c.shape[-1] < 1:
        raise ValueError(f"{who} must have at least one coefficient on its last axis")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{who} must be finite")
    if np.any(c[..., 0] == 0):
        raise ValueError(f"{who}: the leading coefficient must be nonzero (strip leading zeros)")
    return c


def hurwitz_stable(coeffs: ArrayLike) -> NDArray[np.bool_]:
    """Routh-Hurwitz test of whether all roots lie in the open left half-plane.

    Parameters
    ----------
    coeffs : array_like, shape (..., n + 1)
        Polynomial coefficients, highest power first, nonzero leading coefficient.

    Returns
    -------
    ndarray of bool, shape (...)
        True where every root has a negative real part. A zero in the first column of the
        Routh array (a root on the imaginary axis or a degenerate table) counts as not stable.

    Examples
    --------
    >>> hurwitz_stable([1.0, 5.1, 4.0, 0.25])  # s³ + 5.1 s² + 4 s + 0.25
    array(True)
    """
    c = _coefficients(coeffs)
    c = c / c[..., :1]
    n = c.shape[-1] - 1
    shape = c.shape[:-1]
    width = n // 2 + 1
    prev = np.zeros((*shape, width))
    cur = np.zeros((*shape, width))
    prev[..., : c[..., 0::2].shape[-1]] = c[..., 0::2]
    cur[..., : c[..., 1::2].shape[-1]] = c[..., 1::2]
    ok = np.ones(shape, dtype=bool)
    for k in range(1, n + 1):
        pivot = cur[..., 0]
        ok &= pivot > 0
        if k == n:
            break
        safe = np.where(pivot > 0, pivot, 1.0)[..., None]
        nxt = np.zeros_like(cur)
        nxt[..., :-1] = (cur[..., :1] * prev[..., 1:] - prev[..., :1] * cur[..., 1:]) / safe
        prev, cur = cur, nxt
    return np.asarray(ok)


def schur_stable(coeffs: ArrayLike) -> NDArray[np.bool_]:
    """Schur-Cohn-Jury test of whether all roots lie strictly inside the unit circle.

    The reduction ``p ← (p - k p*)/z`` with ``k = a_n/a_0`` (``p*`` the reversed polynomial)
    keeps the roots inside the circle exactly when ``|k| < 1``; stable iff every reflection
    coefficient satisfies it.

    Parameters
    ----------
    coeffs : array_like, shape (..., n + 1)
        Coefficients, highest power first, nonzero leading coefficient.

    Returns
    -------
    ndarray of bool, shape (...)

    Examples
    --------
    >>> schur_stable([1.0, -1.9, 0.95])  # roots 0.95 ± 0.22j, |z| = 0.975
    array(True)
    """
    c = _coefficients(coeffs).copy()
    ok = np.ones(c.shape[:-1], dtype=bool)
    while c.shape[-1] > 1:
        lead = c[..., :1]
        k = c[..., -1:] / lead
        ok &= np.abs(k[..., 0]) < 1.0
        k = np.where(np.abs(k) < 1.0, k, 0.0)  # keep the recursion finite where already failed
        c = (c - k * c[..., ::-1])[..., :-1]
        c = c / np.where(c[..., :1] == 0, 1.0, c[..., :1])
    return np.asarray(ok)


def polynomial_roots(coeffs: ArrayLike) -> NDArray[np.complex128]:
    """Roots of a stack of polynomials, as eigenvalues of stacked companion matrices.

    Parameters
    ----------
    coeffs : array_like, shape (..., n + 1)
        Coefficients, highest power first, nonzero leading coefficient, ``n >= 1``.

    Returns
    -------
    ndarray of complex, shape (..., n)

    Examples
    --------
    >>> np.sort_complex(polynomial_roots([1.0, 3.0, 2.0]))
    array([-2.+0.j, -1.+0.j])
    """
    c = _coefficients(coeffs)
    n = c.shape[-1] - 1
    if n < 1:
        raise ValueError("coeffs must describe a polynomial of degree >= 1")
    comp = np.zeros((*c.shape[:-1], n, n))
    comp[..., 0, :] = -c[..., 1:] / c[..., :1]
    if n > 1:
        comp[..., np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(comp).astype(complex)


def stability_measure(coeffs: ArrayLike, dt: float | None = None) -> Array:
    """Spectral abscissa [1/s]: the slowest mode's decay rate, negative when stable.

    Continuous: ``max Re(root)``. Discrete: ``ln(max |root|) / dt``, the same quantity for
    the sampled loop (a root ``z = e^{λ dt}`` has ``Re λ = ln|z| / dt``).

    Examples
    --------
    >>> stability_measure([1.0, 3.0, 2.0])
    array(-1.)
    """
    r = polynomial_roots(coeffs)
    if dt is None:
        return np.asarray(np.max(r.real, axis=-1))
    h = check_dt(dt)
    with np.errstate(divide="ignore"):
        return np.asarray(np.log(np.max(np.abs(r), axis=-1)) / h)


# --------------------------------------------------------------------------------------------
# PID-form loops (P, PID, pure pursuit and state machine channels) over gain arrays
# --------------------------------------------------------------------------------------------


@lru_cache(maxsize=32)
def _plant(channel: Channel, robot: RobotParams, dt: float | None) -> tuple[Array, Array]:
    num, den = plant_polynomials(channel, robot.k_act, robot.beta_lin, robot.beta_ang, dt=dt)
    num.setflags(write=False)
    den.setflags(write=False)
    return num, den


def pid_characteristic(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    integral: bool = True,
) -> Array:
    """Characteristic polynomials of a channel's loop under PID-form gains.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together (P: ``ki = kd = 0``).
    dt : float, optional
        Sample time [s]: the discrete loop as implemented; continuous when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    integral : bool
        With the integrator; False gives the reduced loop of ``Ki = 0``.

    Returns
    -------
    ndarray, shape (..., n + 1)
        ``den_C den_P + num_C num_P``, highest power first.

    Examples
    --------
    >>> pid_characteristic("linear", 0.8, 0.05, 0.15).round(6)  # s³ + (5.1 + 5 Kd) s² + ...
    array([1.  , 5.85, 4.  , 0.25])
    """
    robot = robot or RobotParams()
    h = None if dt is None else check_dt(dt)
    num_p, den_p = _plant(channel, robot, h)
    num_c, den_c = pid_polynomials(kp, ki, kd, dt=h, integral=integral)
    return closed_loop_polynomial(num_c, den_c, num_p, den_p)


def _leading_nonzero(c: Array) -> Array:
    """Drop leading coefficients that are exactly zero everywhere in the stack."""
    while c.shape[-1] > 1 and np.all(c[..., 0] == 0):
        c = c[..., 1:]
    return c


def pid_stable(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
) -> NDArray[np.bool_]:
    """Stability of a channel's loop, point by point; ``Ki = 0`` is the reduced loop.

    A zero integral gain removes the integrator from the controller; it is not a pole at the
    origin cancelled by a zero (which would read as marginally stable everywhere).

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    robot : RobotParams, optional
        Model parameters.

    Returns
    -------
    ndarray of bool

    Examples
    --------
    >>> pid_stable("linear", [0.1, 0.8], [1.0, 0.0], [0.0, 0.15])  # Ki > Kp (k + β + k Kd)
    array([False,  True])
    """
    kp, ki, kd = np.broadcast_arrays(*(np.asarray(g, dtype=float) for g in (kp, ki, kd)))
    test = hurwitz_stable if dt is None else schur_stable
    full = _leading_nonzero(pid_characteristic(channel, kp, ki, kd, dt=dt, robot=robot))
    reduced = _leading_nonzero(
        pid_characteristic(channel, kp, ki, kd, dt=dt, robot=robot, integral=False)
    )
    return np.asarray(np.where(ki == 0.0, test(reduced), test(full)))


# --------------------------------------------------------------------------------------------
# Share of a gain box, integrated line by line
# --------------------------------------------------------------------------------------------

Indicator = Callable[[dict[str, Array]], NDArray[np.bool_]]


@dataclass(frozen=True)
class FractionEstimate:
    """Share of a box's volume where an indicator holds, with its error estimate.

    Attributes
    ----------
    value : float
        The estimate on the finest grid.
    error : float
        ``|value - value on the grid half as fine|``, a conservative estimate of the error
        (the midpoint rule's error falls about fourfold per halving).
    outer : int
        Midpoints per outer axis of the finest grid.
    line_points : int
        Points per line before the boundary is bisected.
    line : str
        The axis along which the boundary is located exactly.
    converged : bool
        Whether ``error`` is below half a unit of the third significant digit.
    history : tuple of (int, float)
        ``(outer, value)`` of every refinement.
    """

    value: float
    error: float
    outer: int
    line_points: int
    line: str
    converged: bool
    history: tuple[tuple[int, float], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """Numbers for a report."""
        return {
            "value": self.value,
            "error_estimate": self.error,
            "outer_midpoints_per_axis": self.outer,
            "line_points": self.line_points,
            "line_axis": self.line,
            "converged_3_digits": self.converged,
        }


def _three_digits(value: float, error: float) -> bool:
    if value == 0.0:
        return error == 0.0
    return error < 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - 2)


def _check_box(box: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    out = {}
    for name, (lo, hi) in box.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise ValueError(f"box[{name!r}] must be a finite interval lo < hi, got {(lo, hi)!r}")
        out[name] = (float(lo), float(hi))
    if not out:
        raise ValueError("box must name at least one axis")
    return out


def _line_lengths(
    indicator: Indicator,
    flat: dict[str, Array],
    line: str,
    t: Array,
    bisections: int,
) -> tuple[Array, int]:
    """Length along ``line`` where the indicator holds, for each line (other axes ``flat``)."""
    n_lines = next(iter(flat.values())).size
    m = t.size
    pts = {a: np.repeat(v[:, None], m, axis=1) for a, v in flat.items()}
    pts[line] = np.broadcast_to(t, (n_lines, m)).copy()
    flags = np.asarray(indicator(pts), dtype=bool).reshape(n_lines, m)
    left, right = flags[:, :-1], flags[:, 1:]
    length = np.sum(left & right, axis=1) * (t[1] - t[0])
    li, sj = np.nonzero(left != right)
    if li.size:
        a_t, b_t = t[sj].copy(), t[sj + 1].copy()
        left_flag = left[li, sj]
        others = {a: v[li] for a, v in flat.items()}
        for _ in range(bisections):
            mid = 0.5 * (a_t + b_t)
            same = np.asarray(indicator({**others, line: mid}), dtype=bool) == left_flag
            a_t = np.where(same, mid, a_t)
            b_t = np.where(same, b_t, mid)
        cross = 0.5 * (a_t + b_t)
        part = np.where(left_flag, cross - t[sj], t[sj + 1] - cross)
        np.add.at(length, li, part)
    return np.asarray(length), int(li.size)


def _line_fraction(
    indicator: Indicator,
    box: dict[str, tuple[float, float]],
    line: str,
    outer: int,
    line_points: int,
    bisections: int,
    chunk: int = 1 << 15,
) -> float:
    axes = [a for a in box if a != line]
    grids = []
    for a in axes:
        lo, hi = box[a]
        grids.append(lo + (np.arange(outer) + 0.5) * (hi - lo) / outer)
    mesh = np.meshgrid(*grids, indexing="ij")
    flat = {a: g.reshape(-1) for a, g in zip(axes, mesh, strict=True)}
    n_lines = next(iter(flat.values())).size
    lo, hi = box[line]
    t = np.linspace(lo, hi, line_points)
    total = 0.0
    flips = 0
    for start in range(0, n_lines, chunk):
        part = {a: v[start : start + chunk] for a, v in flat.items()}
        lengths, crossings = _line_lengths(indicator, part, line, t, bisections)
        total += float(np.sum(lengths))
        flips += crossings
    value = total / n_lines / (hi - lo)
    if flips == 0 and 0.0 < value < 1.0:
        # Every line is wholly in or out: the boundary runs along the line axis and the
        # estimate would be a plain count of grid cells (quantised, with a meaningless
        # error estimate). Refuse rather than report it.
        raise ValueError(
            f"line={line!r}: no line crosses the boundary; choose the axis along which the "
            "indicator changes"
        )
    return value


def box_fraction(
    indicator: Indicator,
    box: Mapping[str, tuple[float, float]],
    *,
    line: str,
    outer: int = 16,
    line_points: int = 17,
    max_points: int = 2**18,
    bisections: int = 40,
) -> FractionEstimate:
    """Share of a box's volume where ``indicator`` holds, to three significant digits.

    Along the ``line`` axis, the indicator is evaluated at ``line_points`` points and every
    change of value is bisected ``bisections`` times, so each line's share is exact up to
    features narrower than the line spacing. Over the other axes the lines sit at the
    midpoints of a regular grid, refined twofold until two successive estimates agree to half
    a unit of the third significant digit, or the grid would exceed ``max_points`` lines.

    Parameters
    ----------
    indicator : callable
        ``indicator({axis: array}) -> bool array`` of the same shape.
    box : mapping of str to (float, float)
        The axes and their ranges.
    line : str
        The axis along which boundaries are bisected.
    outer, line_points : int
        Starting resolution.
    max_points : int
        Largest number of lines (outer grid points) tried.
    bisections : int
        Bisection steps per boundary crossing.

    Returns
    -------
    FractionEstimate

    Examples
    --------
    >>> est = box_fraction(lambda p: p["y"] > p["x"] ** 2, {"x": (0, 1), "y": (0, 1)}, line="y")
    >>> round(est.value, 4), est.converged  # 1 - 1/3
    (0.6667, True)
    """
    b = _check_box(box)
    if line not in b:
        raise ValueError(f"line must be one of the box axes {', '.join(b)}, got {line!r}")
    if len(b) == 1:
        lo, hi = b[line]
        t = np.linspace(lo, hi, line_points * 64)
        lengths, _ = _line_lengths(indicator, {"_": np.zeros(1)}, line, t, bisections)
        v = float(lengths[0]) / (hi - lo)
        return FractionEstimate(v, 0.0, 1, line_points * 64, line, True, ((1, v),))
    history: list[tuple[int, float]] = []
    n, m = outer, line_points
    prev = _line_fraction(indicator, b, line, n, m, bisections)
    history.append((n, prev))
    while True:
        n = 2 * n
        cur = _line_fraction(indicator, b, line, n, m, bisections)
        history.append((n, cur))
        err = abs(cur - prev)
        # At least three grids: two coarse grids can both miss a thin region and agree on 0.
        done = len(history) >= 3 and _three_digits(cur, err)
        if done or (2 * n) ** (len(b) - 1) > max_points:
            return FractionEstimate(cur, err, n, m, line, done, tuple(history))
        prev = cur


# --------------------------------------------------------------------------------------------
# The coupled approach phase
# --------------------------------------------------------------------------------------------

#: Distance at which laws that depend on ``d`` in the scaled coordinates are evaluated when
#: asked for the limit at the goal [m]; the scaled model is smooth in ``d``, so this is
#: ``d → 0`` to rounding (the test checks it against a distance a hundred times smaller).
AT_GOAL = 1e-9


@dataclass(frozen=True)
class ApproachResult:
    """Approach equilibria ``(s*, 0, 0)`` of the scaled model and their stability.

    Attributes
    ----------
    law : str
        The approach law (:data:`toolbox.linear.APPROACH_LAWS`).
    exists : ndarray of bool, shape (...)
        Whether a real approach rate exists: ``ṡ = c2 s² + c1 s + c0 = 0`` has a real root
        ``s* > 0``. None when the distance loop is underdamped: the robot overshoots the goal.
    s : ndarray, shape (...)
        The approach rate ``s* = v/d`` [1/s]: the smaller root, the slow mode that a generic
        approach follows (0 where none exists).
    eigenvalues : ndarray of complex, shape (..., 3)
        Of the Jacobian at the equilibrium [1/s] (0 where none exists).
    stable : ndarray of bool, shape (...)
        Equilibrium exists and all eigenvalues have negative real parts (Routh-Hurwitz on the
        Jacobian's characteristic polynomial).
    jacobian : ndarray, shape (..., 3, 3)
        ``∂(ṡ, α̇, ω̇)/∂(s, α, ω)`` at the equilibrium.
    """

    law: str
    exists: NDArray[np.bool_]
    s: Array
    eigenvalues: NDArray[np.complex128]
    stable: NDArray[np.bool_]
    jacobian: Array

    @property
    def unstable(self) -> NDArray[np.bool_]:
        """An equilibrium exists but is unstable (the heading loop loses to the closing rate)."""
        return np.asarray(self.exists & ~self.stable)


def _mapped(fun: Any, args: Sequence[Array]) -> Array:
    """Evaluate a CasADi function on columns: every arg is (k_i, N); returns (rows, cols·N)."""
    n = args[0].shape[1]
    return np.asarray(fun.map(n)(*args))


def approach_equilibrium(
    law: str,
    gains: Mapping[str, ArrayLike],
    robot: RobotParams | None = None,
    distance: float | None = None,
    *,
    parameters: ArrayLike | None = None,
) -> ApproachResult:
    """Find the approach equilibrium of a near-goal law over arrays of gains, and classify it.

    In ``s = v/d`` the closed loop near the goal is ``ż = F(z)``, ``z = (s, α, ω)``. With the
    heading aligned (``α = ω = 0``), ``ṡ`` is quadratic in ``s``; its coefficients are read off
    the CasADi model at ``s = 0, 1, 2`` (and checked at ``s = 3``). For P control it is
    ``s² - (k + β) s + k Kp_lin``, so an equilibrium exists iff ``(k + β)² >= 4 k Kp_lin``.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The approach law.
    gains : mapping of str to array_like
        The law's gains by name (``approach_model(law).gain_names``), broadcast together.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    distance : float, optional
        Distance to the goal [m] at which to evaluate laws whose scaled model depends on it
        (pure pursuit with curvature steering); the limit at the goal when omitted. The other
        laws do not depend on it.
    parameters : array_like, shape (..., 3), optional
        Model parameters ``[k_act, β_lin, β_ang]`` per point, broadcast with the gains (for
        robustness maps); ``robot``'s when omitted.

    Returns
    -------
    ApproachResult

    Examples
    --------
    >>> r = approach_equilibrium("sm_drive", {"k_drive_lin": 0.8, "k_drive_ang": 1.0})
    >>> bool(r.exists), round(float(r.s), 4), np.sort(r.eigenvalues.real).round(4)
    (True, 0.9681, array([-4.1167, -3.1639, -0.0153]))
    """
    model = approach_model(law)
    names = model.gain_names
    missing = [n for n in names if n not in gains]
    extra = [n for n in gains if n not in names]
    if missing or extra:
        raise ValueError(
            f"gains for law {law!r} must be exactly {', '.join(names)}; "
            f"got {', '.join(gains) or 'none'}"
        )
    robot = robot or RobotParams()
    pm = np.asarray(robot.model_parameters if parameters is None else parameters, dtype=float)
    if pm.shape[-1:] != (3,) or not np.all(np.isfinite(pm)) or np.any(pm[..., 0] <= 0):
        raise ValueError(
            "parameters must be finite [k_act, beta_lin, beta_ang] rows with k_act > 0, "
            f"got shape {pm.shape}"
        )
    arrays = np.broadcast_arrays(
        *(np.asarray(gains[n], dtype=float) for n in names), pm[..., 0], pm[..., 1], pm[..., 2]
    )
    pcols = arrays[-3:]
    arrays = arrays[:-3]
    for n, a in zip(names, arrays, strict=True):
        if not np.all(np.isfinite(a) & (a > 0)):
            bad = a[~(np.isfinite(a) & (a > 0))].reshape(-1)[0]
            raise ValueError(f"gains[{n!r}] must be finite and > 0, got {float(bad)!r}")
    shape = arrays[0].shape
    g = np.stack([a.reshape(-1) for a in arrays])
    n = g.shape[1]
    if distance is None:
        d_eval = AT_GOAL
    else:
        if not (math.isfinite(distance) and distance > 0):
            raise ValueError(f"distance must be finite and > 0 [m], got {distance!r}")
        d_eval = float(distance)
    p = np.stack([c.reshape(-1) for c in pcols])
    d = np.full((1, n), d_eval)
    # ṡ at α = ω = 0 for s = 0, 1, 2, 3: a quadratic in s (the model is affine in v).
    f = []
    for s_val in (0.0, 1.0, 2.0, 3.0):
        z = np.zeros((3, n))
        z[0] = s_val
        out = _mapped(model.rhs, [z, g, p, d])
        if s_val == 0.0 and not np.allclose(out[1:], 0.0, atol=1e-12):
            raise ValueError(f"law {law!r}: α = ω = 0 is not an equilibrium of the heading")
        f.append(out[0])
    c0 = f[0]
    c2 = 0.5 * (f[2] - 2.0 * f[1] + f[0])
    c1 = f[1] - f[0] - c2
    resid = f[3] - (9.0 * c2 + 3.0 * c1 + c0)
    if not np.allclose(resid, 0.0, atol=1e-9 * (1.0 + np.max(np.abs(f[3])))):
        raise ValueError(f"law {law!r}: ṡ is not quadratic in s at α = 0")
    disc = c1**2 - 4.0 * c2 * c0
    exists = (disc >= 0.0) & (c0 * c2 > 0) & (c1 * c2 < 0)
    root = np.sqrt(np.where(exists, disc, 0.0))
    # The smaller positive root, in the form without cancellation: 2 c0 / (-c1 + √disc).
    s_star = np.where(exists, 2.0 * c0 / np.where(exists, -c1 + root, 1.0), 0.0)
    z = np.zeros((3, n))
    z[0] = s_star
    jac = _mapped(model.jacobian, [z, g, p, d]).reshape(3, n, 3).transpose(1, 0, 2)
    jac = np.where(exists[:, None, None], jac, 0.0)
    tr = np.trace(jac, axis1=1, axis2=2)
    minors = (
        jac[:, 0, 0] * jac[:, 1, 1]
        - jac[:, 0, 1] * jac[:, 1, 0]
        + jac[:, 0, 0] * jac[:, 2, 2]
        - jac[:, 0, 2] * jac[:, 2, 0]
        + jac[:, 1, 1] * jac[:, 2, 2]
        - jac[:, 1, 2] * jac[:, 2, 1]
    )
    det = np.linalg.det(jac)
    charpoly = np.stack([np.ones(n), -tr, minors, -det], axis=1)
    stable = exists & hurwitz_stable(charpoly)
    eig = np.linalg.eigvals(jac)
    return ApproachResult(
        law=law,
        exists=exists.reshape(shape),
        s=s_star.reshape(shape),
        eigenvalues=eig.reshape(*shape, 3).astype(complex),
        stable=stable.reshape(shape),
        jacobian=jac.reshape(*shape, 3, 3),
    )


# --------------------------------------------------------------------------------------------
# Margins, two ways
# --------------------------------------------------------------------------------------------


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

    def as_dict(self) -> dict[str, float]:
        """The numbers, by their report names."""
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


# --------------------------------------------------------------------------------------------
# Nonlinear validation
# --------------------------------------------------------------------------------------------

#: Validated controllers: name -> (parameter class, steering or None).
VALIDATED = ("p", "pid", "pp_seed", "pp_curvature", "sm")
#: Classes of a run and of a prediction.
CLASSES = ("converged", "overshooting", "oscillating", "diverged")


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


def validation_box(controller: str) -> dict[str, tuple[float, float]]:
    """The gain box a controller is validated over: SPEC's ranges from the parameter classes.

    The state machine has no SPEC gain range (its gains are fixed); it is validated over its
    one ranged parameter, the switching threshold ``tol``, from 0.05 rad (0 is excluded).

    Examples
    --------
    >>> validation_box("pp_seed")
    {'lookahead': (0.1, 2.0), 'kp': (0.1, 3.0)}
    """
    from toolbox.params import (
        PIDParams,
        PParams,
        PurePursuitParams,
        StateMachineParams,
        gain_box,
    )

    if controller == "p":
        return gain_box(PParams)
    if controller == "pid":
        return gain_box(PIDParams)
    if controller in ("pp_seed", "pp_curvature"):
        return gain_box(PurePursuitParams)
    if controller == "sm":
        lo, hi = gain_box(StateMachineParams, "tol")["tol"]
        return {"tol": (max(lo, 0.05), hi)}
    raise ValueError(f"controller must be one of {', '.join(VALIDATED)}, got {controller!r}")


def validation_params(controller: str, points: Mapping[str, ArrayLike]) -> list[Any]:
    """One parameter set per point (defaults for every field not in ``points``).

    Examples
    --------
    >>> validation_params("pp_curvature", {"lookahead": [1.0], "kp": [0.5]})[0].steering
    'curvature'
    """
    from toolbox.params import PIDParams, PParams, PurePursuitParams, StateMachineParams

    cols = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in points.items()}
    n = next(iter(cols.values())).size
    rows = [{k: float(v[i]) for k, v in cols.items()} for i in range(n)]
    if controller == "p":
        return [PParams(**r) for r in rows]
    if controller == "pid":
        return [PIDParams(**r) for r in rows]
    if controller in ("pp_seed", "pp_curvature"):
        steering = controller.split("_", 1)[1]
        return [PurePursuitParams(**r, steering=steering) for r in rows]  # type: ignore[arg-type]
    if controller == "sm":
        return [StateMachineParams(**r) for r in rows]
    raise ValueError(f"controller must be one of {', '.join(VALIDATED)}, got {controller!r}")


def _linear_step_overshoot(
    kp: Array, ki: Array, kd: Array, d0: float, ticks: int, dt: float, robot: RobotParams
) -> Array:
    """How far the linear distance loop passes the goal after a step of ``d0`` [m].

    The loop exactly as implemented, without clamps: the PID of the code (derivative zero on
    the first tick, forward-Euler integral, no anti-windup) on the RK4-sampled plant, from
    rest. Unstable loops return ``inf``.
    """
    num_p, den_p = _plant("linear", robot, dt)
    b1, b0 = num_p[-2], num_p[-1]
    a1, a2 = den_p[1], den_p[2]
    n = kp.size
    y1 = np.zeros(n)  # y_{k-1}
    y2 = np.zeros(n)  # y_{k-2}
    u1 = np.zeros(n)
    u2 = np.zeros(n)
    integral = np.zeros(n)
    prev = np.full(n, d0)
    peak = np.zeros(n)
    with np.errstate(all="ignore"):
        for _ in range(ticks):
            y = -a1 * y1 - a2 * y2 + b1 * u1 + b0 * u2
            e = d0 - y
            u = kp * e + ki * integral + kd * (e - prev) / dt
            integral = integral + dt * e
            prev = e
            peak = np.maximum(peak, -e)
            y2, y1, u2, u1 = y1, y, u1, u
    return np.where(np.isfinite(peak), peak, np.inf)


@dataclass(frozen=True)
class Prediction:
    """The linear analysis' expectation for gain points of one controller.

    Attributes
    ----------
    cls : ndarray of str
        One of :data:`CLASSES` per point.
    stable : ndarray of bool
        Both decoupled channel loops stable as implemented (discrete, dt).
    linear_overshoot_m : ndarray
        How far the linear distance loop passes the goal after the standard step [m].
    approach_exists, approach_stable : ndarray of bool
        The coupled approach equilibrium (controllers with an approach law; True for PID).
    heading_eigenvalue : ndarray
        Largest real part of the approach Jacobian's eigenvalues [1/s] (0 where none).
    """

    cls: NDArray[np.str_]
    stable: NDArray[np.bool_]
    linear_overshoot_m: Array
    approach_exists: NDArray[np.bool_]
    approach_stable: NDArray[np.bool_]
    heading_eigenvalue: Array


def _channel_gain_arrays(
    controller: str, points: Mapping[str, Array]
) -> tuple[tuple[Array, Array, Array], tuple[Array, Array, Array]]:
    """PID-form gains ``(Kp, Ki, Kd)`` of the linear and angular channels per point."""
    from toolbox.params import StateMachineParams

    first = next(iter(points.values()))
    zero = np.zeros_like(first)
    if controller == "p":
        return (points["kp_lin"], zero, zero), (points["kp_ang"], zero, zero)
    if controller == "pid":
        return (
            (points["kp_lin"], points["ki_lin"], points["kd_lin"]),
            (points["kp_ang"], points["ki_ang"], points["kd_ang"]),
        )
    if controller in ("pp_seed", "pp_curvature"):
        lin = (points["kp"] / 2.0, zero, zero)  # (11) inside L_d
        if controller == "pp_seed":
            return lin, (2.0 / points["lookahead"], zero, zero)
        # Curvature steering at the edge of the near-goal region, d = L_d: gain Kp.
        return lin, (points["kp"], zero, zero)
    if controller == "sm":
        sm = StateMachineParams()
        return (zero + sm.k_drive_lin, zero, zero), (zero + sm.k_drive_ang, zero, zero)
    raise ValueError(f"controller must be one of {', '.join(VALIDATED)}, got {controller!r}")


def predict(
    controller: str,
    points: Mapping[str, ArrayLike],
    *,
    robot: RobotParams | None = None,
    dt: float = 0.02,
    d0: float = 3.0,
    tolerance: float | None = None,
    horizon: float = 60.0,
) -> Prediction:
    """What the linear analysis predicts for the standard run at each gain point.

    In order: ``diverged`` when a decoupled channel loop is unstable as implemented;
    ``overshooting`` when the linear distance loop passes the goal by more than ``tolerance``
    after the step of ``d0``; ``oscillating`` when the approach equilibrium exists but is
    unstable (the heading loop loses to the closing rate, so the robot cannot settle on the
    goal); ``converged`` otherwise.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        Which controller.
    points : mapping of str to array_like
        Gains by name (see :func:`validation_box`), broadcast together.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float
        Sample time [s].
    d0 : float
        Initial distance [m].
    tolerance : float, optional
        Overshoot that counts [m]; SPEC's goal tolerance when omitted.
    horizon : float
        Length of the linear step response [s].

    Returns
    -------
    Prediction

    Examples
    --------
    >>> predict("p", {"kp_lin": [0.8, 4.0, 0.8], "kp_ang": [2.5, 2.5, 0.6]}).cls
    array(['converged', 'overshooting', 'oscillating'], dtype='<U12')
    """
    robot = robot or RobotParams()
    eps = robot.goal_tolerance if tolerance is None else float(tolerance)
    h = check_dt(dt)
    cols = {k: np.asarray(v, dtype=float) for k, v in points.items()}
    arrays = np.broadcast_arrays(*cols.values())
    cols = {k: a.reshape(-1) for k, a in zip(cols, arrays, strict=True)}
    lin, ang = _channel_gain_arrays(controller, cols)
    stable = pid_stable("linear", *lin, dt=h, robot=robot) & pid_stable(
        "angular", *ang, dt=h, robot=robot
    )
    over = _linear_step_overshoot(*lin, d0, round(horizon / h), h, robot)
    n = over.size
    exists = np.ones(n, dtype=bool)
    ok = np.ones(n, dtype=bool)
    lam = np.zeros(n)
    if controller != "pid":
        if controller == "sm":
            from toolbox.params import StateMachineParams

            sm = StateMachineParams()
            law, gains = "sm_drive", {"k_drive_lin": sm.k_drive_lin, "k_drive_ang": sm.k_drive_ang}
            res = approach_equilibrium(law, gains, robot)
            exists = np.broadcast_to(res.exists, (n,)).copy()
            ok = np.broadcast_to(res.stable, (n,)).copy()
            lam = np.broadcast_to(np.max(res.eigenvalues.real, axis=-1), (n,)).copy()
        else:
            law = "p" if controller == "p" else controller
            names = approach_model(law).gain_names
            res = approach_equilibrium(law, {k: cols[k] for k in names}, robot)
            exists, ok = res.exists, res.stable
            lam = np.max(res.eigenvalues.real, axis=-1)
    cls = np.where(
        ~stable,
        "diverged",
        np.where(over > eps, "overshooting", np.where(exists & ~ok, "oscillating", "converged")),
    ).astype("<U12")
    return Prediction(cls, stable, over, exists, exists & ok, lam)


def sample_gain_points(
    controller: str,
    n_spread: int,
    n_boundary: int,
    rng: np.random.Generator,
    *,
    candidates: int = 4096,
    step: float = 0.025,
    robot: RobotParams | None = None,
) -> tuple[dict[str, Array], NDArray[np.bool_]]:
    """Gain points spread over the box and concentrated near the predicted boundaries.

    ``n_spread`` points of a scrambled Sobol sequence cover the box; ``n_boundary`` more are
    drawn from Sobol candidates whose predicted class changes within ``step`` of the box's
    range along some axis (a boundary of :func:`predict` passes nearby).

    Parameters
    ----------
    controller : str
        See :func:`predict`.
    n_spread, n_boundary : int
        Numbers of points.
    rng : numpy.random.Generator
        Scrambling and selection.
    candidates : int
        Candidates searched for boundary points.
    step : float
        Neighbourhood, as a share of each axis' range.
    robot : RobotParams, optional
        Model parameters.

    Returns
    -------
    points : dict of str to ndarray, shape (n_spread + n_boundary,)
    near_boundary : ndarray of bool
        Which points were chosen near a boundary.

    Examples
    --------
    >>> pts, near = sample_gain_points("p", 8, 8, np.random.default_rng(0))
    >>> len(pts["kp_lin"]), int(near.sum())
    (16, 8)
    """
    from scipy.stats import qmc

    box = validation_box(controller)
    names = list(box)
    lo = np.array([box[k][0] for k in names])
    hi = np.array([box[k][1] for k in names])
    sobol = qmc.Sobol(len(names), scramble=True, rng=rng)
    spread = lo + sobol.random(n_spread) * (hi - lo)
    cand = lo + sobol.random(candidates) * (hi - lo)
    near = np.zeros(candidates, dtype=bool)
    if n_boundary:
        base = predict(controller, dict(zip(names, cand.T, strict=True)), robot=robot).cls
        for j in range(len(names)):
            for sign in (-1.0, 1.0):
                moved = cand.copy()
                moved[:, j] = np.clip(moved[:, j] + sign * step * (hi[j] - lo[j]), lo[j], hi[j])
                other = predict(controller, dict(zip(names, moved.T, strict=True)), robot=robot)
                near |= other.cls != base
    pool = np.flatnonzero(near)
    take = rng.permutation(pool)[:n_boundary] if pool.size else np.zeros(0, dtype=int)
    pts = np.concatenate([spread, cand[take]])
    flags = np.concatenate([np.zeros(n_spread, dtype=bool), np.ones(take.size, dtype=bool)])
    return {k: pts[:, i] for i, k in enumerate(names)}, flags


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


@dataclass(frozen=True)
class Validation:
    """Nonlinear validation of one controller over its gain box.

    Attributes
    ----------
    controller : str
        Which controller.
    points : dict of str to ndarray
        The gain points.
    near_boundary : ndarray of bool
        Points chosen near a predicted boundary.
    prediction : Prediction
        The linear expectation.
    runs : RunClasses
        The nonlinear outcome.
    explanation : ndarray of str
        Why a disagreeing point disagrees (empty where the two agree).
    seconds : float
        Wall time of the batch simulation [s] (not part of the numbers).
    """

    controller: str
    points: dict[str, Array]
    near_boundary: NDArray[np.bool_]
    prediction: Prediction
    runs: RunClasses
    explanation: NDArray[np.str_]
    seconds: float = 0.0

    @property
    def agree(self) -> NDArray[np.bool_]:
        """Prediction and nonlinear class coincide."""
        return np.asarray(self.prediction.cls == self.runs.cls)

    @property
    def agreement(self) -> float:
        """Share of points where they coincide."""
        return float(np.mean(self.agree))


#: Explanations of disagreements: key -> text. The first four are established by re-running
#: the disagreeing points with one nonlinearity removed; the others by the evidence named.
EXPLANATIONS = {
    "saturation": "the command clamps (v_max on the speed, ω_max on the turn rate): without "
    "them the run behaves as predicted",
    "initial_heading": "the large initial heading error (60°, outside the small-angle "
    "linearisation): started facing the goal the run behaves as predicted",
    "saturation_and_initial_heading": "the clamps and the initial heading error together: "
    "only without both does the run behave as predicted",
    "anti_windup": "the anti-windup clamp of the integral: without it the run behaves as predicted",
    "anti_windup_limit": "the integral sat on its anti-windup limit for part of the run, so "
    "the residual speed at the goal and the overshoot stay smaller than the unclamped linear "
    "loop's",
    "unsigned_integral": "the PID integrates the distance d >= 0, which never changes sign: "
    "the integral only grows (up to the anti-windup limit) and leaves a speed Ki ∫d dt > 0 at "
    "the goal, so the robot cannot stop there and circles it; the linear channel's signed error "
    "would unwind it",
    "u_turn": "the predicted overshoot happens, but where the linear loop would reverse, the "
    "robot only drives forward (v = Kp d >= 0): it must turn around, and the turn ends in an "
    "orbit or a spiral around the goal",
    "saturated_arrival": "the speed clamp makes the robot arrive at v_max instead of "
    "decelerating from rest as the linear step response does, so it passes the goal where the "
    "linear loop would not",
    "heading_spiral": "the heading error grows near the goal, as predicted (at least twice "
    "its value at 0.5 m), but settles at a finite offset (the coupling v sin(α)/d saturates "
    "in α), so the robot spirals into the goal instead of circling it",
    "slow_heading_instability": "the heading loop loses to the closing rate, as predicted, "
    "but the heading error grows so slowly from its small value on arrival that the robot "
    "is at the goal before it matters",
    "returned_after_heading_loss": "the heading loop loses at the goal, as predicted, and "
    "throws the robot past it, but the robot came back and stayed within 5 cm over the final "
    "10 s of the run",
    "small_overshoot": "the overshoot lies within half a tolerance of the 5 cm that separates "
    "converged from overshooting",
    "unexplained": "none of the above re-runs or rules explains it",
}


#: Explanations established by re-running the points with that nonlinearity removed.
COUNTERFACTUAL = ("saturation", "initial_heading", "saturation_and_initial_heading", "anti_windup")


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
    from toolbox.params import PIDParams, SimParams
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
    name = controller.split("_", 1)[0]
    result = simulate(scenario, make_controller(name, list(params)), robot=run_robot, sim=sim)
    limit = params[0].integral_limit if isinstance(params[0], PIDParams) else None
    return classify_runs(result, tolerance=tolerance, robot=robot, integral_limit=limit)


def validate(
    controller: str,
    *,
    n_spread: int = 128,
    n_boundary: int = 128,
    seed: int = 0,
    robot: RobotParams | None = None,
    t_max: float = 90.0,
    tolerance: float | None = None,
) -> Validation:
    """Simulate a controller at many gain points in one batch and compare with the prediction.

    Every point runs the full nonlinear loop of :func:`toolbox.simulate.simulate` (clamps,
    anti-windup, the controllers' own code) from :func:`standard_scenario`; the simulator's
    goal tolerance is 1 µm and its stall detection off so that nothing ends a run early, and
    the classes use SPEC's goal tolerance (5 cm) as the distance that counts.

    Each disagreement is explained by re-running the disagreeing points, again in one batch
    each, with one nonlinearity removed: without the command clamps, started facing the goal,
    both, and (PID) without the anti-windup clamp; the first re-run whose class matches the
    prediction names the cause. What no re-run explains is checked against the rules of
    :data:`EXPLANATIONS` on its diagnostics, and otherwise reported as unexplained.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        Which controller.
    n_spread, n_boundary : int
        Points spread over the box and near predicted boundaries (powers of two keep the
        Sobol sequence balanced). The state machine's prediction is the same everywhere, so
        all its points are spread.
    seed : int
        Seed of the point generator.
    robot : RobotParams, optional
        Robot; SPEC defaults when omitted.
    t_max : float
        Length of each run [s].
    tolerance : float, optional
        Distance that counts [m]; SPEC's goal tolerance when omitted.

    Returns
    -------
    Validation

    Examples
    --------
    >>> v = validate("sm", n_spread=4, n_boundary=4, t_max=20.0)
    >>> v.agree.size, v.agreement
    (8, 1.0)
    """
    import dataclasses
    import time

    robot = robot or RobotParams()
    eps = robot.goal_tolerance if tolerance is None else float(tolerance)
    rng = np.random.default_rng(seed)
    if controller == "sm":
        n_spread, n_boundary = n_spread + n_boundary, 0
    points, near = sample_gain_points(controller, n_spread, n_boundary, rng, robot=robot)
    pred = predict(controller, points, robot=robot, tolerance=eps)
    params = validation_params(controller, points)
    t0 = time.perf_counter()
    runs = _run_classes(controller, params, robot, t_max=t_max, tolerance=eps)
    explanation = np.full(pred.cls.size, "", dtype="<U32")
    todo = np.flatnonzero(pred.cls != runs.cls)
    free = dataclasses.replace(robot, v_max=1e3, omega_max=1e3)
    trials: list[tuple[str, RobotParams, bool, bool]] = [
        ("saturation", free, False, False),
        ("initial_heading", robot, True, False),
        ("saturation_and_initial_heading", free, True, False),
    ]
    if controller == "pid":
        trials.append(("anti_windup", robot, False, True))
    for key, trial_robot, aligned, no_windup in trials:
        if todo.size == 0:
            break
        sub = [params[i] for i in todo]
        if no_windup:
            sub = [dataclasses.replace(p, integral_limit=1e9) for p in sub]
        again = _run_classes(
            controller, sub, trial_robot, t_max=t_max, tolerance=eps, aligned=aligned
        )
        hit = again.cls == pred.cls[todo]
        explanation[todo[hit]] = key
        todo = todo[~hit]
    for i in todo:
        p, o = pred.cls[i], runs.cls[i]
        # Passed the goal at all (1 mm is far above the simulator's 1 µm goal tolerance).
        passed = runs.passed_m[i] > 1e-3
        if controller == "pid" and o == "oscillating" and runs.final_integral[i] > 0:
            explanation[i] = "unsigned_integral"
        elif p == "overshooting" and o == "converged" and runs.integral_clamped[i] > 0.05:
            explanation[i] = "anti_windup_limit"
        elif p == "overshooting" and o in ("oscillating", "diverged") and passed:
            explanation[i] = "u_turn"
        elif p == "converged" and o != "converged" and passed and runs.saturated_v[i] > 0.02:
            explanation[i] = "saturated_arrival"
        elif p == "oscillating" and o == "converged":
            grew = runs.near_goal_heading_rad[i] > max(2.0 * runs.arrival_heading_rad[i], 0.1)
            explanation[i] = "heading_spiral" if grew else "slow_heading_instability"
        elif p == "oscillating" and o == "overshooting":
            explanation[i] = "returned_after_heading_loss"
        elif {p, o} <= {"converged", "overshooting"} and (
            abs(pred.linear_overshoot_m[i] - eps) < 0.5 * eps
            or abs(runs.passed_m[i] - eps) < 0.5 * eps
        ):
            explanation[i] = "small_overshoot"
        else:
            explanation[i] = "unexplained"
    seconds = time.perf_counter() - t0
    return Validation(controller, points, near, pred, runs, explanation, seconds)


# --------------------------------------------------------------------------------------------
# Maps, slices, robustness and parameter root loci: data for the figures
# --------------------------------------------------------------------------------------------


def pid_measure(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    parameters: ArrayLike | None = None,
) -> Array:
    """Spectral abscissa [1/s] of a channel's loop (:func:`stability_measure`), ``Ki = 0`` reduced.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    robot : RobotParams, optional
        Model parameters.
    parameters : array_like, shape (..., 3), optional
        Model parameters ``[k_act, β_lin, β_ang]`` per point instead of ``robot``'s.

    Returns
    -------
    ndarray
        Negative where stable.

    Examples
    --------
    >>> round(float(pid_measure("angular", 2.5, 0.0, 0.0)), 4)  # s² + 5.1 s + 12.5
    -2.55
    """
    h = None if dt is None else check_dt(dt)
    robot = robot or RobotParams()
    if parameters is None:
        num_p, den_p = _plant(channel, robot, h)
        kp, ki, kd = np.broadcast_arrays(*(np.asarray(g, dtype=float) for g in (kp, ki, kd)))
    else:
        pm = np.asarray(parameters, dtype=float)
        kp, ki, kd, k, bl, ba = np.broadcast_arrays(
            *(np.asarray(g, dtype=float) for g in (kp, ki, kd)), pm[..., 0], pm[..., 1], pm[..., 2]
        )
        num_p, den_p = plant_polynomials(channel, k, bl, ba, dt=h)
    out = np.zeros(kp.shape)
    for integral, sel in ((True, ki != 0.0), (False, ki == 0.0)):
        if not np.any(sel):
            continue
        num_c, den_c = pid_polynomials(kp[sel], ki[sel], kd[sel], dt=h, integral=integral)
        npl = num_p if num_p.ndim == 1 else num_p[sel]
        dpl = den_p if den_p.ndim == 1 else den_p[sel]
        poly = _leading_nonzero(closed_loop_polynomial(num_c, den_c, npl, dpl))
        out[sel] = stability_measure(poly, h)
    return out


@dataclass(frozen=True)
class StabilityMap:
    """A stability measure over a 2-D grid of two parameters, for a heat map.

    Attributes
    ----------
    x_name, y_name : str
        Parameter names (with units in ``x_label``, ``y_label``).
    x, y : ndarray
        Grid axes.
    measure : ndarray, shape (len(y), len(x))
        Spectral abscissa [1/s] (negative where stable), or for approach maps the largest
        real part of the approach eigenvalues.
    stable : ndarray of bool, shape (len(y), len(x))
        The classifier's verdict (Routh-Hurwitz / Jury / approach), drawn as the boundary.
    title : str
        What the map shows.
    x_label, y_label : str
        Axis labels with units.
    marker : tuple of float or None
        A point to mark (the defaults).
    exists : ndarray of bool or None
        For approach maps: where an approach equilibrium exists.
    """

    x_name: str
    y_name: str
    x: Array
    y: Array
    measure: Array
    stable: NDArray[np.bool_]
    title: str
    x_label: str
    y_label: str
    marker: tuple[float, float] | None = None
    exists: NDArray[np.bool_] | None = None


#: Axis labels with units of the gains and parameters the maps use.
LABELS = {
    "kp_lin": "Kp_lin [1/s]",
    "ki_lin": "Ki_lin [1/s²]",
    "kd_lin": "Kd_lin [-]",
    "kp_ang": "Kp_ang [1/s]",
    "ki_ang": "Ki_ang [1/s²]",
    "kd_ang": "Kd_ang [-]",
    "lookahead": "look-ahead L_d [m]",
    "kp": "pure-pursuit Kp [1/s]",
    "k_act": "actuator gain k_act [1/s]",
    "drag": "drag β [1/s]",
    "k_drive_lin": "k_drive_lin [1/s]",
    "k_drive_ang": "k_drive_ang [1/s]",
}


def pid_map(
    channel: Channel,
    x_name: str,
    y_name: str,
    *,
    dt: float | None = None,
    n: int = 121,
    robot: RobotParams | None = None,
) -> StabilityMap:
    """Stability of a PID channel over two of its gains, the third at its SPEC default.

    Examples
    --------
    >>> m = pid_map("linear", "kp_lin", "ki_lin", n=11)
    >>> m.measure.shape, bool(m.stable[-1, -1])
    ((11, 11), True)
    """
    from toolbox.params import PIDParams, gain_box

    defaults = PIDParams()
    box = gain_box(PIDParams)
    suffix = "lin" if channel == "linear" else "ang"
    names = [f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}"]
    if x_name not in names or y_name not in names or x_name == y_name:
        raise ValueError(f"x_name and y_name must be two of {', '.join(names)}")
    x = np.linspace(*box[x_name], n)
    y = np.linspace(*box[y_name], n)
    xx, yy = np.meshgrid(x, y)
    g = {k: np.full(xx.shape, getattr(defaults, k)) for k in names}
    g[x_name], g[y_name] = xx, yy
    args = (g[names[0]], g[names[1]], g[names[2]])
    measure = pid_measure(channel, *args, dt=dt, robot=robot)
    stable = pid_stable(channel, *args, dt=dt, robot=robot)
    domain = "continuous" if dt is None else f"discrete, dt = {dt:g} s"
    third = next(k for k in names if k not in (x_name, y_name))
    return StabilityMap(
        x_name,
        y_name,
        x,
        y,
        measure,
        stable,
        f"PID {channel} channel ({domain}), {third} = {getattr(defaults, third):g}",
        LABELS[x_name],
        LABELS[y_name],
        (getattr(defaults, x_name), getattr(defaults, y_name)),
    )


def approach_map(
    law: str,
    *,
    n: int = 121,
    robot: RobotParams | None = None,
    distance: float | None = None,
) -> StabilityMap:
    """Approach equilibrium and its stability over a controller's 2-D SPEC gain box.

    Examples
    --------
    >>> m = approach_map("p", n=11)
    >>> bool(m.exists[0, 0]), bool(m.exists[0, -1])  # Kp_lin = 0.1 yes, 5.0 no (underdamped)
    (True, False)
    """
    from toolbox.params import PParams, PurePursuitParams, gain_box

    params_type: Any = PParams if law == "p" else PurePursuitParams
    if law not in ("p", "pp_seed", "pp_curvature"):
        raise ValueError(f"law must be 'p', 'pp_seed' or 'pp_curvature', got {law!r}")
    names = approach_model(law).gain_names
    box = gain_box(params_type, *names)
    x = np.linspace(*box[names[0]], n)
    y = np.linspace(*box[names[1]], n)
    xx, yy = np.meshgrid(x, y)
    res = approach_equilibrium(law, {names[0]: xx, names[1]: yy}, robot, distance)
    measure = np.where(res.exists, np.max(res.eigenvalues.real, axis=-1), np.nan)
    defaults = params_type()
    where = "at the goal" if distance is None else f"at d = {distance:g} m"
    return StabilityMap(
        names[0],
        names[1],
        x,
        y,
        measure,
        res.stable,
        f"approach phase, {law} ({where})",
        LABELS[names[0]],
        LABELS[names[1]],
        (getattr(defaults, names[0]), getattr(defaults, names[1])),
        exists=res.exists,
    )


@dataclass(frozen=True)
class Slice:
    """A stability measure along one gain with the others at their defaults.

    Attributes
    ----------
    name, label : str
        The gain and its axis label.
    values : ndarray
        Gain values.
    continuous, discrete : ndarray
        Spectral abscissa [1/s] of the continuous and the discrete (as implemented) loop.
    default : float
        The SPEC default of the gain.
    channel : str
        The loop.
    """

    name: str
    label: str
    values: Array
    continuous: Array
    discrete: Array
    default: float
    channel: str


def pid_slices(
    channel: Channel, *, dt: float = 0.02, n: int = 401, robot: RobotParams | None = None
) -> list[Slice]:
    """Slices of a PID channel's stability measure along each gain, through the defaults.

    Examples
    --------
    >>> [s.name for s in pid_slices("angular", n=5)]
    ['kp_ang', 'ki_ang', 'kd_ang']
    """
    from toolbox.params import PIDParams, gain_box

    defaults = PIDParams()
    suffix = "lin" if channel == "linear" else "ang"
    names = [f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}"]
    box = gain_box(PIDParams, *names)
    out = []
    for name in names:
        values = np.linspace(*box[name], n)
        g = [np.full(n, getattr(defaults, k)) for k in names]
        g[names.index(name)] = values
        out.append(
            Slice(
                name,
                LABELS[name],
                values,
                pid_measure(channel, *g, robot=robot),
                pid_measure(channel, *g, dt=dt, robot=robot),
                getattr(defaults, name),
                channel,
            )
        )
    return out


#: Robustness ranges of SPEC's guessed plant (issue): actuator gain and drag [1/s].
K_ACT_RANGE = (1.0, 20.0)
DRAG_RANGE = (0.0, 1.0)


def robustness_map(
    loop: str,
    *,
    dt: float | None = None,
    n: int = 81,
    k_act: tuple[float, float] = K_ACT_RANGE,
    drag: tuple[float, float] = DRAG_RANGE,
) -> StabilityMap:
    """Stability at the default gains over the actuator gain and drag of the plant.

    Both drags (``β_lin = β_ang``) take the map's value; each loop sees only its own.

    Parameters
    ----------
    loop : str
        ``"pid_linear"``, ``"pid_angular"`` (decoupled PID channels, continuous or discrete),
        or an approach law ``"p"``, ``"pp_seed"``, ``"sm_drive"`` (continuous approach phase
        at the goal).
    dt : float, optional
        Sample time for the PID channels.
    n : int
        Grid points per axis.
    k_act, drag : tuple of float
        Ranges [1/s].

    Returns
    -------
    StabilityMap

    Examples
    --------
    >>> m = robustness_map("sm_drive", n=5)
    >>> m.x_name, m.y_name, m.stable.shape
    ('k_act', 'drag', (5, 5))
    """
    from toolbox.params import PIDParams, PParams, PurePursuitParams, StateMachineParams

    x = np.linspace(*k_act, n)
    y = np.linspace(*drag, n)
    if x[0] <= 0 or y[0] < 0:
        raise ValueError(f"k_act must be > 0 and drag >= 0, got ranges {k_act!r}, {drag!r}")
    kk, bb = np.meshgrid(x, y)
    pm = np.stack([kk, bb, bb], axis=-1)
    exists = None
    if loop in ("pid_linear", "pid_angular"):
        ch: Channel = "linear" if loop == "pid_linear" else "angular"
        pid = PIDParams()
        suffix = "lin" if ch == "linear" else "ang"
        g = [getattr(pid, f"{k}_{suffix}") for k in ("kp", "ki", "kd")]
        measure = pid_measure(ch, *g, dt=dt, parameters=pm)
        stable = measure < 0
        domain = "continuous" if dt is None else f"discrete, dt = {dt:g} s"
        title = f"PID {ch} channel at default gains ({domain})"
    elif loop in ("p", "pp_seed", "sm_drive"):
        if loop == "p":
            gains = {"kp_lin": PParams().kp_lin, "kp_ang": PParams().kp_ang}
        elif loop == "pp_seed":
            gains = {"lookahead": PurePursuitParams().lookahead, "kp": PurePursuitParams().kp}
        else:
            sm = StateMachineParams()
            gains = {"k_drive_lin": sm.k_drive_lin, "k_drive_ang": sm.k_drive_ang}
        res = approach_equilibrium(loop, gains, parameters=pm)
        measure = np.where(res.exists, np.max(res.eigenvalues.real, axis=-1), np.nan)
        stable = res.stable
        exists = res.exists
        title = f"approach phase, {loop}, default gains"
    else:
        raise ValueError(
            "loop must be one of 'pid_linear', 'pid_angular', 'p', 'pp_seed', 'sm_drive', "
            f"got {loop!r}"
        )
    marker = (RobotParams().k_act, RobotParams().beta_lin)
    return StabilityMap(
        "k_act",
        "drag",
        x,
        y,
        measure,
        stable,
        title,
        LABELS["k_act"],
        LABELS["drag"],
        marker,
        exists=exists,
    )


@dataclass(frozen=True)
class Locus:
    """Closed-loop poles (or approach eigenvalues) as one parameter varies.

    Attributes
    ----------
    parameter, label : str
        The varied parameter and its axis label.
    values : ndarray, shape (m,)
        Its values.
    roots : ndarray of complex, shape (m, n)
        The poles / eigenvalues [1/s] for each value.
    name : str
        Which loop.
    default : float
        The parameter's default value.
    """

    parameter: str
    label: str
    values: Array
    roots: NDArray[np.complex128]
    name: str
    default: float


def parameter_loci(n: int = 241) -> list[Locus]:
    """Root loci against parameters other than one loop gain: ``Kp_ang``, ``L_d``, ``k_act``.

    * ``Kp_ang`` in [0.5, 8]: the angular PID loop (continuous) and the P approach phase.
    * ``L_d`` in [0.1, 2]: the pure-pursuit (seed) approach phase.
    * ``k_act`` in [1, 20]: the linear and angular PID loops at default gains.

    Returns
    -------
    list of Locus

    Examples
    --------
    >>> [(l.parameter, l.roots.shape) for l in parameter_loci(n=3)][:2]
    [('kp_ang', (3, 3)), ('kp_ang', (3, 3))]
    """
    from toolbox.params import PIDParams, PParams, PurePursuitParams, gain_box

    pid, pp, p = PIDParams(), PurePursuitParams(), PParams()
    out = []
    kp_ang = np.linspace(*gain_box(PIDParams, "kp_ang")["kp_ang"], n)
    poly = pid_characteristic("angular", kp_ang, pid.ki_ang, pid.kd_ang)
    out.append(
        Locus(
            "kp_ang",
            LABELS["kp_ang"],
            kp_ang,
            polynomial_roots(poly),
            "PID angular loop",
            pid.kp_ang,
        )
    )
    res = approach_equilibrium("p", {"kp_lin": p.kp_lin, "kp_ang": kp_ang})
    out.append(
        Locus("kp_ang", LABELS["kp_ang"], kp_ang, res.eigenvalues, "P approach phase", p.kp_ang)
    )
    look = np.linspace(*gain_box(PurePursuitParams, "lookahead")["lookahead"], n)
    res = approach_equilibrium("pp_seed", {"lookahead": look, "kp": pp.kp})
    out.append(
        Locus(
            "lookahead",
            LABELS["lookahead"],
            look,
            res.eigenvalues,
            "pure pursuit (seed) approach phase",
            pp.lookahead,
        )
    )
    k = np.linspace(*K_ACT_RANGE, n)
    robot = RobotParams()
    for ch in CHANNELS:
        suffix = "lin" if ch == "linear" else "ang"
        num_p, den_p = plant_polynomials(ch, k, robot.beta_lin, robot.beta_ang)
        num_c, den_c = pid_polynomials(
            getattr(pid, f"kp_{suffix}"), getattr(pid, f"ki_{suffix}"), getattr(pid, f"kd_{suffix}")
        )
        poly = closed_loop_polynomial(num_c, den_c, num_p, den_p)
        out.append(
            Locus(
                "k_act", LABELS["k_act"], k, polynomial_roots(poly), f"PID {ch} loop", robot.k_act
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# Frequency responses for Bode and Nyquist plots
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrequencyData:
    """Loop, sensitivity and complementary sensitivity on a frequency grid.

    Attributes
    ----------
    omega : ndarray
        Frequencies [rad/s].
    loop, sensitivity, complementary : ndarray of complex
        ``L``, ``S = 1/(1 + L)`` and ``T = L/(1 + L)`` there.
    name : str
        Which loop.
    dt : float or None
        Sample time of a discrete loop [s].
    margins : Margins or None
        Margins to mark.
    """

    omega: Array
    loop: NDArray[np.complex128]
    sensitivity: NDArray[np.complex128]
    complementary: NDArray[np.complex128]
    name: str
    dt: float | None = None
    margins: Margins | None = None


def frequency_data(
    loop: control.TransferFunction,
    name: str,
    *,
    omega_min: float = 1e-2,
    omega_max: float = 1e3,
    points: int = 2000,
) -> FrequencyData:
    """Evaluate ``L``, ``S`` and ``T`` of a loop (python-control's frequency response).

    Examples
    --------
    >>> fd = frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)
    >>> bool(np.allclose(fd.sensitivity + fd.complementary, 1.0))
    True
    """
    loop = _check_siso(loop)
    top = omega_max if loop.isctime() else min(omega_max, math.pi / loop.dt)
    w = np.geomspace(omega_min, top, points)
    resp = control.frequency_response(loop, w)
    h = np.asarray(resp.complex, dtype=complex).reshape(-1)
    sens = np.asarray(1.0 / (1.0 + h), dtype=complex)
    comp = np.asarray(h * sens, dtype=complex)
    dt = None if loop.isctime() else float(loop.dt)
    return FrequencyData(w, h, sens, comp, name, dt, margins_sweep(loop))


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
