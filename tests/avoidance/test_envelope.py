"""The envelope of the ``qp`` filter's guarantee and the checks that try to break it."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toolbox.avoidance import envelope as env_mod
from toolbox.avoidance.envelope import (
    RESERVE,
    Envelope,
    closed_loop_check,
    envelope_families,
    falsify,
    filter_range,
    min_obstacle_radius,
    reachable_box,
    sight_range,
    stop_claim_check,
    stop_clearance,
    stop_reach,
)
from toolbox.avoidance.safety_filter import barrier_rows, shadow_points
from toolbox.params import LidarParams, QPParams, RobotParams
from toolbox.sensors import lidar_scan

SPEC = RobotParams()
LIDAR = LidarParams()


# --- the envelope ---------------------------------------------------------------------------


def test_sample_stays_in_the_envelope_and_reaches_its_corners():
    env = Envelope(corner_share=0.3)
    robots = env.sample(np.random.default_rng(3), 400)
    assert all(env.contains(r) for r in robots)
    assert all(r.robot_radius == 0.2 for r in robots)
    k = np.array([r.k_act for r in robots])
    v = np.array([r.v_max for r in robots])
    # Corners: each end of each range is hit; k_act log-uniform between (median near
    # sqrt(2 * 20) = 6.3).
    lo, hi = env.k_act
    assert np.sum(v == 0.2) > 20 and np.sum(v == 2.0) > 20
    assert np.sum(k == lo) > 20 and np.sum(k == hi) > 20
    inner = k[(k > lo) & (k < hi)]
    assert 0.75 * np.sqrt(lo * hi) < np.median(inner) < 1.25 * np.sqrt(lo * hi)
    assert not env.contains(RobotParams(k_act=25.0))
    assert not env.contains(RobotParams(robot_radius=0.3))


def test_sample_is_reproducible():
    a = Envelope().sample(np.random.default_rng(9), 5)
    b = Envelope().sample(np.random.default_rng(9), 5)
    assert a == b


def test_reach_and_ranges_follow_their_formulas():
    qp = QPParams(margin=0.02)
    assert stop_reach(SPEC) == pytest.approx(1.0 / 5.1)
    assert sight_range(SPEC, qp, LIDAR) == pytest.approx(0.2 + 0.02 + 1.0 / 5.1 + 0.1)
    # A delay of k periods: the scan the filter holds is (k + 1) periods old at most.
    assert sight_range(SPEC, qp, LIDAR, scan_age=0.4) == pytest.approx(0.2 + 0.02 + 1 / 5.1 + 0.4)
    assert filter_range(SPEC, qp, LIDAR) == 2.0
    fast = RobotParams(v_max=2.0, k_act=1.0, beta_lin=0.0)
    assert filter_range(fast, qp, LIDAR) == pytest.approx(0.22 + 2.0 + 0.2 + qp.capsule_max)
    assert reachable_box(SPEC) == pytest.approx((5 / 5.1, 2 * 5 / 5.1))


# --- the smallest obstacle, against a brute force --------------------------------------------


def _brute_worst(robot, qp, rho, apexes, region="head_on", slack=0.0, rotations=48):
    """Brute force: the smallest disc clearance to a circle of radius rho of any robot centre
    the barrier allows (at least d from every return of the circle) within the stop's reach
    (sight_range - d from the sensor, plus ``slack``).

    The circle is scanned by lidar_scan at many rotations of the sensor and at many ranges;
    around its centre O every direction is searched: the d-discs about the returns all
    contain O (rho < d), so along a direction they cover [0, max_i r_i], and the nearest
    allowed centre is at that exit or where the direction enters the reachable disc.
    ``region``: ``head_on``, centres between the sensor and the circle within its angular
    span (what min_obstacle_radius covers); ``front``, anywhere on the sensor's side of it."""
    d = robot.robot_radius + env_mod._margin(qp)
    reach = sight_range(robot, qp, LIDAR) - d + slack
    phi = np.linspace(-np.pi, np.pi, 4001)
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    worst = math.inf
    delta = 2 * np.pi / LIDAR.n_rays
    for apex in apexes:
        centre = np.array([apex + rho, 0.0])
        poses = np.zeros((rotations, 3))
        poses[:, 2] = np.linspace(0.0, delta, rotations, endpoint=False)
        scan = lidar_scan(poses, [[centre[0], centre[1], rho]], LIDAR)
        for k in range(rotations):
            q = scan.points[k][~scan.no_return[k]]
            assert q.shape[0] >= 1
            w = q - centre
            assert np.all(np.hypot(w[:, 0], w[:, 1]) < d)
            t = u @ w.T  # (directions, returns)
            exit_r = (t + np.sqrt(t**2 - np.sum(w**2, axis=1) + d**2)).max(axis=1)
            b = u @ centre  # within reach of the sensor at the origin: |O + r u| <= reach
            disc = b**2 - (centre @ centre - reach**2)
            ok = disc >= 0
            root = np.sqrt(np.where(ok, disc, 0.0))
            r = np.maximum(exit_r, -b - root)
            ok &= r <= -b + root
            p = centre + r[:, None] * u
            ok &= p[:, 0] <= centre[0]  # the sensor's side of the circle
            if region == "head_on":
                ok &= np.abs(np.arctan2(p[:, 1], p[:, 0])) <= np.arcsin(rho / centre[0])
            if ok.any():
                worst = min(worst, float((r[ok] - rho - robot.robot_radius).min()))
    return worst


def _apexes(robot, qp, n=10):
    d = robot.robot_radius + env_mod._margin(qp)
    top = sight_range(robot, qp, LIDAR) - d + robot.robot_radius
    return np.linspace(robot.robot_radius + 0.01, top, n)


@pytest.mark.parametrize(
    ("robot", "margin"),
    [
        (SPEC, 0.02),  # SPEC's robot at the brief's margin
        (SPEC, None),  # the filter's derived margin
        (RobotParams(v_max=1.5, k_act=2.0, beta_lin=0.0), 0.02),  # a long reach
        (RobotParams(v_max=1.5, k_act=2.0, beta_lin=0.0), None),
        (RobotParams(v_max=0.2, k_act=20.0), 0.02),  # a short one (m >= a)
    ],
)
def test_min_obstacle_radius_against_brute_force(robot, margin):
    qp = QPParams(robot=robot, margin=margin)
    rho = min_obstacle_radius(robot, qp, LIDAR)
    assert math.isfinite(rho)
    worst = _brute_worst(robot, qp, rho, _apexes(robot, qp))
    assert worst >= RESERVE - 1e-6  # the guarantee: RESERVE kept for the other terms


def test_min_obstacle_radius_is_tight_and_needs_the_discs_curvature():
    # With the reach stretched so that the notch of two returns at the sight range is
    # reachable, a circle of the smallest radius leaves exactly RESERVE; the budget "margin
    # less RESERVE" alone (without the disc's curvature over the half-chord) would collide.
    qp = QPParams(margin=0.02)
    rho = min_obstacle_radius(SPEC, qp, LIDAR)
    assert rho == pytest.approx(0.0229, abs=1e-4)
    top = sight_range(SPEC, qp, LIDAR)
    delta = math.pi / LIDAR.n_rays
    a = top * math.sin(delta)

    def apexes(radius):  # the circle's apex where two returns at the sight range hit it
        sagitta = radius - math.sqrt(radius**2 - a**2)
        return top * math.cos(delta) - sagitta + np.linspace(-0.002, 0.0, 5)

    tight = _brute_worst(SPEC, qp, rho, apexes(rho), slack=0.002, rotations=96)
    assert tight == pytest.approx(RESERVE, abs=1e-6)
    m = 0.02 - RESERVE
    brief = (m * m + a * a) / (2 * m)
    assert _brute_worst(SPEC, qp, brief, apexes(brief), slack=0.002, rotations=96) < 0.0


@pytest.mark.xfail(
    strict=True,
    reason="the ray-spacing bound covers approaches head-on; a robot whose stop reaches the "
    "side of a circle seen by one or two rays can touch it (see the report)",
)
def test_a_long_reach_exposes_the_side_of_a_small_circle():
    robot = RobotParams(v_max=1.5, k_act=3.5, beta_lin=0.5)
    qp = QPParams(robot=robot)
    rho = min_obstacle_radius(robot, qp, LIDAR)
    worst = _brute_worst(robot, qp, rho, _apexes(robot, qp, 16), region="front")
    assert worst >= 0.0


def test_min_obstacle_radius_is_infinite_where_nothing_is_covered():
    assert min_obstacle_radius(SPEC, QPParams(margin=0.0), LIDAR) == math.inf
    far = RobotParams(v_max=2.0, k_act=1.0, beta_lin=0.0)
    assert min_obstacle_radius(far, QPParams(robot=far, margin=0.02), LIDAR) == math.inf


# --- the roll under the stop, against solve_ivp ----------------------------------------------


def _oracle(x0, robot, obstacles):
    """SPEC (1)-(5) under u = 0 at tight tolerance, the clearance sampled every 0.1 ms."""
    k, bl, ba = robot.k_act, robot.beta_lin, robot.beta_ang

    def f(_t, z):
        return [
            z[3] * np.cos(z[2]),
            z[3] * np.sin(z[2]),
            z[4],
            -(k + bl) * z[3],
            -(k + ba) * z[4],
        ]

    t_end = 20.0 / (k + min(bl, ba))
    sol = solve_ivp(f, (0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    t = np.linspace(0.0, t_end, int(t_end / 1e-4) + 1)
    z = sol.sol(t)
    obs = np.asarray(obstacles)
    gaps = np.hypot(z[0][:, None] - obs[:, 0], z[1][:, None] - obs[:, 1]) - obs[:, 2]
    return float(gaps.min() - robot.robot_radius)


CASES = [
    # head-on into a circle at 1 m/s
    ([0.0, 0.0, 0.0, 1.0, 0.0], SPEC, [[0.75, 0.0, 0.3]]),
    # a grazing pass at 2 m/s, long roll: the closest approach falls between ticks
    (
        [0.0, 0.0, 0.0, 2.0, 0.0],
        RobotParams(v_max=2.0, k_act=1.0, beta_lin=0.0),
        [[0.7, 0.35, 0.1], [3.0, -1.0, 0.2]],
    ),
    # curling into a circle on the right, a != b
    (
        [0.0, 0.0, -0.68, 1.31, -2.93],
        RobotParams(k_act=1.04, beta_lin=0.0, beta_ang=0.27, v_max=1.6, omega_max=3.7),
        [[-0.4926, -0.5763, 0.2607]],
    ),
    # the stiffest corner, reversing
    (
        [0.1, -0.2, 2.0, -2.0, 4.0],
        RobotParams(v_max=2.0, omega_max=4.0, k_act=20.0, beta_lin=1.0, beta_ang=1.0),
        [[-0.45, -0.15, 0.05], [0.5, 0.5, 0.3]],
    ),
    # receding from the nearest circle: the minimum is the start
    ([0.0, 0.0, np.pi, 0.8, 0.5], SPEC, [[0.5, 0.0, 0.2]]),
]


@pytest.mark.parametrize(("x0", "robot", "obstacles"), CASES)
def test_stop_clearance_matches_an_ode_solver(x0, robot, obstacles):
    got = stop_clearance(np.array([x0]), robot, obstacles)
    assert got.shape == (1,)
    # RK4 at dt = 0.02 against the exact flow: well below RESERVE.
    assert got[0] == pytest.approx(_oracle(np.array(x0), robot, obstacles), abs=5e-5)


def test_stop_clearance_batches_robots_and_padding():
    states = np.array([c[0] for c in CASES])
    robots = [c[1] for c in CASES]
    obstacles = np.zeros((len(CASES), 3, 3))  # radius 0 pads
    for i, c in enumerate(CASES):
        obstacles[i, : len(c[2])] = c[2]
    batch = stop_clearance(states, robots, obstacles)
    one_by_one = [stop_clearance(np.array([c[0]]), c[1], c[2])[0] for c in CASES]
    np.testing.assert_allclose(batch, one_by_one, atol=1e-12)
    assert stop_clearance(states[:1], SPEC, np.zeros((0, 3)))[0] == math.inf


# --- the checks: expected to find nothing, and able to find something -------------------------


def test_stop_claim_check_finds_no_collision():
    r = stop_claim_check(2000, seed=1, robots_per_draw=250, chunk=2000)
    assert r.kept == 2000 and r.drawn >= r.kept
    assert r.collisions == 0
    assert r.worst >= 0.0


def test_stop_claim_check_detects_a_barrier_that_ignores_the_obstacles(monkeypatch):
    def blind(state, points, params=None, parts=False):
        n, k = np.asarray(points).shape[:2]
        shape = (n, k, 2) if parts else (n, k)
        return np.full(shape, 1.0), np.full(shape, 1.0), np.zeros((*shape, 2))

    monkeypatch.setattr(env_mod, "barrier_rows", blind)
    r = stop_claim_check(500, seed=1, robots_per_draw=250, chunk=500)
    assert r.collisions > 0 and r.worst < 0.0


def test_stop_claim_check_is_reproducible():
    a = stop_claim_check(300, seed=5, robots_per_draw=100, chunk=300)
    b = stop_claim_check(300, seed=5, robots_per_draw=100, chunk=300)
    assert (a.kept, a.drawn, a.collisions, a.worst) == (b.kept, b.drawn, b.collisions, b.worst)
    np.testing.assert_array_equal(a.worst_state, b.worst_state)


def test_closed_loop_check_finds_no_collision():
    r = closed_loop_check(2000, duration=0.5, seed=2, robots_per_draw=40)
    assert r.states >= 2000 and r.robots == 80
    assert sum(r.status_counts.values()) == r.states
    assert sum(row["robots"] for row in r.by_command.values()) == r.robots
    assert r.collisions == 0
    assert r.worst >= 0.0


def test_closed_loop_check_detects_a_pass_through_filter(monkeypatch):
    class Blind:
        """The nominal command passes unchanged (status "nominal" on every tick)."""

        def __init__(self, params=None):
            self.params = params

        def init(self, n):
            return SimpleNamespace(status=np.zeros(n, dtype=np.int8))

        def step(self, command, scan, state, target, memory):
            return np.array(command, dtype=float), memory

    monkeypatch.setattr(env_mod, "SafetyFilter", Blind)
    r = closed_loop_check(1000, duration=1.0, seed=2, robots_per_draw=50)
    assert r.collisions > 0
    assert r.by_command["ram"]["collisions"] > 0


def test_closed_loop_check_is_reproducible():
    a = closed_loop_check(300, duration=0.2, seed=4, robots_per_draw=30)
    b = closed_loop_check(300, duration=0.2, seed=4, robots_per_draw=30)
    assert (a.collisions, a.worst, a.status_counts) == (b.collisions, b.worst, b.status_counts)


def test_falsify_finds_no_case_with_h_nonnegative_that_collides():
    r = falsify(1200, seed=0, population=100, restarts=2)
    assert r.evaluations == 1200 and r.generations == 12 and len(r.history) == 12
    assert r.feasible > 0
    assert r.worst >= 0.0


def test_falsify_detects_a_barrier_that_ignores_the_obstacles(monkeypatch):
    def blind(state, points, params=None, parts=False):
        n, k = np.asarray(points).shape[:2]
        shape = (n, k, 2) if parts else (n, k)
        return np.full(shape, 1.0), np.full(shape, 1.0), np.zeros((*shape, 2))

    monkeypatch.setattr(env_mod, "barrier_rows", blind)
    r = falsify(300, seed=0, population=60, restarts=1)
    assert r.worst < 0.0
    # The search improves on its own first generation.
    assert r.history[-1] <= r.history[0]


def test_falsify_is_reproducible():
    a = falsify(120, seed=3, population=40, restarts=1)
    b = falsify(120, seed=3, population=40, restarts=1)
    assert a.history == b.history and a.worst == b.worst


def test_envelope_families_give_plain_numbers():
    out = envelope_families(n_worlds=1, controllers=("p",), families=("close_start", "fault_delay"))
    json.dumps(out)  # plain ints, floats and strings
    assert set(out["families"]) == {"close_start", "fault_delay"}
    cell = out["families"]["close_start"]["p"]
    assert cell["worlds"] == 1 and cell["obstacles_mean"] == 13.0
    for fam in out["families"].values():
        assert fam["p"]["collisions"] == 0
        assert math.isfinite(fam["p"]["min_clearance_m"])


# --- bad arguments ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: Envelope(v_max=(2.0, 1.0)), "v_max"),
        (lambda: Envelope(k_act=(0.0, 5.0)), "k_act"),
        (lambda: Envelope(beta_lin=(-1.0, 1.0)), "beta_lin"),
        (lambda: Envelope(corner_share=2.0), "corner_share"),
        (lambda: Envelope(robot_radius=-0.1), "robot_radius"),
        (lambda: Envelope().sample(np.random.default_rng(0), 0), "n"),
        (lambda: Envelope().sample(0, 3), "rng"),
        (lambda: Envelope().contains("robot"), "robot"),
        (lambda: stop_reach("robot"), "robot"),
        (lambda: sight_range(SPEC, scan_age=-1.0), "scan_age"),
        (lambda: sight_range(SPEC, qp="qp"), "qp"),
        (lambda: min_obstacle_radius(SPEC, lidar="lidar"), "lidar"),
        (lambda: stop_clearance(np.zeros((2, 4)), SPEC, [[1, 0, 0.1]]), "states"),
        (lambda: stop_clearance(np.zeros((2, 5)), [SPEC], [[1, 0, 0.1]]), "robots"),
        (lambda: stop_clearance(np.zeros((2, 5)), [SPEC, "x"], [[1, 0, 0.1]]), "robots[1]"),
        (lambda: stop_clearance(np.zeros((2, 5)), SPEC, np.zeros((3, 1, 3))), "obstacles"),
        (lambda: stop_clearance(np.zeros((2, 5)), SPEC, [[1, 0, 0.1]], dt=-0.1), "dt"),
        (lambda: stop_claim_check(0), "n"),
        (lambda: stop_claim_check(10, seed=-1), "seed"),
        (lambda: stop_claim_check(10, envelope="e"), "envelope"),
        (lambda: stop_claim_check(10, robots_per_draw=0), "robots_per_draw"),
        (lambda: closed_loop_check(10, duration=-1.0), "duration"),
        (lambda: closed_loop_check(10, lidar=LidarParams(rate=7.0)), "rate"),
        (lambda: falsify(0), "evaluations"),
        (lambda: falsify(10, population=4), "population"),
        (lambda: envelope_families(n_worlds=0), "n_worlds"),
        (lambda: envelope_families(controllers=("nope",)), "controllers"),
        (lambda: envelope_families(n_worlds=1, families=("nope",)), "families"),
    ],
)
def test_bad_arguments_raise_naming_the_parameter(call, name):
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        call()


def test_the_stop_from_h_nonnegative_clears_a_circle_it_curls_around():
    # Found by stop_claim_check at k_act 1-2 (n = 100,000): a long stop curls 2.2 rad around
    # a circle into its shadow, 73 mm into it, from a state with h >= 0 on every return. The
    # shadow's points (safety_filter.shadow_points) are what rule that state out.
    robot = RobotParams(k_act=1.0411, beta_lin=0.0, beta_ang=0.2747, v_max=1.6026, omega_max=3.7248)
    state = np.array([[0.0, 0.0, -0.6776, 1.3101, -2.9254]])
    circle = np.array([[-0.4926, -0.5763, 0.2607]])
    params = env_mod._filter_params(QPParams(), robot, LIDAR)
    scan = lidar_scan(state, circle, LIDAR)
    clear = stop_clearance(state, robot, circle)[0]
    assert clear < -0.05  # the stop does run into it
    returns = scan.points[:, ~scan.no_return[0]]
    assert barrier_rows(state, returns, params)[0].min() >= 0  # the returns alone miss it
    min_h = env_mod._min_h(state, scan, params, params.zones.r_det)[0]
    assert min_h < 0  # the claim: h >= 0 on every barrier point => the stop is clear


def test_shadow_points_lie_on_free_rays_behind_a_silhouette():
    # Against the geometry: every shadow point lies outside the circle, on a ray that the
    # scan read as free up to there, at least as far as some return of the circle; and the
    # sensor's view of the circle has shadows on both of its sides.
    pose = np.zeros((1, 3))
    circle = np.array([[0.42, 0.05, 0.12]])
    qp = QPParams()
    scan = lidar_scan(pose, circle, LIDAR)
    pts, ok = shadow_points(scan, qp)
    p = pts[ok]
    assert p.shape[0] >= 2
    assert np.all(np.hypot(p[:, 0] - 0.42, p[:, 1] - 0.05) > 0.12)
    bearing = np.arctan2(p[:, 1], p[:, 0])
    ray = np.rint((bearing - scan.angles[0]) / (2 * np.pi / LIDAR.n_rays)).astype(int) % 72
    ranges = np.where(scan.no_return[0], np.inf, scan.ranges[0])
    dist = np.hypot(p[:, 0], p[:, 1])
    assert np.all(dist < ranges[ray])
    assert np.all(dist >= scan.ranges[0][~scan.no_return[0]].min() - 1e-12)
    side = np.sign(bearing - np.arctan2(0.05, 0.42))
    assert {-1.0, 1.0} <= set(side)
    assert np.all(dist < qp.sight_range)
