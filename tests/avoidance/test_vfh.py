"""The VFH filter, SPEC (16)-(17): histogram bins, free threshold, activation, circular gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.avoidance import VFH, find_gap, polar_histogram
from toolbox.params import LidarParams, VFHParams
from toolbox.sensors import Scan
from toolbox.sensors import scan_from_returns as scan

ANGLES = LidarParams().angles
STATE, TARGET = np.zeros((1, 5)), np.array([[5.0, 0.0]])


def test_histogram_against_a_brute_force_loop():
    rng = np.random.default_rng(3)
    n = 30
    ranges = rng.uniform(0.1, 3.0, (n, 72))
    no_return = rng.random((n, 72)) < 0.4
    s = Scan(ranges, no_return, ANGLES.copy(), np.zeros((n, 3)))
    for n_bins, rays_per_bin in ((36, 2), (24, 3), (72, 1)):
        h = polar_histogram(s, n_bins, 2.0)
        ref = np.zeros((n, n_bins))
        for i in range(n):
            for k in range(72):  # ray k at -180° + 5° k lies in bin k // (rays per bin)
                if not no_return[i, k] and ranges[i, k] < 2.0:
                    ref[i, k // rays_per_bin] += 1.0 / ranges[i, k]
        np.testing.assert_allclose(h, ref, rtol=1e-13)


@pytest.mark.parametrize(
    ("deg", "bin_"), [(-180, 0), (-175, 0), (-170, 1), (0, 18), (5, 18), (10, 19), (175, 35)]
)
def test_a_single_return_lands_in_its_bin(deg, bin_):
    h = polar_histogram(scan({deg: 0.5}), 36, 2.0)
    assert np.flatnonzero(h[0]).tolist() == [bin_]
    assert h[0, bin_] == pytest.approx(2.0)


def test_returns_at_r_det_do_not_count():
    assert not polar_histogram(scan({0: 2.0, 90: 2.5}), 36, 2.0).any()


def test_front_bins_are_those_sharing_an_arc_with_the_front_sector():
    assert np.flatnonzero(VFH().front_bins).tolist() == [15, 16, 17, 18, 19, 20]


@pytest.mark.parametrize(
    ("row", "active"),
    [
        ({0: 1.0}, True),  # h = 1.0 is not below h_free = 1.0: blocked
        ({0: 1.25}, False),  # h = 0.8 < 1.0: free
        ({0: 1.5, 5: 1.5}, True),  # two returns in bin 18: h = 4/3
        ({-30: 0.5}, True),  # bin 15, [-30°, -20°)
        ({25: 0.5}, True),  # bin 20, [20°, 30°)
        ({30: 0.5}, False),  # bin 21, [30°, 40°): touches the sector at one point only
        ({-35: 0.5}, False),  # bin 14
        ({0: 2.0}, False),  # r_det: not in the histogram
    ],
)
def test_activation_and_the_free_threshold(row, active):
    f = VFH()
    cmd = np.array([[0.6, 0.3]])
    out, mem = f.step(cmd, scan(row), STATE, TARGET, f.init(1))
    assert bool(mem.active[0]) is active
    if not active:
        np.testing.assert_array_equal(out, cmd)


def test_an_obstacle_ahead_steers_to_the_centre_of_the_widest_gap():
    # Bin 18 blocked (rays at 0° and 5°): the one gap runs from bin 19 round to bin 17, 35 bins,
    # whose centre is -180° + 10° (19 + 17.5) = 185° = -175°.
    f = VFH()
    out, mem = f.step(np.array([[0.6, 0.3]]), scan({0: 0.5, 5: 0.5}), STATE, TARGET, f.init(1))
    assert (mem.gap_start[0], mem.gap_width[0]) == (19, 35)
    assert mem.gap_angle[0] == pytest.approx(math.radians(-175.0))
    assert out[0, 0] == pytest.approx(0.7 * 0.6)  # (17)
    assert out[0, 1] == pytest.approx(0.8 * math.radians(-175.0))


def test_the_gap_rule_nearest_to_target_keeps_the_goal_side():
    # Blocked: bins 15-20 (front) and 3-5; free: 21..35, 0..2 (wrapping, 18 bins) and 6..14.
    # Target at -60° lies in bins 6..14 ([-120°, -30°)): the nearest gap, though narrower.
    free = np.ones((1, 36), dtype=bool)
    free[0, [3, 4, 5, 15, 16, 17, 18, 19, 20]] = False
    widest = find_gap(free, np.array([math.radians(-60)]), "widest")
    nearest = find_gap(free, np.array([math.radians(-60)]), "nearest_to_target")
    assert (widest.start[0], widest.width[0]) == (21, 18)
    assert (nearest.start[0], nearest.width[0]) == (6, 9)
    assert nearest.angle[0] == pytest.approx(math.radians(-180 + 10 * 10.5))


def test_a_gap_that_wraps_across_180_degrees():
    free = np.zeros((1, 36), dtype=bool)
    free[0, [34, 35, 0, 1, 2, 3]] = True  # [160°, 180°) ∪ [-180°, -140°): 6 bins
    free[0, [10, 11, 12]] = True
    g = find_gap(free, np.zeros(1))
    assert (g.start[0], g.width[0], bool(g.found[0])) == (34, 6, True)
    assert g.angle[0] == pytest.approx(math.radians(-170.0))  # 190° wrapped


@pytest.mark.parametrize(("target_deg", "start"), [(80.0, 25), (-100.0, 5)])
def test_equally_wide_gaps_go_to_the_one_nearest_the_target(target_deg, start):
    free = np.zeros((1, 36), dtype=bool)
    free[0, 5:9] = True  # centre -110°
    free[0, 25:29] = True  # centre 90°
    g = find_gap(free, np.array([math.radians(target_deg)]))
    assert g.start[0] == start and g.width[0] == 4


def test_all_free_is_one_gap_and_none_free_stops_the_robot():
    g = find_gap(np.ones((1, 36), dtype=bool), np.zeros(1))
    assert bool(g.found[0]) and g.width[0] == 36
    none = find_gap(np.zeros((1, 36), dtype=bool), np.zeros(1))
    assert not none.found[0] and none.start[0] == -1 and none.width[0] == 0
    # Surrounded: every bin blocked, no direction to steer to: v = 0, ω passes.
    f = VFH()
    s = scan({d: 0.5 for d in range(-180, 180, 10)})
    out, mem = f.step(np.array([[0.6, 0.3]]), s, STATE, TARGET, f.init(1))
    assert out.tolist() == [[0.0, 0.3]] and mem.gap_width[0] == 0


def _brute_force_gaps(free: list[bool], beta: float, rule: str) -> set[tuple[int, int]]:
    """Every acceptable (start, width): a tie within rounding may go either way."""
    m = len(free)
    w = 2 * math.pi / m
    if all(free):
        return {(0, m)}
    gaps = []
    for s in range(m):
        if free[s] and not free[s - 1]:
            length = 0
            while free[(s + length) % m]:
                length += 1
            gaps.append((s, length))
    if not gaps:
        return {(-1, 0)}

    def centre_dist(g):
        c = -math.pi + w * (g[0] + g[1] / 2)
        return abs((c - beta + math.pi) % (2 * math.pi) - math.pi)

    def arc_dist(g):
        off = (beta - (-math.pi + w * g[0])) % (2 * math.pi)
        span = w * g[1]
        return 0.0 if off <= span else min(off - span, 2 * math.pi - off)

    def key(g):
        if rule == "widest":
            return (-g[1], centre_dist(g))
        return (arc_dist(g), -g[1], centre_dist(g))

    best = min(key(g) for g in gaps)
    return {g for g in gaps if all(abs(a - b) < 1e-9 for a, b in zip(key(g), best, strict=True))}


@settings(max_examples=200, deadline=None)
@given(
    free=st.lists(st.booleans(), min_size=36, max_size=36),
    beta=st.floats(-math.pi, math.pi),
    rule=st.sampled_from(["widest", "nearest_to_target"]),
)
def test_gap_search_against_brute_force(free, beta, rule):
    g = find_gap(np.array([free]), np.array([beta]), rule)
    assert (int(g.start[0]), int(g.width[0])) in _brute_force_gaps(free, beta, rule)


def test_batch_gap_search_matches_row_by_row():
    rng = np.random.default_rng(11)
    free = rng.random((50, 36)) < 0.6
    beta = rng.uniform(-math.pi, math.pi, 50)
    g = find_gap(free, beta)
    for i in range(50):
        one = find_gap(free[i : i + 1], beta[i : i + 1])
        assert (g.start[i], g.width[i], g.angle[i]) == (one.start[0], one.width[0], one.angle[0])


def test_parameters_change_bins_and_gains():
    f = VFH(VFHParams(n_bins=24, k_gap=0.5, speed_factor=0.5))
    out, mem = f.step(np.array([[0.6, 0.0]]), scan({0: 0.5}), STATE, TARGET, f.init(1))
    assert mem.histogram.shape == (1, 24) and mem.histogram[0, 12] == pytest.approx(2.0)
    assert out[0, 0] == pytest.approx(0.3)
    assert out[0, 1] == pytest.approx(0.5 * mem.gap_angle[0])
    with pytest.raises(ValueError, match="find_gap rule"):
        find_gap(np.ones((1, 36), dtype=bool), np.zeros(1), "random")
