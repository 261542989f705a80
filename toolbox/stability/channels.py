"""The decoupled channel loops under PID-form gains, over arrays of gains.

P, PID, pure pursuit and the state machine all put PID-form gains ``(Kp, Ki, Kd)`` on the
linear (``v → d``) and the angular (``ω → α``) channel. Here are their characteristic
polynomials (:func:`pid_characteristic`), the verdict point by point (:func:`pid_stable`), the
slowest mode (:func:`pid_measure`), and the unstable region of a gain box as an indicator for
:func:`~toolbox.stability.fraction.box_fraction`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.cache import cached
from toolbox.linear import (
    CHANNELS,
    Channel,
    channel_gain_arrays,
    closed_loop_polynomial,
    pid_polynomials,
    plant_polynomials,
)
from toolbox.model import Model, check_model, model_key
from toolbox.params import RobotParams, check_dt
from toolbox.stability.fraction import Indicator
from toolbox.stability.polynomials import hurwitz_stable, schur_stable, stability_measure

__all__ = [
    "pid_characteristic",
    "pid_measure",
    "pid_stable",
    "pid_unstable_indicator",
    "static_unstable_indicator",
]

Array = NDArray[np.float64]


def _plant(
    channel: Channel, robot: RobotParams, dt: float | None, model: Model
) -> tuple[Array, Array]:
    """The channel plant's polynomials, read-only, kept in :mod:`toolbox.cache`."""

    def build() -> tuple[Array, Array]:
        num, den = plant_polynomials(
            channel, robot.k_act, robot.beta_lin, robot.beta_ang, dt=dt, model=model
        )
        num.setflags(write=False)
        den.setflags(write=False)
        return num, den

    return cached(("plant_polynomials", channel, robot, dt, model_key(model)), build)


def pid_characteristic(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    integral: bool = True,
    model: Model | None = None,
) -> Array:
    """Characteristic polynomials of a channel's loop under PID-form gains.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together (P: ``ki = kd = 0``).
    dt : float, optional
        Sample time [s]: the discrete loop as implemented; continuous when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    integral : bool
        With the integrator; False gives the reduced loop of ``Ki = 0``.
    model : Model, optional
        The plant's dynamics (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    ndarray, shape (..., n + 1)
        ``den_C den_P + num_C num_P``, highest power first.

    Examples
    --------
    >>> pid_characteristic("linear", 0.8, 0.05, 0.15).round(6)  # s³ + (5.1 + 5 Kd) s² + ...
    array([1.  , 5.85, 4.  , 0.25])
    """
    robot = robot or RobotParams()
    h = None if dt is None else check_dt(dt)
    num_p, den_p = _plant(channel, robot, h, check_model(model, "pid_characteristic"))
    num_c, den_c = pid_polynomials(kp, ki, kd, dt=h, integral=integral)
    return closed_loop_polynomial(num_c, den_c, num_p, den_p)


def _leading_nonzero(c: Array) -> Array:
    """Drop leading coefficients that are exactly zero everywhere in the stack."""
    while c.shape[-1] > 1 and np.all(c[..., 0] == 0):
        c = c[..., 1:]
    return c


def pid_stable(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    model: Model | None = None,
) -> NDArray[np.bool_]:
    """Stability of a channel's loop, point by point; ``Ki = 0`` is the reduced loop.

    A zero integral gain removes the integrator from the controller; it is not a pole at the
    origin cancelled by a zero (which would read as marginally stable everywhere).

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    robot : RobotParams, optional
        Model parameters.
    model : Model, optional
        The plant's dynamics (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    ndarray of bool
        True where the closed loop is stable, shape of the broadcast gains.

    Examples
    --------
    >>> pid_stable("linear", [0.1, 0.8], [1.0, 0.0], [0.0, 0.15])  # Ki > Kp (k + β + k Kd)
    array([False,  True])
    """
    kp, ki, kd = np.broadcast_arrays(*(np.asarray(g, dtype=float) for g in (kp, ki, kd)))
    test = hurwitz_stable if dt is None else schur_stable
    m = check_model(model, "pid_stable")
    full = _leading_nonzero(pid_characteristic(channel, kp, ki, kd, dt=dt, robot=robot, model=m))
    reduced = _leading_nonzero(
        pid_characteristic(channel, kp, ki, kd, dt=dt, robot=robot, integral=False, model=m)
    )
    return np.asarray(np.where(ki == 0.0, test(reduced), test(full)))


def pid_measure(
    channel: Channel,
    kp: ArrayLike,
    ki: ArrayLike,
    kd: ArrayLike,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    parameters: ArrayLike | None = None,
    model: Model | None = None,
) -> Array:
    """Spectral abscissa [1/s] of a channel's loop (:func:`stability_measure`), ``Ki = 0`` reduced.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, ki, kd : array_like
        Gains, broadcast together.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    robot : RobotParams, optional
        Model parameters.
    parameters : array_like, shape (..., 3), optional
        Model parameters ``[k_act, β_lin, β_ang]`` per point instead of ``robot``'s.
    model : Model, optional
        The plant's dynamics (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    ndarray
        Negative where stable.

    Examples
    --------
    >>> round(float(pid_measure("angular", 2.5, 0.0, 0.0)), 4)  # s² + 5.1 s + 12.5
    -2.55
    """
    h = None if dt is None else check_dt(dt)
    robot = robot or RobotParams()
    m = check_model(model, "pid_measure")
    if parameters is None:
        num_p, den_p = _plant(channel, robot, h, m)
        kp, ki, kd = np.broadcast_arrays(*(np.asarray(g, dtype=float) for g in (kp, ki, kd)))
    else:
        pm = np.asarray(parameters, dtype=float)
        kp, ki, kd, k, bl, ba = np.broadcast_arrays(
            *(np.asarray(g, dtype=float) for g in (kp, ki, kd)), pm[..., 0], pm[..., 1], pm[..., 2]
        )
        num_p, den_p = plant_polynomials(channel, k, bl, ba, dt=h, model=m)
    out = np.zeros(kp.shape)
    for integral, sel in ((True, ki != 0.0), (False, ki == 0.0)):
        if not np.any(sel):
            continue
        num_c, den_c = pid_polynomials(kp[sel], ki[sel], kd[sel], dt=h, integral=integral)
        npl = num_p if num_p.ndim == 1 else num_p[sel]
        dpl = den_p if den_p.ndim == 1 else den_p[sel]
        poly = _leading_nonzero(closed_loop_polynomial(num_c, den_c, npl, dpl))
        out[sel] = stability_measure(poly, h)
    return out


def pid_unstable_indicator(
    channel: Channel, dt: float | None = None, robot: RobotParams | None = None
) -> Indicator:
    """The unstable region of a channel's PID gain box, as an indicator for ``box_fraction``.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop. The indicator reads the gains ``kp_lin``, ``ki_lin``, ``kd_lin`` (or
        ``kp_ang``, ``ki_ang``, ``kd_ang``) from the points it is given.
    dt : float, optional
        Sample time [s]: the discrete loop as implemented; continuous when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.

    Returns
    -------
    callable
        ``indicator({gain: array}) -> bool array``, True where :func:`pid_stable` is False
        (``Ki = 0`` is the reduced loop).

    Examples
    --------
    >>> unstable = pid_unstable_indicator("linear")
    >>> unstable({"kp_lin": np.array([0.1, 0.1]), "ki_lin": np.array([0.6, 0.4]),
    ...           "kd_lin": np.zeros(2)})  # unstable iff Ki > Kp (k + β) = 0.51
    array([ True, False])
    """
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {', '.join(CHANNELS)}, got {channel!r}")
    suffix = "lin" if channel == "linear" else "ang"

    def unstable(p: dict[str, Array]) -> NDArray[np.bool_]:
        return ~pid_stable(
            channel,
            p[f"kp_{suffix}"],
            p[f"ki_{suffix}"],
            p[f"kd_{suffix}"],
            dt=dt,
            robot=robot,
        )

    return unstable


#: Controllers whose channels carry static gains only (no integral, no derivative action).
_STATIC = ("p", "pp_seed", "pp_curvature")


def static_unstable_indicator(
    controller: str, dt: float | None = None, robot: RobotParams | None = None
) -> Indicator:
    """Where either decoupled channel is unstable, for a controller of static gains.

    P puts ``Kp_lin`` on the linear and ``Kp_ang`` on the angular channel. Pure pursuit inside
    the look-ahead distance puts ``Kp/2`` on the linear channel (SPEC (11)) and on the angular
    one ``2/L_d`` (seed steering, (10)) or ``Kp`` (curvature steering at the edge of the
    near-goal region, ``d = L_d``).

    Parameters
    ----------
    controller : {"p", "pp_seed", "pp_curvature"}
        Which controller. The indicator reads ``kp_lin`` and ``kp_ang`` (P) or ``lookahead``
        and ``kp`` (pure pursuit) from the points it is given.
    dt : float, optional
        Sample time [s]: the discrete loops as implemented; continuous when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.

    Returns
    -------
    callable
        ``indicator({gain: array}) -> bool array``, True where either channel is unstable.

    Examples
    --------
    >>> unstable = static_unstable_indicator("pp_seed")
    >>> unstable({"lookahead": np.array([0.5, -0.5]), "kp": np.array([0.6, 0.6])})
    array([False,  True])
    """
    if controller not in _STATIC:
        raise ValueError(f"controller must be one of {', '.join(_STATIC)}, got {controller!r}")

    def unstable(p: dict[str, Array]) -> NDArray[np.bool_]:
        # The channel gains are the Jacobians of the controller's own law at each point.
        gains = {k: v for k, v in p.items() if k in ("kp_lin", "kp_ang", "lookahead", "kp")}
        lin = channel_gain_arrays(controller, gains, "linear")[0]
        ang = channel_gain_arrays(controller, gains, "angular")[0]
        shape = np.broadcast_shapes(*(np.shape(v) for v in gains.values()))
        lin, ang = lin.reshape(shape), ang.reshape(shape)
        zero = np.zeros_like(lin)
        return ~(
            pid_stable("linear", lin, zero, zero, dt=dt, robot=robot)
            & pid_stable("angular", ang, zero, zero, dt=dt, robot=robot)
        )

    return unstable
