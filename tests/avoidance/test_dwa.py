"""The sector filter SPEC calls DWA, (14)-(15), at hand-computed scans; its dead end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.avoidance import DWA, sector_ranges
from toolbox.controllers import PIDController
from toolbox.params import DWAParams, LidarParams, SimParams
from toolbox.sensors import Scan
from toolbox.sensors import ray_index as ray
from toolbox.sensors import scan_from_returns as scan
from toolbox.simulate import simulate
from toolbox.world import load_scenario

ANGLES = LidarParams().angles
STATE, TARGET = np.zeros((1, 5)), np.array([[5.0, 0.0]])
F30, S90 = math.radians(30), math.radians(90)


@pytest.mark.parametrize(
    ("deg", "sector"),
    [
        (0, "front"),
        (30, "front"),  # |φ| <= 30° is closed
        (-30, "front"),
        (35, "left"),
        (90, "left"),  # 30° < φ <= 90°
        (-35, "right"),
        (-90, "right"),  # -90° <= φ < -30°
        (95, None),
        (-95, None),
        (180, None),
    ],
)
def test_sectors_at_their_boundary_rays(deg, sector):
    ranges = sector_ranges(scan({deg: 1.0}), F30, S90)
    got = dict(zip(("front", "left", "right"), (float(r[0]) for r in ranges), strict=True))
    for name, value in got.items():
        assert value == (1.0 if name == sector else math.inf)


def test_sector_minimum_ignores_no_return_rays():
    s = scan({0: 0.8, 10: 0.5})
    no_return = s.no_return.copy()
    no_return[0, ray(10)] = True
    r_front, _, _ = sector_ranges(Scan(s.ranges, no_return, s.angles, s.poses), F30, S90)
    assert r_front[0] == 0.8


def test_a_single_return_ahead_far_away_keeps_the_speed_the_clip_of_14():
    # Unclipped, (14) would multiply by (1.5 - 0.3) / 0.7 = 1.714 and speed the robot up.
    f = DWA()
    out, mem = f.step(np.array([[0.8, 0.2]]), scan({0: 1.5}), STATE, TARGET, f.init(1))
    assert out[0, 0] == 0.8 and mem.speed_factor[0] == 1.0
    # (15): both sides empty, a tie, goes left: ω + 1.5 / 1.5
    assert out[0, 1] == pytest.approx(0.2 + 1.0) and mem.side[0] == 1


def test_a_single_return_ahead_in_the_warning_zone():
    f = DWA()
    out, _ = f.step(np.array([[0.8, 0.0]]), scan({0: 0.65}), STATE, TARGET, f.init(1))
    assert out[0, 0] == pytest.approx(0.8 * (0.65 - 0.3) / 0.7)  # = 0.4
    assert out[0, 1] == pytest.approx(1.5 / 0.65)


@pytest.mark.parametrize(("left", "right", "side"), [(0.6, 1.2, -1), (1.2, 0.6, 1), (0.9, 0.9, 1)])
def test_the_turn_goes_toward_the_freer_side(left, right, side):
    f = DWA()
    s = scan({0: 0.8, 60: left, -60: right})
    out, mem = f.step(np.array([[0.5, 0.1]]), s, STATE, TARGET, f.init(1))
    assert mem.side[0] == side
    assert out[0, 1] == pytest.approx(0.1 + side * 1.5 / 0.8)
    assert (mem.r_left[0], mem.r_right[0]) == (left, right)


@pytest.mark.parametrize("deg", [60, -60, 90, -90, 150])
def test_a_return_beside_or_behind_does_not_activate_it(deg):
    f = DWA()
    cmd = np.array([[0.8, -0.4]])
    out, mem = f.step(cmd, scan({deg: 0.4}), STATE, TARGET, f.init(1))
    np.testing.assert_array_equal(out, cmd)
    assert not mem.active[0] and mem.side[0] == 0


@pytest.mark.parametrize(
    ("r_front", "active", "factor"),
    [
        (2.0, False, 1.0),  # r_det: not inside the detection zone
        (1.0, True, 1.0),  # r_crit + r_warn: (14) reaches 1 exactly
        (0.3, True, 0.0),  # r_crit: (14) reaches 0
    ],
)
def test_front_range_at_the_zone_boundaries(r_front, active, factor):
    f = DWA()
    out, mem = f.step(np.array([[0.8, 0.0]]), scan({0: r_front}), STATE, TARGET, f.init(1))
    assert bool(mem.active[0]) is active
    assert out[0, 0] == pytest.approx(0.8 * factor, abs=1e-12)
    assert out[0, 1] == pytest.approx(1.5 / r_front if active else 0.0)
    assert not mem.stopped[0]  # at r_crit exactly, the emergency stop does not trip


def test_the_turn_rate_is_bounded_by_r_floor():
    f = DWA(DWAParams(r_floor=0.1, k_turn=1.5))
    out, _ = f.step(np.array([[0.8, 0.0]]), scan({0: 0.05}), STATE, TARGET, f.init(1))
    assert out[0, 1] == pytest.approx(1.5 / 0.1)
    assert out[0, 0] == 0.0


def test_reversing_into_a_wall_behind_is_stopped_by_the_emergency_stop():
    f = DWA()
    out, mem = f.step(np.array([[-0.5, 0.0]]), scan({180: 0.25}), STATE, TARGET, f.init(1))
    assert out[0, 0] == 0.0 and bool(mem.stopped[0]) and not mem.active[0]


def test_dead_end_in_the_u_trap_ends_as_stalled_not_timeout():
    u = load_scenario("u_trap")
    ctrl = PIDController()
    r = simulate(u, ctrl, DWA(), sim=SimParams(record_scans=False))
    assert r.outcome.tolist() == ["stalled"]
    assert r.end_time[0] < 15.0 < u.t_max
    # The robot dithered between the two walls: the turn term changed sides.
    side = r.filter_memory["side"][:, 0]
    assert {1, -1} <= set(side.tolist())
    # Without stall detection it never reaches the goal within the time limit.
    never = SimParams(record_scans=False, stall_window=1e4)
    assert simulate(u, ctrl, DWA(), sim=never).outcome[0] != "goal"
