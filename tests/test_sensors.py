"""The LiDAR against a brute-force per-ray reference and hand-computed geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.params import LidarParams
from toolbox.sensors import lidar_scan

LIDAR = LidarParams()


def reference_ray(ox, oy, heading, circles, rmin, rmax):
    """One ray by the quadratic |o + t u - c|^2 = r^2, in plain Python floats.

    Returns (range, no_return, near_tangent). The sensor inside a circle sees range_min.
    """
    ux, uy = math.cos(heading), math.sin(heading)
    best = math.inf
    near_tangent = False
    for cx, cy, r in circles:
        if r <= 0:
            continue
        fx, fy = ox - cx, oy - cy
        c = fx * fx + fy * fy - r * r
        if c <= 0:  # inside or on the circle
            best = 0.0
            continue
        b = 2 * (fx * ux + fy * uy)
        disc = b * b - 4 * c
        scale = b * b + 4 * abs(c)
        if abs(disc) <= 1e-9 * scale:
            near_tangent = True
        if disc < 0:
            continue
        for t in ((-b - math.sqrt(disc)) / 2, (-b + math.sqrt(disc)) / 2):
            if t >= 0:
                best = min(best, t)
    if best > rmax:
        return rmax, True, near_tangent
    return max(best, rmin), False, near_tangent


def reference_scan(poses, circles, params=LIDAR):
    n, k = len(poses), params.n_rays
    ranges = np.zeros((n, k))
    no_ret = np.zeros((n, k), dtype=bool)
    fragile = np.zeros((n, k), dtype=bool)
    for i, (x, y, th) in enumerate(poses):
        world = circles[i] if np.ndim(circles) == 3 else circles
        for j in range(k):
            phi = -math.pi + 2 * math.pi * j / k
            ranges[i, j], no_ret[i, j], fragile[i, j] = reference_ray(
                x, y, th + phi, world, params.range_min, params.range_max
            )
    return ranges, no_ret, fragile


coord = st.floats(-6, 6, allow_nan=False)
circle = st.tuples(coord, coord, st.floats(0.05, 2.0))
pose = st.tuples(coord, coord, st.floats(-math.pi, math.pi))


@settings(max_examples=300, deadline=None)
@given(
    poses=st.lists(pose, min_size=1, max_size=4),
    circles=st.lists(circle, min_size=0, max_size=8),
    # The SPEC sensor, and a sparse short-range one whose rays straddle small circles.
    params=st.sampled_from([LIDAR, LidarParams(n_rays=7, range_min=0.3, range_max=4.0)]),
)
def test_matches_brute_force_on_random_worlds(poses, circles, params):
    obs = np.array(circles, dtype=float).reshape(-1, 3)
    scan = lidar_scan(np.array(poses), obs, params)
    ranges, no_ret, fragile = reference_scan(poses, obs, params)
    # Rays that graze a circle within rounding can legitimately go either way; skip them.
    ok = ~fragile
    np.testing.assert_allclose(scan.ranges[ok], ranges[ok], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(scan.no_return[ok], no_ret[ok])


def test_empty_world_has_no_returns():
    scan = lidar_scan([[0.0, 0.0, 0.3], [1.0, -1.0, 2.0]], np.zeros((0, 3)))
    assert scan.ranges.shape == (2, 72)
    assert scan.no_return.all()
    assert np.all(scan.ranges == LIDAR.range_max)


def test_tangent_ray_hits_at_the_touching_point():
    # Ray straight ahead along +x; the circle of radius 1 centred at (5, 1) touches y = 0 at x = 5.
    scan = lidar_scan([[0.0, 0.0, 0.0]], [[5.0, 1.0, 1.0]])
    k = int(np.argmin(np.abs(scan.angles)))
    assert scan.angles[k] == 0.0
    assert scan.ranges[0, k] == pytest.approx(5.0)
    assert not scan.no_return[0, k]


def test_sensor_inside_an_obstacle_reads_range_min_everywhere():
    scan = lidar_scan([[0.2, 0.1, 1.0]], [[0.0, 0.0, 1.0], [5.0, 0.0, 0.5]])
    assert np.all(scan.ranges == LIDAR.range_min)
    assert not scan.no_return.any()


def test_hand_computed_ranges_and_limits():
    # Circle of radius 1 at (3, 0): the ray ahead hits at 2 m; at ±5° the entry point is
    # 3 cos φ - sqrt(1 - 9 sin² φ).
    scan = lidar_scan([[0.0, 0.0, 0.0]], [[3.0, 0.0, 1.0]])
    for phi in (0.0, math.radians(5), -math.radians(5)):
        k = int(np.argmin(np.abs(scan.angles - phi)))
        want = 3 * math.cos(phi) - math.sqrt(1 - 9 * math.sin(phi) ** 2)
        assert scan.ranges[0, k] == pytest.approx(want, rel=1e-12)
    # Behind the robot: nothing (the circle is ahead only).
    assert scan.no_return[0, 0]
    # A surface nearer than range_min reads range_min; beyond range_max, no return.
    near = lidar_scan([[0.0, 0.0, 0.0]], [[0.55, 0.0, 0.5]])
    assert near.ranges[0, 36] == LIDAR.range_min
    far = lidar_scan([[0.0, 0.0, 0.0]], [[12.0, 0.0, 1.0]])
    assert far.no_return[0, 36] and far.ranges[0, 36] == LIDAR.range_max
    # Exactly at range_max: a return.
    edge = lidar_scan([[0.0, 0.0, 0.0]], [[11.0, 0.0, 1.0]])
    assert not edge.no_return[0, 36] and edge.ranges[0, 36] == pytest.approx(10.0)


def test_ray_angles_are_in_the_body_frame():
    # Robot facing +y: the obstacle at +y is straight ahead (φ = 0), at +x it is at φ = -90°.
    scan = lidar_scan([[0.0, 0.0, math.pi / 2]], [[0.0, 3.0, 0.5], [3.0, 0.0, 0.5]])
    ahead = int(np.argmin(np.abs(scan.angles)))
    right = int(np.argmin(np.abs(scan.angles + math.pi / 2)))
    assert scan.ranges[0, ahead] == pytest.approx(2.5)
    assert scan.ranges[0, right] == pytest.approx(2.5)


def test_world_points_follow_spec_transform_and_lie_on_the_surface():
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5), rng.uniform(-3, 3, 5)])
    obs = np.array([[4.0, 0.0, 1.0], [0.0, 4.0, 1.5], [-4.0, -3.0, 2.0]])
    scan = lidar_scan(poses, obs)
    pts = scan.points
    for i, (x, y, th) in enumerate(poses):
        for j, phi in enumerate(scan.angles):
            r = scan.ranges[i, j]
            xw = x + r * math.cos(phi) * math.cos(th) - r * math.sin(phi) * math.sin(th)
            yw = y + r * math.cos(phi) * math.sin(th) + r * math.sin(phi) * math.cos(th)
            assert pts[i, j] == pytest.approx([xw, yw], abs=1e-12)
    hits = ~scan.no_return
    gaps = np.min(
        np.abs(np.hypot(pts[..., None, 0] - obs[:, 0], pts[..., None, 1] - obs[:, 1]) - obs[:, 2]),
        axis=-1,
    )
    assert np.all(gaps[hits] < 1e-9)


def test_per_robot_worlds_and_padding():
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    worlds = np.array([[[3.0, 0.0, 1.0], [0.0, 0.0, 0.0]], [[5.0, 0.0, 1.0], [0.0, 3.0, 0.5]]])
    scan = lidar_scan(poses, worlds)
    assert scan.ranges[0, 36] == pytest.approx(2.0)
    assert scan.ranges[1, 36] == pytest.approx(4.0)
    # Padding (radius 0 at the origin) is not an obstacle: robot 0 sees nothing at +90°.
    assert scan.no_return[0, 54]
    assert scan.ranges[1, 54] == pytest.approx(2.5)
    ranges, _, _ = reference_scan([tuple(p) for p in poses], worlds)
    np.testing.assert_allclose(scan.ranges, ranges, atol=1e-12)


def test_noise_is_seeded_and_spares_no_returns():
    noisy = LidarParams(noise_std=0.05)
    obs = [[3.0, 0.0, 1.0]]
    a = lidar_scan([[0.0, 0.0, 0.0]], obs, noisy, np.random.default_rng(7))
    b = lidar_scan([[0.0, 0.0, 0.0]], obs, noisy, np.random.default_rng(7))
    clean = lidar_scan([[0.0, 0.0, 0.0]], obs)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    hit = ~clean.no_return
    assert np.any(a.ranges[hit] != clean.ranges[hit])
    np.testing.assert_array_equal(a.ranges[~hit], clean.ranges[~hit])
    assert np.all((a.ranges >= noisy.range_min) & (a.ranges <= noisy.range_max))
    # One generator per robot: a robot's noise does not depend on the rest of the batch.
    pair = lidar_scan(
        [[0.0, 0.0, 0.0]] * 2, obs, noisy, [np.random.default_rng(7), np.random.default_rng(9)]
    )
    np.testing.assert_array_equal(pair.ranges[0], a.ranges[0])


def test_bad_input():
    with pytest.raises(ValueError, match=r"poses must have shape \(n, 3\)"):
        lidar_scan([0.0, 0.0, 0.0], [])
    with pytest.raises(ValueError, match="poses must be finite"):
        lidar_scan([[0.0, math.nan, 0.0]], [])
    with pytest.raises(ValueError, match=r"obstacles must have shape"):
        lidar_scan([[0.0, 0.0, 0.0]], [[1.0, 2.0]])
    with pytest.raises(ValueError, match="obstacles radii must be >= 0"):
        lidar_scan([[0.0, 0.0, 0.0]], [[1.0, 2.0, -1.0]])
    with pytest.raises(ValueError, match="obstacles must be finite"):
        lidar_scan([[0.0, 0.0, 0.0]], [[1.0, math.inf, 1.0]])
    with pytest.raises(ValueError, match="rng is required"):
        lidar_scan([[0.0, 0.0, 0.0]], [], LidarParams(noise_std=0.1))
    with pytest.raises(ValueError, match="obstacles per robot must be 2 sets"):
        lidar_scan(np.zeros((2, 3)), np.ones((3, 1, 3)))


def test_hand_placed_scan_helpers():
    from toolbox.sensors import ray_index, scan_from_returns

    assert [ray_index(d) for d in (-180.0, -90.0, 0.0, 90.0, 180.0)] == [0, 18, 36, 54, 0]
    with pytest.raises(ValueError, match="must be a ray's angle"):
        ray_index(2.5)
    s = scan_from_returns({30.0: 0.5}, params=LidarParams(n_rays=12, range_max=4.0))
    assert s.ranges.shape == (1, 12) and s.ranges[0, 7] == 0.5 and s.ranges[0, 0] == 4.0
    assert s.no_return.sum() == 11
