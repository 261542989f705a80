"""Two independent PID loops with anti-windup, SPEC (9)."""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.law import SymbolicController, error_expressions, wrap_expression
from toolbox.geometry import check_robots
from toolbox.params import PIDParams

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


class PIDController(SymbolicController):
    """PID on distance and on heading error, exactly as SPEC (9) is implemented.

    On tick ``k`` with errors ``e_k = [d_k, α_k]``::

        u_k     = Kp e_k + Ki I_k + Kd D_k
        D_k     = (e_k - e_{k-1}) / dt      (0 on the first tick; wrapped for α)
        I_{k+1} = clip(I_k + dt e_k, ±integral_limit)

    The integral is forward Euler (``I_k`` holds the errors up to ``k - 1``), so the discrete
    integrator is ``dt / (z - 1)``; the derivative is the unfiltered backward difference
    ``(1 - z⁻¹) / dt``. The stability analysis differentiates this very law
    (:mod:`toolbox.linear`).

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
    params_type = PIDParams
    memory_type = PIDMemory
    memory_widths = (2, 2, 1)
    # No approach law: the integrators hold no equilibrium of the scaled approach model.
    tick_seconds = 20e-6  # measured 14 µs per robot and tick (toolbox.budget), rounded up
    robot_bytes = 4096

    @classmethod
    def expressions(
        cls,
        x: ca.SX,
        target: ca.SX,
        memory: ca.SX,
        gains: dict[str, ca.SX],
        dt: float,
        variant: tuple[str, ...],
    ) -> tuple[ca.SX, ca.SX]:
        """SPEC (9) with the forward-Euler integral, its anti-windup clamp and ``D = 0`` first.

        Parameters
        ----------
        x : casadi.SX, shape (5,)
            State ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : casadi.SX, shape (2,)
            Target point [m].
        memory : casadi.SX, shape (m,)
            The packed memory vector (``m = memory_size``: integrals, previous errors, started).
        gains : dict of str to casadi.SX
            The gains by name (``gain_names``), symbols of the batched Function.
        dt : float
            Sample time the law is discretised for [s].
        variant : tuple of str
            Static choices of the parameter set (``steering``, say) that shape the law.

        Returns
        -------
        raw : casadi.SX, shape (2,)
            The command ``[v_cmd, ω_cmd]`` before the clamp [m/s, rad/s].
        memory : casadi.SX, shape (m,)
            The next memory.
        """
        d, alpha = error_expressions(x, target)
        integral, previous, started = memory[0:2], memory[2:4], memory[4]
        limit = gains["integral_limit"]
        diff = ca.vertcat(d - previous[0], wrap_expression(alpha - previous[1]))  # α wrapped
        out = []
        nxt = []
        for i, (e, ch) in enumerate(((d, "lin"), (alpha, "ang"))):
            derivative = ca.if_else(started > 0.5, diff[i] / dt, 0.0)
            u = gains[f"kp_{ch}"] * e + gains[f"ki_{ch}"] * integral[i]
            out.append(u + gains[f"kd_{ch}"] * derivative)
            nxt.append(ca.fmin(ca.fmax(integral[i] + dt * e, -limit), limit))
        memory_next = ca.vertcat(*nxt, d, alpha, 1.0)
        return ca.vertcat(*out), memory_next

    def init(self, n: int) -> PIDMemory:
        """Zero integrals, no previous error.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        PIDMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return PIDMemory(np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, dtype=bool))
