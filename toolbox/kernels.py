"""Compiled loops for the numeric per-tick work that numpy does slowly.

The dynamics and the controller laws are CasADi Functions (:mod:`toolbox.model`,
:mod:`toolbox.controllers`). What is left per tick is geometry on the scan and the filters'
bookkeeping: distances from rollout points to returns, rays against circles, histograms,
the barrier's rows. numpy computes it with large temporaries and one pass per operation;
the loops here (compiled by numba, cached on disk beside the CasADi libraries of
:mod:`toolbox.codegen`) make one pass and allocate little. Each kernel's numpy reference
lives in the tests (``tests/references.py``), which hold the two to the same results.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic
from numpy.typing import NDArray

from toolbox.codegen import cache_dir

if not os.environ.get("NUMBA_CACHE_DIR"):
    # Numba's own setting, not the environment: the kernels below are cached beside the
    # CasADi libraries (it is read when each is decorated, so before them).
    numba.config.CACHE_DIR = str(cache_dir() / "numba")  # type: ignore[attr-defined]

__all__ = [
    "accumulate_tick",
    "clearances",
    "emergency_stop_kernel",
    "nearest_hits",
    "qp_binding",
    "qp_compiled_rows",
    "qp_pairs",
    "qp_rows",
    "qp_symmetry",
    "qp_tail",
    "rollout_distances",
    "shape_clearances",
    "shape_hits",
    "vfh_step",
]


@numba.njit(cache=True, nogil=True)
def _rollout_distances(
    rollouts: NDArray[np.float64],
    k: int,
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    has_return: NDArray[np.bool_],
    pad: float,
    nearest: NDArray[np.float64],
    last: NDArray[np.float64],
    start: NDArray[np.float64],
    extent: NDArray[np.float64],
) -> None:
    n, s = rollouts.shape[0], rollouts.shape[1]
    bx = np.empty(qx.shape[1])
    by = np.empty(qx.shape[1])
    px = np.empty(k)
    py = np.empty(k)
    d_min = np.empty(k)
    for i in range(n):
        far = 0.0
        for c in range(s):
            for t in range(k):
                px[t] = rollouts[i, c, t] - x0[i]
                py[t] = rollouts[i, c, k + t] - y0[i]
                far = max(far, px[t] * px[t] + py[t] * py[t])
        extent[i] = np.sqrt(far)
        reach = (extent[i] + pad) ** 2
        m = 0
        for j in range(qx.shape[1]):
            if has_return[i, j] and qx[i, j] * qx[i, j] + qy[i, j] * qy[i, j] <= reach:
                bx[m] = qx[i, j]
                by[m] = qy[i, j]
                m += 1
        for c in range(s):
            for t in range(k):
                px[t] = rollouts[i, c, t] - x0[i]
                py[t] = rollouts[i, c, k + t] - y0[i]
                d_min[t] = np.inf
            # Returns outside, points inside: an elementwise minimum, which vectorises
            # without reordering any arithmetic.
            for j in range(m):
                for t in range(k):
                    dx = px[t] - bx[j]
                    dy = py[t] - by[j]
                    d = dx * dx + dy * dy
                    if d < d_min[t]:
                        d_min[t] = d
            best = np.inf
            for t in range(k - 1):
                best = min(best, d_min[t])
            nearest[i, c] = best
            last[i, c] = d_min[k - 1]
            if c == 0:
                start[i] = d_min[0]


def rollout_distances(
    rollouts: NDArray[np.float64],
    k: int,
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    has_return: NDArray[np.bool_],
    pad: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Squared distances from rollouts to the nearest return that can matter, in one pass.

    A return counts when it lies within ``extent + pad`` of the robot, ``extent`` being the
    farthest rollout point from it (the numpy reference in the tests keeps the same
    returns).

    Parameters
    ----------
    rollouts : ndarray, shape (n, S, L)
        Per sample, ``x_0 .. x_{k-1}`` then ``y_0 .. y_{k-1}`` (more columns may follow)
        in the world frame [m].
    k : int
        Points per rollout.
    x0, y0 : ndarray, shape (n,)
        The robots' positions; distances are computed relative to them [m].
    qx, qy : ndarray, shape (n, R)
        Returns relative to the robots [m].
    has_return : ndarray of bool, shape (n, R)
        Rays that returned.
    pad : float
        Distance beyond the rollouts' extent within which returns count [m].

    Returns
    -------
    nearest : ndarray, shape (n, S)
        Smallest squared distance over the points ``0 .. k-2`` [m²] (``inf`` without
        returns).
    last : ndarray, shape (n, S)
        Squared distance of the last point [m²].
    start : ndarray, shape (n,)
        Squared distance of the first point of the first sample [m²].
    extent : ndarray, shape (n,)
        Farthest rollout point from the robot [m].

    Examples
    --------
    >>> line = np.array([[[0.0, 1.0, 2.0, 0.0, 0.0, 0.0]]])  # x then y of three points
    >>> nearest, last, start, extent = rollout_distances(
    ...     line, 3, np.zeros(1), np.zeros(1), np.array([[1.0]]), np.array([[1.0]]),
    ...     np.array([[True]]), 0.5)
    >>> float(nearest[0, 0]), float(last[0, 0]), float(start[0]), float(extent[0])
    (1.0, 2.0, 2.0, 2.0)
    """
    n, s = rollouts.shape[:2]
    nearest, last, start, extent = np.empty((n, s)), np.empty((n, s)), np.empty(n), np.empty(n)
    _rollout_distances(
        np.ascontiguousarray(rollouts, dtype=np.float64),
        int(k),
        np.ascontiguousarray(x0, dtype=np.float64),
        np.ascontiguousarray(y0, dtype=np.float64),
        np.ascontiguousarray(qx, dtype=np.float64),
        np.ascontiguousarray(qy, dtype=np.float64),
        np.ascontiguousarray(has_return, dtype=np.bool_),
        float(pad),
        nearest,
        last,
        start,
        extent,
    )
    return nearest, last, start, extent


@numba.njit(cache=True, nogil=True)
def _wrap(a: float) -> float:
    # toolbox.geometry.wrap_angle, element by element.
    if -np.pi <= a < np.pi:
        return a
    return ((a + np.pi) % (2.0 * np.pi)) - np.pi


@numba.njit(cache=True, nogil=True)
def _vfh(
    ranges: NDArray[np.float64],
    no_return: NDArray[np.bool_],
    bin_of_ray: NDArray[np.int64],
    state: NDArray[np.float64],
    target: NDArray[np.float64],
    cmd: NDArray[np.float64],
    h_free: float,
    r_det: float,
    front: NDArray[np.bool_],
    widest: bool,
    speed_factor: float,
    k_gap: float,
    out: NDArray[np.float64],
    hist: NDArray[np.float64],
    active: NDArray[np.bool_],
    gap_start: NDArray[np.int64],
    gap_width: NDArray[np.int64],
    gap_angle: NDArray[np.float64],
) -> None:
    n, n_rays = ranges.shape
    m = hist.shape[1]
    w = 2.0 * np.pi / m
    free = np.empty(m, dtype=np.bool_)
    for i in range(n):
        # The target's bearing in the body frame, as toolbox.geometry.tracking_errors.
        beta = _wrap(
            np.arctan2(target[i, 1] - state[i, 1], target[i, 0] - state[i, 0]) - state[i, 2]
        )
        for b in range(m):
            hist[i, b] = 0.0
        for r in range(n_rays):
            if not no_return[i, r] and ranges[i, r] < r_det:
                hist[i, bin_of_ray[r]] += 1.0 / ranges[i, r]
        any_free, all_free, first_blocked = False, True, -1
        act = False
        for b in range(m):
            free[b] = hist[i, b] < h_free
            any_free |= free[b]
            all_free &= free[b]
            if not free[b] and first_blocked < 0:
                first_blocked = b
            act |= front[b] and not free[b]
        offset = 0 if all_free else first_blocked + 1
        # The runs of free bins in rotated order; the first that wins lexicographically.
        best_len, best_start, best_centre = 0, -1, 0.0
        best_arc, best_dist = np.inf, np.inf
        p = 0
        while p < m:
            if not free[(offset + p) % m]:
                p += 1
                continue
            q = p
            while q < m and free[(offset + q) % m]:
                q += 1
            length, start = q - p, (offset + p) % m
            centre = _wrap(-np.pi + w * (start + length / 2.0))
            dist = abs(_wrap(centre - beta))
            off = (beta - (-np.pi + w * start)) % (2.0 * np.pi)
            span = w * length
            arc = 0.0 if off <= span else min(off - span, 2.0 * np.pi - off)
            if widest:
                better = (
                    best_start < 0 or length > best_len or (length == best_len and dist < best_dist)
                )
            else:
                better = (
                    best_start < 0
                    or arc < best_arc
                    or (
                        arc == best_arc
                        and (length > best_len or (length == best_len and dist < best_dist))
                    )
                )
            if better:
                best_len, best_start, best_centre = length, start, centre
                best_arc, best_dist = arc, dist
            p = q
        v, om = cmd[i, 0], cmd[i, 1]
        if act:
            if any_free:
                v, om = speed_factor * v, k_gap * best_centre
            else:
                v = 0.0
        out[i, 0], out[i, 1] = v, om
        active[i] = act
        gap_start[i] = best_start if any_free else -1
        gap_width[i] = best_len if any_free else 0
        gap_angle[i] = best_centre if any_free else 0.0


def vfh_step(
    ranges: NDArray[np.float64],
    no_return: NDArray[np.bool_],
    bin_of_ray: NDArray[np.int64],
    state: NDArray[np.float64],
    target: NDArray[np.float64],
    command: NDArray[np.float64],
    front: NDArray[np.bool_],
    *,
    n_bins: int,
    h_free: float,
    r_det: float,
    widest: bool,
    speed_factor: float,
    k_gap: float,
) -> tuple[NDArray[Any], ...]:
    """The VFH filter's rule in one compiled pass: (16), the gap, (17).

    Held by the tests to its numpy reference (the histogram of
    :func:`toolbox.avoidance.vfh.polar_histogram`, the gap of
    :func:`toolbox.avoidance.vfh.find_gap`), with the bins and the front sector precomputed
    by the filter; the emergency stop follows, as for every filter
    (:func:`emergency_stop_kernel`).

    Parameters
    ----------
    ranges, no_return : ndarray, shape (n, n_rays)
        The scan.
    bin_of_ray : ndarray of int, shape (n_rays,)
        Histogram bin of each ray.
    state : ndarray, shape (n, 5)
        States (their poses give the target's bearing in the body frame).
    target : ndarray, shape (n, 2)
        Targets [m].
    command : ndarray, shape (n, 2)
        ``[v_cmd, ω_cmd]``.
    front : ndarray of bool, shape (n_bins,)
        Bins that overlap the front sector.
    n_bins : int
        Histogram bins over the full circle.
    h_free : float
        A bin is free when its density is below it [1/m].
    r_det : float
        Only returns nearer than it enter the histogram [m].
    widest : bool
        The ``"widest"`` gap rule; ``"nearest_to_target"`` when False.
    speed_factor : float
        ``v = speed_factor v_cmd`` while avoiding [-].
    k_gap : float
        Gain of ``ω = k_gap θ_gap`` [1/s].

    Returns
    -------
    tuple of ndarray
        ``command (n, 2), histogram (n, n_bins), active, gap_start, gap_width, gap_angle``,
        as :class:`toolbox.avoidance.vfh.VFHMemory`.
    """
    n = ranges.shape[0]
    out = np.empty((n, 2))
    hist = np.empty((n, n_bins))
    active = np.empty(n, dtype=np.bool_)
    gap_start, gap_width = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    gap_angle = np.empty(n)
    _vfh(
        np.ascontiguousarray(ranges, dtype=np.float64),
        np.ascontiguousarray(no_return, dtype=np.bool_),
        bin_of_ray,
        np.ascontiguousarray(state, dtype=np.float64),
        np.ascontiguousarray(target, dtype=np.float64),
        np.ascontiguousarray(command, dtype=np.float64),
        float(h_free),
        float(r_det),
        front,
        bool(widest),
        float(speed_factor),
        float(k_gap),
        out,
        hist,
        active,
        gap_start,
        gap_width,
        gap_angle,
    )
    return out, hist, active, gap_start, gap_width, gap_angle


@numba.njit(cache=True, nogil=True)
def _emergency_stop(
    ranges: NDArray[np.float64],
    no_return: NDArray[np.bool_],
    angles: NDArray[np.float64],
    r_crit: float,
    ahead_to: float,
    behind_from: float,
    blind: bool,
    cmd: NDArray[np.float64],
    stopped: NDArray[np.bool_],
) -> None:
    n, n_rays = ranges.shape
    for i in range(n):
        v = cmd[i, 0]
        bad = not np.isfinite(v)
        if bad:
            v = 0.0
        if not np.isfinite(cmd[i, 1]):
            cmd[i, 1] = 0.0
        stop = False
        if blind:
            stop = v != 0.0
        else:
            if v != 0.0:
                for r in range(n_rays):
                    if no_return[i, r] or not ranges[i, r] < r_crit:
                        continue
                    phi = abs(angles[r])
                    if (v > 0.0 and phi <= ahead_to) or (v < 0.0 and phi >= behind_from):
                        stop = True
                        break
            stop = stop or bad
        stopped[i] = stop
        cmd[i, 0] = 0.0 if stop else v


def emergency_stop_kernel(
    command: NDArray[np.float64],
    ranges: NDArray[np.float64],
    no_return: NDArray[np.bool_],
    angles: NDArray[np.float64],
    *,
    r_crit: float,
    ahead_to: float,
    behind_from: float,
    blind: bool,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The emergency stop of SPEC §4 in one compiled pass.

    The pass behind :func:`toolbox.avoidance.emergency_stop` (its numpy reference is in the
    tests): on a conservative reading of the scan, ``v = 0`` where a return with
    ``r < r_crit`` lies in the cone ahead (``|φ| <= ahead_to``) and ``v > 0``, or behind
    (``|φ| >= behind_from``) and ``v < 0``; a non-finite ``v`` or ``ω`` becomes 0 (a
    non-finite ``v`` counts as stopped).

    Parameters
    ----------
    command : ndarray, shape (n, 2)
        Filtered ``[v, ω]`` [m/s, rad/s].
    ranges, no_return : ndarray, shape (n, n_rays)
        The conservative reading of the scan.
    angles : ndarray, shape (n_rays,)
        Ray angles [rad].
    r_crit : float
        Radius of the stop [m].
    ahead_to, behind_from : float
        The cones' bounds on ``|φ|`` [rad], their slack included.
    blind : bool
        No direction is known to be clear (the scan's geometry cannot be read, or its noise
        is wider than the zones): every nonzero ``v`` stops.

    Returns
    -------
    command : ndarray, shape (n, 2)
        A new array, ``v`` zeroed where the stop holds.
    stopped : ndarray of bool, shape (n,)
        Where the stop zeroed ``v`` (or ``v`` was not finite).
    """
    cmd = np.array(command, dtype=np.float64, order="C")
    stopped = np.empty(cmd.shape[0], dtype=np.bool_)
    _emergency_stop(
        np.ascontiguousarray(ranges, dtype=np.float64),
        np.ascontiguousarray(no_return, dtype=np.bool_),
        np.ascontiguousarray(angles, dtype=np.float64),
        float(r_crit),
        float(ahead_to),
        float(behind_from),
        bool(blind),
        cmd,
        stopped,
    )
    return cmd, stopped


@numba.njit(cache=True, nogil=True)
def _nearest_hits(
    pose: NDArray[np.float64],
    obs: NDArray[np.float64],
    angles: NDArray[np.float64],
    range_max: float,
    nearest: NDArray[np.float64],
) -> None:
    n, k = nearest.shape
    m = obs.shape[1]
    step = 2.0 * np.pi / k
    shared = obs.shape[0] == 1
    cos_phi, sin_phi = np.cos(angles), np.sin(angles)
    for i in range(n):
        cos_th, sin_th = np.cos(pose[i, 2]), np.sin(pose[i, 2])
        for r in range(k):
            nearest[i, r] = np.inf
        o = 0 if shared else i
        inside = False
        for j in range(m):
            radius = obs[o, j, 2]
            if radius <= 0:
                continue  # padding
            wx = obs[o, j, 0] - pose[i, 0]
            wy = obs[o, j, 1] - pose[i, 1]
            dist2 = wx * wx + wy * wy
            if dist2 <= radius * radius:
                inside = True
                break
            dist = np.sqrt(dist2)
            if dist - radius > range_max:
                continue
            bearing = np.arctan2(wy, wx) - pose[i, 2]
            half = np.arcsin(min(radius / dist, 1.0))
            first = int(np.floor((bearing - half + np.pi) / step))
            last = int(np.ceil((bearing + half + np.pi) / step))
            count = min(last - first + 1, k)
            for c in range(count):
                ray = (first + c) % k
                # The ray's direction, cos and sin of θ + φ by the sum formulas.
                ux = cos_th * cos_phi[ray] - sin_th * sin_phi[ray]
                uy = sin_th * cos_phi[ray] + cos_th * sin_phi[ray]
                along = wx * ux + wy * uy
                across = wx * uy - wy * ux
                disc = radius * radius - across * across
                t_near = along - np.sqrt(max(disc, 0.0))
                if disc >= 0 and t_near >= 0 and t_near < nearest[i, ray]:
                    nearest[i, ray] = t_near
        if inside:
            for r in range(k):
                nearest[i, r] = 0.0


def nearest_hits(
    pose: NDArray[np.float64],
    obs: NDArray[np.float64],
    angles: NDArray[np.float64],
    range_max: float,
) -> NDArray[np.float64]:
    """Nearest intersection per ray in one compiled pass (``inf`` for none), ``(n, n_rays)``.

    Behind :func:`toolbox.sensors.lidar_scan` (its numpy reference is in the tests): the
    same window of rays per (robot, circle) pair, circles beyond ``range_max`` skipped.

    Parameters
    ----------
    pose : ndarray, shape (n, 3)
        Sensor poses.
    obs : ndarray, shape (1, m, 3) or (n, m, 3)
        Circles; radius 0 is padding.
    angles : ndarray, shape (n_rays,)
        Ray angles in the body frame [rad].
    range_max : float
        Range limit [m].

    Returns
    -------
    ndarray, shape (n, n_rays)
        Distance from the sensor to the nearest circle along each ray [m]; ``inf`` where the
        ray meets none, 0 on every ray of a sensor inside a circle.
    """
    nearest = np.empty((pose.shape[0], angles.size))
    _nearest_hits(
        np.ascontiguousarray(pose, dtype=np.float64),
        np.ascontiguousarray(obs, dtype=np.float64),
        np.ascontiguousarray(angles, dtype=np.float64),
        float(range_max),
        nearest,
    )
    return nearest


@numba.njit(cache=True, nogil=True)
def _clearances(
    pos: NDArray[np.float64],
    obs: NDArray[np.float64],
    world: NDArray[np.int64],
    radius: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    for i in range(pos.shape[0]):
        w = world[i]
        best = np.inf
        for j in range(obs.shape[1]):
            r = obs[w, j, 2]
            if r <= 0:
                continue  # padding
            dx = obs[w, j, 0] - pos[i, 0]
            dy = obs[w, j, 1] - pos[i, 1]
            # hypot(dx, dy) >= |dx|, |dy| in floating point too, and subtraction rounds
            # monotonically: a circle whose bound is no nearer cannot be the nearest.
            if abs(dx) - r >= best or abs(dy) - r >= best:
                continue
            gap = np.hypot(dx, dy) - r
            if gap < best:
                best = gap
        out[i] = best - radius[i]


def clearances(
    positions: NDArray[np.float64],
    obs: NDArray[np.float64],
    world: NDArray[np.int64],
    radius: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Gap between each robot disc and the nearest circle in one compiled pass, ``(n,)``.

    The compiled pass of :func:`toolbox.world.clearance` (its reference in the tests), the same
    arithmetic term by term: ``min_j (hypot(c_j - p) - R_j) - robot_radius`` over the circles
    of radius > 0. A circle is skipped without its square root when one coordinate alone
    puts it no nearer than the nearest so far, so a large world costs a few operations per
    circle. Each robot reads its own world by index, so a batch of robots in a few worlds
    (or the live rows of a batch) is checked without copying the worlds.

    Parameters
    ----------
    positions : ndarray, shape (n, 2) or (n, 5)
        Robot centres ``[x, y, ...]`` [m].
    obs : ndarray, shape (w, m, 3)
        Worlds of circles ``[x, y, radius]`` [m]; radius 0 is padding.
    world : ndarray of int, shape (n,)
        Index into ``obs`` of each robot's world.
    radius : ndarray, shape (n,)
        Robot disc radius [m].

    Returns
    -------
    ndarray, shape (n,)
        Clearance [m]; negative means overlap (a collision), ``inf`` with no circle.

    Examples
    --------
    >>> obs = np.array([[[1.0, 0.0, 0.5], [5.0, 0.0, 1.0]]])
    >>> clearances(np.array([[0.0, 0.0], [4.5, 0.0]]), obs, np.zeros(2, dtype=np.int64),
    ...            np.array([0.2, 0.2]))
    array([ 0.3, -0.7])
    """
    out = np.empty(positions.shape[0])
    _clearances(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(obs, dtype=np.float64),
        np.ascontiguousarray(world, dtype=np.int64),
        np.ascontiguousarray(radius, dtype=np.float64),
        out,
    )
    return out


@numba.njit(cache=True, nogil=True)
def accumulate_tick(
    who: NDArray[np.int64],
    before: NDArray[np.float64],
    after: NDArray[np.float64],
    raw: NDArray[np.float64],
    filtered: NDArray[np.float64],
    command: NDArray[np.float64],
    gap: NDArray[np.float64],
    limits: NDArray[np.float64],
    clamp: bool,
    dt: float,
    wheel_base: float,
    change_tol: float,
    totals: NDArray[np.float64],
    ticks: NDArray[np.int64],
) -> None:
    """One tick of :class:`toolbox.metrics.MetricAccumulator` (its numpy reference: the tests).

    ``totals`` is ``(n, 10)``: path, minimum gap, the speed two states back, jerk sum and
    peak, angular acceleration sum and peak, effort sum, changed ticks, wall time (unused
    here); ``ticks`` the ticks counted so far. Each expression is the numpy one's.
    """
    for r in range(who.size):
        i = who[r]
        totals[i, 0] += np.hypot(after[r, 0] - before[r, 0], after[r, 1] - before[r, 1])
        totals[i, 1] = min(totals[i, 1], gap[r])
        acc = abs((after[r, 4] - before[r, 4]) / dt)
        totals[i, 5] += acc
        totals[i, 6] = max(totals[i, 6], acc)
        if ticks[i] >= 1:
            second = abs((after[r, 3] - 2.0 * before[r, 3] + totals[i, 2]) / dt**2)
        else:
            second = 0.0
        totals[i, 3] += second
        totals[i, 4] = max(totals[i, 4], second)
        totals[i, 2] = before[r, 3]
        half = 0.5 * wheel_base * command[r, 1]
        left, right = command[r, 0] - half, command[r, 0] + half
        totals[i, 7] += 0.5 * (left**2 + right**2)
        changed = False
        for c in range(2):
            seen = raw[r, c]
            if clamp:
                seen = min(max(seen, -limits[i, c]), limits[i, c])
            if abs(filtered[r, c] - seen) > change_tol:
                changed = True
        if changed:
            totals[i, 8] += 1.0
        ticks[i] += 1


@numba.njit(cache=True, nogil=True)
def _qp_low(
    h0: NDArray[np.float64],
    part: NDArray[np.bool_],
    robot: NDArray[np.int64],
    points: NDArray[np.float64],
    state: NDArray[np.float64],
    radius: float,
    h_low: NDArray[np.float64],
    min_h: NDArray[np.float64],
    inside: NDArray[np.int64],
) -> int:
    min_h[:] = np.inf
    count = 0
    for j in range(robot.size):
        low = np.inf
        for k in range(2):
            if part[j, k] and h0[j, k] < low:
                low = h0[j, k]
        h_low[j] = low
        i = robot[j]
        if low < min_h[i]:
            min_h[i] = low
        if low < 0 and part[j, 1]:
            dx, dy = points[j, 0] - state[i, 0], points[j, 1] - state[i, 1]
            if np.hypot(dx, dy) >= radius:
                inside[count] = j
                count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _qp_binding(
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
    g: NDArray[np.float64],
    keep: NDArray[np.bool_],
    robot: NDArray[np.int64],
    ref: NDArray[np.float64],
    decay: float,
    relief: float,
    box: NDArray[np.float64],
    rb: NDArray[np.int64],
    g_n: NDArray[np.float64],
    b_n: NDArray[np.float64],
    violation: NDArray[np.float64],
    broken: NDArray[np.bool_],
    bounds: NDArray[np.int64],
) -> int:
    count = 0
    broken[:] = False
    for r in range(h0.size):
        if not keep[r]:
            continue
        cap = 0.0 if h0[r] < 0 else -relief
        b = decay * h0[r] - h1[r]
        if cap < b:  # np.minimum's: a NaN stays NaN (and then binds nothing)
            b = cap
        if not (-(abs(g[r, 0]) * box[0] + abs(g[r, 1]) * box[1]) < b):
            continue
        norm = np.hypot(g[r, 0], g[r, 1])
        i = robot[r // 2]
        rb[count] = i
        g_n[count, 0], g_n[count, 1] = g[r, 0] / norm, g[r, 1] / norm
        b_n[count] = b / norm
        violation[count] = b_n[count] - (g_n[count, 0] * ref[i, 0] + g_n[count, 1] * ref[i, 1])
        if violation[count] > 0:
            broken[i] = True
        count += 1
    # bounds[i] = the first row of robot i (rows are sorted by robot).
    j = 0
    for i in range(bounds.size):
        while j < count and rb[j] < i:
            j += 1
        bounds[i] = j
    return count


def qp_binding(
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
    g: NDArray[np.float64],
    keep: NDArray[np.bool_],
    robot: NDArray[np.int64],
    ref: NDArray[np.float64],
    gamma: float,
    relief: float,
    box: NDArray[np.float64],
) -> tuple[NDArray[Any], ...]:
    """The ``qp`` filter's binding rows, normalised, and how far the nominal command breaks them.

    The pass of :func:`toolbox.avoidance.safety_filter._binding_rows` and the lines
    of :meth:`~toolbox.avoidance.SafetyFilter.step` after it.

    Parameters
    ----------
    h0, h1 : ndarray, shape (2 m,)
        ``h(x)`` and ``h(x⁺(0))`` of each row (two per pair, pair by pair) [m].
    g : ndarray, shape (2 m, 2)
        Each row's gradient in ``u``.
    keep : ndarray of bool, shape (2 m,)
        Rows that are barrier rows.
    robot : ndarray of int, shape (m,)
        Each pair's robot, sorted.
    ref : ndarray, shape (n, 2)
        The nominal commands.
    gamma, relief : float
        As :class:`toolbox.params.QPParams`.
    box : ndarray, shape (2,)
        ``[v_max, ω_max]``.

    Returns
    -------
    tuple of ndarray
        ``rb`` (each binding row's robot), ``g_n``, ``b_n`` (the rows ``g_n · u >= b_n``),
        ``violation`` (``b_n - g_n · ref``), ``broken`` (n,) (robots whose nominal command
        breaks a row) and ``bounds`` (n + 1,) (robot ``i``'s rows are
        ``bounds[i]:bounds[i + 1]``).
    """
    rows, n = h0.size, ref.shape[0]
    rb, g_n = np.empty(rows, dtype=np.int64), np.empty((rows, 2))
    b_n, violation = np.empty(rows), np.empty(rows)
    broken, bounds = np.empty(n, dtype=np.bool_), np.empty(n + 1, dtype=np.int64)
    count = _qp_binding(
        np.ascontiguousarray(h0, dtype=np.float64),
        np.ascontiguousarray(h1, dtype=np.float64),
        np.ascontiguousarray(g, dtype=np.float64),
        np.ascontiguousarray(keep, dtype=np.bool_),
        np.ascontiguousarray(robot, dtype=np.int64),
        np.ascontiguousarray(ref, dtype=np.float64),
        1.0 - float(gamma),
        float(relief),
        np.ascontiguousarray(box, dtype=np.float64),
        rb,
        g_n,
        b_n,
        violation,
        broken,
        bounds,
    )
    return rb[:count], g_n[:count], b_n[:count], violation[:count], broken, bounds


@numba.njit(cache=True, nogil=True)
def _qp_symmetry(
    cmd: NDArray[np.float64],
    held: NDArray[np.bool_],
    side_in: NDArray[np.int8],
    side_ticks_in: NDArray[np.int64],
    held_ticks: NDArray[np.int64],
    back_in: NDArray[np.int64],
    freer: NDArray[np.int8],
    use_freer: bool,
    turn_rate: float,
    back_off_speed: float,
    keep_side: int,
    stuck: int,
    back_for: int,
    box: NDArray[np.float64],
    ref: NDArray[np.float64],
    side: NDArray[np.int8],
    side_ticks: NDArray[np.int64],
    back: NDArray[np.int64],
) -> bool:
    choose_any = False
    for i in range(cmd.shape[0]):
        s = side_in[i] if side_ticks_in[i] > 0 else 0
        if held[i] and s == 0:
            choose_any = True
            if use_freer:
                s = freer[i]
        side[i] = s
        side_ticks[i] = keep_side if held[i] else max(side_ticks_in[i] - 1, 0)
        back[i] = back_for if held_ticks[i] >= stuck else back_in[i]
        w = s * turn_rate if (held[i] or back[i] > 0) else cmd[i, 1]
        v = -back_off_speed if back[i] > 0 else cmd[i, 0]
        ref[i, 0] = min(max(v, -box[0]), box[0])
        ref[i, 1] = min(max(w, -box[1]), box[1])
    return choose_any


def qp_symmetry(
    cmd: NDArray[np.float64],
    held: NDArray[np.bool_],
    side: NDArray[np.int8],
    side_ticks: NDArray[np.int_],
    held_ticks: NDArray[np.int_],
    back_ticks: NDArray[np.int_],
    freer: Callable[[], NDArray[np.int8]],
    *,
    turn_rate: float,
    back_off_speed: float,
    keep_side: int,
    stuck: int,
    back_for: int,
    box: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], NDArray[np.int64]]:
    """The ``qp`` filter's symmetry rule: the nominal command handed to the QP, and its state.

    The rule of ``SafetyFilter._reference`` in one pass (its numpy reference is in the tests).

    Parameters
    ----------
    cmd : ndarray, shape (n, 2)
        The nominal commands.
    held, side, side_ticks, held_ticks, back_ticks : ndarray, shape (n,)
        Last tick's rule state (``SafetyFilterMemory``).
    freer : callable
        ``freer() -> (n,)`` the freer side of each robot, called only when a robot chooses.
    turn_rate, back_off_speed : float
        As :class:`toolbox.params.QPParams`.
    keep_side, stuck, back_for : int
        Ticks a side is kept, held ticks before backing off, ticks of backing off.
    box : ndarray, shape (2,)
        ``[v_max, ω_max]``.

    Returns
    -------
    tuple of ndarray
        ``ref`` (n, 2), ``side``, ``side_ticks``, ``back_ticks`` (n,).
    """
    n = cmd.shape[0]
    args = (
        np.ascontiguousarray(cmd, dtype=np.float64),
        np.ascontiguousarray(held, dtype=np.bool_),
        np.ascontiguousarray(side, dtype=np.int8),
        np.ascontiguousarray(side_ticks, dtype=np.int64),
        np.ascontiguousarray(held_ticks, dtype=np.int64),
        np.ascontiguousarray(back_ticks, dtype=np.int64),
    )
    ref, out_side = np.empty((n, 2)), np.empty(n, dtype=np.int8)
    out_ticks, out_back = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    rest = (float(turn_rate), float(back_off_speed), int(keep_side), int(stuck), int(back_for))
    outs = (np.ascontiguousarray(box, dtype=np.float64), ref, out_side, out_ticks, out_back)
    if _qp_symmetry(*args, np.zeros(n, dtype=np.int8), False, *rest, *outs):
        # A robot chooses its side: the freer one, from the scan (rare, so computed only now).
        sides = np.ascontiguousarray(freer(), dtype=np.int8)
        _qp_symmetry(*args, sides, True, *rest, *outs)
    return ref, out_side, out_ticks, out_back


@numba.njit(cache=True, nogil=True)
def _qp_tail(
    out: NDArray[np.float64],
    given: NDArray[np.float64],
    v_nom: NDArray[np.float64],
    valid: NDArray[np.bool_],
    back: NDArray[np.int64],
    held_ticks_in: NDArray[np.int64],
    held_ratio: float,
    held: NDArray[np.bool_],
    held_ticks: NDArray[np.int64],
    back_after: NDArray[np.int64],
    intervention: NDArray[np.float64],
) -> None:
    for i in range(out.shape[0]):
        # Backing off is not being held: the hold count restarts after it.
        h = valid[i] and not back[i] > 0 and v_nom[i] > 0 and out[i, 0] < held_ratio * v_nom[i]
        held[i] = h
        held_ticks[i] = held_ticks_in[i] + 1 if h else 0
        back_after[i] = max(back[i] - 1, 0)
        intervention[i] = np.hypot(out[i, 0] - given[i, 0], out[i, 1] - given[i, 1])


def qp_tail(
    out: NDArray[np.float64],
    given: NDArray[np.float64],
    v_nom: NDArray[np.float64],
    valid: NDArray[np.bool_],
    back_ticks: NDArray[np.int_],
    held_ticks: NDArray[np.int_],
    held_ratio: float,
) -> tuple[NDArray[Any], ...]:
    """The ``qp`` filter's bookkeeping after the solve: held, the counts, the intervention.

    The books of ``SafetyFilter._close`` in one pass (its numpy reference is in the tests).

    Parameters
    ----------
    out, given : ndarray, shape (n, 2)
        The filtered and the (finite) nominal commands.
    v_nom : ndarray, shape (n,)
        The controller's ``v``.
    valid : ndarray of bool, shape (n,)
        Robots with finite inputs.
    back_ticks, held_ticks : ndarray of int, shape (n,)
        This tick's back-off count and last tick's hold count.
    held_ratio : float
        As :class:`toolbox.params.QPParams`.

    Returns
    -------
    tuple of ndarray
        ``held``, ``held_ticks``, ``back_ticks`` (after the tick) and ``intervention``,
        each (n,).
    """
    n = out.shape[0]
    held, new_held = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.int64)
    back_after, intervention = np.empty(n, dtype=np.int64), np.empty(n)
    _qp_tail(
        np.ascontiguousarray(out, dtype=np.float64),
        np.ascontiguousarray(given, dtype=np.float64),
        np.ascontiguousarray(v_nom, dtype=np.float64),
        np.ascontiguousarray(valid, dtype=np.bool_),
        np.ascontiguousarray(back_ticks, dtype=np.int64),
        np.ascontiguousarray(held_ticks, dtype=np.int64),
        float(held_ratio),
        held,
        new_held,
        back_after,
        intervention,
    )
    return held, new_held, back_after, intervention


@numba.njit(cache=True, nogil=True)
def _qp_pairs(
    cmd: NDArray[np.float64],
    state: NDArray[np.float64],
    poses: NDArray[np.float64],
    use: NDArray[np.bool_],
    lost_who: NDArray[np.int64],
    lost_col: NDArray[np.int64],
    lost_xy: NDArray[np.float64],
    reach: float,
    source: NDArray[np.float64],
    shadow_from: int,
) -> tuple[Any, ...]:
    n, cols = use.shape
    valid = np.empty(n, dtype=np.bool_)
    every = True
    for i in range(n):
        ok = True
        for a in (cmd[i, 0], cmd[i, 1], poses[i, 0], poses[i, 1], poses[i, 2]):
            ok = ok and np.isfinite(a)
        for c in range(5):
            ok = ok and np.isfinite(state[i, c])
        valid[i] = ok
        every = every and ok
    # Two passes, so that the pairs' arrays are allocated at their size (a run's memory
    # estimate counts them), not at every column of every robot.
    mask = use.copy()
    for j in range(lost_who.size):
        i = lost_who[j]
        dx, dy = lost_xy[j, 0] - state[i, 0], lost_xy[j, 1] - state[i, 1]
        mask[i, lost_col[j]] = np.hypot(dx, dy) < reach
    m = 0
    for i in range(n):
        if not valid[i]:
            mask[i] = False
            continue
        for col in range(cols):
            m += mask[i, col]
    robot, ray = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    points, part = np.empty((m, 2)), np.empty((m, 2), dtype=np.bool_)
    m = 0
    for i in range(n):
        for col in range(cols):
            if mask[i, col]:
                robot[m], ray[m] = i, col
                points[m, 0], points[m, 1] = source[i, col, 0], source[i, col, 1]
                part[m, 0], part[m, 1] = True, col < shadow_from
                m += 1
    return valid, every, robot, ray, points, part


def qp_pairs(
    cmd: NDArray[np.float64],
    state: NDArray[np.float64],
    poses: NDArray[np.float64],
    use: NDArray[np.bool_],
    lost_who: NDArray[np.int_],
    lost_col: NDArray[np.int_],
    lost_xy: NDArray[np.float64],
    reach: float,
    source: NDArray[np.float64],
    shadow_from: int,
) -> tuple[Any, ...]:
    """The ``qp`` filter's valid robots and its (robot, point) pairs of one tick, in one call.

    A part of the ``qp`` filter's rule (its numpy reference is in the tests): the inputs
    checked and the pairs picked. A robot is valid where its command, state and
    scan pose are all finite. Its pairs are the scan's points in ``use`` and the held points
    the latest scan lacks where within ``reach`` of the robot, robot by robot and column by
    column (``np.nonzero``'s order), with their points and row parts; an invalid robot has
    none.

    Parameters
    ----------
    cmd : ndarray, shape (n, 2)
        Commands.
    state : ndarray, shape (n, 5)
        States.
    poses : ndarray, shape (n, 3)
        Scan poses.
    use : ndarray of bool, shape (n, c)
        The points in use whatever the pose.
    lost_who, lost_col : ndarray of int, shape (l,)
        The held points the latest scan lacks: robot and column.
    lost_xy : ndarray, shape (l, 2)
        Their positions [m].
    reach : float
        ``QPParams.return_range`` [m].
    source : ndarray, shape (n, c, 2)
        Every column's point [m].
    shadow_from : int
        The first shadow column (its points have the stopping path's row only).

    Returns
    -------
    tuple
        ``valid`` (n,) and whether every robot is valid, then ``robot``, ``ray`` (m,),
        ``points`` (m, 2) and ``part`` (m, 2).
    """
    valid, every, robot, ray, points, part = _qp_pairs(
        np.ascontiguousarray(cmd, dtype=np.float64),
        np.ascontiguousarray(state, dtype=np.float64),
        np.ascontiguousarray(poses, dtype=np.float64),
        np.ascontiguousarray(use, dtype=np.bool_),
        np.ascontiguousarray(lost_who, dtype=np.int64),
        np.ascontiguousarray(lost_col, dtype=np.int64),
        np.ascontiguousarray(lost_xy, dtype=np.float64).reshape(-1, 2),
        float(reach),
        np.ascontiguousarray(source, dtype=np.float64),
        int(shadow_from),
    )
    return valid, bool(every), robot, ray, points, part


@numba.njit(cache=True, nogil=True)
def _qp_rows_arrays(m: int, n: int) -> tuple[Any, ...]:
    """The output arrays of :func:`_qp_rows` for ``m`` pairs of ``n`` robots."""
    h_low, min_h, inside = np.empty(m), np.empty(n), np.empty(m, dtype=np.int64)
    rb, g_n = np.empty(2 * m, dtype=np.int64), np.empty((2 * m, 2))
    b_n, violation = np.empty(2 * m), np.empty(2 * m)
    broken, bounds = np.empty(n, dtype=np.bool_), np.empty(n + 1, dtype=np.int64)
    return h_low, min_h, inside, rb, g_n, b_n, violation, broken, bounds


@numba.njit(cache=True, nogil=True)
def _qp_rows(
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
    g: NDArray[np.float64],
    part: NDArray[np.bool_],
    robot: NDArray[np.int64],
    points: NDArray[np.float64],
    state: NDArray[np.float64],
    radius: float,
    ref: NDArray[np.float64],
    decay: float,
    relief: float,
    box: NDArray[np.float64],
    h_low: NDArray[np.float64],
    min_h: NDArray[np.float64],
    inside: NDArray[np.int64],
    rb: NDArray[np.int64],
    g_n: NDArray[np.float64],
    b_n: NDArray[np.float64],
    violation: NDArray[np.float64],
    broken: NDArray[np.bool_],
    bounds: NDArray[np.int64],
) -> tuple[int, int]:
    n_inside = _qp_low(h0, part, robot, points, state, radius, h_low, min_h, inside)
    if n_inside:
        return n_inside, 0
    m = robot.size
    count = _qp_binding(
        h0.reshape(2 * m),
        h1.reshape(2 * m),
        g.reshape(2 * m, 2),
        part.reshape(2 * m),
        robot,
        ref,
        decay,
        relief,
        box,
        rb,
        g_n,
        b_n,
        violation,
        broken,
        bounds,
    )
    return 0, count


def _call_c_typing(typingctx: Any, address: Any, arg: Any, res: Any, iw: Any, w: Any) -> Any:
    """Call a CasADi function's C entry point at ``address`` from compiled code.

    ``int f(const double** arg, double** res, casadi_int* iw, double* w, int mem)``, every
    argument given as an integer address (``array.ctypes.data``), ``mem`` 0; returns ``f``'s
    status. The address is a run-time value, so a kernel that calls it stays cacheable.
    """
    sig = types.int32(address, arg, res, iw, w)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        pointer = ir.IntType(8).as_pointer()
        fn_type = ir.FunctionType(ir.IntType(32), [pointer] * 4 + [ir.IntType(32)])
        fn = builder.inttoptr(args[0], fn_type.as_pointer())
        pointers = [builder.inttoptr(a, pointer) for a in args[1:]]
        return builder.call(fn, [*pointers, ir.Constant(ir.IntType(32), 0)])

    return sig, codegen


_call_c: Any = intrinsic(_call_c_typing)


@numba.njit(cache=True, nogil=True)
def _qp_compiled_rows(
    sweeps_fn: int,
    rows_fn: int,
    sizes: NDArray[np.int64],
    state: NDArray[np.float64],
    p: NDArray[np.float64],
    c: NDArray[np.float64],
    points: NDArray[np.float64],
    robot: NDArray[np.int64],
    part: NDArray[np.bool_],
    radius: float,
    ref: NDArray[np.float64],
    decay: float,
    relief: float,
    box: NDArray[np.float64],
) -> tuple[Any, ...]:
    n, m, width = state.shape[0], robot.size, sizes[2]
    # CasADi's calling convention: arrays of input and output pointers, and work arrays.
    arg, res = np.zeros(sizes[0], dtype=np.intp), np.zeros(sizes[1], dtype=np.intp)
    iw, w = np.zeros(max(sizes[3], 1), dtype=np.int64), np.zeros(max(sizes[4], 1))
    caps = np.empty((n, width))
    swept = np.zeros(n, dtype=np.bool_)
    for j in range(m):
        i = robot[j]
        if not swept[i]:  # a robot's sweeps once, for its first pair
            swept[i] = True
            pi = p[i] if p.shape[0] == n else p[0]  # per robot, or shared
            arg[0], arg[1], arg[2] = state[i].ctypes.data, pi.ctypes.data, c.ctypes.data
            res[0] = caps[i].ctypes.data
            _call_c(sweeps_fn, arg.ctypes.data, res.ctypes.data, iw.ctypes.data, w.ctypes.data)
    h0, h1, g = np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2, 2))
    for j in range(m):
        arg[0], arg[1], arg[2] = points[j].ctypes.data, caps[robot[j]].ctypes.data, c.ctypes.data
        res[0], res[1], res[2] = h0[j].ctypes.data, h1[j].ctypes.data, g[j].ctypes.data
        _call_c(rows_fn, arg.ctypes.data, res.ctypes.data, iw.ctypes.data, w.ctypes.data)
    h_low, min_h, inside, rb, g_n, b_n, violation, broken, bounds = _qp_rows_arrays(m, n)
    n_inside, count = _qp_rows(
        h0, h1, g, part, robot, points, state, radius, ref, decay, relief, box,
        h_low, min_h, inside, rb, g_n, b_n, violation, broken, bounds,
    )  # fmt: skip
    return (
        h0, h1, g, h_low, min_h, inside[:n_inside], n_inside,
        rb[:count], g_n[:count], b_n[:count], violation[:count], broken, bounds,
    )  # fmt: skip


def qp_compiled_rows(
    sweeps: Any,
    rows: Any,
    width: int,
    state: NDArray[np.float64],
    p: NDArray[np.float64],
    c: NDArray[np.float64],
    points: NDArray[np.float64],
    robot: NDArray[np.int64],
    part: NDArray[np.bool_],
    radius: float,
    ref: NDArray[np.float64],
    gamma: float,
    relief: float,
    box: NDArray[np.float64],
) -> tuple[Any, ...]:
    """The ``qp`` filter's pair rows and :func:`qp_rows` in one compiled call.

    The filter's CasADi functions of the sweeps and of the pair rows, compiled to C
    (:func:`toolbox.codegen.c_entry`), are called from the loop itself, robot by robot and
    pair by pair: the same C code as the mapped calls of the filter's other path (so the same
    numbers, bit for bit), without the Python between the three steps.

    Parameters
    ----------
    sweeps, rows : toolbox.codegen.CEntry
        The entries of the filter's ``robot_sweeps`` ``(x, p, c) -> sweeps`` and
        ``pair_rows`` ``(q, sweeps, c) -> (h0, h1, g)``.
    width : int
        The length of one robot's sweeps (the first function's output).
    state : ndarray, shape (n, 5)
        States.
    p : ndarray, shape (n, 3) or (3,)
        The model's parameters, per robot or shared.
    c : ndarray, shape (4,)
        The barrier's constants.
    points, robot, part : ndarray
        The pairs of :func:`qp_pairs`: points (m, 2), robots (m,), row parts (m, 2).
    radius : float
        The robot's radius [m].
    ref : ndarray, shape (n, 2)
        The nominal commands.
    gamma, relief : float
        As :class:`toolbox.params.QPParams`.
    box : ndarray, shape (2,)
        ``[v_max, ω_max]``.

    Returns
    -------
    tuple
        ``h0``, ``h1`` (m, 2) and ``g`` (m, 2, 2) of :func:`qp_rows`'s inputs, then its
        results: ``h_low``, ``min_h``, ``inside`` and the six arrays of :func:`qp_binding`
        (None where some pair lies inside the margin).
    """
    sizes = np.array(
        [max(sweeps.sz_arg, rows.sz_arg), max(sweeps.sz_res, rows.sz_res), int(width),
         max(sweeps.sz_iw, rows.sz_iw), max(sweeps.sz_w, rows.sz_w)],
        dtype=np.int64,
    )  # fmt: skip
    out = _qp_compiled_rows(
        sweeps.address,
        rows.address,
        sizes,
        np.ascontiguousarray(state, dtype=np.float64),
        np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(c, dtype=np.float64),
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(robot, dtype=np.int64),
        np.ascontiguousarray(part, dtype=np.bool_),
        float(radius),
        np.ascontiguousarray(ref, dtype=np.float64),
        1.0 - float(gamma),
        float(relief),
        np.ascontiguousarray(box, dtype=np.float64),
    )
    h0, h1, g, h_low, min_h, inside, n_inside = out[:7]
    return h0, h1, g, h_low, min_h, inside, None if n_inside else out[7:]


def qp_rows(
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
    g: NDArray[np.float64],
    part: NDArray[np.bool_],
    robot: NDArray[np.int64],
    points: NDArray[np.float64],
    state: NDArray[np.float64],
    radius: float,
    ref: NDArray[np.float64],
    gamma: float,
    relief: float,
    box: NDArray[np.float64],
) -> tuple[Any, ...]:
    """The ``qp`` filter's lowest rows, then, when no pair lies inside the margin, its binding rows.

    A part of the ``qp`` filter's rule (its numpy reference is in the tests): from the pairs'
    rows to the binding rows (:func:`qp_binding` alone serves a tick whose pairs get flanks
    first), in one call.

    Parameters
    ----------
    h0, h1 : ndarray, shape (m, 2)
        ``h(x)`` and ``h(x⁺(0))`` of each pair's parts [m].
    g : ndarray, shape (m, 2, 2)
        Their gradients in ``u``.
    part : ndarray of bool, shape (m, 2)
        Which parts are barrier rows.
    robot : ndarray of int, shape (m,)
        Each pair's robot, sorted.
    points : ndarray, shape (m, 2)
        Each pair's point [m].
    state : ndarray, shape (n, 5)
        States.
    radius : float
        The robot's radius [m].
    ref : ndarray, shape (n, 2)
        The nominal commands.
    gamma, relief : float
        As :class:`toolbox.params.QPParams`.
    box : ndarray, shape (2,)
        ``[v_max, ω_max]``.

    Returns
    -------
    tuple
        ``h_low`` (m,), the lower barrier row of each pair (``inf`` with none); ``min_h``
        (n,), each robot's lowest row; ``inside``, the pairs with a row below zero, a capsule
        row and the point outside the disc; then the six arrays of
        :func:`qp_binding`, or None for them where some pair lies inside the margin (the
        caller adds its flanks first).
    """
    h_low, min_h, inside, rb, g_n, b_n, violation, broken, bounds = _qp_rows_arrays(
        robot.size, ref.shape[0]
    )
    n_inside, count = _qp_rows(
        np.ascontiguousarray(h0, dtype=np.float64),
        np.ascontiguousarray(h1, dtype=np.float64),
        np.ascontiguousarray(g, dtype=np.float64),
        np.ascontiguousarray(part, dtype=np.bool_),
        np.ascontiguousarray(robot, dtype=np.int64),
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(state, dtype=np.float64),
        float(radius),
        np.ascontiguousarray(ref, dtype=np.float64),
        1.0 - float(gamma),
        float(relief),
        np.ascontiguousarray(box, dtype=np.float64),
        h_low,
        min_h,
        inside,
        rb,
        g_n,
        b_n,
        violation,
        broken,
        bounds,
    )
    if n_inside:
        return h_low, min_h, inside[:n_inside], None
    binding = (rb[:count], g_n[:count], b_n[:count], violation[:count], broken, bounds)
    return h_low, min_h, inside[:0], binding


# Worlds beyond circles (SPEC §9): polygons, walls and occupancy grids, packed as arrays by
# toolbox.shapes.pack_shapes. A polygon's edges and a wall are both capsules, the points
# within a half thickness h >= 0 of a segment (h = 0 for an edge: the segment itself).


@numba.njit(cache=True, nogil=True)
def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    s = 0.0 if length2 == 0 else ((px - ax) * ex + (py - ay) * ey) / length2
    s = min(max(s, 0.0), 1.0)
    return np.hypot(ax + s * ex - px, ay + s * ey - py)


@numba.njit(cache=True, nogil=True)
def _ray_capsule(
    px: float,
    py: float,
    ux: float,
    uy: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    h: float,
) -> float:
    # The nearest t >= 0 with p + t u on the capsule's boundary (p outside it): its two sides
    # (the segment offset by ±h along its normal) and its end caps (discs of radius h about
    # a and b, whose entry points are the boundary's where they are first met; the flat ends
    # of the sides' rectangle lie inside the discs). With h = 0 the caps catch a ray along
    # the segment's line (it meets the nearer end point).
    best = np.inf
    ex, ey = bx - ax, by - ay
    den = ux * ey - uy * ex  # cross(u, e)
    if den != 0:
        length = np.hypot(ex, ey)
        nx, ny = -ey / length, ex / length
        sides = 2 if h > 0 else 1
        for k in range(sides):
            off = h if k == 0 else -h
            qx, qy = ax + off * nx - px, ay + off * ny - py
            t = (qx * ey - qy * ex) / den  # cross(q, e) / cross(u, e)
            s = (qx * uy - qy * ux) / den  # cross(q, u) / cross(u, e)
            if t >= 0 and 0 <= s <= 1 and t < best:
                best = t
    for k in range(2):
        cx, cy = (ax, ay) if k == 0 else (bx, by)
        wx, wy = cx - px, cy - py
        along = wx * ux + wy * uy
        across = wx * uy - wy * ux
        disc = h * h - across * across
        if disc >= 0:
            t = along - np.sqrt(disc)
            if t >= 0 and t < best:
                best = t
    return best


@numba.njit(cache=True, nogil=True)
def _grid_frame(
    x: float, y: float, frame: NDArray[np.float64]
) -> tuple[float, float, float, float]:
    # World point -> grid coordinates in cells, and the cosine and sine of the map's yaw.
    c, s = np.cos(frame[2]), np.sin(frame[2])
    rx, ry = x - frame[0], y - frame[1]
    return (c * rx + s * ry) / frame[3], (-s * rx + c * ry) / frame[3], c, s


@numba.njit(cache=True, nogil=True)
def _cell_solid(
    cells: NDArray[np.uint8], off: int, cols: int, rows: int, u: float, v: float
) -> bool:
    if not (0.0 <= u < cols and 0.0 <= v < rows):
        return False
    return cells[off + int(np.floor(v)) * cols + int(np.floor(u))] != 0


@numba.njit(cache=True, nogil=True)
def _ray_grid(
    u0: float,
    v0: float,
    du: float,
    dv: float,
    cells: NDArray[np.uint8],
    off: int,
    cols: int,
    rows: int,
    t_far: float,
) -> float:
    # Amanatides & Woo's traversal from (u0, v0) along the unit (du, dv), in cells: the t of
    # the first solid cell's boundary (inf for none before t_far). Each crossing's t is
    # computed from the start, (boundary - u0) / du, not accumulated, so it stays exact.
    t_lo, t_hi = 0.0, t_far
    for axis in range(2):
        o, d, size = (u0, du, cols) if axis == 0 else (v0, dv, rows)
        if d == 0:
            if not (0.0 <= o <= size):
                return np.inf
        else:
            t1, t2 = (0.0 - o) / d, (size - o) / d
            t_lo = max(t_lo, min(t1, t2))
            t_hi = min(t_hi, max(t1, t2))
    if t_lo > t_hi:
        return np.inf
    i = int(np.floor(u0 + t_lo * du))
    j = int(np.floor(v0 + t_lo * dv))
    i, j = min(max(i, 0), cols - 1), min(max(j, 0), rows - 1)
    step_i = 1 if du > 0 else -1
    step_j = 1 if dv > 0 else -1
    tx = ((i + (1 if du > 0 else 0)) - u0) / du if du != 0 else np.inf
    ty = ((j + (1 if dv > 0 else 0)) - v0) / dv if dv != 0 else np.inf
    t = t_lo
    while True:
        if cells[off + j * cols + i] != 0:
            return t
        if tx < ty:
            t, i = tx, i + step_i
            if i < 0 or i >= cols:
                return np.inf
            tx = ((i + (1 if du > 0 else 0)) - u0) / du
        else:
            t, j = ty, j + step_j
            if j < 0 or j >= rows:
                return np.inf
            ty = ((j + (1 if dv > 0 else 0)) - v0) / dv
        if t > t_hi:
            return np.inf


@numba.njit(cache=True, nogil=True)
def _polygon_side(
    px: float, py: float, segs: NDArray[np.float64], start: int, end: int
) -> tuple[bool, float]:
    # Whether p is inside the ring of edges start..end (crossing number), and its distance
    # to the ring.
    inside = False
    best = np.inf
    for e in range(start, end):
        ax, ay, bx, by = segs[e, 0], segs[e, 1], segs[e, 2], segs[e, 3]
        if (ay > py) != (by > py) and px < (bx - ax) * (py - ay) / (by - ay) + ax:
            inside = not inside
        d = _segment_distance(px, py, ax, ay, bx, by)
        if d < best:
            best = d
    return inside, best


@numba.njit(cache=True, nogil=True)
def _inside_shapes(
    px: float,
    py: float,
    w: int,
    segs: NDArray[np.float64],
    polys: NDArray[np.int64],
    w_polys: NDArray[np.int64],
    w_walls: NDArray[np.int64],
    cells: NDArray[np.uint8],
    grids: NDArray[np.int64],
    frames: NDArray[np.float64],
) -> bool:
    # Whether p lies in a solid (a polygon, a wall, a solid cell; boundaries included).
    for q in range(w_polys[w, 0], w_polys[w, 1]):
        inside, d = _polygon_side(px, py, segs, polys[q, 0], polys[q, 1])
        if inside or d == 0:
            return True
    for e in range(w_walls[w, 0], w_walls[w, 1]):
        if _segment_distance(px, py, segs[e, 0], segs[e, 1], segs[e, 2], segs[e, 3]) <= segs[e, 4]:
            return True
    cols, rows = grids[w, 1], grids[w, 2]
    if cols > 0:
        u, v, _, _ = _grid_frame(px, py, frames[w])
        if _cell_solid(cells, grids[w, 0], cols, rows, u, v):
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _shape_hits(
    pose: NDArray[np.float64],
    world: NDArray[np.int64],
    angles: NDArray[np.float64],
    range_max: float,
    segs: NDArray[np.float64],
    polys: NDArray[np.int64],
    w_polys: NDArray[np.int64],
    w_walls: NDArray[np.int64],
    cells: NDArray[np.uint8],
    grids: NDArray[np.int64],
    frames: NDArray[np.float64],
    nearest: NDArray[np.float64],
) -> None:
    n, k = nearest.shape
    step = 2.0 * np.pi / k
    cos_phi, sin_phi = np.cos(angles), np.sin(angles)
    ux = np.empty(k)
    uy = np.empty(k)
    for i in range(n):
        w = world[i]
        px, py = pose[i, 0], pose[i, 1]
        if _inside_shapes(px, py, w, segs, polys, w_polys, w_walls, cells, grids, frames):
            for r in range(k):
                nearest[i, r] = 0.0  # the solid surrounds the sensor, as inside a circle
            continue
        cos_th, sin_th = np.cos(pose[i, 2]), np.sin(pose[i, 2])
        for r in range(k):
            # The ray's direction, cos and sin of θ + φ by the sum formulas (as the circles').
            ux[r] = cos_th * cos_phi[r] - sin_th * sin_phi[r]
            uy[r] = sin_th * cos_phi[r] + cos_th * sin_phi[r]
        # Segments: polygon edges (grouped by polygon) and walls, each with a window of rays.
        # (pack_shapes lays a world's edges and walls out contiguously.)
        first_seg = polys[w_polys[w, 0], 0] if w_polys[w, 1] > w_polys[w, 0] else w_walls[w, 0]
        for e in range(first_seg, w_walls[w, 1]):
            ax, ay, bx, by, h = segs[e, 0], segs[e, 1], segs[e, 2], segs[e, 3], segs[e, 4]
            dist = _segment_distance(px, py, ax, ay, bx, by)
            if dist - h > range_max:
                continue
            # The rays that can meet it: between the bearings of its ends (the arc below π
            # that the segment subtends), widened by the caps' angular radius.
            b_a = np.arctan2(ay - py, ax - px)
            delta = _wrap(np.arctan2(by - py, bx - px) - b_a)
            lo = min(b_a, b_a + delta) - pose[i, 2]
            half = np.arcsin(min(h / dist, 1.0)) if h > 0 else 0.0
            first = int(np.floor((lo - half + np.pi) / step))
            last = int(np.ceil((lo + abs(delta) + half + np.pi) / step))
            count = min(last - first + 1, k)
            for c in range(count):
                ray = (first + c) % k
                t = _ray_capsule(px, py, ux[ray], uy[ray], ax, ay, bx, by, h)
                if t < nearest[i, ray]:
                    nearest[i, ray] = t
        cols, rows = grids[w, 1], grids[w, 2]
        if cols > 0:
            u0, v0, cos_yaw, sin_yaw = _grid_frame(px, py, frames[w])
            res = frames[w, 3]
            for r in range(k):
                du = cos_yaw * ux[r] + sin_yaw * uy[r]
                dv = -sin_yaw * ux[r] + cos_yaw * uy[r]
                t = _ray_grid(u0, v0, du, dv, cells, grids[w, 0], cols, rows, range_max / res)
                if t * res < nearest[i, r]:
                    nearest[i, r] = t * res


def shape_hits(
    pose: NDArray[np.float64],
    world: NDArray[np.int64],
    shapes: Any,
    angles: NDArray[np.float64],
    range_max: float,
    nearest: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Lower each ray's nearest hit to the polygons, walls and map of its robot's world.

    Behind :func:`toolbox.sensors.lidar_scan` for the worlds of SPEC §9 (the tests hold it to
    shapely and a brute-force ray march): every ray is cast exactly against every polygon
    edge and wall (a capsule: two sides and two round end caps, :mod:`toolbox.shapes`) in a
    window of rays per segment, as the circles' are, and through the map's cells by
    Amanatides and Woo's traversal (solid cells: occupied or unknown; the hit is on a cell's
    boundary). A sensor inside a solid reads 0 on every ray.

    Parameters
    ----------
    pose : ndarray, shape (n, 3)
        Sensor poses.
    world : ndarray of int, shape (n,)
        Index of each robot's world in ``shapes``.
    shapes : toolbox.shapes.ShapeArrays
        The worlds' geometry.
    angles : ndarray, shape (n_rays,)
        Ray angles in the body frame [rad].
    range_max : float
        Range limit [m]; segments wholly beyond it are skipped.
    nearest : ndarray, shape (n, n_rays)
        The nearest hits so far (the circles', ``inf`` for none) [m], lowered in place.

    Returns
    -------
    ndarray, shape (n, n_rays)
        ``nearest``.
    """
    _shape_hits(
        np.ascontiguousarray(pose, dtype=np.float64),
        np.ascontiguousarray(world, dtype=np.int64),
        np.ascontiguousarray(angles, dtype=np.float64),
        float(range_max),
        shapes.segments,
        shapes.polygons,
        shapes.world_polygons,
        shapes.world_walls,
        shapes.cells,
        shapes.grids,
        shapes.grid_frames,
        nearest,
    )
    return nearest


@numba.njit(cache=True, nogil=True)
def _grid_distance(
    u: float,
    v: float,
    cells: NDArray[np.uint8],
    off: int,
    cols: int,
    rows: int,
    bound: float,
    rim: NDArray[np.int64],
) -> float:
    # The signed distance [cells] from (u, v) to the solid cells: to the nearest solid cell's
    # square outside them (inf when none is nearer than bound); inside, minus the distance
    # to the free space (the nearest free cell, or the edge of the map: beyond it is free).
    if 0.0 <= u < cols and 0.0 <= v < rows:
        ci, cj = int(np.floor(u)), int(np.floor(v))
        if cells[off + cj * cols + ci] != 0:
            edge = min(u, cols - u, v, rows - v)
            near, _ = _nearest_cell(u, v, cells, off, cols, rows, edge, False, 1 << 62)
            return -min(edge, near)
    # The rings near the point first (the common case: an obstacle is near); then, when
    # they did not settle it, the solid cells on the rim of the solid space (a free
    # 4-neighbour or the map's edge beside them), where the nearest solid point lies.
    best, settled = _nearest_cell(u, v, cells, off, cols, rows, bound, True, _RINGS)
    if settled:
        return best
    best = min(best, bound)
    for idx in rim:
        jj, ii = idx // cols, idx % cols
        dx = max(ii - u, 0.0, u - (ii + 1))
        if dx >= best:
            continue
        dy = max(jj - v, 0.0, v - (jj + 1))
        if dy >= best:
            continue
        d = np.hypot(dx, dy)
        if d < best:
            best = d
    return best if best < bound else np.inf


#: Rings of cells searched about a point before the map's rim cells are scanned instead.
_RINGS = 8


@numba.njit(cache=True, nogil=True)
def _nearest_cell(
    u: float,
    v: float,
    cells: NDArray[np.uint8],
    off: int,
    cols: int,
    rows: int,
    bound: float,
    solid: bool,
    rings: int,
) -> tuple[float, bool]:
    # The distance [cells] from (u, v) to the nearest solid (or free) cell's square,
    # searched in square rings of cells about the point's cell until a ring cannot hold a
    # nearer one (a cell k rings out is at least k - 1 cells away); inf when none is nearer
    # than bound. Whether it settled that within ``rings`` rings.
    # Clamped: a point far outside is a bounded number of rings from the grid.
    ci = int(np.floor(min(max(u, -1.0), cols + 0.0)))
    cj = int(np.floor(min(max(v, -1.0), rows + 0.0)))
    k_min = max(0, -ci, ci - (cols - 1), -cj, cj - (rows - 1))
    k_max = max(abs(ci), abs(ci - (cols - 1)), abs(cj), abs(cj - (rows - 1)))
    gap = max(abs(u - min(max(u, 0.0), cols + 0.0)), abs(v - min(max(v, 0.0), rows + 0.0)))
    best = bound
    for k in range(k_min, k_max + 1):
        # The point clamped next to the grid is no farther from any cell than the point.
        if max(gap, k - 1.0) >= best:
            break
        if k - k_min >= rings:
            return best if best < bound else np.inf, False
        for side in range(4):
            # Rows j = cj - k and cj + k in full, then columns i = ci -+ k without corners.
            if side < 2:
                j = cj - k if side == 0 else cj + k
                if (side == 1 and k == 0) or j < 0 or j >= rows:
                    continue
                lo, hi, fixed_row = max(ci - k, 0), min(ci + k, cols - 1), True
            else:
                if k == 0:
                    continue
                i = ci - k if side == 2 else ci + k
                if i < 0 or i >= cols:
                    continue
                lo, hi, fixed_row = max(cj - k + 1, 0), min(cj + k - 1, rows - 1), False
            for m in range(lo, hi + 1):
                ii, jj = (m, j) if fixed_row else (i, m)
                if (cells[off + jj * cols + ii] != 0) != solid:
                    continue
                dx = max(ii - u, 0.0, u - (ii + 1))
                dy = max(jj - v, 0.0, v - (jj + 1))
                d = np.hypot(dx, dy)
                if d < best:
                    best = d
    return (best if best < bound else np.inf), True


@numba.njit(cache=True, nogil=True)
def _shape_clearances(
    pos: NDArray[np.float64],
    world: NDArray[np.int64],
    segs: NDArray[np.float64],
    polys: NDArray[np.int64],
    w_polys: NDArray[np.int64],
    w_walls: NDArray[np.int64],
    cells: NDArray[np.uint8],
    grids: NDArray[np.int64],
    frames: NDArray[np.float64],
    rim: NDArray[np.int64],
    rims: NDArray[np.int64],
    bound: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    for i in range(pos.shape[0]):
        w = world[i]
        px, py = pos[i, 0], pos[i, 1]
        best = bound[i]
        for q in range(w_polys[w, 0], w_polys[w, 1]):
            inside, d = _polygon_side(px, py, segs, polys[q, 0], polys[q, 1])
            d = -d if inside else d
            if d < best:
                best = d
        for e in range(w_walls[w, 0], w_walls[w, 1]):
            d = _segment_distance(px, py, segs[e, 0], segs[e, 1], segs[e, 2], segs[e, 3])
            d -= segs[e, 4]
            if d < best:
                best = d
        cols, rows = grids[w, 1], grids[w, 2]
        if cols > 0:
            u, v, _, _ = _grid_frame(px, py, frames[w])
            res = frames[w, 3]
            own = rim[rims[w, 0] : rims[w, 1]]
            d = _grid_distance(u, v, cells, grids[w, 0], cols, rows, best / res, own) * res
            if d < best:
                best = d
        out[i] = best


def shape_clearances(
    positions: NDArray[np.float64],
    world: NDArray[np.int64],
    shapes: Any,
    bound: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Signed distance from each point to the nearest polygon, wall or solid cell [m], ``(n,)``.

    The collision check's pass for the worlds of SPEC §9 (the tests hold it to a dense
    distance field): the distance to each polygon's edges (negative inside it, by the
    crossing number), to each wall's segment less its half thickness, and to the nearest
    solid cell's square (searched in rings of cells about the point, then, when they do not
    settle it, over the cells on the rim of the solid space; inside a solid cell,
    minus the distance to the nearest free cell or the map's edge). A robot disc of radius
    ``R`` collides where it is below ``R``.

    Parameters
    ----------
    positions : ndarray, shape (n, 2) or (n, 5)
        Points (robot centres) [m].
    world : ndarray of int, shape (n,)
        Index of each point's world in ``shapes``.
    shapes : toolbox.shapes.ShapeArrays
        The worlds' geometry.
    bound : ndarray, shape (n,), optional
        Distances already known (the circles'): a result is never above it, and the map's
        search stops there.

    Returns
    -------
    ndarray, shape (n,)
        ``inf`` where the world holds nothing nearer than ``bound``.
    """
    n = positions.shape[0]
    out = np.empty(n)
    _shape_clearances(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(world, dtype=np.int64),
        shapes.segments,
        shapes.polygons,
        shapes.world_polygons,
        shapes.world_walls,
        shapes.cells,
        shapes.grids,
        shapes.grid_frames,
        shapes.rim_cells,
        shapes.world_rims,
        np.full(n, np.inf) if bound is None else np.ascontiguousarray(bound, dtype=np.float64),
        out,
    )
    return out
