"""Loops from the CasADi model against independent hand derivations."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import lfilter, ss2tf

from toolbox.controllers import PIDController
from toolbox.geometry import tracking_errors
from toolbox.linear import (
    APPROACH_LAWS,
    approach_model,
    channel_gains,
    channel_plant,
    controller_tf,
    error_expressions,
    loop_tf,
    plant_polynomials,
)
from toolbox.params import (
    PIDParams,
    PurePursuitParams,
    RobotParams,
    StateMachineParams,
)

ROBOTS = [
    RobotParams(),
    RobotParams(k_act=2.0, beta_lin=0.0, beta_ang=0.7),
    RobotParams(k_act=17.0, beta_lin=1.0, beta_ang=0.3),
]


def _hand_block(k: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Position-speed block of the unicycle at rest, by hand: q̇ = v, v̇ = k u - (k + β) v."""
    return np.array([[0.0, 1.0], [0.0, -(k + beta)]]), np.array([[0.0], [k]])


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("channel", ["linear", "angular"])
def test_continuous_plant_is_the_hand_derived_transfer_function(robot, channel):
    beta = robot.beta_lin if channel == "linear" else robot.beta_ang
    p = channel_plant(channel, robot)
    # k / (s (s + k + β)), derived by hand from (4)-(5) and (1)/(3) at rest.
    np.testing.assert_allclose(p.num[0][0], [robot.k_act], rtol=1e-12)
    np.testing.assert_allclose(p.den[0][0], [1.0, robot.k_act + beta, 0.0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("channel", ["linear", "angular"])
def test_discrete_plant_is_rk4_of_the_hand_derived_block(robot, channel):
    dt = 0.02
    beta = robot.beta_lin if channel == "linear" else robot.beta_ang
    a, b = _hand_block(robot.k_act, beta)
    # Classic RK4 applied to a linear system with held input is the degree-4 Taylor
    # polynomial of the exponential: an independent route to the step's Jacobians.
    h = dt
    eye = np.eye(2)
    ad = eye + h * a + (h * a) @ (h * a) / 2 + np.linalg.matrix_power(h * a, 3) / 6
    ad = ad + np.linalg.matrix_power(h * a, 4) / 24
    bd = h * (eye + h * a / 2 + (h * a) @ (h * a) / 6 + np.linalg.matrix_power(h * a, 3) / 24) @ b
    num, den = ss2tf(ad, bd, np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    p = channel_plant(channel, robot, dt=dt)
    np.testing.assert_allclose(p.den[0][0], den, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(p.num[0][0], np.trim_zeros(num[0], "f"), rtol=1e-10, atol=1e-15)
    # ... and within RK4's truncation error of the exact zero-order hold: the input path's
    # series stops at h⁴ A³ B, so the leading relative error of the numerator is about
    # (a h)³ / 60 with a = k + β (twice that allowed).
    m = expm(np.block([[a, b], [np.zeros((1, 3))]]) * dt)
    num_z, _ = ss2tf(m[:2, :2], m[:2, 2:], np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    rtol = 2 * ((robot.k_act + beta) * dt) ** 3 / 60
    np.testing.assert_allclose(p.num[0][0], np.trim_zeros(num_z[0], "f"), rtol=rtol)


def test_batched_plant_polynomials_match_the_single_plants():
    k = np.array([r.k_act for r in ROBOTS])
    bl = np.array([r.beta_lin for r in ROBOTS])
    ba = np.array([r.beta_ang for r in ROBOTS])
    for dt in (None, 0.02):
        for ch in ("linear", "angular"):
            num, den = plant_polynomials(ch, k, bl, ba, dt=dt)
            for i, r in enumerate(ROBOTS):
                p = channel_plant(ch, r, dt=dt)
                np.testing.assert_allclose(den[i], p.den[0][0], rtol=1e-12, atol=1e-14)
                np.testing.assert_allclose(
                    np.trim_zeros(num[i], "f"), p.num[0][0], rtol=1e-10, atol=1e-15
                )


def test_error_expressions_match_tracking_errors():
    rng = np.random.default_rng(3)
    xs = ca.SX.sym("x", 5)
    ts = ca.SX.sym("t", 2)
    d, a = error_expressions(xs, ts)
    f = ca.Function("e", [xs, ts], [d, a])
    for _ in range(20):
        state = rng.uniform(-2, 2, 5)
        target = rng.uniform(-2, 2, 2)
        dd, aa = tracking_errors(state[None], target[None])
        got = f(state, target)
        assert float(got[0]) == pytest.approx(float(dd[0]), rel=1e-12)
        # Unwrapped in CasADi; equal modulo 2π.
        diff = (float(got[1]) - float(aa[0]) + np.pi) % (2 * np.pi) - np.pi
        assert abs(diff) < 1e-12


def _near_goal_state(rng, d_max):
    d = rng.uniform(0.05, d_max)
    alpha = rng.uniform(-1.0, 1.0)
    state = np.array([[-d, 0.0, -alpha, rng.uniform(0, 1), rng.uniform(-1, 1)]])
    return state, d, alpha


def _hand_field(law, z, g, p, d):
    """ṡ, α̇, ω̇ derived by hand: ḋ = -v cos α, α̇ = -ω + v sin α / d, ṡ = v̇/d - v ḋ/d²."""
    s, a, w = z
    k, bl, ba = p
    if law in ("p", "sm_drive"):
        v_cmd, w_cmd = g[0] * d, g[1] * a
    elif law == "pp_seed":
        v_cmd, w_cmd = g[1] * d / 2, 2 * np.sin(a) / g[0]
    else:
        v_cmd = g[1] * d / 2
        w_cmd = v_cmd * 2 * np.sin(a) / g[0]
    sdot = k * v_cmd / d - (k + bl) * s + s**2 * np.cos(a)
    adot = -w + s * np.sin(a)
    wdot = k * (w_cmd - w) - ba * w
    return np.array([sdot, adot, wdot])


@pytest.mark.parametrize("law", list(APPROACH_LAWS))
def test_approach_model_matches_an_independent_hand_derivation(law):
    rng = np.random.default_rng(7)
    m = approach_model(law)
    for _ in range(10):
        z = rng.uniform([0.1, -1.0, -1.0], [3.0, 1.0, 1.0])
        if law == "sm_drive":  # the field is the law itself: DRIVE while |α| <= tol = 0.3
            z[1] *= 0.25
        g = rng.uniform([0.3, 0.3], [2.0, 3.0])
        p = rng.uniform([1.0, 0.0, 0.0], [20.0, 1.0, 1.0])
        d = rng.uniform(0.05, 0.3)
        got = np.asarray(m.rhs(z, g, p, d)).ravel()
        np.testing.assert_allclose(got, _hand_field(law, z, g, p, d), rtol=1e-10, atol=1e-12)
        # Jacobian against central differences of the hand field.
        eps = 1e-6
        jac = np.asarray(m.jacobian(z, g, p, d))
        for j in range(3):
            dz = np.zeros(3)
            dz[j] = eps
            fd = (_hand_field(law, z + dz, g, p, d) - _hand_field(law, z - dz, g, p, d)) / (2 * eps)
            np.testing.assert_allclose(jac[:, j], fd, rtol=1e-6, atol=1e-7)


def test_scaled_model_is_autonomous_except_for_curvature_steering():
    z, p = [0.7, 0.2, -0.1], [5.0, 0.1, 0.1]
    for law in ("p", "pp_seed", "sm_drive"):
        m = approach_model(law)
        a = np.asarray(m.rhs(z, [0.5, 0.8], p, 0.1)).ravel()
        b = np.asarray(m.rhs(z, [0.5, 0.8], p, 0.4)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12)
    m = approach_model("pp_curvature")
    a = np.asarray(m.rhs(z, [0.5, 0.8], p, 0.1)).ravel()
    b = np.asarray(m.rhs(z, [0.5, 0.8], p, 0.4)).ravel()
    assert abs(a[2] - b[2]) > 1e-3  # the steering gain Kp d / L_d depends on d


def test_discrete_pid_transfer_function_is_the_controller_as_implemented():
    dt = 0.02
    params = PIDParams(kp_ang=3.0, ki_ang=0.7, kd_ang=0.4)
    ctrl = PIDController(params, dt=dt)
    rng = np.random.default_rng(11)
    errors = np.concatenate([[0.0], rng.uniform(-0.2, 0.2, 60)])  # e_0 = 0: no first-tick kick
    mem = ctrl.init(1)
    out = []
    for e in errors:
        target = np.array([[np.cos(e), np.sin(e)]])  # heading error α = e exactly
        cmd, mem = ctrl.step(np.zeros((1, 5)), target, mem)
        out.append(cmd[0, 1])
    c = controller_tf(params, "angular", dt=dt)
    ref = lfilter(c.num[0][0], c.den[0][0], errors)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)


def test_zero_integral_gain_is_the_reduced_controller():
    c = controller_tf(PIDParams(ki_lin=0.0), "linear", dt=0.02)
    assert len(c.den[0][0]) == 2  # z, no pole at z = 1
    c = controller_tf(PIDParams(ki_lin=0.0, kd_lin=0.0), "linear", dt=0.02)
    assert len(c.den[0][0]) == 1
    c = controller_tf(PIDParams(ki_lin=0.0), "linear")
    assert len(c.den[0][0]) == 1


def test_loop_is_controller_times_plant():
    L = loop_tf(PIDParams(), "linear")
    # k (Kd s² + Kp s + Ki) / (s² (s + k + β)), by hand.
    np.testing.assert_allclose(L.num[0][0], 5.0 * np.array([0.15, 0.8, 0.05]), rtol=1e-12)
    np.testing.assert_allclose(L.den[0][0], [1.0, 5.1, 0.0, 0.0], atol=1e-12)


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="channel"):
        channel_plant("lateral")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="k_act"):
        plant_polynomials("linear", k_act=[-1.0, 2.0])
    with pytest.raises(ValueError, match="beta_ang"):
        plant_polynomials("angular", beta_ang=np.nan)
    with pytest.raises(ValueError, match="dt"):
        channel_plant("linear", dt=0.0)
    with pytest.raises(ValueError, match="linear"):
        channel_gains(StateMachineParams(), "linear", mode="turn")
    with pytest.raises(ValueError, match="mode"):
        channel_gains(StateMachineParams(), "angular")
    with pytest.raises(ValueError, match="distance"):
        channel_gains(PurePursuitParams(steering="curvature"), "angular", distance=3.0)
    with pytest.raises(ValueError, match="law"):
        approach_model("pid")
