"""Hypothesis properties over the controller and filter registries, and the LiDAR (issue 11.7).

Every property is parametrised over ``CONTROLLERS`` or ``FILTERS``, so a new controller or
filter is covered as soon as it registers. One example is a batch of robots (the code is
batch-first), so a few dozen examples try hundreds of states. The examples are derandomised
by the "ci" profile of ``tests/conftest.py``.

What already exists and is not repeated here: ``tests/avoidance/test_emergency_stop.py``
checks, one robot at rest per example, that no filter but ``qp`` speeds up toward a return
ahead; the property below extends it to batches of moving robots, held memories, the
stronger statement ``v_safe`` in ``[min(0, v_cmd), max(0, v_cmd)]`` and a statement for
``qp``. ``tests/test_sensors.py`` checks the LiDAR against a brute-force loop for poses
near the origin with the kernels; the property below adds their numpy references, far
poses and any heading, per-robot worlds with padding, random sensors and the range limits on
every ray, against a reference written independently of both.

Known failures are strict xfails naming issue 11, with the minimal failing input found by
shrinking; their examples are not shrunk again here (see :func:`_run`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import Phase, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tests import references
from toolbox.avoidance import FILTERS, make_filter
from toolbox.avoidance.base import ANGLE_EPS
from toolbox.controllers import CONTROLLERS, clamp, make_controller
from toolbox.model import MappedFunction, build_model, rk4
from toolbox.params import DT, LidarParams, RobotParams, ZoneParams
from toolbox.sensors import Scan, lidar_scan, ray_index

ROBOT = RobotParams()
LIDAR = LidarParams()
ZONES = ZoneParams()
LIMITS = np.array([ROBOT.v_max, ROBOT.omega_max])
ANGLES = LIDAR.angles
N_RAYS = ANGLES.size
AHEAD = ray_index(0.0)  # the ray straight ahead, φ = 0
# SPEC §4: "a return ahead" is one with |φ| <= 30°.
FRONT = np.abs(ANGLES) <= math.radians(30.0) + ANGLE_EPS
FRONT_RAYS = [int(k) for k in np.flatnonzero(FRONT)]
STEP = rk4(build_model(), DT)
#: OSQP's polished solutions meet their constraints to about this much [m/s].
QP_TOL = 1e-6


# ------------------------------------------------------------------------- strategies
def _column(n: int, lo: float, hi: float, subnormal: bool = True) -> st.SearchStrategy[np.ndarray]:
    """``n`` finite floats in ``[lo, hi]``, subnormal ones (below 2.2e-308) allowed or not."""
    elements = st.floats(lo, hi, allow_subnormal=None if subnormal else False)
    return hnp.arrays(np.float64, n, elements=elements)


@st.composite
def _poses(draw: Any, n: int) -> np.ndarray:
    """``(n, 3)``: x, y up to ±1e3 m, θ any finite angle up to ±1e6 rad."""
    xy = [draw(_column(n, -1e3, 1e3)) for _ in range(2)]
    return np.column_stack([*xy, draw(_column(n, -1e6, 1e6))])


@st.composite
def _states(draw: Any, n: int, poses: np.ndarray | None = None) -> np.ndarray:
    """``(n, 5)``: the poses of :func:`_poses` (or those given), ``|v| <= v_max``, ``|ω| <=
    ω_max``: the speeds the clamped actuators (4)-(5) can reach (steady state
    ``k_act / (k_act + β) < 1`` of the clamp)."""
    pose = draw(_poses(n)) if poses is None else poses
    v = draw(_column(n, -ROBOT.v_max, ROBOT.v_max))
    omega = draw(_column(n, -ROBOT.omega_max, ROBOT.omega_max))
    return np.column_stack([pose, v, omega])


@st.composite
def _points(draw: Any, n: int, bound: float) -> np.ndarray:
    """``(n, 2)`` finite points within ``±bound`` [m]."""
    return np.column_stack([draw(_column(n, -bound, bound)) for _ in range(2)])


@st.composite
def _commands(draw: Any, n: int, scale: float, v_lo: float | None = None) -> np.ndarray:
    """``(n, 2)`` commands within ``scale`` times the clamp's box (``v >= v_lo`` if given),
    none subnormal (:func:`test_every_filter_takes_subnormal_commands` has those)."""
    v_max, w_max = scale * LIMITS
    lo = -v_max if v_lo is None else v_lo
    v = draw(_column(n, lo, v_max, subnormal=False))
    return np.column_stack([v, draw(_column(n, -w_max, w_max, subnormal=False))])


def _valid_ranges(n: int) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float64, (n, N_RAYS), elements=st.floats(LIDAR.range_min, LIDAR.range_max))


def _flags(n: int) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.bool_, (n, N_RAYS))


def _reading(nasty: list[float], **bounds: Any) -> st.SearchStrategy[float]:
    """Finite floats within ``bounds``, and ``nasty`` values among them drawn often (so that
    the strict xfails below fail on every run, not on a lucky one)."""
    finite = st.floats(allow_nan=False, allow_infinity=False, **bounds)
    return st.one_of(st.sampled_from(nasty), finite)


_TINY, _HUGE = 5e-324, float(np.finfo(float).max)
#: Readings outside the sensor's limits, by kind (SPEC §8: each is to be read conservatively).
BAD_READINGS: dict[str, st.SearchStrategy[float]] = {
    "nan": st.just(math.nan),
    "inf": st.just(math.inf),
    "-inf": st.just(-math.inf),
    "negative": _reading([-_TINY, -1e-200, -1.0, -_HUGE], max_value=0.0, exclude_max=True),
    "zero": st.sampled_from([0.0, -0.0]),
    "below_min": _reading(
        [_TINY, 1e-200, float(np.nextafter(LIDAR.range_min, 0.0))],
        min_value=0.0,
        max_value=LIDAR.range_min,
        exclude_min=True,
        exclude_max=True,
    ),
    "above_max": _reading(
        [float(np.nextafter(LIDAR.range_max, math.inf)), 1e6, _HUGE],
        min_value=LIDAR.range_max,
        exclude_min=True,
    ),
}


#: Share of the profile's max_examples, and largest batch, for the families of many cases
#: (filter x reading): one example is up to FAMILY_BATCH scans.
FAMILY_SHARE = 0.4
FAMILY_BATCH = 8


def _run(prop: Callable[[], None], known: dict[Any, str], case: Any, share: float = 1.0) -> None:
    """Run a hypothesis property with ``share`` of the profile's examples (at least 10); a
    known failure (a strict xfail) without the shrink phase.

    The minimal failing input of a known failure is in its xfail reason already; shrinking it
    again on every run would cost seconds per case for nothing.
    """
    count = max(10, round(share * settings.default.max_examples))
    if case in known:
        phases = [Phase.explicit, Phase.reuse, Phase.generate]
        prop = settings(max_examples=count, phases=phases)(prop)
    else:
        prop = settings(max_examples=count)(prop)
    prop()


def _marked(names: list[str], known: dict[str, str]) -> list[Any]:
    """Names as parameters; the known failures marked as strict xfails."""
    return [
        pytest.param(name, marks=[pytest.mark.xfail(strict=True, reason=known[name])])
        if name in known
        else name
        for name in names
    ]


def _cases(names: list[str], kinds: list[str], known: dict[tuple[str, str], str]) -> list[Any]:
    """``(name, kind)`` parameters; the known failures marked as strict xfails."""
    return [
        pytest.param(
            name,
            kind,
            id=f"{name}-{kind}",
            marks=[pytest.mark.xfail(strict=True, reason=known[name, kind])]
            if (name, kind) in known
            else [],
        )
        for name in names
        for kind in kinds
    ]


# ---------------------------------------------------------------------- 1. controllers
#: Controllers whose own output is inside the clamp's box (not only after the pipeline's
#: clamp), and why. Every other controller promises a finite raw command that the pipeline
#: clamps: a CasADi law's Function has the clamp as its ``command`` output (what the
#: simulator hands the filter), a hand-written controller is clamped by ``clamp``.
SELF_CLAMPED = {"mpc": "the clamp's box is the QP's constraint set; the plan is clipped to it"}
CONTROLLER_TICKS = 4


def _pipeline_command(
    ctrl: Any, state: np.ndarray, target: np.ndarray, memory: Any, raw: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray]:
    """The law's raw output (None for a hand-written controller) and the pipeline's clamped
    command for this tick, as the simulator computes them from ``raw``, the output of
    ``step(state, target, memory)``."""
    n = state.shape[0]
    if hasattr(ctrl, "law"):  # SPEC §2's clamp is the law Function's `command` output
        gains = np.ascontiguousarray(np.broadcast_to(ctrl.gain_matrix, (n, len(ctrl.gain_names))))
        limits = np.ascontiguousarray(np.broadcast_to(LIMITS, (n, 2)))
        law_raw, command, _ = MappedFunction(ctrl.law, n)(
            state, target, ctrl.pack(memory, n), gains, limits
        )
        return law_raw, command
    return None, clamp(raw, LIMITS[0], LIMITS[1])


@pytest.mark.parametrize("name", list(CONTROLLERS))
@given(data=st.data())
def test_every_controller_command_is_finite_and_inside_the_clamp(name, data):
    """Property: for any finite state (x, y within ±1e3 m, θ within ±1e6 rad, |v| <= v_max,
    |ω| <= ω_max) and any finite target (within ±1e6 m), every controller's raw command is
    finite on each of several ticks, stepped with its memory and the robot moved by the RK4
    step; the pipeline's clamp puts it inside |v| <= v_max, |ω| <= ω_max of RobotParams and
    changes nothing already inside. A CasADi law's raw output is not clamped (the simulator
    clamps it), so the clamp is checked on the law Function's `command` output; the
    controllers of SELF_CLAMPED promise the box for their own output."""
    ctrl = make_controller(name)
    n = data.draw(st.integers(1, 4 if name == "mpc" else 24), label="n")
    state = data.draw(_states(n), label="state")
    target = data.draw(_points(n, 1e6), label="target")
    memory = ctrl.init(n)
    advance = MappedFunction(STEP, n)
    model_p = np.ascontiguousarray(np.broadcast_to(ROBOT.model_parameters, (n, 3)))
    for _ in range(CONTROLLER_TICKS):
        raw, memory_next = ctrl.step(state, target, memory)
        assert raw.shape == (n, 2)
        assert np.all(np.isfinite(raw)), raw
        law_raw, command = _pipeline_command(ctrl, state, target, memory, raw)
        if law_raw is not None:
            np.testing.assert_array_equal(law_raw, raw)  # step runs the very law
        np.testing.assert_array_equal(command, np.clip(raw, -LIMITS, LIMITS))
        assert np.all(np.abs(command) <= LIMITS)
        if name in SELF_CLAMPED:
            assert np.all(np.abs(raw) <= LIMITS), raw
        state = advance(state, command, model_p)[0]
        memory = memory_next


# ------------------------------------------------------- 2. no speed-up toward a return
FILTER_TICKS = 3
#: Filters whose v_safe may leave the interval by round-off, and how. They are checked to
#: ROUND_OFF_ULPS units in the last place of v_cmd, and exactly as a strict xfail. Empty since
#: dwa_classic clips a held plan's scaled speed to the bound (it rounded 1 ulp past it).
ROUND_OFF: dict[str, str] = {}
ROUND_OFF_ULPS = 2
#: Filter -> why it fails on subnormal commands. Empty since dwa_classic treats a score
#: term's sum below 1e-300 as 0 (weight / sum overflowed).
KNOWN_SUBNORMAL: dict[str, str] = {}


def _speed_cases() -> list[Any]:
    cases = []
    for name in FILTERS:
        if name in ROUND_OFF:
            cases.append(pytest.param(name, False, id=f"{name}-to-round-off"))
            mark = pytest.mark.xfail(strict=True, reason=ROUND_OFF[name])
            cases.append(pytest.param(name, True, id=f"{name}-exact", marks=mark))
        else:
            cases.append(pytest.param(name, True, id=name))
    return cases


@st.composite
def _scene_with_a_return_ahead(draw: Any, n: int, front_only: bool) -> tuple[Scan, np.ndarray]:
    """A fresh scan (taken at the robot's pose) with a return ahead within ``r_det``.

    Each robot has at least one ray with ``|φ| <= 30°`` flagged as a return at a range in
    ``[range_min, r_det)``; the other rays read anything in ``[range_min, range_max]``, flagged
    or not. With ``front_only`` no ray outside the front cone has a return within ``r_det``.
    """
    ranges, no_return = draw(_valid_ranges(n)), draw(_flags(n))
    rows = np.arange(n)
    ray = np.array(draw(st.lists(st.sampled_from(FRONT_RAYS), min_size=n, max_size=n)))
    ranges[rows, ray] = draw(_column(n, LIDAR.range_min, np.nextafter(ZONES.r_det, 0.0)))
    no_return[rows, ray] = False
    if front_only:
        ranges[:, ~FRONT] = np.maximum(ranges[:, ~FRONT], ZONES.r_det)
    ranges = np.where(no_return, LIDAR.range_max, ranges)
    state = draw(_states(n))
    return Scan(ranges, no_return, ANGLES.copy(), state[:, :3].copy()), state


@st.composite
def _speed_case(draw: Any, qp: bool) -> tuple[Scan, np.ndarray, np.ndarray, list[np.ndarray]]:
    """1 to 16 robots: the scene, targets within ±1e3 m, and FILTER_TICKS commands (within the
    box for qp, what the simulator hands it; within 1.5 times the box otherwise)."""
    n = draw(st.integers(1, 16))
    scan, state = draw(_scene_with_a_return_ahead(n, front_only=qp))
    target = draw(_points(n, 1e3))
    commands = [draw(_commands(n, 1.0 if qp else 1.5)) for _ in range(FILTER_TICKS)]
    return scan, state, target, commands


#: At rest at the origin in a ring of returns at 1 m, the command slowing from 1 to 0.03 m/s.
_RING_SLOWING = (
    Scan(np.ones((1, N_RAYS)), np.zeros((1, N_RAYS), dtype=bool), ANGLES.copy(), np.zeros((1, 3))),
    np.zeros((1, 5)),
    np.zeros((1, 2)),
    [np.array([[1.0, 0.0]]), np.array([[0.03, 0.0]]), np.array([[0.03, 0.0]])],
)


@pytest.mark.parametrize(("name", "exact"), _speed_cases())
def test_no_filter_speeds_up_toward_a_return_ahead(name, exact):
    """Property, for a fresh scan (taken at the robot's pose) with a return ahead (|φ| <= 30°)
    within r_det, any other returns, a moving robot (|v| <= v_max, |ω| <= ω_max) and a new
    command each tick with the filter's memory held (dwa_classic holds its plan):

    * every filter but qp: v_safe lies in [min(0, v_cmd), max(0, v_cmd)] for any v_cmd within
      1.5 times the box: never faster than asked, never the other way; in particular
      v_safe <= max(v_cmd, 0). SPEC §4's filters scale v by a factor in [0, 1] (pf and dwa by
      their clipped speed factors, vfh by 0.7 or 0, the emergency stop by 0); dwa_classic,
      which picks v from its samples, intersects its window with that interval
      (follow_command, on by default) and scales a held plan down to it.
    * qp: minimal intervention on a weighted (v, ω), it may trade a little v for ω and may
      drive on out of a margin it is already inside; what holds is the truthful statement:
      output finite and inside the box (to OSQP's tolerance) for a nominal in the box; and
      when every return within r_det is in the front cone and the robot is outside the margin
      of each (every barrier h_i(x) >= 0, memory min_h >= 0),
      v_safe <= max(v_nom, 0) + QP_TOL. (Returns beside or behind, or a robot already inside
      the margin, can make it add forward speed: a ring at 1 m around a robot at
      v = 1 m/s, ω = -1 rad/s with v_nom = 0 gives v = 0.019 m/s.)
    """
    qp = name == "qp"

    @given(case=_speed_case(qp))
    def prop(case):
        scan, state, target, commands = case
        f = make_filter(name)
        memory = f.init(len(scan))
        for cmd in commands:
            out, memory = f.step(cmd, scan, state, target, memory)
            assert out.shape == cmd.shape and np.all(np.isfinite(out)), out
            v_cmd, v_safe = cmd[:, 0], out[:, 0]
            if qp:
                assert np.all(np.abs(out) <= LIMITS + QP_TOL), out
                inside = memory.min_h >= 0
                over = v_safe - np.maximum(v_cmd, 0.0)
                assert np.all(over[inside] <= QP_TOL), (over, memory.status)
            else:
                slack = 0.0 if exact else ROUND_OFF_ULPS * np.spacing(np.abs(v_cmd))
                assert np.all(v_safe <= np.maximum(v_cmd, 0.0) + slack), (v_cmd, v_safe)
                assert np.all(v_safe >= np.minimum(v_cmd, 0.0) - slack), (v_cmd, v_safe)

    if not qp:  # the minimal failing input of ROUND_OFF, a regression case for every filter
        prop = example(case=_RING_SLOWING)(prop)
    _run(prop, ROUND_OFF if exact else {}, name)


@pytest.mark.parametrize("name", _marked(list(FILTERS), KNOWN_SUBNORMAL))
def test_every_filter_takes_subnormal_commands(name):
    """Property: with the scenes of the property above and commands whose v and ω are zero
    or subnormal (|·| < 2.2e-308, what a law gives a robot within that distance of its
    target), every filter's output is finite, inside [min(0, v_cmd), max(0, v_cmd)] for v
    (but qp, whose barrier may ask for a little speed), and computed without a
    floating-point warning (pytest runs with warnings as errors), on each of three ticks."""

    @given(data=st.data())
    def prop(data):
        n = data.draw(st.integers(1, FAMILY_BATCH), label="n")
        scan, state = data.draw(_scene_with_a_return_ahead(n, front_only=False), label="scene")
        target = data.draw(_points(n, 1e3), label="target")
        f = make_filter(name)
        memory = f.init(n)
        tiny = np.finfo(float).tiny
        for _ in range(FILTER_TICKS):
            cmd = np.column_stack([data.draw(_column(n, -tiny, tiny)) for _ in range(2)])
            out, memory = f.step(cmd, scan, state, target, memory)
            assert out.shape == (n, 2) and np.all(np.isfinite(out)), out
            if name != "qp":
                v_cmd, v_safe = cmd[:, 0], out[:, 0]
                assert np.all(v_safe <= np.maximum(v_cmd, 0.0)), (v_cmd, v_safe)
                assert np.all(v_safe >= np.minimum(v_cmd, 0.0)), (v_cmd, v_safe)

    _run(prop, KNOWN_SUBNORMAL, name, FAMILY_SHARE)


# ---------------------------------------------------------------- 3. bad readings
#: The scene every minimal failing input below was shrunk to, but for the ray it names.
_RING = "one robot at rest at the origin (θ = 0), target (0, 0), every ray a return at 1 m"
#: (filter, kind) -> why a case fails, with its minimal failing input (strict xfails). Empty
#: since every filter reads an untrusted range as a return at range_min (Scan.conservative):
#: the 30 cases found before that (NaN, ±inf, negative, zero, huge readings in pf, dwa, vfh,
#: qp and dwa_classic) all pass.
KNOWN_NONFINITE: dict[tuple[str, str], str] = {}
KNOWN_FREE_SPACE: dict[tuple[str, str], str] = {}
FREE_SPACE_KINDS = ["nan", "inf", "-inf", "negative", "zero", "below_min"]


@st.composite
def _scene_with_bad_readings(draw: Any, n: int, kind: str) -> tuple[Scan, np.ndarray]:
    """A scan whose readings are valid but for a random set of rays (at least one per robot)
    reading ``kind``, or (a sensor gone wrong) whose every ray reads one value of ``kind``;
    flags arbitrary; scan poses finite; the robot up to 1 m and 1 rad from the pose the scan
    was taken at (a held scan)."""
    ranges, no_return = draw(_valid_ranges(n)), draw(_flags(n))
    if draw(st.booleans()):  # some rays
        bad = draw(hnp.arrays(np.bool_, (n, N_RAYS)))
        ray = draw(st.lists(st.integers(0, N_RAYS - 1), min_size=n, max_size=n))
        bad[np.arange(n), ray] = True
        values = draw(hnp.arrays(np.float64, (n, N_RAYS), elements=BAD_READINGS[kind]))
    else:  # the whole scan
        bad = np.ones((n, N_RAYS), dtype=bool)
        one = draw(hnp.arrays(np.float64, n, elements=BAD_READINGS[kind]))
        values = np.repeat(one[:, None], N_RAYS, axis=1)
    poses = draw(_poses(n))
    moved = poses + np.column_stack(
        [draw(_column(n, -1.0, 1.0)) for _ in range(3)]
    )  # where the robot is now
    state = draw(_states(n, moved))
    return Scan(np.where(bad, values, ranges), no_return, ANGLES.copy(), poses), state


@pytest.mark.parametrize(
    ("name", "kind"), _cases(list(FILTERS), list(BAD_READINGS), KNOWN_NONFINITE)
)
def test_every_filter_output_is_finite_for_any_scan(name, kind):
    """Property: for any scan whose ranges include readings of ``kind`` (NaN, ±inf, negative,
    zero, below range_min, above range_max) on any rays, with arbitrary no_return flags and
    finite poses, any finite state and command, every filter returns finite commands of
    shape (n, 2), without raising (or warning: pytest runs with warnings as errors), on each
    of two ticks with its memory."""

    @given(data=st.data())
    def prop(data):
        n = data.draw(st.integers(1, FAMILY_BATCH), label="n")
        scan, state = data.draw(_scene_with_bad_readings(n, kind), label="scene")
        target = data.draw(_points(n, 1e3), label="target")
        f = make_filter(name)
        memory = f.init(n)
        for _ in range(2):
            cmd = data.draw(_commands(n, 1.5), label="command")
            out, memory = f.step(cmd, scan, state, target, memory)
            assert out.shape == (n, 2) and np.all(np.isfinite(out)), out

    _run(prop, KNOWN_NONFINITE, (name, kind), FAMILY_SHARE)


@pytest.mark.parametrize(
    ("name", "kind"), _cases(list(FILTERS), FREE_SPACE_KINDS, KNOWN_FREE_SPACE)
)
def test_a_bad_reading_ahead_never_counts_as_free_space(name, kind):
    """Property: let a fresh scan (taken at the robot's pose) have valid readings in
    [range_min, range_max] on every ray, flags arbitrary, but for the ray straight ahead
    (φ = 0), which is flagged as a return and reads ``kind`` (NaN, ±inf, negative, zero or
    below range_min); the reference scan is the same with that ray at range_min, the
    conservative reading SPEC §8 asks for. Then for any v_cmd in (0, v_max], any ω_cmd in the
    box and any state, the filter's v on the bad scan is finite and at most
    max(v on the reference scan, 0): the bad reading yields no more forward speed than the
    conservative one, stopping always allowed (qp's answer to a return at range_min may be to
    back away, and the stop is no less safe). To OSQP's tolerance for qp, exact otherwise."""

    @given(data=st.data())
    def prop(data):
        n = data.draw(st.integers(1, FAMILY_BATCH), label="n")
        ranges, no_return = data.draw(_valid_ranges(n), label="ranges"), data.draw(_flags(n))
        ranges = np.where(no_return, LIDAR.range_max, ranges)
        no_return[:, AHEAD] = False
        bad, ref = ranges.copy(), ranges.copy()
        bad[:, AHEAD] = data.draw(hnp.arrays(np.float64, n, elements=BAD_READINGS[kind]))
        ref[:, AHEAD] = LIDAR.range_min
        state = data.draw(_states(n), label="state")
        pose = state[:, :3].copy()
        cmd = data.draw(_commands(n, 1.0, v_lo=np.finfo(float).tiny), label="command")
        target = data.draw(_points(n, 1e3), label="target")
        f = make_filter(name)
        out_ref, _ = f.step(
            cmd, Scan(ref, no_return, ANGLES.copy(), pose), state, target, f.init(n)
        )
        out_bad, _ = f.step(
            cmd, Scan(bad, no_return, ANGLES.copy(), pose), state, target, f.init(n)
        )
        tol = QP_TOL if name == "qp" else 0.0
        v_bad, v_ref = out_bad[:, 0], out_ref[:, 0]
        assert np.all(np.isfinite(v_bad)), v_bad
        assert np.all(v_bad <= np.maximum(v_ref, 0.0) + tol), (v_bad, v_ref)

    _run(prop, KNOWN_FREE_SPACE, (name, kind), FAMILY_SHARE)


# --------------------------------------------------------------------- 4. the LiDAR
def _reference_scan(
    poses: np.ndarray, worlds: list[np.ndarray], params: LidarParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ranges, no-return flags and an ambiguity mask, one ray and one circle at a time.

    Written from SPEC §5 alone, in Python floats: ray ``k`` of a robot at ``(x, y, θ)`` leaves
    along ``u = (cos φ cos θ - sin φ sin θ, cos φ sin θ + sin φ cos θ)`` (the transform of
    SPEC §5), ``φ = -π + 2π k / n_rays``. With ``f = sensor - centre``, ``|f + t u|² = R²`` is
    ``t² + 2 β t + γ = 0``, ``β = f·u``, ``γ = |f|² - R²``; outside the circle (``γ > 0``) the
    roots have the sign of ``-β``, so the ray hits iff ``β < 0`` and ``β² - γ >= 0``, first at
    ``t = -β - sqrt(β² - γ)`` (no cancellation: both terms are >= 0). Inside (``γ <= 0``) the
    solid surrounds the sensor: 0 on every ray. Radius 0 is padding. The range is the
    nearest hit, ``range_min`` below it, ``range_max`` with the flag when none is within it.

    ``ambiguous`` marks what floating point cannot decide, where the two sides of the test
    may round differently: a sensor on a circle (|γ| within 1e-9 of |f|² + R²: inside or
    out), a ray grazing a circle (β² - γ within 1e-11 (|f|² + R²)² of 0, where a rounding of
    the discriminant moves the hit by more than 1e-9 m or removes it), a hit within 1e-9 m
    of range_max (flag either way).
    """
    k = params.n_rays
    phi = [-math.pi + 2.0 * math.pi * j / k for j in range(k)]
    n = len(poses)
    ranges, no_return = np.zeros((n, k)), np.zeros((n, k), dtype=bool)
    ambiguous = np.zeros((n, k), dtype=bool)
    for i, (x, y, th) in enumerate(poses.tolist()):
        circles = [c for c in worlds[i].tolist() if c[2] > 0]
        rel = [(x - cx, y - cy, r) for cx, cy, r in circles]
        inside = any(fx * fx + fy * fy - r * r <= 0 for fx, fy, r in rel)
        on_circle = any(
            abs(fx * fx + fy * fy - r * r) <= 1e-9 * (fx * fx + fy * fy + r * r)
            for fx, fy, r in rel
        )
        ambiguous[i] |= on_circle
        for j in range(k):
            ux = math.cos(phi[j]) * math.cos(th) - math.sin(phi[j]) * math.sin(th)
            uy = math.cos(phi[j]) * math.sin(th) + math.sin(phi[j]) * math.cos(th)
            best = 0.0 if inside else math.inf
            for fx, fy, r in rel:
                beta = fx * ux + fy * uy
                gamma = fx * fx + fy * fy - r * r
                disc = beta * beta - gamma
                if abs(disc) <= 1e-11 * (fx * fx + fy * fy + r * r) ** 2:
                    ambiguous[i, j] = True
                if gamma > 0 and beta < 0 and disc >= 0:
                    best = min(best, -beta - math.sqrt(disc))
            ambiguous[i, j] |= abs(best - params.range_max) <= 1e-9
            if best > params.range_max:
                ranges[i, j], no_return[i, j] = params.range_max, True
            else:
                ranges[i, j] = max(best, params.range_min)
    return ranges, no_return, ambiguous


@st.composite
def _lidar_params(draw: Any) -> LidarParams:
    """The SPEC sensor, or any other: 1 to 180 rays, range limits from 1 cm to 30 m."""
    if draw(st.booleans()):
        return LIDAR
    range_min = draw(st.floats(0.01, 1.0))
    range_max = draw(st.floats(range_min + 0.5, 30.0))
    return LidarParams(n_rays=draw(st.integers(1, 180)), range_min=range_min, range_max=range_max)


@st.composite
def _world(draw: Any, pose: np.ndarray, reach: float) -> np.ndarray:
    """Up to 8 circles (radius 0.05 to 3 m) around the pose, each with a gap of 0.2 m to
    ``reach`` between its surface and the sensor, but (one world in ten) the first, which holds
    the sensor; and up to two padding rows (radius 0)."""
    m = draw(st.integers(0, 8))
    bearing = draw(_column(m, -math.pi, math.pi))
    radius = draw(_column(m, 0.05, 3.0))
    gap = draw(_column(m, 0.2, reach))
    if m and draw(st.integers(0, 9)) == 0:  # the sensor inside, at least 1 cm from the centre
        gap[0] = max(-draw(st.floats(0.05, 2.0)), 0.01 - radius[0])
    centre = pose[:2] + (gap + radius)[:, None] * np.column_stack(
        [np.cos(bearing), np.sin(bearing)]
    )
    circles = np.column_stack([centre, radius])
    n_pad = draw(st.integers(0, 2))
    pad = np.column_stack([*(draw(_column(n_pad, -1e3, 1e3)) for _ in range(2)), np.zeros(n_pad)])
    rows = np.concatenate([circles, pad])
    return rows[draw(st.permutations(list(range(rows.shape[0]))))] if rows.size else rows


@pytest.mark.parametrize("compiled", [True, False])
def test_lidar_matches_a_brute_force_reference_on_random_worlds(compiled, monkeypatch):
    """Property: for 1 to 4 robots anywhere (x, y within ±1e3 m, θ within ±1e6 rad), circles
    around them (one world shared, or one per robot, padded with radius-0 rows to one array)
    and any sensor, with either kernel set: every range lies in [range_min, range_max]; a
    ray flagged no_return reads range_max; the ray angles are SPEC §5's; and the ranges equal
    the brute-force reference to 1e-9 m, flagged no_return exactly where it finds no hit
    within range_max (but where floating point cannot decide, see :func:`_reference_scan`)."""

    @given(data=st.data())
    def prop(data):
        params = data.draw(_lidar_params(), label="params")
        n = data.draw(st.integers(1, 4), label="n")
        poses = data.draw(_poses(n), label="poses")
        reach = params.range_max + 3.0
        if data.draw(st.booleans(), label="shared world"):
            world = data.draw(_world(poses[0], reach), label="world")
            worlds, obstacles = [world] * n, world
        else:
            worlds = [data.draw(_world(p, reach), label="world") for p in poses]
            m = max(w.shape[0] for w in worlds)
            obstacles = np.zeros((n, m, 3))
            for i, w in enumerate(worlds):
                obstacles[i, : w.shape[0]] = w
        scan = lidar_scan(poses, obstacles, params)
        k = params.n_rays
        assert scan.ranges.shape == (n, k) and scan.no_return.shape == (n, k)
        assert np.all((scan.ranges >= params.range_min) & (scan.ranges <= params.range_max))
        assert np.all(scan.ranges[scan.no_return] == params.range_max)
        want_angles = [-math.pi + 2.0 * math.pi * j / k for j in range(k)]
        np.testing.assert_allclose(scan.angles, want_angles, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(scan.poses, poses)
        ranges, no_return, ambiguous = _reference_scan(poses, worlds, params)
        ok = ~ambiguous
        np.testing.assert_allclose(scan.ranges[ok], ranges[ok], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(scan.no_return[ok], no_return[ok])

    if not compiled:  # the kernel's numpy reference (tests/references.py)
        references.install(monkeypatch)
    _run(prop, {}, None, share=2.0)  # cheap: twice the profile's examples
