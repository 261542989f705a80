"""What the linear analysis predicts for the standard run, point by point in a gain box.

The decoupled channel loops (as implemented), the linear distance loop's overshoot and the
coupled approach equilibrium together give each gain point a class (:func:`predict`);
:func:`sample_gain_points` spreads points over the box and near the predicted boundaries.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.linear import approach_model
from toolbox.params import RobotParams, check_dt
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import _plant, pid_stable

__all__ = [
    "CLASSES",
    "VALIDATED",
    "Prediction",
    "predict",
    "sample_gain_points",
    "validation_box",
]

Array = NDArray[np.float64]

#: Validated controllers.
VALIDATED = ("p", "pid", "pp_seed", "pp_curvature", "sm")
#: Classes of a run and of a prediction.
CLASSES = ("converged", "overshooting", "oscillating", "diverged")


def validation_box(controller: str) -> dict[str, tuple[float, float]]:
    """The gain box a controller is validated over: SPEC's ranges from the parameter classes.

    The state machine has no SPEC gain range (its gains are fixed); it is validated over its
    one ranged parameter, the switching threshold ``tol``, from 0.05 rad (0 is excluded).

    Examples
    --------
    >>> validation_box("pp_seed")
    {'lookahead': (0.1, 2.0), 'kp': (0.1, 3.0)}
    """
    from toolbox.params import (
        PIDParams,
        PParams,
        PurePursuitParams,
        StateMachineParams,
        gain_box,
    )

    if controller == "p":
        return gain_box(PParams)
    if controller == "pid":
        return gain_box(PIDParams)
    if controller in ("pp_seed", "pp_curvature"):
        return gain_box(PurePursuitParams)
    if controller == "sm":
        lo, hi = gain_box(StateMachineParams, "tol")["tol"]
        return {"tol": (max(lo, 0.05), hi)}
    raise ValueError(f"controller must be one of {', '.join(VALIDATED)}, got {controller!r}")


def _linear_step_overshoot(
    kp: Array, ki: Array, kd: Array, d0: float, ticks: int, dt: float, robot: RobotParams
) -> Array:
    """How far the linear distance loop passes the goal after a step of ``d0`` [m].

    The loop exactly as implemented, without clamps: the PID of the code (derivative zero on
    the first tick, forward-Euler integral, no anti-windup) on the RK4-sampled plant, from
    rest. Unstable loops return ``inf``.
    """
    num_p, den_p = _plant("linear", robot, dt)
    b1, b0 = num_p[-2], num_p[-1]
    a1, a2 = den_p[1], den_p[2]
    n = kp.size
    y1 = np.zeros(n)  # y_{k-1}
    y2 = np.zeros(n)  # y_{k-2}
    u1 = np.zeros(n)
    u2 = np.zeros(n)
    integral = np.zeros(n)
    prev = np.full(n, d0)
    peak = np.zeros(n)
    with np.errstate(all="ignore"):
        for _ in range(ticks):
            y = -a1 * y1 - a2 * y2 + b1 * u1 + b0 * u2
            e = d0 - y
            u = kp * e + ki * integral + kd * (e - prev) / dt
            integral = integral + dt * e
            prev = e
            peak = np.maximum(peak, -e)
            y2, y1, u2, u1 = y1, y, u1, u
    return np.where(np.isfinite(peak), peak, np.inf)


@dataclass(frozen=True)
class Prediction:
    """The linear analysis' expectation for gain points of one controller.

    Attributes
    ----------
    cls : ndarray of str
        One of :data:`CLASSES` per point.
    stable : ndarray of bool
        Both decoupled channel loops stable as implemented (discrete, dt).
    linear_overshoot_m : ndarray
        How far the linear distance loop passes the goal after the standard step [m].
    approach_exists, approach_stable : ndarray of bool
        The coupled approach equilibrium (controllers with an approach law; True for PID).
    heading_eigenvalue : ndarray
        Largest real part of the approach Jacobian's eigenvalues [1/s] (0 where none).
    """

    cls: NDArray[np.str_]
    stable: NDArray[np.bool_]
    linear_overshoot_m: Array
    approach_exists: NDArray[np.bool_]
    approach_stable: NDArray[np.bool_]
    heading_eigenvalue: Array


def _channel_gain_arrays(
    controller: str, points: Mapping[str, Array]
) -> tuple[tuple[Array, Array, Array], tuple[Array, Array, Array]]:
    """PID-form gains ``(Kp, Ki, Kd)`` of the linear and angular channels per point."""
    from toolbox.params import StateMachineParams

    first = next(iter(points.values()))
    zero = np.zeros_like(first)
    if controller == "p":
        return (points["kp_lin"], zero, zero), (points["kp_ang"], zero, zero)
    if controller == "pid":
        return (
            (points["kp_lin"], points["ki_lin"], points["kd_lin"]),
            (points["kp_ang"], points["ki_ang"], points["kd_ang"]),
        )
    if controller in ("pp_seed", "pp_curvature"):
        lin = (points["kp"] / 2.0, zero, zero)  # (11) inside L_d
        if controller == "pp_seed":
            return lin, (2.0 / points["lookahead"], zero, zero)
        # Curvature steering at the edge of the near-goal region, d = L_d: gain Kp.
        return lin, (points["kp"], zero, zero)
    if controller == "sm":
        sm = StateMachineParams()
        return (zero + sm.k_drive_lin, zero, zero), (zero + sm.k_drive_ang, zero, zero)
    raise ValueError(f"controller must be one of {', '.join(VALIDATED)}, got {controller!r}")


def predict(
    controller: str,
    points: Mapping[str, ArrayLike],
    *,
    robot: RobotParams | None = None,
    dt: float = 0.02,
    d0: float = 3.0,
    tolerance: float | None = None,
    horizon: float = 60.0,
) -> Prediction:
    """What the linear analysis predicts for the standard run at each gain point.

    In order: ``diverged`` when a decoupled channel loop is unstable as implemented;
    ``overshooting`` when the linear distance loop passes the goal by more than ``tolerance``
    after the step of ``d0``; ``oscillating`` when the approach equilibrium exists but is
    unstable (the heading loop loses to the closing rate, so the robot cannot settle on the
    goal); ``converged`` otherwise.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        Which controller.
    points : mapping of str to array_like
        Gains by name (see :func:`validation_box`), broadcast together.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float
        Sample time [s].
    d0 : float
        Initial distance [m].
    tolerance : float, optional
        Overshoot that counts [m]; SPEC's goal tolerance when omitted.
    horizon : float
        Length of the linear step response [s].

    Returns
    -------
    Prediction

    Examples
    --------
    >>> predict("p", {"kp_lin": [0.8, 4.0, 0.8], "kp_ang": [2.5, 2.5, 0.6]}).cls
    array(['converged', 'overshooting', 'oscillating'], dtype='<U12')
    """
    robot = robot or RobotParams()
    eps = robot.goal_tolerance if tolerance is None else float(tolerance)
    h = check_dt(dt)
    cols = {k: np.asarray(v, dtype=float) for k, v in points.items()}
    arrays = np.broadcast_arrays(*cols.values())
    cols = {k: a.reshape(-1) for k, a in zip(cols, arrays, strict=True)}
    lin, ang = _channel_gain_arrays(controller, cols)
    stable = pid_stable("linear", *lin, dt=h, robot=robot) & pid_stable(
        "angular", *ang, dt=h, robot=robot
    )
    over = _linear_step_overshoot(*lin, d0, round(horizon / h), h, robot)
    n = over.size
    exists = np.ones(n, dtype=bool)
    ok = np.ones(n, dtype=bool)
    lam = np.zeros(n)
    if controller != "pid":
        if controller == "sm":
            from toolbox.params import StateMachineParams

            sm = StateMachineParams()
            law, gains = "sm_drive", {"k_drive_lin": sm.k_drive_lin, "k_drive_ang": sm.k_drive_ang}
            res = approach_equilibrium(law, gains, robot)
            exists = np.broadcast_to(res.exists, (n,)).copy()
            ok = np.broadcast_to(res.stable, (n,)).copy()
            lam = np.broadcast_to(np.max(res.eigenvalues.real, axis=-1), (n,)).copy()
        else:
            law = "p" if controller == "p" else controller
            names = approach_model(law).gain_names
            res = approach_equilibrium(law, {k: cols[k] for k in names}, robot)
            exists, ok = res.exists, res.stable
            lam = np.max(res.eigenvalues.real, axis=-1)
    cls = np.where(
        ~stable,
        "diverged",
        np.where(over > eps, "overshooting", np.where(exists & ~ok, "oscillating", "converged")),
    ).astype("<U12")
    return Prediction(cls, stable, over, exists, exists & ok, lam)


def sample_gain_points(
    controller: str,
    n_spread: int,
    n_boundary: int,
    rng: np.random.Generator,
    *,
    candidates: int = 4096,
    step: float = 0.025,
    robot: RobotParams | None = None,
) -> tuple[dict[str, Array], NDArray[np.bool_]]:
    """Gain points spread over the box and concentrated near the predicted boundaries.

    ``n_spread`` points of a scrambled Sobol sequence cover the box; ``n_boundary`` more are
    drawn from Sobol candidates whose predicted class changes within ``step`` of the box's
    range along some axis (a boundary of :func:`predict` passes nearby).

    Parameters
    ----------
    controller : str
        See :func:`predict`.
    n_spread, n_boundary : int
        Numbers of points.
    rng : numpy.random.Generator
        Scrambling and selection.
    candidates : int
        Candidates searched for boundary points.
    step : float
        Neighbourhood, as a share of each axis' range.
    robot : RobotParams, optional
        Model parameters.

    Returns
    -------
    points : dict of str to ndarray, shape (n_spread + n_boundary,)
    near_boundary : ndarray of bool
        Which points were chosen near a boundary.

    Examples
    --------
    >>> pts, near = sample_gain_points("p", 8, 8, np.random.default_rng(0))
    >>> len(pts["kp_lin"]), int(near.sum())
    (16, 8)
    """
    from scipy.stats import qmc

    box = validation_box(controller)
    names = list(box)
    lo = np.array([box[k][0] for k in names])
    hi = np.array([box[k][1] for k in names])
    sobol = qmc.Sobol(len(names), scramble=True, rng=rng)
    spread = lo + sobol.random(n_spread) * (hi - lo)
    cand = lo + sobol.random(candidates) * (hi - lo)
    near = np.zeros(candidates, dtype=bool)
    if n_boundary:
        base = predict(controller, dict(zip(names, cand.T, strict=True)), robot=robot).cls
        for j in range(len(names)):
            for sign in (-1.0, 1.0):
                moved = cand.copy()
                moved[:, j] = np.clip(moved[:, j] + sign * step * (hi[j] - lo[j]), lo[j], hi[j])
                other = predict(controller, dict(zip(names, moved.T, strict=True)), robot=robot)
                near |= other.cls != base
    pool = np.flatnonzero(near)
    take = rng.permutation(pool)[:n_boundary] if pool.size else np.zeros(0, dtype=int)
    pts = np.concatenate([spread, cand[take]])
    flags = np.concatenate([np.zeros(n_spread, dtype=bool), np.ones(take.size, dtype=bool)])
    return {k: pts[:, i] for i, k in enumerate(names)}, flags
