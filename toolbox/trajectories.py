"""Paths: the figure-eight of SPEC §6, its curvature, and the forward look-ahead search."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "cross_track_error",
    "curvature",
    "figure_eight",
    "lookahead_index",
    "nearest_on_curve",
    "remaining_length",
    "speed_profile",
]


def figure_eight(
    a: float = 2.0, b: float = 1.0, n: int = 200
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Waypoints of the lemniscate of Gerono ``x = a sin t``, ``y = b sin t cos t``, SPEC (18).

    Parameters
    ----------
    a, b : float
        Half-width and height scale [m] (SPEC: 2.0 and 1.0).
    n : int
        Number of waypoints over ``t ∈ [0, 2π)`` (SPEC: 200).

    Returns
    -------
    points : ndarray, shape (n, 2)
        Waypoints [m].
    t : ndarray, shape (n,)
        Their parameter values [rad].

    Examples
    --------
    >>> points, t = figure_eight(n=4)
    >>> points.round(3)
    array([[ 0.,  0.],
           [ 2.,  0.],
           [ 0., -0.],
           [-2., -0.]])
    """
    if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
        raise ValueError(f"figure_eight a and b must be finite and > 0 [m], got a={a!r}, b={b!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
        raise ValueError(f"figure_eight n must be an integer >= 3, got {n!r}")
    t = 2.0 * np.pi * np.arange(n) / n
    return np.stack([a * np.sin(t), b * np.sin(t) * np.cos(t)], axis=1), t


def curvature(t: ArrayLike, a: float = 2.0, b: float = 1.0) -> NDArray[np.float64]:
    """Curvature of the lemniscate of Gerono, SPEC (19) [1/m].

    ``κ = |ẋ ÿ - ẏ ẍ| / (ẋ² + ẏ²)^(3/2)`` with ``ẋ = a cos t``, ``ẏ = b cos 2t``,
    ``ẍ = -a sin t``, ``ÿ = -2b sin 2t``. It is zero at the crossover ``t = 0, π`` (an
    inflection point) and peaks near the ends of the lobes.

    Parameters
    ----------
    t : array_like
        Parameter values [rad].
    a, b : float
        Shape of the figure-eight [m].

    Returns
    -------
    ndarray
        Curvature [1/m], the shape of ``t``.

    Examples
    --------
    >>> curvature([0.0, np.pi / 2]).round(3)  # crossover, lobe tip
    array([0., 2.])
    """
    t = np.asarray(t, dtype=float)
    xd, yd = a * np.cos(t), b * (np.cos(t) ** 2 - np.sin(t) ** 2)
    xdd, ydd = -a * np.sin(t), -4.0 * b * np.sin(t) * np.cos(t)
    return np.asarray(np.abs(xd * ydd - yd * xdd) / (xd**2 + yd**2) ** 1.5)


def cross_track_error(
    points: ArrayLike, a: float = 2.0, b: float = 1.0, *, samples: int = 4096
) -> NDArray[np.float64]:
    """Distance from each point to the continuous figure-eight, not to its nearest waypoint [m].

    See :func:`nearest_on_curve`, which also gives the curve parameter of the nearest point.

    Parameters
    ----------
    points : array_like, shape (..., 2)
        Positions [m].
    a, b : float
        Shape of the figure-eight [m] (SPEC §6: 2 and 1).
    samples : int
        Parameter values of the coarse search.

    Returns
    -------
    ndarray, shape (...)
        Distance of each point to the curve [m].

    Examples
    --------
    >>> cross_track_error([[2.0, 0.0], [2.1, 0.0], [0.0, 0.0]]).round(6)  # tip, beyond, crossover
    array([0. , 0.1, 0. ])
    """
    return nearest_on_curve(points, a, b, samples=samples)[0]


def nearest_on_curve(
    points: ArrayLike, a: float = 2.0, b: float = 1.0, *, samples: int = 4096
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The nearest point of the continuous figure-eight to each point: distance and parameter.

    Two seeds from ``samples`` parameter values, the nearest one and the nearest at least a
    quarter of the curve away from it (at the crossover, the other branch), each start
    Newton's method on ``(c(t) - p) · c'(t) = 0``, the foot of the perpendicular; six steps
    take it to rounding, and the nearer foot wins. The sampling is fine enough that a seed
    lies in the basin of its branch's nearest point (its spacing is far below the curve's
    smallest radius of curvature, about 0.46 m for SPEC's shape). One seed alone is not
    enough at the crossover: a point 0.5 mm from one branch can have its nearest *sample*
    on the other, 1 mm away.

    Parameters
    ----------
    points : array_like, shape (..., 2)
        Positions [m].
    a, b : float
        Shape of the figure-eight [m].
    samples : int
        Parameter values of the coarse search.

    Returns
    -------
    distance : ndarray, shape (...)
        Distance to the curve [m].
    t : ndarray, shape (...)
        Curve parameter of the nearest point [rad], in ``[0, 2π)``.

    Examples
    --------
    >>> d, t = nearest_on_curve([[0.0, 0.5]])
    >>> bool(d[0] < 0.5), bool(0.0 < t[0] < np.pi)
    (True, True)
    """
    p = np.asarray(points, dtype=float)
    if p.shape[-1:] != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"points must be finite with a last axis of 2 [m], got shape {p.shape}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 64:
        raise ValueError(f"samples must be an integer >= 64, got {samples!r}")
    flat = p.reshape(-1, 2)
    grid = 2.0 * np.pi * np.arange(samples) / samples
    curve = np.stack([a * np.sin(grid), b * np.sin(grid) * np.cos(grid)], axis=1)
    seeds = np.empty((2, flat.shape[0]))
    for start in range(0, flat.shape[0], 256):  # (256, samples) distances at a time
        chunk = flat[start : start + 256]
        d2 = ((chunk[:, None, :] - curve[None, :, :]) ** 2).sum(axis=2)
        first = np.argmin(d2, axis=1)
        apart = np.abs(np.mod(grid[None, :] - grid[first][:, None] + np.pi, 2 * np.pi) - np.pi)
        second = np.argmin(np.where(apart >= np.pi / 2, d2, np.inf), axis=1)
        seeds[:, start : start + 256] = grid[first], grid[second]
    t = seeds
    step = 2.0 * np.pi / samples
    for _ in range(6):
        s, c = np.sin(t), np.cos(t)
        ex, ey = a * s - flat[:, 0], b * s * c - flat[:, 1]
        dx, dy = a * c, b * (c * c - s * s)
        ddx, ddy = -a * s, -4.0 * b * s * c
        g = ex * dx + ey * dy  # half the derivative of the squared distance
        h = dx * dx + dy * dy + ex * ddx + ey * ddy
        # A Newton step where the squared distance is convex, else stay put; never farther
        # than one coarse spacing from the seed's basin.
        t = t - np.clip(np.where(h > 0, g / np.where(h > 0, h, 1.0), 0.0), -step, step)
    feet = np.stack([a * np.sin(t), b * np.sin(t) * np.cos(t)], axis=-1)  # (2, m, 2)
    both = np.hypot(feet[..., 0] - flat[:, 0], feet[..., 1] - flat[:, 1])
    pick = np.argmin(both, axis=0)
    rows = np.arange(flat.shape[0])
    distance = both[pick, rows].reshape(p.shape[:-1])
    return distance, np.mod(t[pick, rows], 2.0 * np.pi).reshape(p.shape[:-1])


def speed_profile(
    kappa: ArrayLike, v_nom: float = 0.3, c_kappa: float = 1.0
) -> NDArray[np.float64]:
    """Reference speed falling with curvature, ``v_ref = v_nom / (1 + c_κ κ)`` (SPEC §6 decision).

    Parameters
    ----------
    kappa : array_like
        Curvature [1/m].
    v_nom : float
        Nominal speed [m/s] (SPEC: 0.3).
    c_kappa : float
        Slow-down length [m] (SPEC decision: 1.0).

    Returns
    -------
    ndarray
        Reference speed [m/s].

    Examples
    --------
    >>> speed_profile([0.0, 1.0])
    array([0.3 , 0.15])
    """
    return v_nom / (1.0 + c_kappa * np.asarray(kappa, dtype=float))


def lookahead_index(
    path: NDArray[np.float64],
    positions: NDArray[np.float64],
    start: NDArray[np.int_],
    lookahead: ArrayLike,
) -> NDArray[np.int_]:
    """Index of the look-ahead waypoint, searched forward along a path (SPEC §3).

    For each robot, the first waypoint at index ``>= start`` that is at least ``lookahead``
    from the robot; the last waypoint when none is. Searching forward from the index found
    on the previous tick keeps the robot progressing along the path where it crosses itself.

    Parameters
    ----------
    path : ndarray, shape (k, 2)
        Waypoints [m].
    positions : ndarray, shape (n, 2) or (n, 5)
        Robot positions [m].
    start : ndarray of int, shape (n,)
        Index found on the previous tick (0 at first).
    lookahead : float or array_like, shape (n,)
        Look-ahead distance ``L_d`` [m].

    Returns
    -------
    ndarray of int, shape (n,)
        The look-ahead waypoint of each robot.

    Examples
    --------
    >>> path = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    >>> lookahead_index(path, np.array([[0.1, 0.0]]), np.array([0]), 0.6).tolist()
    [2]
    """
    pos = np.asarray(positions, dtype=float)[:, :2]
    dist = np.hypot(path[None, :, 0] - pos[:, 0, None], path[None, :, 1] - pos[:, 1, None])
    ahead = np.arange(path.shape[0])[None, :] >= np.asarray(start)[:, None]
    far = ahead & (dist >= np.asarray(lookahead, dtype=float).reshape(-1, 1))
    return np.where(far.any(axis=1), far.argmax(axis=1), path.shape[0] - 1)


def remaining_length(path: NDArray[np.float64], index: NDArray[np.int_]) -> NDArray[np.float64]:
    """Arc length of the path from waypoint ``index`` to its end [m], shape of ``index``.

    Examples
    --------
    >>> remaining_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]), np.array([0, 1, 2]))
    array([6., 1., 0.])
    """
    seg = np.hypot(*np.diff(path, axis=0).T)
    tail = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
    return np.asarray(tail[np.asarray(index)])
