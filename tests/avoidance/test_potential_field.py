"""The potential-field filter, SPEC (12)-(13), at hand-computed scans; its local minimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.avoidance import PotentialField
from toolbox.controllers import PIDController
from toolbox.params import LidarParams, PotentialFieldParams, SimParams
from toolbox.sensors import Scan
from toolbox.sensors import scan_from_returns as scan
from toolbox.simulate import simulate
from toolbox.world import Scenario, load_scenario

ANGLES = LidarParams().angles
STATE, TARGET = np.zeros((1, 5)), np.array([[5.0, 0.0]])


def wrapped(angle: float) -> float:
    """Hand reference of SPEC's wrap to [-π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@pytest.mark.parametrize("deg", [0, 30, -30, 45, 90, -90, 135, -135, 180])
def test_a_single_return_in_each_direction(deg):
    r = 1.2  # beyond r_warn: full speed, steering only
    f = PotentialField()
    out, mem = f.step(np.array([[0.5, 0.1]]), scan({deg: r}), STATE, TARGET, f.init(1))
    phi = math.radians(deg if deg != 180 else -180)
    # (12): F = -r̂ / r², pointing away from the return; its angle is φ + π.
    expect_force = [-math.cos(phi) / r**2, -math.sin(phi) / r**2]
    np.testing.assert_allclose(mem.force[0], expect_force, atol=1e-12)
    angle = wrapped(phi + math.pi)
    assert mem.force_angle[0] == pytest.approx(angle, abs=1e-12)
    assert out[0, 1] == pytest.approx(0.1 + angle, abs=1e-12)  # (13), k_steer = 1
    assert out[0, 0] == 0.5
    assert bool(mem.active[0])


def test_a_return_dead_ahead_turns_the_robot_right():
    # angle(F) = π wraps to -π (our decision): clockwise.
    f = PotentialField()
    out, _ = f.step(np.array([[0.5, 0.0]]), scan({0: 1.0}), STATE, TARGET, f.init(1))
    assert out[0, 1] == pytest.approx(-math.pi)


def test_two_returns_add_as_vectors():
    f = PotentialField()
    out, mem = f.step(np.array([[0.6, 0.0]]), scan({90: 1.0, -90: 0.5}), STATE, TARGET, f.init(1))
    # F_y = -(1/1² · 1 + 1/0.5² · (-1)) = 3: pushed to the left, away from the nearer return.
    np.testing.assert_allclose(mem.force[0], [0.0, 3.0], atol=1e-12)
    assert out[0, 1] == pytest.approx(math.pi / 2)
    # speed factor from the nearest return: (0.5 - 0.3) / (0.7 - 0.3) = 0.5
    assert out[0, 0] == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("r", "factor"),
    [
        (2.0, 1.0),  # r_det: not a return of the field at all
        (1.99, 1.0),
        (0.7, 1.0),  # r_warn: the factor reaches 1 exactly
        (0.5, 0.5),
        (0.4, 0.25),
        (0.3, 0.0),  # r_crit: the factor reaches 0
        (0.2, 0.0),  # clipped, never negative
    ],
)
def test_speed_factor_at_the_zone_boundaries(r, factor):
    f = PotentialField()
    out, mem = f.step(np.array([[0.8, 0.0]]), scan({90: r}), STATE, TARGET, f.init(1))
    assert mem.speed_factor[0] == pytest.approx(factor, abs=1e-12)
    assert out[0, 0] == pytest.approx(0.8 * factor, abs=1e-12)
    if r >= 2.0:  # outside r_det: no force, no steering term
        assert not mem.active[0] and out[0, 1] == 0.0
    else:
        assert bool(mem.active[0]) and out[0, 1] == pytest.approx(-math.pi / 2)


def test_steering_gain_scales_the_steering_term():
    f = PotentialField(PotentialFieldParams(k_steer=0.25))
    out, _ = f.step(np.array([[0.5, 0.2]]), scan({90: 1.0}), STATE, TARGET, f.init(1))
    assert out[0, 1] == pytest.approx(0.2 - 0.25 * math.pi / 2)


def test_empty_scan_and_no_return_rays_pass_the_command_unchanged():
    f = PotentialField()
    cmd = np.array([[0.7, -0.3], [0.7, -0.3]])
    s = scan({}, {0: 0.2})
    s = Scan(s.ranges, np.ones_like(s.no_return), s.angles, s.poses)  # row 1 flagged no-return
    out, mem = f.step(cmd, s, np.zeros((2, 5)), np.ones((2, 2)), f.init(2))
    np.testing.assert_array_equal(out, cmd)
    assert not mem.active.any() and np.all(np.isinf(mem.r_min))


def test_batch_rows_are_independent():
    f = PotentialField()
    rows = ({0: 0.9, 45: 0.6}, {}, {-120: 0.35})
    cmd = np.array([[0.5, 0.1], [0.4, 0.0], [0.3, -0.2]])
    out, _ = f.step(cmd, scan(*rows), np.zeros((3, 5)), np.ones((3, 2)), f.init(3))
    for i, row in enumerate(rows):
        one, _ = f.step(cmd[i : i + 1], scan(row), STATE, TARGET, f.init(1))
        np.testing.assert_array_equal(out[i], one[0])


def test_local_minimum_in_the_u_trap_ends_as_stalled_not_timeout():
    u = load_scenario("u_trap")
    mouth = Scenario(name="u_mouth", start=[1.0, 0.0, 0.0], obstacles=u.obstacles, goal=u.goal)
    ctrl = PIDController()
    r = simulate(mouth, ctrl, PotentialField(), sim=SimParams(record_scans=False))
    assert r.outcome.tolist() == ["stalled"]
    assert r.end_time[0] < 10.0 < mouth.t_max
    # It is a real trap: the robot sits with v = 0 where the steering cancels the pull ...
    k = int(r.end_tick[0]) - 1
    assert r.filter_memory["speed_factor"][k, 0] == 0.0
    assert abs(r.commands[k, 0, 1]) < 0.05 < abs(r.commands_raw[k, 0, 1])
    # ... and without stall detection it stays there until the time limit.
    never = SimParams(record_scans=False, stall_window=1e4)
    r2 = simulate(mouth, ctrl, PotentialField(), sim=never)
    assert r2.outcome.tolist() == ["timeout"] and r2.end_time[0] == pytest.approx(mouth.t_max)
