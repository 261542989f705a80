"""The potential-field filter, SPEC (12)-(13)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import ScanFilter, Tick, filter_params
from toolbox.geometry import Input, check_robots, wrap_angle
from toolbox.params import PotentialFieldParams

__all__ = ["PotentialField", "PotentialFieldMemory"]


class PotentialFieldMemory(NamedTuple):
    """What the potential-field filter logs each tick (it remembers nothing between ticks).

    Attributes
    ----------
    force : ndarray, shape (n, 2)
        Repulsive force ``F_rep = -Σ r̂_i / r_i²`` in the body frame ``[forward, left]``
        [1/m²], over returns with ``r_i < r_det``; zero when there is none.
    force_angle : ndarray, shape (n,)
        ``angle(F_rep)`` in the body frame, wrapped to ``[-π, π)`` [rad]; 0 when inactive.
    r_min : ndarray, shape (n,)
        Nearest return in any direction [m]; ``inf`` when the scan has no return.
    speed_factor : ndarray, shape (n,)
        ``clip((r_min - r_crit) / (r_warn - r_crit), 0, 1)`` [-].
    active : ndarray of bool, shape (n,)
        Some return lies within ``r_det`` (the steering term is applied).
    stopped : ndarray of bool, shape (n,)
        The emergency stop zeroed ``v``.
    """

    force: NDArray[np.float64]
    force_angle: NDArray[np.float64]
    r_min: NDArray[np.float64]
    speed_factor: NDArray[np.float64]
    active: NDArray[np.bool_]
    stopped: NDArray[np.bool_]


class PotentialField(ScanFilter[PotentialFieldMemory]):
    """Repulsive potential field between controller and clamp, SPEC (12)-(13).

    For each robot, over the returns ``i`` with ``r_i < r_det`` (rays with no return never
    count)::

        F_rep  = -Σ r̂_i / r_i²                     r̂_i = [cos φ_i, sin φ_i], body frame  (12)
        v_safe = v_cmd · clip((r_min - r_crit) / (r_warn - r_crit), 0, 1)
        ω_safe = ω_cmd + k_steer · angle(F_rep)     only while some r_i < r_det           (13)

    then the emergency stop (:func:`~toolbox.avoidance.base.emergency_stop`). ``r_min`` is the
    nearest return in any direction, as SPEC's decision reads, so a wall beside or behind the
    robot slows it too.

    Decision of ours: ``angle`` wraps to ``[-π, π)`` (:func:`~toolbox.geometry.wrap_angle`), so a
    force pointing straight backwards (a lone return dead ahead) reads ``-π`` and the robot
    turns right (clockwise); a symmetric choice would have to be arbitrary too, and this one
    is deterministic whatever the sign of a zero force component.

    Parameters
    ----------
    params : PotentialFieldParams, optional
        Zones and ``k_steer``; SPEC defaults when omitted.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> f = PotentialField()
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[0.0, 1.5, 0.5]])  # surface 1 m to the left
    >>> cmd, mem = f.step(np.array([[0.5, 0.0]]), scan, np.zeros((1, 5)), np.ones((1, 2)),
    ...                   f.init(1))
    >>> float(mem.r_min[0]), cmd  # far enough to keep full speed; pushed to the right
    (1.0, array([[ 0.5   , -1.5708]]))
    """

    name = "pf"
    #: Budget (:mod:`toolbox.budget`): wall time per robot and tick [s] and memory per robot
    #: besides the logs [bytes], measured and rounded up (see the module's tables).
    tick_seconds = 100e-6
    robot_bytes = 8192

    def __init__(self, params: PotentialFieldParams | None = None) -> None:
        self.params = filter_params(params, PotentialFieldParams, "PotentialField")

    def init(self, n: int) -> PotentialFieldMemory:
        """Memory of ``n`` robots before their first tick: no force, full speed.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        PotentialFieldMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return PotentialFieldMemory(
            force=np.zeros((n, 2)),
            force_angle=np.zeros(n),
            r_min=np.full(n, np.inf),
            speed_factor=np.ones(n),
            active=np.zeros(n, dtype=bool),
            stopped=np.zeros(n, dtype=bool),
        )

    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], PotentialFieldMemory]:
        """SPEC (12)-(13) on the tick's conservative reading, before the emergency stop."""
        command, scan = tick.command, tick.scan
        z = self.params.zones
        valid = ~scan.no_return
        r = scan.ranges
        near = valid & (r < z.r_det)
        inv_sq = np.where(near, 1.0 / np.where(near, r, 1.0) ** 2, 0.0)  # (n, n_rays)
        # Row sums, not a matrix-vector product: BLAS may round a row differently with the
        # batch's size, and a robot's run must not depend on the batch it is in.
        force = -np.stack(
            [
                np.sum(inv_sq * np.cos(scan.angles), axis=1),
                np.sum(inv_sq * np.sin(scan.angles), axis=1),
            ],
            axis=1,
        )
        active = np.asarray(near.any(axis=1))
        angle = np.where(active, wrap_angle(np.arctan2(force[:, 1], force[:, 0])), 0.0)
        r_min = np.where(valid, r, np.inf).min(axis=1)
        # SPEC §4 decision: the speed factor falls linearly from 1 at r_warn to 0 at r_crit.
        factor = np.clip((r_min - z.r_crit) / (z.r_warn - z.r_crit), 0.0, 1.0)
        out = np.stack(
            [
                command[:, Input.V_CMD] * factor,
                command[:, Input.OMEGA_CMD] + self.params.k_steer * angle,
            ],
            axis=1,
        )
        stopped = np.zeros(command.shape[0], dtype=bool)
        return out, PotentialFieldMemory(force, angle, r_min, factor, active, stopped)
