"""Bisected limits against closed-form bounds of the linear channel and the approach phase."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from toolbox.linear import loop_tf
from toolbox.params import PIDParams, PurePursuitParams
from toolbox.stability import (
    approach_limit,
    bisect_flag,
    critical_distance,
    integral_gain_limit,
)

K, BETA = 5.0, 0.1  # SPEC's k_act and drag [1/s]


def test_bisect_flag_finds_a_known_point_and_refuses_a_bad_bracket():
    assert bisect_flag(lambda x: x < math.pi, 0.0, 4.0) == pytest.approx(math.pi, abs=1e-15)
    assert bisect_flag(lambda x: x < 0.3, 0.0, 1.0, steps=10) == pytest.approx(0.3, abs=2**-10)
    with pytest.raises(ValueError, match="True at lo"):
        bisect_flag(lambda x: x < 0.5, 0.6, 1.0)
    with pytest.raises(ValueError, match="lo < hi"):
        bisect_flag(lambda x: True, 1.0, 0.0)
    with pytest.raises(ValueError, match="steps"):
        bisect_flag(lambda x: x < 0.5, 0.0, 1.0, steps=0)


@pytest.mark.parametrize(("kp", "kd"), [(0.1, 0.0), (0.5, 0.2), (2.0, 1.0)])
def test_integral_gain_limit_is_the_routh_bound(kp, kd):
    # s³ + (k + β + k Kd) s² + k Kp s + k Ki: stable iff Ki < Kp (k + β + k Kd).
    bound = kp * (K + BETA + K * kd)
    got = integral_gain_limit("linear", kp, kd, ki_range=(1e-9, 50.0))
    assert got == pytest.approx(bound, rel=1e-12)


def test_discrete_integral_gain_limit_against_python_control_poles():
    # (Ki -> 0 puts a root within rounding of z = 1, so the bracket starts at 1e-3.)
    ki = integral_gain_limit("linear", 0.1, dt=0.02, ki_range=(1e-3, 1.0))
    for factor, stable in ((0.99, True), (1.01, False)):
        g = PIDParams(kp_lin=0.1, ki_lin=factor * ki, kd_lin=0.0)
        poles = control.feedback(loop_tf(g, "linear", dt=0.02), 1).poles()
        assert bool(np.all(np.abs(poles) < 1)) == stable
    with pytest.raises(ValueError, match="False at hi"):
        integral_gain_limit("angular", 2.5)  # no Ki of SPEC's box destabilises it


def test_approach_limit_is_the_overdamping_bound():
    # A real approach rate iff (k + β)² >= 4 k K_v; K_v = Kp_lin (P) or Kp / 2 (pure pursuit).
    limit = (K + BETA) ** 2 / (4 * K)
    assert approach_limit("p", "kp_lin", {"kp_ang": 4.0}, 0.1, 5.0) == pytest.approx(
        limit, rel=1e-12
    )
    assert approach_limit("pp_seed", "kp", {"lookahead": 0.5}, 0.1, 3.0) == pytest.approx(
        2 * limit, rel=1e-12
    )


@pytest.mark.parametrize(("lookahead", "kp"), [(0.5, 0.6), (1.0, 1.0), (2.0, 0.3), (0.3, 2.5)])
def test_critical_distance_is_where_the_heading_gain_beats_the_closing_rate(lookahead, kp):
    # Curvature steering inside L_d: v = Kp d / 2, ω = v · 2 sin α / L_d, so the heading gain is
    # Kp d / L_d. With s* = ((k + β) - √((k + β)² - 2 k Kp)) / 2 the heading block
    # [[s*, -1], [k Kp d / L_d, -(k + β)]] is stable iff k Kp d / L_d > s* (k + β).
    s = ((K + BETA) - math.sqrt((K + BETA) ** 2 - 2 * K * kp)) / 2
    expected = s * (K + BETA) * lookahead / (K * kp)
    params = PurePursuitParams(lookahead=lookahead, kp=kp, steering="curvature")
    assert critical_distance(params) == pytest.approx(expected, rel=1e-9)


def test_critical_distance_bad_input():
    with pytest.raises(ValueError, match="not unstable"):
        critical_distance(PurePursuitParams())  # seed steering: stable at every distance
    with pytest.raises(ValueError, match="PurePursuitParams"):
        critical_distance(PIDParams())  # type: ignore[arg-type]
