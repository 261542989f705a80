"""Pure pursuit toward a look-ahead point, SPEC (10)-(11)."""

from __future__ import annotations

import math
from typing import ClassVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.controllers.base import NoMemory
from toolbox.controllers.law import ApproachLaw, SymbolicController, error_expressions
from toolbox.geometry import check_robots
from toolbox.params import PurePursuitParams

__all__ = ["PurePursuit"]


class PurePursuit(SymbolicController):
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
    >>> import numpy as np
    >>> pp = PurePursuit(PurePursuitParams(lookahead=0.5, kp=0.6))
    >>> cmd, _ = pp.step(np.zeros((1, 5)), np.array([[0.3, 0.3]]), pp.init(1))
    >>> cmd  # d = 0.424 < L_d: v halved; ω = 2 sin(π/4) / 0.5
    array([[0.1273, 2.8284]])
    """

    name = "pp"
    params_type = PurePursuitParams
    memory_type = NoMemory
    #: Each steering is a law of its own for the analysis: ``pp_seed``, ``pp_curvature``.
    analysed_variants: ClassVar[dict[str, dict[str, str]]] = {
        "_seed": {"steering": "seed"},
        "_curvature": {"steering": "curvature"},
    }
    approach = ApproachLaw(gains=("lookahead", "kp"))  # inside L_d
    tick_seconds = 30e-6  # measured per robot and tick (toolbox.budget), rounded up
    robot_bytes = 4096

    @classmethod
    def operating_point(
        cls,
        n: int,
        gains: dict[str, NDArray[np.float64]],
        mode: str | None,
        distance: float | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Inside the near-goal region ``d < L_d``: at ``distance``, or at its edge.

        Parameters
        ----------
        n : int
            Number of gain points ``N``.
        gains : dict of str to ndarray, shape (N,)
            The numeric gains by name (``lookahead`` among them).
        mode : str or None
            Unused: pure pursuit has no modes.
        distance : float or None
            The distance ``0 < d <= L_d`` of the operating point [m]; the edge ``L_d`` when
            None.

        Returns
        -------
        d, alpha : ndarray, shape (N,)
            The distance, one rounding step inside ``L_d`` where it is on the edge, and a
            zero heading error.
        """
        look = gains["lookahead"]
        if distance is not None:
            if not (math.isfinite(distance) and np.all((distance > 0.0) & (distance <= look))):
                raise ValueError(
                    f"distance must be in (0, lookahead] m (the near-goal region of pure "
                    f"pursuit), got {distance!r}"
                )
            d_op = np.full(n, float(distance))
        else:
            d_op = np.where(look > 0, look, 1.0)
        # Inside the near-goal region d < L_d: at its edge, by one rounding step.
        return np.where(d_op >= look, np.nextafter(d_op, 0.0), d_op), np.zeros(n)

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
        """(11) ``v = Kp d`` (halved inside ``L_d``) and (10) or ``ω = v κ`` by ``steering``.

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
        lookahead = gains["lookahead"]
        v = gains["kp"] * d * ca.if_else(d < lookahead, 0.5, 1.0)  # (11)
        curvature = 2.0 * ca.sin(alpha) / lookahead
        (steering,) = variant
        omega = curvature if steering == "seed" else v * curvature  # (10) or ω = v κ
        return ca.vertcat(v, omega), memory

    @property
    def lookahead(self) -> float | NDArray[np.float64]:
        """Look-ahead distance ``L_d`` [m], a float or one per robot ``(n,)``."""
        return self.gains["lookahead"]

    def init(self, n: int) -> NoMemory:
        """Empty memory: the steering law is static (the path index is the target stage's).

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
