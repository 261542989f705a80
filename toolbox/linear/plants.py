"""The plants of the two channel loops, read off the Jacobians of the one CasADi model.

Nothing here types a plant by hand. Every plant is read off the Jacobians of the model of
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
Jacobian vanish), so the reduction drops the other states without approximation.

Examples
--------
>>> p = channel_plant("linear")
>>> [round(float(c), 6) for c in p.den[0][0]], [round(float(c), 6) for c in p.num[0][0]]
([1.0, 5.1, 0.0], [5.0])
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.cache import cached
from toolbox.controllers.law import error_expressions
from toolbox.geometry import Input
from toolbox.model import Model, check_model, linearize, linearize_discrete, model_key, rk4
from toolbox.params import RobotParams, check_dt

__all__ = [
    "CHANNELS",
    "Channel",
    "channel_plant",
    "channel_state_space",
    "plant_polynomials",
]

#: The two decoupled loops: ``"linear"`` (distance ``d`` to speed ``v``) and ``"angular"``
#: (bearing ``α`` to turn rate ``ω``), SPEC (7)-(8).
Channel = Literal["linear", "angular"]
#: The two loops of every controller.
CHANNELS: tuple[Channel, ...] = ("linear", "angular")
_INPUT = {"linear": int(Input.V_CMD), "angular": int(Input.OMEGA_CMD)}
#: Operating point of both channels: at rest at the origin, heading +x, goal 1 m straight ahead.
#: At rest the result does not depend on the distance (the states it would couple through are
#: unreachable from the input), so 1 m is only a place to evaluate the output Jacobian.
_GOAL_AHEAD = np.array([1.0, 0.0])


def _output_row(channel: Channel, x0: NDArray[np.float64]) -> NDArray[np.float64]:
    """``∂e/∂x`` of the channel's error at the operating point, shape (5,)."""
    xs = ca.SX.sym("x", 5)
    d, alpha = error_expressions(xs, ca.DM(_GOAL_AHEAD))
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


def _batched_jacobians(
    p: NDArray[np.float64], dt: float | None, model: Model
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A and B at the channel operating point for each parameter row ``p`` (N, 3)."""
    jac = cached(("plant_jacobians", dt, model_key(model)), lambda: _jacobian_function(model, dt))
    n = p.shape[0]
    fun = jac.map(n)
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
    model: Model | None = None,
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
    model : Model, optional
        The dynamics linearised (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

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
    checked = check_model(model, "plant_polynomials")
    h = None if dt is None else check_dt(dt)
    k = _check_array("k_act", k_act, 0.0, True)
    bl = _check_array("beta_lin", beta_lin, 0.0, False)
    ba = _check_array("beta_ang", beta_ang, 0.0, False)
    k, bl, ba = np.broadcast_arrays(k, bl, ba)
    shape = k.shape
    p = np.stack([k.reshape(-1), bl.reshape(-1), ba.reshape(-1)], axis=1)
    a, b = _batched_jacobians(p, h, checked)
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


def channel_state_space(
    channel: Channel,
    robot: RobotParams | None = None,
    dt: float | None = None,
    *,
    model: Model | None = None,
) -> control.StateSpace:
    """The plant of a channel as a reduced state space ``(A, B, C, 0)``, from the Jacobians.

    :func:`toolbox.model.linearize` (continuous) or :func:`toolbox.model.linearize_discrete`
    of the RK4 step at ``dt``, reduced to the states the channel's command reaches and its
    output ``-δe`` sees (exactly, see :func:`_reduced_states`).

    Parameters
    ----------
    channel : {"linear", "angular"}
        ``v_cmd`` → ``-δd`` or ``ω_cmd`` → ``-δα``.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float, optional
        Sample time [s]; continuous time when omitted.
    model : Model, optional
        The dynamics linearised (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    control.StateSpace
        SISO, the kept states named after the model's (``x``, ``v`` for the linear channel).

    Examples
    --------
    >>> channel_state_space("linear", dt=0.02).state_labels
    ['x', 'v']
    """
    ch = _check_channel(channel)
    robot = robot or RobotParams()
    model = check_model(model, "channel_state_space")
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
    return control.ss(
        a[np.ix_(keep, keep)],
        b[keep].reshape(-1, 1),
        c[keep].reshape(1, -1),
        0.0,
        *(() if dt is None else (sys.dt,)),
        states=[model.state_names[i] for i in keep],
        inputs=[model.input_names[_INPUT[ch]]],
        outputs=[f"-delta_{'d' if ch == 'linear' else 'alpha'}"],
    )


def channel_plant(
    channel: Channel,
    robot: RobotParams | None = None,
    dt: float | None = None,
    *,
    model: Model | None = None,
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
    model : Model, optional
        The dynamics linearised (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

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
    red = channel_state_space(ch, robot, dt, model=check_model(model, "channel_plant"))
    tf = control.ss2tf(red)
    num, den = _clean(tf.num[0][0]), _clean(tf.den[0][0])
    lead = den[0]
    name = f"P_{ch}"
    if dt is None:
        return control.tf(num / lead, den / lead, name=name)
    return control.tf(num / lead, den / lead, red.dt, name=name)


# --------------------------------------------------------------------------------------------
# Controllers as linear systems
