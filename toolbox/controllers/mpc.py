"""Linear time-varying model-predictive tracking of a path or a goal, with OSQP (SPEC §6).

Each tick, for each robot:

1. **Reference.** ``N`` points ahead, spaced by ``v_ref dt`` with ``v_ref = v_nom / (1 + c_κ κ)``
   along a path (from the robot's projection on it, searched forward from the last one), or
   along the straight line to the goal and stopping there. Each point has the heading of the
   path's tangent there, or of the line.
2. **Linearisation.** The plan of the last tick, shifted by one tick, is the input sequence
   ``Ū``. The model's RK4 step rolled out from the measured state over ``Ū`` gives ``X̄``.
   CasADi's Jacobian of that rollout, ``S = ∂X/∂U``, is the chain of the step's Jacobians
   ``A_k``, ``B_k`` along ``(X̄, Ū)``, so ``X ≈ X̄ + S (U - Ū)``.
3. **QP in the inputs** ``U`` (``2N`` unknowns), with the clamp's box as its only constraints::

       min  Σ_k w_p |p_k - r_k|² + w_θ (θ_k - θ_ref,k)² + w_Δ |u_k - u_{k-1}|² + w_u |u_k - ū_k|²

   ``u_{-1}`` is the command applied last tick. The last term is a proximal term to the plan
   the model was linearised along (decision: not ``|u_k|²``, which would pull a robot that
   tracks its reference exactly off it). It keeps the QP strictly convex and the plan near
   the linearisation. There is one OSQP problem per robot, set up
   once with a fixed dense pattern; each tick it is updated (``P``, ``q``), warm-started, and
   solved at ``eps = 1e-6`` (OSQP's default 1e-3 is loose for a tracker), through
   :class:`toolbox.warm_qp.WarmQP` as the safety filter's problems are. The status is
   compared by name and every solution is post-checked against the box.
4. **Fallback** on any failure: the previous plan shifted by one tick, at most ``N`` times
   running, then the stop.

The plan is the controller's memory: the planned commands, and the predicted positions for
:mod:`toolbox.plotting.animation`. A batch of MPC robots therefore runs and logs like any
other controller.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from toolbox.cache import cached
from toolbox.controllers.base import batch_gains, check_batch
from toolbox.geometry import check_robots
from toolbox.model import MappedFunction, Model, check_model, model_key, rk4
from toolbox.params import DT, MPCParams, RobotParams, check_dt
from toolbox.warm_qp import WarmQP

__all__ = ["MPC_STATUSES", "MPCController", "MPCMemory"]

#: Status of each tick's plan: a solved QP, the previous plan shifted, or the stop.
MPC_STATUSES = ("solved", "fallback", "stop")
_SOLVED, _FALLBACK, _STOP = range(len(MPC_STATUSES))

Array = NDArray[np.float64]


@dataclass
class _Workspace:
    """Per-robot OSQP problems, built on first use (not per-tick data: not logged)."""

    problems: dict[int, Any] = field(default_factory=dict)


class MPCMemory(NamedTuple):
    """What the MPC remembers between ticks (every array has a leading robot axis).

    Attributes
    ----------
    plan_v, plan_omega : ndarray, shape (n, N)
        The planned commands [m/s, rad/s]; the first was applied.
    plan_x, plan_y : ndarray, shape (n, N)
        The positions the plan predicts, ``k = 1 .. N`` ticks ahead [m].
    progress : ndarray, shape (n,)
        Arc length along the path of the robot's projection [m] (0 for a goal).
    fails : ndarray of int, shape (n,)
        Consecutive ticks on the fallback.
    status : ndarray of int8, shape (n,)
        Index into :data:`MPC_STATUSES`.
    solve_time : ndarray, shape (n,)
        Wall time of this tick's OSQP update and solve [s].
    workspace : _Workspace
        The OSQP problems.
    """

    plan_v: Array
    plan_omega: Array
    plan_x: Array
    plan_y: Array
    progress: Array
    fails: NDArray[np.int_]
    status: NDArray[np.int8]
    solve_time: Array
    workspace: _Workspace

    def unlogged(self) -> tuple[str, ...]:
        """The fields that are not per-tick data.

        Returns
        -------
        tuple of str
            Field names the simulator does not log per tick.
        """
        return ("workspace",)


class _Path:
    """A polyline with its arc length, tangent headings and curvature at the vertices."""

    def __init__(self, points: Array) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
            raise ValueError(f"path must be finite (k >= 2, 2) waypoints [m], got {pts.shape}")
        seg = np.diff(pts, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        keep = np.concatenate([[True], length > 1e-12])
        pts = pts[keep]
        seg = np.diff(pts, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        self.points = pts
        self.s = np.concatenate([[0.0], np.cumsum(length)])
        self.heading = np.arctan2(seg[:, 1], seg[:, 0])
        # Curvature at each vertex: the turn between its segments over their mean length.
        turn = np.diff(np.unwrap(self.heading))
        kappa = np.zeros(pts.shape[0])
        kappa[1:-1] = np.abs(turn) / (0.5 * (length[:-1] + length[1:]))
        self.kappa = kappa
        # Python floats for the scalar look-up of the reference's speed profile.
        self._s_list, self._kappa_list = self.s.tolist(), kappa.tolist()

    @property
    def total(self) -> float:
        """Arc length of the whole path [m]."""
        return float(self.s[-1])

    def project(self, xy: Array, s_prev: float, back: float = 0.3, ahead: float = 1.5) -> float:
        """Arc length of the nearest point to ``xy`` on the path within a window of ``s_prev``."""
        lo = max(int(np.searchsorted(self.s, s_prev - back, side="right")) - 1, 0)
        hi = min(
            int(np.searchsorted(self.s, s_prev + ahead, side="left")), self.points.shape[0] - 1
        )
        a, b = self.points[lo:hi], self.points[lo + 1 : hi + 1]
        if a.shape[0] == 0:
            return float(min(max(s_prev, 0.0), self.total))
        ab = b - a
        t = np.clip(np.sum((xy - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
        foot = a + t[:, None] * ab
        j = int(np.argmin(np.sum((foot - xy) ** 2, axis=1)))
        return float(self.s[lo + j] + t[j] * (self.s[lo + j + 1] - self.s[lo + j]))

    def kappa_at(self, s: float) -> float:
        """Curvature at one arc length, as :meth:`at` computes it, without array overhead."""
        s = min(max(s, 0.0), self.total)
        i = min(max(bisect.bisect_right(self._s_list, s) - 1, 0), self.heading.size - 1)
        s0, s1 = self._s_list[i], self._s_list[i + 1]
        t = (s - s0) / (s1 - s0)
        return self._kappa_list[i] * (1.0 - t) + self._kappa_list[i + 1] * t

    def at(self, s: Array) -> tuple[Array, Array, Array]:
        """Points, tangent headings and curvature at arc lengths ``s`` (clipped to the path)."""
        s = np.clip(s, 0.0, self.total)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.heading.size - 1)
        t = (s - self.s[i]) / (self.s[i + 1] - self.s[i])
        xy = self.points[i] + t[:, None] * (self.points[i + 1] - self.points[i])
        kappa = self.kappa[i] * (1.0 - t) + self.kappa[i + 1] * t
        return xy, self.heading[i], kappa


def _prediction(horizon: int, dt: float, model: Model) -> ca.Function:
    """``(x0[5], U[2N], p[3]) -> (X[5N], S[5N x 2N])``: the RK4 rollout and its Jacobian."""

    def build() -> ca.Function:
        step = rk4(model, dt)
        x0, u, p = ca.SX.sym("x0", 5), ca.SX.sym("U", 2 * horizon), ca.SX.sym("p", 3)
        x, states = x0, []
        for k in range(horizon):
            x = step(x, u[2 * k : 2 * k + 2], p)
            states.append(x)
        big = ca.vertcat(*states)
        return ca.Function(
            f"mpc_prediction_{horizon}",
            [x0, u, p],
            [big, ca.densify(ca.reshape(ca.jacobian(big, u), -1, 1))],
        )

    return cached(("mpc_prediction", horizon, dt, model_key(model)), build)


class MPCController:
    """Linear time-varying MPC with OSQP, tracking a path or driving to a goal (SPEC §6).

    Parameters
    ----------
    params : MPCParams or sequence of MPCParams, optional
        Horizon, reference speed and weights, shared or one set per robot (one horizon for the
        whole batch); SPEC defaults when omitted.
    dt : float
        Tick [s].
    robot : RobotParams, optional
        The model's parameters and the clamp's box the plan respects; SPEC defaults.
    path : array_like, shape (k, 2), optional
        The path to track [m]. Without one the MPC drives to the target it is handed (the
        goal), and :func:`toolbox.simulate.simulate` hands a path run's path to it through
        :meth:`with_path`: ``make_controller("mpc")`` on a scenario with a path tracks that
        path with its speed profile, as ``MPCController(path=scenario.path)`` does. A path
        given here is the one tracked, whatever the scenario's.
    model : Model, optional
        The prediction model, rolled out by RK4 at ``dt`` (a user's model of the same state
        and input layout, the parameters from ``robot``); SPEC's
        :func:`toolbox.model.build_model` when omitted.

    Examples
    --------
    >>> mpc = MPCController()
    >>> cmd, mem = mpc.step(np.zeros((1, 5)), np.array([[1.0, 0.0]]), mpc.init(1))
    >>> bool(cmd[0, 0] > 0), MPC_STATUSES[int(mem.status[0])]
    (True, 'solved')
    """

    name = "mpc"
    #: Budget (:mod:`toolbox.budget`): measured 2 ms per robot and tick on 2 shared cores,
    #: and 150-230 KiB per robot (its OSQP problem), rounded up.
    tick_seconds = 3e-3
    robot_bytes = 256 * 1024

    def __init__(
        self,
        params: MPCParams | Sequence[MPCParams] | None = None,
        dt: float = DT,
        *,
        robot: RobotParams | None = None,
        path: Array | None = None,
        model: Model | None = None,
    ) -> None:
        self.model = check_model(model, "MPCController")
        if robot is not None and not isinstance(robot, RobotParams):
            raise ValueError(f"robot must be a RobotParams, got {type(robot).__name__}")
        self.params, self.batch_size, self.gains = batch_gains(
            MPCParams() if params is None else params, MPCParams
        )
        horizons = {q.horizon for q in self.params}
        if len(horizons) != 1:
            raise ValueError(f"params.horizon must be the same for the whole batch, got {horizons}")
        self.dt = check_dt(dt, "MPCController dt")
        self.robot = robot or RobotParams()
        self.path = None if path is None else _Path(np.asarray(path, dtype=float))
        n = self.horizon = self.params[0].horizon
        self._box = np.tile([self.robot.v_max, self.robot.omega_max], n)
        # The rate penalty's difference operator: (D U)_k = u_k - u_{k-1}, u_{-1} apart.
        eye = np.eye(2 * n)
        self._diff = eye - np.eye(2 * n, k=-2)
        rows, cols = np.triu_indices(2 * n)
        order = np.lexsort((rows, cols))  # the CSC order of the upper triangle: by column
        self._csc = (rows[order], cols[order])
        self._mapped: dict[int, MappedFunction] = {}
        self._on_path: tuple[tuple[Any, bytes], MPCController] | None = None

    def with_path(self, path: Array) -> MPCController:
        """The controller tracking ``path``, unless it tracks a path of its own already.

        :func:`toolbox.simulate.simulate` calls it on a path run, so that the registry's MPC
        (built without a path) tracks the scenario's path, not the look-ahead point.

        Parameters
        ----------
        path : array_like, shape (k, 2)
            The scenario's waypoints [m].

        Returns
        -------
        MPCController
            ``self`` when it was built with a path; otherwise a controller with the same
            parameters, tick and robot that tracks ``path`` (one per path, kept: a sweep that
            runs the same controller on the same path builds it once).

        Examples
        --------
        >>> line = np.array([[0.0, 0.0], [1.0, 0.0]])
        >>> MPCController().with_path(line).path.total
        1.0
        """
        if self.path is not None:
            return self
        pts = np.asarray(path, dtype=float)
        key = (pts.shape, pts.tobytes())
        cached = self._on_path
        if cached is None or cached[0] != key:
            params = self.params if self.batch_size is not None else self.params[0]
            made = MPCController(params, self.dt, robot=self.robot, path=pts, model=self.model)
            self._on_path = cached = (key, made)
        return cached[1]

    def init(self, n: int) -> MPCMemory:
        """An empty plan (the stop) for ``n`` robots, progress at the path's start.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        MPCMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        h = self.horizon
        zeros = np.zeros((n, h))
        return MPCMemory(
            zeros,
            zeros.copy(),
            zeros.copy(),
            zeros.copy(),
            np.zeros(n),
            np.zeros(n, dtype=int),
            np.zeros(n, dtype=np.int8),
            np.zeros(n),
            _Workspace(),
        )

    # ------------------------------------------------------------------------------------
    def _gains(self, i: int) -> MPCParams:
        """Robot ``i``'s parameter set."""
        return self.params[i] if self.batch_size is not None else self.params[0]

    def _problem(self, ws: _Workspace, i: int) -> Any:
        if i not in ws.problems:
            m = 2 * self.horizon
            p = self._gains(i)
            ones = np.ones((m, m))
            p_pattern = sp.triu(sp.csc_matrix(ones), format="csc")
            solver = WarmQP(
                p_pattern,
                np.zeros(m),
                sp.identity(m, format="csc"),
                -self._box,
                self._box,
                eps_abs=p.eps,
                eps_rel=p.eps,
                max_iter=p.max_iter,
                polishing=False,  # it prints when no constraint is active, the usual case here
                warm_starting=True,
                verbose=False,
                adaptive_rho_interval=25,  # fixed: OSQP's default depends on setup time
            )
            ws.problems[i] = solver
        return ws.problems[i]

    def _reference(
        self, p: MPCParams, state: Array, target: Array, progress: float
    ) -> tuple[Array, Array, Array, float]:
        """Reference points (N, 2), headings (N,), heading weights (N,) and the progress."""
        n = self.horizon
        xy = state[:2]
        if self.path is not None:
            s0 = self.path.project(xy, progress)
            s = np.empty(n)
            at = s0
            for k in range(n):
                kappa = self.path.kappa_at(at)
                at = at + p.v_nom / (1.0 + p.c_kappa * kappa) * self.dt
                s[k] = at
            ref, heading, _ = self.path.at(s)
            return ref, heading, np.ones(n), s0
        delta = target - xy
        dist = float(np.hypot(*delta))
        direction = delta / dist if dist > 1e-9 else np.zeros(2)
        steps = np.minimum(p.v_nom * self.dt * np.arange(1, n + 1), dist)
        ref = xy + steps[:, None] * direction
        heading = np.full(n, math.atan2(delta[1], delta[0]) if dist > 1e-9 else state[2])
        # The heading stops mattering at the goal: its weight fades over the last 0.3 m.
        weight = np.full(n, min(1.0, dist / 0.3))
        return ref, heading, weight, 0.0

    def step(self, state: Array, target: Array, memory: MPCMemory) -> tuple[Array, MPCMemory]:
        """Commands ``(n, 2)`` for states ``(n, 5)`` and targets ``(n, 2)``.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            Robot states ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : ndarray, shape (n, 2)
            Targets (goal or look-ahead point) [m].
        memory : MPCMemory
            The controller's memory from :meth:`init` or the previous tick.

        Returns
        -------
        command : ndarray, shape (n, 2)
            Commands ``[v_cmd, ω_cmd]`` [m/s, rad/s], before the clamp.
        memory : MPCMemory
            The memory after this tick.
        """
        state = np.asarray(state, dtype=float)
        target = np.broadcast_to(np.asarray(target, dtype=float), (state.shape[0], 2))
        n, h = state.shape[0], self.horizon
        check_batch(self.batch_size, n, "MPCController")
        plan = np.stack([memory.plan_v, memory.plan_omega], axis=2)  # (n, N, 2)
        guess = np.concatenate([plan[:, 1:], plan[:, -1:]], axis=1)  # shifted by one tick
        if n not in self._mapped:
            self._mapped[n] = MappedFunction(_prediction(h, self.dt, self.model), n)
        fn = self._mapped[n]
        model_p = np.tile(self.robot.model_parameters, (n, 1))
        x_bar, s_flat = fn(state, guess.reshape(n, 2 * h), model_p)
        x_bar = x_bar.reshape(n, h, 5)
        sens = s_flat.reshape(n, 2 * h, 5 * h).transpose(0, 2, 1).reshape(n, h, 5, 2 * h)
        out = np.zeros((n, 2))
        new_plan = np.zeros((n, h, 2))
        pred = np.zeros((n, h, 2))
        progress = memory.progress.copy()
        fails = memory.fails.copy()
        status = np.zeros(n, dtype=np.int8)
        seconds = np.zeros(n)
        for i in range(n):
            if not np.all(np.isfinite(state[i])) or not np.all(np.isfinite(target[i])):
                # Untrusted input: never a NaN command, never a plan built on one.
                status[i], fails[i] = _STOP, h + 1
                continue
            p = self._gains(i)
            ref, heading, w_head, progress[i] = self._reference(p, state[i], target[i], progress[i])
            sm = sens[i][:, :3, :]  # (N, 3, 2N): x, y, θ rows
            u_bar = guess[i].reshape(-1)
            c = x_bar[i][:, :3] - sm @ u_bar  # (N, 3)
            theta_ref = heading + 2.0 * np.pi * np.round((x_bar[i][:, 2] - heading) / (2 * np.pi))
            goal = np.concatenate([ref, theta_ref[:, None]], axis=1)
            w = np.stack(
                [np.full(h, p.w_position), np.full(h, p.w_position), p.w_heading * w_head], 1
            )
            weighted = sm * w[:, :, None]
            hess = 2.0 * np.einsum("kri,krj->ij", weighted, sm)
            grad = 2.0 * np.einsum("kri,kr->i", weighted, c - goal)
            b = np.zeros(2 * h)
            b[:2] = plan[i, 0]  # the command applied last tick
            hess += 2.0 * p.w_rate * self._diff.T @ self._diff + 2.0 * p.w_input * np.eye(2 * h)
            grad += -2.0 * p.w_rate * self._diff.T @ b - 2.0 * p.w_input * u_bar
            solver = self._problem(memory.workspace, i)
            t0 = time.perf_counter()
            solver.update(Px=hess[self._csc], q=grad)
            solver.warm_start(np.clip(u_bar, -self._box, self._box))
            converged, x, _ = solver.solve()
            seconds[i] = time.perf_counter() - t0
            u = np.asarray(x, dtype=float)
            solved = (
                converged
                and u.shape == (2 * h,)
                and bool(np.all(np.isfinite(u)))
                and bool(np.all(np.abs(u) <= self._box + 1e-6))
            )
            if solved:
                u = np.clip(u, -self._box, self._box)
                new_plan[i] = u.reshape(h, 2)
                pred[i] = (c + sm @ u)[:, :2]
                fails[i], status[i] = 0, _SOLVED
            elif fails[i] < h:
                new_plan[i] = guess[i]
                pred[i] = x_bar[i][:, :2]
                fails[i] += 1
                status[i] = _FALLBACK
            else:
                fails[i] += 1
                status[i] = _STOP
                pred[i] = state[i, :2]
            out[i] = new_plan[i, 0]
        return out, MPCMemory(
            new_plan[:, :, 0],
            new_plan[:, :, 1],
            pred[:, :, 0],
            pred[:, :, 1],
            progress,
            fails,
            status,
            seconds,
            memory.workspace,
        )
