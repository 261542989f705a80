"""Closed-form stability tests on characteristic-polynomial coefficients, batched.

Routh-Hurwitz in continuous time (:func:`hurwitz_stable`) and the Schur-Cohn-Jury reduction in
discrete time (:func:`schur_stable`) classify whole stacks of polynomials at once; batched
eigenvalues of stacked companion matrices (:func:`polynomial_roots`, :func:`stability_measure`)
cross-check them.

Examples
--------
>>> hurwitz_stable(np.array([[1.0, 2.0, 1.0], [1.0, -1.0, 2.0]]))
array([ True, False])
>>> schur_stable(np.array([[1.0, -0.5], [1.0, 1.5]]))
array([ True, False])
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.params import check_dt

__all__ = ["hurwitz_stable", "polynomial_roots", "schur_stable", "stability_measure"]

Array = NDArray[np.float64]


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
        True where every root lies strictly inside the unit circle.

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
        The roots of each polynomial.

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

    Parameters
    ----------
    coeffs : array_like, shape (..., n + 1)
        Characteristic polynomials, highest power first.
    dt : float, optional
        Sample time [s] of a discrete loop; continuous when omitted.

    Returns
    -------
    ndarray, shape (...)
        The slowest mode's ``Re λ`` [1/s].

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
