"""The proportional controller ``v = Kp_lin d``, ``ω = Kp_ang α`` (SPEC §3)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.base import NoMemory, batch_gains
from toolbox.geometry import tracking_errors
from toolbox.params import PParams, check_dt

__all__ = ["PController"]


class PController:
    """Proportional control of distance and heading, SPEC §3.

    Parameters
    ----------
    params : PParams or sequence of PParams
        One gain set, or one per robot for a batch with different gains.
    dt : float
        Sample time [s]; the law is static, it is kept for the simulator's consistency check.

    Examples
    --------
    >>> ctrl = PController(PParams(kp_lin=1.0, kp_ang=2.0))
    >>> state, target = np.zeros((1, 5)), np.array([[0.0, 2.0]])
    >>> cmd, _ = ctrl.step(state, target, ctrl.init(1))
    >>> cmd  # d = 2, α = π/2
    array([[2.    , 3.1416]])
    """

    name = "p"

    def __init__(self, params: PParams | Sequence[PParams] | None = None, dt: float = 0.02) -> None:
        self.params, self.batch_size, self.gains = batch_gains(
            PParams() if params is None else params, PParams
        )
        self.dt = check_dt(dt, "PController dt")

    def init(self, n: int) -> NoMemory:
        """Empty memory: the law is static."""
        return NoMemory()

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: NoMemory
    ) -> tuple[NDArray[np.float64], NoMemory]:
        """Commands ``(n, 2)`` for states ``(n, 5)`` and targets ``(n, 2)``."""
        d, alpha = tracking_errors(state, target)
        g = self.gains
        return np.stack([g["kp_lin"] * d, g["kp_ang"] * alpha], axis=1), memory
