"""The OSQP safety filter ``qp`` of SPEC §4: the dynamic window posed as a quadratic programme.

Each tick the filter changes the command as little as possible::

    minimise   (v - v_nom)² + w_ω (ω - ω_nom)²
    subject to |v| <= v_max, |ω| <= ω_max,
               h_i(x⁺(u)) >= (1 - γ) h_i(x)        for every return i within r_det

with ``x⁺(u)`` the model's RK4 step (:func:`toolbox.model.rk4`, the very step the simulator
takes) and ``h_i`` a clearance to return ``i``.

**The barrier.** A barrier on the distance alone cannot be held: the command reaches ``v``
only through (4), so within one tick ``v_cmd`` moves the position by about
``k_act dt² / 2 ≈ 0.001`` m per m/s, and the distance has relative degree two. What the
barrier keeps clear instead is everything the disc sweeps if the robot is stopped now: the
*stopping path*. Under ``u = 0``, (4)-(5) give ``v(t) = v e^{-a t}`` and ``ω(t) = ω e^{-b t}``
with ``a = k_act + β_lin`` and ``b = k_act + β_ang``, any ``a`` and ``b``. With the share of
roll still to come ``w = e^{-a t}`` (1 now, 0 at rest), ``s = v / a``, ``φ = ω / b`` and
``r = b / a``, the heading is ``θ(w) = θ + φ (1 - w^r)`` and the path is::

    p(w) = p + s ∫_w^1 e^{i θ(w')} dw'
         = p + s e^{i(θ + φ)} Σ_n (-iφ)^n / n! (1 - w^{rn+1}) / (rn + 1)

(complex notation for the plane), a series whose tail after ``K = 16`` terms is at most
``|s| |φ|^K / K! / (1 - |φ| / (K + 1))`` (0.5 mm at ``|φ| = 4``, nothing at SPEC's 0.4).
:func:`sweep_function` takes the points ``V_j = p(1 - j/N)``, ``j = 0..N`` (``N`` =
:data:`STOP_SEGMENTS`): ``V_0`` is the robot, ``V_N = P`` its rest point, ``ψ = θ + φ`` its
heading at rest. Between two of them the path has length ``l = |s| / N`` and turns
``δ_j = |φ| (w_j^r - w_{j+1}^r)``; its heading stays within ``δ_j`` of its chord's direction,
so its distance to the chord is at most ``l δ_j / 4`` (the offset ``y(σ) = ∫ sin(θ - θ_c)``
vanishes at both ends and grows by at most ``δ`` per unit length on either side of its
extremum), and ``l / 2`` whatever ``δ_j``. The tube around the polyline inflated by
``e = max_j l δ_j / 4`` plus the series' tail holds the whole path. ``P`` and ``ψ`` are
constants of the stopped motion, so a barrier on the path alone only brakes (``ω_cmd`` moves
``P`` by about 0.001 m per tick); ahead of ``P`` along ``ψ`` lies the steering *capsule* of
length ``L(v) = min(capsule_max, capsule_min + capsule_time max(v, 0))``, which ``ω_cmd``
swings by about 0.02 rad per tick and rad/s::

    h_i(x) = min(min_j dist(q_i, [V_j, V_j+1]) - e, dist(q_i, [P, P + L ψ̂])) - (R + margin)

**The claim.** ``h_i(x) >= 0`` for every return means the stopping path's disc keeps
``margin`` from every return, whatever the robot: from such a state the stop keeps the disc
clear of the surfaces the returns show, to the margin's terms below. A state's stopping path
from one tick later under the stop is the tail of its own, so the true clearance of the
stopping path never decreases under the stop; ``h`` itself may move by the polyline's
re-sampling, less than ``2 e`` (zero at rest). ``v_cmd`` moves ``s`` by ``k_act dt / a ≈
0.019`` m per m/s within one tick: the barrier has relative degree one.

**The rows.** The condition is linearised in ``u`` at the stop ``u = 0`` (not at the nominal
command as SPEC words it: the prototype's linearisation at a nominal 1 m/s aimed at an
obstacle made the QP infeasible where the nonlinear problem was not, 636 fallback ticks
against 1)::

    g_i · u >= b_i,   g_i = ∇_x h_i(x⁺(0)) · ∂x⁺/∂u,   b_i = (1 - γ) h_i(x) - h_i(x⁺(0))

``h_i`` is the clearance of ``q_i`` to the sweep of the state (:func:`sweep_function`,
:func:`clearance_function`), so the chain rule splits ``g_i`` into
``∂clearance_i/∂sweep``, per return, and ``∂sweep(x⁺(u))/∂u``, per robot: CasADi's
Jacobian through the RK4 step, computed once per robot and tick (its trigonometry and series
are most of the barrier's cost; per return only the segment distances remain). Nothing is
derived by hand. Each bound is capped at what the stop achieves (``b_i <= 0``) and, for a row
that starts at ``h >= 0``, relieved by ``relief`` (0.1 mm): the stop is then always feasible
with room around it (rows of opposite gradient capped at exactly 0 leave ``u = 0`` the only
feasible point, and ADMM runs to its iteration limit there). The relief lets such a row sink
at most to ``-relief / γ = -0.5 mm`` to first order, and the nonlinear check below keeps it
at 0. **A row below zero** (a robot inside its margin, or a return a new scan shows inside
it) gets no relief, and a command other than the stop is applied only if
``h_i(x⁺(u)) >= h_i(x)``: such a row recovers and never sinks. The surface between two rays
may lie nearer than the returns, so the rule also holds on each such return's two *flanks*
(:func:`_flanks`: the return turned about the robot's centre by half a ray spacing and the
scan's offset), with rows of the stopping path; moving off both flanks is moving off the
surface's nearest point wherever between the rays it lies. So a robot inside its margin moves
out, never in (checked on every nominal command of such a robot, not only on solved ones).
Rows that cannot bind anywhere in the box (``-|g_v| v_max - |g_ω| ω_max
>= b_i``) are dropped exactly; the others are scaled to unit gradient, so a row's violation
reads in m/s.

**The margin** (:attr:`toolbox.params.QPParams.margin_m`, derived unless given) is the sum of
what the returns do not show, with ``σ = sin(π / n_rays)``:

- *The silhouette*: beyond an obstacle's outermost return its surface may reach half a ray
  spacing sideways, ``σ r`` at range ``r``. The robot must see an obstacle by the time its
  stopping tube reaches it, at :attr:`~toolbox.params.QPParams.sight_range` ``ρ_s = R + m +
  v_max / a + v_max sight_time`` from the newest scan's pose: the term is ``σ ρ_s``
  (22 mm for SPEC's robot, 36 mm at v_max 2 m/s).
- :data:`toolbox.params.MARGIN_FIXED` (2 mm): a circle's bulge between two returns
  (``ρ - sqrt(ρ² - (σ r)²)``, under 1 mm at SPEC's robot for ``ρ >= 0.15`` m), the
  deviation of RK4's discrete roll from the exact stopping path (measured below 0.1 mm
  across the envelope), and the solver's tolerances and relief.

``m = σ ρ_s + MARGIN_FIXED`` is solved for ``m`` (24.7 mm for SPEC's robot and 72 rays).
Returns are used out to :attr:`~toolbox.params.QPParams.return_range`, ``r_det`` or farther
for a robot whose stopping path reaches beyond it. The held scan's returns are kept as world
points from the pose they were taken at, so they stay exact for static obstacles while the
robot moves. (The linearisation's own error is not left to the margin: every solution is
checked on the nonlinear barrier, below.)

**The envelope.** The claim is made for every robot of :class:`toolbox.avoidance.envelope.
Envelope` (v_max 0.2-2 m/s, ω_max 0.5-4 rad/s, k_act 1-20 1/s, β_lin and β_ang 0-1 1/s),
for static circles and surfaces no smaller than
:func:`toolbox.avoidance.envelope.min_obstacle_radius` (the ray spacing at the sight range:
0.023 m for SPEC's robot), from starts with the disc clear, and under SPEC §8's faults at
the fault table's severities (held scans and the stop on untrusted rays), and checked
against the true geometry in the comparison report. Outside it what still holds: the stop is
always feasible, every applied command keeps ``h`` of the returns the filter has, and a row
below zero never sinks; what is lost is that the returns show every surface in time. A
thinner pole can fall between two rays; a moving obstacle is not modelled; and a slower
actuator stops over metres, farther than its margin was derived for (the report runs the
checks beyond the envelope too: the barrier models what the scan shows, not what it hides).

**The shadows.** A slow actuator's stop at speed runs over a metre and turns by up to
``ω / b`` (2 rad and more at k_act 1 1/s): it can curl around a circle into the region
behind it, which no return shows (the claim's check found a stop 73 mm into a circle from a
state with every ``h >= 0`` on the returns). Behind each silhouette the scan draws the edge
of its shadow, the next free ray from the silhouette's range on, and the stopping path's row
holds on points along it (:func:`shadow_points`): a path cannot cross into a shadow. A
straight stop runs along a ray and never crosses one, so the shadows bind on curled stops
only.

**Solver.** One OSQP problem per robot, set up on its first solve and kept for the run, with a
fixed sparsity (two command variables and the slack, the box rows and ``max_rows`` barrier
rows: the binding rows most violated by the nominal command; every binding row is post-
checked), then an update and a warm-started solve each tick (:class:`toolbox.warm_qp.WarmQP`:
OSQP's own update and solve calls without its Python layer's per-call bookkeeping, which
cost half the time of a solve here; the public ``solve(raise_error=False)`` where the
extension is not found); a tick
whose nominal command already satisfies every row is not solved at all (the QP's minimum is
then the nominal command itself). Statuses are compared by name. Tolerances: ``eps_abs =
eps_rel = 1e-4`` with polishing (OSQP's default 1e-3 without polishing returns solutions that
break rows by about 1e-3; the polished solution solves the active set's equations exactly),
termination checked every 5 iterations (the default ``check_termination = 25`` rounds every
solve up to a multiple of 25 iterations), a fixed ``adaptive_rho_interval`` (OSQP's default
adapts rho after a share of the setup *time*, which would make runs depend on the machine's
load), no scaling (the rows are normalised here). Every solution is post-checked against the
box and the rows with ``check_tol``; one that fails is treated as unsolved.

**Fallbacks.** The hard QP; if it fails, the same problem with one slack ``s >= 0`` on every
barrier row, priced ``slack_penalty`` (an exact penalty: it equals the hard QP whenever that
is feasible); if that fails too, the stop ``u = (0, 0)``. A non-finite state, pose or command
gives the stop with status ``invalid_input``; a non-finite or out-of-limits range is a return
at ``range_min`` (SPEC §8, :attr:`toolbox.sensors.Scan.conservative`). An unsolved ``x`` is
never applied. A solution is then checked on the nonlinear barrier,
``h_i(x⁺(u)) >= min((1 - γ) h_i(x), h_i(x⁺(0))) - relief`` and never below 0 where
``h_i(x) >= 0``, never below ``h_i(x)`` where ``h_i(x) < 0`` (one mapped CasADi call for
every return); one that breaks it (the linearisation's second-order term, at most a few mm)
is scaled toward the stop to the largest of a few scales that passes (status
``backtracked``), the stop itself where none does. So ``h >= 0`` is forward invariant tick by
tick, not only to first order, to the polyline's re-sampling under the stop.

**Deadlock.** Barriers that only brake never collide but stop the robot at the first obstacle
in its way, and a head-on approach is symmetric. With ``break_symmetry`` (default on) a small
rule acts on the *nominal* command before the QP: when the QP cut ``v`` below ``held_ratio``
of ``v_nom`` on the last tick, the nominal ``ω`` becomes ``turn_rate`` toward the freer side
(the side, left or right of the heading, whose nearest return is farther; ties go left),
and that side is kept for ``side_memory`` seconds after the robot was last held so that it
does not dither; held for ``stuck_time`` seconds, it backs off at ``back_off_speed`` for
``back_off_time`` seconds. The QP still has the last word, so the rule cannot make the robot
unsafe, but it makes the filter no longer strictly minimal-intervention on the ticks it acts.

Examples
--------
>>> from toolbox.sensors import lidar_scan
>>> f = SafetyFilter()
>>> state = np.array([[0.0, 0.0, 0.0, 1.0, 0.0]])          # 1 m/s toward a wall
>>> scan = lidar_scan(state[:, :3], [[1.0, 0.0, 0.3]])       # surface 0.7 m ahead
>>> cmd, mem = f.step(np.array([[1.0, 0.0]]), scan, state, np.array([[5.0, 0.0]]), f.init(1))
>>> STATUSES[int(mem.status[0])], bool(cmd[0, 0] < 1.0)
('solved', True)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, ClassVar, NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from toolbox.avoidance.base import ScanFilter, Tick, emergency_stop, filter_params
from toolbox.cache import cached
from toolbox.codegen import CEntry, c_entry, compile_function
from toolbox.geometry import Input, State, check_robots
from toolbox.kernels import (
    qp_binding,
    qp_compiled_rows,
    qp_pairs,
    qp_rows,
    qp_symmetry,
    qp_tail,
)
from toolbox.model import MappedFunction, Model, check_model, model_key, rk4
from toolbox.params import QPParams
from toolbox.sensors import Scan
from toolbox.warm_qp import WarmQP

__all__ = [
    "STATUSES",
    "QPPlane",
    "QPSolution",
    "RobotQP",
    "SafetyFilter",
    "SafetyFilterMemory",
    "barrier_function",
    "barrier_rows",
    "clearance_function",
    "qp_plane",
    "shadow_points",
    "sweep_function",
]

#: What the filter did on a tick, in the order of the codes logged as ``status``:
#: ``nominal`` (the command satisfied every row; no solve), ``solved`` (the hard QP),
#: ``slack`` (the slack QP), ``stop`` (both failed), ``invalid_input`` (a non-finite input),
#: ``backtracked`` (a solution broke the nonlinear barrier and was scaled toward the stop).
STATUSES = ("nominal", "solved", "slack", "stop", "invalid_input", "backtracked")
_NOMINAL, _SOLVED, _SLACK, _STOP, _INVALID, _BACKTRACKED = range(len(STATUSES))
#: Scales of a solved command toward the stop tried by ``_backtrack``, largest first.
_SCALES = np.array([1.0, 0.99, 0.97, 0.94, 0.9, 0.8, 0.65, 0.5, 0.3, 0.15, 0.0])
#: Round-off allowed in the nonlinear check [m].
_NONLINEAR_TOL = 1e-9
#: Rows with ``g · u - b`` below this count as active [m/s] (normalised rows).
_ACTIVE_TOL = 1e-6


#: Segments of the polyline through the stopping path (its vertices at equal shares of the
#: remaining roll). The tube around it is inflated by the chord bound of the module
#: docstring, ``|s| max_j δ_j / (4 N)``: with 6 segments 0.5 mm for SPEC's robot at full speed
#: and turn, 3 cm at the envelope's fastest corner (v 2 m/s, ω 4 rad/s, k_act 5 1/s).
STOP_SEGMENTS = 6
#: Terms of the series of the stopping path's vertices (the tail bound is in the tube).
_SERIES_TERMS = 16
#: Length of the sweep vector: the N + 1 vertices, the tube's inflation, the unit heading at
#: rest and the capsule's length.
SWEEP_SIZE = 2 * (STOP_SEGMENTS + 1) + 4


def sweep_function() -> ca.Function:
    """The region the barrier keeps clear for a state, a CasADi function.

    The stopping path of the module docstring as a polyline of :data:`STOP_SEGMENTS`
    segments through exact points of the path (to the series' tail, bounded), the tube's
    inflation ``e`` that covers the path between them, and the steering capsule ahead of
    the rest point. Inputs: the state ``x`` (5), the model parameters ``p = [k_act, β_lin,
    β_ang]`` (3) and ``c = [d_safe, capsule_min, capsule_max, capsule_time]`` (4). Output
    (:data:`SWEEP_SIZE`): the vertices ``V_0 = p, ..., V_N = P`` [m], ``e`` [m], the unit
    heading at rest ``ψ̂`` and the capsule's length ``L`` [m].

    Returns
    -------
    casadi.Function
        ``sweep(x, p, c) -> sweep``.

    Examples
    --------
    >>> sw = np.asarray(sweep_function()([0, 0, 0, 0.51, 0], [5, 0.1, 0.1], [0.22, 0.1, 0.5, 0.4]))
    >>> np.round(sw[-6:-4].ravel(), 6), round(float(sw[-1, 0]), 6)  # rest point, capsule
    (array([0.1, 0. ]), 0.304)
    """
    x = ca.SX.sym("x", 5)
    p = ca.SX.sym("p", 3)
    c = ca.SX.sym("c", 4)
    l_min, l_max, l_time = c[1], c[2], c[3]
    theta, v, omega = x[State.THETA], x[State.V], x[State.OMEGA]
    a, b = p[0] + p[1], p[0] + p[2]
    s = v / a  # signed roll [m]
    phi = omega / b  # turn [rad]
    r = b / a
    end = theta + phi  # heading at rest
    ce, se = ca.cos(end), ca.sin(end)
    n_seg, terms = STOP_SEGMENTS, _SERIES_TERMS
    coef = [phi**n / math.factorial(n) for n in range(terms)]
    verts = [x[State.X], x[State.Y]]
    z_prev = ca.SX(1.0)
    dev = ca.SX(0.0)
    for j in range(1, n_seg + 1):
        w = 1.0 - j / n_seg
        z = ca.exp(r * math.log(w)) if w > 0 else ca.SX(0.0)  # w^r
        # I_n = ∫_w^1 t^(r n) dt = (1 - w z^n) / (r n + 1), A the real, B the imaginary part
        # of Σ (-iφ)^n / n! I_n.
        big_a, big_b, zn = ca.SX(0.0), ca.SX(0.0), ca.SX(1.0)
        for n in range(terms):
            term = coef[n] * (1 - w * zn) / (r * n + 1)
            if n % 2 == 0:
                big_a += term if n % 4 == 0 else -term
            else:
                big_b += term if n % 4 == 1 else -term
            zn = zn * z
        verts += [
            x[State.X] + s * (ce * big_a + se * big_b),
            x[State.Y] + s * (se * big_a - ce * big_b),
        ]
        # The path between two vertices: length |s| / N, turning δ = |φ| (z_prev - z); it
        # stays within l δ / 4 of its chord while δ <= π/2, within l / 2 always.
        length = ca.fabs(s) / n_seg
        delta = ca.fabs(phi) * (z_prev - z)
        dev = ca.fmax(dev, ca.if_else(delta <= np.pi / 2, length * delta / 4, length / 2))
        z_prev = z
    aphi = ca.fabs(phi)
    # Tail of the series from n = terms on: |s| |φ|^K / K! / (1 - |φ| / (K + 1)), valid for
    # |φ| < K + 1; beyond that the crude bound of twice the path's length.
    tail = ca.if_else(
        aphi < terms / 2,
        ca.fabs(s) * aphi**terms / math.factorial(terms) / (1 - aphi / (terms + 1)),
        2 * ca.fabs(s),
    )
    length = ca.fmin(l_max, l_min + l_time * ca.fmax(v, 0))
    sweep = ca.vertcat(*verts, dev + tail, ce, se, length)
    return ca.Function("sweep", [x, p, c], [sweep], ["x", "p", "c"], ["sweep"])


def clearance_function(split: bool = False) -> ca.Function:
    """The clearance of a return to the swept region, the barrier ``h`` of the module docstring.

    ``h = min(min_j dist(q, [V_j, V_j+1]) - e, dist(q, [P, P + L ψ̂])) - d_safe``. Inputs:
    the return ``q = [x, y]`` in the world frame (2), the sweep of :func:`sweep_function`
    (:data:`SWEEP_SIZE`) and ``c`` (4, as there). Output: ``h`` [m].

    Parameters
    ----------
    split : bool
        Return the two parts ``[h_path, h_capsule]`` (the stopping path's and the capsule's
        clearance, each less ``d_safe``) instead of their minimum: the filter holds a row for
        each, so that a return below zero on one part cannot let the other sink.

    Returns
    -------
    casadi.Function
        ``clearance(q, sweep, c) -> h``.

    Examples
    --------
    >>> h = clearance_function()
    >>> sweep = sweep_function()([0, 0, 0, 0, 0], [5, 0.1, 0.1], [0.22, 0.1, 0.5, 0.4])
    >>> round(float(h([1.0, 0.5], sweep, [0.22, 0.1, 0.5, 0.4])), 6)  # at rest: to (0.1, 0)
    0.809563
    """
    q = ca.SX.sym("q", 2)
    sweep = ca.SX.sym("sweep", SWEEP_SIZE)
    c = ca.SX.sym("c", 4)
    n_seg = STOP_SEGMENTS
    vert = [(sweep[2 * j], sweep[2 * j + 1]) for j in range(n_seg + 1)]
    inflate = sweep[2 * n_seg + 2]
    ex, ey, length = sweep[2 * n_seg + 3], sweep[2 * n_seg + 4], sweep[2 * n_seg + 5]

    def sq_dist(ax: Any, ay: Any, bx: Any, by: Any) -> Any:
        # The squared distance of q to the segment [a, b]; 1e-18 m² keeps a segment of zero
        # length (the robot at rest) a point.
        dx, dy = bx - ax, by - ay
        t = ca.fmin(ca.fmax(((q[0] - ax) * dx + (q[1] - ay) * dy) / (dx**2 + dy**2 + 1e-18), 0), 1)
        return (q[0] - ax - t * dx) ** 2 + (q[1] - ay - t * dy) ** 2

    # 1e-12 m² keeps the gradient finite for a return exactly on a segment (h < 0 there).
    path = ca.sqrt(sq_dist(*vert[0], *vert[1]) + 1e-12)
    for j in range(1, n_seg):
        path = ca.fmin(path, ca.sqrt(sq_dist(*vert[j], *vert[j + 1]) + 1e-12))
    px, py = vert[-1]
    ahead = ca.sqrt(sq_dist(px, py, px + length * ex, py + length * ey) + 1e-12)
    parts = ca.vertcat(path - inflate, ahead) - c[0]
    if split:
        return ca.Function("clearances", [q, sweep, c], [parts], ["q", "sweep", "c"], ["h"])
    h = ca.fmin(parts[0], parts[1])
    return ca.Function("clearance", [q, sweep, c], [h], ["q", "sweep", "c"], ["h"])


def barrier_function() -> ca.Function:
    """The barrier ``h(x, p, q, c)`` of the module docstring, a CasADi function.

    The clearance (:func:`clearance_function`) of the return ``q`` to the sweep of ``x``
    (:func:`sweep_function`): its stopping path and the capsule ahead of its rest point.
    Inputs: the state ``x`` (5), the model parameters ``p = [k_act, β_lin, β_ang]`` (3), the
    return ``q = [x, y]`` in the world frame (2) and ``c = [d_safe, capsule_min,
    capsule_max, capsule_time]`` (4), with ``d_safe = robot_radius + margin``. Output: ``h`` [m].

    Returns
    -------
    casadi.Function
        ``h(x, p, q, c) -> h``.

    Examples
    --------
    >>> h = barrier_function()
    >>> c = [0.22, 0.1, 0.5, 0.4]
    >>> float(h([0, 0, 0, 0, 0], [5, 0.1, 0.1], [1.0, 0.0], c))  # at rest: 1 - 0.1 - 0.22
    0.68
    >>> round(float(h([0, 0, 0, 0.51, 0], [5, 0.1, 0.1], [1.0, 0.0], c)), 6)  # rolls 0.1, L 0.304
    0.376
    """
    x = ca.SX.sym("x", 5)
    p = ca.SX.sym("p", 3)
    q = ca.SX.sym("q", 2)
    c = ca.SX.sym("c", 4)
    h = clearance_function()(q, sweep_function()(x, p, c), c)
    return ca.Function("barrier", [x, p, q, c], [h], ["x", "p", "q", "c"], ["h"])


@dataclass(frozen=True)
class _RowFunctions:
    """The CasADi pieces of the rows.

    What depends on the robot alone is computed once per robot: the sweep now and after a
    tick of the stop, with that sweep's Jacobian in ``u`` through the RK4 step (its
    trigonometry and series are most of the barrier's cost). Per (robot, return) pair only
    the clearance to the sweep and its gradient are, and the chain rule joins the two.
    """

    robot_sweeps: ca.Function  # (x, p, c) -> [sweep(x), sweep(x⁺(0)), vec ∂sweep(x⁺(u))/∂u]
    pair_rows: ca.Function  # (q, sweeps, c) -> (h(x), h(x⁺(0)), g), each for both parts
    sweeps_after: ca.Function  # (x, u, p, c) -> sweep(x⁺(u)), for the nonlinear check
    clearance: ca.Function  # (q, sweep, c) -> [h_path, h_capsule]


def _row_functions(dt: float, model: Model) -> _RowFunctions:
    step = rk4(model, dt)
    sweep, clearance = sweep_function(), clearance_function(split=True)
    x, u, p = model.x, model.u, model.p
    c = ca.SX.sym("c", 4)
    sweep_next = sweep(step(x, u, p), p, c)
    zero = ca.DM.zeros(2)
    sweep1 = ca.substitute(sweep_next, u, zero)
    jac = ca.substitute(ca.jacobian(sweep_next, u), u, zero)  # CasADi's chain rule
    # Dense outputs: the buffer interface writes only structural nonzeros.
    robot_sweeps = ca.Function(
        "robot_sweeps",
        [x, p, c],
        [ca.densify(ca.vertcat(sweep(x, p, c), sweep1, ca.vec(jac)))],
    )
    size = SWEEP_SIZE
    q, sweeps = ca.SX.sym("q", 2), ca.SX.sym("sweeps", 4 * size)
    sw0, sw_stop = sweeps[:size], sweeps[size : 2 * size]
    jac_u = ca.reshape(sweeps[2 * size :], size, 2)
    h1 = clearance(q, sw_stop, c)
    # ∂h/∂sweep · ∂sweep(x⁺(u))/∂u, one row per part, written part by part.
    g = ca.vec(ca.mtimes(ca.jacobian(h1, sw_stop), jac_u).T)
    pair_rows = ca.Function("pair_rows", [q, sweeps, c], [clearance(q, sw0, c), h1, ca.densify(g)])
    sweeps_after = ca.Function("sweeps_after", [x, u, p, c], [ca.densify(sweep_next)])
    sw = ca.SX.sym("sweep", size)
    clear = ca.Function("clear", [q, sw, c], [clearance(q, sw, c)])
    return _RowFunctions(robot_sweeps, pair_rows, sweeps_after, clear)


def _row_expressions(dt: float, model: Model) -> _RowFunctions:
    # The virtual machine's functions, built once per (dt, model digest): compiled below.
    return cached(("qp_row_expressions", dt, model_key(model)), lambda: _row_functions(dt, model))


def _entries_for(dt: float, model: Model) -> tuple[CEntry, CEntry] | None:
    """The C entry points of ``robot_sweeps`` and ``pair_rows``, or None without a compiler.

    The libraries :func:`_rows_for` loads (the same generated C), for the loop of
    :func:`toolbox.kernels.qp_compiled_rows` to call.
    """

    def build() -> tuple[CEntry, CEntry] | None:
        fns = _row_expressions(dt, model)
        sweeps, rows = c_entry(fns.robot_sweeps), c_entry(fns.pair_rows)
        return None if sweeps is None or rows is None else (sweeps, rows)

    return cached(("qp_entries", dt, model_key(model)), build)


def _rows_for(dt: float, model: Model) -> _RowFunctions:
    # Per (dt, model digest) in toolbox.cache: two models never share a compiled row.
    def build() -> _RowFunctions:
        fns = _row_expressions(dt, model)
        # Compiled to C where a compiler is found (the same expressions: their results agree
        # with the virtual machine's to round-off, tested), else CasADi's virtual machine.
        compiled = [compile_function(getattr(fns, name)) for name in _RowFunctions.__annotations__]
        built = [c for c in compiled if c is not None]
        return _RowFunctions(*built) if len(built) == len(compiled) else fns

    return cached(("qp_rows", dt, model_key(model)), build)


def _mapped(kind: str, dt: float, n: int, model: Model) -> MappedFunction:
    # Mapping a CasADi function over a batch costs milliseconds (tens for large ones); one
    # mapped function per (kind, dt, size, model) serves every tick, sweep and check.
    key = ("qp_mapped", kind, dt, n, model_key(model))
    return cached(key, lambda: MappedFunction(getattr(_rows_for(dt, model), kind), n))


def _evaluate(function: MappedFunction, *args: Any) -> list[NDArray[np.float64]]:
    """Evaluate a mapped function of this module on arrays of its own shapes.

    Without :meth:`MappedFunction.__call__`'s checks and copies (a tenth of a tick for one
    robot): the outputs are the function's own buffers, valid until its next call.
    """
    for buffer, arg in zip(function.inputs, args, strict=True):
        buffer[...] = arg
    function.evaluate()
    return function.outputs


def _pairs(
    state: NDArray[np.float64],
    p: NDArray[np.float64],
    points: NDArray[np.float64],
    robot: NDArray[np.int_],
    c: NDArray[np.float64],
    dt: float,
    model: Model,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``h(x)``, ``h(x⁺(0))`` and ``g`` of the (robot, return) pairs, shapes (m, 2), (m, 2, 2).

    Per pair both parts of the barrier (the stopping path's, the capsule's), for the return
    ``points[j]`` (world frame) of robot ``robot[j]``. One mapped call per robot gives its
    sweeps and their Jacobian, one mapped call per pair the clearances and gradients.
    """
    m = robot.size
    if m == 0:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2, 2))
    (caps,) = _evaluate(_mapped("robot_sweeps", dt, state.shape[0], model), state, p, c)
    # Straight into the mapped function's own buffers; the padding rows keep whatever the
    # last call left there (finite, and never read).
    rows = _mapped("pair_rows", dt, _padded(m), model)
    q, sweeps, constants = rows.inputs
    q[:m] = points
    sweeps[:m] = caps[0] if caps.shape[0] == 1 else caps[robot]
    constants[...] = c
    rows.evaluate()
    r0, r1, rg = rows.outputs
    return r0[:m].copy(), r1[:m].copy(), rg[:m].reshape(m, 2, 2).copy()


def _flanks(
    state: NDArray[np.float64],
    poses: NDArray[np.float64],
    points: NDArray[np.float64],
    robot: NDArray[np.int_],
    n_rays: int,
    radius: float,
) -> NDArray[np.float64]:
    """The two flank points of each return of a row below zero, shape (m, 2, 2).

    Return ``q`` turned about the robot's centre ``c`` by ``±α``, ``α = π / n_rays +
    2 asin(min(1, d / R))`` with ``d`` the distance from ``c`` to the latest scan's pose (at
    most ``π / 2``). Of a surface's returns, the one nearest its nearest point lies within
    half a ray spacing of it as seen from the scan's pose, and within ``α`` as seen from
    ``c`` (each of the two directions turns by at most ``asin(d / R)`` between the two
    viewpoints, both points lying at least ``R`` from ``c``). A displacement ``δ`` of the
    centre that moves away from both flanks, ``δ · (c - f_±) >= 0``, lies within
    ``π / 2 - α`` of ``c - q`` and so within ``π / 2`` of the surface's outward normal: it does
    not close in on the surface, whichever point between the rays is nearest.
    """
    centre = state[robot, :2]
    d = np.hypot(*(centre - poses[robot, :2]).T)
    alpha = np.minimum(math.pi / n_rays + 2.0 * np.arcsin(np.minimum(1.0, d / radius)), math.pi / 2)
    rel = points - centre
    out = np.empty((robot.size, 2, 2))
    for j, sign in enumerate((1.0, -1.0)):
        ca_, sa = np.cos(sign * alpha), np.sin(sign * alpha)
        out[:, j, 0] = centre[:, 0] + ca_ * rel[:, 0] - sa * rel[:, 1]
        out[:, j, 1] = centre[:, 1] + sa * rel[:, 0] + ca_ * rel[:, 1]
    return out


def shadow_points(
    scan: Scan, params: QPParams, untrusted: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Points on the edges of the scan's shadows, shape (n, s, 2), and which are real, (n, s).

    Behind an obstacle's outermost return ``i`` the region between its ray and the next ray
    ``j`` that reads at least ``R`` farther (or nothing) is unseen from the range ``r_i`` on:
    the obstacle (or another) may fill it up to ray ``j``. A stopping path that curls into
    it crosses ray ``j`` between ``r_i`` and ``min(r_j, sight_range)``; points on that stretch
    every ``R`` (the first at ``r_i``) are barrier points of the stopping path's row (the
    capsule's row does not hold on them), so a path whose tube keeps ``R + margin`` from all
    of them cannot cross it: two neighbouring points are ``R`` apart, so a crossing passes
    within ``R / 2`` of one. Between two rays whose ranges differ by less than ``R`` the gap
    is narrower than ``2 (R + margin)`` wherever the tube can reach, and the two returns
    themselves keep the tube out. Straight stopping paths run along a ray and never cross
    one: the shadows bind on the curled stops of slow actuators (:mod:`.envelope`).

    Parameters
    ----------
    scan : Scan
        The scan (its conservative reading), ranges ``(n, k)``.
    params : QPParams
        Robot radius ``R`` and ``sight_range``.
    untrusted : ndarray of bool, shape (n, k), optional
        Rays that carry no position (no shadow is drawn behind them).

    Returns
    -------
    points : ndarray, shape (n, s, 2)
        World points [m] (``s`` the most any robot has; padding is NaN).
    valid : ndarray of bool, shape (n, s)
        The real ones.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> scan = lidar_scan(np.zeros((1, 3)), [[0.45, 0.0, 0.15]])   # a circle 0.3 m ahead
    >>> pts, ok = shadow_points(scan, QPParams())
    >>> int(ok.sum()) > 0, bool(np.all(np.hypot(*pts[ok].T) >= 0.3))
    (True, True)
    """
    radius, reach = params.robot.robot_radius, params.sight_range
    n, k = scan.ranges.shape
    r = np.where(scan.no_return, np.inf, scan.ranges)
    seen = ~scan.no_return if untrusted is None else ~scan.no_return & ~untrusted
    # (A return inside the disc, as one read at range_min, is no surface to go around.)
    seen &= (r < reach) & (r >= radius)
    offsets = radius * np.arange(math.ceil(reach / radius) + 1)
    whos, xs, ys = [], [], []
    for shift in (1, -1):
        r_j = np.roll(r, -shift, axis=1)  # ray j = i + shift
        with np.errstate(invalid="ignore"):  # inf - inf: neither ray has a return
            who, ray = np.nonzero(seen & (r_j - r >= radius))
        t = r[who, ray][:, None] + offsets  # (edges, points)
        ok = t < np.minimum(r_j[who, ray], reach)[:, None]
        angle = (scan.angles[(ray + shift) % k] + scan.poses[who, 2])[:, None]
        whos.append(np.broadcast_to(who[:, None], t.shape)[ok])
        xs.append((scan.poses[who, 0, None] + t * np.cos(angle))[ok])
        ys.append((scan.poses[who, 1, None] + t * np.sin(angle))[ok])
    owner = np.concatenate(whos)
    order = np.argsort(owner, kind="stable")
    owner = owner[order]
    counts = np.bincount(owner, minlength=n)
    column = np.arange(owner.size) - (np.cumsum(counts) - counts)[owner]
    pts = np.full((n, int(counts.max(initial=0)), 2), np.nan)
    pts[owner, column, 0] = np.concatenate(xs)[order]
    pts[owner, column, 1] = np.concatenate(ys)[order]
    valid = np.zeros(pts.shape[:2], dtype=bool)
    valid[owner, column] = True
    return pts, valid


def _padded(m: int) -> int:
    """A mapped call's size for ``m`` rows: a multiple of 8, of 32 from 64, then a power of 2.

    Multiples of 8 up to 64 rows, of 32 up to 256, powers of two beyond: so that a handful
    of sizes serve a whole run, and a call evaluates few padding rows (a pair's rows cost
    about a microsecond: rounding 33 pairs up to 64 doubled the call).
    """
    m = max(int(m), 1)
    if m <= 64:
        return -(-m // 8) * 8
    if m <= 256:
        return -(-m // 32) * 32
    return 1 << (m - 1).bit_length()


def barrier_rows(
    state: NDArray[np.float64],
    points: NDArray[np.float64],
    params: QPParams | None = None,
    *,
    parts: bool = False,
    model: Model | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The barrier and its linearised one-tick rows for a batch of robots and returns.

    Parameters
    ----------
    state : ndarray, shape (n, 5)
        States ``[x, y, θ, v, ω]``.
    points : ndarray, shape (n, k, 2)
        Returns in the world frame [m].
    params : QPParams, optional
        Robot, tick, margin and capsule; SPEC defaults when omitted.
    parts : bool
        Give both parts of the barrier, the stopping path's and the capsule's (the two rows
        the filter holds per return), on a last axis of length 2; otherwise ``h`` and
        ``h_stop`` are their minimum and ``g`` the gradient of the part that is lower after
        the stop.
    model : Model, optional
        The dynamics of the one-tick RK4 step the rows are linearised through (a user's
        model of the same state and input layout); SPEC's
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    h : ndarray, shape (n, k) or (n, k, 2)
        ``h_i(x)`` [m].
    h_stop : ndarray, shape (n, k) or (n, k, 2)
        ``h_i(x⁺(0))``, the barrier after one tick of the stop [m].
    g : ndarray, shape (n, k, 2) or (n, k, 2, 2)
        ``∂h_i(x⁺(u))/∂u`` at ``u = 0`` [m per (m/s), m per (rad/s)].

    Examples
    --------
    >>> h, h_stop, g = barrier_rows(np.array([[0, 0, 0, 0.5, 0.0]]), np.array([[[1.0, 0.0]]]))
    >>> bool(h_stop[0, 0] >= h[0, 0]), bool(g[0, 0, 0] < 0)  # the stop keeps h; v_cmd costs it
    (True, True)
    """
    p = filter_params(params, QPParams, "barrier_rows")
    checked = check_model(model, "barrier_rows")
    st = np.asarray(state, dtype=float)
    pts = np.asarray(points, dtype=float)
    if st.ndim != 2 or st.shape[1] < 5 or pts.ndim != 3 or pts.shape[::2] != (st.shape[0], 2):
        raise ValueError(
            f"barrier_rows: state must be (n, 5) and points (n, k, 2), got {st.shape} and "
            f"{pts.shape}"
        )
    n, k = pts.shape[:2]
    robot, ray = np.divmod(np.arange(n * k), k)
    h0, h1, g = _pairs(
        st[:, :5],
        p.robot.model_parameters,
        pts[robot, ray],
        robot,
        _barrier_constants(p),
        p.dt,
        checked,
    )
    if parts:
        return h0.reshape(n, k, 2), h1.reshape(n, k, 2), g.reshape(n, k, 2, 2)
    low = np.argmin(h1, axis=1)
    rows = np.arange(h1.shape[0])
    return (
        h0.min(axis=1).reshape(n, k),
        h1[rows, low].reshape(n, k),
        g[rows, low].reshape(n, k, 2),
    )


def _binding_rows(
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
    g: NDArray[np.float64],
    p: QPParams,
    box: NDArray[np.float64],
    keep: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """The rows ``g · u >= b`` of (robot, return) pairs: which can bind, and those normalised.

    ``keep`` (optional, one per row) leaves out the rows that are not barrier rows at all
    (the capsule's row of a shadow point or of a flank).

    Each bound is capped at what the stop achieves (``g · 0 = 0``) and, for a row that
    starts at ``h >= 0``, relieved by ``relief`` (a row below zero is not: it must not sink);
    a row that holds everywhere in the box (``-|g| · box >= b``) cannot bind and
    is dropped; the others are scaled to a unit gradient, so a violation reads in m/s.
    """
    # A row below zero gets no relief: h(x⁺) >= min((1 - γ) h(x), h(x⁺(0))) to first order,
    # so it recovers and never sinks (the stop is still feasible: its bound is <= 0).
    b = np.minimum((1.0 - p.gamma) * h0 - h1, np.where(h0 < 0, 0.0, -p.relief))
    bind = -(np.abs(g) @ box) < b
    if keep is not None:
        bind &= keep
    norm = np.hypot(g[bind, 0], g[bind, 1])
    return bind, g[bind] / norm[:, None], b[bind] / norm


def _barrier_constants(p: QPParams) -> NDArray[np.float64]:
    return np.array(
        [p.robot.robot_radius + p.margin_m, p.capsule_min, p.capsule_max, p.capsule_time]
    )


class QPSolution(NamedTuple):
    """What one robot's QP returned.

    Attributes
    ----------
    command : ndarray, shape (2,)
        The command to apply (the stop when nothing solved).
    status : int
        Code into :data:`STATUSES` (``solved``, ``slack`` or ``stop``).
    n_active : int
        Barrier rows active at the solution.
    iterations : int
        ADMM iterations of the solves made.
    seconds : float
        Wall time of OSQP's ``update`` and ``solve`` calls, summed over the attempts [s] (not
        deterministic).
    """

    command: NDArray[np.float64]
    status: int
    n_active: int
    iterations: int
    seconds: float = 0.0


class RobotQP:
    """One robot's OSQP problem, set up once with a fixed sparsity and updated every tick.

    Variables ``z = [v, ω, s]``; rows: ``v`` and ``ω`` in the box, ``s`` in ``[0, 0]`` (hard)
    or ``[0, ∞)`` (slack), and ``k`` barrier rows ``g_v v + g_ω ω + s >= b`` (an unused row
    has zero gradient and no lower bound).

    Parameters
    ----------
    k : int
        Barrier rows (one per ray).
    params : QPParams
        Box, weights, slack price and solver settings.

    Examples
    --------
    >>> qp = RobotQP(1, QPParams())
    >>> sol = qp.solve(np.array([[1.0, 0.0]]), np.array([0.3]), np.array([1.0, 0.0]))
    >>> STATUSES[sol.status], np.round(sol.command, 6)  # v >= 0.3 binds nothing; v <= 1
    ('solved', array([1., 0.]))
    """

    #: OSQP settings that are not parameters: fixed so that runs are reproducible.
    SETTINGS: ClassVar[dict[str, Any]] = {
        "verbose": False,
        "polishing": True,
        "warm_starting": True,
        "check_termination": 5,
        "adaptive_rho": True,
        "adaptive_rho_interval": 25,
        "scaling": 0,
    }

    def __init__(self, k: int, params: QPParams) -> None:
        self.k = int(k)
        self.params = params
        r = params.robot
        self.box = np.array([r.v_max, r.omega_max])
        m = 3 + self.k
        rows = np.arange(3, m)
        # CSC by columns v, ω, s: its box row first, then every barrier row (explicit zeros
        # keep the sparsity fixed, so an update never changes the structure).
        indices = np.concatenate([[0], rows, [1], rows, [2], rows])
        indptr = np.array([0, 1 + self.k, 2 + 2 * self.k, 3 + 3 * self.k])
        self._ax = np.ones(indices.size)
        a = sp.csc_matrix((self._ax.copy(), indices, indptr), shape=(m, 3))
        p_mat = sp.csc_matrix(np.diag([2.0, 2.0 * params.w_omega, 0.0]))
        p_mat = sp.triu(p_mat, format="csc")
        self._lo = np.concatenate([[-r.v_max, -r.omega_max, 0.0], np.full(self.k, -np.inf)])
        self._hi = np.concatenate([[r.v_max, r.omega_max, 0.0], np.full(self.k, np.inf)])
        self._q = np.array([0.0, 0.0, params.slack_penalty])
        self._slack_open = False
        self._seconds = 0.0
        self._solver = WarmQP(
            p_mat,
            self._q,
            a,
            self._lo,
            self._hi,
            eps_abs=params.eps_abs,
            eps_rel=params.eps_rel,
            max_iter=params.max_iter,
            **self.SETTINGS,
        )

    def _attempt(
        self,
        g: NDArray[np.float64],
        b: NDArray[np.float64],
        g_check: NDArray[np.float64],
        b_check: NDArray[np.float64],
        slack: bool,
    ) -> tuple[NDArray[np.float64] | None, int]:
        # The slack's price only in the slack QP: in the hard QP s is fixed at 0, and a 1e4
        # cost against that bound makes its dual 1e4 and ADMM crawl.
        self._q[2] = self.params.slack_penalty if slack else 0.0
        t0 = time.perf_counter()
        if slack != self._slack_open:  # the upper bounds change only with the mode
            self._hi[2] = np.inf if slack else 0.0
            self._solver.update(q=self._q, l=self._lo, u=self._hi, Ax=self._ax)
            self._slack_open = slack
        else:
            self._solver.update(q=self._q, l=self._lo, Ax=self._ax)
        solved, z, iters = self._solver.solve()
        self._seconds += time.perf_counter() - t0
        if not solved:
            return None, iters
        v, w, s = float(z[0]), float(z[1]), float(z[2])
        tol = self.params.check_tol
        # The post-check, with the stated tolerance: finite, the box, and every binding row
        # (the hard QP's), or, for the slack QP, the slack's sign and the rows it holds.
        if not (abs(v) <= self.box[0] + tol and abs(w) <= self.box[1] + tol):
            return None, iters  # also False for NaN
        if slack:
            ok = s >= -tol and bool(np.all(g[:, 0] * v + g[:, 1] * w + max(s, 0.0) >= b - tol))
        else:
            ok = bool(np.all(g_check[:, 0] * v + g_check[:, 1] * w >= b_check - tol))
        if not ok:
            return None, iters
        return np.array(
            [min(max(v, -self.box[0]), self.box[0]), min(max(w, -self.box[1]), self.box[1])]
        ), iters

    def solve(
        self,
        g: NDArray[np.float64],
        b: NDArray[np.float64],
        nominal: NDArray[np.float64],
        g_check: NDArray[np.float64] | None = None,
        b_check: NDArray[np.float64] | None = None,
    ) -> QPSolution:
        """Solve for the command nearest ``nominal`` that satisfies ``g u >= b`` and the box.

        Parameters
        ----------
        g : ndarray, shape (r, 2)
            Row gradients, ``r <= k`` (rows beyond ``r`` are unused).
        b : ndarray, shape (r,)
            Row bounds.
        nominal : ndarray, shape (2,)
            ``[v_nom, ω_nom]``.
        g_check, b_check : ndarray, optional
            The rows the solution is post-checked against (a superset of ``g``, ``b``);
            ``g``, ``b`` when omitted.

        Returns
        -------
        QPSolution
            ``solved`` (the hard QP), ``slack`` (the slack QP) or ``stop`` (neither passed the
            post-check; the command is ``(0, 0)``).
        """
        r = g.shape[0]
        if r > self.k or b.shape != (r,):
            raise ValueError(f"RobotQP: at most {self.k} rows with matching bounds, got {r}")
        k = self.k
        self._ax[1 : 1 + k] = 0.0
        self._ax[2 + k : 2 + 2 * k] = 0.0
        self._ax[1 : 1 + r] = g[:, 0]
        self._ax[2 + k : 2 + k + r] = g[:, 1]
        self._lo[3:] = -np.inf
        self._lo[3 : 3 + r] = b
        self._q[0] = -2.0 * nominal[0]
        self._q[1] = -2.0 * self.params.w_omega * nominal[1]
        self._seconds = 0.0
        gc = g if g_check is None else g_check
        bc = b if b_check is None else b_check
        iterations = 0
        for slack, status in ((False, _SOLVED), (True, _SLACK)):
            u, iters = self._attempt(g, b, gc, bc, slack)
            iterations += iters
            if u is not None:
                active = int(np.sum(gc @ u - bc <= _ACTIVE_TOL)) if bc.size else 0
                return QPSolution(u, status, active, iterations, self._seconds)
        return QPSolution(np.zeros(2), _STOP, 0, iterations, self._seconds)


@dataclass(frozen=True)
class _ScanReturns:
    """What the filter derives from one scan and the held scans, whatever the robot's state.

    A scan is held for several ticks (10 Hz against 50 Hz), so this is computed when a scan
    arrives and used until the next.
    """

    held_points: NDArray[np.float64] | None
    held_stamp: NDArray[np.float64] | None
    # The barrier points (n, c, 2): the latest scan's, the held ones, its shadows' (from
    # column `shadow_from` on); and those in use whatever the robot's pose (n, c).
    source: NDArray[np.float64]
    use: NDArray[np.bool_]
    shadow_from: int
    lost_at: tuple[NDArray[np.intp], NDArray[np.intp]] | None  # (robot, point) of the held
    # points the latest scan lacks (in use while within r_det of the robot), and those points
    lost_xy: NDArray[np.float64] | None
    blind: Scan | None  # the untrusted rays as returns, for the stop in their direction
    k: int = 0  # rays of the latest scan (the held points' columns start there)

    @cached_property
    def lost_flat(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """The held points the latest scan lacks: robot, column of ``source``, position."""
        if self.lost_at is None or self.lost_xy is None:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
        who, which = self.lost_at
        return (
            np.ascontiguousarray(who, dtype=np.int64),
            np.ascontiguousarray(self.k + which, dtype=np.int64),
            np.ascontiguousarray(self.lost_xy, dtype=np.float64).reshape(-1, 2),
        )


class _Workspace:
    """The run's OSQP problems, one per robot, and the held scan's returns (not logged)."""

    def __init__(self, n: int, k: int, params: QPParams) -> None:
        self.n, self.k, self.params = n, k, params
        # Set up on a robot's first solve: most robots of a sweep never need one.
        self._problems: dict[int, RobotQP] = {}
        self._scan_key: tuple[object, object] | None = None
        self._scan_returns: _ScanReturns | None = None
        #: What ``rule`` hands ``close`` within one step: valid robots, the finite nominal
        #: commands, this tick's back-off counts and last tick's hold counts.
        self.tail: tuple[NDArray[Any], ...] | None = None

    def returns(self, scan: Scan, memory: SafetyFilterMemory) -> _ScanReturns | None:
        """The returns derived last tick, if this tick has the same scan and held memory.

        Compared by identity: a scan is immutable once taken, and a batch compacted by the
        simulator (or any memory not returned by the last step) has new arrays, so it misses.
        """
        key = self._scan_key
        if key is not None and key[0] is scan and key[1] is memory.held_points:
            return self._scan_returns
        return None

    def keep(self, scan: Scan, returns: _ScanReturns) -> None:
        """Remember the returns derived from ``scan`` for the ticks that hold it."""
        self._scan_key = (scan, returns.held_points)
        self._scan_returns = returns

    def problem(self, i: int) -> RobotQP:
        """Robot ``i``'s OSQP problem, set up on first use and kept for the run."""
        if i not in self._problems:
            self._problems[i] = RobotQP(self.params.max_rows, self.params)
        return self._problems[i]


class SafetyFilterMemory(NamedTuple):
    """What the safety filter logs and remembers each tick, per robot (shape ``(n,)``).

    Attributes
    ----------
    status : ndarray of int8
        Code into :data:`STATUSES`.
    n_active : ndarray of int
        Barrier rows active at the solution (0 when not solved).
    n_rows : ndarray of int
        Barrier rows that could bind within the box.
    min_h : ndarray
        ``min_i h_i(x)`` over the returns within ``r_det`` (``inf`` with none) [m].
    intervention : ndarray
        ``|u - u_nom|``, the Euclidean change of the command [-].
    solve_time : ndarray
        Wall time of this robot's OSQP ``update`` and ``solve`` calls [s] (0 when not solved;
        not deterministic).
    iterations : ndarray of int
        ADMM iterations.
    held : ndarray of bool
        The QP cut ``v`` below ``held_ratio v_nom``.
    side : ndarray of int8
        The symmetry rule's side (+1 left, -1 right, 0 none).
    side_ticks, held_ticks, back_ticks : ndarray of int
        Ticks the side is still kept, ticks held in a row, ticks of backing off left.
    stopped : ndarray of bool
        SPEC's emergency stop zeroed ``v`` (only with ``QPParams.emergency_stop``).
    robot : ndarray of int
        Which of the run's robots each row is (its OSQP problem in ``workspace``), so that a
        batch compacted to the robots still running keeps every robot's warm start; not
        logged.
    workspace : object or None
        The run's OSQP problems (warm starts included), set up on the first step; not
        logged.
    held_points : ndarray, shape (n, held_scans + 2, n_rays, 2), or None
        World points of the trusted returns of the latest scans, newest first (NaN where a
        ray had none), then those kept beyond them until a scan holds evidence about them
        (``SafetyFilter._hold``); not logged.
    held_stamp : ndarray, shape (n,), or None
        Stamp (or, for a scan without one, the pose's x) of the newest held scan, to tell a
        new scan from the held one; not logged.
    """

    status: NDArray[np.int8]
    n_active: NDArray[np.int_]
    n_rows: NDArray[np.int_]
    min_h: NDArray[np.float64]
    intervention: NDArray[np.float64]
    solve_time: NDArray[np.float64]
    iterations: NDArray[np.int_]
    held: NDArray[np.bool_]
    side: NDArray[np.int8]
    side_ticks: NDArray[np.int_]
    held_ticks: NDArray[np.int_]
    back_ticks: NDArray[np.int_]
    stopped: NDArray[np.bool_]
    robot: NDArray[np.int_]
    workspace: _Workspace | None
    held_points: NDArray[np.float64] | None = None
    held_stamp: NDArray[np.float64] | None = None

    def unlogged(self) -> tuple[str, ...]:
        """Fields the simulator does not log per tick.

        Returns
        -------
        tuple of str
            Field names: the robot index, the OSQP workspaces, the held points and their stamps.
        """
        return ("robot", "workspace", "held_points", "held_stamp")


def _lost(points: NDArray[np.float64], scan: Scan) -> NDArray[np.bool_]:
    """Held world points the latest scan lacks, shape (n, m).

    A held point counts only where the latest scan's nearest ray toward it has no return
    or reads farther than the point by more than the arc between two rays at its distance:
    a return that scan lost (a dropout) or read too far (noise). Elsewhere the latest scan
    sees that surface itself, and a near-duplicate row would only slow the solver (measured:
    holding every point of 6 scans made the median QP 18 rows instead of 4 and 120 ADMM
    iterations instead of 35; with this rule, 5 and 35, and no collision on 12 clutter
    worlds at half the rays dropping out or noise σ = 0.2 and 0.5 m).
    """
    dist, ray, _ = _rays_toward(points, scan)
    step = 2.0 * np.pi / scan.angles.size
    ranges = np.where(scan.no_return, np.inf, scan.ranges)
    seen = np.take_along_axis(ranges, ray, axis=1)
    return np.asarray(dist < seen - dist * step)  # a NaN distance compares False


#: Layers of ``n_rays`` points each that keep held points beyond the ring of held scans
#: until a scan holds evidence about them (``SafetyFilter._hold``).
_KEPT_LAYERS = 2


def _no_evidence(
    points: NDArray[np.float64], scan: Scan, untrusted: NDArray[np.bool_]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Held points ``(n, m, 2)`` about which ``scan`` holds no evidence, and their distances.

    The scan's nearest ray toward a point has no return or an untrusted one. A NaN point
    (none held) has none to keep: False. Both (n, m).
    """
    dist, ray, held = _rays_toward(points, scan)
    silent = np.take_along_axis(scan.no_return | untrusted, ray, axis=1)
    return np.asarray(held & silent), dist


def _rays_toward(
    points: NDArray[np.float64], scan: Scan
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Held points' distances from their scan's pose, nearest rays, and which are held.

    Each shape (n, m); a NaN point (none held) is not held and gets ray 0.
    """
    k = scan.angles.size
    dx = points[..., 0] - scan.poses[:, None, 0]
    dy = points[..., 1] - scan.poses[:, None, 1]
    bearing = np.arctan2(dy, dx) - scan.poses[:, None, 2]
    held = np.isfinite(bearing)
    ray = np.rint((np.where(held, bearing, 0.0) + np.pi) / (2.0 * np.pi / k)).astype(np.int64) % k
    return np.hypot(dx, dy), ray, held


def _freer_side(scan: Scan) -> NDArray[np.int8]:
    """+1 where the nearest return on the left (0 < φ <= 90°) is farther than on the right."""
    r = np.where(scan.no_return | ~np.isfinite(scan.ranges), np.inf, scan.ranges)
    phi = scan.angles
    left = np.where((phi > 0) & (phi <= np.pi / 2), r, np.inf).min(axis=1)
    right = np.where((phi < 0) & (phi >= -np.pi / 2), r, np.inf).min(axis=1)
    return np.where(right > left, -1, 1).astype(np.int8)  # ties go left


_HELD, _HELD_TICKS, _BACK_TICKS, _INTERVENTION = (
    SafetyFilterMemory._fields.index(f)
    for f in ("held", "held_ticks", "back_ticks", "intervention")
)


class SafetyFilter(ScanFilter[SafetyFilterMemory]):
    """The OSQP safety filter, registry name ``"qp"`` (see the module docstring).

    Parameters
    ----------
    params : QPParams, optional
        Robot, barrier, rule and solver settings; SPEC defaults when omitted.
    model : Model, optional
        The dynamics of the one-tick RK4 step the barrier rows are linearised through (a
        user's model of the same state and input layout, its parameters from
        ``params.robot``); SPEC's :func:`toolbox.model.build_model` when omitted.
    """

    name = "qp"
    #: Budget (:mod:`toolbox.budget`): wall time per robot and tick [s] and memory per robot
    #: besides the logs [bytes], measured and rounded up (see the module's tables).
    tick_seconds = 300e-6
    robot_bytes = 48 * 1024
    label = "QP safety filter"
    #: The memory's batch is checked by :meth:`rule` (with the rays), once.
    checks_memory = False
    #: One OSQP problem per robot, warm-started from its last solve and found through the
    #: memory's ``robot`` ids, so the simulator may drop the rows of robots that have ended.
    compactable = True

    def __init__(self, params: QPParams | None = None, *, model: Model | None = None) -> None:
        self.params = filter_params(params, QPParams, "QP safety filter")
        self.model = check_model(model, "SafetyFilter")
        p = self.params
        self.dt = p.dt
        self._c = _barrier_constants(p)
        self._model_p = p.robot.model_parameters
        self._box = np.array([p.robot.v_max, p.robot.omega_max])
        self._return_range = p.return_range  # a property, computed: read once
        ticks = lambda s: round(s / p.dt)  # noqa: E731
        self._side_ticks, self._stuck_ticks = ticks(p.side_memory), max(ticks(p.stuck_time), 1)
        self._back_ticks = ticks(p.back_off_time)
        #: The compiled rows' C entry points, looked up on the first step (``()`` without a
        #: compiler).
        self._entries: tuple[CEntry, ...] | None = None

    def init(self, n: int) -> SafetyFilterMemory:
        """Memory of ``n`` robots before their first tick.

        The OSQP problems (one per robot, one barrier row per ray) are set up on the first
        ``step``, when the number of rays is known, and kept for the run.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        SafetyFilterMemory
            One row per robot, no OSQP problem yet.
        """
        n = check_robots(n, f"{type(self).__name__}.init")
        zeros = np.zeros(n, dtype=int)
        return SafetyFilterMemory(
            status=np.zeros(n, dtype=np.int8),
            n_active=zeros,
            n_rows=zeros,
            min_h=np.full(n, np.inf),
            intervention=np.zeros(n),
            solve_time=np.zeros(n),
            iterations=zeros,
            held=np.zeros(n, dtype=bool),
            side=np.zeros(n, dtype=np.int8),
            side_ticks=zeros,
            held_ticks=zeros,
            back_ticks=zeros,
            stopped=np.zeros(n, dtype=bool),
            robot=np.arange(n),
            workspace=None,
            held_points=np.zeros((n, 0, 0, 2)),
            held_stamp=np.full(n, np.nan),
        )

    def _reference(
        self, cmd: NDArray[np.float64], scan: Scan, m: SafetyFilterMemory
    ) -> tuple[NDArray[np.float64], NDArray[np.int8], NDArray[np.int_], NDArray[np.int_]]:
        """The symmetry rule: the nominal command handed to the QP, and the rule's state."""
        p = self.params
        # count_nonzero, not any(): a fifth of the cost on a small batch, every tick.
        if not p.break_symmetry or not (
            np.count_nonzero(m.held)
            or np.count_nonzero(m.side_ticks)
            or np.count_nonzero(m.back_ticks)
            or np.count_nonzero(m.held_ticks)
        ):
            return cmd.copy(), m.side, m.side_ticks, m.back_ticks
        # A side is chosen when the robot is first held and kept while it is held again
        # within side_memory; otherwise it lapses (the freer side, from the scan).
        return qp_symmetry(
            cmd, m.held, m.side, m.side_ticks, m.held_ticks, m.back_ticks,
            lambda: _freer_side(scan), turn_rate=p.turn_rate,
            back_off_speed=p.back_off_speed, keep_side=self._side_ticks,
            stuck=self._stuck_ticks, back_for=self._back_ticks, box=self._box,
        )  # fmt: skip

    def _backtrack(
        self,
        state: NDArray[np.float64],
        points: NDArray[np.float64],
        robot: NDArray[np.int_],
        h0: NDArray[np.float64],
        h1: NDArray[np.float64],
        part: NDArray[np.bool_],
        solved: NDArray[np.int_],
        command: NDArray[np.float64],
        c: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Check solved commands on the nonlinear barrier; halve those that break it.

        The rows are the barrier linearised in ``u``; the condition that matters is the
        nonlinear one, ``h_i(x⁺(u)) >= min((1 - γ) h_i(x), h_i(x⁺(0))) - relief`` (the capped,
        relieved bound), never below 0 where ``h_i(x) >= 0`` and never below ``h_i(x)`` where
        ``h_i(x) < 0`` (the recovery rule): so ``h >= 0`` is kept from any state with
        ``h >= 0``, whatever the linearisation's error, and a row below zero does not sink. A
        command that breaks it for some return is scaled toward the stop: the largest of
        ``_SCALES`` that keeps every return (the stop where none does).
        """
        p = self.params
        pick = np.isin(robot, solved)
        pr = robot[pick]
        if pr.size == 0:
            return command, np.zeros(solved.size, dtype=bool)
        h_now = h0[pick]  # (pairs, 2): both parts
        bound = np.minimum((1.0 - p.gamma) * h_now, h1[pick]) - p.relief
        # Never below zero from a state where h >= 0 (the relief is for the solver only), and
        # never below where it is for a row below zero (the recovery rule).
        bound = np.where(h_now >= 0, np.maximum(bound, 0.0), h_now) - _NONLINEAR_TOL
        local = np.searchsorted(solved, pr)  # robot -> row of `command`
        pts, keep = points[pick], part[pick]
        # The command itself first: it keeps the barrier on almost every tick (99 % of the
        # solved ticks in the clutter batches), so the smaller scales are tried only for the
        # robots whose command breaks it; the largest scale that keeps every return is
        # taken (the last, 0, is the stop).
        scale = np.ones(solved.size)
        first = self._breaks(state[solved], command, pts, local, bound, keep, c, _SCALES[:1])
        fail = np.flatnonzero(first[0])
        if fail.size:
            sel = np.isin(local, fail)
            rest = _SCALES[1:]
            broken = self._breaks(
                state[solved[fail]],
                command[fail],
                pts[sel],
                np.searchsorted(fail, local[sel]),
                bound[sel],
                keep[sel],
                c,
                rest,
            )
            broken[-1] = False  # the stop keeps the barrier (to round-off)
            scale[fail] = rest[np.argmax(~broken, axis=0)]
        return command * scale[:, None], scale < 1.0

    def _breaks(
        self,
        states: NDArray[np.float64],
        commands: NDArray[np.float64],
        points: NDArray[np.float64],
        local: NDArray[np.int_],
        bound: NDArray[np.float64],
        part: NDArray[np.bool_],
        c: NDArray[np.float64],
        scales: NDArray[np.float64],
    ) -> NDArray[np.bool_]:
        """Which (scale, robot) commands break the nonlinear barrier, shape (scales, robots).

        Every scale at once: the sweep after the tick per (scale, robot) in one mapped call,
        then each (scale, pair)'s clearance to it in another. ``local`` gives each pair's
        robot (a row of ``states``); ``bound`` and ``part`` are per pair and part.
        """
        p = self.params
        s, k, m = states.shape[0], scales.size, local.size
        ns = s * k
        cap_r = _padded(ns)
        x = np.zeros((cap_r, 5))
        x[:ns] = np.tile(states, (k, 1))
        u = np.zeros((cap_r, 2))
        u[:ns] = (scales[:, None, None] * commands[None]).reshape(-1, 2)
        (caps,) = _evaluate(
            _mapped("sweeps_after", p.dt, cap_r, self.model), x, u, self._model_p, c
        )
        mm = m * k
        cap = _padded(mm)
        take = np.zeros(cap, dtype=int)
        take[:mm] = (np.arange(k)[:, None] * s + local[None]).ravel()
        q = np.zeros((cap, 2))
        q[:mm] = np.tile(points, (k, 1))
        (h_after,) = _evaluate(_mapped("clearance", p.dt, cap, self.model), q, caps[take], c)
        below = (h_after[:mm] < np.tile(bound, (k, 1))) & np.tile(part, (k, 1))
        fails = below.any(axis=1).reshape(k, -1)
        broken = np.zeros((k, s), dtype=bool)
        for j in range(k):
            broken[j, local[fails[j]]] = True
        return broken

    @property
    def stops(self) -> bool:
        """Whether :meth:`step` ends with the emergency stop: ``QPParams.emergency_stop``.

        Returns
        -------
        bool
            The parameter (off by default: the barrier keeps the disc clear).
        """
        return bool(self.params.emergency_stop)

    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], SafetyFilterMemory]:
        """The solution of each robot's QP, checked on the nonlinear barrier, before any stop.

        SPEC §8: a range that cannot be trusted is a return at ``range_min`` (the tick's
        reading is conservative), not an invalid input: the filter still steers by the other
        rays; the untrusted rays' directions stop the robot (``returns.blind``). The four
        entries kept on the command as it leaves are :meth:`_close`'s.
        """
        cmd, scan, state, _, memory = tick
        scan_in, untrusted = scan, scan.replaced
        p = self.params
        n, k = cmd.shape[0], scan.angles.size
        if p.margin is None and k != p.n_rays:
            raise ValueError(
                f"QP safety filter: its margin is derived for QPParams.n_rays = {p.n_rays} "
                f"rays, the scan has {k}; pass QPParams(n_rays={k}) (or a margin)"
            )
        ws = memory.workspace or _Workspace(n, k, p)
        if ws.k != k or memory.status.shape != (n,) or memory.robot.shape != (n,):
            raise ValueError(
                f"QP safety filter: memory is for {memory.status.shape[0]} robots and "
                f"{ws.k} rays, got {n} and {k}; call init({n}) for this batch"
            )
        st = np.asarray(state, dtype=float)[:, :5]
        returns = ws.returns(scan_in, memory)
        if returns is None:
            returns = self._returns(scan, untrusted, memory)
            ws.keep(scan_in, returns)
        source, use = returns.source, returns.use
        # Every row is evaluated on the (robot, return) pairs in use only, as flat arrays:
        # the latest scan's returns as they are, and the trusted returns of the scans before
        # it that it lacks and that are still within r_det of the robot; two rows per return,
        # the stopping path's and the capsule's (flat, pair by pair), both for a return, the
        # stopping path's alone for a shadow point (and below, for a flank). A robot whose
        # command, state or scan pose is not finite has no pairs.
        lost_who, lost_col, lost_xy = returns.lost_flat
        valid, everything_valid, robot, _, points, part = qp_pairs(
            cmd, st, scan.poses, use, lost_who, lost_col, lost_xy, self._return_range,
            source, returns.shadow_from,
        )  # fmt: skip
        if not everything_valid:
            st = np.where(valid[:, None], st, 0.0)
        finite_cmd = cmd if everything_valid else np.where(valid[:, None], cmd, 0.0)
        ref, side, side_ticks, back_ticks = self._reference(finite_cmd, scan, memory)
        # The margin allows for the sensor's declared range noise (QPParams.noise_margin).
        c = self._c
        if scan.noise_std > 0:
            c = c.copy()
            c[0] += p.noise_margin * scan.noise_std
        # Rows below zero of returns outside the disc (one inside it, as a range read at
        # range_min, is no surface the disc could move off: its capsule's h is flat there).
        radius = p.robot.robot_radius
        entries = self._entries
        if entries is None:
            entries = self._entries = _entries_for(p.dt, self.model) or ()
        if entries:  # the pairs' rows and the lowest and binding rows in one compiled call
            sweeps_c, rows_c = entries
            h0, h1, g, _, min_h, inside, binding = qp_compiled_rows(
                sweeps_c, rows_c, 4 * SWEEP_SIZE, st, self._model_p, c, points, robot, part, radius,
                ref, p.gamma, p.relief, self._box,
            )  # fmt: skip
        else:  # no C compiler: the virtual machine's mapped functions
            h0, h1, g = _pairs(st, self._model_p, points, robot, c, p.dt, self.model)
            _, min_h, inside, binding = qp_rows(
                h0, h1, g, part, robot, points, st, radius, ref, p.gamma, p.relief, self._box
            )
        if inside.size:
            # The recovery rule on a return's flanks too (:func:`_flanks`): a robot inside its
            # margin moves out of the surface's nearest point, wherever between two rays it
            # lies, not only away from the returns.
            who = robot[inside]
            flanks = _flanks(st, scan.poses, points[inside], who, k, p.robot.robot_radius)
            extra = np.repeat(who, 2)
            f0, f1, fg = _pairs(
                st, self._model_p, flanks.reshape(-1, 2), extra, c, p.dt, self.model
            )
            # A flank keeps the centre's motion off the surface: its stopping path's row only.
            f_part = np.zeros((extra.size, 2), dtype=bool)
            f_part[:, 0] = True
            order = np.argsort(np.concatenate([robot, extra]), kind="stable")
            robot = np.concatenate([robot, extra])[order]
            points = np.concatenate([points, flanks.reshape(-1, 2)])[order]
            h0, h1, g, part = (
                np.concatenate(a)[order] for a in ((h0, f0), (h1, f1), (g, fg), (part, f_part))
            )
        if binding is not None:
            _, g_n, b_n, violation, broken, bounds = binding
        else:  # the pairs got flanks after qp_rows
            _, g_n, b_n, violation, broken, bounds = qp_binding(
                h0.ravel(), h1.ravel(), g.reshape(-1, 2), part.ravel(), robot, ref,
                p.gamma, p.relief, self._box,
            )  # fmt: skip

        out = ref.copy()
        status = (
            np.zeros(n, dtype=np.int8)  # _NOMINAL
            if everything_valid
            else np.where(valid, _NOMINAL, _INVALID).astype(np.int8)
        )
        n_active = np.zeros(n, dtype=int)
        iterations = np.zeros(n, dtype=int)
        solve_time = np.zeros(n)
        n_broken = np.count_nonzero(broken)
        for i in np.flatnonzero(broken) if n_broken else ():
            lo, hi = bounds[i], bounds[i + 1]
            rows = np.arange(lo, hi)
            # A problem holds the `max_rows` rows the nominal command breaks most (the likely
            # active set); the post-check still covers every binding row.
            if rows.size > p.max_rows:
                order = np.argsort(-violation[lo:hi], kind="stable")[: p.max_rows]
                rows = lo + np.sort(order)
            problem = ws.problem(int(memory.robot[i]))
            sol = problem.solve(g_n[rows], b_n[rows], ref[i], g_n[lo:hi], b_n[lo:hi])
            solve_time[i] = sol.seconds
            out[i], status[i] = sol.command, sol.status
            n_active[i], iterations[i] = sol.n_active, sol.iterations
        # Solved commands are checked on the nonlinear barrier, and so are nominal ones of
        # robots inside their margin (where the recovery rule must hold exactly).
        if inside.size or n_broken:
            check = (status == _SOLVED) | (status == _SLACK)
            if inside.size:
                check[robot[np.where(part, h0, np.inf).min(axis=1) < 0]] = True
                check &= status != _INVALID
            solved = np.flatnonzero(check)
        else:
            solved = np.zeros(0, dtype=int)
        if solved.size:
            out[solved], backtracked = self._backtrack(
                st, points, robot, h0, h1, part, solved, out[solved], c
            )
            status[solved[backtracked]] = _BACKTRACKED
        if not everything_valid:
            out[~valid] = 0.0
        if p.noise_margin * scan.noise_std >= self._return_range:
            # Decision (SPEC §8): a declared noise whose margin reaches past r_det leaves no
            # return the barrier could keep clear of: the robot stops, as on a stale scan.
            out[:] = 0.0
            status[valid] = _STOP
        ws.tail = (valid, finite_cmd, back_ticks, memory.held_ticks)  # for close
        if returns.blind is not None:
            # The untrusted rays' directions are obstacles too (SPEC §8).
            out, stopped = emergency_stop(out, returns.blind, p.zones)
        else:
            stopped = np.zeros(n, dtype=bool)
        return out, SafetyFilterMemory(
            status=status,
            n_active=n_active,
            n_rows=bounds[1:] - bounds[:-1],
            min_h=min_h,
            intervention=memory.intervention,  # these four are close's
            solve_time=solve_time,
            iterations=iterations,
            held=memory.held,
            side=side,
            side_ticks=side_ticks,
            held_ticks=memory.held_ticks,
            back_ticks=memory.back_ticks,
            stopped=stopped,
            robot=memory.robot,
            workspace=ws,
            held_points=returns.held_points,
            held_stamp=returns.held_stamp,
        )

    def _close(
        self, tick: Tick, out: NDArray[np.float64], memory: SafetyFilterMemory
    ) -> SafetyFilterMemory:
        """The books kept on the command as it leaves: held, the counts, the intervention.

        A robot is held where the filter cut its forward speed below ``held_ratio`` of the
        nominal (not while backing off, after which the hold count restarts).
        """
        p, ws = self.params, memory.workspace
        if ws is None or ws.tail is None:
            raise ValueError("SafetyFilter._close: call it after _rule(), with its memory")
        valid, finite_cmd, back_ticks, held_before = ws.tail
        ws.tail = None
        v_nom = tick.command[:, Input.V_CMD]
        held, held_ticks, back_after, intervention = qp_tail(
            out, finite_cmd, v_nom, valid, back_ticks, held_before, p.held_ratio
        )
        fields: list[Any] = list(memory)  # fields by position: a third of _replace's cost
        fields[_HELD], fields[_HELD_TICKS], fields[_BACK_TICKS] = held, held_ticks, back_after
        fields[_INTERVENTION] = intervention
        return SafetyFilterMemory(*fields)

    def _returns(
        self, scan: Scan, untrusted: NDArray[np.bool_], memory: SafetyFilterMemory
    ) -> _ScanReturns:
        """The returns of the latest scan (``scan.conservative``) and of the held scans."""
        p = self.params
        n = scan.ranges.shape[0]
        latest = ~scan.no_return & (scan.ranges < p.return_range)
        blind = None
        if untrusted.any():
            # Decision (SPEC §8): an untrusted ray carries no position, so no barrier holds
            # on it (read at range_min it lies inside the robot, where the capsule's h is
            # flat and every command keeps it); in the direction of travel it stops the robot
            # as §4's emergency stop would, the turn still passing.
            blind = replace(
                scan,
                ranges=np.where(untrusted, 0.0, scan.range_max),
                no_return=~untrusted,
                range_min=0.0,
            )
        shadow, shadow_ok = shadow_points(scan, p, untrusted)
        if p.held_scans <= 1:
            held_points, held_stamp = memory.held_points, memory.held_stamp
            columns, masks = [scan.points], [latest]
            lost_at, lost_xy = None, None
        else:
            held_points, held_stamp = self._hold(scan, untrusted, memory)
            older = held_points[:, 1:].reshape(n, -1, 2)
            lost = _lost(older, scan)  # NaN (nothing held) is never lost
            who, which = np.nonzero(lost)
            columns, masks = [scan.points, older], [latest, np.zeros(older.shape[:2], bool)]
            lost_at, lost_xy = (who, which), older[who, which]
        shadow_from = sum(c.shape[1] for c in columns)
        return _ScanReturns(
            held_points,
            held_stamp,
            np.concatenate([*columns, shadow], axis=1),
            np.concatenate([*masks, shadow_ok], axis=1),
            shadow_from,
            lost_at,
            lost_xy,
            blind,
            scan.angles.size,
        )

    def _hold(
        self, scan: Scan, untrusted: NDArray[np.bool_], memory: SafetyFilterMemory
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The held scans' trusted world points, newest first, the latest scan pushed in.

        A scan is new when its stamp differs from the newest held one's (for a scan without
        a stamp, when its pose's x does). Only trusted returns are held (NaN elsewhere):
        the latest scan's untrusted rays act through the latest scan alone.

        Decision (SPEC §8): a point is forgotten only on evidence, never because returns
        stop. The ``held_scans`` layers are a ring; behind them :data:`_KEPT_LAYERS` layers
        keep what falls off its end while the new scan holds no evidence about it: its ray
        toward the point has no return or an untrusted one (a dropout reads as nothing, and
        nothing is no evidence of free space). A trusted return beyond the point by more
        than the arc between two rays at its distance is evidence of free space, and one as
        near or nearer shows a surface there that the ring now holds: either forgets it. The
        nearest kept points first where more than the layers hold are left.
        """
        n, k, depth = scan.ranges.shape[0], scan.angles.size, self.params.held_scans
        layers = depth + _KEPT_LAYERS
        points, last = memory.held_points, memory.held_stamp
        if points is None or last is None or points.shape[1:3] != (layers, k):
            points, last = np.full((n, layers, k, 2), np.nan), np.full(n, np.nan)
        stamp_now = scan.stamp if scan.stamp is not None else scan.poses[:, 0]
        new = ~(stamp_now == last)  # NaN (nothing held yet) is new
        if not new.any():
            return points, last
        points, stamp = points.copy(), last.copy()
        rows = np.flatnonzero(new)
        latest = scan.rows(rows)
        # What leaves the ring and what was kept before: kept again without evidence.
        leaving = points[rows, depth - 1 :].reshape(rows.size, -1, 2)
        keep, dist = _no_evidence(leaving, latest, untrusted[rows])
        order = np.argsort(np.where(keep, dist, np.inf), axis=1, kind="stable")[
            :, : _KEPT_LAYERS * k
        ]
        kept = np.take_along_axis(leaving, order[..., None], axis=1)
        kept[~np.take_along_axis(keep, order, axis=1)] = np.nan
        points[rows, 1:depth] = points[rows, : depth - 1]
        trusted = ~scan.no_return[rows] & ~untrusted[rows]
        points[rows, 0] = np.where(trusted[..., None], latest.points, np.nan)
        points[rows, depth:] = kept.reshape(rows.size, _KEPT_LAYERS, k, 2)
        stamp[rows] = stamp_now[rows]
        return points, stamp


class QPPlane(NamedTuple):
    """The ``(v, ω)`` plane of one robot's QP at one tick, rebuilt from a run's logs.

    Attributes
    ----------
    g : ndarray, shape (r, 2)
        The binding rows' gradients, normalised (``g · u >= b``).
    b : ndarray, shape (r,)
        Their bounds [m/s].
    active : ndarray of bool, shape (r,)
        Rows active at the applied solution.
    nominal : ndarray, shape (2,)
        The command the filter was handed.
    solution : ndarray, shape (2,)
        The command it returned.
    box : ndarray, shape (2,)
        ``[v_max, ω_max]``.
    tick : int
        The tick.
    status : str
        The filter's status on that tick.
    """

    g: NDArray[np.float64]
    b: NDArray[np.float64]
    active: NDArray[np.bool_]
    nominal: NDArray[np.float64]
    solution: NDArray[np.float64]
    box: NDArray[np.float64]
    tick: int
    status: str


def qp_plane(
    result: Any,
    tick: int | None = None,
    robot: int = 0,
    params: QPParams | None = None,
) -> QPPlane:
    """Rebuild the QP a ``qp`` run solved at one tick (the rows from the logged state and scan).

    Parameters
    ----------
    result : RunResult
        A run with the ``qp`` filter and ``SimParams.record_scans`` on.
    tick : int, optional
        The tick; the one with the most active rows when omitted.
    robot : int
        Robot index.
    params : QPParams, optional
        The run's filter parameters; SPEC defaults when omitted.

    Returns
    -------
    QPPlane
        The rows as half-planes ``g · u >= b`` of the ``(v, ω)`` plane (normalised, those
        that can bind inside the box), which are active, the nominal and filtered commands,
        the box, the tick and the filter's status.
    """
    p = filter_params(params, QPParams, "qp_plane")
    if "status" not in result.filter_memory:
        raise ValueError("qp_plane needs a run of the qp filter")
    mem = result.filter_memory
    if tick is None:
        tick = int(np.argmax(mem["n_active"][:, robot]))
    scan = result.scan_at(tick, robot)
    no_return, ranges = scan.no_return[0], scan.ranges[0]
    state = result.states[tick, robot][None]
    # The latest scan's returns (both rows) and its shadows (the stopping path's row): the
    # rows of that scan (a held scan's points and a flank are not rebuilt).
    shadow, shadow_ok = shadow_points(scan.conservative, p, scan.untrusted)
    points = np.concatenate([scan.points, shadow[:, shadow_ok[0]]], axis=1)
    h0, h1, g = barrier_rows(state, points, p, parts=True)
    box = np.array([p.robot.v_max, p.robot.omega_max])
    keep = np.ones((points.shape[1], 2), dtype=bool)
    keep[: ranges.size] = (~no_return & (ranges < p.return_range))[:, None]
    keep[ranges.size :, 1] = False
    _, gn, bn = _binding_rows(
        h0[0].ravel(), h1[0].ravel(), g[0].reshape(-1, 2), p, box, keep.ravel()
    )
    solution = result.commands_filtered[tick, robot]
    return QPPlane(
        g=gn,
        b=bn,
        active=gn @ solution - bn <= 1e-4,
        nominal=result.filter_inputs[tick, robot],
        solution=solution,
        box=box,
        tick=tick,
        status=STATUSES[int(mem["status"][tick, robot])],
    )
