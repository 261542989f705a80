"""What the linear analysis predicts for the standard run, point by point in a gain box.

The decoupled channel loops (as implemented), the linear distance loop's overshoot and the
coupled approach equilibrium together give each gain point a class (:func:`predict`);
:func:`sample_gain_points` spreads points over the box and near the predicted boundaries.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.controllers import analysed_law, analysed_laws
from toolbox.linear import (
    channel_gain_arrays,
    channel_realization,
    channel_state_space,
)
from toolbox.params import DT, RobotParams, check_dt
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_stable

__all__ = [
    "CLASSES",
    "VALIDATED",
    "Prediction",
    "predict",
    "sample_gain_points",
    "validation_box",
]

Array = NDArray[np.float64]


class _Validated(Sequence[str]):
    """The validated laws: every analysed law of the registry, read on every access."""

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> Sequence[str]: ...
    def __getitem__(self, i: int | slice) -> str | Sequence[str]:
        return tuple(analysed_laws())[i]

    def __len__(self) -> int:
        return len(analysed_laws())

    def __repr__(self) -> str:
        return repr(tuple(self))


#: Validated controllers: every law of :func:`toolbox.controllers.analysed_laws` (the
#: registry's CasADi laws, each variant apart), read from the registry on every access.
VALIDATED: Sequence[str] = _Validated()
#: Classes of a run and of a prediction.
CLASSES = ("converged", "overshooting", "oscillating", "diverged")


def validation_box(controller: str) -> dict[str, tuple[float, float]]:
    """The gain box a controller is validated over: SPEC's ranges from the parameter classes.

    As the controller's class declares it (``validation_box``): SPEC's ranges of its
    parameter class unless it says otherwise. The state machine has no SPEC gain range (its
    gains are fixed); it is validated over its one ranged parameter, the switching threshold
    ``tol``, from 0.05 rad (0 is excluded).

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        Which controller (:data:`VALIDATED`).

    Returns
    -------
    dict of str to (float, float)
        Each gain's range ``(low, high)``.

    Examples
    --------
    >>> validation_box("pp_seed")
    {'lookahead': (0.1, 2.0), 'kp': (0.1, 3.0)}
    """
    return analysed_law(controller).cls.validation_box()


def _linear_step_overshoot(
    controller: str,
    points: Mapping[str, Array],
    d0: float,
    ticks: int,
    dt: float,
    robot: RobotParams,
) -> Array:
    """How far the linear distance loop passes the goal after a step of ``d0`` [m].

    The loop of the Jacobians, without clamps: the law's linear channel read off its CasADi
    Function (the first tick from the memory of ``init``, when the PID has no derivative, then
    a running loop; no anti-windup: the integrator's Jacobian is 1) on the reduced RK4-step
    plant of :func:`toolbox.linear.channel_state_space`, from rest. Unstable loops return
    ``inf``.
    """
    mode = analysed_law(controller).mode
    first = channel_realization(controller, points, "linear", mode=mode, dt=dt, first=True)
    run = channel_realization(controller, points, "linear", mode=mode, dt=dt)
    plant = channel_state_space("linear", robot, dt)
    a_p, b_p, c_p = (np.asarray(m, dtype=float) for m in (plant.A, plant.B, plant.C))
    n = run.d.size
    xi = np.zeros((n, a_p.shape[0]))  # plant state from rest
    memory = np.zeros_like(run.c)  # the memory of init, in the linear channel
    peak = np.zeros(n)
    law = first
    with np.errstate(all="ignore"):
        for _ in range(ticks):
            e = d0 - xi @ c_p[0]
            u = law.d * e + np.sum(law.c * memory, axis=1)
            memory = law.a * memory + law.b * e[:, None]
            xi = xi @ a_p.T + u[:, None] * b_p[:, 0]
            peak = np.maximum(peak, -e)
            law = run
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
    """PID-form gains ``(Kp, Ki, Kd)`` of the linear and angular channels per point.

    Read off the Jacobians of the controller's law (:func:`toolbox.linear.channel_gain_arrays`);
    pure pursuit with curvature steering at the edge of the near-goal region, ``d = L_d``
    (gain ``Kp``), the state machine in DRIVE.
    """
    mode = analysed_law(controller).mode
    lin = channel_gain_arrays(controller, points, "linear", mode=mode)
    ang = channel_gain_arrays(controller, points, "angular", mode=mode)
    return lin, ang


def predict(
    controller: str,
    points: Mapping[str, ArrayLike],
    *,
    robot: RobotParams | None = None,
    dt: float = DT,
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
        The predicted class of each point and the quantities behind it.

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
    over = _linear_step_overshoot(controller, cols, d0, round(horizon / h), h, robot)
    n = over.size
    exists = np.ones(n, dtype=bool)
    ok = np.ones(n, dtype=bool)
    lam = np.zeros(n)
    law = analysed_law(controller)
    if law.approach is not None and law.approach_name is not None:
        # The approach law's gains at the points, or at SPEC's defaults where the box does
        # not vary them (the state machine's DRIVE gains).
        defaults = law.params()
        gains = {k: cols[k] if k in cols else getattr(defaults, k) for k in law.approach.gains}
        res = approach_equilibrium(law.approach_name, gains, robot)
        exists = np.broadcast_to(res.exists, (n,)).copy()
        ok = np.broadcast_to(res.stable, (n,)).copy()
        lam = np.broadcast_to(np.max(res.eigenvalues.real, axis=-1), (n,)).copy()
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
        Gain values by name.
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
