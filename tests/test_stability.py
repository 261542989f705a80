"""Stability maps, margins and the approach phase against independent references."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import quad

from toolbox.linear import loop_tf
from toolbox.params import PIDParams, PParams, RobotParams, gain_box
from toolbox.stability import (
    approach_equilibrium,
    box_fraction,
    classify_runs,
    hurwitz_stable,
    margins_control,
    margins_sweep,
    pid_characteristic,
    pid_stable,
    polynomial_roots,
    predict,
    robustness_map,
    schur_stable,
    validate,
)


def _companion_roots(c: np.ndarray) -> np.ndarray:
    """Roots by eigenvalues of companion matrices, built here independently of the library."""
    c = c / c[:, :1]
    n = c.shape[1] - 1
    m = np.zeros((c.shape[0], n, n))
    m[:, 0, :] = -c[:, 1:]
    for i in range(1, n):
        m[:, i, i - 1] = 1.0
    return np.linalg.eigvals(m)


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_closed_form_tests_agree_with_eigenvalues_on_random_polynomials(degree):
    rng = np.random.default_rng(degree)
    c = rng.normal(size=(4000, degree + 1))
    c[:, 0] = np.abs(c[:, 0]) + 0.1
    roots = _companion_roots(c)
    re = roots.real.max(axis=1)
    far = np.abs(re) > 1e-9
    assert np.array_equal(hurwitz_stable(c)[far], (re < 0)[far])
    rad = np.abs(roots).max(axis=1)
    far = np.abs(rad - 1) > 1e-9
    assert np.array_equal(schur_stable(c)[far], (rad < 1)[far])
    np.testing.assert_allclose(
        np.sort_complex(polynomial_roots(c)), np.sort_complex(roots), rtol=1e-6, atol=1e-8
    )


@pytest.mark.parametrize("dt", [None, 0.02])
@pytest.mark.parametrize("channel", ["linear", "angular"])
def test_map_classifier_agrees_with_batched_eigenvalues_on_random_points(channel, dt):
    rng = np.random.default_rng(17)
    suffix = "lin" if channel == "linear" else "ang"
    box = gain_box(PIDParams, f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}")
    n = 3000
    kp, ki, kd = (rng.uniform(*r, n) for r in box.values())
    kp[:300] = rng.uniform(0.1, 0.25, 300)  # the unstable corner: small Kp, large Ki
    ki[300:600] = 0.0
    verdict = pid_stable(channel, kp, ki, kd, dt=dt)
    full = pid_characteristic(channel, kp, ki, kd, dt=dt)
    red = pid_characteristic(channel, kp, ki, kd, dt=dt, integral=False)
    red = red[:, 1:] if np.all(red[:, 0] == 0) else red
    roots_full, roots_red = _companion_roots(full), _companion_roots(red)
    if dt is None:
        ok_full, ok_red = roots_full.real.max(1) < 0, roots_red.real.max(1) < 0
    else:
        ok_full, ok_red = np.abs(roots_full).max(1) < 1, np.abs(roots_red).max(1) < 1
    expected = np.where(ki == 0, ok_red, ok_full)
    assert np.array_equal(verdict, expected)
    assert (~verdict).sum() > 0 if channel == "linear" else True


def test_continuous_linear_characteristic_polynomial_by_hand():
    rng = np.random.default_rng(2)
    kp, ki, kd = rng.uniform(0.1, 5, 50), rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    k, b = 5.0, 0.1
    # s·s(s + k + β) + k (Kd s² + Kp s + Ki)
    hand = np.stack([np.ones(50), k + b + k * kd, k * kp, k * ki], axis=1)
    np.testing.assert_allclose(pid_characteristic("linear", kp, ki, kd), hand, rtol=1e-12)


def test_discrete_classifier_against_python_control_closed_loop_poles():
    rng = np.random.default_rng(23)
    for _ in range(25):
        g = PIDParams(
            kp_lin=float(rng.uniform(0.1, 0.3)),
            ki_lin=float(rng.uniform(0.3, 1.0)),
            kd_lin=float(rng.uniform(0, 0.2)),
        )
        cl = control.feedback(loop_tf(g, "linear", dt=0.02), 1)
        stable = bool(np.all(np.abs(cl.poles()) < 1))
        got = pid_stable("linear", g.kp_lin, g.ki_lin, g.kd_lin, dt=0.02)
        assert bool(got) == stable


def test_zero_integral_gain_is_not_marginal():
    # With the integrator kept at Ki = 0 the loop would have a pole exactly at 0 (not stable);
    # the reduced loop is the P-D loop, stable.
    assert not hurwitz_stable(pid_characteristic("linear", 0.8, 0.0, 0.15))
    assert bool(pid_stable("linear", 0.8, 0.0, 0.15))
    assert bool(pid_stable("linear", 0.8, 0.0, 0.15, dt=0.02))


def test_unstable_share_of_the_linear_box_matches_the_exact_integral():
    # Routh (by hand): unstable iff Ki > Kp (a + k Kd), a = k + β. Over Kp in [0.1, 5],
    # Ki, Kd in [0, 1] the unstable Kp-length is max(0, Ki / (a + k Kd) - 0.1).
    k, a, lo, width = 5.0, 5.1, 0.1, 4.9

    def inner(kd: float) -> float:
        c = a + k * kd
        ki0 = min(1.0, lo * c)
        return (1.0 - ki0**2) / (2 * c) - lo * (1.0 - ki0)

    exact = quad(inner, 0.0, 1.0, epsabs=1e-14, epsrel=1e-12)[0] / width

    def unstable(p):
        return ~pid_stable("linear", p["kp_lin"], p["ki_lin"], p["kd_lin"])

    est = box_fraction(unstable, gain_box(PIDParams, "kp_lin", "ki_lin", "kd_lin"), line="kp_lin")
    assert est.converged
    assert est.value == pytest.approx(exact, rel=5e-4)  # three significant digits
    assert abs(est.value - exact) <= est.error + 1e-7


def test_box_fraction_of_a_known_shape_and_a_bad_axis():
    est = box_fraction(
        lambda p: p["x"] ** 2 + p["y"] ** 2 < 1.0, {"x": (0, 1), "y": (0, 1)}, line="y"
    )
    assert est.value == pytest.approx(math.pi / 4, rel=5e-4)
    with pytest.raises(ValueError, match="line"):
        box_fraction(lambda p: p["x"] < 0.3, {"x": (0, 1), "y": (0, 1)}, line="y")
    with pytest.raises(ValueError, match="box"):
        box_fraction(lambda p: p["x"] < 0.3, {"x": (1, 0)}, line="x")


# ---- margins -----------------------------------------------------------------------------


@pytest.mark.parametrize("method", [margins_sweep, margins_control])
@pytest.mark.parametrize(("gain", "a"), [(1.0, 1.0), (20.0, 5.1), (0.3, 2.0)])
def test_margins_of_an_integrator_with_lag_in_closed_form(method, gain, a):
    # L = K / (s (s + a)): |L(jω)| = 1 at ω_c² = (√(a⁴ + 4K²) - a²)/2, PM = 90° - atan(ω_c/a),
    # phase never reaches -180°: GM infinite.
    m = method(control.tf([gain], [1.0, a, 0.0]))
    wc = math.sqrt((math.sqrt(a**4 + 4 * gain**2) - a**2) / 2)
    pm = 90.0 - math.degrees(math.atan(wc / a))
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    assert math.isinf(m.gain_margin_db)


@pytest.mark.parametrize("method", [margins_sweep, margins_control])
@pytest.mark.parametrize("gain", [2.0, 4.0, 6.0])
def test_margins_of_a_triple_lag_in_closed_form(method, gain):
    # L = K / (s + 1)³: phase -180° at ω = √3 where |L| = K/8 (GM = 8/K);
    # |L| = 1 at ω_c = √(K^(2/3) - 1), PM = 180° - 3 atan(ω_c).
    m = method(control.tf([gain], [1.0, 3.0, 3.0, 1.0]))
    wc = math.sqrt(gain ** (2 / 3) - 1)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(8 / gain), rel=1e-9)
    assert m.phase_crossover_rad_s == pytest.approx(math.sqrt(3), rel=1e-9)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(180 - 3 * math.degrees(math.atan(wc)), rel=1e-9)


def test_discrete_margins_converge_to_the_continuous_ones_as_dt_shrinks():
    cont = margins_sweep(loop_tf(PIDParams(), "angular"))
    errors = []
    for dt in (0.04, 0.02, 0.01, 0.005):
        m = margins_sweep(loop_tf(PIDParams(), "angular", dt=dt))
        errors.append(abs(m.phase_margin_deg - cont.phase_margin_deg))
        assert m.crossover_rad_s == pytest.approx(cont.crossover_rad_s, rel=20 * dt)
        assert m.delay_margin_s == pytest.approx(cont.delay_margin_s, rel=20 * dt)
    # First order in dt (the hold's half-sample delay ω_c dt / 2): halving dt halves the error.
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 2.0, rtol=0.05)
    # ... and its size is the hold's ω_c dt / 2 (the derivative's backward difference adds a
    # little, hence 15 %).
    assert errors[-1] == pytest.approx(math.degrees(cont.crossover_rad_s * 0.005 / 2), rel=0.15)


def test_python_control_trouble_with_discrete_integrators_is_handled():
    loop = loop_tf(PIDParams(), "linear", dt=0.02)
    pc, sw = margins_control(loop), margins_sweep(loop)
    assert pc.excluded, "python-control's spurious crossovers near z = 1 should be seen"
    assert all(w < 0.01 and a > 1e3 for w, a in pc.excluded)
    for key in ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s"):
        assert getattr(pc, key) == pytest.approx(getattr(sw, key), rel=1e-5)


def test_margins_bad_input():
    with pytest.raises(ValueError, match="points"):
        margins_sweep(control.tf([1.0], [1.0, 1.0]), points=3)
    with pytest.raises(ValueError, match="omega_min"):
        margins_sweep(control.tf([1.0], [1.0, 1.0]), omega_min=-1.0)
    with pytest.raises(ValueError, match="loop"):
        margins_control("L")  # type: ignore[arg-type]


# ---- approach phase -----------------------------------------------------------------------


def test_p_approach_equilibrium_and_heading_condition_by_hand():
    rng = np.random.default_rng(31)
    n = 4000
    kl, ka = rng.uniform(0.1, 5, n), rng.uniform(0.5, 8, n)
    k, b = 5.0, 0.1
    res = approach_equilibrium("p", {"kp_lin": kl, "kp_ang": ka})
    disc = (k + b) ** 2 - 4 * k * kl
    far = np.abs(disc) > 1e-9
    assert np.array_equal(res.exists[far], (disc >= 0)[far])
    s = ((k + b) - np.sqrt(np.maximum(disc, 0))) / 2
    np.testing.assert_allclose(res.s[res.exists], s[res.exists], rtol=1e-10)
    # Heading sub-loop [[s, -1], [k Kp_ang, -(k + β)]]: stable iff k Kp_ang > s (k + β).
    margin = k * ka - s * (k + b)
    sel = res.exists & far & (np.abs(margin) > 1e-9)
    assert np.array_equal(res.stable[sel], (margin > 0)[sel])
    assert res.unstable.sum() > 0


def test_state_machine_drive_eigenvalues_by_hand():
    k, b = 5.0, 0.1
    s = ((k + b) - math.sqrt((k + b) ** 2 - 4 * k * 0.8)) / 2
    heading = np.linalg.eigvals(np.array([[s, -1.0], [k * 1.0, -(k + b)]]))
    expected = np.sort(np.concatenate([[-math.sqrt((k + b) ** 2 - 4 * k * 0.8)], heading.real]))
    res = approach_equilibrium("sm_drive", {"k_drive_lin": 0.8, "k_drive_ang": 1.0})
    np.testing.assert_allclose(np.sort(res.eigenvalues.real), expected, rtol=1e-10)
    assert max(expected) == pytest.approx(-0.0153, abs=1e-4)


def test_curvature_steering_loses_the_heading_at_the_goal():
    g = {"lookahead": 0.5, "kp": 0.6}
    at_goal = approach_equilibrium("pp_curvature", g)
    closer = approach_equilibrium("pp_curvature", g, distance=1e-11)
    np.testing.assert_allclose(at_goal.eigenvalues, closer.eigenvalues, rtol=1e-8, atol=1e-8)
    assert bool(at_goal.unstable)
    # The unstable eigenvalue is s* itself: α̇ = s α with no steering left.
    assert float(np.max(at_goal.eigenvalues.real)) == pytest.approx(float(at_goal.s), rel=1e-6)
    assert bool(approach_equilibrium("pp_curvature", g, distance=0.45).stable)


def test_approach_bad_input():
    with pytest.raises(ValueError, match="gains"):
        approach_equilibrium("p", {"kp_lin": 1.0})
    with pytest.raises(ValueError, match="kp_ang"):
        approach_equilibrium("p", {"kp_lin": 1.0, "kp_ang": -1.0})
    with pytest.raises(ValueError, match="distance"):
        approach_equilibrium("pp_curvature", {"lookahead": 0.5, "kp": 0.6}, distance=0.0)
    with pytest.raises(ValueError, match="loop"):
        robustness_map("lqr")


def test_robustness_map_recovers_the_nominal_plant():
    m = robustness_map("p", n=3, k_act=(5.0, 6.0), drag=(0.1, 0.2))
    nominal = approach_equilibrium("p", {"kp_lin": PParams().kp_lin, "kp_ang": PParams().kp_ang})
    assert float(m.measure[0, 0]) == pytest.approx(float(np.max(nominal.eigenvalues.real)))


# ---- prediction and validation -------------------------------------------------------------


def test_prediction_classes_on_hand_picked_points():
    pred = predict("p", {"kp_lin": [0.5, 4.5, 1.0], "kp_ang": [4.0, 4.0, 0.6]})
    assert pred.cls.tolist() == ["converged", "overshooting", "oscillating"]
    pred = predict(
        "pid",
        {
            "kp_lin": [0.8, 0.1],
            "ki_lin": [0.0, 1.0],
            "kd_lin": [0.15, 0.0],
            "kp_ang": [2.5, 2.5],
            "ki_ang": [0.03, 0.03],
            "kd_ang": [0.2, 0.2],
        },
    )
    assert pred.cls.tolist() == ["converged", "diverged"]


def test_state_machine_validation_agrees_and_runs_in_one_batch():
    v = validate("sm", n_spread=8, n_boundary=8, t_max=30.0)
    assert v.agree.size == 16
    assert v.agreement == 1.0
    assert set(v.runs.cls) == {"converged"}


def test_classify_runs_of_a_known_overshoot():
    from toolbox.controllers import PController
    from toolbox.params import SimParams
    from toolbox.simulate import simulate
    from toolbox.stability import standard_scenario

    sc = standard_scenario(bearing_deg=0.0, t_max=20.0)  # straight at the goal
    robot = RobotParams(goal_tolerance=1e-6, v_max=100.0, omega_max=100.0)
    res = simulate(
        sc,
        PController([PParams(kp_lin=0.5), PParams(kp_lin=5.0)]),
        robot=robot,
        sim=SimParams(record_scans=False, stall_window=20.0),
    )
    runs = classify_runs(res)
    # Kp_lin = 0.5: overdamped, no pass. Kp_lin = 5: ζ = 5.1/(2√25) ≈ 0.51, the linear step
    # response passes the goal by 3 m · exp(-π ζ/√(1 - ζ²)) ≈ 0.47 m; aimed straight and
    # unclamped the robot does pass it.
    assert runs.cls[0] == "converged"
    assert runs.passed_m[1] > 0.05
