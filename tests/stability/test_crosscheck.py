"""The classifier cross-check against counts made here from the closed-form conditions."""

from __future__ import annotations

import numpy as np

from toolbox.params import PIDParams, PParams, gain_box
from toolbox.stability import classifier_crosscheck

K, BETA = 5.0, 0.1  # SPEC's k_act and drag [1/s]


def test_crosscheck_counts_match_an_independent_routh_count():
    n = 3000
    out = classifier_crosscheck(np.random.default_rng(7), n)
    assert set(out) == {
        "linear_pid_continuous",
        "linear_pid_discrete",
        "angular_pid_continuous",
        "angular_pid_discrete",
        "approach_p",
        "approach_pp_seed",
    }
    assert all(c["points"] == n and c["disagreements"] == 0 for c in out.values())
    # Redraw the same points in the documented order: linear gains, angular gains, P's box.
    rng = np.random.default_rng(7)
    box = gain_box(PIDParams)
    kp, ki, kd = (rng.uniform(*box[k], n) for k in ("kp_lin", "ki_lin", "kd_lin"))
    ki[: n // 10] = 0.0
    # Routh: unstable iff Ki > Kp (k + β + k Kd); the reduced loop Ki = 0 is stable.
    assert out["linear_pid_continuous"]["unstable_points"] == int(
        np.sum(ki > kp * (K + BETA + K * kd))
    )
    for k in ("kp_ang", "ki_ang", "kd_ang"):
        rng.uniform(*box[k], n)
    # Kp_ang >= 0.5 keeps every Ki_ang <= 1 below Kp (k + β) = 2.55: nothing unstable.
    assert out["angular_pid_continuous"]["unstable_points"] == 0
    pbox = gain_box(PParams)
    kl, ka = (rng.uniform(*pbox[k], n) for k in ("kp_lin", "kp_ang"))
    disc = (K + BETA) ** 2 - 4 * K * kl
    s = ((K + BETA) - np.sqrt(np.maximum(disc, 0))) / 2
    unstable = (disc >= 0) & (K * ka < s * (K + BETA))
    assert out["approach_p"]["unstable_points"] == int(np.sum(unstable)) > 0
