"""Compiled loops for the numeric per-tick work that numpy does slowly, beside its reference.

The dynamics and the controller laws are CasADi Functions (:mod:`toolbox.model`,
:mod:`toolbox.controllers`). What is left per tick is geometry on the scan: distances from
rollout points to returns, rays against circles, histograms. numpy computes it with large
temporaries and one pass per operation; the loops here (compiled by numba, cached on disk
beside the CasADi libraries of :mod:`toolbox.codegen`) make one pass and allocate nothing.
Each kernel has a numpy reference in the module that uses it; the tests check that the two
agree, and ``ARBITER_KERNELS=numpy`` in the environment (or :func:`set_kernels`) runs the
references everywhere.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

from toolbox.codegen import cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir() / "numba"))

import numba  # after NUMBA_CACHE_DIR is set, which it reads on import

__all__ = ["KERNELS", "kernels", "rollout_distances", "set_kernels"]

#: The kernel sets: compiled loops, or the numpy references.
KERNELS = ("numba", "numpy")

_active = os.environ.get("ARBITER_KERNELS", "numba")
if _active not in KERNELS:
    raise ValueError(f"ARBITER_KERNELS must be one of {KERNELS}, got {_active!r}")


def kernels() -> str:
    """The kernel set in use: ``"numba"`` (default) or ``"numpy"``.

    Examples
    --------
    >>> kernels() in KERNELS
    True
    """
    return _active


def set_kernels(name: str) -> str:
    """Choose the kernel set for the whole process; returns the previous one.

    Parameters
    ----------
    name : {"numba", "numpy"}
        Compiled loops, or the numpy references.

    Returns
    -------
    str
        The set in use before.
    """
    global _active
    if name not in KERNELS:
        raise ValueError(f"set_kernels: name must be one of {KERNELS}, got {name!r}")
    previous, _active = _active, name
    return previous


@numba.njit(cache=True, nogil=True)
def _rollout_distances(
    rollouts: NDArray[np.float64],
    k: int,
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    has_return: NDArray[np.bool_],
    pad: float,
    nearest: NDArray[np.float64],
    last: NDArray[np.float64],
    start: NDArray[np.float64],
    extent: NDArray[np.float64],
) -> None:
    n, s = rollouts.shape[0], rollouts.shape[1]
    bx = np.empty(qx.shape[1])
    by = np.empty(qx.shape[1])
    px = np.empty(k)
    py = np.empty(k)
    d_min = np.empty(k)
    for i in range(n):
        far = 0.0
        for c in range(s):
            for t in range(k):
                px[t] = rollouts[i, c, t] - x0[i]
                py[t] = rollouts[i, c, k + t] - y0[i]
                far = max(far, px[t] * px[t] + py[t] * py[t])
        extent[i] = np.sqrt(far)
        reach = (extent[i] + pad) ** 2
        m = 0
        for j in range(qx.shape[1]):
            if has_return[i, j] and qx[i, j] * qx[i, j] + qy[i, j] * qy[i, j] <= reach:
                bx[m] = qx[i, j]
                by[m] = qy[i, j]
                m += 1
        for c in range(s):
            for t in range(k):
                px[t] = rollouts[i, c, t] - x0[i]
                py[t] = rollouts[i, c, k + t] - y0[i]
                d_min[t] = np.inf
            # Returns outside, points inside: an elementwise minimum, which vectorises
            # without reordering any arithmetic.
            for j in range(m):
                for t in range(k):
                    dx = px[t] - bx[j]
                    dy = py[t] - by[j]
                    d = dx * dx + dy * dy
                    if d < d_min[t]:
                        d_min[t] = d
            best = np.inf
            for t in range(k - 1):
                best = min(best, d_min[t])
            nearest[i, c] = best
            last[i, c] = d_min[k - 1]
            if c == 0:
                start[i] = d_min[0]


def rollout_distances(
    rollouts: NDArray[np.float64],
    k: int,
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    has_return: NDArray[np.bool_],
    pad: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Squared distances from rollouts to the nearest return that can matter, in one pass.

    A return counts when it lies within ``extent + pad`` of the robot, ``extent`` being the
    farthest rollout point from it: the numpy reference in
    :meth:`toolbox.avoidance.dwa_classic.DWAClassic` keeps the same returns.

    Parameters
    ----------
    rollouts : ndarray, shape (n, S, L)
        Per sample, ``x_0 .. x_{k-1}`` then ``y_0 .. y_{k-1}`` (more columns may follow)
        in the world frame [m].
    k : int
        Points per rollout.
    x0, y0 : ndarray, shape (n,)
        The robots' positions; distances are computed relative to them [m].
    qx, qy : ndarray, shape (n, R)
        Returns relative to the robots [m].
    has_return : ndarray of bool, shape (n, R)
        Rays that returned.
    pad : float
        Distance beyond the rollouts' extent within which returns count [m].

    Returns
    -------
    nearest : ndarray, shape (n, S)
        Smallest squared distance over the points ``0 .. k-2`` [m²] (``inf`` without
        returns).
    last : ndarray, shape (n, S)
        Squared distance of the last point [m²].
    start : ndarray, shape (n,)
        Squared distance of the first point of the first sample [m²].
    extent : ndarray, shape (n,)
        Farthest rollout point from the robot [m].

    Examples
    --------
    >>> line = np.array([[[0.0, 1.0, 2.0, 0.0, 0.0, 0.0]]])  # x then y of three points
    >>> nearest, last, start, extent = rollout_distances(
    ...     line, 3, np.zeros(1), np.zeros(1), np.array([[1.0]]), np.array([[1.0]]),
    ...     np.array([[True]]), 0.5)
    >>> float(nearest[0, 0]), float(last[0, 0]), float(start[0]), float(extent[0])
    (1.0, 2.0, 2.0, 2.0)
    """
    n, s = rollouts.shape[:2]
    nearest, last, start, extent = np.empty((n, s)), np.empty((n, s)), np.empty(n), np.empty(n)
    _rollout_distances(
        np.ascontiguousarray(rollouts, dtype=np.float64),
        int(k),
        np.ascontiguousarray(x0, dtype=np.float64),
        np.ascontiguousarray(y0, dtype=np.float64),
        np.ascontiguousarray(qx, dtype=np.float64),
        np.ascontiguousarray(qy, dtype=np.float64),
        np.ascontiguousarray(has_return, dtype=np.bool_),
        float(pad),
        nearest,
        last,
        start,
        extent,
    )
    return nearest, last, start, extent
