"""The analysis layer's loop gains are the Jacobians of the controllers' own Functions.

Two independent references: SPEC §3's gain definitions (typed here, in the test, as the
specification states them), and a black-box linearisation of each controller's CasADi law by
central finite differences, turned into a transfer function and compared with
:func:`toolbox.linear.controller_tf` on the unit circle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.controllers import PController, PIDController, PurePursuit, StateMachine
from toolbox.linear import channel_gain_arrays, channel_gains, controller_tf
from toolbox.params import (
    PIDParams,
    PParams,
    PurePursuitParams,
    StateMachineParams,
    gain_box,
)

DT = 0.02


def _in(params_type, name):
    lo, hi = gain_box(params_type, name)[name]
    return st.floats(lo, hi, exclude_min=lo == 0.0, allow_nan=False)


pid_gains = st.builds(
    PIDParams, **{n: _in(PIDParams, n) for n in gain_box(PIDParams) if n != "integral_limit"}
)
p_gains = st.builds(PParams, kp_lin=_in(PParams, "kp_lin"), kp_ang=_in(PParams, "kp_ang"))
pp_gains = st.builds(
    PurePursuitParams,
    lookahead=_in(PurePursuitParams, "lookahead"),
    kp=_in(PurePursuitParams, "kp"),
    steering=st.sampled_from(["seed", "curvature"]),
)


@settings(max_examples=60, deadline=None)
@given(pid_gains)
def test_pid_channel_gains_are_specs_gains(g):
    assert channel_gains(g, "linear") == (g.kp_lin, g.ki_lin, g.kd_lin)
    assert channel_gains(g, "angular") == (g.kp_ang, g.ki_ang, g.kd_ang)


@settings(max_examples=60, deadline=None)
@given(p_gains, pp_gains)
def test_static_channel_gains_are_specs_gains(p, pp):
    assert channel_gains(p, "linear") == (p.kp_lin, 0.0, 0.0)
    assert channel_gains(p, "angular") == (p.kp_ang, 0.0, 0.0)
    # SPEC (11) halves v inside L_d; (10) steers with 2 sin α / L_d, or ω = v κ.
    assert channel_gains(pp, "linear")[0] == pytest.approx(pp.kp / 2, rel=1e-15)
    expected = 2 / pp.lookahead if pp.steering == "seed" else pp.kp  # at the edge d = L_d
    assert channel_gains(pp, "angular")[0] == pytest.approx(expected, rel=1e-12)


def test_state_machine_gains_by_mode():
    sm = StateMachineParams(k_turn=1.7, k_drive_lin=0.6, k_drive_ang=1.3, tol=0.4, hysteresis=0.1)
    assert channel_gains(sm, "angular", mode="turn") == (1.7, 0.0, 0.0)
    assert channel_gains(sm, "angular", mode="drive") == (1.3, 0.0, 0.0)
    assert channel_gains(sm, "linear", mode="drive") == (0.6, 0.0, 0.0)


def _fd_realization(ctrl, channel, target, theta, memory, eps=1e-6):
    """``(D, C, B, A)`` of the law at a point, by central differences of its Function."""
    law = ctrl.law
    g = ctrl.gain_matrix
    limits = [math.inf, math.inf]
    x0 = np.zeros(5)
    x0[2] = theta
    i = 0 if channel == "linear" else 1
    direction = -np.eye(5)[0 if channel == "linear" else 2]

    def ev(x, m):
        raw, _, nxt = law(x, target, m, g, limits)
        return float(np.asarray(raw)[i, 0]), np.asarray(nxt).reshape(-1)

    m = memory.size
    u_p, n_p = ev(x0 + eps * direction, memory)
    u_m, n_m = ev(x0 - eps * direction, memory)
    d = (u_p - u_m) / (2 * eps)
    b = (n_p - n_m) / (2 * eps)
    c = np.zeros(m)
    a = np.zeros((m, m))
    for j in range(m):
        dm = np.zeros(m)
        dm[j] = eps
        up, np_ = ev(x0, memory + dm)
        um, nm = ev(x0, memory - dm)
        c[j] = (up - um) / (2 * eps)
        a[:, j] = (np_ - nm) / (2 * eps)
    return d, c, b, a


def _response(d, c, b, a, z):
    m = a.shape[0]
    if m == 0:
        return d + 0j
    return d + c @ np.linalg.solve(z * np.eye(m) - a, b)


CASES = [
    (PIDController, PIDParams(kp_lin=1.7, ki_lin=0.4, kd_lin=0.3), "linear", None),
    (PIDController, PIDParams(kp_ang=3.1, ki_ang=0.2, kd_ang=0.45), "angular", None),
    (PIDController, PIDParams(ki_lin=0.0, kd_lin=0.0), "linear", None),
    (PController, PParams(kp_lin=2.2, kp_ang=4.4), "angular", None),
    (PurePursuit, PurePursuitParams(lookahead=1.2, kp=1.4), "linear", None),
    (PurePursuit, PurePursuitParams(lookahead=1.2, kp=1.4, steering="curvature"), "angular", None),
    (StateMachine, StateMachineParams(k_turn=1.6), "angular", "turn"),
    (StateMachine, StateMachineParams(k_drive_ang=0.7), "angular", "drive"),
]


@pytest.mark.parametrize(("cls", "params", "channel", "mode"), CASES)
def test_controller_tf_is_the_black_box_linearisation_of_the_law(cls, params, channel, mode):
    ctrl = cls(params, dt=DT)
    distance = None
    target = np.array([1.0, 0.0])
    theta = 0.0
    if isinstance(params, PurePursuitParams):
        distance = 0.7 * params.lookahead
        target = np.array([distance, 0.0])
    if mode == "turn":
        theta = -2.0  # |α| = 2 rad > tol: TURN
    # The memory of a running loop: one tick of the law from init at the operating point.
    x0 = np.array([0.0, 0.0, theta, 0.0, 0.0])
    memory = ctrl.pack(ctrl.init(1), 1)[0]
    if memory.size:
        memory = np.asarray(
            ctrl.law(x0, target, memory, ctrl.gain_matrix, [math.inf, math.inf])[2]
        ).reshape(-1)
    d, c, b, a = _fd_realization(ctrl, channel, target, theta, memory)
    tf = controller_tf(params, channel, DT, mode=mode, distance=distance)
    for omega in (0.05, 1.0, 7.0, 60.0, 150.0):
        z = np.exp(1j * omega * DT)
        got = complex(tf(z))
        want = _response(d, c, b, a, z)
        assert abs(got - want) <= 1e-6 * max(1.0, abs(want)), (omega, got, want)


def test_a_law_with_memory_of_another_form_is_refused(monkeypatch):
    # A derivative filtered by a first-order lag (memory eigenvalue 0.5) is not PID form: the
    # analysis must refuse it rather than read it as a PID. Registered as the user guide
    # registers a controller: the analysis reads the registry.
    from toolbox.controllers import CONTROLLERS

    def expressions(cls, x, target, memory, gains, dt, variant):
        import casadi as ca

        from toolbox.controllers.law import error_expressions

        d, alpha = error_expressions(x, target)
        lag = 0.5 * memory[0] + 0.5 * d
        return ca.vertcat(gains["kp_lin"] * d + gains["kd_lin"] * (d - lag), alpha), ca.vertcat(
            lag, memory[1:]
        )

    class Filtered(PIDController):
        name = "pid_filtered"

    Filtered.expressions = classmethod(expressions)  # type: ignore[method-assign]
    monkeypatch.setitem(CONTROLLERS, "pid_filtered", (Filtered, PIDParams))
    with pytest.raises(ValueError, match="not of PID form"):
        channel_gain_arrays("pid_filtered", {}, "linear")


def _away_from_zero(params_type, name):
    # A gain of 1e-300 makes a pole and a zero cancel to rounding: the two computations then
    # legitimately keep different members of the pair. Gains are 0 exactly or >= 1e-3.
    lo, hi = gain_box(params_type, name)[name]
    return (
        st.one_of(st.just(0.0), st.floats(max(lo, 1e-3), hi))
        if lo == 0.0
        else _in(params_type, name)
    )


pid_conditioned = st.builds(
    PIDParams,
    **{n: _away_from_zero(PIDParams, n) for n in gain_box(PIDParams) if n != "integral_limit"},
)


@settings(max_examples=40, deadline=None)
@given(pid_conditioned, st.sampled_from(["linear", "angular"]))
def test_the_one_tick_maps_jacobian_has_python_controls_closed_loop_poles(g, channel):
    # The simulator's fused tick, differentiated, against python-control closing L = C P.
    import control

    from toolbox.linear import loop_tf
    from toolbox.linear.closed_loop import tick_poles

    suffix = "lin" if channel == "linear" else "ang"
    points = {f"{k}_{suffix}": getattr(g, f"{k}_{suffix}") for k in ("kp", "ki", "kd")}
    tick = tick_poles("pid", points, channel)[0]
    closed = control.feedback(loop_tf(g, channel, dt=DT), 1).poles()
    closed = closed[np.abs(closed) > 1e-9] if closed.size > tick.size else closed
    assert tick.size == closed.size
    distance = np.abs(tick[:, None] - closed[None, :])
    # Nearly double poles near z = 1 make the roots sensitive: sqrt(eps) ~ 1e-8 of them.
    assert distance.min(axis=1).max() < 1e-6 and distance.min(axis=0).max() < 1e-6


def test_tick_map_crosscheck_reports_agreement():
    from toolbox.stability.crosscheck import tick_map_crosscheck

    out = tick_map_crosscheck(np.random.default_rng(3), n=20)
    assert set(out) >= {"pid_linear", "pid_angular", "p_angular", "sm_turn_angular"}
    assert all(v["max_pole_distance"] < 1e-8 for v in out.values())
