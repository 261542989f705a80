"""The sector filter SPEC calls DWA, eqs. (14)-(15)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import ANGLE_EPS, ScanFilter, Tick, filter_params
from toolbox.geometry import Input, check_robots
from toolbox.params import DWAParams
from toolbox.sensors import Scan

__all__ = ["DWA", "DWAMemory", "sector_ranges"]


class DWAMemory(NamedTuple):
    """What the DWA filter logs each tick (it remembers nothing between ticks).

    Attributes
    ----------
    r_front, r_left, r_right : ndarray, shape (n,)
        Minimum range in each sector [m]; ``inf`` when the sector has no return.
    side : ndarray of int, shape (n,)
        Side the turn term of (15) pushes toward: ``+1`` left, ``-1`` right, ``0`` inactive.
    speed_factor : ndarray, shape (n,)
        ``clip((r_front - r_crit) / r_warn, 0, 1)`` while active, 1 otherwise [-].
    active : ndarray of bool, shape (n,)
        ``r_front < r_det``.
    stopped : ndarray of bool, shape (n,)
        The emergency stop zeroed ``v``.
    """

    r_front: NDArray[np.float64]
    r_left: NDArray[np.float64]
    r_right: NDArray[np.float64]
    side: NDArray[np.int8]
    speed_factor: NDArray[np.float64]
    active: NDArray[np.bool_]
    stopped: NDArray[np.bool_]


def sector_ranges(
    scan: Scan, front_half_angle: float, side_angle: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Minimum range of the front, left and right sectors of SPEC §4 [m].

    Front ``|φ| <= front_half_angle``, left ``front_half_angle < φ <= side_angle``, right
    ``-side_angle <= φ < -front_half_angle`` (body frame, left positive). Rays with no return
    are left out; a sector without a return reads ``inf``.

    Parameters
    ----------
    scan : Scan
        Ranges ``(n, n_rays)``.
    front_half_angle, side_angle : float
        Sector limits [rad] (SPEC: 30° and 90°).

    Returns
    -------
    r_front, r_left, r_right : ndarray, shape (n,)
        Each sector's smallest range [m]; ``inf`` without a return.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[0.0, 1.0, 0.2]])  # surface 0.8 m to the left
    >>> [float(r[0]) for r in sector_ranges(scan, np.radians(30), np.radians(90))]
    [inf, 0.8, inf]
    """
    phi = scan.angles
    front = np.abs(phi) <= front_half_angle + ANGLE_EPS
    left = (phi > front_half_angle + ANGLE_EPS) & (phi <= side_angle + ANGLE_EPS)
    right = (phi >= -side_angle - ANGLE_EPS) & (phi < -front_half_angle - ANGLE_EPS)
    scan = scan.conservative  # SPEC §8: a reading that cannot be trusted is an obstacle
    r = np.where(scan.no_return, np.inf, scan.ranges)
    r_front, r_left, r_right = (
        np.asarray(np.where(sector, r, np.inf).min(axis=1, initial=np.inf))
        for sector in (front, left, right)
    )
    return r_front, r_left, r_right


class DWA(ScanFilter[DWAMemory]):
    """Sector-based avoidance, SPEC (14)-(15) (the seed calls it DWA; it samples no windows).

    If the front sector's minimum range ``r_front < r_det``::

        v_safe = v_cmd · clip((r_front - r_crit) / r_warn, 0, 1)          (14)
        ω_safe = ω_cmd ± k_turn / max(r_front, r_floor)                  (15)

    the sign toward the side sector with the larger minimum range (left positive); otherwise
    the command passes. Then the emergency stop
    (:func:`~toolbox.avoidance.base.emergency_stop`).

    SPEC §4 decision: (14) is clipped to 1; the seed's unclipped factor exceeds 1 for
    ``r_front > r_crit + r_warn`` and would speed the robot up near an obstacle. Decision of
    ours where SPEC is silent: when both side sectors read the same range (both empty, or a
    symmetric world) the turn goes left, SPEC's positive sense. (Breaking the tie toward the
    target's side instead chatters: turning left puts the target on the right, so the next
    tick turns right, and the robot ends up driving straight at the obstacle.)

    Parameters
    ----------
    params : DWAParams, optional
        Zones, ``k_turn``, ``r_floor`` and the sector limits; SPEC defaults when omitted.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> f = DWA()
    >>> world = [[1.2, 0.0, 0.2], [0.0, -0.8, 0.2]]  # 1 m ahead; 0.6 m to the right
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], world)
    >>> cmd, mem = f.step(np.array([[0.8, 0.0]]), scan, np.zeros((1, 5)), np.array([[5.0, 0.0]]),
    ...                   f.init(1))
    >>> cmd, int(mem.side[0])  # full speed at r_front = r_crit + r_warn; turn left by 1.5/1
    (array([[0.8, 1.5]]), 1)
    """

    name = "dwa"
    #: Budget (:mod:`toolbox.budget`): wall time per robot and tick [s] and memory per robot
    #: besides the logs [bytes], measured and rounded up (see the module's tables).
    tick_seconds = 100e-6
    robot_bytes = 8192

    def __init__(self, params: DWAParams | None = None) -> None:
        self.params = filter_params(params, DWAParams, "DWA")

    def init(self, n: int) -> DWAMemory:
        """Memory of ``n`` robots before their first tick: empty sectors, inactive.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        DWAMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return DWAMemory(
            r_front=np.full(n, np.inf),
            r_left=np.full(n, np.inf),
            r_right=np.full(n, np.inf),
            side=np.zeros(n, dtype=np.int8),
            speed_factor=np.ones(n),
            active=np.zeros(n, dtype=bool),
            stopped=np.zeros(n, dtype=bool),
        )

    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], DWAMemory]:
        """SPEC (14)-(15) on the tick's conservative reading, before the emergency stop."""
        command, scan = tick.command, tick.scan
        p, z = self.params, self.params.zones
        r_front, r_left, r_right = sector_ranges(scan, p.front_half_angle, p.side_angle)
        active = r_front < z.r_det
        side = np.where(r_right > r_left, -1, 1)  # ties go left
        side = np.where(active, side, 0).astype(np.int8)
        # SPEC §4 decision: clip (14) to 1 so the robot never speeds up near an obstacle.
        factor = np.where(active, np.clip((r_front - z.r_crit) / z.r_warn, 0.0, 1.0), 1.0)
        turn = np.where(active, side * p.k_turn / np.maximum(r_front, p.r_floor), 0.0)
        out = np.stack(
            [command[:, Input.V_CMD] * factor, command[:, Input.OMEGA_CMD] + turn],
            axis=1,
        )
        stopped = np.zeros(command.shape[0], dtype=bool)
        return out, DWAMemory(r_front, r_left, r_right, side, factor, active, stopped)
