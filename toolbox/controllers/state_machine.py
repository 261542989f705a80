"""The TURN/DRIVE state machine of SPEC §3."""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.law import ApproachLaw, SymbolicController, error_expressions
from toolbox.geometry import check_robots
from toolbox.params import StateMachineParams, gain_box

__all__ = ["Mode", "StateMachine", "StateMachineMemory"]


class Mode(IntEnum):
    """Modes of the state machine; ``UNSET`` before the first tick."""

    UNSET = -1
    DRIVE = 0
    TURN = 1


class StateMachineMemory(NamedTuple):
    """The mode of each robot, shape (n,), values of :class:`Mode`.

    Attributes
    ----------
    mode : ndarray of int, shape (n,)
        :class:`Mode` of each robot (UNSET before its first tick).
    """

    mode: NDArray[np.int8]


class StateMachine(SymbolicController):
    """Turn in place while the heading error is large, then drive, SPEC §3.

    ``|α| > tol`` → TURN: ``ω = k_turn α``, ``v = 0``; else DRIVE: ``v = k_drive_lin d``,
    ``ω = k_drive_ang α``. With hysteresis ``h``, DRIVE switches to TURN when
    ``|α| > tol + h`` and TURN back to DRIVE when ``|α| <= tol - h``; with ``h = 0`` (the
    default) this is the seed's memoryless rule, ``|α| = tol`` exactly being DRIVE.

    Parameters
    ----------
    params : StateMachineParams or sequence of them
        One parameter set, or one per robot.
    dt : float
        Sample time [s]; the law is static.

    Examples
    --------
    >>> sm = StateMachine()
    >>> cmd, mem = sm.step(np.zeros((1, 5)), np.array([[0.0, 1.0]]), sm.init(1))
    >>> cmd, Mode(int(mem.mode[0])).name  # α = π/2 > tol
    (array([[0.    , 3.1416]]), 'TURN')
    """

    name = "sm"
    params_type = StateMachineParams
    memory_type = StateMachineMemory
    memory_widths = (1,)
    modes = ("drive", "turn")
    #: Near the goal in DRIVE; the field is the law itself, so beyond ``|α| > tol`` it turns.
    approach = ApproachLaw(
        gains=("k_drive_lin", "k_drive_ang"), memory=(float(Mode.DRIVE),), suffix="_drive"
    )
    #: Its prediction does not vary over its one ranged parameter: no boundary to sample.
    validation_boundary = False
    tick_seconds = 20e-6  # measured per robot and tick (toolbox.budget), rounded up
    robot_bytes = 4096

    @classmethod
    def validation_box(cls) -> dict[str, tuple[float, float]]:
        """The switching threshold ``tol`` from 0.05 rad: its gains have no SPEC range.

        Returns
        -------
        dict of str to (float, float)
            ``{"tol": (0.05, high)}`` (0 is excluded).
        """
        lo, hi = gain_box(StateMachineParams, "tol")["tol"]
        return {"tol": (max(lo, 0.05), hi)}

    @classmethod
    def operating_point(
        cls,
        n: int,
        gains: dict[str, NDArray[np.float64]],
        mode: str | None,
        distance: float | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """At ``d = 1`` m; in DRIVE at ``α = 0``, in TURN halfway from ``tol + h`` to π.

        Parameters
        ----------
        n : int
            Number of gain points ``N``.
        gains : dict of str to ndarray, shape (N,)
            The numeric gains by name (``tol``, ``hysteresis`` among them).
        mode : {"drive", "turn"}
            Which mode's loop.
        distance : float or None
            Unused.

        Returns
        -------
        d, alpha : ndarray, shape (N,)
            [m] and [rad].
        """
        if mode not in ("drive", "turn"):
            raise ValueError(f"mode must be 'drive' or 'turn' for the state machine, got {mode!r}")
        alpha = np.zeros(n)
        if mode == "turn":  # a heading error well inside TURN: halfway from tol + h to π
            alpha = alpha + 0.5 * (gains["tol"] + gains["hysteresis"] + math.pi)
        return np.ones(n), alpha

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
        """TURN or DRIVE by ``|α|`` against ``tol ± hysteresis``; memory: the mode.

        Parameters
        ----------
        x : casadi.SX, shape (5,)
            State ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : casadi.SX, shape (2,)
            Target point [m].
        memory : casadi.SX, shape (m,)
            The packed memory vector (``m = memory_size``: the mode).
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
        err = ca.fabs(alpha)
        tol, h = gains["tol"], gains["hysteresis"]
        mode = memory[0]
        enter_turn = err > tol + h
        leave_turn = err <= tol - h
        turn = ca.if_else(
            mode == int(Mode.TURN),
            ca.logic_not(leave_turn),
            ca.if_else(mode == int(Mode.DRIVE), enter_turn, err > tol),
        )
        v = ca.if_else(turn, 0.0, gains["k_drive_lin"] * d)
        omega = ca.if_else(turn, gains["k_turn"] * alpha, gains["k_drive_ang"] * alpha)
        new_mode = ca.if_else(turn, float(Mode.TURN), float(Mode.DRIVE))
        return ca.vertcat(v, omega), new_mode

    def init(self, n: int) -> StateMachineMemory:
        """Mode UNSET: the first tick decides by ``|α| > tol``.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        StateMachineMemory
            Every robot's mode UNSET.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return StateMachineMemory(np.full(n, Mode.UNSET, dtype=np.int8))
