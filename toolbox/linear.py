"""Loop transfer functions and the approach-phase model, derived from the CasADi model.

Nothing here types a plant by hand. Every plant is read off the Jacobians of the one model of
:mod:`toolbox.model` (``linearize`` for continuous time, ``linearize_discrete`` of the very RK4
step the simulator takes for discrete time), reduced to the states the channel's input reaches
and its output sees, and turned into a transfer function by python-control.

Channels (SPEC §1-§2), both at rest at the origin with the goal straight ahead, far from
obstacles:

* ``"linear"``: ``v_cmd`` → distance ``d`` (7); the plant ``P`` is the transfer function from
  ``v_cmd`` to the distance closed, ``-δd``, so that ``d`` is the error ``r - y`` of a unity
  negative-feedback loop ``L = C P``.
* ``"angular"``: ``ω_cmd`` → heading error ``α`` (8), the plant again from the command to
  ``-δα``.

At rest the pose kinematics decouple exactly (the terms ``v sin θ`` and ``-v sin θ`` of the
Jacobian vanish), so the reduction drops the other states without approximation. Moving toward
the goal, the heading channel gains the term ``v sin(α)/d``: that coupling is the approach
phase, modelled by :func:`approach_model` in the scaled coordinate ``s = v/d``.

Controllers are linear systems exactly as implemented (:mod:`toolbox.controllers`):

* P: ``C = Kp``.
* PID (9): continuous ``C(s) = Kp + Ki/s + Kd s`` (no derivative filter, as the code has none);
  discrete as the code runs it at ``dt``, forward-Euler integral ``I_{k+1} = I_k + dt e_k``
  (``dt/(z - 1)``) and the backward difference ``(e_k - e_{k-1})/dt`` (``(z - 1)/(dt z)``)::

      C(z) = [(Kp + Kd/dt) z² + (Ki dt - Kp - 2 Kd/dt) z + Kd/dt] / [z (z - 1)]

  ``Ki = 0`` is the reduced controller ``[(Kp + Kd/dt) z - Kd/dt] / z`` without the pole at
  ``z = 1`` (and ``Kd = 0`` drops the pole at ``z = 0``), never a cancelling pole-zero pair.
* Pure pursuit near the goal (``d < L_d``, SPEC (10)-(11)): ``v = Kp d / 2``, so the linear
  channel sees ``Kp/2``; ``steering="seed"`` steers with ``2 sin(α)/L_d``, gain ``2/L_d``;
  ``steering="curvature"`` with ``v κ = Kp d sin(α)/L_d``, gain ``Kp d/L_d`` at distance ``d``
  (largest, ``Kp``, at the edge ``d = L_d`` of the near-goal region; zero at the goal).
* State machine: DRIVE is P with ``k_drive_lin``, ``k_drive_ang``; TURN holds ``v = 0`` (the
  linear channel is open) and steers with ``k_turn``.

The loop is sampled exactly as the simulator ticks: the controller reads the state after step
``k`` and its command is held over step ``k + 1``, so ``L(z) = C(z) P(z)`` has no extra delay.
The LiDAR's 10 Hz hold is not in these loops: far from obstacles every avoidance filter passes
the command through, so the loop never passes through the scan.

Examples
--------
>>> p = channel_plant("linear")
>>> [round(float(c), 6) for c in p.den[0][0]], [round(float(c), 6) for c in p.num[0][0]]
([1.0, 5.1, 0.0], [5.0])
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.geometry import Input, State
from toolbox.model import PARAM_NAMES, Model, build_model, linearize, linearize_discrete, rk4
from toolbox.params import (
    ControllerParams,
    PIDParams,
    PParams,
    PurePursuitParams,
    RobotParams,
    StateMachineParams,
    check_dt,
)

__all__ = [
    "APPROACH_LAWS",
    "CHANNELS",
    "ApproachModel",
    "approach_gains",
    "approach_model",
    "channel_gains",
    "channel_plant",
    "closed_loop_polynomial",
    "controller_tf",
    "error_expressions",
    "loop_tf",
    "pid_polynomials",
    "plant_polynomials",
    "polymul",
]

Channel = Literal["linear", "angular"]
#: The two loops of every controller.
CHANNELS: tuple[Channel, ...] = ("linear", "angular")
_INPUT = {"linear": int(Input.V_CMD), "angular": int(Input.OMEGA_CMD)}
#: Operating point of both channels: at rest at the origin, heading +x, goal 1 m straight ahead.
#: At rest the result does not depend on the distance (the states it would couple through are
#: unreachable from the input), so 1 m is only a place to evaluate the output Jacobian.
_GOAL_AHEAD = np.array([1.0, 0.0])


# --------------------------------------------------------------------------------------------
# Errors (7)-(8) in CasADi
# --------------------------------------------------------------------------------------------


def error_expressions(state: ca.SX, target: Any) -> tuple[ca.SX, ca.SX]:
    """Distance and heading error of SPEC (7)-(8) as CasADi expressions.

    The heading error is not wrapped: the wrap is the identity on ``(-π, π)``, where every
    linearisation here lives, and a wrapped expression would not be differentiable.

    Parameters
    ----------
    state : casadi.SX, shape (5, 1)
        ``[x, y, θ, v, ω]``.
    target : array_like or casadi.SX, shape (2,)
        ``[x_t, y_t]`` [m].

    Returns
    -------
    d, alpha : casadi.SX
        ``√(Δx² + Δy²)`` [m] and ``atan2(Δy, Δx) - θ`` [rad].

    Examples
    --------
    >>> x = ca.SX.sym("x", 5)
    >>> d, a = error_expressions(x, [1.0, 1.0])
    >>> f = ca.Function("e", [x], [d, a])
    >>> [round(float(v), 4) for v in f([0, 0, 0, 0, 0])]
    [1.4142, 0.7854]
    """
    dx = target[0] - state[State.X]
    dy = target[1] - state[State.Y]
    return ca.sqrt(dx**2 + dy**2), ca.atan2(dy, dx) - state[State.THETA]


def _output_row(channel: Channel, x0: NDArray[np.float64]) -> NDArray[np.float64]:
    """``∂e/∂x`` of the channel's error at the operating point, shape (5,)."""
    xs = ca.SX.sym("x", 5)
    d, alpha = error_expressions(xs, _GOAL_AHEAD)
    e = d if channel == "linear" else alpha
    row = ca.Function("c", [xs], [ca.jacobian(e, xs)])(x0)
    return np.asarray(row, dtype=float).reshape(-1)


def _check_channel(channel: object) -> Channel:
    if channel not in CHANNELS:
        raise ValueError(
            f"channel must be one of {', '.join(map(repr, CHANNELS))}, got {channel!r}"
        )
    return channel


# --------------------------------------------------------------------------------------------
# Plants from the Jacobians
# --------------------------------------------------------------------------------------------


def _reduced_states(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> list[int]:
    """States reached from the input and seen by the output, from the nonzero pattern.

    A state the input cannot reach stays at zero, and one the output cannot see never matters,
    whatever the numbers; at the operating point the couplings through ``v sin θ`` are exact
    zeros (products with ``v = 0``), so dropping such states is exact, not an approximation.
    """
    pattern = np.any(a != 0, axis=0) if a.ndim == 3 else a != 0
    reach = set(np.flatnonzero(np.any(b != 0, axis=0) if b.ndim == 2 else b != 0).tolist())
    frontier = list(reach)
    while frontier:
        j = frontier.pop()
        for i in np.flatnonzero(pattern[:, j]).tolist():
            if i not in reach:
                reach.add(i)
                frontier.append(i)
    seen = set(np.flatnonzero(np.any(c != 0, axis=0) if c.ndim == 2 else c != 0).tolist())
    frontier = list(seen)
    while frontier:
        i = frontier.pop()
        for j in np.flatnonzero(pattern[i, :]).tolist():
            if j not in seen:
                seen.add(j)
                frontier.append(j)
    keep = sorted(reach & seen)
    if not keep:
        raise ValueError("the channel's input does not reach its output at this operating point")
    return keep


def _charpoly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Characteristic polynomials ``det(sI - A)`` of a stack of matrices (Faddeev-LeVerrier).

    Parameters
    ----------
    a : ndarray, shape (..., n, n)

    Returns
    -------
    ndarray, shape (..., n + 1)
        Coefficients, highest power first (leading 1).
    """
    n = a.shape[-1]
    eye = np.broadcast_to(np.eye(n), a.shape)
    coeffs = [np.ones(a.shape[:-2])]
    m = np.zeros_like(a)
    for k in range(1, n + 1):
        m = a @ m + coeffs[-1][..., None, None] * eye
        coeffs.append(-np.trace(a @ m, axis1=-2, axis2=-1) / k)
    return np.stack(coeffs, axis=-1)


def _jacobian_function(model: Model, dt: float | None) -> ca.Function:
    """``(x, u, p) -> (A, B)`` of the model (continuous) or of its RK4 step (discrete)."""
    if dt is None:
        out = model.xdot
        name = "jac_f"
    else:
        out = rk4(model, dt)(model.x, model.u, model.p)
        name = "jac_rk4"
    return ca.Function(
        name, [model.x, model.u, model.p], [ca.jacobian(out, model.x), ca.jacobian(out, model.u)]
    )


_JACOBIANS: dict[float | None, ca.Function] = {}


def _batched_jacobians(
    p: NDArray[np.float64], dt: float | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A and B at the channel operating point for each parameter row ``p`` (N, 3)."""
    if dt not in _JACOBIANS:
        if len(_JACOBIANS) > 8:
            _JACOBIANS.clear()
        _JACOBIANS[dt] = _jacobian_function(build_model(), dt)
    n = p.shape[0]
    fun = _JACOBIANS[dt].map(n)
    a, b = fun(np.zeros((5, n)), np.zeros((2, n)), p.T)
    # CasADi stacks mapped matrix outputs horizontally: (5, 5 n) and (5, 2 n).
    a = np.asarray(a).reshape(5, n, 5).transpose(1, 0, 2)
    b = np.asarray(b).reshape(5, n, 2).transpose(1, 0, 2)
    return a, b


def _check_array(name: str, value: ArrayLike, lo: float, lo_open: bool) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    bad = ~np.isfinite(arr) | ((arr <= lo) if lo_open else (arr < lo))
    if np.any(bad):
        first = arr[bad].reshape(-1)[0]
        raise ValueError(
            f"{name} must be finite and {'>' if lo_open else '>='} {lo:g}, got {float(first)!r}"
        )
    return arr


def plant_polynomials(
    channel: Channel,
    k_act: ArrayLike = 5.0,
    beta_lin: ArrayLike = 0.1,
    beta_ang: ArrayLike = 0.1,
    *,
    dt: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of a channel's plant for many model parameters at once.

    The Jacobians of the CasADi model (or of its RK4 step when ``dt`` is given) are evaluated
    for every parameter set in one mapped call, reduced to the channel's states, and turned
    into polynomials: ``den = det(sI - A)`` and, for the SISO channel with no feedthrough,
    ``num = det(sI - A + B c) - det(sI - A)`` (the matrix determinant lemma), with ``c`` the
    output row of ``-δe``.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    k_act, beta_lin, beta_ang : array_like
        Model parameters [1/s], broadcast together to the batch shape.
    dt : float, optional
        Sample time [s] of the RK4 step; continuous time when omitted.

    Returns
    -------
    num : ndarray, shape (..., n)
        Numerator coefficients, highest power first, with the leading entry of the degree-n
        denominator's alignment dropped (a strictly proper plant): ``n`` entries.
    den : ndarray, shape (..., n + 1)
        Denominator coefficients, leading 1.

    Examples
    --------
    >>> num, den = plant_polynomials("angular", k_act=[5.0, 10.0])
    >>> num.round(6), den.round(6)
    (array([[ 0.,  5.], [ 0., 10.]]), array([[ 1. ,  5.1,  0. ], [ 1. , 10.1,  0. ]]))
    """
    ch = _check_channel(channel)
    h = None if dt is None else check_dt(dt)
    k = _check_array("k_act", k_act, 0.0, True)
    bl = _check_array("beta_lin", beta_lin, 0.0, False)
    ba = _check_array("beta_ang", beta_ang, 0.0, False)
    k, bl, ba = np.broadcast_arrays(k, bl, ba)
    shape = k.shape
    p = np.stack([k.reshape(-1), bl.reshape(-1), ba.reshape(-1)], axis=1)
    a, b = _batched_jacobians(p, h)
    b = b[:, :, _INPUT[ch]]
    c = -_output_row(ch, np.zeros(5))
    keep = _reduced_states(a, b, c)
    ar = a[:, keep][:, :, keep]
    br = b[:, keep]
    cr = c[keep]
    den = _charpoly(ar)
    closed = _charpoly(ar - br[:, :, None] * cr[None, None, :])
    num = (closed - den)[:, 1:]
    return num.reshape(*shape, -1), den.reshape(*shape, -1)


def _clean(coeffs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop leading coefficients that are rounding noise (below 1e-12 of the largest)."""
    c = np.asarray(coeffs, dtype=float).reshape(-1)
    scale = np.max(np.abs(c)) if c.size else 0.0
    i = 0
    while i < c.size - 1 and abs(c[i]) <= 1e-12 * scale:
        i += 1
    return c[i:]


def channel_plant(
    channel: Channel, robot: RobotParams | None = None, dt: float | None = None
) -> control.TransferFunction:
    """The plant of a channel, from the model's linearisation, as a python-control system.

    Continuous time from :func:`toolbox.model.linearize`; with ``dt`` the discrete plant from
    :func:`toolbox.model.linearize_discrete` of the RK4 step at that ``dt`` (zero-order-hold
    input, exactly the step the simulator takes). The state space is reduced to the states
    the input reaches and the output sees and converted by python-control.

    Parameters
    ----------
    channel : {"linear", "angular"}
        ``v_cmd`` → ``-δd`` or ``ω_cmd`` → ``-δα``.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float, optional
        Sample time [s]; continuous time when omitted.

    Returns
    -------
    control.TransferFunction
        ``k_act / (s (s + k_act + β))`` for SPEC's model, or its RK4-sampled counterpart.

    Examples
    --------
    >>> pd = channel_plant("angular", dt=0.02)
    >>> pd.dt, [round(float(c), 6) for c in pd.den[0][0]]
    (0.02, [1.0, -1.90303, 0.90303])
    """
    ch = _check_channel(channel)
    robot = robot or RobotParams()
    model = build_model()
    x0, u0 = np.zeros(5), np.zeros(2)
    if dt is None:
        sys = linearize(model, x0, u0, robot)
    else:
        h = check_dt(dt)
        sys = linearize_discrete(rk4(model, h), x0, u0, robot, dt=h)
    a = np.asarray(sys.A)
    b = np.asarray(sys.B)[:, _INPUT[ch]]
    c = -_output_row(ch, x0)
    keep = _reduced_states(a, b, c)
    red = control.ss(
        a[np.ix_(keep, keep)],
        b[keep].reshape(-1, 1),
        c[keep].reshape(1, -1),
        0.0,
        *(() if dt is None else (sys.dt,)),
    )
    tf = control.ss2tf(red)
    num, den = _clean(tf.num[0][0]), _clean(tf.den[0][0])
    lead = den[0]
    name = f"P_{ch}"
    if dt is None:
        return control.tf(num / lead, den / lead, name=name)
    return control.tf(num / lead, den / lead, sys.dt, name=name)


# --------------------------------------------------------------------------------------------
# Controllers as linear systems
# --------------------------------------------------------------------------------------------


def pid_polynomials(
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    integral: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of the PID (9) as implemented, for arrays of gains.

    Parameters
    ----------
    kp, ki, kd : array_like
        Gains, broadcast together.
    dt : float, optional
        Sample time [s]: the discrete controller the code runs (forward-Euler integral,
        backward-difference derivative); the ideal continuous PID when omitted.
    integral : bool
        With the integrator (``Ki`` may be anything); False gives the reduced controller of
        ``Ki = 0`` without the integrator's pole (``ki`` is then ignored).

    Returns
    -------
    num, den : ndarray
        Coefficients, highest power first. Continuous: ``Kd s² + Kp s + Ki`` over ``s``
        (shapes (..., 3), (..., 2)), reduced ``Kd s + Kp`` over ``1`` (written ``[0, 1]``).
        Discrete: shapes (..., 3), (..., 3), reduced (..., 2), (..., 2).

    Examples
    --------
    >>> pid_polynomials(0.8, 0.05, 0.15)
    (array([0.15, 0.8 , 0.05]), array([1., 0.]))
    >>> num, den = pid_polynomials(1.0, 0.0, 0.1, dt=0.1, integral=False)
    >>> num, den
    (array([ 2., -1.]), array([1., 0.]))
    """
    kp, ki, kd = np.broadcast_arrays(*(np.asarray(g, dtype=float) for g in (kp, ki, kd)))
    one, zero = np.ones_like(kp), np.zeros_like(kp)
    if dt is None:
        if integral:
            return np.stack([kd, kp, ki], -1), np.stack([one, zero], -1)  # (Kd s² + Kp s + Ki)/s
        return np.stack([kd, kp], -1), np.stack([zero, one], -1)  # (Kd s + Kp)/1
    h = check_dt(dt)
    if integral:
        num = np.stack([kp + kd / h, ki * h - kp - 2.0 * kd / h, kd / h], -1)
        return num, np.stack([one, -one, zero], -1)
    return np.stack([kp + kd / h, -kd / h], -1), np.stack([one, zero], -1)


def polymul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Products of stacks of polynomials, highest power first.

    Parameters
    ----------
    a : ndarray, shape (..., m)
    b : ndarray, shape (..., n)

    Returns
    -------
    ndarray, shape (..., m + n - 1)

    Examples
    --------
    >>> polymul(np.array([[1.0, 1.0]]), np.array([1.0, -1.0]))
    array([[ 1.,  0., -1.]])
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    m, n = a.shape[-1], b.shape[-1]
    out = np.zeros((*shape, m + n - 1))
    for j in range(n):
        out[..., j : j + m] += a * b[..., j : j + 1]
    return out


def _polyadd(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    m, n = a.shape[-1], b.shape[-1]
    size = max(m, n)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros((*shape, size))
    out[..., size - m :] += a
    out[..., size - n :] += b
    return out


def closed_loop_polynomial(
    num_c: NDArray[np.float64],
    den_c: NDArray[np.float64],
    num_p: NDArray[np.float64],
    den_p: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Characteristic polynomial ``den_c den_p + num_c num_p`` of the loop ``1 + C P = 0``.

    Examples
    --------
    >>> closed_loop_polynomial(np.array([2.0]), np.array([1.0]), np.array([5.0]),
    ...                        np.array([1.0, 5.1, 0.0]))
    array([ 1. ,  5.1, 10. ])
    """
    return _polyadd(polymul(den_c, den_p), polymul(num_c, num_p))


def channel_gains(
    params: ControllerParams,
    channel: Channel,
    *,
    mode: Literal["drive", "turn"] | None = None,
    distance: float | None = None,
) -> tuple[float, float, float]:
    """``(Kp, Ki, Kd)`` of the linear law one controller applies to one channel.

    Parameters
    ----------
    params : ControllerParams
        ``PParams``, ``PIDParams``, ``PurePursuitParams`` or ``StateMachineParams``.
    channel : {"linear", "angular"}
        Which loop.
    mode : {"drive", "turn"}, optional
        State-machine mode (required for ``StateMachineParams``).
    distance : float, optional
        Pure pursuit with ``steering="curvature"``: the distance ``d < L_d`` at which the
        heading gain ``Kp d / L_d`` is taken [m]; ``L_d`` (the largest gain) when omitted.

    Returns
    -------
    tuple of float
        Proportional, integral and derivative gains of the channel.

    Examples
    --------
    >>> channel_gains(PurePursuitParams(), "angular")  # 2 / L_d
    (4.0, 0.0, 0.0)
    >>> channel_gains(StateMachineParams(), "angular", mode="turn")
    (2.0, 0.0, 0.0)
    """
    ch = _check_channel(channel)
    if isinstance(params, PIDParams):
        if ch == "linear":
            return params.kp_lin, params.ki_lin, params.kd_lin
        return params.kp_ang, params.ki_ang, params.kd_ang
    if isinstance(params, PParams):
        return (params.kp_lin if ch == "linear" else params.kp_ang), 0.0, 0.0
    if isinstance(params, PurePursuitParams):
        if ch == "linear":
            return params.kp / 2.0, 0.0, 0.0  # (11): halved inside L_d
        if params.steering == "seed":
            return 2.0 / params.lookahead, 0.0, 0.0  # (10), sin α ≈ α
        d = params.lookahead if distance is None else float(distance)
        if not (math.isfinite(d) and 0.0 < d <= params.lookahead):
            raise ValueError(
                f"distance must be in (0, lookahead = {params.lookahead!r}] m (the near-goal "
                f"region of pure pursuit), got {distance!r}"
            )
        return params.kp * d / params.lookahead, 0.0, 0.0  # v κ = (Kp d / 2)(2 α / L_d)
    if isinstance(params, StateMachineParams):
        if mode not in ("drive", "turn"):
            raise ValueError(f"mode must be 'drive' or 'turn' for the state machine, got {mode!r}")
        if mode == "drive":
            return (params.k_drive_lin if ch == "linear" else params.k_drive_ang), 0.0, 0.0
        if ch == "linear":
            raise ValueError(
                "channel 'linear' has no loop in the state machine's TURN mode (v = 0: the "
                "distance is not fed back)"
            )
        return params.k_turn, 0.0, 0.0
    raise ValueError(f"params must be a controller parameter set, got {type(params).__name__}")


def controller_tf(
    params: ControllerParams,
    channel: Channel,
    dt: float | None = None,
    *,
    mode: Literal["drive", "turn"] | None = None,
    distance: float | None = None,
) -> control.TransferFunction:
    """A controller's channel as a python-control transfer function, as implemented.

    Parameters
    ----------
    params : ControllerParams
        Gains.
    channel : {"linear", "angular"}
        Which loop.
    dt : float, optional
        Sample time [s]; the continuous idealisation when omitted.
    mode, distance
        See :func:`channel_gains`.

    Returns
    -------
    control.TransferFunction
        ``C(s)`` or ``C(z)``; the continuous PID is improper (``Kd s``), as an ideal PID is.

    Examples
    --------
    >>> c = controller_tf(PIDParams(), "linear", dt=0.02)
    >>> [round(float(x), 4) for x in c.num[0][0]], [float(x) for x in c.den[0][0]]
    ([8.3, -15.799, 7.5], [1.0, -1.0, 0.0])
    """
    kp, ki, kd = channel_gains(params, channel, mode=mode, distance=distance)
    integral = ki != 0.0
    if dt is None:
        num, den = pid_polynomials(kp, ki, kd, integral=integral)
        return control.tf(_clean(num), _clean(den), name=f"C_{channel}")
    h = check_dt(dt)
    if kd == 0.0:
        # No derivative: no backward difference, so no pole at z = 0.
        if integral:
            return control.tf([kp, ki * h - kp], [1.0, -1.0], h, name=f"C_{channel}")
        return control.tf([kp], [1.0], h, name=f"C_{channel}")
    num, den = pid_polynomials(kp, ki, kd, dt=h, integral=integral)
    return control.tf(num, den, h, name=f"C_{channel}")


def loop_tf(
    params: ControllerParams,
    channel: Channel,
    robot: RobotParams | None = None,
    dt: float | None = None,
    *,
    mode: Literal["drive", "turn"] | None = None,
    distance: float | None = None,
) -> control.TransferFunction:
    """The loop transfer function ``L = C P`` of one channel (unity negative feedback).

    Parameters
    ----------
    params : ControllerParams
        Gains.
    channel : {"linear", "angular"}
        Which loop.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    mode, distance
        See :func:`channel_gains`.

    Returns
    -------
    control.TransferFunction

    Examples
    --------
    >>> L = loop_tf(PParams(), "linear")
    >>> [round(float(c), 6) for c in L.num[0][0]], [round(float(c), 6) for c in L.den[0][0]]
    ([4.0], [1.0, 5.1, 0.0])
    """
    c = controller_tf(params, channel, dt, mode=mode, distance=distance)
    p = channel_plant(channel, robot, dt)
    num = np.polymul(c.num[0][0], p.num[0][0])
    den = np.polymul(c.den[0][0], p.den[0][0])
    name = f"L_{channel}"
    if dt is None:
        return control.tf(num, den, name=name)
    return control.tf(num, den, p.dt, name=name)


# --------------------------------------------------------------------------------------------
# The approach phase in the scaled coordinate s = v / d
# --------------------------------------------------------------------------------------------

#: Near-goal laws of the coupled analysis: name -> (gain names, law (d, α, gains) -> (v, ω)).
#: These restate the controllers' code near the goal (a test checks them against it).
APPROACH_LAWS: dict[str, tuple[tuple[str, ...], Callable[..., tuple[Any, Any]]]] = {
    "p": (("kp_lin", "kp_ang"), lambda d, a, g: (g[0] * d, g[1] * a)),
    # (11) inside L_d: v = Kp d / 2; (10): ω = 2 sin α / L_d.
    "pp_seed": (("lookahead", "kp"), lambda d, a, g: (g[1] * d / 2, 2 * ca.sin(a) / g[0])),
    # steering="curvature": ω = v κ = (Kp d / 2)(2 sin α / L_d).
    "pp_curvature": (
        ("lookahead", "kp"),
        lambda d, a, g: (g[1] * d / 2, (g[1] * d / 2) * 2 * ca.sin(a) / g[0]),
    ),
    "sm_drive": (("k_drive_lin", "k_drive_ang"), lambda d, a, g: (g[0] * d, g[1] * a)),
}


@dataclass(frozen=True)
class ApproachModel:
    """The closed loop near the goal in the scaled coordinates ``z = (s, α, ω)``, ``s = v/d``.

    Derived by the chain rule from the CasADi model: with ``d(x)`` and ``α(x)`` of (7)-(8),
    ``ḋ = ∇d · f``, ``α̇ = ∇α · f``, and ``ṡ = v̇/d - v ḋ/d²``, evaluated on the pose with
    distance ``d``, heading error ``α`` and speed ``v = s d``.

    Attributes
    ----------
    law : str
        Key of :data:`APPROACH_LAWS`.
    gain_names : tuple of str
        Names of the gains ``g`` the functions take, in order.
    rhs : casadi.Function
        ``(z[3], g, p[3], d) -> ż[3]``.
    jacobian : casadi.Function
        ``(z, g, p, d) -> ∂ż/∂z`` (3 × 3).
    """

    law: str
    gain_names: tuple[str, ...]
    rhs: ca.Function
    jacobian: ca.Function


_APPROACH: dict[str, ApproachModel] = {}


def approach_model(law: str) -> ApproachModel:
    """The scaled approach-phase dynamics of one controller, from the CasADi model.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The controller near the goal (pure pursuit inside ``L_d``; the state machine in DRIVE).

    Returns
    -------
    ApproachModel

    Examples
    --------
    >>> m = approach_model("p")
    >>> zdot = m.rhs([1.0, 0.0, 0.0], [0.8, 2.5], [5.0, 0.1, 0.1], 1.0)
    >>> np.asarray(zdot).ravel().round(6)  # ṡ = k Kp - (k + β) s + s² at α = 0
    array([-0.1,  0. ,  0. ])
    """
    if law not in APPROACH_LAWS:
        raise ValueError(f"law must be one of {', '.join(map(repr, APPROACH_LAWS))}, got {law!r}")
    if law in _APPROACH:
        return _APPROACH[law]
    names, rule = APPROACH_LAWS[law]
    model = build_model()
    z = ca.SX.sym("z", 3)
    g = ca.SX.sym("g", len(names))
    d = ca.SX.sym("d")
    # Goal at the origin; the robot at distance d on the -x axis, heading θ = -α, so that
    # (7)-(8) give exactly d and α; speed v = s d.
    xs = ca.SX.sym("x", 5)
    de, ae = error_expressions(xs, [0.0, 0.0])
    v_cmd, w_cmd = rule(de, ae, [g[i] for i in range(len(names))])
    f = model.f(xs, ca.vertcat(v_cmd, w_cmd), model.p)
    ddot = ca.jtimes(de, xs, f)
    adot = ca.jtimes(ae, xs, f)
    sdot = f[State.V] / de - xs[State.V] * ddot / de**2
    field = ca.Function("field", [xs, g, model.p], [ca.vertcat(sdot, adot, f[State.OMEGA])])
    pose = ca.vertcat(-d, 0.0, -z[1], z[0] * d, z[2])
    zdot = field(pose, g, model.p)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    zdot = ca.substitute(zdot, model.p, p)
    rhs = ca.Function(f"approach_{law}", [z, g, p, d], [zdot], ["z", "g", "p", "d"], ["zdot"])
    jac = ca.Function(
        f"approach_{law}_jac", [z, g, p, d], [ca.jacobian(zdot, z)], ["z", "g", "p", "d"], ["J"]
    )
    out = ApproachModel(law=law, gain_names=names, rhs=rhs, jacobian=jac)
    _APPROACH[law] = out
    return out


def approach_gains(params: ControllerParams) -> tuple[str, tuple[float, ...]]:
    """The approach law and its gains for a controller parameter set.

    Examples
    --------
    >>> approach_gains(StateMachineParams())
    ('sm_drive', (0.8, 1.0))
    """
    if isinstance(params, PParams):
        return "p", (params.kp_lin, params.kp_ang)
    if isinstance(params, PurePursuitParams):
        return f"pp_{params.steering}", (params.lookahead, params.kp)
    if isinstance(params, StateMachineParams):
        return "sm_drive", (params.k_drive_lin, params.k_drive_ang)
    raise ValueError(
        "params must be PParams, PurePursuitParams or StateMachineParams (the controllers with "
        f"a near-goal approach law), got {type(params).__name__}"
    )
