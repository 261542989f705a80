"""The textbook sampled Dynamic Window Approach ``dwa_classic`` (SPEC §4; Fox et al. 1997).

Once per control period of the filter (``window_time``, 0.2 s: ten ticks) a robot plans::

    window      what (4)-(5) reach from the current (v, ω) within window_time under the
                clamp's extreme commands, intersected with the clamp's box
    samples     an n_v x n_omega grid of velocity pairs over the window (11 x 21)
    rollouts    each pair held as the command for the horizon (2.0 s), then a zero command,
                through the model's RK4 step; every sample of every robot due, one batch
    admissible  no rollout point (start, horizon, stop tail) within robot_radius + margin
                of a return
    score       σ (α_h heading + α_c clearance + α_v speed), each term normalised over the
                admissible samples of that robot; the best admissible sample is chosen
    none admissible: the stop (0, 0)

and holds the chosen command until its next plan. The emergency stop of SPEC §4 is the last
step, on every tick.

**The window and the samples.** The textbook samples velocities and assumes the robot has
reached the chosen one after a period. Here the actuators are first order, (4)-(5), so a
command and the velocity it produces differ. Decision: the sampled velocity pairs are used as
the commands, held over the rollout. The actuators of (4)-(5) are the velocity loop the
textbook presumes (steady-state gain ``k_act / (k_act + β) = 0.98``), and rolling the command
out through the model carries the lag, so admissibility is judged on the motion the command
really produces. The window keeps each new command within what the robot's velocity can reach
in one period, the textbook's acceleration limit. (The window in command space instead, the
commands whose velocity after ``window_time`` lies in the window, is the whole clamp box:
under a first-order actuator every command in the box reaches a velocity in the window, so
it would restrict nothing.) (4)-(5) are linear in ``(v, ω, u)``: after ``T`` the velocity is
``α v + γ u`` per channel, with ``α`` and ``γ`` read off the model's RK4 step at the tick,
stepped ``window_time / dt`` times from a unit velocity and from a unit command (in closed
form ``e^{-(k_act + β) T}`` and ``k_act (1 - e^{-(k_act + β) T}) / (k_act + β)``). The window
is ``α v ± γ v_max`` by ``α ω ± γ ω_max``, clipped to the box; the grid holds both ends of
each interval exactly, and its middle (0 at rest).

**The stop tail.** After the horizon the command is zero for ``n_tail`` steps, enough that
the distance the robot still rolls from ``v_max``, ``v / (k_act + β_lin)`` (the decay rate
read off the model's Jacobian), is under 1 cm: 6 steps of 0.1 s at SPEC's parameters. The
tail's last point must keep the margin plus the distance still rolled from there, so the
check is conservative whatever the tail's length.

**Returns.** The scan's returns as world points from the pose the scan was taken at
(:attr:`~toolbox.sensors.Scan.points`), so a held scan stays exact for static obstacles; rays
with no return are left out. A return can make a sample inadmissible only within reach of a
rollout, ``V (horizon + 1 / (k_act + β_lin)) + radius + margin`` with ``V = max(|v|,
v_max)`` (a bound on the path length); it can lower the clearance term (capped at ``r_det``)
only within the rollouts' actual extent plus ``radius + r_det``. Farther returns are dropped
before any distance is computed. Decision: a robot already inside the margin (the gaps
between rays, a held scan) may take the samples that never bring it closer than it is;
otherwise it could only stop.

**Score.** ``heading = π - |wrap(bearing of the target from the pose at the horizon's end -
its heading)|``; ``clearance`` = the smallest distance from the rollout to a return minus the
radius, capped at ``r_det``; ``speed`` = the sample's forward speed ``max(v, 0)`` (reversing
earns none). Decision: each term is divided by its sum over the admissible samples of the
robot (0 where the sum is 0). Min-max normalisation was measured too: it stretches the
clearance lost by every moving sample against the stop to the full weight, and with PID the
robot stalled in front of the obstacles of ``clutter``, ``single_obstacle`` and ``slalom``
(all three reach the goal with the sums). Ties (scores within :data:`TIE_RTOL` of the best:
the mirror images of a symmetric world score equal up to rounding) go to the first sample in
grid order (lowest ``v``, then lowest ``ω``).

**Two decisions for the point-to-point runs.** A rollout that passes within
``goal_tolerance`` of the target ends there (the run ends at the goal), so its heading is π:
otherwise every rollout longer than the distance left overshoots, and the robot creeps up to
its goal. And ``detour`` (default on): with the target straight behind an obstacle, the
heading at the end of a 2 s rollout is best for the slow samples that stop in front of it,
and the stop wins (the local minimum of DWA: without the detour PID stalls on ``clutter``,
``single_obstacle`` and ``slalom``). While the corridor to the target (half-width
``radius + margin``, as long as the distance to the target, at most ``r_det``) holds a
return, the heading term aims at the target turned about the robot by the smallest free
angle, 5° steps alternating left first (ties go left, SPEC's positive sense). See
:meth:`DWAClassic.aim`.

**The controller's command.** Textbook DWA is a local planner: it uses the controller's
target, not its command. Decision, as a filter between controller and clamp (SPEC §4), with
``follow_command`` (default on): the linear part of the window is intersected with
``[min(0, v_cmd), max(0, v_cmd)]``, so the filter never drives faster than, or in another
direction from, what the controller asks (the controller slows down at its goal), and a held
plan faster than a later command allows is slowed along its own arc (v and ω scaled alike:
the same curvature, a shorter stop) until its next plan; and while no return lies
within reach nothing can be inadmissible, so the command passes unchanged (as the other
filters pass it outside ``r_det``). The angular command is the planner's. A controller that
zeroes ``v`` to turn (the state machine's TURN) thus holds the planner to turning in place.
With ``follow_command`` off the command is ignored: the textbook planner.

**Invalid inputs.** A non-finite range, scan pose, state, command or target gives that robot
the stop ``(0, 0)`` at once, marked ``blocked`` and held like a plan; no NaN is output.

**Cost.** The rollouts are CasADi's: :func:`grid_rollout_function` rolls out one column
of the grid (the ``n_v`` samples sharing an angular command) with their common
subexpressions eliminated, so the heading and its ``sin`` and ``cos`` are evaluated once
per column; it is mapped over the columns of every robot due and compiled to C when a
compiler is found (:mod:`toolbox.codegen`), half the time of rolling each sample out alone,
to the bit. The distances to the returns are one compiled pass
(:func:`toolbox.kernels.rollout_distances`; its numpy reference in the tests expands
``|q|² - 2 p·q + |p|²`` as one matrix product). A whole plan of one robot, measured by
``make bench``, takes about 0.7 ms at the default grid and 0.8 ms at 240 samples of 30
steps.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import ScanFilter, Tick, check_filter_inputs, filter_params
from toolbox.cache import cached
from toolbox.codegen import compile_function
from toolbox.geometry import Input, State, check_robots, wrap_angle
from toolbox.kernels import rollout_distances
from toolbox.model import (
    MappedFunction,
    Model,
    check_model,
    default_model,
    linearize,
    model_key,
    rk4,
)
from toolbox.params import DWAClassicParams
from toolbox.sensors import Scan

__all__ = [
    "DETOUR_ANGLES",
    "DWAClassic",
    "DWAClassicMemory",
    "DWAPlan",
    "grid_rollout_function",
    "rollout_function",
]

#: Distance still rolled after the stop tail from ``v_max`` [m]; sets the tail's length.
REST_DISTANCE = 0.01

#: Most robots rolled out in one mapped call. A batch is split into runs of powers of two up
#: to it, so that only a few mapped functions are ever built (building a CasADi map costs
#: time that grows with its size: 0.2 s for 23,100 samples).
MAX_CHUNK = 16

#: Scores this close to the best (relative) tie, and ties go to the first sample in grid
#: order; the terms' rounding is ~1e-16 relative, a real difference in score far larger.
TIE_RTOL = 1e-9

#: Detour angles from the target's bearing in the order they are tried [rad]: 0, then 5°
#: steps alternating left and right, up to 180°.
DETOUR_ANGLES = np.radians(
    np.concatenate(
        [[0.0], np.stack([np.arange(5, 180, 5), -np.arange(5, 180, 5)], axis=1).ravel(), [180.0]]
    )
)

_X, _Y, _THETA, _V, _OMEGA = State.X, State.Y, State.THETA, State.V, State.OMEGA


class DWAClassicMemory(NamedTuple):
    """What the sampled DWA remembers between ticks, and logs.

    Attributes
    ----------
    command : ndarray, shape (n, 2)
        The command in effect before the emergency stop ``[v, ω]`` [m/s, rad/s]: the plan
        held, the passed command, or the stop.
    age : ndarray of int, shape (n,)
        Ticks since that plan was made (0 on the tick of a plan and on pass-through ticks).
    active : ndarray of bool, shape (n,)
        A return lies within reach: the planner, not the controller, commands.
    replanned : ndarray of bool, shape (n,)
        A plan was made on this tick.
    n_admissible : ndarray of int, shape (n,)
        Admissible samples of the plan in effect (0 on pass-through ticks).
    score : ndarray, shape (n,)
        Score of the chosen sample (0 when blocked or passing through) [-].
    clearance : ndarray, shape (n,)
        Clearance of the chosen sample's rollout, capped at ``r_det`` [m]; 0 when blocked,
        ``inf`` while no return is within reach.
    detour : ndarray, shape (n,)
        Angle by which the heading term's aim is turned from the target [rad].
    blocked : ndarray of bool, shape (n,)
        No admissible sample, or a non-finite input: the command is the stop.
    stopped : ndarray of bool, shape (n,)
        The emergency stop zeroed ``v`` on this tick.
    """

    command: NDArray[np.float64]
    age: NDArray[np.int_]
    active: NDArray[np.bool_]
    replanned: NDArray[np.bool_]
    n_admissible: NDArray[np.int_]
    score: NDArray[np.float64]
    clearance: NDArray[np.float64]
    detour: NDArray[np.float64]
    blocked: NDArray[np.bool_]
    stopped: NDArray[np.bool_]


class DWAPlan(NamedTuple):
    """Everything one plan computed, for ``n`` robots of ``S`` samples each.

    Attributes
    ----------
    window : ndarray, shape (n, 2, 2)
        ``[[v_lo, v_hi], [ω_lo, ω_hi]]`` the samples span [m/s, rad/s].
    commands : ndarray, shape (n, S, 2)
        The sampled commands ``[v, ω]``, sample ``i_v n_omega + i_ω``.
    trajectories : ndarray, shape (n, S, K, 5)
        Rollout states in the world frame, ``K = n_hold + n_tail + 1`` points from the start.
    admissible : ndarray of bool, shape (n, S)
        No rollout point within the margin.
    heading, clearance, speed : ndarray, shape (n, S)
        The raw terms [rad, m, m/s] (clearance capped at ``r_det``).
    score : ndarray, shape (n, S)
        ``σ (α_h heading + α_c clearance + α_v speed)`` of the normalised terms; ``-inf``
        where inadmissible.
    best : ndarray of int, shape (n,)
        Index of the chosen sample; -1 when none is admissible.
    command : ndarray, shape (n, 2)
        The chosen command; the stop ``(0, 0)`` when none is admissible.
    aim : ndarray, shape (n, 2)
        The point the heading term aims at [m] (:meth:`DWAClassic.aim`).
    detour : ndarray, shape (n,)
        Its angle from the target [rad].
    """

    window: NDArray[np.float64]
    commands: NDArray[np.float64]
    trajectories: NDArray[np.float64]
    admissible: NDArray[np.bool_]
    heading: NDArray[np.float64]
    clearance: NDArray[np.float64]
    speed: NDArray[np.float64]
    score: NDArray[np.float64]
    best: NDArray[np.int_]
    command: NDArray[np.float64]
    aim: NDArray[np.float64]
    detour: NDArray[np.float64]


def rollout_function(rollout_dt: float, n_hold: int, n_tail: int) -> ca.Function:
    """One sample's rollout through the model's RK4 step, as a CasADi SX function.

    Parameters
    ----------
    rollout_dt : float
        RK4 step [s].
    n_hold : int
        Steps with the command held.
    n_tail : int
        Steps with a zero command after them.

    Returns
    -------
    casadi.Function
        ``(x0[5], u[2], p[3]) -> trajectory[5 K]``: the states ``x_0 .. x_{K-1}``
        (``K = n_hold + n_tail + 1``), component by component (all ``x``, then all ``y``, ...)
        so that each one is contiguous.

    Examples
    --------
    >>> f = rollout_function(0.1, 2, 1)
    >>> traj = np.asarray(f([0, 0, 0, 1.0, 0], [1.0, 0], [5.0, 0.1, 0.1])).reshape(5, 4)
    >>> traj[0]  # x after 0, 1, 2 steps at 1 m/s, then one step coasting
    array([0.    , 0.0996, 0.1985, 0.2758])
    """
    step = rk4(default_model(), rollout_dt)
    x0, u, p = ca.SX.sym("x0", 5), ca.SX.sym("u", 2), ca.SX.sym("p", 3)
    zero = ca.SX.zeros(2)
    states = [x0]
    for k in range(n_hold + n_tail):
        states.append(step(states[-1], u if k < n_hold else zero, p))
    name = f"dwa_rollout_{n_hold}_{n_tail}"
    by_component = ca.vec(ca.horzcat(*states).T)
    return ca.Function(name, [x0, u, p], [by_component], ["x0", "u", "p"], ["trajectory"])


def grid_rollout_function(rollout_dt: float, n_hold: int, n_tail: int, n_v: int) -> ca.Function:
    """One column of the sample grid: ``n_v`` rollouts that share their angular command.

    The same expressions as ``n_v`` calls of :func:`rollout_function`, keeping what a plan
    uses, with CasADi's common subexpression elimination (:func:`casadi.cse`) over them. In
    (1)-(5) the heading and ``ω`` depend on the angular command alone, so the rollouts of one
    column share them and their ``sin`` and ``cos``, which bound a rollout's cost: the column
    evaluates them once instead of ``n_v`` times. Nothing is rewritten by hand and the
    arithmetic of each rollout is unchanged, so the values equal :func:`rollout_function`'s
    to the bit.

    Parameters
    ----------
    rollout_dt : float
        RK4 step [s].
    n_hold : int
        Steps with the command held.
    n_tail : int
        Steps with a zero command after them.
    n_v : int
        Linear commands in the column.

    Returns
    -------
    casadi.Function
        ``(x0[5], v[n_v], omega[1], p[3]) -> rollouts[(2 K + 2) n_v]``: rollout by rollout,
        ``x_0 .. x_{K-1}``, ``y_0 .. y_{K-1}``, the heading at the horizon's end
        ``θ_{n_hold}`` and the last speed ``v_{K-1}`` (``K = n_hold + n_tail + 1``).

    Examples
    --------
    >>> g, f = grid_rollout_function(0.1, 2, 1, 2), rollout_function(0.1, 2, 1)
    >>> x0, p = [0, 0, 0, 0.5, 0], [5.0, 0.1, 0.1]
    >>> both = np.asarray(g(x0, [0.2, 1.0], 0.5, p)).reshape(2, 10)
    >>> full = np.asarray(f(x0, [1.0, 0.5], p)).reshape(5, 4)  # the second rollout
    >>> bool(np.all(both[1] == np.r_[full[0], full[1], full[2, 2], full[3, 3]]))
    True
    """
    one = rollout_function(rollout_dt, n_hold, n_tail)
    k = n_hold + n_tail + 1
    x0, v, omega, p = ca.SX.sym("x0", 5), ca.SX.sym("v", n_v), ca.SX.sym("omega"), ca.SX.sym("p", 3)
    kept = []
    for i in range(n_v):
        full = one(x0, ca.vertcat(v[i], omega), p)  # x, y, θ, v, ω, each K long
        kept += [full[: 2 * k], full[2 * k + n_hold], full[3 * k + k - 1]]
    name = f"dwa_grid_rollout_{n_hold}_{n_tail}_{n_v}"
    out = ca.cse(ca.vertcat(*kept))
    return ca.Function(name, [x0, v, omega, p], [out], ["x0", "v", "omega", "p"], ["rollouts"])


def _rollout_backend(
    rollout_dt: float, n_hold: int, n_tail: int, backend: str, n_v: int = 0
) -> tuple[ca.Function, str]:
    """The rollout function as ``backend`` asks, and which one it is (``"c"`` or ``"vm"``).

    ``n_v = 0`` gives :func:`rollout_function`, else :func:`grid_rollout_function`.
    """

    def build() -> tuple[ca.Function, str]:
        if n_v:
            function = grid_rollout_function(rollout_dt, n_hold, n_tail, n_v)
        else:
            function = rollout_function(rollout_dt, n_hold, n_tail)
        used = "vm"
        if backend != "vm":
            try:
                compiled = compile_function(function)
            except RuntimeError:
                if backend == "c":
                    raise
                compiled = None  # "auto": a failed compiler leaves the VM
            if compiled is None and backend == "c":
                raise RuntimeError("DWAClassic backend 'c' needs a C compiler; none was found")
            if compiled is not None:
                function, used = compiled, "c"
        return function, used

    return cached(("dwa_rollout", rollout_dt, n_hold, n_tail, backend, n_v), build)


def _evaluator(function: ca.Function, size: int) -> MappedFunction:
    """``function`` mapped over ``size`` columns, built once and kept (:mod:`toolbox.cache`).

    Keyed by the Function object itself (hashed by identity, and kept alive by the key, so
    its identity is never reused for another).
    """
    return cached(("dwa_evaluator", function, size), lambda: MappedFunction(function, size))


def _chunks(n: int, size: int) -> Iterator[tuple[int, int]]:
    """Split ``range(n)`` into runs whose lengths are powers of two no larger than ``size``."""
    start = 0
    while start < n:
        k = 1 << min((n - start).bit_length() - 1, size.bit_length() - 1)
        yield start, start + k
        start += k


class DWAClassic(ScanFilter[DWAClassicMemory]):
    """The textbook sampled Dynamic Window Approach, registry name ``"dwa_classic"`` (SPEC §4).

    The decisions (the window, the stop tail, the normalisation, the re-plan period, the
    detour and the use of the controller's command) are set out in
    :mod:`toolbox.avoidance.dwa_classic`.

    Parameters
    ----------
    params : DWAClassicParams, optional
        Robot, tick, window, grid, horizon, margin and weights; SPEC defaults when omitted.
    model : Model, optional
        SPEC's model (:func:`toolbox.model.default_model`), the only one its rollouts are
        built for: another is refused with a ``ValueError``.

    Attributes
    ----------
    plan_every : int
        Ticks per plan, ``window_time / dt``.
    n_hold, n_tail : int
        Rollout steps with the sample's command and with a zero command.
    decay : float
        Decay rate of ``v`` under a zero command, ``k_act + β_lin``, from the model's
        Jacobian [1/s].

    Examples
    --------
    >>> from toolbox.sensors import scan_from_returns
    >>> f = DWAClassic()
    >>> state, target = np.zeros((1, 5)), np.array([[5.0, 0.0]])
    >>> scan = scan_from_returns({180.0: 1.5})  # a return 1.5 m behind: within reach
    >>> cmd, mem = f.step(np.array([[1.0, 0.0]]), scan, state, target, f.init(1))
    >>> cmd, bool(mem.replanned[0])  # the window's top speed, straight at the target
    (array([[0.6269, 0.    ]]), True)
    >>> cmd, mem = f.step(np.array([[1.0, 0.0]]), scan, state, target, mem)
    >>> int(mem.age[0]), bool(mem.replanned[0])  # held until the next plan
    (1, False)
    >>> f.step(np.array([[1.0, 0.0]]), scan_from_returns({}), state, target, f.init(1))[0]
    array([[1., 0.]])

    The last call: nothing within reach, so the controller's command passes.
    """

    name = "dwa_classic"
    #: Budget (:mod:`toolbox.budget`): wall time per robot and tick [s] and memory per robot
    #: besides the logs [bytes], measured and rounded up (see the module's tables).
    tick_seconds = 200e-6
    robot_bytes = 16384

    def __init__(
        self, params: DWAClassicParams | None = None, *, model: Model | None = None
    ) -> None:
        self.params = p = filter_params(params, DWAClassicParams, "DWAClassic")
        checked = check_model(model, "DWAClassic")
        if model_key(checked) != model_key(default_model()):
            # The rollouts and the window's velocity update are written for SPEC's model.
            raise ValueError(
                "DWAClassic: model must be SPEC's (toolbox.model.default_model()), which its "
                f"rollouts are built for; got another (model_key {model_key(checked)[:12]}...)"
            )
        model = default_model()
        self.plan_every = round(p.window_time / p.dt)
        self.n_hold = round(p.horizon / p.rollout_dt)
        jac = linearize(model, np.zeros(5), np.zeros(2), p.robot).A
        self.decay = float(-jac[_V, _V])
        rest = math.log(max(p.robot.v_max / (self.decay * REST_DISTANCE), 1.0)) / self.decay
        self.n_tail = max(1, math.ceil(rest / p.rollout_dt - 1e-9))
        # (4)-(5) are linear: after window_time the velocity is alpha v + gamma u per channel.
        tick = rk4(model, p.dt)
        free, forced = ca.DM([0, 0, 0, 1, 1]), ca.DM.zeros(5)
        for _ in range(self.plan_every):
            free = tick(free, [0, 0], p.robot.model_parameters)
            forced = tick(forced, [1, 1], p.robot.model_parameters)
        self._alpha = np.array([float(free[_V]), float(free[_OMEGA])])
        self._gamma = np.array([float(forced[_V]), float(forced[_OMEGA])])
        self._limits = np.array([p.robot.v_max, p.robot.omega_max])
        self._grid = (np.linspace(0.0, 1.0, p.n_v), np.linspace(0.0, 1.0, p.n_omega))
        # Sample i_v n_omega + i_ω of the grid is rollout i_ω n_v + i_v of _grid_rollout.
        self._column_of_sample = (
            np.arange(p.n_omega)[None, :] * p.n_v + np.arange(p.n_v)[:, None]
        ).ravel()

    @property
    def n_samples(self) -> int:
        """Samples per plan, ``n_v n_omega``."""
        return self.params.n_v * self.params.n_omega

    @property
    def backend(self) -> str:
        """``"c"`` or ``"vm"``: how the rollouts are evaluated (compiles on first use)."""
        p = self.params
        return _rollout_backend(p.rollout_dt, self.n_hold, self.n_tail, p.backend, p.n_v)[1]

    def init(self, n: int) -> DWAClassicMemory:
        """Memory of ``n`` robots before their first tick: nothing planned yet.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        DWAClassicMemory
            One row per robot.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        return DWAClassicMemory(
            command=np.zeros((n, 2)),
            age=np.zeros(n, dtype=int),
            active=np.zeros(n, dtype=bool),
            replanned=np.zeros(n, dtype=bool),
            n_admissible=np.zeros(n, dtype=int),
            score=np.zeros(n),
            clearance=np.full(n, np.inf),
            detour=np.zeros(n),
            blocked=np.zeros(n, dtype=bool),
            stopped=np.zeros(n, dtype=bool),
        )

    def window(
        self, state: NDArray[np.float64], command: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The velocity intervals the samples span, per robot.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            States; ``v`` and ``ω`` set the dynamic window.
        command : ndarray, shape (n, 2), optional
            The controller's command; with ``follow_command`` its ``v`` bounds the linear
            interval to ``[min(0, v_cmd), max(0, v_cmd)]`` (the window's nearest end where the
            two do not meet). Ignored when omitted or with ``follow_command`` off.

        Returns
        -------
        ndarray, shape (n, 2, 2)
            ``[[v_lo, v_hi], [ω_lo, ω_hi]]`` [m/s, rad/s].

        Examples
        --------
        >>> DWAClassic().window(np.zeros((1, 5))).round(4)  # at rest: ±0.98 (1 - e^{-1.02}) v_max
        array([[[-0.6269,  0.6269],
                [-1.2537,  1.2537]]])
        """
        velocity = np.asarray(state, dtype=float)[:, [_V, _OMEGA]]
        centre = self._alpha * velocity
        reach = self._gamma * self._limits
        lo = np.clip(centre - reach, -self._limits, self._limits)
        hi = np.clip(centre + reach, -self._limits, self._limits)
        if command is not None and self.params.follow_command:
            v_cmd = np.asarray(command, dtype=float)[:, Input.V_CMD]
            v_lo, v_hi = lo[:, 0].copy(), hi[:, 0].copy()
            lo[:, 0] = np.clip(np.minimum(v_cmd, 0.0), v_lo, v_hi)
            hi[:, 0] = np.clip(np.maximum(v_cmd, 0.0), v_lo, v_hi)
        return np.stack([lo, hi], axis=-1)

    def samples(
        self, state: NDArray[np.float64], command: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The grid of sampled commands over :meth:`window`.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            States.
        command : ndarray, shape (n, 2), optional
            The controller's command (see :meth:`window`).

        Returns
        -------
        window : ndarray, shape (n, 2, 2)
            As :meth:`window`.
        commands : ndarray, shape (n, n_v n_omega, 2)
            ``[v, ω]``, sample ``i_v n_omega + i_ω``.

        Examples
        --------
        >>> _, cmds = DWAClassic().samples(np.zeros((1, 5)))
        >>> cmds.shape, cmds[0, 115]  # the middle of the grid: the stop
        ((1, 231, 2), array([0., 0.]))
        """
        win = self.window(state, command)
        t_v, t_w = self._grid
        # lo (1 - t) + hi t gives both ends exactly, and 0 in the middle of a symmetric window.
        v = win[:, 0, 0, None] * (1.0 - t_v) + win[:, 0, 1, None] * t_v  # (n, n_v)
        w = win[:, 1, 0, None] * (1.0 - t_w) + win[:, 1, 1, None] * t_w  # (n, n_omega)
        n, nv, nw = v.shape[0], v.shape[1], w.shape[1]
        commands = np.empty((n, nv, nw, 2))
        commands[..., Input.V_CMD] = v[:, :, None]
        commands[..., Input.OMEGA_CMD] = w[:, None, :]
        return win, commands.reshape(n, nv * nw, 2)

    def rollout(
        self, state: NDArray[np.float64], commands: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Roll out commands from each robot's state: held ``horizon``, then zero.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            Start states.
        commands : ndarray, shape (n, S, 2)
            ``S`` commands per robot.

        Returns
        -------
        ndarray, shape (n, S, K, 5)
            States at ``k rollout_dt``, ``k = 0 .. n_hold + n_tail`` (a view of an array
            stored component by component).

        Examples
        --------
        >>> f = DWAClassic()
        >>> traj = f.rollout(np.zeros((1, 5)), np.array([[[0.0, 1.0]]]))  # turn in place
        >>> traj.shape, float(traj[0, 0, -1, 0]), float(traj[0, 0, 1, 2])
        ((1, 1, 27, 5), 0.0, 0.0213)
        """
        p = self.params
        function, _ = _rollout_backend(p.rollout_dt, self.n_hold, self.n_tail, p.backend)
        x0 = np.asarray(state, dtype=float)[:, :5]
        cmds = np.ascontiguousarray(commands, dtype=float)
        n, s = cmds.shape[:2]
        k = self.n_hold + self.n_tail + 1
        out = np.empty((n, s, 5, k))
        model_p = np.ascontiguousarray(p.robot.model_parameters)
        for start, stop in _chunks(n, MAX_CHUNK):
            size = (stop - start) * s
            x = np.repeat(x0[start:stop], s, axis=0)
            _evaluator(function, size).into(
                out[start:stop].reshape(size, -1),
                x,
                cmds[start:stop].reshape(size, 2),
                np.broadcast_to(model_p, (size, model_p.size)).copy(),
            )
        return out.transpose(0, 1, 3, 2)

    def _grid_rollout(
        self, state: NDArray[np.float64], commands: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """What a plan uses of the rollouts of :meth:`samples`' grid, a column at a time.

        Returns an array ``(n, n_omega, n_v, 2 K + 2)`` laid out as
        :func:`grid_rollout_function`'s output: sample ``i_v n_omega + i_ω`` is
        ``[:, i_ω, i_v]``.
        """
        p = self.params
        nv, nw = p.n_v, p.n_omega
        function, _ = _rollout_backend(p.rollout_dt, self.n_hold, self.n_tail, p.backend, nv)
        x0 = np.asarray(state, dtype=float)[:, :5]
        grid = commands.reshape(-1, nv, nw, 2)
        v = np.ascontiguousarray(grid[:, :, 0, Input.V_CMD])  # (n, n_v)
        omega = np.ascontiguousarray(grid[:, 0, :, Input.OMEGA_CMD])  # (n, n_omega)
        n = x0.shape[0]
        k = self.n_hold + self.n_tail + 1
        out = np.empty((n, nw, nv, 2 * k + 2))
        model_p = np.ascontiguousarray(p.robot.model_parameters)
        for start, stop in _chunks(n, MAX_CHUNK):
            size = (stop - start) * nw
            _evaluator(function, size).into(
                out[start:stop].reshape(size, -1),
                np.repeat(x0[start:stop], nw, axis=0),
                np.repeat(v[start:stop], nw, axis=0),
                omega[start:stop].reshape(size, 1),
                np.broadcast_to(model_p, (size, model_p.size)).copy(),
            )
        return out

    def aim(
        self,
        points: NDArray[np.float64],
        has_return: NDArray[np.bool_],
        state: NDArray[np.float64],
        target: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The point the heading term aims at: the target, or the target turned to a free way.

        A direction is free when the corridor of half-width ``robot_radius + margin`` along it
        from the robot, as long as the distance to the target but at most ``r_det``, holds no
        return. With ``detour`` on and the corridor to the target blocked, the target is
        turned about the robot by the first free angle of :data:`DETOUR_ANGLES` (the target
        itself when none is free).

        Parameters
        ----------
        points : ndarray, shape (n, n_rays, 2)
            World-frame returns [m].
        has_return : ndarray of bool, shape (n, n_rays)
            Rays that returned.
        state : ndarray, shape (n, 5)
            States (their positions).
        target : ndarray, shape (n, 2)
            Targets [m].

        Returns
        -------
        aim : ndarray, shape (n, 2)
            The point [m].
        angle : ndarray, shape (n,)
            Its angle from the target about the robot, 0 when it is the target [rad].

        Examples
        --------
        >>> from toolbox.sensors import scan_from_returns
        >>> s = scan_from_returns({0.0: 1.0})
        >>> aim, angle = DWAClassic().aim(s.points, ~s.no_return, np.zeros((1, 5)), [[5.0, 0]])
        >>> float(np.degrees(angle[0])), aim.round(3)  # 15°: clears the return by 0.25 m
        (15.0, array([[4.83 , 1.294]]))
        """
        p = self.params
        tgt = np.asarray(target, dtype=float)
        n = tgt.shape[0]
        if not p.detour:
            return tgt.copy(), np.zeros(n)
        x, y = state[:, _X], state[:, _Y]
        dx, dy = tgt[:, 0] - x, tgt[:, 1] - y
        distance = np.hypot(dx, dy)
        bearing = np.arctan2(dy, dx)
        qx, qy = points[..., 0] - x[:, None], points[..., 1] - y[:, None]  # (n, R)
        length = np.minimum(distance, p.zones.r_det)[:, None, None]
        width = p.robot.robot_radius + p.margin
        # Only returns within length + width of the robot can touch a corridor; keep those,
        # packed to the front (the rest are masked).
        near = has_return & (qx * qx + qy * qy < ((length[:, 0, 0] + width) ** 2)[:, None])
        m = int(near.sum(axis=1).max(initial=0))
        order = np.argsort(~near, axis=1, kind="stable")[:, :m]
        rows = np.arange(n)[:, None]
        qx, qy, has_return = qx[rows, order], qy[rows, order], near[rows, order]
        phi = bearing[:, None] + DETOUR_ANGLES  # (n, J)
        ux, uy = np.cos(phi)[:, :, None], np.sin(phi)[:, :, None]
        along = ux * qx[:, None, :] + uy * qy[:, None, :]  # (n, J, R)
        s = np.minimum(np.maximum(along, 0.0), length)
        off_sq = (qx * qx + qy * qy)[:, None, :] - 2.0 * s * along + s * s  # to the corridor axis
        free = ~np.any(has_return[:, None, :] & (off_sq < width * width), axis=2)  # (n, J)
        first = np.where(free.any(axis=1), np.argmax(free, axis=1), 0)
        angle = DETOUR_ANGLES[first]
        turned = bearing + angle
        aim = np.stack([x + distance * np.cos(turned), y + distance * np.sin(turned)], axis=1)
        return np.where((angle == 0.0)[:, None], tgt, aim), angle

    def plan(
        self,
        command: NDArray[np.float64],
        scan: Scan,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
    ) -> DWAPlan:
        """Plan for every robot now, whatever its period: window, samples, rollouts, scores.

        Parameters
        ----------
        command : ndarray, shape (n, 2)
            Controller output ``[v_cmd, ω_cmd]`` (bounds ``v`` with ``follow_command``).
        scan : Scan
            Latest scan, ranges ``(n, n_rays)``.
        state : ndarray, shape (n, 5)
            States.
        target : ndarray, shape (n, 2)
            Targets [m].

        Returns
        -------
        DWAPlan
            Every sample's rollout and terms, and the choice.
        """
        cmd = check_filter_inputs("DWAClassic", command, scan, state, target)
        scan = scan.conservative  # SPEC §8: a reading that cannot be trusted is an obstacle
        tgt = np.asarray(target, dtype=float)
        x = _states(state)
        plan = self._plan(cmd, scan.points, ~scan.no_return, x, tgt)
        # The plan keeps only what it scores; the whole states come from the same step.
        return plan._replace(trajectories=self.rollout(x, plan.commands))

    def _plan(
        self,
        command: NDArray[np.float64],
        points: NDArray[np.float64],
        has_return: NDArray[np.bool_],
        state: NDArray[np.float64],
        target: NDArray[np.float64],
    ) -> DWAPlan:
        p, radius, cap = self.params, self.params.robot.robot_radius, self.params.zones.r_det
        window, commands = self.samples(state, command)
        n, s, k = state.shape[0], self.n_samples, self.n_hold + self.n_tail + 1
        # Samples in the rollouts' column order (c = i_ω n_v + i_v) until the terms are
        # permuted back to the grid order of `commands` below.
        rollouts = self._grid_rollout(state, commands).reshape(n, s, 2 * k + 2)
        # Distances in coordinates relative to each robot (small numbers, little rounding).
        x0, y0 = state[:, _X, None, None], state[:, _Y, None, None]
        qx, qy = points[..., 0] - x0[:, 0], points[..., 1] - y0[:, 0]  # (n, R)
        nearest_sq, last_sq, start_sq, extent = rollout_distances(
            rollouts, k, x0[:, 0, 0], y0[:, 0, 0], qx, qy, has_return, radius + cap
        )

        # A robot already inside the margin may take the samples that bring it no closer.
        # Compared as squares (both sides nonnegative), so no square root of every point.
        # (The start's own square is the threshold then, so the start passes exactly.)
        threshold_sq = np.minimum((radius + p.margin) ** 2, start_sq)[:, None]  # (n, 1)
        rolling = np.abs(rollouts[:, :, -1]) / self.decay  # still rolled after the tail [m]
        admissible: NDArray[np.bool_] = (nearest_sq >= threshold_sq) & (
            last_sq >= (np.sqrt(threshold_sq) + rolling) ** 2
        )
        clearance = np.minimum(np.sqrt(np.minimum(nearest_sq, last_sq)) - radius, cap)

        aim, detour = self.aim(points, has_return, state, target)
        # The horizon's end, in the world frame.
        hx, hy = rollouts[:, :, self.n_hold], rollouts[:, :, k + self.n_hold]
        ex, ey = aim[:, 0, None] - hx, aim[:, 1, None] - hy
        alpha = np.where(
            (ex != 0) | (ey != 0), wrap_angle(np.arctan2(ey, ex) - rollouts[:, :, -2]), 0.0
        )
        heading = np.pi - np.abs(alpha)
        # A rollout that passes through the target ends there (the run ends at the goal).
        tx, ty = target[:, 0, None, None] - x0, target[:, 1, None, None] - y0
        near = np.hypot(tx[:, 0, 0], ty[:, 0, 0]) <= extent + p.robot.goal_tolerance
        if near.any():
            px = rollouts[near, :, :k] - x0[near]
            py = rollouts[near, :, k : 2 * k] - y0[near]
            gap = _passage(px, py, tx[near], ty[near])
            heading[near] = np.where(gap < p.robot.goal_tolerance, np.pi, heading[near])
        # Back to the grid order: ties go to the first sample in it.
        order = self._column_of_sample
        admissible, heading, clearance = (
            admissible[:, order],
            heading[:, order],
            clearance[:, order],
        )
        speed = np.maximum(commands[..., Input.V_CMD], 0.0)

        # Each term over its sum on the admissible samples (0 where that sum is 0), weighted.
        total = np.zeros_like(speed)
        for weight, term in (
            (p.alpha_heading, heading),
            (p.alpha_clearance, clearance),
            (p.alpha_speed, speed),
        ):
            sums = np.sum(term, axis=1, where=admissible)
            # A sum below 1e-300 (a subnormal speed) is 0: weight / sums would overflow.
            total += (
                np.divide(weight, sums, out=np.zeros_like(sums), where=sums >= 1e-300)[:, None]
                * term
            )
        score = np.where(admissible, p.sigma * total, -np.inf)
        ok = np.any(admissible, axis=1, keepdims=True)[:, 0]
        # Ties go to the first sample in grid order. A tie is a score within TIE_RTOL of the
        # best: mirror images in a symmetric world score equal up to rounding, and which of
        # them wins must not hang on the last bit of a sum.
        top = np.max(score, axis=1, keepdims=True)
        tied = score >= top - TIE_RTOL * np.abs(top)
        best = np.where(ok, np.argmax(tied, axis=1), -1)
        chosen = np.where(ok[:, None], commands[np.arange(n), np.maximum(best, 0)], 0.0)
        return DWAPlan(
            window=window,
            commands=commands,
            trajectories=np.empty((n, 0, k, 5)),  # plan() rolls them out
            admissible=admissible,
            heading=heading,
            clearance=clearance,
            speed=speed,
            score=score,
            best=best,
            command=chosen,
            aim=aim,
            detour=detour,
        )

    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], DWAClassicMemory]:
        """The plan held or made anew (every plan_every ticks), before the emergency stop."""
        cmd, scan, state, target, memory = tick
        p, x = self.params, _states(state)
        tgt = np.asarray(target, dtype=float)
        n = cmd.shape[0]
        valid = (
            np.all(np.isfinite(scan.poses), axis=1)
            & np.all(np.isfinite(x), axis=1)
            & np.all(np.isfinite(cmd), axis=1)
            & np.all(np.isfinite(tgt), axis=1)
        )
        points, has_return = scan.points, ~scan.no_return
        if p.follow_command:
            speed = np.maximum(np.abs(x[:, _V]), p.robot.v_max)
            reach = speed * (p.horizon + 1.0 / self.decay) + p.robot.robot_radius + p.margin
            qx, qy = points[..., 0] - x[:, _X, None], points[..., 1] - x[:, _Y, None]
            active = np.any(has_return & (qx * qx + qy * qy <= (reach * reach)[:, None]), axis=1)
        else:
            active = np.ones(n, dtype=bool)
        active &= valid
        due = active & (~memory.active | (memory.age + 1 >= self.plan_every))
        held_command = memory.command
        if p.follow_command:
            # A held plan faster than the controller now asks is slowed along its own arc:
            # v and ω scaled alike keep the curvature (with equal actuator rates the lag keeps
            # it too), so the robot stops sooner on the path the rollout admitted, and the
            # plan waits for its period instead of being made again every tick.
            held, v_cmd = held_command[:, Input.V_CMD], cmd[:, Input.V_CMD]
            bound = np.where(held > 0, np.maximum(v_cmd, 0.0), np.minimum(v_cmd, 0.0))
            moving = held != 0
            factor = np.where(moving, np.clip(bound / np.where(moving, held, 1.0), 0.0, 1.0), 1.0)
            held_command = held_command * factor[:, None]
            # held * (bound / held) may round one ulp past the bound: never faster than asked.
            v = held_command[:, Input.V_CMD]
            held_command[:, Input.V_CMD] = np.where(
                held > 0,
                np.minimum(v, np.maximum(bound, 0.0)),
                np.maximum(v, np.minimum(bound, 0.0)),
            )

        keep = active[:, None]
        out = np.where(keep, held_command, cmd)
        age = np.where(active, memory.age + 1, 0)
        n_adm = np.where(active, memory.n_admissible, 0)
        score = np.where(active, memory.score, 0.0)
        clearance = np.where(active, memory.clearance, np.inf)
        detour = np.where(active, memory.detour, 0.0)
        blocked = active & memory.blocked
        rows = np.flatnonzero(due)
        if rows.size == n:  # every robot plans: no copies
            plan = self._plan(cmd, points, has_return, x, tgt)
        elif rows.size:
            plan = self._plan(cmd[rows], points[rows], has_return[rows], x[rows], tgt[rows])
        if rows.size:
            ok, pick = plan.best >= 0, (np.arange(rows.size), np.maximum(plan.best, 0))
            out[rows] = plan.command
            age[rows] = 0
            n_adm[rows] = plan.admissible.sum(axis=1)
            score[rows] = np.where(ok, plan.score[pick], 0.0)
            clearance[rows] = np.where(ok, plan.clearance[pick], 0.0)
            detour[rows] = plan.detour
            blocked[rows] = ~ok
        bad = ~valid  # a non-finite input: the stop, at once
        if bad.any():
            out[bad], age[bad], n_adm[bad], score[bad], clearance[bad] = 0.0, 0, 0, 0.0, 0.0
            detour[bad], blocked[bad] = 0.0, True
        return out, DWAClassicMemory(
            command=out,
            age=age,
            active=active | bad,
            replanned=due | bad,
            n_admissible=n_adm,
            score=score,
            clearance=clearance,
            detour=detour,
            blocked=blocked,
            stopped=np.zeros(n, dtype=bool),
        )


def _states(state: NDArray[np.float64]) -> NDArray[np.float64]:
    x = np.asarray(state, dtype=float)
    if x.ndim != 2 or x.shape[1] < len(State):
        raise ValueError(f"DWAClassic: state must have shape (n, 5), got {x.shape}")
    return x[:, : len(State)]


def _passage(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    tx: NDArray[np.float64],
    ty: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Closest distance from each polyline ``(m, S, K)`` to its robot's point ``(m, 1, 1)``."""
    ax, ay = px[:, :, :-1], py[:, :, :-1]
    sx, sy = px[:, :, 1:] - ax, py[:, :, 1:] - ay
    rx, ry = tx - ax, ty - ay
    length_sq = sx * sx + sy * sy
    t = np.clip((rx * sx + ry * sy) / np.where(length_sq > 0, length_sq, 1.0), 0.0, 1.0)
    gx, gy = rx - t * sx, ry - t * sy
    return np.sqrt(np.min(gx * gx + gy * gy, axis=2))
