"""The simulated 72-ray LiDAR: ray-circle intersection for a batch of robots, SPEC §5."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.geometry import State
from toolbox.kernels import nearest_hits, shape_hits
from toolbox.params import LidarParams

if TYPE_CHECKING:
    from toolbox.shapes import ShapeArrays

__all__ = [
    "MAX_EXTENT",
    "MAX_SENSOR_HEADING",
    "Scan",
    "check_obstacles",
    "lidar_scan",
    "ray_index",
    "scan_from_returns",
]


_SENSOR = LidarParams()
#: What :attr:`Scan.conservative` keeps for a scan with nothing to correct.
_HEALTHY = object()


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan per robot.

    Like a ROS ``LaserScan`` it carries its sensor's range limits and its time, so that a
    filter can tell a reading it must not trust (:attr:`conservative`) and a scan that is
    too old (SPEC §8).

    Attributes
    ----------
    ranges : ndarray, shape (n, n_rays)
        Measured range per ray [m], in ``[range_min, range_max]`` from a healthy sensor; a
        faulty one (:mod:`toolbox.faults`) or a caller may hand anything.
    no_return : ndarray of bool, shape (n, n_rays)
        True where the ray hit nothing within ``range_max`` (its range reads ``range_max``).
    angles : ndarray, shape (n_rays,)
        Body-frame ray angles ``φ_k`` [rad].
    poses : ndarray, shape (n, 3)
        Sensor poses ``[x, y, θ]`` the scan was taken from [m, m, rad].
    range_min, range_max : float
        The sensor's range limits [m] (SPEC §5 defaults).
    stamp : ndarray, shape (n,), optional
        Time each robot's scan was taken [s]; None when unknown (a scan built by hand).
    noise_std : float
        The sensor's declared range noise σ [m] (its datasheet value, ``LidarParams
        .noise_std``), so that a filter can allow for it (the ``qp`` filter's margin does).
    """

    ranges: NDArray[np.float64]
    no_return: NDArray[np.bool_]
    angles: NDArray[np.float64]
    poses: NDArray[np.float64]
    range_min: float = _SENSOR.range_min
    range_max: float = _SENSOR.range_max
    stamp: NDArray[np.float64] | None = None
    noise_std: float = 0.0

    @property
    def conservative(self) -> Scan:
        """The scan as every filter reads it: a reading it cannot trust is an obstacle.

        SPEC §8: a non-finite range (NaN, ±inf) or one outside ``[range_min, range_max]``
        (negative, zero, beyond the sensor's reach) is never free space. Decision: it reads
        as a return at ``range_min``, the nearest obstacle the sensor could have seen, so
        every filter's rule (slow down, steer away, stop, keep a barrier) treats it as the
        worst case. A ray flagged as no return with a bad range is a return too; a healthy
        scan is handed back unchanged (computed once per scan and kept).

        Examples
        --------
        >>> s = scan_from_returns({0.0: float("nan"), 90.0: 2.0})
        >>> c = s.conservative
        >>> float(c.ranges[0, 36]), bool(c.no_return[0, 36]), float(c.ranges[0, 54])
        (0.1, False, 2.0)
        >>> s.conservative is s.conservative, c.conservative is c
        (True, True)
        """
        kept = self.__dict__.get("_conservative")
        if kept is not None:
            return self if kept is _HEALTHY else kept
        bad = self.untrusted
        if not bad.any():
            # A marker, not self: a scan that refers to itself lives until the cyclic GC.
            object.__setattr__(self, "_conservative", _HEALTHY)
            return self
        # With limits that are not distances (NaN, negative, crossed) a bad ray reads 1 mm:
        # nearer than anything outside the robot, and still a range a rule may divide by.
        nearest = self.range_min if self.geometry_ok else 1e-3
        out = replace(
            self,
            ranges=np.where(bad, nearest, self.ranges),
            no_return=self.no_return & ~bad,
        )
        object.__setattr__(self, "_conservative", out)  # computed once per scan
        object.__setattr__(out, "_replaced", bad)  # the mask, not self: no reference cycle
        return out

    @property
    def replaced(self) -> NDArray[np.bool_]:
        """The rays a conservative reading reads as a return at ``range_min``, (n, n_rays).

        Of a scan made by :attr:`conservative`, the :attr:`untrusted` rays of the scan it was
        read from (its own ranges there are ``range_min``, so it cannot tell them itself); of
        any other scan, its own :attr:`untrusted` rays, the ones its reading would replace.

        Examples
        --------
        >>> s = scan_from_returns({0.0: float("nan"), 90.0: 2.0})
        >>> int(s.conservative.replaced.sum()), int(s.conservative.untrusted.sum())
        (1, 0)
        """
        kept = self.__dict__.get("_replaced")
        return self.untrusted if kept is None else kept

    @cached_property
    def untrusted(self) -> NDArray[np.bool_]:
        """Rays whose range is non-finite or outside ``[range_min, range_max]``, (n, n_rays).

        Examples
        --------
        >>> scan_from_returns({0.0: -1.0, 90.0: 2.0}).untrusted.sum()
        np.int64(1)
        """
        r = self.ranges
        if not self.geometry_ok:
            return np.ones(r.shape, dtype=bool)
        # NaN fails both comparisons, so it is caught with the out-of-limits readings.
        return ~((r >= self.range_min) & (r <= self.range_max))

    @cached_property
    def geometry_ok(self) -> bool:
        """Whether the scan's own geometry can be read: limits and every ray angle.

        The limits must be finite with ``0 <= range_min < range_max`` and every ray angle
        finite. SPEC §8, decision: a scan that fails this is read conservatively, as a lying
        range is: every ray is untrusted (:attr:`untrusted`), and every filter's last step,
        the emergency stop, stops the robot (a ray without a direction can be anywhere).

        Examples
        --------
        >>> scan_from_returns({0.0: 2.0}).geometry_ok
        True
        >>> from dataclasses import replace
        >>> replace(scan_from_returns({0.0: 2.0}), range_min=float("nan")).geometry_ok
        False
        """
        lo, hi = float(self.range_min), float(self.range_max)
        return bool(
            math.isfinite(lo)
            and math.isfinite(hi)
            and 0.0 <= lo < hi
            and np.isfinite(self.angles).all()
        )

    def rows(self, rows: NDArray[np.int_] | slice) -> Scan:
        """The scans of some robots only, with their poses and stamps.

        Parameters
        ----------
        rows : ndarray of int or slice
            Robot indices.

        Returns
        -------
        Scan
            A new scan of those robots.
        """
        return replace(
            self,
            ranges=self.ranges[rows],
            no_return=self.no_return[rows],
            poses=self.poses[rows],
            stamp=None if self.stamp is None else self.stamp[rows],
        )

    @property
    def points(self) -> NDArray[np.float64]:
        """World-frame end points of the rays, SPEC §5's transform, shape (n, n_rays, 2) [m].

        ``x_w = x_r + r cos φ cos θ_r - r sin φ sin θ_r`` and
        ``y_w = y_r + r cos φ sin θ_r + r sin φ cos θ_r``; a ray with no return ends at
        ``range_max``.
        """
        n, k = self.ranges.shape
        robot, ray = np.divmod(np.arange(n * k), k)
        return self.points_of(robot, ray).reshape(n, k, 2)

    def points_of(self, robot: NDArray[np.int_], ray: NDArray[np.int_]) -> NDArray[np.float64]:
        """The world-frame end points of chosen rays only, shape (m, 2) [m].

        Parameters
        ----------
        robot, ray : ndarray of int, shape (m,)
            Robot and ray index of each point (as from ``np.nonzero`` of a mask).

        Returns
        -------
        ndarray, shape (m, 2)
            SPEC §5's transform of :attr:`points`, for those rays.
        """
        r = self.ranges[robot, ray]
        phi = self.angles[ray]
        cphi, sphi = np.cos(phi), np.sin(phi)
        x, y, th = (self.poses[robot, i] for i in range(3))
        cth, sth = np.cos(th), np.sin(th)
        out = np.empty((r.size, 2))
        out[:, 0] = x + r * cphi * cth - r * sphi * sth
        out[:, 1] = y + r * cphi * sth + r * sphi * cth
        return out

    def __len__(self) -> int:
        return int(self.ranges.shape[0])


#: Largest obstacle coordinate or radius accepted [m]: the ray-circle intersection squares
#: them, and beyond this float64 no longer resolves a millimetre of range (at 2e200 m the
#: squares overflow and every ray read the nearest range).
MAX_EXTENT = 1e6
#: Largest sensor heading accepted [rad]: float64 resolves it to 1e-10 rad, far below the 5°
#: between rays (tested against a brute-force reference up to here); at 1e18 rad its
#: spacing is 128 rad and every ray pointed the same way.
MAX_SENSOR_HEADING = 1e6


def check_obstacles(obstacles: ArrayLike, name: str = "obstacles") -> NDArray[np.float64]:
    """Validate circular obstacles ``[x, y, radius]``.

    Parameters
    ----------
    obstacles : array_like, shape (m, 3) or (n, m, 3)
        Circles shared by all robots, or one set per robot. A row with radius 0 is padding
        (so that worlds with different numbers of obstacles stack into one array) and is
        ignored.
    name : str
        Name used in error messages.

    Returns
    -------
    ndarray, shape (m, 3) or (n, m, 3)
        The obstacles as floats.

    Raises
    ------
    ValueError
        On a wrong shape, a non-finite value or a negative radius.
    """
    obs = np.asarray(obstacles, dtype=float)
    if obs.size == 0:
        return obs.reshape((*obs.shape[:-2], 0, 3)) if obs.ndim >= 2 else np.zeros((0, 3))
    if obs.ndim not in (2, 3) or obs.shape[-1] != 3:
        raise ValueError(
            f"{name} must have shape (m, 3) or (n, m, 3) as [x, y, radius], got {obs.shape}"
        )
    if not np.all(np.isfinite(obs)):
        raise ValueError(f"{name} must be finite, got a non-finite value in {name}")
    if np.any(obs[..., 2] < 0):
        raise ValueError(
            f"{name} radii must be >= 0 (0 marks padding), got {float(obs[..., 2].min())!r}"
        )
    big = float(np.abs(obs).max())
    if big > MAX_EXTENT:
        raise ValueError(
            f"{name} coordinates and radii must be within ±{MAX_EXTENT:g} m (float64 cannot "
            f"resolve a range beyond it), got {big:g}"
        )
    return obs


def lidar_scan(
    poses: ArrayLike,
    obstacles: ArrayLike,
    params: LidarParams | None = None,
    rng: np.random.Generator | Sequence[np.random.Generator] | None = None,
    time: float | None = None,
    *,
    shapes: ShapeArrays | None = None,
    world: ArrayLike | None = None,
) -> Scan:
    """Simulate one LiDAR scan for each robot pose against circular obstacles, SPEC §5.

    Every ray is intersected with every circle; its range is the nearest non-negative
    intersection distance. SPEC decisions: no hit within ``range_max`` reads ``range_max`` and is
    flagged as no return; a hit nearer than ``range_min`` reads ``range_min``. Decision of our
    own: a sensor inside an obstacle sees it at distance 0 on every ray (the solid surrounds
    it), so every ray reads ``range_min``, the conservative reading; a tangent ray hits.

    Parameters
    ----------
    poses : array_like, shape (n, 3) or (n, 5)
        Sensor poses ``[x, y, θ, ...]`` [m, m, rad]; extra state columns are ignored.
    obstacles : array_like, shape (m, 3) or (n, m, 3)
        Circles ``[x, y, radius]`` [m], shared or per robot; radius 0 marks padding.
    params : LidarParams, optional
        Ray count and range limits; SPEC defaults when omitted.
    rng : numpy.random.Generator or sequence of them, optional
        Source of the Gaussian range noise when ``params.noise_std > 0``, required then: one
        generator for the whole batch, or one per robot (each draws its own row, so a robot's
        noise does not depend on the rest of the batch).
    time : float, optional
        When the scan is taken [s], recorded as every robot's :attr:`Scan.stamp`.
    shapes : toolbox.shapes.ShapeArrays, optional
        Polygons, walls and maps beside the circles (SPEC §9), from
        :func:`toolbox.shapes.pack_shapes`: every ray is cast exactly against them too
        (:func:`toolbox.kernels.shape_hits`).
    world : array_like of int, shape (n,), optional
        Index into ``shapes`` of each robot's world; world 0 for every robot when omitted.

    Returns
    -------
    Scan
        Ranges ``(n, n_rays)``, no-return mask, ray angles and the poses.

    Examples
    --------
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[3.0, 0.0, 1.0]])
    >>> k = int(np.argmin(np.abs(scan.angles)))  # the ray straight ahead
    >>> float(scan.ranges[0, k]), bool(scan.no_return[0, 0])
    (2.0, True)
    """
    params = params or LidarParams()
    pose = np.asarray(poses, dtype=float)
    if pose.ndim != 2 or pose.shape[1] < 3:
        raise ValueError(f"poses must have shape (n, 3) or (n, 5), got {pose.shape}")
    if not np.all(np.isfinite(pose[:, :3])):
        raise ValueError("poses must be finite")
    pose = pose[:, : State.THETA + 1]
    if pose.size and float(np.abs(pose[:, State.THETA]).max()) > MAX_SENSOR_HEADING:
        raise ValueError(
            f"poses' headings must be within ±{MAX_SENSOR_HEADING:g} rad (wrap them to "
            "[-π, π)), got "
            f"{float(np.abs(pose[:, State.THETA]).max()):g}"
        )
    obs = check_obstacles(obstacles)
    n = pose.shape[0]
    angles = params.angles
    if obs.ndim == 2:
        obs = obs[None]
    if obs.shape[0] not in (1, n):
        raise ValueError(f"obstacles per robot must be {n} sets to match poses, got {obs.shape[0]}")

    nearest = nearest_hits(pose, obs, angles, params.range_max)
    if shapes is not None:
        index = np.zeros(n, dtype=np.int64) if world is None else np.asarray(world, np.int64)
        if index.shape != (n,) or (n and not 0 <= index.min() <= index.max() < shapes.n_worlds):
            raise ValueError(
                f"world must hold {n} indices into the {shapes.n_worlds} worlds of shapes"
            )
        shape_hits(pose, index, shapes, angles, params.range_max, nearest)
    no_return = nearest > params.range_max
    ranges = np.where(no_return, params.range_max, np.maximum(nearest, params.range_min))
    if params.noise_std > 0:
        if rng is None:
            raise ValueError("lidar_scan: rng is required when LidarParams.noise_std > 0")
        if isinstance(rng, np.random.Generator):
            noise = rng.normal(0.0, params.noise_std, size=ranges.shape)
        else:
            if len(rng) != n:
                raise ValueError(f"lidar_scan: rng must be one generator or {n}, got {len(rng)}")
            noise = np.stack([g.normal(0.0, params.noise_std, size=angles.size) for g in rng])
        noisy = ranges + noise
        ranges = np.where(no_return, ranges, np.clip(noisy, params.range_min, params.range_max))
    return Scan(
        ranges=ranges,
        no_return=no_return,
        angles=angles,
        poses=pose.copy(),
        range_min=params.range_min,
        range_max=params.range_max,
        stamp=None if time is None else np.full(n, float(time)),
        noise_std=params.noise_std,
    )


def ray_index(angle_deg: float, params: LidarParams | None = None) -> int:
    """Index of the ray pointing at a body-frame angle in degrees.

    Raises
    ------
    ValueError
        When no ray points at that angle (within 1e-9 of a ray's angle).

    Examples
    --------
    >>> ray_index(0.0), ray_index(-180.0), ray_index(175.0)
    (36, 0, 71)
    """
    params = params or LidarParams()
    step = 360.0 / params.n_rays
    k = (angle_deg + 180.0) / step
    if abs(k - round(k)) > 1e-9:
        raise ValueError(
            f"angle_deg must be a ray's angle (multiples of {step:g} deg from -180), "
            f"got {angle_deg!r}"
        )
    return round(k) % params.n_rays


def scan_from_returns(*rows: dict[float, float], params: LidarParams | None = None) -> Scan:
    """A scan with returns placed by hand, one robot per ``{angle in degrees: range}``.

    Every other ray has no return (it reads ``range_max``); the poses are at the origin.
    Meant for exercising filters at chosen scans.

    Parameters
    ----------
    *rows : dict of float to float
        Per robot, body-frame ray angle [deg] to range [m]; no rows means one empty scan.
    params : LidarParams, optional
        The sensor; SPEC defaults when omitted.

    Returns
    -------
    Scan

    Examples
    --------
    >>> s = scan_from_returns({0.0: 1.5}, {-90.0: 0.4, 90.0: 2.0})
    >>> s.ranges.shape, float(s.ranges[0, 36]), int((~s.no_return).sum())
    ((2, 72), 1.5, 3)
    """
    params = params or LidarParams()
    n = max(len(rows), 1)
    ranges = np.full((n, params.n_rays), params.range_max)
    no_return = np.ones((n, params.n_rays), dtype=bool)
    for i, row in enumerate(rows):
        for deg, r in row.items():
            k = ray_index(deg, params)
            ranges[i, k], no_return[i, k] = r, False
    return Scan(
        ranges, no_return, params.angles, np.zeros((n, 3)), params.range_min, params.range_max
    )
