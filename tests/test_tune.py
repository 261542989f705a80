"""Channel design against python-control's margins and textbook plants; tuning, gain files."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from toolbox.linear import channel_plant
from toolbox.tune import DesignError, design_channel, design_loop, pid_tf

DT = 0.02


def _oracle(loop: control.TransferFunction) -> tuple[float, float]:
    """PM [deg] and ω_c from python-control's own margins, from scratch.

    ``C`` and ``P`` multiplied again by python-control and the margins asked for every crossing
    (``returnall``), so that the spurious low-frequency phase crossovers of a discrete loop
    with an integrator (where ``|L| >> 1``) can be set aside here as the docs of
    :func:`toolbox.stability.margins_control` describe; the smallest phase margin is kept.
    """
    with np.errstate(all="ignore"):
        _, pm, _, _, wgc, _ = control.stability_margins(loop, returnall=True, method="poly")
    pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
    j = int(np.argmin(pm))
    return float(pm[j]), float(wgc[j])


PLANT_CASES = [
    # (label, plant, form, crossover [rad/s], phase margin [deg])
    ("linear, continuous, PI", channel_plant("linear"), "pi", 1.0, 60.0),
    ("linear, dt, PI", channel_plant("linear", dt=DT), "pi", 1.5, 60.0),
    ("linear, dt, PID", channel_plant("linear", dt=DT), "pid", 5.0, 60.0),
    ("angular, continuous, PID", channel_plant("angular"), "pid", 6.0, 50.0),
    ("angular, dt, PI", channel_plant("angular", dt=DT), "pi", 2.0, 45.0),
    ("angular, dt, PID", channel_plant("angular", dt=DT), "pid", 8.0, 60.0),
    # Textbook plants, independent of the model: a type-1 second order and a first-order lag.
    ("1/(s(s+1)), PI", control.tf([1.0], [1.0, 1.0, 0.0]), "pi", 0.3, 50.0),
    ("1/(s(s+1)), PID", control.tf([1.0], [1.0, 1.0, 0.0]), "pid", 2.0, 60.0),
    ("1/(s+1), PI", control.tf([1.0], [1.0, 1.0]), "pi", 3.0, 70.0),
    (
        "1/(s+1) at 0.05 s, PI",
        control.sample_system(control.tf([1.0], [1.0, 1.0]), 0.05),
        "pi",
        2.0,
        60.0,
    ),
]


@pytest.mark.parametrize(
    ("plant", "form", "crossover", "phase_margin"),
    [c[1:] for c in PLANT_CASES],
    ids=[c[0] for c in PLANT_CASES],
)
def test_design_meets_its_targets_by_python_control(
    plant: control.TransferFunction, form: str, crossover: float, phase_margin: float
) -> None:
    d = design_loop(plant, form, crossover=crossover, phase_margin=phase_margin)  # type: ignore[arg-type]
    dt = None if plant.isctime() else plant.dt
    loop = pid_tf(d.kp, d.ki, d.kd, dt) * plant
    pm, wc = _oracle(loop)
    assert abs(pm - phase_margin) <= 1.0
    assert abs(wc - crossover) <= 0.02 * crossover
    # The closed loop is stable, by python-control's poles of the feedback.
    poles = control.feedback(loop, 1).poles()
    assert np.all(np.abs(poles) < 1.0) if dt else np.all(poles.real < 0.0)
    assert d.kp > 0 and d.ki >= 0 and d.kd >= 0


def test_p_design_on_the_textbook_plant_is_analytic() -> None:
    # L = K / (s (s + 1)): PM = 90° - atan ω_c, |L(jω_c)| = 1 gives K = ω_c √(1 + ω_c²).
    for pm in (30.0, 45.0, 60.0):
        d = design_loop(control.tf([1.0], [1.0, 1.0, 0.0]), "p", phase_margin=pm)
        w = math.tan(math.radians(90.0 - pm))
        assert d.margins.crossover_rad_s == pytest.approx(w, rel=1e-6)
        assert d.kp == pytest.approx(w * math.sqrt(1 + w * w), rel=1e-6)


def test_pi_design_on_a_first_order_lag_is_analytic() -> None:
    # P = 1/(s+1), C = Kp + Ki/s: ∠L(jω) = atan(ω Kp/Ki) - 90° - atan ω, |L| = 1 at ω_c.
    w, pm = 3.0, 70.0
    d = design_loop(control.tf([1.0], [1.0, 1.0]), "pi", crossover=w, phase_margin=pm)
    lead = math.radians(pm - 90.0) + math.atan(w)  # ∠(Kp + Ki/(jω)) + 90° = atan(ω Kp / Ki)
    ratio = math.tan(lead) / w  # Kp / Ki
    ki = w * math.sqrt(1 + w * w) / math.sqrt(1 + (w * ratio) ** 2)
    assert d.ki == pytest.approx(ki, rel=1e-9)
    assert d.kp == pytest.approx(ki * ratio, rel=1e-9)


@pytest.mark.parametrize("dt", [None, DT])
def test_the_model_channels_are_designed_from_the_model_plant(dt: float | None) -> None:
    d = design_channel("angular", "pid", crossover=4.0, dt=dt)
    assert d.loop.isctime() == (dt is None)
    loop = pid_tf(*d.gains, dt) * channel_plant("angular", dt=dt)
    pm, wc = _oracle(loop)
    assert pm == pytest.approx(60.0, abs=1.0)
    assert wc == pytest.approx(4.0, rel=0.02)


def test_fastest_crossover_meets_the_margins_and_is_the_edge() -> None:
    box = {"kp": (0.1, 5.0), "ki": (0.0, 1.0), "kd": (0.0, 1.0)}
    d = design_channel("linear", "pid", dt=DT, bounds=box, gain_margin_db=6.0)
    assert d.fastest
    pm, wc = _oracle(d.loop)
    assert pm == pytest.approx(60.0, abs=1.0)
    assert d.margins.gain_margin_db >= 6.0
    assert all(lo <= g <= hi for g, (lo, hi) in zip(d.gains, box.values(), strict=True))
    # 1 % faster is refused: the edge was found, not a point below it.
    with pytest.raises(DesignError):
        design_channel("linear", "pid", crossover=1.01 * wc, dt=DT, bounds=box)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"form": "pi", "crossover": 5.0}, "fastest crossover that meets PM 60"),
        ({"form": "p", "crossover": 2.0}, "a P law's"),
        ({"form": "pid", "crossover": 160.0}, "Nyquist"),
    ],
)
def test_an_unreachable_target_says_the_best_that_can(kwargs: dict, words: str) -> None:
    with pytest.raises(DesignError) as info:
        design_channel("linear", dt=DT, **kwargs)
    text = str(info.value)
    if words == "a P law's":
        assert "phase margin 67.4" in text  # a P law at 2 rad/s has the margin it has
    else:
        assert words in text
    best = info.value.best_crossover_rad_s
    assert math.isfinite(best) and best > 0
    assert f"{best:.4g}" in text
    # The best it names is itself met.
    form = kwargs["form"]
    ok = design_channel("linear", form, crossover=best * (1 - 1e-6), dt=DT) if form != "p" else None
    assert ok is None or abs(ok.margins.phase_margin_deg - 60.0) <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"form": "pd"}, "form must be one of"),
        ({"phase_margin": 190.0}, "phase_margin must be in (0, 180)"),
        ({"crossover": -1.0}, "crossover must be finite and > 0"),
        ({"bounds": {"kq": (0, 1)}}, "unknown gain 'kq'"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict, words: str) -> None:
    with pytest.raises(ValueError, match=r".") as info:
        design_loop(channel_plant("linear"), **kwargs)
    assert words in str(info.value)
