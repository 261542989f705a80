"""The CasADi model, its integrators and linearisations against analytic references."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from toolbox.integration import measured_order, rollout
from toolbox.model import BatchStep, build_model, euler, linearize, linearize_discrete, rk4
from toolbox.params import RobotParams

ROBOT = RobotParams()
P = ROBOT.model_parameters
MODEL = build_model()


def hand_rhs(x, u, k, bl, ba):
    """SPEC (1)-(5), written out independently of toolbox.model."""
    _, _, th, v, w = x
    return np.array(
        [v * math.cos(th), v * math.sin(th), w, k * (u[0] - v) - bl * v, k * (u[1] - w) - ba * w]
    )


def exact_arc(v, w, t):
    """Pose on the circle of radius v/w through the origin, starting along +x."""
    return np.array([v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t])


def test_right_hand_side_is_spec_1_to_5():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, u = rng.normal(size=5), rng.normal(size=2)
        k, bl, ba = rng.uniform(0.5, 10), rng.uniform(0, 1), rng.uniform(0, 1)
        got = np.asarray(MODEL.f(x, u, [k, bl, ba])).ravel()
        np.testing.assert_allclose(got, hand_rhs(x, u, k, bl, ba), rtol=1e-14, atol=1e-14)


def test_names_and_shapes():
    assert MODEL.state_names == ("x", "y", "theta", "v", "omega")
    assert MODEL.input_names == ("v_cmd", "omega_cmd")
    assert MODEL.param_names == ("k_act", "beta_lin", "beta_ang")
    assert MODEL.x.shape == (5, 1) and MODEL.u.shape == (2, 1) and MODEL.p.shape == (3, 1)


def steady_commands(v, w, robot=ROBOT):
    return [
        v * (robot.k_act + robot.beta_lin) / robot.k_act,
        w * (robot.k_act + robot.beta_ang) / robot.k_act,
    ]


def arc_error(step_factory, dt, v=0.8, w=1.5, duration=8.0):
    n = round(duration / dt)
    xs = rollout(step_factory(MODEL, dt), [0, 0, 0, v, w], steady_commands(v, w), P, n)
    return np.linalg.norm(xs[-1, :3] - exact_arc(v, w, n * dt))


def test_rk4_global_order_on_the_exact_arc():
    dts = [0.08, 0.04, 0.02]
    errors = [arc_error(rk4, dt) for dt in dts]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    order = np.log2(ratios)
    assert np.all((order > 3.7) & (order < 4.3)), order
    # Halving dt divides the error by about 16.
    assert all(12 < r < 20 for r in ratios)


def test_euler_global_order_on_the_exact_arc():
    errors = [arc_error(euler, dt) for dt in (0.04, 0.02, 0.01)]
    order = np.log2(errors[1] / errors[2])
    assert 0.9 < order < 1.1


def test_measured_order_fits_a_power_law():
    dts = np.array([0.1, 0.05, 0.025])
    assert measured_order(dts, 3.0 * dts**4) == pytest.approx(4.0)


def test_steady_state_speed():
    for v_cmd, w_cmd in [(1.0, 0.0), (0.5, -1.5), (-0.3, 2.0)]:
        xs = rollout(rk4(MODEL, 0.02), np.zeros(5), [v_cmd, w_cmd], P, 1000)  # 20 s = 100 τ
        k = ROBOT.k_act
        assert xs[-1, 3] == pytest.approx(k * v_cmd / (k + ROBOT.beta_lin), rel=1e-12)
        assert xs[-1, 4] == pytest.approx(k * w_cmd / (k + ROBOT.beta_ang), rel=1e-12, abs=1e-15)


def test_first_order_speed_response():
    dt, n = 0.02, 50
    xs = rollout(rk4(MODEL, dt), np.zeros(5), [1.0, 0.0], P, n)
    a = ROBOT.k_act + ROBOT.beta_lin
    v_ss = ROBOT.k_act / a
    steps = np.arange(n + 1)
    # RK4 applied to v' = -a (v - v_ss) multiplies the deviation by exactly the 4th-order
    # Taylor polynomial of exp(-a dt) each step.
    h = a * dt
    amplification = 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24
    np.testing.assert_allclose(xs[:, 3], v_ss * (1 - amplification**steps), rtol=1e-13, atol=1e-15)
    # Against the exact exponential the local error is about h^5/120 = 9e-8 per step, so the
    # accumulated error stays below 4e-7 over the transient.
    np.testing.assert_allclose(xs[:, 3], v_ss * (1 - np.exp(-a * steps * dt)), atol=4e-7)


def test_straight_line_and_turning_in_place():
    v = 0.5
    xs = rollout(rk4(MODEL, 0.02), [1.0, 2.0, math.pi / 3, v, 0.0], steady_commands(v, 0.0), P, 100)
    t = 2.0
    np.testing.assert_allclose(
        xs[-1, :3], [1 + v * t * 0.5, 2 + v * t * math.sqrt(3) / 2, math.pi / 3], atol=1e-12
    )
    w = 1.2
    xs = rollout(rk4(MODEL, 0.02), [1.0, 2.0, 0.0, 0.0, w], steady_commands(0.0, w), P, 100)
    np.testing.assert_allclose(xs[-1, :3], [1.0, 2.0, w * t], atol=1e-12)


def test_euler_step_is_one_explicit_step():
    rng = np.random.default_rng(2)
    x, u = rng.normal(size=5), rng.normal(size=2)
    got = np.asarray(euler(MODEL, 0.1)(x, u, P)).ravel()
    np.testing.assert_allclose(got, x + 0.1 * hand_rhs(x, u, *P), rtol=1e-14)


def finite_difference_jacobian(fun, x, h=1e-6):
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_continuous_jacobians_match_finite_differences_and_hand_derivation():
    rng = np.random.default_rng(3)
    for _ in range(10):
        x0, u0 = rng.normal(size=5), rng.normal(size=2)
        sys = linearize(MODEL, x0, u0, ROBOT)
        fa = finite_difference_jacobian(lambda x, u0=u0: hand_rhs(x, u0, *P), x0)
        fb = finite_difference_jacobian(lambda u, x0=x0: hand_rhs(x0, u, *P), u0)
        np.testing.assert_allclose(sys.A, fa, atol=1e-8)
        np.testing.assert_allclose(sys.B, fb, atol=1e-8)
        th, v = x0[2], x0[3]
        a_hand = np.zeros((5, 5))
        a_hand[0, 2], a_hand[0, 3] = -v * math.sin(th), math.cos(th)
        a_hand[1, 2], a_hand[1, 3] = v * math.cos(th), math.sin(th)
        a_hand[2, 4] = 1.0
        a_hand[3, 3] = -(ROBOT.k_act + ROBOT.beta_lin)
        a_hand[4, 4] = -(ROBOT.k_act + ROBOT.beta_ang)
        np.testing.assert_allclose(sys.A, a_hand, atol=1e-15)


def test_discrete_jacobians_match_finite_differences_of_the_step():
    step = rk4(MODEL, 0.02)
    rng = np.random.default_rng(4)
    for _ in range(10):
        x0, u0 = rng.normal(size=5), rng.normal(size=2)
        sys = linearize_discrete(step, x0, u0, ROBOT, dt=0.02)
        fx = finite_difference_jacobian(lambda x, u0=u0: np.asarray(step(x, u0, P)).ravel(), x0)
        fu = finite_difference_jacobian(lambda u, x0=x0: np.asarray(step(x0, u, P)).ravel(), u0)
        np.testing.assert_allclose(sys.A, fx, atol=1e-8)
        np.testing.assert_allclose(sys.B, fu, atol=1e-8)
        assert sys.dt == 0.02


def test_discrete_linearisation_approximates_the_zoh_discretisation():
    # At an equilibrium (the robot at rest, zero command) the linearisation is time-invariant
    # and RK4 of a linear system is the 4th-order Taylor polynomial of exp(A dt): the step's
    # Jacobians approach the exact ZOH discretisation with an O(dt^5) gap. (Along a moving
    # trajectory the step's Jacobian is the time-varying transition matrix instead.)
    x0, u0 = [1.0, 2.0, 0.3, 0.0, 0.0], [0.0, 0.0]
    cont = linearize(MODEL, x0, u0, ROBOT)
    disc = linearize_discrete(rk4(MODEL, 0.02), x0, u0, ROBOT, dt=0.02)
    n, m = 5, 2
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = cont.A, cont.B
    zoh = expm(big * 0.02)
    # Entry-wise the truncation is about ((k + β) dt)^5 / 120 ≈ 1e-7 times the entry's scale.
    np.testing.assert_allclose(disc.A, zoh[:n, :n], atol=5e-7)
    np.testing.assert_allclose(disc.B, zoh[:n, n:], atol=5e-7)
    # Halving dt shrinks the gap by about 2^5 (per step); a structural error would not.
    half = linearize_discrete(rk4(MODEL, 0.01), x0, u0, ROBOT, dt=0.01)
    zoh_half = expm(big * 0.01)
    gap = np.abs(disc.A - zoh[:n, :n]).max()
    gap_half = np.abs(half.A - zoh_half[:n, :n]).max()
    assert 20 < gap / gap_half < 40


def test_state_space_names():
    sys = linearize(MODEL, np.zeros(5), np.zeros(2))
    assert sys.state_labels == ["x", "y", "theta", "v", "omega"]
    assert sys.input_labels == ["v_cmd", "omega_cmd"]
    assert sys.isctime()
    dsys = linearize_discrete(rk4(MODEL, 0.02), np.zeros(5), np.zeros(2), dt=0.02)
    assert dsys.isdtime() and dsys.state_labels == sys.state_labels


def test_batch_step_equals_single_steps():
    step = rk4(MODEL, 0.02)
    rng = np.random.default_rng(5)
    n = 7
    x, u = rng.normal(size=(n, 5)), rng.normal(size=(n, 2))
    p = np.column_stack([rng.uniform(1, 20, n), rng.uniform(0, 1, n), rng.uniform(0, 1, n)])
    batch = BatchStep(step, n)
    got = batch(x, u, p)
    want = np.stack([np.asarray(step(x[i], u[i], p[i])).ravel() for i in range(n)])
    np.testing.assert_array_equal(got, want)
    # The output is a fresh array each call; the inputs are not modified.
    again = batch(x, u, p)
    assert again is not got
    np.testing.assert_array_equal(again, got)
    # Shared parameters broadcast.
    np.testing.assert_array_equal(batch(x, u, P), batch(x, u, np.tile(P, (n, 1))))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_batch_step_refuses_bad_sizes(bad):
    with pytest.raises(ValueError, match="BatchStep n must be an integer >= 1"):
        BatchStep(rk4(MODEL, 0.02), bad)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf])
def test_integrators_refuse_bad_steps(bad):
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        rk4(MODEL, bad)
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        euler(MODEL, bad)


def test_linearize_refuses_bad_operating_points():
    with pytest.raises(ValueError, match="x0 must be 5 finite numbers"):
        linearize(MODEL, [0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match="u0 must be 2 finite numbers"):
        linearize(MODEL, np.zeros(5), [0, math.nan])
    bad_step = ca.Function(
        "g", [ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 3)], [ca.SX.zeros(2)]
    )
    with pytest.raises(ValueError, match=r"step must take \(x\[5\], u\[2\], p\[3\]\)"):
        linearize_discrete(bad_step, np.zeros(5), np.zeros(2), dt=0.02)


def test_rollout_refuses_bad_lengths():
    with pytest.raises(ValueError, match="n_steps must be an integer >= 1"):
        rollout(rk4(MODEL, 0.02), np.zeros(5), np.zeros(2), P, 0)
