"""The one-tick invariance check of the ``qp`` safety filter, on sampled states.

States are drawn near one circular obstacle (disc clearance up to ``max_clearance``, any
heading, speeds anywhere in the robot's box, a nominal command anywhere in the box), scanned
by the LiDAR, and kept only where every barrier ``h_i`` is non-negative. One tick later under
the filter's command (clamped and stepped through the model's RK4 step, as the simulator does)
the barrier is evaluated again on the same returns; :func:`invariance_check` counts the states
where some ``h_i < 0`` and sorts them by the filter's status on that tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.safety_filter import STATUSES, SafetyFilter, barrier_rows
from toolbox.geometry import State
from toolbox.model import BatchStep, rk4
from toolbox.params import LidarParams, QPParams
from toolbox.sensors import lidar_scan

__all__ = ["InvarianceResult", "invariance_check"]


@dataclass(frozen=True)
class InvarianceResult:
    """What :func:`invariance_check` found.

    Attributes
    ----------
    n : int
        States kept (every ``h_i >= 0``).
    drawn : int
        States drawn before the ``h >= 0`` filter.
    violated : int
        States with some ``h_i < 0`` after one tick.
    violated_by_status : dict of str to int
        ``violated`` split by the filter's status on that tick.
    status_counts : dict of str to int
        Every kept state's status.
    min_h_after : float
        The smallest ``h_i`` after one tick over all states [m].
    collisions : int
        States whose disc overlaps the obstacle after the tick.
    """

    n: int
    drawn: int
    violated: int
    violated_by_status: dict[str, int]
    status_counts: dict[str, int]
    min_h_after: float
    collisions: int

    def numbers(self) -> dict[str, Any]:
        """What a report quotes of the check.

        Returns
        -------
        dict
            ``states``, ``drawn``, ``violated``, ``violated_by_status``, ``status_counts``,
            ``min_h_after_m`` [m] and ``collisions``.
        """
        return {
            "states": self.n,
            "drawn": self.drawn,
            "violated": self.violated,
            "violated_by_status": self.violated_by_status,
            "status_counts": self.status_counts,
            "min_h_after_m": self.min_h_after,
            "collisions": self.collisions,
        }


def _draw(
    rng: np.random.Generator, n: int, params: QPParams, max_clearance: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    robot = params.robot
    radius = rng.uniform(0.15, 0.4, n)
    gap = rng.uniform(0.0, max_clearance, n)
    bearing = rng.uniform(-np.pi, np.pi, n)
    dist = radius + robot.robot_radius + gap
    state = np.zeros((n, 5))
    state[:, State.X] = -dist * np.cos(bearing)
    state[:, State.Y] = -dist * np.sin(bearing)
    state[:, State.THETA] = rng.uniform(-np.pi, np.pi, n)
    state[:, State.V] = rng.uniform(-robot.v_max, robot.v_max, n)
    state[:, State.OMEGA] = rng.uniform(-robot.omega_max, robot.omega_max, n)
    obstacles = np.zeros((n, 1, 3))
    obstacles[:, 0, 2] = radius
    box = np.array([robot.v_max, robot.omega_max])
    command = rng.uniform(-box, box, (n, 2))
    return state, obstacles, command


def invariance_check(
    n: int = 100_000,
    *,
    params: QPParams | None = None,
    lidar: LidarParams | None = None,
    seed: int = 0,
    max_clearance: float = 1.0,
    chunk: int = 5_000,
) -> InvarianceResult:
    """Count the sampled states that one tick under the ``qp`` filter takes out of ``h >= 0``.

    Parameters
    ----------
    n : int
        States to keep (drawn in chunks until ``n`` have every ``h_i >= 0``).
    params : QPParams, optional
        The filter; SPEC defaults when omitted (the symmetry rule acts on no state here: every
        state is on its first tick).
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    seed : int
        Seed of the generator of states.
    max_clearance : float
        Largest disc clearance to the obstacle drawn [m].
    chunk : int
        States per batch.

    Returns
    -------
    InvarianceResult

    Examples
    --------
    >>> r = invariance_check(200, chunk=200)
    >>> r.n, r.collisions
    (200, 0)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"invariance_check n must be an integer >= 1, got {n!r}")
    p = params or QPParams()
    lidar = lidar or LidarParams()
    rng = np.random.default_rng(seed)
    filt = SafetyFilter(p)
    box = np.array([p.robot.v_max, p.robot.omega_max])
    kept = drawn = violated = collisions = 0
    min_after = np.inf
    by_status = np.zeros(len(STATUSES), dtype=int)
    violated_status = np.zeros(len(STATUSES), dtype=int)
    steps: dict[int, BatchStep] = {}
    while kept < n:
        state, obstacles, command = _draw(rng, chunk, p, max_clearance)
        drawn += chunk
        scan = lidar_scan(state[:, :3], obstacles, lidar)
        use = ~scan.no_return & (scan.ranges < p.zones.r_det)
        points = scan.points
        h0, _, _ = barrier_rows(state, points, p, model=filt.model)
        ok = np.all(~use | (h0 >= 0), axis=1)
        sel = np.flatnonzero(ok)[: n - kept]
        m = sel.size
        if m == 0:
            continue
        sub_scan = type(scan)(scan.ranges[sel], scan.no_return[sel], scan.angles, scan.poses[sel])
        out, mem = filt.step(command[sel], sub_scan, state[sel], np.zeros((m, 2)), filt.init(m))
        if m not in steps:
            steps[m] = BatchStep(rk4(filt.model, p.dt), m)
        nxt = steps[m](state[sel], np.clip(out, -box, box), p.robot.model_parameters)
        h1, _, _ = barrier_rows(nxt, points[sel], p, model=filt.model)
        h1 = np.where(use[sel], h1, np.inf)
        worst = h1.min(axis=1)
        bad = worst < 0
        violated += int(bad.sum())
        np.add.at(violated_status, mem.status[bad], 1)
        np.add.at(by_status, mem.status, 1)
        min_after = min(min_after, float(worst.min()))
        centre_gap = np.hypot(nxt[:, State.X], nxt[:, State.Y]) - obstacles[sel, 0, 2]
        collisions += int(np.sum(centre_gap < p.robot.robot_radius))
        kept += m
    return InvarianceResult(
        n=kept,
        drawn=drawn,
        violated=violated,
        violated_by_status={s: int(c) for s, c in zip(STATUSES, violated_status, strict=True)},
        status_counts={s: int(c) for s, c in zip(STATUSES, by_status, strict=True)},
        min_h_after=min_after,
        collisions=collisions,
    )
