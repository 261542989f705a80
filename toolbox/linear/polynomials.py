"""Polynomial algebra of the loops: products, sums and ``1 + C P = 0``, over stacks."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["closed_loop_polynomial", "polymul"]


def polymul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Products of stacks of polynomials, highest power first.

    Parameters
    ----------
    a : ndarray, shape (..., m)
        Coefficients of the first stack.
    b : ndarray, shape (..., n)
        Coefficients of the second, broadcast against the first.

    Returns
    -------
    ndarray, shape (..., m + n - 1)
        Coefficients of the products.

    Examples
    --------
    >>> polymul(np.array([[1.0, 1.0]]), np.array([1.0, -1.0]))
    array([[ 1.,  0., -1.]])
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    m, n = a.shape[-1], b.shape[-1]
    out = np.zeros((*shape, m + n - 1))
    for j in range(n):
        out[..., j : j + m] += a * b[..., j : j + 1]
    return out


def _polyadd(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    m, n = a.shape[-1], b.shape[-1]
    size = max(m, n)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros((*shape, size))
    out[..., size - m :] += a
    out[..., size - n :] += b
    return out


def closed_loop_polynomial(
    num_c: NDArray[np.float64],
    den_c: NDArray[np.float64],
    num_p: NDArray[np.float64],
    den_p: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Characteristic polynomial ``den_c den_p + num_c num_p`` of the loop ``1 + C P = 0``.

    Parameters
    ----------
    num_c, den_c : ndarray, shape (..., k)
        Controller numerator and denominator, highest power first, stacked.
    num_p, den_p : ndarray, shape (..., l)
        Plant numerator and denominator, broadcast against the controller's.

    Returns
    -------
    ndarray
        Coefficients of the closed loop's characteristic polynomial, highest power first.

    Examples
    --------
    >>> closed_loop_polynomial(np.array([2.0]), np.array([1.0]), np.array([5.0]),
    ...                        np.array([1.0, 5.1, 0.0]))
    array([ 1. ,  5.1, 10. ])
    """
    return _polyadd(polymul(den_c, den_p), polymul(num_c, num_p))
