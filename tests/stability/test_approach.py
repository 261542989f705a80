"""The approach-phase indicators against the P law's conditions, derived by hand."""

from __future__ import annotations

import numpy as np
import pytest

from toolbox.stability import approach_indicator, box_fraction

K, BETA = 5.0, 0.1  # SPEC's k_act and drag [1/s]


def test_p_indicators_are_the_existence_and_heading_conditions():
    rng = np.random.default_rng(13)
    n = 4000
    kl, ka = rng.uniform(0.1, 5, n), rng.uniform(0.5, 8, n)
    # ṡ = s² - (k + β) s + k Kp_lin at α = 0: a real approach rate iff (k + β)² >= 4 k Kp_lin.
    disc = (K + BETA) ** 2 - 4 * K * kl
    s = ((K + BETA) - np.sqrt(np.maximum(disc, 0))) / 2
    # Heading block [[s, -1], [k Kp_ang, -(k + β)]]: stable iff k Kp_ang > s (k + β).
    margin = K * ka - s * (K + BETA)
    far = (np.abs(disc) > 1e-9) & (np.abs(margin) > 1e-9)
    points = {"kp_lin": kl, "kp_ang": ka}
    none = approach_indicator("p", "no_equilibrium")(points)
    unstable = approach_indicator("p", "unstable")(points)
    assert np.array_equal(none[far], (disc < 0)[far])
    assert np.array_equal(unstable[far], ((disc >= 0) & (margin < 0))[far])
    assert none.sum() > 0 and unstable.sum() > 0


def test_share_without_equilibrium_is_the_exact_length():
    # No equilibrium for Kp_lin > (k + β)² / (4 k) = 1.3005, whatever Kp_ang.
    box = {"kp_lin": (0.1, 5.0), "kp_ang": (0.5, 8.0)}
    est = box_fraction(approach_indicator("p", "no_equilibrium"), box, line="kp_lin")
    assert est.value == pytest.approx((5.0 - 1.3005) / 4.9, rel=1e-9)


def test_approach_indicator_bad_input():
    with pytest.raises(ValueError, match="which"):
        approach_indicator("p", "none")
    with pytest.raises(ValueError, match="law"):
        approach_indicator("lqr")
