"""Indicators of the unstable regions of the decoupled channels' gain boxes."""

from __future__ import annotations

import control
import numpy as np
import pytest

from toolbox.stability import box_fraction, pid_unstable_indicator, static_unstable_indicator

K, BETA = 5.0, 0.1  # SPEC's k_act and drag [1/s]


def test_pid_indicator_is_the_routh_condition_of_the_continuous_linear_channel():
    rng = np.random.default_rng(5)
    n = 3000
    kp, ki, kd = rng.uniform(0.1, 5, n), rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    kp[:600] = rng.uniform(0.1, 0.2, 600)  # the unstable corner: small Kp and Kd
    kd[:600] = rng.uniform(0.0, 0.1, 600)
    ki[600:900] = 0.0
    # s³ + (k + β + k Kd) s² + k Kp s + k Ki: unstable iff Ki > Kp (k + β + k Kd); at Ki = 0
    # the reduced loop s² + (k + β + k Kd) s + k Kp is stable.
    bound = kp * (K + BETA + K * kd)
    expected = ki > bound
    far = np.abs(ki - bound) > 1e-9
    got = pid_unstable_indicator("linear")({"kp_lin": kp, "ki_lin": ki, "kd_lin": kd})
    assert got.dtype == bool and got.shape == (n,)
    assert np.array_equal(got[far], expected[far])
    assert 100 < expected.sum() < 600


def test_pid_indicator_of_the_discrete_loop_against_python_control_poles():
    unstable = pid_unstable_indicator("angular", dt=0.02)
    rng = np.random.default_rng(9)
    seen = []
    for kp, ki in zip(rng.uniform(0.05, 0.6, 20), rng.uniform(0.1, 1.5, 20), strict=True):
        # C(z) of the code: Kp e + Ki ∫e (forward Euler); P(z) from a ZOH is close to, but not
        # the same as, the RK4 plant, so only points away from the boundary are compared.
        plant = control.sample_system(control.tf([K], [1.0, K + BETA, 0.0]), 0.02, "zoh")
        ctrl = control.tf([kp, ki * 0.02 - kp], [1.0, -1.0], 0.02)
        radius = np.max(np.abs(control.feedback(ctrl * plant, 1).poles()))
        if abs(radius - 1.0) > 1e-3:
            point = {"kp_ang": np.array([kp]), "ki_ang": np.array([ki]), "kd_ang": np.zeros(1)}
            assert bool(unstable(point)[0]) == (radius > 1.0)
            seen.append(radius > 1.0)
    assert len(seen) >= 15 and 0 < sum(seen) < len(seen)


def test_static_indicator_reads_each_controllers_channel_gains():
    # A static gain G on k/(s(s + k + β)): s² + (k + β) s + k G, stable iff G > 0.
    p = static_unstable_indicator("p")
    got = p({"kp_lin": np.array([1.0, -1.0, 1.0]), "kp_ang": np.array([1.0, 1.0, -0.5])})
    assert got.tolist() == [False, True, True]
    # Pure pursuit: Kp/2 on the linear channel; 2/L_d (seed) or Kp (curvature) on the angular.
    seed = static_unstable_indicator("pp_seed")
    assert seed({"lookahead": np.array([0.5, -0.5]), "kp": np.array([0.6, 0.6])}).tolist() == [
        False,
        True,
    ]
    # Curvature steering at the edge d = L_d: Kp on both loops' scale, whatever L_d.
    curvature = static_unstable_indicator("pp_curvature")
    got = curvature({"lookahead": np.array([0.2, 2.0, 2.0]), "kp": np.array([0.6, 2.5, -0.6])})
    assert got.tolist() == [False, False, True]


def test_static_indicator_share_of_a_box_is_exact():
    # Unstable exactly where Kp_lin < 0: a quarter of Kp_lin in [-1, 3].
    est = box_fraction(
        static_unstable_indicator("p"), {"kp_lin": (-1.0, 3.0), "kp_ang": (1.0, 2.0)}, line="kp_lin"
    )
    assert est.value == pytest.approx(0.25, abs=1e-9)


def test_static_indicator_of_the_discrete_loop_loses_at_high_gain():
    # The sampled loop has a finite gain margin: find the critical gain of the ZOH model by
    # brute force, then check the indicator well below and well above it.
    plant = control.sample_system(control.tf([K], [1.0, K + BETA, 0.0]), 0.02, "zoh")
    gains = np.linspace(1.0, 200.0, 2000)
    radius = [np.max(np.abs(control.feedback(g * plant, 1).poles())) for g in gains]
    critical = gains[np.argmax(np.asarray(radius) > 1.0)]
    unstable = static_unstable_indicator("p", dt=0.02)
    got = unstable({"kp_lin": np.array([0.5, 2.0]) * critical, "kp_ang": np.ones(2)})
    assert got.tolist() == [False, True]


def test_indicators_refuse_unknown_names():
    with pytest.raises(ValueError, match="channel"):
        pid_unstable_indicator("lateral")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="controller"):
        static_unstable_indicator("pid")
