"""The TURN/DRIVE state machine of SPEC §3."""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.base import batch_gains
from toolbox.geometry import tracking_errors
from toolbox.params import StateMachineParams, check_dt

__all__ = ["Mode", "StateMachine", "StateMachineMemory"]


class Mode(IntEnum):
    """Modes of the state machine; ``UNSET`` before the first tick."""

    UNSET = -1
    DRIVE = 0
    TURN = 1


class StateMachineMemory(NamedTuple):
    """The mode of each robot, shape (n,), values of :class:`Mode`."""

    mode: NDArray[np.int8]


class StateMachine:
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

    def __init__(
        self,
        params: StateMachineParams | Sequence[StateMachineParams] | None = None,
        dt: float = 0.02,
    ) -> None:
        self.params, self.batch_size, self.gains = batch_gains(
            StateMachineParams() if params is None else params, StateMachineParams
        )
        self.dt = check_dt(dt, "StateMachine dt")

    def init(self, n: int) -> StateMachineMemory:
        """Mode UNSET: the first tick decides by ``|α| > tol``."""
        return StateMachineMemory(np.full(n, Mode.UNSET, dtype=np.int8))

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: StateMachineMemory
    ) -> tuple[NDArray[np.float64], StateMachineMemory]:
        """Commands ``(n, 2)`` for states ``(n, 5)`` and targets ``(n, 2)``."""
        d, alpha = tracking_errors(state, target)
        g = self.gains
        err = np.abs(alpha)
        tol, h = g["tol"], g["hysteresis"]
        enter_turn = err > tol + h
        leave_turn = err <= tol - h
        mode = memory.mode
        turn = np.where(
            mode == Mode.TURN, ~leave_turn, np.where(mode == Mode.DRIVE, enter_turn, err > tol)
        )
        v = np.where(turn, 0.0, g["k_drive_lin"] * d)
        omega = np.where(turn, g["k_turn"] * alpha, g["k_drive_ang"] * alpha)
        new_mode = np.where(turn, Mode.TURN, Mode.DRIVE).astype(np.int8)
        return np.stack([v, omega], axis=1), StateMachineMemory(new_mode)
