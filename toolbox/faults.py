"""Sensor faults between the LiDAR and the filter, SPEC §8: a sensor that lies, seeded.

:func:`corrupt` applies the per-ray faults of :class:`~toolbox.params.FaultParams` to a new
scan (dropout, NaN, spurious returns); the simulator applies the temporal ones (a frozen scan,
a delayed one) when it hands scans to the filter, and stamps each scan with the time it was
taken, so that a filter handed a stale scan stops (:func:`toolbox.avoidance.stale_stop`).
Every robot draws its faults from its own stream (:func:`fault_streams`), independent of its
range-noise stream, so a run's faults do not depend on its batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from toolbox.params import FaultParams
from toolbox.sensors import Scan

__all__ = ["corrupt", "fault_streams", "unknown_scan"]

#: The spawn-key entry that sets a robot's fault stream apart from its noise stream (which is
#: its seed's own stream): far beyond the children a sweep spawns (0, 1, 2, ...).
_FAULT_KEY = 0xFA17


def fault_streams(
    seeds: Sequence[np.random.SeedSequence | int | None],
) -> list[np.random.Generator]:
    """One fault generator per robot, derived from its seed and independent of its noise.

    Parameters
    ----------
    seeds : sequence of SeedSequence, int or None
        Each robot's seed (as for its LiDAR noise).

    Returns
    -------
    list of numpy.random.Generator
        One per robot, in order.

    Examples
    --------
    >>> a, b = fault_streams([7, 7])
    >>> bool(a.random() == b.random()), bool(np.random.default_rng(7).random() == a.random())
    (True, False)
    """
    out = []
    for seed in seeds:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        child = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, _FAULT_KEY))
        out.append(np.random.default_rng(child))
    return out


def corrupt(scan: Scan, faults: FaultParams, rngs: Sequence[np.random.Generator]) -> Scan:
    """Apply the per-ray faults of SPEC §8 to a new scan.

    For each ray one uniform draw ``u`` picks its fault: ``u < dropout`` drops it (it reads
    ``range_max``, flagged as no return), the next ``nan`` share reads NaN, the next
    ``spurious`` share reads a range uniform in ``[range_min, spurious_range]`` (a return).

    Parameters
    ----------
    scan : Scan
        A scan of ``n`` robots.
    faults : FaultParams
        The fault shares.
    rngs : sequence of numpy.random.Generator
        One per robot (:func:`fault_streams`); each draws its own row.

    Returns
    -------
    Scan
        The corrupted scan (a new one; ``scan`` is not changed).

    Raises
    ------
    ValueError
        When ``rngs`` does not hold one generator per robot.

    Examples
    --------
    >>> from toolbox.sensors import scan_from_returns
    >>> s = corrupt(scan_from_returns({0.0: 1.0}), FaultParams(nan=1.0), fault_streams([0]))
    >>> bool(np.isnan(s.ranges).all()), bool(s.no_return.any())
    (True, False)
    """
    n, k = scan.ranges.shape
    if len(rngs) != n:
        raise ValueError(f"corrupt: rngs must hold one generator per robot ({n}), got {len(rngs)}")
    if not faults.per_ray:
        return scan
    u = np.empty((n, k))
    spur = np.empty((n, k)) if faults.spurious > 0 else None
    hi = max(faults.spurious_range, scan.range_min)
    for i, g in enumerate(rngs):
        u[i] = g.random(k)
        if spur is not None:
            spur[i] = g.uniform(scan.range_min, hi, k)
    drop = u < faults.dropout
    nan = ~drop & (u < faults.dropout + faults.nan)
    ghost = ~drop & ~nan & (u < faults.dropout + faults.nan + faults.spurious)
    ranges = np.where(drop, scan.range_max, scan.ranges)
    ranges = np.where(nan, np.nan, ranges)
    if spur is not None:
        ranges = np.where(ghost, spur, ranges)
    return replace(scan, ranges=ranges, no_return=(scan.no_return | drop) & ~nan & ~ghost)


def unknown_scan(like: Scan) -> Scan:
    """A scan of unknown rays that is infinitely old: what a filter holds before any arrives.

    Every range is NaN (read as an obstacle, :attr:`Scan.conservative`) and the stamp is
    ``-inf``, so the filter's stale-scan stop holds until a real scan arrives.

    Parameters
    ----------
    like : Scan
        Gives the batch size, the rays, the poses and the range limits.

    Returns
    -------
    Scan
    """
    n = like.ranges.shape[0]
    return Scan(
        ranges=np.full(like.ranges.shape, np.nan),
        no_return=np.zeros(like.ranges.shape, dtype=bool),
        angles=like.angles,
        poses=like.poses,
        range_min=like.range_min,
        range_max=like.range_max,
        stamp=np.full(n, -np.inf),
        noise_std=like.noise_std,
    )
