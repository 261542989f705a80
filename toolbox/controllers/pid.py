"""Two independent PID loops with anti-windup, SPEC (9)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.base import batch_gains
from toolbox.geometry import tracking_errors, wrap_angle
from toolbox.params import PIDParams, check_dt

__all__ = ["PIDController", "PIDMemory"]


class PIDMemory(NamedTuple):
    """What the PID remembers between ticks.

    Attributes
    ----------
    integral : ndarray, shape (n, 2)
        ``∫d dt`` [m s] and ``∫α dt`` [rad s], each clamped to ``±integral_limit``.
    previous : ndarray, shape (n, 2)
        Last tick's errors ``[d, α]``.
    started : ndarray of bool, shape (n,)
        False before the first tick, when the derivative is zero.
    """

    integral: NDArray[np.float64]
    previous: NDArray[np.float64]
    started: NDArray[np.bool_]


class PIDController:
    """PID on distance and on heading error, exactly as SPEC (9) is implemented.

    On tick ``k`` with errors ``e_k = [d_k, α_k]``::

        u_k     = Kp e_k + Ki I_k + Kd D_k
        D_k     = (e_k - e_{k-1}) / dt      (0 on the first tick; wrapped for α)
        I_{k+1} = clip(I_k + dt e_k, ±integral_limit)

    The integral is forward Euler (``I_k`` holds the errors up to ``k - 1``), so the discrete
    integrator is ``dt / (z - 1)``; the derivative is the unfiltered backward difference
    ``(1 - z⁻¹) / dt``. The stability analysis models exactly these.

    Parameters
    ----------
    params : PIDParams or sequence of PIDParams
        One gain set, or one per robot.
    dt : float
        Sample time [s].

    Examples
    --------
    >>> ctrl = PIDController(PIDParams(), dt=0.02)
    >>> state, target = np.zeros((1, 5)), np.array([[1.0, 0.0]])
    >>> cmd, mem = ctrl.step(state, target, ctrl.init(1))
    >>> cmd  # first tick: Kp e only
    array([[0.8, 0. ]])
    >>> mem.integral
    array([[0.02, 0.  ]])
    """

    name = "pid"

    def __init__(
        self, params: PIDParams | Sequence[PIDParams] | None = None, dt: float = 0.02
    ) -> None:
        self.params, self.batch_size, self.gains = batch_gains(
            PIDParams() if params is None else params, PIDParams
        )
        self.dt = check_dt(dt, "PIDController dt")
        g = self.gains
        self._kp = np.stack(np.broadcast_arrays(g["kp_lin"], g["kp_ang"]), axis=-1)
        self._ki = np.stack(np.broadcast_arrays(g["ki_lin"], g["ki_ang"]), axis=-1)
        self._kd = np.stack(np.broadcast_arrays(g["kd_lin"], g["kd_ang"]), axis=-1)
        self._limit = np.asarray(g["integral_limit"], dtype=float)[..., None]

    def init(self, n: int) -> PIDMemory:
        """Zero integrals, no previous error."""
        return PIDMemory(np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, dtype=bool))

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: PIDMemory
    ) -> tuple[NDArray[np.float64], PIDMemory]:
        """Commands ``(n, 2)`` for states ``(n, 5)`` and targets ``(n, 2)``."""
        d, alpha = tracking_errors(state, target)
        error = np.stack([d, alpha], axis=1)
        diff = error - memory.previous
        diff[:, 1] = wrap_angle(diff[:, 1])  # SPEC: the α difference is wrapped
        derivative = np.where(memory.started[:, None], diff / self.dt, 0.0)
        command = self._kp * error + self._ki * memory.integral + self._kd * derivative
        integral = np.clip(memory.integral + self.dt * error, -self._limit, self._limit)
        return command, PIDMemory(integral, error, np.ones_like(memory.started))
