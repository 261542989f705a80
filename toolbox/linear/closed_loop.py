"""The as-implemented loop as the Jacobian of the one-tick map the simulator runs.

The simulator's fused tick (:mod:`toolbox.simulate`) is one CasADi Function: the controller's
law, SPEC §2's clamp and the RK4 step, ``(x, memory) -> (x⁺, memory⁺)`` for a target and
gains. Its Jacobian at a channel's operating point is the discrete closed loop of that channel,
exactly as the code runs it: the other channel is held open by a zero limit in the clamp (its
derivative there is zero), and the states kept are the cycle through the channel's error
(``x`` and ``v`` with the linear memory, or ``θ`` and ``ω`` with the angular one). Its
eigenvalues are the closed-loop poles that the transfer-function analysis finds as the roots
of ``1 + C(z) P(z)``, where ``C`` and ``P`` were read off the law and the model separately;
:func:`tick_poles` makes that comparison possible.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.cache import cached
from toolbox.geometry import State
from toolbox.linear.controllers import Mode, _gain_matrix, _instance, _operating_point
from toolbox.linear.plants import Channel, _check_channel
from toolbox.model import Model, check_model, model_key
from toolbox.params import DT, RobotParams, check_dt

__all__ = ["tick_jacobian", "tick_poles"]

Array = NDArray[np.float64]


def _tick_jacobian_function(law: str, dt: float, model: Model) -> ca.Function:
    """``(x, target, memory, gains, limits, p) -> (memory⁺, ∂(x⁺, m⁺)/∂(x, m))``."""
    ctrl = _instance(law, dt)

    def build() -> ca.Function:
        from toolbox.simulate.tick import _tick_functions

        tick = _tick_functions(ctrl, dt, True, "vm", model).function("fused")
        x, t = ca.SX.sym("x", 5), ca.SX.sym("t", 2)
        m, g = ca.SX.sym("m", ctrl.memory_size), ca.SX.sym("g", len(ctrl.gain_names))
        limits, p = ca.SX.sym("limits", 2), ca.SX.sym("p", 3)
        out = tick(x=x, target=t, memory=m, gains=g, limits=limits, p=p, goal=t)
        nxt = ca.vertcat(out["x_next"], out["memory_next"])
        z = ca.vertcat(x, m)
        return ca.Function(
            f"tick_jac_{law}",
            [x, t, m, g, limits, p],
            [ca.densify(out["memory_next"]), ca.densify(ca.jacobian(nxt, z))],
        )

    return cached(("tick_jacobian", *ctrl.law_key, model_key(model)), build)


def _cycle(pattern: NDArray[np.bool_], start: int) -> list[int]:
    """States on a cycle through ``start`` in the dependency graph ``pattern[i, j]: j -> i``."""

    def closure(adjacency: NDArray[np.bool_]) -> set[int]:
        seen, frontier = {start}, [start]
        while frontier:
            j = frontier.pop()
            for i in np.flatnonzero(adjacency[:, j]).tolist():
                if i not in seen:
                    seen.add(i)
                    frontier.append(i)
        return seen

    return sorted(closure(pattern) & closure(pattern.T))


def tick_jacobian(
    controller: str,
    points: Mapping[str, ArrayLike],
    channel: Channel,
    *,
    robot: RobotParams | None = None,
    dt: float = DT,
    mode: Mode | None = None,
    distance: float | None = None,
    model: Model | None = None,
) -> tuple[Array, list[list[int]]]:
    """The Jacobian of the simulator's one-tick map at a channel's operating point.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        The law (:data:`toolbox.linear.LAWS`).
    points : mapping of str to array_like
        Gains by name, broadcast together; SPEC's defaults for the others.
    channel : {"linear", "angular"}
        Which loop; the other is held open by a zero clamp limit.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float
        Tick [s].
    mode, distance
        As for :func:`toolbox.linear.channel_realization`.
    model : Model, optional
        The dynamics the tick steps (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    jacobian : ndarray, shape (N, 5 + m, 5 + m)
        ``∂(x⁺, memory⁺)/∂(x, memory)`` per point.
    keep : list of list of int
        Per point, the states on the cycle through the channel's error (``x`` or ``θ``).
    """
    ch = _check_channel(channel)
    checked = check_model(model, "tick_jacobian")
    h = check_dt(dt)
    robot = robot or RobotParams()
    ctrl = _instance(controller, h)
    g = _gain_matrix(ctrl, points)
    n, m = g.shape[0], ctrl.memory_size
    x, target = _operating_point(controller, ctrl, g, mode, distance)
    limits = np.array([math.inf, 0.0] if ch == "linear" else [0.0, math.inf])
    fn = _tick_jacobian_function(controller, h, checked).map(n)
    memory = np.tile(ctrl.pack(ctrl.init(1), 1), (n, 1))
    lim = np.tile(limits[:, None], (1, n))
    p = np.tile(np.asarray(robot.model_parameters, dtype=float)[:, None], (1, n))
    memory = np.asarray(fn(x.T, target.T, memory.T, g.T, lim, p)[0]).reshape(m, n).T
    jac = np.asarray(fn(x.T, target.T, memory.T, g.T, lim, p)[1])
    size = 5 + m
    jac = jac.reshape(size, n, size).transpose(1, 0, 2)
    start = int(State.X if ch == "linear" else State.THETA)
    keep = [_cycle(jac[i] != 0.0, start) for i in range(n)]
    return jac, keep


def tick_poles(
    controller: str,
    points: Mapping[str, ArrayLike],
    channel: Channel,
    **kwargs: object,
) -> list[NDArray[np.complex128]]:
    """Closed-loop poles of a channel: eigenvalues of the one-tick map's Jacobian, per point.

    Parameters
    ----------
    controller, points, channel, **kwargs
        As for :func:`tick_jacobian`.

    Returns
    -------
    list of ndarray of complex
        The eigenvalues of the Jacobian reduced to the channel's cycle, sorted.

    Examples
    --------
    >>> from toolbox.params import PParams
    >>> poles = tick_poles("p", {"kp_ang": 2.5}, "angular")[0]
    >>> bool(np.all(np.abs(poles) < 1.0))
    True
    """
    jac, keep = tick_jacobian(controller, points, channel, **kwargs)  # type: ignore[arg-type]
    out = []
    for j, k in zip(jac, keep, strict=True):
        eig = np.linalg.eigvals(j[np.ix_(k, k)])
        out.append(np.sort_complex(eig))
    return out
