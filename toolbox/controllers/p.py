"""The proportional controller ``v = Kp_lin d``, ``ω = Kp_ang α`` (SPEC §3)."""

from __future__ import annotations

import casadi as ca

from toolbox.controllers.base import NoMemory
from toolbox.controllers.law import ApproachLaw, SymbolicController, error_expressions
from toolbox.geometry import check_robots
from toolbox.params import PParams

__all__ = ["PController"]


class PController(SymbolicController):
    """Proportional control of distance and heading, SPEC §3.

    Parameters
    ----------
    params : PParams or sequence of PParams
        One gain set, or one per robot for a batch with different gains.
    dt : float
        Sample time [s]; the law is static, it is kept for the simulator's consistency check.

    Examples
    --------
    >>> import numpy as np
    >>> ctrl = PController(PParams(kp_lin=1.0, kp_ang=2.0))
    >>> state, target = np.zeros((1, 5)), np.array([[0.0, 2.0]])
    >>> cmd, _ = ctrl.step(state, target, ctrl.init(1))
    >>> cmd  # d = 2, α = π/2
    array([[2.    , 3.1416]])
    """

    name = "p"
    params_type = PParams
    memory_type = NoMemory
    approach = ApproachLaw(gains=("kp_lin", "kp_ang"))
    # Budget: measured 14 µs per robot and tick on 2 shared cores (toolbox.budget), rounded up.
    tick_seconds = 20e-6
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
        """``v = Kp_lin d``, ``ω = Kp_ang α``; no memory.

        Parameters
        ----------
        x : casadi.SX, shape (5,)
            State ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : casadi.SX, shape (2,)
            Target point [m].
        memory : casadi.SX, shape (m,)
            The packed memory vector (``m = memory_size``).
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
        return ca.vertcat(gains["kp_lin"] * d, gains["kp_ang"] * alpha), memory

    def init(self, n: int) -> NoMemory:
        """Empty memory: the law is static.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        NoMemory
            Empty.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return NoMemory()
