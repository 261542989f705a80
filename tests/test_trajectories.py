"""The figure-eight, its curvature and the forward look-ahead search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.trajectories import (
    curvature,
    figure_eight,
    lookahead_index,
    nearest_on_curve,
    remaining_length,
    speed_profile,
)


def test_figure_eight_points():
    pts, t = figure_eight(2.0, 1.0, 200)
    assert pts.shape == (200, 2) and t[1] - t[0] == pytest.approx(2 * math.pi / 200)
    np.testing.assert_allclose(pts[:, 0], 2 * np.sin(t))
    np.testing.assert_allclose(pts[:, 1], np.sin(t) * np.cos(t))


def test_curvature_zero_at_crossover_and_lobe_tips():
    # Crossover t = 0, π: an inflection point. Lobe tip t = π/2: κ = a / b² = 2 by hand.
    assert curvature([0.0, math.pi]) == pytest.approx([0.0, 0.0], abs=1e-12)
    assert curvature(math.pi / 2) == pytest.approx(2.0)


def test_curvature_matches_a_finite_difference_of_the_curve_and_peaks_near_2_15():
    t = np.linspace(0, 2 * math.pi, 20001)
    h = 1e-4

    def p(tt):
        return np.stack([2 * np.sin(tt), np.sin(tt) * np.cos(tt)])

    d1 = (p(t + h) - p(t - h)) / (2 * h)
    d2 = (p(t + h) - 2 * p(t) + p(t - h)) / h**2
    numeric = np.abs(d1[0] * d2[1] - d1[1] * d2[0]) / (d1[0] ** 2 + d1[1] ** 2) ** 1.5
    np.testing.assert_allclose(curvature(t), numeric, atol=1e-5)
    peak = curvature(t).max()
    assert peak == pytest.approx(2.15, abs=0.01)  # SPEC §6: ≈ 2.15 1/m near the lobe ends
    assert (
        abs(abs(t[np.argmax(curvature(t))] - math.pi / 2) % math.pi) > 0.05
    )  # not at the tip itself


def test_speed_profile():
    np.testing.assert_allclose(
        speed_profile([0.0, 1.0, 3.0], v_nom=0.3, c_kappa=1.0), [0.3, 0.15, 0.075]
    )


def brute_lookahead(path, pos, start, L):
    for j in range(start, len(path)):
        if math.dist(path[j], pos) >= L:
            return j
    return len(path) - 1


def test_lookahead_index_against_brute_force():
    rng = np.random.default_rng(0)
    path, _ = figure_eight()
    pos = rng.uniform(-2, 2, size=(50, 2))
    start = rng.integers(0, 200, 50)
    L = rng.uniform(0.1, 2.0, 50)
    got = lookahead_index(path, pos, start, L)
    want = [brute_lookahead(path, pos[i], start[i], L[i]) for i in range(50)]
    assert got.tolist() == want


def test_lookahead_never_goes_back():
    path = np.column_stack([np.linspace(0, 5, 51), np.zeros(51)])
    # A robot near the start but with the index already at 30 stays at 30.
    assert lookahead_index(path, np.array([[0.0, 0.0]]), np.array([30]), 0.5).tolist() == [30]


def test_remaining_length():
    path = np.column_stack([np.linspace(0, 5, 51), np.zeros(51)])
    np.testing.assert_allclose(remaining_length(path, np.array([0, 25, 50])), [5.0, 2.5, 0.0])


def test_bad_figure_eight():
    with pytest.raises(ValueError, match="a and b must be finite and > 0"):
        figure_eight(a=0.0)
    with pytest.raises(ValueError, match="n must be an integer >= 3"):
        figure_eight(n=2)


def test_cross_track_error_is_zero_on_the_curve_and_the_offset_along_the_normal():
    from toolbox.trajectories import cross_track_error

    rng = np.random.default_rng(4)
    t = rng.uniform(0, 2 * np.pi, 300)
    a, b = 2.0, 1.0
    on = np.stack([a * np.sin(t), b * np.sin(t) * np.cos(t)], axis=1)
    assert np.max(cross_track_error(on)) < 1e-10
    # Off along the unit normal by less than the smallest radius of curvature (~0.46 m), and
    # away from the crossover where the other branch is near: the error is the offset.
    far = np.abs(np.sin(t)) > 0.3
    tangent = np.stack([a * np.cos(t), b * np.cos(2 * t)], axis=1)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / np.hypot(*tangent.T)[:, None]
    offset = rng.uniform(-0.1, 0.1, t.size)
    moved = on + offset[:, None] * normal
    np.testing.assert_allclose(cross_track_error(moved)[far], np.abs(offset)[far], atol=1e-9)


def test_cross_track_error_against_brute_force():
    from toolbox.trajectories import cross_track_error

    rng = np.random.default_rng(5)
    p = rng.uniform([-2.5, -1.0], [2.5, 1.0], (200, 2))
    dense = np.linspace(0, 2 * np.pi, 2_000_001)
    curve = np.stack([2 * np.sin(dense), np.sin(dense) * np.cos(dense)], axis=1)
    tree = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(curve)
    brute, _ = tree.query(p)
    # The dense vertices are h ≈ 7e-6 m apart: the nearest vertex overstates the distance d
    # by at most h² / (8 d), below 1e-8 m for d > 1 mm (true of every point drawn here).
    assert brute.min() > 1e-3
    np.testing.assert_allclose(cross_track_error(p), brute, atol=1e-8)


def _dense_nearest(points, a=2.0, b=1.0, samples=1 << 20):
    """Reference near the crossover: brute force over both branches' stretch within 0.01 rad
    of it (every nearest point of a point within 6 mm lies there), 2^20 samples each: an arc
    spacing of 4e-8 m, so the distances are exact to ~1e-12 m. No Newton."""
    w = np.linspace(-0.01, 0.01, samples)
    t = np.concatenate([w, np.pi + w])
    cx, cy = a * np.sin(t), b * np.sin(t) * np.cos(t)
    return np.array([np.sqrt(np.min((cx - x) ** 2 + (cy - y) ** 2)) for x, y in points])


def test_nearest_on_curve_takes_the_nearer_branch_at_the_crossover():
    # Points within a few mm of the crossover, where the two branches meet at 53°: the
    # reference is brute force on a dense sampling of both branches there.
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.004, 0.004, (200, 2))
    d, _ = nearest_on_curve(pts)
    ref = _dense_nearest(pts)
    np.testing.assert_allclose(d, ref, atol=2e-9)
    # And one found by the report: 0.488 mm from one branch, its nearest sample on the other.
    far = np.array([[0.0009, -0.0013]])
    assert nearest_on_curve(far)[0][0] == pytest.approx(_dense_nearest(far)[0], abs=2e-9)
