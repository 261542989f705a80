"""The shared emergency stop of SPEC §4, and safety properties of every registered filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.avoidance import FILTERS, emergency_stop, make_filter
from toolbox.params import LidarParams, QPParams, ZoneParams
from toolbox.sensors import Scan
from toolbox.sensors import ray_index as ray
from toolbox.sensors import scan_from_returns as scan

ANGLES = LidarParams().angles  # φ_k = -π + 5° k
Z = ZoneParams()
AVOIDING = [name for name in FILTERS if name != "none"]


@pytest.mark.parametrize(
    ("deg", "r", "v", "stops"),
    [
        (0, 0.29, 0.5, True),
        (0, 0.30, 0.5, False),  # exactly at r_crit is not inside the critical zone
        (30, 0.2, 0.5, True),  # the cone |φ| <= 30° is closed
        (-30, 0.2, 0.5, True),
        (35, 0.2, 0.5, False),
        (-35, 0.2, 0.5, False),
        (180, 0.2, 0.5, False),  # behind the robot while it drives forward
        (180, 0.2, -0.5, True),
        (150, 0.2, -0.5, True),  # |φ| >= 150° is closed too
        (-150, 0.2, -0.5, True),
        (145, 0.2, -0.5, False),
        (0, 0.2, -0.5, False),  # ahead, reversing away from it
        (0, 0.2, 0.0, False),  # standing still: nothing to stop
    ],
)
def test_the_stop_rule_at_hand_placed_returns(deg, r, v, stops):
    cmd = np.array([[v, 0.7]])
    out, stopped = emergency_stop(cmd, scan({deg: r}), Z)
    assert bool(stopped[0]) is stops
    assert out[0, 0] == (0.0 if stops else v)
    assert out[0, 1] == 0.7  # ω always passes, so the robot can turn away
    assert cmd[0, 0] == v  # the input is not modified


def test_rays_without_return_never_stop_the_robot():
    s = scan({0: 0.2})
    s = Scan(s.ranges, np.ones_like(s.no_return), s.angles, s.poses)  # flagged: no return
    out, stopped = emergency_stop(np.array([[0.5, 0.0]]), s, Z)
    assert not stopped[0] and out[0, 0] == 0.5


def test_batch_matches_a_brute_force_loop():
    rng = np.random.default_rng(7)
    n = 40
    ranges = rng.uniform(0.1, 1.0, size=(n, 72))
    no_return = rng.random((n, 72)) < 0.7
    s = Scan(ranges, no_return, ANGLES.copy(), np.zeros((n, 3)))
    cmd = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)])
    out, stopped = emergency_stop(cmd, s, Z)
    for i in range(n):
        hit_ahead = hit_behind = False
        for k in range(72):
            deg = -180 + 5 * k  # exact integer degrees of ray k
            if no_return[i, k] or ranges[i, k] >= 0.3:
                continue
            hit_ahead |= abs(deg) <= 30
            hit_behind |= abs(deg) >= 150
        expect = bool((cmd[i, 0] > 0 and hit_ahead) or (cmd[i, 0] < 0 and hit_behind))
        assert bool(stopped[i]) is expect
        assert out[i, 0] == (0.0 if expect else cmd[i, 0])
        assert out[i, 1] == cmd[i, 1]


@pytest.mark.parametrize("name", AVOIDING)
def test_every_filter_ends_with_the_emergency_stop(name):
    # SPEC §4: the stop does not apply to qp (its barrier replaces it); its ablation turns it on.
    f = make_filter(name, QPParams(emergency_stop=True)) if name == "qp" else make_filter(name)
    state, target = np.zeros((2, 5)), np.array([[5.0, 0.0], [-5.0, 0.0]])
    s = scan({0: 0.25}, {180: 0.25})  # robot 0: wall dead ahead; robot 1: wall behind
    cmd = np.array([[0.8, 0.3], [-0.8, 0.3]])  # robot 0 drives at it, robot 1 reverses into it
    out, _ = f.step(cmd, s, state, target, f.init(2))
    np.testing.assert_array_equal(out[:, 0], [0.0, 0.0])
    assert np.all(np.isfinite(out[:, 1]))


@pytest.mark.parametrize("name", list(FILTERS))
def test_every_filter_passes_the_command_through_on_an_empty_scan(name):
    f = make_filter(name)
    cmd = np.array([[0.8, -0.4], [-0.3, 1.7]])
    out, _ = f.step(cmd, scan({}, {}), np.zeros((2, 5)), np.ones((2, 2)), f.init(2))
    np.testing.assert_array_equal(out, cmd)


@pytest.mark.parametrize("name", list(FILTERS))
def test_every_filter_memory_has_the_batch_axis_and_keeps_its_type(name):
    f = make_filter(name)
    mem0 = f.init(3)
    s = scan({0: 1.0}, {90: 0.5}, {})
    _, mem1 = f.step(np.ones((3, 2)), s, np.zeros((3, 5)), np.ones((3, 2)), mem0)
    assert type(mem1) is type(mem0)
    skip = mem0.unlogged() if hasattr(mem0, "unlogged") else ()  # e.g. qp's OSQP workspace
    for key, a in mem0._asdict().items():
        if key in skip:
            continue
        b = getattr(mem1, key)
        assert np.shape(a)[0] == 3 and np.shape(a) == np.shape(b)


def test_make_filter_refuses_unknown_names_and_wrong_parameters():
    with pytest.raises(ValueError, match="filter must be one of"):
        make_filter("qp-typo")
    with pytest.raises(ValueError, match="PotentialFieldParams"):
        make_filter("pf", ZoneParams())
    with pytest.raises(ValueError, match="takes no parameters"):
        make_filter("none", ZoneParams())


def test_filters_refuse_mismatched_shapes():
    f = make_filter("vfh")
    with pytest.raises(ValueError, match="command must have shape"):
        f.step(np.ones(2), scan({}), np.zeros((1, 5)), np.ones((1, 2)), f.init(1))
    with pytest.raises(ValueError, match=r"scan.ranges must have shape \(2, 72\)"):
        f.step(np.ones((2, 2)), scan({}), np.zeros((2, 5)), np.ones((2, 2)), f.init(2))


# A scan with at least one return ahead (|φ| <= 30°) inside r_det, and anything elsewhere.
_front_rays = [ray(d) for d in range(-30, 31, 5)]


@st.composite
def _scans_with_obstacle_ahead(draw):
    ranges = np.array(draw(st.lists(st.floats(0.1, 10.0), min_size=72, max_size=72)))
    returned = np.array(draw(st.lists(st.booleans(), min_size=72, max_size=72)))
    k = draw(st.sampled_from(_front_rays))
    ranges[k] = draw(st.floats(0.1, 1.99))
    returned[k] = True
    ranges = np.where(returned, ranges, 10.0)
    return Scan(ranges[None], ~returned[None], ANGLES.copy(), np.zeros((1, 3)))


# SPEC §4's own filters only scale v. The qp filter minimises a weighted change of (v, ω): it
# may give a little forward speed for a large change of ω where that keeps the barrier (its
# safety is tested in test_safety_filter.py), so this property is not one of its claims.
@pytest.mark.parametrize("name", [f for f in FILTERS if f != "qp"])
@settings(max_examples=60, deadline=None)
@given(
    s=_scans_with_obstacle_ahead(),
    v=st.floats(-2.0, 2.0),
    w=st.floats(-3.0, 3.0),
    pose=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi)),
    goal=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
)
def test_no_filter_increases_forward_speed_toward_an_obstacle_ahead(name, s, v, w, pose, goal):
    f = make_filter(name)
    state = np.array([[*pose, 0.0, 0.0]])
    out, _ = f.step(np.array([[v, w]]), s, state, np.array([goal]), f.init(1))
    assert out[0, 0] <= max(v, 0.0)  # never faster forward than asked, never forward if not
    assert abs(out[0, 0]) <= abs(v)
    assert np.all(np.isfinite(out))


def test_a_filter_written_on_the_base_gets_the_checks_the_conservative_reading_and_the_stop():
    # A user's filter writes its rule only: full speed ahead whatever it sees. The base's step
    # checks the shapes, hands the rule the conservative reading (a NaN ray reads as a
    # return at range_min) and ends with the emergency stop of SPEC §4.
    from typing import NamedTuple

    from toolbox.avoidance import ScanFilter

    class Memory(NamedTuple):
        nearest: np.ndarray
        stopped: np.ndarray

    class Reckless(ScanFilter[Memory]):
        name = "reckless"

        def __init__(self) -> None:
            self.params = QPParams()  # any parameter set with zones

        def init(self, n):
            return Memory(np.full(n, np.inf), np.zeros(n, dtype=bool))

        def _rule(self, tick):
            seen = np.where(tick.scan.no_return, np.inf, tick.scan.ranges).min(axis=1)
            n = tick.command.shape[0]
            return np.tile([1.0, 0.0], (n, 1)), tick.memory._replace(nearest=seen)

    f = Reckless()
    s = scan({0.0: float("nan")})  # one lying ray, dead ahead
    out, mem = f.step(np.array([[0.5, 0.2]]), s, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))
    assert mem.nearest[0] == s.range_min  # the rule saw the conservative reading
    np.testing.assert_array_equal(out, [[0.0, 0.0]])  # and the stop held it
    assert mem.stopped[0]
    clear = scan({90.0: 2.0})
    out, mem = f.step(np.array([[0.5, 0.2]]), clear, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))
    np.testing.assert_array_equal(out, [[1.0, 0.0]])
    assert not mem.stopped[0]
    with pytest.raises(ValueError, match="Reckless: command must have shape"):
        f.step(np.zeros(2), clear, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))
