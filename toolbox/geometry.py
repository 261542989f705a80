"""Angles and the tracking errors shared by every controller, SPEC (7)-(8)."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Input", "State", "tracking_errors", "wheel_speeds", "wrap_angle"]


class State(IntEnum):
    """Columns of the state ``q = [x, y, θ, v, ω]`` (SPEC §1)."""

    X = 0
    Y = 1
    THETA = 2
    V = 3
    OMEGA = 4


class Input(IntEnum):
    """Columns of the input ``u = [v_cmd, ω_cmd]`` (SPEC §1)."""

    V_CMD = 0
    OMEGA_CMD = 1


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to ``[-π, π)`` [rad].

    Parameters
    ----------
    angle : array_like
        Angles of any shape [rad].

    Returns
    -------
    ndarray
        The same angles shifted by multiples of 2π into ``[-π, π)``.

    Examples
    --------
    >>> wrap_angle([3 * np.pi / 2, -np.pi / 2, np.pi])
    array([-1.5708, -1.5708, -3.1416])
    """
    a = np.asarray(angle, dtype=float)
    # Angles already in range are returned exactly (the shift by π would round them).
    inside = (a >= -np.pi) & (a < np.pi)
    return np.where(inside, a, np.mod(a + np.pi, 2.0 * np.pi) - np.pi)


def tracking_errors(
    state: NDArray[np.float64], target: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distance and heading error to a target point, SPEC (7)-(8).

    Parameters
    ----------
    state : ndarray, shape (n, 5) or (n, 3)
        Robot states or poses ``[x, y, θ, ...]`` [m, m, rad].
    target : ndarray, shape (n, 2) or (2,)
        Target points ``[x_t, y_t]`` [m].

    Returns
    -------
    d : ndarray, shape (n,)
        Distance to the target [m], eq. (7).
    alpha : ndarray, shape (n,)
        Heading error ``wrap(atan2(Δy, Δx) - θ)`` [rad], eq. (8); 0 at the target itself.

    Examples
    --------
    >>> d, alpha = tracking_errors(np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 1.0]]))
    >>> float(d[0]), float(alpha[0])
    (1.4142, 0.7854)
    """
    dx = target[..., 0] - state[..., State.X]
    dy = target[..., 1] - state[..., State.Y]
    d = np.hypot(dx, dy)
    alpha = wrap_angle(np.arctan2(dy, dx) - state[..., State.THETA])
    return d, alpha


def wheel_speeds(
    v: ArrayLike, omega: ArrayLike, wheel_base: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Left and right wheel ground speeds ``v ∓ ω b / 2`` [m/s] (SPEC §1, diagnostics).

    Parameters
    ----------
    v, omega : array_like
        Body speeds [m/s] and [rad/s], broadcast together.
    wheel_base : float
        Distance ``b`` between the wheels [m].

    Returns
    -------
    left, right : ndarray
        Wheel ground speeds [m/s].

    Examples
    --------
    >>> wheel_speeds([1.0], [2.0], 0.3)
    (array([0.7]), array([1.3]))
    """
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    half = 0.5 * wheel_base * omega
    return v - half, v + half


def check_robots(n: object, who: str) -> int:
    """The number of robots of a batch, checked: an integer >= 1.

    Parameters
    ----------
    n : object
        What the caller gave.
    who : str
        The method, for the message (``"PIDController.init"``).

    Returns
    -------
    int
        ``n``.

    Raises
    ------
    ValueError
        Naming ``who``, the value and what is allowed.

    Examples
    --------
    >>> check_robots(3, "init")
    3
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{who} n must be an integer >= 1 (robots in the batch), got {n!r}")
    return int(n)
