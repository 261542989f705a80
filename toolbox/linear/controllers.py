"""The controllers as linear systems: Jacobians of their CasADi laws, never a retyped gain.

Each controller law is written once, in :mod:`toolbox.controllers` (a CasADi Function of
state, target, memory and gains). Its loop gains are read off that Function's Jacobians at the
channels' operating point (at rest at the origin, the target straight ahead, the memory of a
running loop), so the analysis analyses the code that runs, and a change to a law changes the
analysis with it.

At the operating point the law is a discrete system in the channel's error ``e``::

    u_k = D e_k + C m_k,      m_{k+1} = A m_k + B e_k

with ``D = ∂u/∂e``, ``C = ∂u/∂m``, ``B = ∂m⁺/∂e``, ``A = ∂m⁺/∂m`` (an error perturbation is
the state perturbation that moves ``d`` or ``α`` alone: back along the heading, or a turn).
Every law here has a diagonal ``A`` with memory states that either accumulate (eigenvalue 1,
the PID's forward-Euler integral, ``dt/(z - 1)``) or remember the last error (eigenvalue 0,
the backward difference, ``1/z``), so its transfer function is
``C(z) = D + r₁/(z - 1) + r₀/z`` with residues ``rⱼ = Cⱼ Bⱼ``. That is the PID form
``(Kp + Kd/dt) + Ki dt/(z - 1) - (Kd/dt)/z``: the gains are

    Ki = r₁ / dt,     Kd = -r₀ dt,     Kp = D + r₀,

and the continuous idealisation ``Kp + Ki/s + Kd s`` reads the same three numbers. A law whose
memory is of any other form raises instead of being analysed as something it is not.

* P: ``C = Kp``.
* PID (9) as the code runs it at ``dt``::

      C(z) = [(Kp + Kd/dt) z² + (Ki dt - Kp - 2 Kd/dt) z + Kd/dt] / [z (z - 1)]

  ``Ki = 0`` is the reduced controller ``[(Kp + Kd/dt) z - Kd/dt] / z`` without the pole at
  ``z = 1`` (and ``Kd = 0`` drops the pole at ``z = 0``), never a cancelling pole-zero pair.
* Pure pursuit near the goal (``d < L_d``): the Jacobians give ``Kp/2`` on the linear channel
  and ``2/L_d`` (seed steering) or ``Kp d/L_d`` (curvature steering, at the distance asked,
  by default just inside the edge ``d = L_d`` of the near-goal region) on the angular one.
* State machine: DRIVE is P with ``k_drive_lin``, ``k_drive_ang``; TURN holds ``v = 0`` (the
  linear channel is open) and steers with ``k_turn``.

The loop is sampled exactly as the simulator ticks: the controller reads the state after step
``k`` and its command is held over step ``k + 1``, so ``L(z) = C(z) P(z)`` has no extra delay.
The LiDAR's 10 Hz hold is not in these loops: far from obstacles every avoidance filter passes
the command through, so the loop never passes through the scan.

Examples
--------
>>> channel_gains(PIDParams(kp_lin=1.2, ki_lin=0.3, kd_lin=0.1), "linear")
(1.2, 0.3, 0.1)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields

import casadi as ca
import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.cache import cached
from toolbox.controllers import analysed_law, analysed_laws
from toolbox.controllers.law import SymbolicController
from toolbox.geometry import State
from toolbox.linear.plants import Channel, _check_channel, _clean, channel_plant
from toolbox.params import (
    DT,
    ControllerParams,
    PIDParams,
    PParams,
    PurePursuitParams,
    RobotParams,
    StateMachineParams,
    check_dt,
)

__all__ = [
    "LAWS",
    "Realization",
    "channel_gain_arrays",
    "channel_gains",
    "channel_realization",
    "controller_tf",
    "law_name",
    "loop_tf",
    "pid_polynomials",
]

#: The parameter sets of the examples in the docstrings.
_EXAMPLES = (PIDParams, PParams, PurePursuitParams, StateMachineParams)
Array = NDArray[np.float64]
#: A mode of a law's operating point: one of its class's ``modes`` (the state machine's
#: ``"drive"``, ``"turn"``).
Mode = str


class _Laws(Mapping[str, tuple[type[SymbolicController], tuple[str, ...]]]):
    """The analysed laws, name -> (controller class, variant), read from the registry.

    Not a table of its own: every access reads :data:`toolbox.controllers.CONTROLLERS` and
    what each class declares (:func:`toolbox.controllers.analysed_laws`), so a controller
    registered at run time is here as soon as it is registered.
    """

    def __getitem__(self, name: str) -> tuple[type[SymbolicController], tuple[str, ...]]:
        law = analysed_laws()[name]
        return law.cls, law.variant

    def __iter__(self) -> Iterator[str]:
        return iter(analysed_laws())

    def __len__(self) -> int:
        return len(analysed_laws())

    def __repr__(self) -> str:
        return repr(dict(self))


#: The analysed laws: name -> (controller class, variant of the law), from the registry.
LAWS: Mapping[str, tuple[type[SymbolicController], tuple[str, ...]]] = _Laws()
_CHANNEL_INDEX = {"linear": 0, "angular": 1}
#: The state perturbation that raises one error by 1 and leaves the other: back along the
#: heading (``d``), or a turn clockwise (``α``), at the operating point's heading +x.
_ERROR_DIRECTION = {"linear": -np.eye(5)[State.X], "angular": -np.eye(5)[State.THETA]}


def law_name(params: ControllerParams) -> str:
    """The key of :data:`LAWS` for a parameter set (pure pursuit by its steering).

    Parameters
    ----------
    params : ControllerParams
        A controller's gains.

    Returns
    -------
    str
        ``"p"``, ``"pid"``, ``"pp_seed"``, ``"pp_curvature"`` or ``"sm"``.

    Examples
    --------
    >>> law_name(PurePursuitParams(steering="curvature"))
    'pp_curvature'
    """
    for name, law in analysed_laws().items():
        if type(params) is law.cls.params_type and all(
            getattr(params, k) == v for k, v in law.fixed.items()
        ):
            return name
    raise ValueError(f"params must be a controller parameter set, got {type(params).__name__}")


def _instance(law: str, dt: float) -> SymbolicController:
    return analysed_law(law).instance(dt)


def _jacobian_function(law: str, dt: float) -> ca.Function:
    """``(x, target, memory, gains) -> (memory_next, ∂u/∂x, ∂u/∂m, ∂m⁺/∂x, ∂m⁺/∂m)``.

    Of the raw law: inside the clamp's box, where a small-signal loop lives, the clamp is
    the identity. Cached by the law's key (the class object, ``dt``, the variant).
    """
    ctrl = _instance(law, dt)

    def build() -> ca.Function:
        f = ctrl.law
        x, t = ca.SX.sym("x", 5), ca.SX.sym("t", 2)
        m, g = ca.SX.sym("m", ctrl.memory_size), ca.SX.sym("g", len(ctrl.gain_names))
        raw, _, nxt = f(x, t, m, g, ca.DM([math.inf, math.inf]))
        outs = [nxt, ca.jacobian(raw, x), ca.jacobian(raw, m)]
        outs += [ca.jacobian(nxt, x), ca.jacobian(nxt, m)]
        # The derivative along one direction of (x, m), by forward AD through the law.
        sx, sm = ca.SX.sym("sx", 5), ca.SX.sym("sm", ctrl.memory_size)
        outs.append(ca.jtimes(raw, ca.vertcat(x, m), ca.vertcat(sx, sm)))
        return ca.Function(f"jac_{law}", [x, t, m, g, sx, sm], [ca.densify(o) for o in outs])

    return cached(("law_jacobians", *ctrl.law_key), build)


@dataclass(frozen=True)
class Realization:
    """One channel of a law at its operating point: ``u = D e + C m``, ``m⁺ = diag(a) m + B e``.

    Attributes
    ----------
    d : ndarray, shape (N,)
        ``∂u/∂e`` with the memory held.
    c, b, a : ndarray, shape (N, m)
        ``∂u/∂m``, ``∂m⁺/∂e`` and the diagonal of ``∂m⁺/∂m`` (checked diagonal).
    held : ndarray, shape (N,)
        ``du/de`` for an error held constant (the one-tick delay states equal to it): the
        proportional gain ``D + Σ_{aⱼ=0} Cⱼ Bⱼ``, by forward AD.
    lagged : ndarray, shape (N,)
        ``-dt Σ_{aⱼ=0} Cⱼ Bⱼ``, the derivative gain, by forward AD along the delay states
        (the two by AD rather than as sums of products: no rounding, the gains exactly).
    """

    d: Array
    c: Array
    b: Array
    a: Array
    held: Array
    lagged: Array


def _gain_matrix(ctrl: SymbolicController, points: Mapping[str, ArrayLike]) -> Array:
    unknown = [k for k in points if k not in ctrl.gain_names]
    if unknown:
        raise ValueError(
            f"gains {', '.join(unknown)} are not gains of {ctrl.name!r}; "
            f"allowed: {', '.join(ctrl.gain_names)}"
        )
    defaults = {f.name: getattr(ctrl.params[0], f.name) for f in fields(ctrl.params_type)}  # type: ignore[arg-type]
    cols = [np.asarray(points.get(n, defaults[n]), dtype=float) for n in ctrl.gain_names]
    return np.stack([c.reshape(-1) for c in np.broadcast_arrays(*cols)], axis=1)


def _operating_point(
    law: str, ctrl: SymbolicController, g: Array, mode: Mode | None, distance: float | None
) -> tuple[Array, Array]:
    """States and targets ``(N, 5)``, ``(N, 2)`` of the channels' operating point per point."""
    n = g.shape[0]
    gain = {name: g[:, i] for i, name in enumerate(ctrl.gain_names)}
    d_op, alpha = type(ctrl).operating_point(n, gain, mode, distance)
    x = np.zeros((n, 5))
    x[:, State.THETA] = -alpha
    target = np.stack([d_op, np.zeros(n)], axis=1)
    return x, target


def channel_realization(
    controller: str,
    points: Mapping[str, ArrayLike],
    channel: Channel,
    *,
    mode: Mode | None = None,
    distance: float | None = None,
    dt: float = DT,
    first: bool = False,
) -> Realization:
    """One channel of a controller law at the operating point, from its Jacobians, per point.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        The law (:data:`LAWS`).
    points : mapping of str to array_like
        Gains by name, broadcast together; a gain not given takes SPEC's default.
    channel : {"linear", "angular"}
        Which loop.
    mode : {"drive", "turn"}, optional
        State-machine mode (required for ``"sm"``).
    distance : float, optional
        Pure pursuit: the distance ``d <= L_d`` of the operating point [m]; the edge of the
        near-goal region when omitted.
    dt : float
        Sample time the law is discretised for [s].
    first : bool
        The first tick (the memory of :meth:`init`, before which the PID has no previous
        error) instead of a running loop (the memory one tick later).

    Returns
    -------
    Realization
        The law's derivatives per point (``d``, ``c``, ``b``, ``a``) and the gains they give
        (``held``, ``lagged``).

    Raises
    ------
    ValueError
        On an unknown controller or gain, or where the law's memory couples its states
        (then it is not a system this analysis can read).
    """
    ch = _check_channel(channel)
    h = check_dt(dt)
    ctrl = _instance(controller, h)
    if ch not in ctrl.channels:
        raise ValueError(
            f"controller {controller!r} declares the channels {', '.join(ctrl.channels)}; "
            f"channel {ch!r} is not one of them"
        )
    g = _gain_matrix(ctrl, points)
    n, m = g.shape[0], ctrl.memory_size
    x, target = _operating_point(controller, ctrl, g, mode, distance)
    jac = _jacobian_function(controller, h).map(n)
    memory = np.tile(ctrl.pack(ctrl.init(1), 1), (n, 1))
    seeds = (np.zeros((5, n)), np.zeros((m, n)))
    if not first:  # one tick on: the memory of a running loop at the operating point
        memory = np.asarray(jac(x.T, target.T, memory.T, g.T, *seeds)[0]).reshape(m, n).T
    _, ux, um, mx, mm, _ = (np.asarray(o) for o in jac(x.T, target.T, memory.T, g.T, *seeds))
    # Mapped matrix outputs are stacked horizontally: (rows, cols n).
    ux = ux.reshape(2, n, 5).transpose(1, 0, 2)
    um = um.reshape(2, n, m).transpose(1, 0, 2)
    mx = mx.reshape(m, n, 5).transpose(1, 0, 2)
    mm = mm.reshape(m, n, m).transpose(1, 0, 2)
    i = _CHANNEL_INDEX[ch]
    direction = _ERROR_DIRECTION[ch]
    off = mm - np.einsum("nj,jk->njk", np.diagonal(mm, axis1=1, axis2=2), np.eye(m))
    if np.any(off != 0.0):
        raise ValueError(f"the memory of law {controller!r} couples its states: not PID form")
    a = np.diagonal(mm, axis1=1, axis2=2).copy()
    b = mx @ direction
    # The gain on an error held constant: the delay states move with it (m⁺ = e, so for a
    # constant error m = e). Forward AD through the law gives it without the rounding of
    # D + Σ C B (the PID's Kp exactly, not (Kp + Kd/dt) - Kd/dt).
    delay = np.where(np.abs(a) <= 1e-12, b, 0.0)
    seed_x = np.tile(direction[:, None], (1, n))
    held = jac(x.T, target.T, memory.T, g.T, seed_x, delay.T)[5]
    # And -dt Σ_{aⱼ=0} Cⱼ Bⱼ (the PID's Kd) as the derivative along the delay states alone.
    lagged = jac(x.T, target.T, memory.T, g.T, np.zeros((5, n)), -h * delay.T)[5]
    return Realization(
        d=ux[:, i, :] @ direction,
        c=um[:, i, :],
        b=b,
        a=a,
        held=np.asarray(held).reshape(2, n)[i],
        lagged=np.asarray(lagged).reshape(2, n)[i],
    )


def channel_gain_arrays(
    controller: str,
    points: Mapping[str, ArrayLike],
    channel: Channel,
    *,
    mode: Mode | None = None,
    distance: float | None = None,
    dt: float = DT,
) -> tuple[Array, Array, Array]:
    """PID-form gains ``(Kp, Ki, Kd)`` of one channel of a law, read off its Jacobians.

    Parameters
    ----------
    controller, points, channel, mode, distance, dt : as for :func:`channel_realization`
        See :func:`channel_realization`.

    Returns
    -------
    kp, ki, kd : ndarray, shape (N,)
        The gains at each of the ``N`` points broadcast from ``points``.

    Raises
    ------
    ValueError
        Where a memory state is neither an accumulator nor a one-tick delay, or where the
        channel has no loop at the operating point (the state machine's TURN holds ``v = 0``).

    Examples
    --------
    >>> kp, ki, kd = channel_gain_arrays("pp_seed", {"lookahead": [0.5, 2.0]}, "angular")
    >>> kp  # 2 / L_d
    array([4., 1.])
    """
    r = channel_realization(controller, points, channel, mode=mode, distance=distance, dt=dt)
    residue = r.c * r.b
    integrator = np.abs(r.a - 1.0) <= 1e-12
    delay = np.abs(r.a) <= 1e-12
    if np.any((residue != 0.0) & ~(integrator | delay)):
        raise ValueError(f"law {controller!r} has a memory state that is not of PID form")
    h = check_dt(dt)
    # Ki = r₁/dt as Cⱼ (Bⱼ/dt): the integrator's B is dt, so Bⱼ/dt is 1 exactly.
    ki = np.sum(np.where(integrator, r.c * (r.b / h), 0.0), axis=1)
    kp, kd = r.held, r.lagged + 0.0  # (-0.0 + 0.0 is +0.0)
    if mode == "turn" and np.all((kp == 0.0) & (ki == 0.0) & (kd == 0.0)):
        # A mode whose law ignores the channel's error (a zero gain is a point of a box).
        raise ValueError(
            f"channel {channel!r} has no loop in the state machine's TURN mode (v = 0: the "
            "distance is not fed back)"
        )
    return kp, ki, kd


def channel_gains(
    params: ControllerParams,
    channel: Channel,
    *,
    mode: Mode | None = None,
    distance: float | None = None,
) -> tuple[float, float, float]:
    """``(Kp, Ki, Kd)`` of the linear law one controller applies to one channel.

    Read off the Jacobians of the controller's CasADi law (:func:`channel_gain_arrays`).

    Parameters
    ----------
    params : ControllerParams
        ``PParams``, ``PIDParams``, ``PurePursuitParams`` or ``StateMachineParams``.
    channel : {"linear", "angular"}
        Which loop.
    mode : {"drive", "turn"}, optional
        State-machine mode (required for ``StateMachineParams``).
    distance : float, optional
        Pure pursuit with ``steering="curvature"``: the distance ``d <= L_d`` at which the
        heading gain ``Kp d / L_d`` is taken [m]; the edge ``L_d`` (the largest gain) when
        omitted.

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
    law = law_name(params)
    ctrl = _instance(law, DT)
    points = {n: getattr(params, n) for n in ctrl.gain_names}
    kp, ki, kd = channel_gain_arrays(law, points, channel, mode=mode, distance=distance)
    return float(kp[0]), float(ki[0]), float(kd[0])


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


def controller_tf(
    params: ControllerParams,
    channel: Channel,
    dt: float | None = None,
    *,
    mode: Mode | None = None,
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
    mode, distance : optional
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
    mode: Mode | None = None,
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
    mode, distance : optional
        See :func:`channel_gains`.

    Returns
    -------
    control.TransferFunction
        ``L(s)``, or ``L(z)`` with sample time ``dt``.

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
