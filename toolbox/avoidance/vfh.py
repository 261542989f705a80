"""The vector-field-histogram filter, SPEC (16)-(17), with its circular gap search."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import ANGLE_EPS, ScanFilter, Tick, filter_params
from toolbox.geometry import check_robots, wrap_angle
from toolbox.kernels import vfh_step
from toolbox.params import VFHParams
from toolbox.sensors import Scan

__all__ = ["VFH", "Gaps", "VFHMemory", "find_gap", "polar_histogram"]


class VFHMemory(NamedTuple):
    """What the VFH filter logs each tick (it remembers nothing between ticks).

    Attributes
    ----------
    histogram : ndarray, shape (n, n_bins)
        Polar obstacle density ``h[k] = Σ 1/r_i`` of (16) [1/m].
    active : ndarray of bool, shape (n,)
        A bin overlapping the front sector is not free: (17) replaces the command.
    gap_start : ndarray of int, shape (n,)
        First bin of the chosen gap (counter-clockwise); ``-1`` when no bin is free.
    gap_width : ndarray of int, shape (n,)
        Bins in the chosen gap; 0 when no bin is free.
    gap_angle : ndarray, shape (n,)
        ``θ_gap``, the chosen gap's centre in the body frame [rad]; 0 when no bin is free.
    stopped : ndarray of bool, shape (n,)
        The emergency stop zeroed ``v``.
    """

    histogram: NDArray[np.float64]
    active: NDArray[np.bool_]
    gap_start: NDArray[np.int_]
    gap_width: NDArray[np.int_]
    gap_angle: NDArray[np.float64]
    stopped: NDArray[np.bool_]


class Gaps(NamedTuple):
    """The gap :func:`find_gap` chose for each robot.

    Attributes
    ----------
    start : ndarray of int, shape (n,)
        First bin of the gap (counter-clockwise order); ``-1`` when no bin is free.
    width : ndarray of int, shape (n,)
        Number of bins; 0 when no bin is free.
    angle : ndarray, shape (n,)
        Centre angle ``-π + w (start + width / 2)`` wrapped to ``[-π, π)`` [rad]; 0 when none.
    found : ndarray of bool, shape (n,)
        Some bin is free.
    """

    start: NDArray[np.int_]
    width: NDArray[np.int_]
    angle: NDArray[np.float64]
    found: NDArray[np.bool_]


def polar_histogram(scan: Scan, n_bins: int, r_det: float) -> NDArray[np.float64]:
    """Polar obstacle density of SPEC (16): ``h[k] = Σ 1/r_i`` over returns in bin ``k``.

    Bin ``k`` covers body-frame angles ``[-π + w k, -π + w (k + 1))``, ``w = 2π / n_bins``; only
    returns with ``r_i < r_det`` count, and rays with no return never do.

    Parameters
    ----------
    scan : Scan
        Ranges ``(n, n_rays)``.
    n_bins : int
        Number of bins (SPEC: 36).
    r_det : float
        Detection radius [m].

    Returns
    -------
    ndarray, shape (n, n_bins)
        Densities [1/m].

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.05]])  # one thin post ahead
    >>> h = polar_histogram(scan, 36, 2.0)
    >>> np.flatnonzero(h[0]).tolist(), float(h[0, 18])  # φ = 0 is the start of bin 18
    ([18], 1.0526)
    """
    width = 2.0 * np.pi / n_bins
    # Slack so a ray exactly on a bin edge (every other ray at 72 rays and 36 bins) lands in
    # the bin it starts, as SPEC's half-open bins say, whatever its last floating-point bit.
    k = np.floor((scan.angles + np.pi) / width + ANGLE_EPS).astype(int) % n_bins
    scan = scan.conservative  # SPEC §8: a reading that cannot be trusted is an obstacle
    near = (~scan.no_return) & (scan.ranges < r_det)
    weight = np.where(near, 1.0 / np.where(near, scan.ranges, 1.0), 0.0)  # (n, n_rays)
    onehot = k[:, None] == np.arange(n_bins)[None, :]  # (n_rays, n_bins)
    return np.asarray(weight @ onehot)


def find_gap(
    free: NDArray[np.bool_],
    target_angle: NDArray[np.float64],
    rule: str = "widest",
) -> Gaps:
    """Choose a gap, a circular run of consecutive free bins, for each robot (SPEC §4).

    ``"widest"`` (the seed's rule): the widest gap; ties go to the gap whose centre is nearest
    the target direction. ``"nearest_to_target"`` (VFH+-style): the gap nearest the target
    direction, distance 0 when the direction lies inside it; ties go to the wider gap, then to
    the nearer centre. Remaining ties go to the gap starting first counter-clockwise after the
    first occupied bin (deterministic). A histogram with every bin free is one gap of all
    bins.

    Parameters
    ----------
    free : ndarray of bool, shape (n, n_bins)
        Free bins; bin ``k`` covers ``[-π + w k, -π + w (k + 1))``.
    target_angle : ndarray, shape (n,)
        Target direction in the body frame [rad].
    rule : {"widest", "nearest_to_target"}
        Selection rule.

    Returns
    -------
    Gaps
        The chosen gap of each robot: start bin, width in bins, centre angle, and whether
        any bin was free.

    Examples
    --------
    A gap that wraps across ±180°: bins 34, 35, 0, 1 free out of 36, bins 17-19 free too.

    >>> free = np.zeros((1, 36), dtype=bool)
    >>> free[0, [34, 35, 0, 1, 17, 18, 19]] = True
    >>> g = find_gap(free, np.zeros(1))
    >>> int(g.start[0]), int(g.width[0]), float(np.degrees(g.angle[0]))
    (34, 4, -180.0)
    >>> int(find_gap(free, np.zeros(1), "nearest_to_target").start[0])
    17
    """
    if rule not in ("widest", "nearest_to_target"):
        raise ValueError(f"find_gap rule must be 'widest' or 'nearest_to_target', got {rule!r}")
    free = np.asarray(free, dtype=bool)
    n, m = free.shape
    w = 2.0 * np.pi / m
    found = np.asarray(free.any(axis=1))
    # Rotate each row to start just after its first occupied bin: no run then wraps, and the
    # last bin of the rotated row is occupied (a row with every bin free is one run of m).
    first_blocked = np.argmax(~free, axis=1)
    all_free = free.all(axis=1)
    offset = np.where(all_free, 0, first_blocked + 1)
    order = (offset[:, None] + np.arange(m)[None, :]) % m  # rotated position -> bin
    rot = np.take_along_axis(free, order, axis=1)
    starts = rot & ~np.concatenate([np.zeros((n, 1), dtype=bool), rot[:, :-1]], axis=1)
    # Length of a run = distance from its start to the next occupied position.
    pos = np.arange(m)[None, :]
    blocked_at = np.where(rot, m, pos)
    next_blocked = np.minimum.accumulate(blocked_at[:, ::-1], axis=1)[:, ::-1]
    length = np.where(starts, next_blocked - pos, 0)
    start_bin = order  # bin index of each rotated position
    centre = wrap_angle(-np.pi + w * (start_bin + length / 2.0))
    beta = np.asarray(target_angle, dtype=float)[:, None]
    centre_dist = np.abs(wrap_angle(centre - beta))
    # Distance from the target direction to the arc [start, start + length) of the gap.
    off = np.mod(beta - (-np.pi + w * start_bin), 2.0 * np.pi)
    span = w * length
    arc_dist = np.where(off <= span, 0.0, np.minimum(off - span, 2.0 * np.pi - off))
    keys = (-length, centre_dist) if rule == "widest" else (arc_dist, -length, centre_dist)
    pick = _lexicographic_argmin(keys, starts)
    rows = np.arange(n)
    width = np.where(found, length[rows, pick], 0)
    return Gaps(
        start=np.where(found, start_bin[rows, pick], -1),
        width=width,
        angle=np.where(found, centre[rows, pick], 0.0),
        found=found,
    )


def _lexicographic_argmin(
    keys: tuple[NDArray[np.float64] | NDArray[np.int_], ...], candidate: NDArray[np.bool_]
) -> NDArray[np.int_]:
    """Per row, the first candidate column that minimises ``keys`` lexicographically."""
    keep = candidate.copy()
    for key in keys:
        k = np.where(keep, key.astype(float), np.inf)
        best = k.min(axis=1, keepdims=True)
        keep &= k == best
    return np.argmax(keep, axis=1)


class VFH(ScanFilter[VFHMemory]):
    """Vector field histogram between controller and clamp, SPEC (16)-(17).

    Each tick: the histogram ``h`` of (16); bins with ``h[k] < h_free`` are free. Avoidance is
    active when a bin overlapping the front sector ``|φ| <= front_half_angle`` is not free;
    then::

        ω = k_gap θ_gap,   v = speed_factor · v_cmd                     (17)

    with ``θ_gap`` the centre of the gap chosen by ``gap_rule`` (:func:`find_gap`); otherwise
    the command passes. Then the emergency stop
    (:func:`~toolbox.avoidance.base.emergency_stop`).

    Decisions of ours where SPEC is silent: a bin "overlaps" the front sector when the two
    share an arc of positive length (bins 15-20 of 36, ``[-30°, 30°)``), so that a bin
    touching the sector at one end point does not count; with no free bin at all there is no
    direction to steer to, so ``v = 0`` and ``ω`` passes (the emergency stop's convention).

    Parameters
    ----------
    params : VFHParams, optional
        Zones, bins, ``h_free``, gains and ``gap_rule``; SPEC defaults when omitted.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> f = VFH()
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.3]])  # a post 0.7 m ahead
    >>> cmd, mem = f.step(np.array([[0.5, 0.0]]), scan, np.zeros((1, 5)), np.array([[5.0, 0.0]]),
    ...                   f.init(1))
    >>> bool(mem.active[0]), float(np.degrees(mem.gap_angle[0]))  # widest gap: behind it
    (True, -180.0)
    >>> cmd  # v = 0.7 v_cmd, ω = 0.8 θ_gap
    array([[ 0.35  , -2.5133]])
    """

    name = "vfh"
    #: Budget (:mod:`toolbox.budget`): wall time per robot and tick [s] and memory per robot
    #: besides the logs [bytes], measured and rounded up (see the module's tables).
    tick_seconds = 100e-6
    robot_bytes = 8192

    def __init__(self, params: VFHParams | None = None) -> None:
        self.params = params = filter_params(params, VFHParams, "VFH")
        m = params.n_bins
        w = 2.0 * np.pi / m
        lo = -np.pi + w * np.arange(m)
        a = params.front_half_angle
        #: Bins sharing an arc of positive length with the front sector.
        self.front_bins = (lo < a - ANGLE_EPS) & (lo + w > -a + ANGLE_EPS)
        self._tables: tuple[NDArray[Any], ...] | None = None

    def _bins(self, angles: NDArray[np.float64]) -> NDArray[np.int64]:
        """Each ray's histogram bin, as :func:`polar_histogram` finds it (kept per angles)."""
        kept = self._tables
        if kept is not None and kept[0] is angles:  # a scan's angles: one array per sensor
            return kept[1]
        if kept is None or not np.array_equal(kept[2], angles):
            width = 2.0 * np.pi / self.params.n_bins
            # A non-finite angle gets bin 0 (its scan stops the robot: Scan.geometry_ok).
            finite = np.where(np.isfinite(angles), angles, 0.0)
            bins = (
                np.floor((finite + np.pi) / width + ANGLE_EPS).astype(np.int64) % self.params.n_bins
            )
            kept = (angles, bins, angles.copy())
        self._tables = (angles, *kept[1:])
        return kept[1]

    def init(self, n: int) -> VFHMemory:
        """Memory of ``n`` robots before their first tick: an empty histogram, inactive.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        VFHMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return VFHMemory(
            histogram=np.zeros((n, self.params.n_bins)),
            active=np.zeros(n, dtype=bool),
            gap_start=np.full(n, -1),
            gap_width=np.zeros(n, dtype=int),
            gap_angle=np.zeros(n),
            stopped=np.zeros(n, dtype=bool),
        )

    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], VFHMemory]:
        """SPEC (16)-(17) on the tick's conservative reading, before the emergency stop."""
        cmd, scan, state, target = tick[:4]
        p = self.params
        stopped = np.zeros(cmd.shape[0], dtype=bool)
        # The rule in one compiled pass (its numpy reference is in the tests).
        out, hist, active, start, width, angle = vfh_step(
            scan.ranges,
            scan.no_return,
            self._bins(scan.angles),
            state,
            target,
            cmd,
            self.front_bins,
            n_bins=p.n_bins,
            h_free=p.h_free,
            r_det=p.zones.r_det,
            widest=p.gap_rule == "widest",
            speed_factor=p.speed_factor,
            k_gap=p.k_gap,
        )
        return out, VFHMemory(hist, active, start, width, angle, stopped)
