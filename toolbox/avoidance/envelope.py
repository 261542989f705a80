"""The ``qp`` filter's guarantee over an envelope of robots, and the checks that try to break it.

The claim under test: for any robot of the :class:`Envelope` and any state whose barrier
``h_i >= 0`` for every return of the scan it holds (taken within the filter's range,
:func:`filter_range`), the stop ``u = 0`` brings the robot to rest without its disc touching
any circular obstacle of radius at least :func:`min_obstacle_radius`. The barrier is the
filter's own (:func:`toolbox.avoidance.safety_filter.barrier_rows`); the truth is a brute-force
roll of the model's RK4 step under ``u = 0`` against the true circles (:func:`stop_clearance`).

Four checks, each a batch:

- :func:`stop_claim_check`: sampled states across the envelope, the claim itself;
- :func:`closed_loop_check`: robots under adversarial nominal commands, the filter in the loop
  for ``duration`` seconds, scans at the sensor's rate and held between;
- :func:`falsify`: random restarts and a (μ, λ) evolution strategy searching for the worst
  case of the claim;
- :func:`envelope_families`: closed-loop runs of the report's controllers through
  :func:`toolbox.simulate.simulate` on clutter worlds at the envelope's edges (a fast robot, a
  slow actuator, thin poles, dense clutter, a start next to an obstacle, every sensor fault
  at its severest).

**Why a smallest obstacle.** The filter sees a circle only where rays hit it: between two
adjacent rays ``2π / n_rays`` apart it sees nothing, and the barrier keeps the robot centre
``d = robot_radius + margin`` from the returns only. Let two adjacent rays hit a circle of
radius ``ρ`` at range ``R``; their hits are ``2a`` apart, ``a = R sin(π / n_rays)``. The discs
of radius ``d`` about the hits leave a notch between them whose deepest point lies
``sqrt(d² - a²)`` from the chord through the hits; a robot centred there keeps ``d`` from both
returns, and its disc reaches ``robot_radius`` toward the chord. The circle bulges beyond the
chord by its sagitta ``σ = ρ - sqrt(ρ² - a²)``. So the disc stays clear when
``σ <= sqrt(d² - a²) - robot_radius``: the gap budget is not the margin but the margin less the
disc's own curvature over the half-chord, ``≈ margin - a² / (2 d)`` (1.2 mm of SPEC's 20 at
half a metre). See :func:`min_obstacle_radius`, and its scope: the returns show an obstacle's
side beyond its outermost return and its back only to a robot that gets there, so a stop long
enough to curl around a circle is not covered by any radius.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.avoidance.safety_filter import STATUSES, SafetyFilter, barrier_rows, shadow_points
from toolbox.cache import cached
from toolbox.codegen import compile_function
from toolbox.geometry import State, wrap_angle
from toolbox.model import BatchStep, default_model, rk4
from toolbox.params import DT, FaultParams, LidarParams, QPParams, RobotParams, SimParams, check_dt
from toolbox.sensors import Scan, check_obstacles, lidar_scan
from toolbox.world import Scenario, clearance

__all__ = [
    "COMMAND_FAMILIES",
    "FAMILIES",
    "MAX_RADIUS",
    "RESERVE",
    "ClosedLoopResult",
    "Envelope",
    "FalsificationResult",
    "StopClaimResult",
    "closed_loop_check",
    "envelope_families",
    "envelope_numbers",
    "falsify",
    "filter_range",
    "min_obstacle_radius",
    "reachable_box",
    "sight_range",
    "stop_claim_check",
    "stop_clearance",
    "stop_reach",
]

#: Part of the margin kept for what the geometry does not cover: the RK4 step against the true
#: motion, the solver's tolerance and the barrier's own round-off [m].
RESERVE = 2e-4
#: The largest obstacle radius the checks draw [m].
MAX_RADIUS = 0.5
#: The adversarial nominal commands of :func:`closed_loop_check`: ``ram`` the nearest obstacle
#: (turn toward it at ``omega_max``, ``v = v_max``), a ``random`` constant command in the box,
#: ``dither``: ``v = v_max`` and ``ω = ±omega_max`` redrawn every tick.
COMMAND_FAMILIES = ("ram", "random", "dither")
#: The world and robot families of :func:`envelope_families` beside the sensor faults.
FAMILIES = ("fast", "slow_actuator", "slowest_actuator", "thin_poles", "dense", "close_start")
#: The roll under the stop ends when the path still to go, ``|v| / (k_act + β_lin)``, is
#: below this [m].
_AT_REST = 1e-12
#: Relative allowance for the RK4 roll against ``|v| / (k_act + β_lin)`` (measured below 3e-4
#: at ``(k_act + β_lin) dt = 0.42``, the envelope's stiffest corner).
_ROLL_SLACK = 1e-3
#: The checks need a roll's clearance exactly only where it is small: above this a roll ends
#: as soon as it cannot come below it [m].
_EXACT_BELOW = 0.05
#: Points per tick where the roll's clearance to an obstacle has its minimum inside the tick.
_REFINE = 32


_P = TypeVar("_P")


def _range_field(lo: float, hi: float) -> Any:
    return field(default=(lo, hi))


@dataclass(frozen=True)
class Envelope:
    """The robots the guarantee is claimed for: ranges of SPEC (4)-(5)'s parameters.

    Parameters
    ----------
    v_max : tuple of float
        Range of the linear clamp [m/s] (0.2-2).
    omega_max : tuple of float
        Range of the angular clamp [rad/s] (0.5-4).
    k_act : tuple of float
        Range of the actuator gain [1/s] (1-20), sampled log-uniformly. Below about 2 1/s
        a robot at speed stops over more than a metre, and such a stop can curl around a
        circle into its shadow, where no return shows the surface (found by
        :func:`stop_claim_check` and :func:`falsify` at k_act 1.03-1.04 on the returns
        alone): the barrier's shadow points
        (:func:`toolbox.avoidance.safety_filter.shadow_points`) keep the stopping path out of
        every shadow. The comparison report runs the checks beyond the envelope too.
    beta_lin, beta_ang : tuple of float
        Ranges of the drags [1/s] (0-1 each, independently).
    robot_radius : float
        The disc, fixed [m] (SPEC: 0.2).
    corner_share : float
        Share of draws that put a parameter at an end of its range (each parameter on its
        own, either end alike) [-] (0.1).

    Examples
    --------
    >>> env = Envelope()
    >>> robots = env.sample(np.random.default_rng(0), 3)
    >>> all(env.contains(r) for r in robots), env.contains(RobotParams(v_max=3.0))
    (True, False)
    """

    v_max: tuple[float, float] = _range_field(0.2, 2.0)
    omega_max: tuple[float, float] = _range_field(0.5, 4.0)
    k_act: tuple[float, float] = _range_field(1.0, 20.0)
    beta_lin: tuple[float, float] = _range_field(0.0, 1.0)
    beta_ang: tuple[float, float] = _range_field(0.0, 1.0)
    robot_radius: float = 0.2
    corner_share: float = 0.1

    #: The ranged fields, by their names in RobotParams.
    _RANGES: ClassVar[tuple[str, ...]] = ("v_max", "omega_max", "k_act", "beta_lin", "beta_ang")

    def __post_init__(self) -> None:
        for name in self._RANGES:
            value = getattr(self, name)
            ok = isinstance(value, tuple) and len(value) == 2
            ok = ok and all(
                isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) for v in value
            )
            if not ok or not all(math.isfinite(v) for v in value) or value[0] > value[1]:
                raise ValueError(
                    f"Envelope.{name} must be a (low, high) pair of finite numbers with "
                    f"low <= high, got {value!r}"
                )
            positive = name in ("v_max", "omega_max", "k_act")
            if (positive and value[0] <= 0) or value[0] < 0:
                raise ValueError(
                    f"Envelope.{name} must be {'> 0' if positive else '>= 0'}, got {value!r}"
                )
        r = self.robot_radius
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (0 < r < math.inf):
            raise ValueError(f"Envelope.robot_radius must be finite and > 0 [m], got {r!r}")
        s = self.corner_share
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0 <= s <= 1):
            raise ValueError(f"Envelope.corner_share must be in [0, 1], got {s!r}")

    def sample(self, rng: np.random.Generator, n: int) -> list[RobotParams]:
        """Draw robots across the envelope.

        Each parameter is drawn on its own: uniformly (``k_act`` log-uniformly) or, with
        probability ``corner_share``, at one end of its range.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the draws.
        n : int
            Robots to draw, >= 1.

        Returns
        -------
        list of RobotParams
            ``n`` robots with the envelope's ``robot_radius``.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"Envelope.sample rng must be a numpy Generator, got {rng!r}")
        count = _count(n, "n", "Envelope.sample")
        values: dict[str, NDArray[np.float64]] = {}
        for name in self._RANGES:
            lo, hi = getattr(self, name)
            u = rng.random(count)
            if name == "k_act":
                draw = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
            else:
                draw = lo + u * (hi - lo)
            corner = rng.random(count) < self.corner_share
            end = np.where(rng.random(count) < 0.5, lo, hi)
            values[name] = np.where(corner, end, np.clip(draw, lo, hi))
        return [
            RobotParams(
                robot_radius=float(self.robot_radius),
                **{name: float(values[name][i]) for name in self._RANGES},
            )
            for i in range(count)
        ]

    def contains(self, robot: RobotParams) -> bool:
        """Whether a robot lies inside the envelope (ends included, its disc the envelope's).

        Parameters
        ----------
        robot : RobotParams
            The robot.

        Returns
        -------
        bool
            True when every ranged parameter is within its range and the radius matches.
        """
        r = _robot(robot, "robot", "Envelope.contains")
        for name in self._RANGES:
            lo, hi = getattr(self, name)
            value = getattr(r, name)
            tol = 1e-12 * max(1.0, abs(hi))
            if not lo - tol <= value <= hi + tol:
                return False
        return math.isclose(r.robot_radius, self.robot_radius, rel_tol=1e-12, abs_tol=1e-15)


def _count(n: object, name: str, who: str, low: int = 1) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < low:
        raise ValueError(f"{who} {name} must be an integer >= {low}, got {n!r}")
    return int(n)


def _robot(robot: object, name: str, who: str) -> RobotParams:
    if not isinstance(robot, RobotParams):
        raise ValueError(f"{who} {name} must be a RobotParams, got {type(robot).__name__}")
    return robot


def _given(value: object, kind: type[_P], name: str, who: str) -> _P:
    """``value``, or ``kind()`` where it is None; a ValueError naming ``name`` otherwise."""
    if value is None:
        return kind()
    if not isinstance(value, kind):
        raise ValueError(
            f"{who} {name} must be a {kind.__name__} or None, got {type(value).__name__}"
        )
    return value


def _qp(qp: object, who: str) -> QPParams:
    return _given(qp, QPParams, "qp", who)


def _lidar(lidar: object, who: str) -> LidarParams:
    return _given(lidar, LidarParams, "lidar", who)


def _envelope(envelope: object, who: str) -> Envelope:
    return _given(envelope, Envelope, "envelope", who)


def reachable_box(robot: RobotParams) -> tuple[float, float]:
    """The speeds the robot can reach under its clamp: the steady states of (4)-(5).

    A command held at ``v_max`` drives ``v`` toward ``k_act v_max / (k_act + β_lin)``, never
    beyond; likewise ``ω``.

    Parameters
    ----------
    robot : RobotParams
        The robot.

    Returns
    -------
    v_reach : float
        ``v_max k_act / (k_act + β_lin)`` [m/s].
    omega_reach : float
        ``omega_max k_act / (k_act + β_ang)`` [rad/s].

    Examples
    --------
    >>> [round(x, 4) for x in reachable_box(RobotParams())]
    [0.9804, 1.9608]
    """
    r = _robot(robot, "robot", "reachable_box")
    return (
        r.v_max * r.k_act / (r.k_act + r.beta_lin),
        r.omega_max * r.k_act / (r.k_act + r.beta_ang),
    )


def stop_reach(robot: RobotParams) -> float:
    """The longest roll under the stop ``u = 0`` [m].

    Under ``u = 0``, (4) is ``v̇ = -(k_act + β_lin) v``: ``v(t) = v e^{-(k_act + β_lin) t}``,
    and the path still to go is ``∫ |v| dt = |v| / (k_act + β_lin)``, whatever the robot
    turns. At most ``|v| = v_max`` (a robot never exceeds its clamp, :func:`reachable_box`), so
    ``stop_reach = v_max / (k_act + β_lin)``.

    Parameters
    ----------
    robot : RobotParams
        The robot.

    Returns
    -------
    float
        ``v_max / (k_act + β_lin)`` [m].

    Examples
    --------
    >>> round(stop_reach(RobotParams()), 4)  # 1 / 5.1
    0.1961
    """
    r = _robot(robot, "robot", "stop_reach")
    return r.v_max / (r.k_act + r.beta_lin)


def _margin(qp: QPParams) -> float:
    """The margin the filter keeps beyond the disc [m]: ``margin_m`` (derived) or ``margin``."""
    derived = getattr(qp, "margin_m", None)
    return float(qp.margin if derived is None else derived)  # type: ignore[arg-type]


def _scan_age(scan_age: float | None, qp: QPParams, lidar: LidarParams, who: str) -> float:
    if scan_age is None:
        allowed = getattr(qp, "sight_time", None)
        return 1.0 / lidar.rate if allowed is None else float(allowed)
    if (
        isinstance(scan_age, bool)
        or not isinstance(scan_age, (int, float, np.floating))
        or not (math.isfinite(scan_age) and scan_age >= 0)
    ):
        raise ValueError(f"{who} scan_age must be finite and >= 0 [s], got {scan_age!r}")
    return float(scan_age)


def sight_range(
    robot: RobotParams,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    scan_age: float | None = None,
) -> float:
    """The range within which the robot must see an obstacle for the stop to clear it [m].

    The stop's path reaches :func:`stop_reach` from the pose the barrier is evaluated at;
    the disc and the margin reach ``robot_radius + margin`` beyond it. The scan the filter
    holds was taken up to ``scan_age`` ago, from a pose up to ``v_max scan_age`` behind:
    ``sight_range = robot_radius + margin + stop_reach + v_max scan_age``.

    Parameters
    ----------
    robot : RobotParams
        The robot.
    qp : QPParams, optional
        Supplies the margin (``margin_m``, the derived one where ``margin`` is None) and the
        scan age it allows for (``sight_time``); SPEC defaults when omitted.
    lidar : LidarParams, optional
        Supplies the scan rate; SPEC defaults when omitted.
    scan_age : float, optional
        Age of the newest scan the filter holds, at its oldest [s]: ``qp.sight_time`` when
        omitted (``1 / lidar.rate`` for a QPParams without it); a ``delay`` fault of ``k``
        periods makes it ``(k + 1) / rate``.

    Returns
    -------
    float
        The range [m].

    Examples
    --------
    >>> round(sight_range(RobotParams(), QPParams(margin=0.02)), 4)  # 0.2 + 0.02 + 1/5.1 + 0.1
    0.5161
    """
    r = _robot(robot, "robot", "sight_range")
    q = _qp(qp, "sight_range")
    lid = _lidar(lidar, "sight_range")
    age = _scan_age(scan_age, q, lid, "sight_range")
    return r.robot_radius + _margin(q) + stop_reach(r) + r.v_max * age


def min_obstacle_radius(
    robot: RobotParams,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    scan_age: float | None = None,
) -> float:
    """The smallest circle the guarantee covers [m]; ``inf`` when it covers none.

    Derivation (the module docstring's notch). Two adjacent rays, ``2δ = 2π / n_rays`` apart,
    hit a circle of radius ``ρ`` symmetrically about its centre line at range ``R``; the hits
    are ``2a`` apart, ``a = R sin δ``. A robot centre that keeps ``d = robot_radius + margin``
    from both hits may sit in the notch between their ``d``-discs, ``sqrt(d² - a²)`` from the
    chord; the circle bulges ``σ(ρ) = ρ - sqrt(ρ² - a²)`` beyond the chord toward it. The disc
    stays clear when ``σ(ρ) <= m`` with the gap budget::

        m = sqrt(d² - a²) - robot_radius - RESERVE

    (``RESERVE`` = 0.2 mm kept for the integration and solver terms). ``σ`` falls with ``ρ``,
    so the smallest covered circle solves ``ρ - sqrt(ρ² - a²) = m``::

        ρ_min = (m² + a²) / (2 m)          (m < a)

    For ``m >= a`` every circle on which two hits can lie (``ρ >= a``) has ``σ <= a <= m``.
    Either way the hits must be the rays' first intersections (the ray enters the circle
    there, not leaves it), which needs ``ρ >= a / cos δ``; ``ρ_min`` is at least that. The
    rays' spacing at the obstacle grows with range, so ``a`` is taken at the farthest range
    where an obstacle matters, :func:`sight_range`. When ``m <= 0`` even a wall is not covered
    (two returns ``2a`` apart let the disc's front through the chord): ``inf``.

    This differs from the budget ``m = margin - RESERVE``: the disc's curvature over the
    half-chord takes ``d - sqrt(d² - a²) ≈ a² / (2 d)`` of the margin (1.2 mm for SPEC's robot),
    which the brute force of the tests shows is needed.

    Scope: the bound covers robot centres between the scan's pose and the circle, within its
    angular span (the approach head-on, where the notch is the worst case; checked by brute
    force in the tests). It does not cover a stop that reaches a circle's side beyond its
    outermost return or its shadow behind it: a robot whose stop reaches farther than the
    circle's range can get there with ``h >= 0`` (:func:`stop_claim_check` and :func:`falsify`
    find such cases for long, curling stops), whatever the circle's radius.

    Parameters
    ----------
    robot : RobotParams
        The robot.
    qp : QPParams, optional
        Supplies the margin and ``sight_time``, as for :func:`sight_range`; SPEC defaults.
    lidar : LidarParams, optional
        Supplies ``n_rays`` and the rate; SPEC defaults when omitted.
    scan_age : float, optional
        As for :func:`sight_range`.

    Returns
    -------
    float
        ``ρ_min`` [m], or ``inf``.

    Examples
    --------
    >>> round(min_obstacle_radius(RobotParams(), QPParams(margin=0.02)), 4)  # 72 rays
    0.0229
    >>> min_obstacle_radius(RobotParams(), QPParams(margin=0.0))
    inf
    """
    r = _robot(robot, "robot", "min_obstacle_radius")
    q = _qp(qp, "min_obstacle_radius")
    lid = _lidar(lidar, "min_obstacle_radius")
    reach = sight_range(r, q, lid, scan_age)
    delta = math.pi / lid.n_rays
    if delta >= math.pi / 2:  # fewer than 3 rays: no two rays bound a notch
        return math.inf
    a = reach * math.sin(delta)
    d = r.robot_radius + _margin(q)
    if a >= d:
        return math.inf
    m = math.sqrt(d * d - a * a) - r.robot_radius - RESERVE
    if m <= 0:
        return math.inf
    rho = (m * m + a * a) / (2 * m) if m < a else a
    return max(rho, a / math.cos(delta))


def filter_range(
    robot: RobotParams,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    scan_age: float | None = None,
) -> float:
    """The detection range the filter needs: ``max(r_det, sight_range + capsule_max)`` [m].

    Returns within :func:`sight_range` decide the guarantee; the capsule the barrier keeps
    ahead of the rest point reaches ``capsule_max`` further.

    Parameters
    ----------
    robot : RobotParams
        The robot.
    qp : QPParams, optional
        Supplies ``zones.r_det``, ``margin`` and ``capsule_max``; SPEC defaults when omitted.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    scan_age : float, optional
        As for :func:`sight_range`.

    Returns
    -------
    float
        The range [m], to be the filter's ``zones.r_det``.

    Examples
    --------
    >>> qp = QPParams(margin=0.02)
    >>> filter_range(RobotParams(), qp), round(filter_range(RobotParams(v_max=2, k_act=1), qp), 3)
    (2.0, 2.738)
    """
    q = _qp(qp, "filter_range")
    return max(q.zones.r_det, sight_range(robot, q, lidar, scan_age) + q.capsule_max)


def _filter_params(qp: QPParams, robot: RobotParams, lidar: LidarParams) -> QPParams:
    """The template with the robot put in and ``r_det`` widened to :func:`filter_range`."""
    reach = filter_range(robot, qp, lidar)
    zones = qp.zones if reach <= qp.zones.r_det else replace(qp.zones, r_det=reach)
    return replace(qp, robot=robot, zones=zones)


# --- the roll under the stop ----------------------------------------------------------------


def _batch_step(dt: float, size: int) -> BatchStep:
    """The model's RK4 step mapped over ``size`` robots (compiled to C where it can be)."""

    def build_step() -> Any:
        step = rk4(default_model(), dt)
        return compile_function(step) or step

    step = cached(("envelope_step", dt), build_step)
    return cached(("envelope_batch_step", dt, size), lambda: BatchStep(step, size))


def _bucket(n: int) -> int:
    """Rows a step of ``n`` robots is computed on: a few sizes per octave (<= 25 % padding)."""
    grain = 1 << max(int(n).bit_length() - 3, 0)
    return max(16, -(-n // grain) * grain)


def _step(x: NDArray[np.float64], u: NDArray[np.float64], p: NDArray[np.float64], dt: float) -> Any:
    """One RK4 step of every row, through a mapped step of a padded size."""
    n = x.shape[0]
    size = _bucket(n)
    xs, us, ps = np.zeros((size, 5)), np.zeros((size, 2)), np.ones((size, 3))
    xs[:n], us[:n], ps[:n] = x, u, p
    return _batch_step(dt, size)(xs, us, ps)[:n]


def _hermite(
    x0: NDArray[np.float64], x1: NDArray[np.float64], dt: float, s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Positions along a tick by cubic Hermite interpolation of the two states, (f, len(s), 2)."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2

    def vel(x: NDArray[np.float64]) -> NDArray[np.float64]:
        v, th = x[:, State.V], x[:, State.THETA]
        return np.stack([v * np.cos(th), v * np.sin(th)], axis=1)

    p0, p1, v0, v1 = x0[:, None, :2], x1[:, None, :2], vel(x0)[:, None], vel(x1)[:, None]
    w = (h00[:, None], h10[:, None], h01[:, None], h11[:, None])
    return np.asarray(w[0] * p0 + w[1] * dt * v0 + w[2] * p1 + w[3] * dt * v1)


def _roll(
    states: NDArray[np.float64],
    p: NDArray[np.float64],
    radius: NDArray[np.float64],
    obstacles: NDArray[np.float64],
    dt: float,
    exact_below: float = math.inf,
) -> NDArray[np.float64]:
    """The minimum clearance over the stop's roll; arrays already checked, obstacles (n, m, 3).

    A robot whose roll can no longer come below ``exact_below`` ends at once with that lower
    bound (``>= exact_below``) instead of the exact minimum.
    """
    n = states.shape[0]
    best = np.full(n, np.inf)
    if n == 0 or obstacles.shape[1] == 0:
        return best
    s = (np.arange(_REFINE) + 0.5) / _REFINE
    # The live robots' arrays, compacted as robots finish; radius-0 circles sit at infinity.
    real = obstacles[..., 2] > 0
    cx = np.where(real, obstacles[..., 0], np.inf)
    cy = np.where(real, obstacles[..., 1], np.inf)
    cr = np.where(real, obstacles[..., 2], 0.0)
    x = np.array(states, dtype=float)
    pa, rad = np.ascontiguousarray(p, dtype=float), np.asarray(radius, dtype=float)
    a_lin = pa[:, 0] + pa[:, 1]
    cap = np.ceil(12.0 / np.minimum(a_lin, pa[:, 0] + pa[:, 2]) / dt - 1e-9).astype(int)
    idx = np.arange(n)

    def radial(z: NDArray[np.float64]) -> NDArray[np.float64]:
        # (p - c) . velocity, per obstacle: < 0 while approaching it.
        v, th = z[:, None, State.V], z[:, None, State.THETA]
        with np.errstate(invalid="ignore"):
            out = (z[:, None, 0] - cx) * (v * np.cos(th)) + (z[:, None, 1] - cy) * (v * np.sin(th))
        return np.asarray(out)

    def gaps(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.hypot(cx - z[:, None, 0], cy - z[:, None, 1]) - cr)

    now = gaps(x).min(axis=1) - rad
    low = now.copy()
    rv = radial(x)
    zero = np.zeros((n, 2))
    tick = 0
    while True:
        # The rest of the path is |v| / (k_act + β_lin) long: no point of it is nearer than
        # `now - rest` to any circle, so once that is no lower than the minimum so far the
        # roll cannot lower it. At the time limit the same bound closes the tail.
        bound = now - np.abs(x[:, State.V]) / a_lin * (1.0 + _ROLL_SLACK)
        timed_out = tick >= cap
        low = np.where(timed_out, np.minimum(low, bound), low)
        done = timed_out | (np.abs(x[:, State.V]) / a_lin <= _AT_REST) | (bound >= low)
        early = ~done & (bound >= exact_below)
        low = np.where(early, bound, low)
        done |= early
        if done.any():
            best[idx[done]] = low[done]
            keep = ~done
            idx, x, rv, low = idx[keep], x[keep], rv[keep], low[keep]
            pa, rad, a_lin, cap = pa[keep], rad[keep], a_lin[keep], cap[keep]
            cx, cy, cr = cx[keep], cy[keep], cr[keep]
        if idx.size == 0:
            return best
        xn = _step(x, zero[: idx.size], pa, dt)
        now = gaps(xn).min(axis=1) - rad
        low = np.minimum(low, now)
        rv_next = radial(xn)
        # A minimum inside the tick: the robot approached a circle at the tick's start and
        # recedes at its end. There the path between the two states is sampled finely.
        inside = (rv < 0) & (rv_next > 0)
        if inside.any():
            i, j = np.nonzero(inside)
            pts = _hermite(x[i], xn[i], dt, s)
            d = np.hypot(pts[..., 0] - cx[i, j, None], pts[..., 1] - cy[i, j, None]).min(axis=1)
            np.minimum.at(low, i, d - cr[i, j] - rad[i])
        x, rv = xn, rv_next
        tick += 1


def _robot_arrays(
    robots: RobotParams | Sequence[RobotParams], n: int, who: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if isinstance(robots, RobotParams):
        return np.tile(robots.model_parameters, (n, 1)), np.full(n, robots.robot_radius)
    if not isinstance(robots, Sequence) or isinstance(robots, str) or len(robots) != n:
        raise ValueError(
            f"{who} robots must be a RobotParams or a sequence of {n} of them (one per state), "
            f"got {type(robots).__name__}"
            + (f" of {len(robots)}" if isinstance(robots, Sequence) else "")
        )
    for i, r in enumerate(robots):
        _robot(r, f"robots[{i}]", who)
    return (
        np.array([r.model_parameters for r in robots]).reshape(n, 3),
        np.array([r.robot_radius for r in robots], dtype=float),
    )


def _states(states: ArrayLike, who: str) -> NDArray[np.float64]:
    x = np.asarray(states, dtype=float)
    if x.ndim != 2 or x.shape[1] != 5 or not np.all(np.isfinite(x)):
        raise ValueError(
            f"{who} states must be a finite (n, 5) array [x, y, theta, v, omega], got shape "
            f"{x.shape}"
        )
    return x


def _obstacles(obstacles: ArrayLike, n: int, who: str) -> NDArray[np.float64]:
    try:
        obs = check_obstacles(obstacles)
    except ValueError as err:
        raise ValueError(f"{who} obstacles: {err}") from None
    if obs.ndim == 2:
        obs = np.broadcast_to(obs[None], (n, *obs.shape))
    if obs.shape[0] != n:
        raise ValueError(f"{who} obstacles must be (m, 3) or ({n}, m, 3), got {obs.shape}")
    return obs


def stop_clearance(
    states: ArrayLike,
    robots: RobotParams | Sequence[RobotParams],
    obstacles: ArrayLike,
    dt: float = DT,
) -> NDArray[np.float64]:
    """The true clearance of the stop: each state rolled to rest under ``u = 0`` [m], (n,).

    Each state is stepped with the model's own RK4 step (:func:`toolbox.model.rk4`, mapped
    over the batch with each robot's ``[k_act, β_lin, β_ang]``) under ``u = 0``, and the
    disc's clearance ``min_j |p - c_j| - r_j - robot_radius`` is taken at every tick,
    including the start. Where the distance to an obstacle has its minimum inside a tick
    (approaching at its start, receding at its end) the path between the ticks is sampled at
    32 points of the cubic Hermite interpolant of the two states (positions and velocities:
    a pass grazing an obstacle at 2 m/s would otherwise hide up to 1 mm between ticks).

    A robot's roll ends when the rest of its path (``|v| / (k_act + β_lin)`` long, whatever it
    turns) can no longer come nearer than the minimum so far, at rest, or after
    ``12 / min(k_act + β_lin, k_act + β_ang)`` seconds, when that bound closes the tail (at most
    ``v e^{-12} / (k_act + β_lin)``, 12 µm for the envelope's slowest corner). The result is
    thus a lower bound of the roll's clearance, tight to that.

    Parameters
    ----------
    states : array_like, shape (n, 5)
        States ``[x, y, θ, v, ω]``.
    robots : RobotParams or sequence of RobotParams
        One robot for all states, or one per state.
    obstacles : array_like, shape (m, 3) or (n, m, 3)
        True circles ``[x, y, r]`` [m], shared or per state; radius 0 is padding.
    dt : float
        The RK4 step [s] (SPEC: 0.02).

    Returns
    -------
    ndarray, shape (n,)
        The smallest clearance over the roll [m]; negative is a collision, ``inf`` without
        obstacles.

    Examples
    --------
    >>> x = np.array([[0.0, 0.0, 0.0, 1.0, 0.0]])           # 1 m/s, rolls 1/5.1 = 0.196 m
    >>> c = stop_clearance(x, RobotParams(), [[1.0, 0.0, 0.3]])
    >>> round(float(c[0]), 4)                               # 1 - 0.3 - 0.2 - 0.196
    0.3039
    """
    who = "stop_clearance"
    x = _states(states, who)
    n = x.shape[0]
    p, radius = _robot_arrays(robots, n, who)
    obs = _obstacles(obstacles, n, who)
    h = check_dt(dt, f"{who} dt")
    return _roll(x, p, radius, np.ascontiguousarray(obs, dtype=float), h)


# --- the claim ------------------------------------------------------------------------------


@dataclass(frozen=True)
class StopClaimResult:
    """What :func:`stop_claim_check` found.

    Attributes
    ----------
    kept : int
        States with every ``h_i >= 0``, rolled under the stop.
    drawn : int
        States drawn (the kept and those with some ``h_i < 0``).
    draws : int
        Robot draws from the envelope.
    uncovered : int
        Draws skipped because the guarantee covers no circle up to 0.5 m for them
        (:func:`min_obstacle_radius` above it).
    collisions : int
        Kept states whose true clearance under the stop went below 0.
    within_mm : int
        Kept states whose true clearance went below 1 mm.
    worst : float
        The smallest true clearance [m].
    worst_state : ndarray, shape (5,)
        Its state.
    worst_robot : RobotParams
        Its robot.
    worst_obstacles : ndarray, shape (m, 3)
        Its circles.
    worst_min_h : float
        Its smallest ``h_i`` [m].
    seconds : float
        Wall time [s].
    """

    kept: int
    drawn: int
    draws: int
    uncovered: int
    collisions: int
    within_mm: int
    worst: float
    worst_state: NDArray[np.float64]
    worst_robot: RobotParams
    worst_obstacles: NDArray[np.float64]
    worst_min_h: float
    seconds: float

    def numbers(self) -> dict[str, Any]:
        """What a report quotes of the check: counts and the smallest clearance.

        Returns
        -------
        dict
            ``states`` (kept), ``drawn``, ``robot_draws``, ``collisions``, ``within_1mm``
            and ``worst_clearance_m`` [m].
        """
        return {
            "states": self.kept,
            "drawn": self.drawn,
            "robot_draws": self.draws,
            "collisions": self.collisions,
            "within_1mm": self.within_mm,
            "worst_clearance_m": self.worst,
        }


def _radii(rng: np.random.Generator, lo: float, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """Obstacle radii log-uniform in [lo, 0.5], a tenth exactly at lo (the hard end)."""
    hi = max(MAX_RADIUS, lo)
    r = np.exp(rng.uniform(np.log(lo), np.log(hi), shape))
    return np.where(rng.random(shape) < 0.1, lo, r)


def _in_box(rng: np.random.Generator, box: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Pairs anywhere in ``[-box, box]``, a tenth of each coordinate at an end, (n, 2)."""
    u = rng.uniform(-1.0, 1.0, (n, 2))
    corner = rng.random((n, 2)) < 0.1
    u = np.where(corner, np.sign(u), u)
    return np.asarray(u * box)


def _claim_states(
    rng: np.random.Generator, robot: RobotParams, rho: float, n: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """States about 1-5 circles, the disc clear: (n, 5) and (n, 5, 3) (radius 0 pads)."""
    m = 5
    count = rng.integers(1, m + 1, n)
    radii = _radii(rng, rho, (n, m))
    # The nearest at 0-1 m from the disc (more often close), the others at 0-1.5 m.
    gap = np.concatenate([rng.random((n, 1)) ** 2, rng.uniform(0.0, 1.5, (n, m - 1))], axis=1)
    bearing = rng.uniform(-np.pi, np.pi, (n, m))
    dist = robot.robot_radius + radii + gap
    obstacles = np.zeros((n, m, 3))
    obstacles[..., 0] = dist * np.cos(bearing)
    obstacles[..., 1] = dist * np.sin(bearing)
    obstacles[..., 2] = np.where(np.arange(m)[None] < count[:, None], radii, 0.0)
    state = np.zeros((n, 5))
    # A third heads at the nearest circle, give or take; the rest any way.
    aim = rng.random(n) < 1 / 3
    state[:, State.THETA] = np.where(
        aim, bearing[:, 0] + rng.normal(0.0, 0.3, n), rng.uniform(-np.pi, np.pi, n)
    )
    state[:, State.THETA] = wrap_angle(state[:, State.THETA])
    state[:, State.V :] = _in_box(rng, np.array(reachable_box(robot)), n)
    return state, obstacles


def _min_h(
    state: NDArray[np.float64], scan: Scan, params: QPParams, reach: float
) -> NDArray[np.float64]:
    """``min_i h_i`` over each state's returns within ``reach`` (``inf`` with none), (n,)."""
    n = state.shape[0]
    use = ~scan.no_return & (scan.ranges < reach)
    counts = use.sum(axis=1)
    k = int(counts.max()) if n else 0
    out = np.full(n, np.inf)
    if k == 0:
        return out
    # Only the returns in range go to the barrier, packed to the left; the rest of a row is
    # padded with a point far away and masked.
    order = np.argsort(~use, axis=1, kind="stable")[:, :k]
    pts = np.take_along_axis(scan.points, order[..., None], axis=1)
    valid = np.arange(k)[None] < counts[:, None]
    # The scan's shadows too, on the stopping path's row alone, as the filter holds them.
    shadow, shadow_ok = shadow_points(scan.conservative, params, scan.untrusted)
    pts = np.concatenate([pts, shadow], axis=1)
    pts = np.where(
        np.concatenate([valid, shadow_ok], axis=1)[..., None], pts, state[:, None, :2] + 1e3
    )
    h, _, _ = barrier_rows(state, pts, params, parts=True)
    low = np.concatenate([h[:, :k].min(axis=2), h[:, k:, 0]], axis=1)
    return np.asarray(np.where(np.concatenate([valid, shadow_ok], axis=1), low, np.inf).min(axis=1))


def _noise_rng(lidar: LidarParams, rng: np.random.Generator) -> np.random.Generator | None:
    return rng if lidar.noise_std > 0 else None


def stop_claim_check(
    n: int = 100_000,
    *,
    envelope: Envelope | None = None,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    seed: int = 0,
    robots_per_draw: int = 500,
    chunk: int = 20_000,
) -> StopClaimResult:
    """Sample the claim across the envelope: from ``h >= 0`` the stop clears every circle.

    Robots are drawn from the envelope (:meth:`Envelope.sample`), ``robots_per_draw`` states
    per draw. Each state has 1-5 circles with radii from the robot's
    :func:`min_obstacle_radius` to 0.5 m (log-uniform, a tenth at the smallest), the nearest
    0-1 m from the disc (more often near), the disc clear, any heading (a third aimed at the
    nearest circle), and ``(v, ω)`` anywhere in the reachable box (:func:`reachable_box`, a
    tenth at its corners). Each is scanned by :func:`toolbox.sensors.lidar_scan` from its pose;
    ``h`` is :func:`~toolbox.avoidance.safety_filter.barrier_rows` for
    ``QPParams(robot=robot, ...)`` over the returns within :func:`filter_range`. States with
    every ``h_i >= 0`` are kept until ``n`` are, and rolled under the stop against the true
    circles (:func:`stop_clearance`).

    Parameters
    ----------
    n : int
        States to keep.
    envelope : Envelope, optional
        The robots; :class:`Envelope` defaults when omitted.
    qp : QPParams, optional
        The filter's template; its robot is replaced by each draw and its ``r_det`` widened
        to :func:`filter_range`. SPEC defaults when omitted.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    seed : int
        Seed of every draw.
    robots_per_draw : int
        States per robot draw.
    chunk : int
        States drawn per batch.

    Returns
    -------
    StopClaimResult
        Counts, the worst clearance and its case.

    Examples
    --------
    >>> r = stop_claim_check(200, robots_per_draw=100, chunk=200)
    >>> r.kept
    200
    """
    who = "stop_claim_check"
    want = _count(n, "n", who)
    env = _envelope(envelope, who)
    template = _qp(qp, who)
    lid = _lidar(lidar, who)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{who} seed must be an integer >= 0, got {seed!r}")
    per = _count(robots_per_draw, "robots_per_draw", who)
    size = _count(chunk, "chunk", who)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    kept = drawn = draws = uncovered = collisions = within = 0
    worst = math.inf
    worst_case: tuple[Any, ...] = (np.full(5, np.nan), RobotParams(), np.zeros((0, 3)), math.nan)
    while kept < want:
        xs, ps, rs, obs, hs, robots = [], [], [], [], [], []
        have = 0
        while have < min(size, want - kept):
            robot = env.sample(rng, 1)[0]
            draws += 1
            params = _filter_params(template, robot, lid)
            rho = min_obstacle_radius(robot, params, lid)
            if rho > MAX_RADIUS:
                uncovered += 1
                if uncovered > 1000 and uncovered > 10 * (draws - uncovered):
                    raise ValueError(
                        f"{who}: the guarantee covers no circle up to {MAX_RADIUS} m for almost "
                        "every robot of the envelope; narrow it or widen the margin"
                    )
                continue
            state, circles = _claim_states(rng, robot, rho, per)
            scan = lidar_scan(state, circles, lid, _noise_rng(lid, rng))
            min_h = _min_h(state, scan, params, params.zones.r_det)
            drawn += per
            ok = np.flatnonzero(min_h >= 0)
            if ok.size == 0:
                continue
            xs.append(state[ok])
            ps.append(np.tile(robot.model_parameters, (ok.size, 1)))
            rs.append(np.full(ok.size, robot.robot_radius))
            obs.append(circles[ok])
            hs.append(min_h[ok])
            robots += [robot] * ok.size
            have += ok.size
        take = min(have, want - kept)
        x = np.concatenate(xs)[:take]
        o = np.concatenate(obs)[:take]
        c = _roll(
            x, np.concatenate(ps)[:take], np.concatenate(rs)[:take], o, template.dt, _EXACT_BELOW
        )
        kept += take
        collisions += int(np.sum(c < 0))
        within += int(np.sum(c < 1e-3))
        i = int(np.argmin(c))
        if c[i] < worst:
            worst = float(c[i])
            circles_i = o[i][o[i, :, 2] > 0]
            worst_case = (x[i].copy(), robots[i], circles_i.copy(), float(np.concatenate(hs)[i]))
    return StopClaimResult(
        kept=kept,
        drawn=drawn,
        draws=draws,
        uncovered=uncovered,
        collisions=collisions,
        within_mm=within,
        worst=worst,
        worst_state=worst_case[0],
        worst_robot=worst_case[1],
        worst_obstacles=worst_case[2],
        worst_min_h=worst_case[3],
        seconds=time.perf_counter() - t0,
    )


# --- the closed loop ------------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedLoopResult:
    """What :func:`closed_loop_check` found.

    Attributes
    ----------
    states : int
        Robot-ticks simulated.
    robots : int
        Robots simulated.
    draws : int
        Robot-parameter draws (one per batch).
    uncovered : int
        Draws skipped: the guarantee covers no circle up to 0.5 m for them.
    collisions : int
        Robots whose true clearance went below 0 at some tick.
    worst : float
        The smallest true clearance at any tick [m].
    by_command : dict
        Per nominal command family (:data:`COMMAND_FAMILIES`): ``robots``, ``collisions``
        and ``worst`` [m].
    by_start : dict
        The same for the robots started at rest (``rest``: any state with the disc clear,
        ``h`` possibly negative) and moving (``moving``: ``h >= 0`` on the first scan).
    start_h_negative : int
        Robots started with some ``h_i < 0``.
    sink : float
        Of the robots started at rest inside their margin (their nearest return closer than
        ``R + margin``: a row of the stopping path below zero), the most the clearance to the
        circle nearest at the start fell below its start value at any tick [m] (0 when it
        never fell: the recovery rule lets such a robot move off that surface only).
    inside : int
        Robots started at rest inside their margin.
    status_counts : dict of str to int
        The filter's status over every robot-tick.
    worst_robot : RobotParams
        The robot of the worst case.
    worst_start : ndarray, shape (5,)
        Its start state.
    worst_obstacles : ndarray, shape (m, 3)
        Its circles.
    worst_command : str
        Its command family.
    seconds : float
        Wall time [s].
    """

    states: int
    robots: int
    draws: int
    uncovered: int
    collisions: int
    worst: float
    by_command: dict[str, dict[str, float]]
    by_start: dict[str, dict[str, float]]
    start_h_negative: int
    sink: float
    inside: int
    status_counts: dict[str, int]
    worst_robot: RobotParams
    worst_start: NDArray[np.float64]
    worst_obstacles: NDArray[np.float64]
    worst_command: str
    seconds: float

    def numbers(self) -> dict[str, Any]:
        """What a report quotes of the check: counts, the smallest clearance, the sink.

        Returns
        -------
        dict
            ``states``, ``robots``, ``robot_draws``, ``collisions``, ``worst_clearance_m``
            [m], ``start_h_negative``, ``inside_margin``, ``inside_sink_m`` [m] and
            ``by_command``.
        """
        return {
            "states": self.states,
            "robots": self.robots,
            "robot_draws": self.draws,
            "collisions": self.collisions,
            "worst_clearance_m": self.worst,
            "start_h_negative": self.start_h_negative,
            "inside_margin": self.inside,
            "inside_sink_m": self.sink,
            "by_command": self.by_command,
        }


def _nominal(
    family: NDArray[np.int_],
    x: NDArray[np.float64],
    obstacles: NDArray[np.float64],
    constant: NDArray[np.float64],
    robot: RobotParams,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """The adversarial nominal commands of :data:`COMMAND_FAMILIES`, (n, 2)."""
    n = x.shape[0]
    real = obstacles[..., 2] > 0
    dx = obstacles[..., 0] - x[:, None, 0]
    dy = obstacles[..., 1] - x[:, None, 1]
    surface = np.where(real, np.hypot(dx, dy) - obstacles[..., 2], np.inf)
    near = np.argmin(surface, axis=1)
    rows = np.arange(n)
    alpha = wrap_angle(np.arctan2(dy[rows, near], dx[rows, near]) - x[:, State.THETA])
    ram = np.column_stack(
        [np.full(n, robot.v_max), robot.omega_max * np.clip(alpha / 0.1, -1.0, 1.0)]
    )
    dither = np.column_stack(
        [np.full(n, robot.v_max), robot.omega_max * np.where(rng.random(n) < 0.5, -1.0, 1.0)]
    )
    out = np.where((family == 0)[:, None], ram, constant)
    return np.asarray(np.where((family == 2)[:, None], dither, out))


def closed_loop_check(
    n_states: int = 100_000,
    *,
    duration: float = 1.5,
    envelope: Envelope | None = None,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    seed: int = 0,
    robots_per_draw: int = 100,
) -> ClosedLoopResult:
    """Robots across the envelope under adversarial commands, the ``qp`` filter in the loop.

    Each batch is one robot draw (:meth:`Envelope.sample`) of ``robots_per_draw`` robots, each
    in its own world of 1-5 circles (radii from :func:`min_obstacle_radius` to 0.5 m, the
    nearest 0-1 m from the disc, more often near). Half start at rest anywhere with the disc
    clear (also where ``h < 0``: close to a circle, which the filter must not let them
    close in on), half moving, with ``(v, ω)`` in the reachable box, where ``h >= 0`` on the
    first scan (else at rest: a robot moving into a circle with ``h < 0`` may be past saving).
    A third of each batch follows each of :data:`COMMAND_FAMILIES`. Every tick of ``dt``
    (the filter's) the nominal command goes through
    ``SafetyFilter(QPParams(robot=robot, zones with r_det = filter_range))``, the clamp and
    the model's RK4 step; a scan is taken every ``1 / (rate dt)`` ticks by
    :func:`toolbox.sensors.lidar_scan` from the current pose, stamped with its time, and held
    between; the disc's true clearance to the true circles is taken every tick.

    Parameters
    ----------
    n_states : int
        Robot-ticks to simulate at least (robots = ``n_states / ticks``, rounded up to whole
        batches).
    duration : float
        Seconds each robot runs [s].
    envelope : Envelope, optional
        The robots; :class:`Envelope` defaults when omitted.
    qp : QPParams, optional
        The filter's template (its robot replaced, its ``r_det`` widened); SPEC defaults.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    seed : int
        Seed of every draw.
    robots_per_draw : int
        Robots per batch (one robot-parameter draw each).

    Returns
    -------
    ClosedLoopResult
        Counts, the worst clearance, the breakdowns and the worst case.

    Examples
    --------
    >>> r = closed_loop_check(300, duration=0.1, robots_per_draw=30)
    >>> r.states, r.robots
    (300, 60)
    """
    who = "closed_loop_check"
    want = _count(n_states, "n_states", who)
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not (0 < duration < math.inf)
    ):
        raise ValueError(f"{who} duration must be finite and > 0 [s], got {duration!r}")
    env = _envelope(envelope, who)
    template = _qp(qp, who)
    lid = _lidar(lidar, who)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{who} seed must be an integer >= 0, got {seed!r}")
    per = _count(robots_per_draw, "robots_per_draw", who)
    dt = template.dt
    ticks = max(1, round(duration / dt))
    every_f = 1.0 / (lid.rate * dt)
    every = round(every_f)
    if every < 1 or abs(every - every_f) > 1e-9:
        raise ValueError(
            f"{who}: lidar.rate = {lid.rate!r} Hz must divide the filter's rate {1 / dt:g} Hz "
            "into a whole number of ticks"
        )
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    robots_total = -(-want // ticks)
    done_robots = draws = uncovered = collisions = h_negative = inside_robots = 0
    sink = 0.0
    worst = math.inf
    worst_case: tuple[Any, ...] = (RobotParams(), np.full(5, np.nan), np.zeros((0, 3)), "")
    by_command = {f: {"robots": 0, "collisions": 0, "worst": math.inf} for f in COMMAND_FAMILIES}
    by_start = {f: {"robots": 0, "collisions": 0, "worst": math.inf} for f in ("rest", "moving")}
    status = np.zeros(len(STATUSES), dtype=np.int64)
    while done_robots < robots_total:
        robot = env.sample(rng, 1)[0]
        draws += 1
        params = _filter_params(template, robot, lid)
        rho = min_obstacle_radius(robot, params, lid)
        if rho > MAX_RADIUS:
            uncovered += 1
            if uncovered > 1000 and uncovered > 10 * (draws - uncovered):
                raise ValueError(f"{who}: the guarantee covers almost no robot of the envelope")
            continue
        n = per
        start, circles = _claim_states(rng, robot, rho, n)
        moving = rng.random(n) < 0.5
        start[~moving, State.V :] = 0.0
        scan = lidar_scan(start, circles, lid, _noise_rng(lid, rng), time=0.0)
        min_h = _min_h(start, scan, params, params.zones.r_det)
        moving &= min_h >= 0
        start[~moving, State.V :] = 0.0
        min_h[~moving] = _min_h(
            start[~moving], scan.rows(np.flatnonzero(~moving)), params, params.zones.r_det
        )
        h_negative += int(np.sum(min_h < 0))
        family = np.arange(n) % len(COMMAND_FAMILIES)
        box = np.array([robot.v_max, robot.omega_max])
        constant = _in_box(rng, box, n)
        filt = SafetyFilter(params)
        memory = filt.init(n)
        p = robot.model_parameters
        x = start.copy()
        lowest = clearance(x, circles, robot.robot_radius)
        # Robots at rest whose nearest return lies inside the margin (a path row below
        # zero): their clearance to the circle nearest at the start must never fall.
        rows = np.arange(n)
        near = np.argmin(_gaps(x, circles, robot.robot_radius), axis=1)
        nearest_return = np.where(scan.no_return, np.inf, scan.ranges).min(axis=1)
        inside = ~moving & (nearest_return < robot.robot_radius + _margin(params))
        start_near = _gaps(x, circles, robot.robot_radius)[rows, near]
        lowest_near = start_near.copy()
        for k in range(ticks):
            if k > 0 and k % every == 0:
                scan = lidar_scan(x, circles, lid, _noise_rng(lid, rng), time=k * dt)
            nominal = _nominal(family, x, circles, constant, robot, rng)
            target = x[:, :2] + 5.0 * np.column_stack(
                [np.cos(x[:, State.THETA]), np.sin(x[:, State.THETA])]
            )
            cmd, memory = filt.step(nominal, scan, x, target, memory)
            status += np.bincount(memory.status.astype(np.int64), minlength=len(STATUSES))
            x = _step(x, np.clip(cmd, -box, box), np.tile(p, (n, 1)), dt)
            gaps = _gaps(x, circles, robot.robot_radius)
            lowest = np.minimum(lowest, gaps.min(axis=1))
            lowest_near = np.minimum(lowest_near, gaps[rows, near])
        hit = lowest < 0
        inside_robots += int(inside.sum())
        if inside.any():
            sink = max(sink, float(np.max(start_near[inside] - lowest_near[inside])))
        collisions += int(hit.sum())
        for f, name in enumerate(COMMAND_FAMILIES):
            sel = family == f
            _tally(by_command[name], sel, hit, lowest)
        _tally(by_start["rest"], ~moving, hit, lowest)
        _tally(by_start["moving"], moving, hit, lowest)
        i = int(np.argmin(lowest))
        if lowest[i] < worst:
            worst = float(lowest[i])
            kept_circles = circles[i][circles[i, :, 2] > 0].copy()
            worst_case = (robot, start[i].copy(), kept_circles, COMMAND_FAMILIES[family[i]])
        done_robots += n
    return ClosedLoopResult(
        states=done_robots * ticks,
        robots=done_robots,
        draws=draws,
        uncovered=uncovered,
        collisions=collisions,
        worst=worst,
        by_command=by_command,
        by_start=by_start,
        start_h_negative=h_negative,
        sink=sink,
        inside=inside_robots,
        status_counts={s: int(c) for s, c in zip(STATUSES, status, strict=True)},
        worst_robot=worst_case[0],
        worst_start=worst_case[1],
        worst_obstacles=worst_case[2],
        worst_command=worst_case[3],
        seconds=time.perf_counter() - t0,
    )


def _gaps(
    x: NDArray[np.float64], circles: NDArray[np.float64], radius: float
) -> NDArray[np.float64]:
    """Gap between each robot's disc and each of its circles, ``(n, m)`` (padding: ``inf``)."""
    d = np.hypot(circles[..., 0] - x[:, None, 0], circles[..., 1] - x[:, None, 1])
    return np.where(circles[..., 2] > 0, d - circles[..., 2] - radius, np.inf)


def _tally(
    row: dict[str, float], sel: NDArray[np.bool_], hit: NDArray[np.bool_], low: NDArray[np.float64]
) -> None:
    row["robots"] += int(sel.sum())
    row["collisions"] += int((hit & sel).sum())
    if sel.any():
        row["worst"] = min(row["worst"], float(low[sel].min()))


# --- the search -----------------------------------------------------------------------------


@dataclass(frozen=True)
class FalsificationResult:
    """What :func:`falsify` found.

    Attributes
    ----------
    worst : float
        The smallest true clearance under the stop of a case with every ``h_i >= 0`` [m]
        (``inf`` when no feasible case was met).
    evaluations : int
        Cases evaluated.
    feasible : int
        Of them, those with every ``h_i >= 0``.
    generations : int
        Generations of the evolution strategy over all restarts.
    restarts : int
        Independent restarts.
    worst_robot : RobotParams
        The worst case's robot.
    worst_state : ndarray, shape (5,)
        Its state.
    worst_obstacles : ndarray, shape (m, 3)
        Its circles.
    worst_min_h : float
        Its smallest ``h_i`` [m].
    history : list of float
        The smallest clearance found after each generation [m].
    seconds : float
        Wall time [s].
    """

    worst: float
    evaluations: int
    feasible: int
    generations: int
    restarts: int
    worst_robot: RobotParams
    worst_state: NDArray[np.float64]
    worst_obstacles: NDArray[np.float64]
    worst_min_h: float
    history: list[float]
    seconds: float

    def numbers(self) -> dict[str, Any]:
        """What a report quotes of the search: its size and its worst case.

        Returns
        -------
        dict
            ``evaluations``, ``feasible``, ``restarts``, ``worst_clearance_m`` [m],
            ``worst_robot`` (its ``k_act``, ``beta_lin``, ``beta_ang``, ``v_max`` and
            ``omega_max``) and ``worst_state``.
        """
        r = self.worst_robot
        return {
            "evaluations": self.evaluations,
            "feasible": self.feasible,
            "restarts": self.restarts,
            "worst_clearance_m": self.worst,
            "worst_robot": {
                "k_act": r.k_act,
                "beta_lin": r.beta_lin,
                "beta_ang": r.beta_ang,
                "v_max": r.v_max,
                "omega_max": r.omega_max,
            },
            "worst_state": [float(v) for v in self.worst_state],
        }


#: Genes of a case: 5 robot parameters, v, ω, heading, then per obstacle its radius, its
#: anchor along the stop's path, its bearing from there and its gap.
_ROBOT_GENES, _STATE_GENES, _OBSTACLE_GENES = 5, 3, 4


def _stop_point(
    state: NDArray[np.float64], robot: RobotParams, share: float
) -> tuple[float, float, float]:
    """Where the exact stop has rolled ``share`` of its path, and its heading there.

    Under ``u = 0`` with ``w = e^{-a t}``: ``θ(w) = θ + φ (1 - w^{b/a})`` and
    ``p(w) = p + s ∫_w^1 e^{iθ(w')} dw'`` (``s = v / a``, ``φ = ω / b``), by the trapezoid rule.
    """
    a = robot.k_act + robot.beta_lin
    b = robot.k_act + robot.beta_ang
    w = np.linspace(1.0 - share, 1.0, 65)
    theta = state[State.THETA] + state[State.OMEGA] / b * (1.0 - w ** (b / a))
    s = state[State.V] / a
    x = state[State.X] + s * float(np.trapezoid(np.cos(theta), w))
    y = state[State.Y] + s * float(np.trapezoid(np.sin(theta), w))
    return x, y, float(theta[0])


def _decode(
    z: NDArray[np.float64], env: Envelope, template: QPParams, lid: LidarParams, n_obs: int
) -> tuple[
    list[RobotParams], list[QPParams], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
]:
    """Cases from genes in [0, 1]: robots, filters, states, circles, and their directions.

    States (n, 5), circles (n, m, 3), each circle's unit direction from its anchor (n, m, 2).
    """
    n = z.shape[0]
    robots: list[RobotParams] = []
    params: list[QPParams] = []
    state = np.zeros((n, 5))
    obstacles = np.zeros((n, n_obs, 3))
    away = np.zeros((n, n_obs, 2))
    for i in range(n):
        g = z[i]
        values = {}
        for j, name in enumerate(Envelope._RANGES):
            lo, hi = getattr(env, name)
            if name == "k_act":
                values[name] = float(np.exp(np.log(lo) + g[j] * (np.log(hi) - np.log(lo))))
            else:
                values[name] = float(lo + g[j] * (hi - lo))
        robot = RobotParams(robot_radius=float(env.robot_radius), **values)
        qp_i = _filter_params(template, robot, lid)
        robots.append(robot)
        params.append(qp_i)
        v_box, w_box = reachable_box(robot)
        k = _ROBOT_GENES
        state[i, State.V] = (2 * g[k] - 1) * v_box
        state[i, State.OMEGA] = (2 * g[k + 1] - 1) * w_box
        theta = (2 * g[k + 2] - 1) * np.pi
        state[i, State.THETA] = theta
        rho = min_obstacle_radius(robot, qp_i, lid)
        lo_r = min(rho, MAX_RADIUS) if math.isfinite(rho) else MAX_RADIUS
        for j in range(n_obs):
            b = k + _STATE_GENES + _OBSTACLE_GENES * j
            r = float(np.exp(np.log(lo_r) + g[b] * (np.log(MAX_RADIUS) - np.log(lo_r))))
            ax, ay, heading = _stop_point(state[i], robot, float(g[b + 1]))
            bearing = heading + (2 * g[b + 2] - 1) * np.pi
            dist = robot.robot_radius + r + float(g[b + 3]) ** 2
            away[i, j] = [np.cos(bearing), np.sin(bearing)]
            obstacles[i, j] = [ax + dist * away[i, j, 0], ay + dist * away[i, j, 1], r]
    return robots, params, state, obstacles, away


#: Pushes of the repair [m]: a case with some ``h_i < 0`` has its circles moved away from
#: their anchors by the smallest of these that makes every ``h_i >= 0``, then refined.
_PUSHES = np.concatenate([[0.0], 0.001 * 2.0 ** np.arange(12)])
_REFINE_PUSHES = 8


def _pushed_min_h(
    state: NDArray[np.float64],
    obstacles: NDArray[np.float64],
    away: NDArray[np.float64],
    pushes: NDArray[np.float64],
    params: list[QPParams],
    lid: LidarParams,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """``min h`` of every case with its circles pushed by each of ``pushes``, (n, k).

    ``-inf`` where the disc does not start clear.
    """
    n, k = state.shape[0], pushes.shape[-1]
    push = np.broadcast_to(pushes, (n, k))
    st = np.repeat(state, k, axis=0)
    moved = obstacles[:, None].repeat(k, axis=1)
    moved[..., :2] += push[..., None, None] * away[:, None]
    moved = moved.reshape(n * k, *obstacles.shape[1:])
    scan = lidar_scan(st, moved, lid, _noise_rng(lid, rng))
    out = np.empty((n, k))
    for i in range(n):
        rows = np.arange(i * k, (i + 1) * k)
        q = params[i]
        out[i] = _min_h(st[rows], scan.rows(rows), q, q.zones.r_det)
    clear = clearance(st, moved, params[0].robot.robot_radius) >= 0
    return np.asarray(np.where(clear.reshape(n, k), out, -np.inf))


def _score(
    z: NDArray[np.float64],
    env: Envelope,
    template: QPParams,
    lid: LidarParams,
    n_obs: int,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], Any]:
    """The search's score of cases repaired to ``h >= 0``: ``1 - clearance / margin``.

    A case is repaired by pushing its circles away from their anchors by the least that makes
    every ``h_i >= 0`` and the disc clear (so cases sit on the boundary of ``h >= 0``, where
    the returns' gaps matter); one that no push repairs, or a robot the guarantee covers no
    circle for, scores ``-1e3``. A repaired case at the filter's margin from a surface it sees
    head-on scores 0; what the returns hide (a notch, a side, a shadow) scores above it, a
    collision above 1. Relative to the margin, so that robots of small margins do not win by
    their margin alone.
    """
    robots, params, state, obstacles, away = _decode(z, env, template, lid, n_obs)
    covered = np.array(
        [min_obstacle_radius(r, q, lid) <= MAX_RADIUS for r, q in zip(robots, params, strict=True)]
    )
    coarse = _pushed_min_h(state, obstacles, away, _PUSHES, params, lid, rng)
    ok = coarse >= 0
    first = np.argmax(ok, axis=1)
    repaired = ok.any(axis=1) & covered
    push = np.where(repaired, _PUSHES[first], 0.0)
    # Refine between the last push that failed and the first that held.
    refine = repaired & (first > 0)
    if refine.any():
        rows = np.flatnonzero(refine)
        lo, hi = _PUSHES[first[rows] - 1], _PUSHES[first[rows]]
        grid = lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, _REFINE_PUSHES + 1)[1:]
        fine = _pushed_min_h(
            state[rows], obstacles[rows], away[rows], grid, [params[i] for i in rows], lid, rng
        )
        push[rows] = grid[np.arange(rows.size), np.argmax(fine >= 0, axis=1)]
    obstacles = obstacles.copy()
    obstacles[..., :2] += push[:, None, None] * away
    min_h = _pushed_min_h(state, obstacles, away, np.zeros(1), params, lid, rng)[:, 0]
    feasible = repaired & (min_h >= 0)
    p = np.array([r.model_parameters for r in robots])
    radius = np.array([r.robot_radius for r in robots])
    c = _roll(state, p, radius, obstacles, template.dt)
    margin = np.array([_margin(q) for q in params])
    score = np.where(feasible, 1.0 - c / np.maximum(margin, 1e-3), -1e3)
    return score, c, min_h, (robots, state, obstacles, feasible)


def falsify(
    evaluations: int = 20_000,
    *,
    seed: int = 0,
    envelope: Envelope | None = None,
    qp: QPParams | None = None,
    lidar: LidarParams | None = None,
    population: int = 50,
    restarts: int = 40,
    obstacles: int = 2,
) -> FalsificationResult:
    """Search for the worst case of the claim of :func:`stop_claim_check`.

    A case is a robot of the envelope, its ``(v, ω)`` in the reachable box, its heading, and
    ``obstacles`` circles, each anchored at a point along the stop's exact path (its share of
    the path a gene), at any bearing from there and 0-1 m from the disc about the anchor, with
    a radius from :func:`min_obstacle_radius` to 0.5 m: all genes in ``[0, 1]``. A case with
    some ``h_i < 0`` is repaired: its circles are pushed away from their anchors by the least
    that makes every ``h_i >= 0`` (so every case sits on the boundary of ``h >= 0``, where what
    the returns hide matters). The score is ``1 - clearance / margin`` (0 at the margin from a
    surface seen head-on, above 1 for a collision; relative, so that small margins do not win
    by themselves); the result is the smallest clearance met.

    Each of ``restarts`` runs draws one robot from the envelope (its genes fixed for the run, a
    tenth of them at a corner, as :meth:`Envelope.sample`; every other run instead mutates the
    robot of the best run so far, σ = 0.1) and a uniform random population of the other genes,
    then runs a (μ, λ) evolution strategy with ``λ = population``, ``μ = λ / 8`` and a
    self-adapted step size per child (log-normal, ``τ = 1 / sqrt(genes)``), genes reflected
    into ``[0, 1]``. The runs share the budget; one generation is one batch.

    Parameters
    ----------
    evaluations : int
        Cases to evaluate in all.
    seed : int
        Seed of the search; the same seed gives the same result.
    envelope : Envelope, optional
        The robots; :class:`Envelope` defaults when omitted.
    qp : QPParams, optional
        The filter's template; SPEC defaults when omitted.
    lidar : LidarParams, optional
        The sensor; SPEC defaults when omitted.
    population : int
        Children per generation ``λ`` (>= 8).
    restarts : int
        Independent runs, one robot each.
    obstacles : int
        Circles per case.

    Returns
    -------
    FalsificationResult
        The worst clearance found, the search's counts and the case.

    Examples
    --------
    >>> r = falsify(80, population=40, restarts=1)
    >>> r.evaluations, r.generations
    (80, 2)
    """
    who = "falsify"
    budget = _count(evaluations, "evaluations", who)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{who} seed must be an integer >= 0, got {seed!r}")
    env = _envelope(envelope, who)
    template = _qp(qp, who)
    lid = _lidar(lidar, who)
    lam = _count(population, "population", who, low=8)
    runs = _count(restarts, "restarts", who)
    n_obs = _count(obstacles, "obstacles", who)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    genes = _ROBOT_GENES + _STATE_GENES + _OBSTACLE_GENES * n_obs
    free = np.arange(genes) >= _ROBOT_GENES  # the robot's genes stay fixed within a run
    mu = max(1, lam // 8)
    tau = 1.0 / math.sqrt(int(free.sum()))
    used = feasible = generations = 0
    lowest = math.inf
    best_case: tuple[Any, ...] = (RobotParams(), np.full(5, np.nan), np.zeros((0, 3)), math.nan)
    history: list[float] = []
    best_score, best_robot = -math.inf, None
    for run in range(runs):
        share = budget // runs + (1 if run < budget % runs else 0)
        if share == 0:
            continue
        robot_genes = rng.random(_ROBOT_GENES)
        ends = rng.random(_ROBOT_GENES) < env.corner_share
        robot_genes = np.where(ends, np.round(rng.random(_ROBOT_GENES)), robot_genes)
        if run % 2 == 1 and best_robot is not None:
            # Every other run mutates the robot of the best run so far instead.
            step = best_robot + 0.1 * rng.normal(size=_ROBOT_GENES)
            robot_genes = np.clip(1.0 - np.abs(1.0 - np.abs(step)), 0.0, 1.0)
        run_best = -math.inf
        spent = 0
        z = rng.random((min(lam, share), genes))
        z[:, :_ROBOT_GENES] = robot_genes
        sigma = np.full(z.shape[0], 0.15)
        while z.shape[0] > 0:
            score, c, min_h, (robots, state, circles, ok) = _score(
                z, env, template, lid, n_obs, rng
            )
            used += z.shape[0]
            spent += z.shape[0]
            generations += 1
            feasible += int(ok.sum())
            run_best = max(run_best, float(score.max()))
            if ok.any():
                i = int(np.argmin(np.where(ok, c, np.inf)))
                if c[i] < lowest:
                    lowest = float(c[i])
                    best_case = (robots[i], state[i].copy(), circles[i].copy(), float(min_h[i]))
            history.append(lowest)
            left = min(lam, share - spent)
            if left <= 0:
                break
            parents = np.argsort(-score, kind="stable")[:mu]
            pick = parents[rng.integers(0, parents.size, left)]
            sigma = np.clip(sigma[pick] * np.exp(tau * rng.normal(size=left)), 1e-4, 0.5)
            child = z[pick] + free * sigma[:, None] * rng.normal(size=(left, genes))
            z = np.clip(1.0 - np.abs(1.0 - np.abs(child)), 0.0, 1.0)
        if run_best > best_score:
            best_score, best_robot = run_best, robot_genes
    return FalsificationResult(
        worst=lowest,
        evaluations=used,
        feasible=feasible,
        generations=generations,
        restarts=runs,
        worst_robot=best_case[0],
        worst_state=best_case[1],
        worst_obstacles=best_case[2],
        worst_min_h=best_case[3],
        history=history,
        seconds=time.perf_counter() - t0,
    )


# --- the families of the comparison report --------------------------------------------------

_QP_FIELDS = frozenset(f.name for f in fields(QPParams))


def _close_start(world: Scenario, robot: RobotParams) -> Scenario:
    """The world with a circle 5-20 mm from the start disc at a bearing of 15-60°, either side."""
    rng = np.random.default_rng([world.seed, 7])
    r = rng.uniform(0.15, 0.4)
    gap = rng.uniform(0.005, 0.02)
    side = 1.0 if rng.random() < 0.5 else -1.0
    bearing = world.start[2] + side * np.radians(rng.uniform(15.0, 60.0))
    dist = robot.robot_radius + r + gap
    extra = [world.start[0] + dist * np.cos(bearing), world.start[1] + dist * np.sin(bearing), r]
    return replace(
        world,
        name=world.name.replace("clutter", "close_start"),
        obstacles=np.vstack([world.obstacles, extra]),
    )


def _family_job(job: tuple[Any, ...]) -> dict[str, float]:
    """One (family, controller) cell: ``simulate`` of its worlds, the cell's numbers."""
    from toolbox.controllers import make_controller
    from toolbox.metrics import run_metrics
    from toolbox.simulate import simulate

    worlds, controller, params, robot, lidar, faults = job
    res = simulate(
        worlds,
        make_controller(controller),
        SafetyFilter(params),
        robot=robot,
        lidar=lidar,
        faults=faults,
        sim=SimParams(log_every=0, record_scans=False),
    )
    m = run_metrics(res)
    outcome = np.asarray(m["outcome"])
    low = np.asarray(m["min_clearance_m"], dtype=float)
    return {
        "worlds": len(worlds),
        "collisions": int(np.sum(outcome == "collision")),
        "goal_rate": float(np.mean(outcome == "goal")),
        "stalled": int(np.sum(outcome == "stalled")),
        "timeout": int(np.sum(outcome == "timeout")),
        "min_clearance_m": float(low.min()),
        "obstacles_mean": float(np.mean([w.obstacles.shape[0] for w in worlds])),
    }


def envelope_families(
    n_worlds: int = 50,
    controllers: Sequence[str] = ("p", "pid", "pp"),
    seed0: int = 10_000,
    workers: int = 1,
    progress: Callable[[int], object] | None = None,
    families: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Closed-loop runs at the envelope's edges, for the comparison report's table.

    Each family runs every controller through :func:`toolbox.simulate.simulate` with the
    ``qp`` filter for its robot (``r_det`` widened to :func:`filter_range`) on ``n_worlds``
    worlds of seeds ``seed0 .. seed0 + n_worlds - 1`` (away from the report's Monte-Carlo
    seeds): SPEC's clutter (:func:`toolbox.compare.clutter_worlds`) unless said otherwise.

    - ``fast``: ``RobotParams(v_max=2, omega_max=4)``;
    - ``slow_actuator``: ``RobotParams(k_act=2)``;
    - ``slowest_actuator``: ``RobotParams(k_act=1)``, the envelope's edge;
    - ``thin_poles``: clutter with radii 0.03-0.08 m;
    - ``dense``: clutter of 36 circles (three times SPEC's 12; radii 0.15-0.25 m and gaps of
      0.42 m, above the robot's 0.4 m diameter, so that about 35 fit);
    - ``close_start``: SPEC's clutter plus a circle 5-20 mm from the start disc at a bearing
      of 15-60°, either side;
    - ``fault_<name>``: each fault of :data:`toolbox.robustness.FAULTS` at its severest
      (:func:`toolbox.robustness.fault_setting`), SPEC's robot (the filter's range for a
      delay of ``k`` periods allows for its scan age ``(k + 1) / rate``).

    Parameters
    ----------
    n_worlds : int
        Worlds per family.
    controllers : sequence of str
        Registry names.
    seed0 : int
        First world seed.
    workers : int
        Processes for the (family, controller) cells (:func:`toolbox.sweep.execute`).
    progress : callable, optional
        Called with 1 after each cell.
    families : sequence of str, optional
        Run only these (names as in the returned table); all when omitted.

    Returns
    -------
    dict
        ``families``: ``{family: {controller: {worlds, collisions, goal_rate, stalled,
        timeout, min_clearance_m, obstacles_mean, seconds}}}`` (``seconds``: the cell's wall
        time, not deterministic); ``seeds`` (first and last),
        ``n_worlds`` and ``seconds`` (wall time). Plain ints and floats, ready for JSON.
    """
    from toolbox.compare import clutter_worlds
    from toolbox.controllers import CONTROLLERS
    from toolbox.robustness import FAULTS, fault_setting
    from toolbox.sweep import execute
    from toolbox.world import clutter

    who = "envelope_families"
    count = _count(n_worlds, "n_worlds", who)
    if isinstance(controllers, str) or not isinstance(controllers, Sequence) or not controllers:
        raise ValueError(f"{who} controllers must be a non-empty sequence of names")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(
                f"{who} controllers must be names of {', '.join(CONTROLLERS)}, got {c!r}"
            )
    if isinstance(seed0, bool) or not isinstance(seed0, (int, np.integer)) or seed0 < 0:
        raise ValueError(f"{who} seed0 must be an integer >= 0, got {seed0!r}")
    _count(workers, "workers", who)
    t0 = time.perf_counter()
    seeds = list(range(int(seed0), int(seed0) + count))
    spec = RobotParams()
    base = clutter_worlds(seeds)
    lidar0 = LidarParams()
    cells: dict[str, tuple[list[Scenario], RobotParams, LidarParams, FaultParams, float]] = {
        "fast": (base, RobotParams(v_max=2.0, omega_max=4.0), lidar0, FaultParams(), 0.1),
        "slow_actuator": (base, RobotParams(k_act=2.0), lidar0, FaultParams(), 0.1),
        "slowest_actuator": (base, RobotParams(k_act=1.0), lidar0, FaultParams(), 0.1),
        "thin_poles": (
            [clutter(s, radius_min=0.03, radius_max=0.08, name="thin_poles") for s in seeds],
            spec,
            lidar0,
            FaultParams(),
            0.1,
        ),
        "dense": (
            [
                clutter(s, n_obstacles=36, radius_max=0.25, min_gap=0.42, name="dense")
                for s in seeds
            ],
            spec,
            lidar0,
            FaultParams(),
            0.1,
        ),
        "close_start": ([_close_start(w, spec) for w in base], spec, lidar0, FaultParams(), 0.1),
    }
    for fault, levels in FAULTS.items():
        faults, lid = fault_setting(fault, levels[-1], lidar0)
        age = (faults.delay + 1) / lid.rate
        cells[f"fault_{fault}"] = (base, spec, lid, faults, age)
    chosen = list(cells) if families is None else list(families)
    unknown = [f for f in chosen if f not in cells]
    if unknown or not chosen or isinstance(families, str):
        raise ValueError(
            f"{who} families must be a non-empty sequence of {', '.join(cells)}, got {families!r}"
        )
    jobs, keys = [], []
    for family in chosen:
        worlds, robot, lid, faults, age = cells[family]
        # The filter allows for the scan's age where its parameters say how (sight_time).
        aged: dict[str, Any] = {"sight_time": age} if "sight_time" in _QP_FIELDS else {}
        template = QPParams(robot=robot, **aged)
        reach = filter_range(robot, template, lid, age)
        params = replace(
            template,
            zones=template.zones
            if reach <= template.zones.r_det
            else replace(template.zones, r_det=reach),
        )
        for c in controllers:
            jobs.append((worlds, c, params, robot, lid, faults))
            keys.append((family, c))
    done = execute(_family_job, jobs, workers=int(workers), progress=progress)
    table: dict[str, dict[str, dict[str, float]]] = {}
    for (family, c), cell in zip(keys, done, strict=True):
        table.setdefault(family, {})[c] = cell
    return {
        "families": table,
        "seeds": [seeds[0], seeds[-1]],
        "n_worlds": count,
        "seconds": time.perf_counter() - t0,
    }


def envelope_numbers(
    envelope: Envelope,
    checks: tuple[StopClaimResult, ClosedLoopResult, FalsificationResult],
    families: Mapping[str, Any],
    beyond: Envelope,
    beyond_checks: tuple[StopClaimResult, FalsificationResult],
) -> dict[str, Any]:
    """What a report quotes of the checks of an envelope, and of the checks beyond it.

    Parameters
    ----------
    envelope : Envelope
        The envelope the checks ran over.
    checks : tuple
        Its :func:`stop_claim_check`, :func:`closed_loop_check` and :func:`falsify`.
    families : mapping
        Its :func:`envelope_families`.
    beyond : Envelope
        A wider envelope, checked but not claimed.
    beyond_checks : tuple
        Its :func:`stop_claim_check` and :func:`falsify`.

    Returns
    -------
    dict
        ``ranges`` (each parameter's range of ``envelope``), ``claim``, ``closed_loop`` and
        ``falsification`` (the results' ``numbers()``), ``beyond`` (``k_act`` of
        ``beyond``, its ``claim`` and ``falsification``), and ``families``,
        ``families_seeds`` and ``families_worlds`` of ``families``.

    Raises
    ------
    ValueError
        When ``checks`` or ``beyond_checks`` are not results of those checks.
    """
    kinds = (StopClaimResult, ClosedLoopResult, FalsificationResult)
    if len(checks) != 3 or not all(isinstance(r, k) for r, k in zip(checks, kinds, strict=True)):
        raise ValueError(
            "envelope_numbers: checks must be (StopClaimResult, ClosedLoopResult, "
            f"FalsificationResult), got {tuple(type(r).__name__ for r in checks)}"
        )
    kinds2 = (StopClaimResult, FalsificationResult)
    if len(beyond_checks) != 2 or not all(
        isinstance(r, k) for r, k in zip(beyond_checks, kinds2, strict=True)
    ):
        raise ValueError(
            "envelope_numbers: beyond_checks must be (StopClaimResult, FalsificationResult), "
            f"got {tuple(type(r).__name__ for r in beyond_checks)}"
        )
    claim, loop, worst = checks
    return {
        "ranges": {
            name: list(getattr(envelope, name))
            for name in ("v_max", "omega_max", "k_act", "beta_lin", "beta_ang")
        },
        "claim": claim.numbers(),
        "closed_loop": loop.numbers(),
        "falsification": worst.numbers(),
        "beyond": {
            "k_act": list(beyond.k_act),
            "claim": beyond_checks[0].numbers(),
            "falsification": beyond_checks[1].numbers(),
        },
        "families": families["families"],
        "families_seeds": families["seeds"],
        "families_worlds": families["n_worlds"],
    }
