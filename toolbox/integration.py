"""Open-loop rollouts and the measured accuracy of the integrators (SPEC §1).

SPEC asks for the global error of RK4 and Euler to be measured, not quoted. Two references:
the exact circular arc of a robot in steady state (constant ``v`` and ``ω``), and SciPy's
DOP853 at tight tolerances for a transient from rest.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from toolbox.model import Model, default_model, euler, rk4
from toolbox.params import DT, RobotParams

__all__ = ["arc_solution", "integrator_errors", "measured_order", "rollout", "steady_input"]


def rollout(
    step: ca.Function, x0: ArrayLike, u: ArrayLike, p: ArrayLike, n_steps: int
) -> NDArray[np.float64]:
    """States after each of ``n_steps`` steps at a constant input, via ``step.mapaccum``.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, p) -> x_next``.
    x0 : array_like, shape (5,)
        Initial state.
    u : array_like, shape (2,)
        Input, held for the whole rollout.
    p : array_like, shape (3,)
        Model parameters.
    n_steps : int
        Number of steps.

    Returns
    -------
    ndarray, shape (n_steps + 1, 5)
        ``x0`` and the states after each step.

    Examples
    --------
    >>> model = default_model()
    >>> xs = rollout(rk4(model, 0.1), [0, 0, 0, 0, 0], [0, 1.0], [5.0, 0.1, 0.1], 3)
    >>> xs.shape
    (4, 5)
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    acc = step.mapaccum(int(n_steps))
    x0 = np.asarray(x0, dtype=float)
    xs = np.asarray(acc(x0, np.asarray(u, dtype=float), np.asarray(p, dtype=float))).T
    return np.vstack([x0, xs])


def arc_solution(
    v: float, omega: float, t: ArrayLike, pose0: ArrayLike = (0.0, 0.0, 0.0)
) -> NDArray[np.float64]:
    """Exact pose on a circular arc at constant speeds, shape ``t.shape + (3,)``.

    ``θ = θ0 + ω t``, ``x = x0 + v/ω (sin θ - sin θ0)``, ``y = y0 - v/ω (cos θ - cos θ0)``
    (a straight line for ``ω = 0``).

    Parameters
    ----------
    v : float
        Speed [m/s].
    omega : float
        Turn rate [rad/s]; 0 for a straight line.
    t : array_like
        Times since the start of the arc [s], any shape.
    pose0 : array_like, shape (3,)
        Initial pose ``[x0, y0, θ0]`` [m, m, rad].

    Returns
    -------
    ndarray, shape t.shape + (3,)
        Poses ``[x, y, θ]`` at each time [m, m, rad]; ``θ`` is not wrapped.

    Examples
    --------
    >>> arc_solution(1.0, np.pi / 2, [1.0]).round(6)
    array([[0.63662 , 0.63662 , 1.570796]])
    """
    t = np.asarray(t, dtype=float)
    x0, y0, th0 = (float(c) for c in np.asarray(pose0, dtype=float))
    th = th0 + omega * t
    if omega == 0:
        return np.stack([x0 + v * t * np.cos(th0), y0 + v * t * np.sin(th0), th], axis=-1)
    r = v / omega
    return np.stack(
        [x0 + r * (np.sin(th) - np.sin(th0)), y0 - r * (np.cos(th) - np.cos(th0)), th], axis=-1
    )


def _arc_error(
    model: Model,
    method: str,
    dt: float,
    v: float,
    omega: float,
    duration: float,
    robot: RobotParams,
) -> float:
    n = round(duration / dt)
    u = steady_input(model, v, omega, robot)
    step = rk4(model, dt) if method == "rk4" else euler(model, dt)
    xs = rollout(step, [0.0, 0.0, 0.0, v, omega], u, robot.model_parameters, n)
    exact = arc_solution(v, omega, n * dt)
    return float(np.hypot(*(xs[-1, :2] - exact[:2])))


def steady_input(model: Model, v: float, omega: float, robot: RobotParams) -> NDArray[np.float64]:
    """The command that holds the speeds ``(v, ω)`` constant, solved from the model.

    The speed rows of ``f`` are affine in ``u``, so one Newton step from ``u = 0`` on
    ``f_v(x, u, p) = 0`` is exact; for SPEC (4)-(5) it gives ``v_cmd = v (k_act + β) / k_act``.

    Parameters
    ----------
    model : Model
        From :func:`~toolbox.model.build_model`.
    v : float
        Speed to hold [m/s].
    omega : float
        Turn rate to hold [rad/s].
    robot : RobotParams
        Supplies the model parameters.

    Returns
    -------
    ndarray, shape (2,)
        ``[v_cmd, omega_cmd]`` [m/s, rad/s], unclamped.

    Examples
    --------
    >>> steady_input(default_model(), 0.5, 0.0, RobotParams()).tolist()
    [0.51, 0.0]
    """
    x = np.array([0.0, 0.0, 0.0, v, omega])
    rows = [model.state_names.index("v"), model.state_names.index("omega")]
    speeds = ca.Function("speeds", [model.x, model.u, model.p], [model.xdot[rows]])
    jac = ca.Function(
        "speeds_u", [model.x, model.u, model.p], [ca.jacobian(model.xdot[rows], model.u)]
    )
    p = robot.model_parameters
    u0 = np.zeros(len(model.input_names))
    residual = np.asarray(speeds(x, u0, p)).ravel()
    return np.asarray(u0 - np.linalg.solve(np.asarray(jac(x, u0, p)), residual))


def measured_order(dts: ArrayLike, errors: ArrayLike) -> float:
    """Slope of ``log(error)`` against ``log(dt)``: the global order of a method.

    Parameters
    ----------
    dts : array_like, shape (k,)
        Steps [s], k >= 2, all > 0.
    errors : array_like, shape (k,)
        Global error at each step (any unit, the same for all), all > 0.

    Returns
    -------
    float
        The least-squares slope [-]: about 4 for RK4, 1 for Euler.

    Examples
    --------
    >>> measured_order([0.1, 0.05], [1e-4, 6.25e-6])
    4.0
    """
    slope = np.polyfit(np.log(np.asarray(dts, float)), np.log(np.asarray(errors, float)), 1)[0]
    return float(slope)


def integrator_errors(
    robot: RobotParams | None = None,
    v: float = 0.8,
    omega: float = 1.5,
    duration: float = 10.0,
    dts: tuple[float, ...] = (4 * DT, 2 * DT, DT),
) -> dict[str, Any]:
    """Measured global errors of RK4 and Euler at dt = 0.02 s, and their orders.

    Parameters
    ----------
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    v, omega : float
        Speeds of the steady-state arc [m/s, rad/s].
    duration : float
        Length of the arc and of the transient [s].
    dts : tuple of float
        Steps over which the order is fitted [s]; must contain 0.02.

    Returns
    -------
    dict
        ``rk4`` and ``euler``: ``arc_error_m`` (position error at the end of the arc, dt =
        0.02), ``order`` (fitted over ``dts``), ``transient_error_m`` (from rest after a step of
        the commands, against DOP853 at rtol 1e-12); ``euler_over_rk4_arc`` and
        ``euler_over_rk4_transient``; the settings.
    """
    robot = robot or RobotParams()
    model = default_model()
    out: dict[str, Any] = {
        "arc": {"v": v, "omega": omega, "duration_s": duration, "dts": list(dts)},
        "transient": {"duration_s": duration, "v_cmd": 1.0, "omega_cmd": 1.0},
    }
    p = robot.model_parameters
    u = np.array([1.0, 1.0])
    n = round(duration / DT)

    def rhs(_t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(model.f(x, u, p)).ravel()

    ref = solve_ivp(rhs, (0.0, n * DT), np.zeros(5), method="DOP853", rtol=1e-12, atol=1e-12)
    for method in ("rk4", "euler"):
        errs = [_arc_error(model, method, dt, v, omega, duration, robot) for dt in dts]
        step = rk4(model, DT) if method == "rk4" else euler(model, DT)
        xs = rollout(step, np.zeros(5), u, p, n)
        out[method] = {
            "arc_error_m": errs[list(dts).index(DT)],
            "arc_errors_m": errs,
            "order": measured_order(dts, errs),
            "transient_error_m": float(np.hypot(*(xs[-1, :2] - ref.y[:2, -1]))),
        }
    out["euler_over_rk4_arc"] = out["euler"]["arc_error_m"] / out["rk4"]["arc_error_m"]
    out["euler_over_rk4_transient"] = (
        out["euler"]["transient_error_m"] / out["rk4"]["transient_error_m"]
    )
    return out
