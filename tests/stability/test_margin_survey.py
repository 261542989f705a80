"""Margins of many loops: closed forms, brute-force sweeps and summaries checked by hand."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from toolbox.linear import loop_tf
from toolbox.params import PIDParams
from toolbox.stability import (
    MarginCheck,
    Margins,
    check_margins,
    dt_convergence,
    python_control_drift,
    sensitivity_peak,
    spurious_crossovers,
    weakest_delay_margin,
    worst_difference,
)


def _margins(delay=1.0, stability_margin=0.5, excluded=()):
    return Margins(10.0, 45.0, 1.0, 2.0, delay, stability_margin, "sweep", (), excluded)


def test_check_margins_of_an_integrator_with_lag_in_closed_form():
    # L = K / (s (s + a)): ω_c² = (√(a⁴ + 4K²) - a²)/2, PM = 90° - atan(ω_c/a), GM infinite.
    gain, a = 20.0, 5.1
    c = check_margins(control.tf([gain], [1.0, a, 0.0]))
    wc = math.sqrt((math.sqrt(a**4 + 4 * gain**2) - a**2) / 2)
    pm = 90.0 - math.degrees(math.atan(wc / a))
    for m in (c.sweep, c.python_control):
        assert m.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert max(c.relative_difference.values()) < 1e-9
    d = c.as_dict()
    assert d["phase_margin_deg"] == c.sweep.phase_margin_deg
    assert d["python_control"]["phase_margin_deg"] == c.python_control.phase_margin_deg
    assert d["python_control_warnings"] == 0 and d["python_control_excluded_crossovers"] == []
    assert c.warnings == () and c.exclusions == ()


def test_check_margins_keeps_python_controls_excluded_crossovers_of_a_discrete_loop():
    loop = loop_tf(PIDParams(), "linear", dt=0.02)
    c = check_margins(loop)
    rows = c.as_dict()["python_control_excluded_crossovers"]
    assert len(rows) == len(c.exclusions) > 0
    num, den = loop.num[0][0], loop.den[0][0]
    for r in rows:  # each is a phase crossover where |L| >= 1, evaluated here independently
        z = np.exp(1j * r["omega_rad_s"] * 0.02)
        assert abs(np.polyval(num, z) / np.polyval(den, z)) == pytest.approx(r["abs_L"], rel=1e-6)
        assert r["abs_L"] >= 1.0


def test_summaries_of_hand_made_margins():
    loops = {"a": _margins(delay=0.3, stability_margin=0.5), "b": _margins(0.1, 0.25)}
    label, peak = sensitivity_peak(loops)
    assert label == "b" and peak == pytest.approx(20 * math.log10(4.0), rel=1e-12)
    assert loops["a"].sensitivity_peak_db == pytest.approx(20 * math.log10(2.0), rel=1e-12)
    assert weakest_delay_margin(loops) == ("b", 0.1)
    # Ties go to the first loop.
    assert sensitivity_peak({"x": _margins(), "y": _margins()})[0] == "x"
    assert weakest_delay_margin({"x": _margins(), "y": _margins()})[0] == "x"
    spurious = spurious_crossovers(
        [_margins(excluded=((0.001, 1e4), (0.005, 2e3))), _margins(excluded=((0.002, 5e3),))]
    )
    assert spurious == {
        "count": 3,
        "lowest_omega_rad_s": 0.001,
        "highest_omega_rad_s": 0.005,
        "smallest_abs_L": 2e3,
    }
    assert spurious_crossovers([_margins()]) == {
        "count": 0,
        "lowest_omega_rad_s": math.inf,
        "highest_omega_rad_s": 0.0,
        "smallest_abs_L": math.inf,
    }
    checks = [
        MarginCheck(_margins(), _margins(), {"gain_margin_db": 0.0, "phase_margin_deg": 1e-6}),
        MarginCheck(_margins(), _margins(), {"gain_margin_db": 3e-6, "phase_margin_deg": 0.0}),
    ]
    assert worst_difference(checks) == 3e-6
    for empty in (lambda: worst_difference([]), lambda: sensitivity_peak({})):
        with pytest.raises(ValueError, match="must"):
            empty()


def test_dt_convergence_against_a_brute_force_continuous_margin_and_the_hold_delay():
    conv = dt_convergence(PIDParams(), "angular", [0.01, 0.005])
    headline = {"gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s"}
    assert set(conv["continuous"]) == headline
    # The continuous angular loop written out: (Kd s² + Kp s + Ki)/s · k / (s (s + k + β)),
    # its crossover found on a dense grid here.
    w = np.geomspace(0.1, 100.0, 400001)
    s = 1j * w
    loop = (0.2 * s**2 + 2.5 * s + 0.03) / s * 5.0 / (s * (s + 5.1))
    i = int(np.argmin(np.abs(np.abs(loop) - 1.0)))
    assert conv["continuous"]["crossover_rad_s"] == pytest.approx(w[i], rel=1e-4)
    pm = 180.0 + math.degrees(np.angle(loop[i]))
    assert conv["continuous"]["phase_margin_deg"] == pytest.approx(pm, abs=1e-2)
    for dt, row in conv["discrete"].items():
        assert set(row) == headline | {"python_control_phase_margin_deg"}
        # The hold's half-sample delay costs ω_c dt / 2 of phase (plus a little from the
        # derivative's backward difference, hence 15 %).
        lag = conv["continuous"]["phase_margin_deg"] - row["phase_margin_deg"]
        assert lag == pytest.approx(math.degrees(w[i] * dt / 2), rel=0.15)
    with pytest.raises(ValueError, match="dts"):
        dt_convergence(PIDParams(), "angular", [])


def test_python_control_drift_picks_the_largest_gap_first_on_ties():
    def row(sweep, pc):
        return {"phase_margin_deg": sweep, "python_control_phase_margin_deg": pc}

    conv = {
        "linear": {"discrete": {"0.1": row(40.0, 40.25), "0.01": row(45.0, 44.5)}},
        "angular": {"discrete": {"0.1": row(50.0, 49.5)}},
    }
    assert python_control_drift(conv) == (0.5, "linear", "0.01")
    with pytest.raises(ValueError, match="discrete"):
        python_control_drift({"linear": {"discrete": {}}})
