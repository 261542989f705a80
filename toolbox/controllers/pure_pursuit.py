"""Pure pursuit toward a look-ahead point, SPEC (10)-(11)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.base import NoMemory, batch_gains
from toolbox.geometry import tracking_errors
from toolbox.params import PurePursuitParams, check_dt

__all__ = ["PurePursuit"]


class PurePursuit:
    """Pure pursuit, SPEC (10)-(11).

    ``v = Kp d``, halved when ``d < L_d``; ``ω = 2 sin(α) / L_d`` (``steering="seed"``, SPEC
    (10) as written) or ``ω = v κ`` with ``κ = 2 sin(α) / L_d`` (``steering="curvature"``,
    the arc geometry the seed derives (10) from; ``v`` is this controller's own command,
    before the clamp). ``d`` and ``α`` are measured to the target the simulator hands in:
    the goal for point-to-point runs, the look-ahead point for a path (the first waypoint at
    least :attr:`lookahead` away, searched forward from the last one reached, see
    :func:`toolbox.trajectories.lookahead_index`).

    Parameters
    ----------
    params : PurePursuitParams or sequence of them
        One gain set, or one per robot (``steering`` must be the same for the whole batch).
    dt : float
        Sample time [s]; the law is static.

    Examples
    --------
    >>> pp = PurePursuit(PurePursuitParams(lookahead=0.5, kp=0.6))
    >>> cmd, _ = pp.step(np.zeros((1, 5)), np.array([[0.3, 0.3]]), pp.init(1))
    >>> cmd  # d = 0.424 < L_d: v halved; ω = 2 sin(π/4) / 0.5
    array([[0.1273, 2.8284]])
    """

    name = "pp"

    def __init__(
        self,
        params: PurePursuitParams | Sequence[PurePursuitParams] | None = None,
        dt: float = 0.02,
    ) -> None:
        self.params, self.batch_size, self.gains = batch_gains(
            PurePursuitParams() if params is None else params, PurePursuitParams
        )
        self.dt = check_dt(dt, "PurePursuit dt")

    @property
    def lookahead(self) -> float | NDArray[np.float64]:
        """Look-ahead distance ``L_d`` [m], a float or one per robot ``(n,)``."""
        return self.gains["lookahead"]

    def init(self, n: int) -> NoMemory:
        """Empty memory: the steering law is static (the path index is the target stage's)."""
        return NoMemory()

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: NoMemory
    ) -> tuple[NDArray[np.float64], NoMemory]:
        """Commands ``(n, 2)`` for states ``(n, 5)`` and look-ahead points ``(n, 2)``."""
        d, alpha = tracking_errors(state, target)
        g = self.gains
        lookahead = g["lookahead"]
        v = g["kp"] * d * np.where(d < lookahead, 0.5, 1.0)  # (11)
        curvature = 2.0 * np.sin(alpha) / lookahead
        omega = curvature if g["steering"] == "seed" else v * curvature  # (10) or ω = v κ
        return np.stack([v, omega], axis=1), memory
