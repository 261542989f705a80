"""PID with anti-windup and finite-difference derivative, SPEC (9), by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import PIDController
from toolbox.params import PIDParams

DT = 0.02


def run(ctrl, errors_d, errors_a):
    """Feed the controller states whose errors are exactly (d, α) on each tick."""
    mem = ctrl.init(1)
    out = []
    for d, a in zip(errors_d, errors_a, strict=True):
        # Robot at the origin facing -a; target at distance d along +x: α = a.
        state = np.array([[0.0, 0.0, -a, 0.0, 0.0]])
        cmd, mem = ctrl.step(state, np.array([[d, 0.0]]), mem)
        out.append(cmd[0])
    return np.array(out), mem


def test_three_ticks_by_hand():
    g = PIDParams(kp_lin=1.0, ki_lin=0.5, kd_lin=0.2, kp_ang=2.0, ki_ang=0.3, kd_ang=0.1)
    cmds, mem = run(PIDController(g, DT), [2.0, 1.9, 1.7], [0.4, 0.3, 0.25])
    # Tick 0: I = 0, D = 0.
    assert cmds[0] == pytest.approx([1.0 * 2.0, 2.0 * 0.4])
    # Tick 1: I = dt e0 (forward Euler), D = (e1 - e0) / dt.
    assert cmds[1] == pytest.approx(
        [1.9 + 0.5 * 0.04 + 0.2 * (-0.1 / DT), 2 * 0.3 + 0.3 * 0.008 + 0.1 * (-0.1 / DT)]
    )
    # Tick 2: I = dt (e0 + e1).
    assert cmds[2] == pytest.approx(
        [1.7 + 0.5 * 0.078 + 0.2 * (-0.2 / DT), 2 * 0.25 + 0.3 * 0.014 + 0.1 * (-0.05 / DT)]
    )
    assert mem.integral[0] == pytest.approx([DT * (2.0 + 1.9 + 1.7), DT * (0.4 + 0.3 + 0.25)])
    assert mem.previous[0] == pytest.approx([1.7, 0.25])


def test_derivative_is_zero_on_the_first_tick():
    g = PIDParams(kp_lin=0.1, ki_lin=0.0, kd_lin=1.0, kp_ang=0.5, ki_ang=0.0, kd_ang=1.0)
    cmds, _ = run(PIDController(g, DT), [3.0], [1.0])
    assert cmds[0] == pytest.approx([0.3, 0.5])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_anti_windup_clamps_the_integral_at_half(sign):
    g = PIDParams(ki_lin=1.0, ki_ang=1.0, kd_lin=0.0, kd_ang=0.0)
    n = 200  # 4 s of a constant error of 1: the unclamped integral would reach 4
    cmds, mem = run(PIDController(g, DT), [2.0] * n, [sign * 1.0] * n)
    assert mem.integral[0, 1] == pytest.approx(sign * 0.5)
    assert mem.integral[0, 0] == pytest.approx(0.5)
    # The output reflects the clamped integral: Kp e + Ki 0.5.
    assert cmds[-1] == pytest.approx([0.8 * 2.0 + 0.5, 2.5 * sign + sign * 0.5])
    # It unwinds at once when the error changes sign (no stored excess).
    _, mem2 = run_from(PIDController(g, DT), mem, [2.0], [-sign * 1.0])
    assert mem2.integral[0, 1] == pytest.approx(sign * 0.5 - sign * DT)


def run_from(ctrl, mem, errors_d, errors_a):
    out = []
    for d, a in zip(errors_d, errors_a, strict=True):
        state = np.array([[0.0, 0.0, -a, 0.0, 0.0]])
        cmd, mem = ctrl.step(state, np.array([[d, 0.0]]), mem)
        out.append(cmd[0])
    return np.array(out), mem


def test_angle_difference_is_wrapped():
    # α goes from +179° to -179°: the change is +2°, not -358°.
    g = PIDParams(kp_ang=0.5, ki_ang=0.0, kd_ang=1.0)
    a0, a1 = math.radians(179), math.radians(-179)
    cmds, _ = run(PIDController(g, DT), [1.0, 1.0], [a0, a1])
    assert cmds[1, 1] == pytest.approx(0.5 * a1 + math.radians(2) / DT)


def test_custom_integral_limit():
    g = PIDParams(ki_lin=1.0, integral_limit=0.1)
    _, mem = run(PIDController(g, DT), [1.0] * 50, [0.0] * 50)
    assert mem.integral[0, 0] == pytest.approx(0.1)
