"""Sensor faults (SPEC §8): injected as parameters, seeded, and read conservatively."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from toolbox.avoidance import FILTERS, make_filter, stale_stop
from toolbox.controllers import PIDController
from toolbox.faults import corrupt, fault_streams, unknown_scan
from toolbox.params import FaultParams, LidarParams, SimParams
from toolbox.sensors import Scan, lidar_scan, scan_from_returns
from toolbox.simulate import simulate
from toolbox.world import load_scenario

SLALOM = load_scenario("slalom")
READERS = [name for name in FILTERS if name != "none"]  # every filter that reads scans


def _scan(n: int = 1) -> Scan:
    return lidar_scan(np.zeros((n, 3)), [[1.0, 0.0, 0.3], [0.0, 2.0, 0.5]], time=0.0)


@pytest.mark.parametrize("kind", ["dropout", "nan", "spurious"])
def test_each_per_ray_fault_hits_its_share_of_the_rays(kind):
    share, n = 0.3, 400
    s = corrupt(_scan(n), FaultParams(**{kind: share}), fault_streams(range(n)))
    clean = _scan(n)
    changed = {
        "dropout": s.no_return & ~clean.no_return,  # only returns can visibly drop out
        "nan": np.isnan(s.ranges),
        "spurious": ~s.no_return & (s.ranges != clean.ranges),
    }[kind]
    # The share of a binomial(n_rays, share) count: 5 standard deviations either side.
    base = (~clean.no_return).sum() if kind == "dropout" else clean.ranges.size
    sigma = np.sqrt(share * (1 - share) / base)
    assert abs(changed.sum() / base - share) < 5 * sigma
    if kind == "spurious":
        assert np.all((s.ranges[changed] >= 0.1) & (s.ranges[changed] <= 1.0))


def test_faults_are_seeded_per_robot_and_independent_of_the_batch():
    f = FaultParams(dropout=0.2, nan=0.2, spurious=0.2)
    both = corrupt(_scan(2), f, fault_streams([3, 4]))
    alone = corrupt(_scan(1), f, fault_streams([4]))
    np.testing.assert_array_equal(both.ranges[1], alone.ranges[0])
    again = corrupt(_scan(2), f, fault_streams([3, 4]))
    np.testing.assert_array_equal(both.ranges, again.ranges)
    assert not np.array_equal(both.ranges[0], both.ranges[1], equal_nan=True)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"nan": 1.5}, r"FaultParams\.nan must be in \[0\.0, 1\.0\], got 1\.5"),
        ({"dropout": 0.5, "spurious": 0.6}, "must be <= 1"),
        ({"frozen_after": -1.0}, "frozen_after must be None"),
        ({"frozen_after": float("inf")}, "frozen_after must be None"),
        ({"delay": -1}, "delay must be >= 0"),
        ({"delay": 1.5}, "delay must be an integer"),
    ],
)
def test_bad_fault_parameters_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FaultParams(**kwargs)


def test_the_conservative_reading_of_a_lying_ray_is_a_return_at_range_min():
    s = scan_from_returns({0.0: 2.0, 5.0: 3.0, 10.0: 4.0, 15.0: 1.0, 20.0: 1.0})
    bad = {36: np.nan, 37: np.inf, 38: -1.0, 39: 0.05, 40: 10.5}
    for k, value in bad.items():
        s.ranges[0, k] = value
    s.no_return[0, 39] = True  # a flag does not make a bad range free space
    c = s.conservative
    for k in bad:
        assert c.ranges[0, k] == 0.1 and not c.no_return[0, k]
    assert c.untrusted.sum() == 0 and s.untrusted.sum() == len(bad)
    # Healthy rays are untouched.
    keep = np.setdiff1d(np.arange(72), list(bad))
    np.testing.assert_array_equal(c.ranges[0, keep], s.ranges[0, keep])


@pytest.mark.parametrize("name", READERS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -1.0, 0.0, 50.0])
def test_no_filter_reads_a_lying_ray_ahead_as_free_space(name, bad):
    # The robot drives at an obstacle 1.2 m ahead; one ray ahead lies. Whatever the lie, the
    # forward speed is never above what the filter gives for a return at range_min there.
    f = make_filter(name)
    state = np.array([[0.0, 0.0, 0.0, 0.5, 0.0]])
    cmd, target = np.array([[0.8, 0.0]]), np.array([[5.0, 0.0]])
    lying = scan_from_returns({0.0: 1.2, 5.0: 1.2})
    lying.ranges[0, 36] = bad
    near = scan_from_returns({0.0: 0.1, 5.0: 1.2})
    out, _ = f.step(cmd, lying, state, target, f.init(1))
    ref, _ = f.step(cmd, near, state, target, f.init(1))
    assert np.all(np.isfinite(out))
    assert out[0, 0] <= ref[0, 0] + 1e-12
    assert out[0, 0] <= 1e-12  # 0.1 m ahead is inside the critical zone: the stop


@pytest.mark.parametrize("name", READERS)
def test_the_emergency_stop_is_not_lost_to_one_nan_among_the_returns(name):
    f = make_filter(name)
    state = np.array([[0.0, 0.0, 0.0, 0.3, 0.0]])
    cmd, target = np.array([[0.8, 0.0]]), np.array([[5.0, 0.0]])
    s = scan_from_returns({deg: 0.25 for deg in (-10.0, -5.0, 0.0, 5.0, 10.0)})
    s.ranges[0, 36] = np.nan
    out, _ = f.step(cmd, s, state, target, f.init(1))
    assert out[0, 0] <= 0.0 and np.all(np.isfinite(out))


@pytest.mark.parametrize("name", READERS)
def test_a_nan_command_never_passes_a_filter(name):
    f = make_filter(name)
    state = np.zeros((2, 5))
    cmd = np.array([[np.nan, 0.2], [0.4, np.nan]])
    out, _ = f.step(cmd, scan_from_returns({}, {}), state, np.ones((2, 2)), f.init(2))
    assert np.all(np.isfinite(out))
    assert out[0, 0] == 0.0


def test_stale_stop_holds_for_old_scans_and_nan_stamps():
    s = dataclasses.replace(scan_from_returns({}, {}, {}), stamp=np.array([1.0, 0.69, np.nan]))
    out, stale = stale_stop(np.full((3, 2), 0.5), s, now=1.0, max_age=0.3)
    assert stale.tolist() == [False, True, True]
    np.testing.assert_array_equal(out, [[0.5, 0.5], [0.0, 0.0], [0.0, 0.0]])
    assert unknown_scan(s).conservative.ranges.max() == 0.1


@pytest.mark.parametrize("name", READERS)
def test_a_frozen_scan_stops_every_filter_once_it_is_stale(name):
    frozen = 1.0
    r = simulate(
        SLALOM, PIDController(), make_filter(name), faults=FaultParams(frozen_after=frozen)
    )
    assert r.scan_ticks.max() * r.dt < frozen  # no scan after the freeze
    last_scan = r.scan_ticks.max() * r.dt
    stale = r.t[1:] - r.dt > last_scan + 0.3 + 1e-9  # ticks whose held scan is too old
    assert stale.any()
    np.testing.assert_array_equal(r.commands[stale[: r.commands.shape[0]]], 0.0)
    assert r.outcome[0] != "collision"


def test_a_delayed_scan_is_the_one_taken_a_period_earlier():
    r = simulate(SLALOM, PIDController(), make_filter("vfh"), faults=FaultParams(delay=1))
    lidar = LidarParams()
    # Every scan the filter was handed (after the first) was taken at the previous period's
    # pose: the same ranges as a fresh scan from there.
    for j in range(1, min(len(r.scan_ticks), 20)):
        before = int(r.scan_ticks[j - 1])
        expected = lidar_scan(r.states[before, :, :3], r.obstacles, lidar).ranges
        np.testing.assert_allclose(r.scans[j], expected, atol=1e-12)
    # The first period the filter holds no scan at all: the stop.
    np.testing.assert_array_equal(r.commands[:5], 0.0)


@pytest.mark.parametrize("delay", [0, 2])
def test_a_recorded_scan_carries_the_pose_it_was_taken_from(delay):
    # With a delay the filter is handed a scan at one tick that was taken `delay` periods
    # earlier: RunResult.scan_at must give it with that earlier pose, so that its world
    # points land on the obstacles (a plot or a replay draws the rays from it).
    r = simulate(SLALOM, PIDController(), make_filter("vfh"), faults=FaultParams(delay=delay))
    every = round(1 / (LidarParams().rate * r.dt))
    for j in range(delay + 1, min(len(r.scan_ticks), 20)):
        tick = int(r.scan_ticks[j])
        taken = tick - delay * every
        scan = r.scan_at(tick)
        np.testing.assert_array_equal(scan.poses[0], r.states[taken, 0, :3])
        hit = ~scan.no_return[0]
        assert hit.any()
        gap = np.hypot(
            *(scan.points[0][hit, None, :] - r.obstacles[None, :, :2]).transpose(2, 0, 1)
        )
        surface = np.min(gap - r.obstacles[None, :, 2], axis=1)  # distance to the nearest circle
        np.testing.assert_allclose(surface, 0.0, atol=1e-9)


def test_a_delay_beyond_the_age_limit_keeps_the_robot_stopped():
    r = simulate(SLALOM, PIDController(), make_filter("pf"), faults=FaultParams(delay=3))
    # Three periods late is at least 0.3 s old: stale on most ticks; it never gets anywhere.
    assert np.abs(r.commands[..., 0]).max() <= 1e-12 or r.outcome[0] in ("stalled", "timeout")
    assert r.outcome[0] != "collision"


@pytest.mark.parametrize("name", ["pf", "dwa", "vfh", "dwa_classic", "qp"])
def test_a_faulty_run_is_deterministic_and_batch_independent(name):
    faults = FaultParams(nan=0.05, spurious=0.05, dropout=0.05)
    worlds = [load_scenario("clutter", seed=s) for s in (1, 2)]
    sim = SimParams()
    both = simulate(worlds, PIDController(), make_filter(name), faults=faults, sim=sim)
    alone = simulate(worlds[1], PIDController(), make_filter(name), faults=faults, sim=sim)
    k = int(alone.end_tick[0])
    np.testing.assert_array_equal(both.states[: k + 1, 1], alone.states[:, 0])
    assert np.all(np.isfinite(both.commands))


def test_no_fault_changes_nothing():
    a = simulate(SLALOM, PIDController(), make_filter("vfh"))
    b = simulate(SLALOM, PIDController(), make_filter("vfh"), faults=FaultParams())
    np.testing.assert_array_equal(a.states, b.states)


# A scan whose own geometry cannot be read (limits or ray angles that are not numbers) or
# whose stamp lies in the future is read conservatively: no forward motion, toward a wall
# 0.15 m ahead of the disc. Before, dwa, vfh and dwa_classic drove on at 0.5 m/s.
_WALL = [[0.55, 0.0, 0.2]]


def _unreadable_scans():
    replace = dataclasses.replace
    scan = lidar_scan([[0.0, 0.0, 0.0]], _WALL)
    return {
        "nan range_min": replace(scan, range_min=float("nan")),
        "negative range_min": replace(scan, range_min=-1.0),
        "crossed limits": replace(scan, range_min=5.0, range_max=1.0),
        "nan angles": replace(scan, angles=np.full_like(scan.angles, np.nan)),
        "one nan angle": replace(scan, angles=np.where(np.arange(72) == 3, np.nan, scan.angles)),
    }


@pytest.mark.parametrize("name", ["pf", "dwa", "vfh", "dwa_classic", "qp"])
@pytest.mark.parametrize("case", list(_unreadable_scans()))
def test_a_scan_with_unreadable_geometry_stops_every_filter(name, case):
    scan = _unreadable_scans()[case]
    f = make_filter(name)
    cmd, _ = f.step(
        np.array([[0.5, 0.0]]),
        scan,
        np.array([[0.0, 0.0, 0.0, 0.5, 0.0]]),
        np.array([[5.0, 0.0]]),
        f.init(1),
    )
    assert np.isfinite(cmd).all()
    assert cmd[0, 0] == 0.0


def test_a_scan_stamped_in_the_future_is_not_fresh():
    s = dataclasses.replace(scan_from_returns({}, {}, {}), stamp=np.array([1.0, 1.2, 5.0]))
    cmd, stale = stale_stop(np.full((3, 2), 0.5), s, now=1.0, max_age=0.3)
    assert stale.tolist() == [False, True, True]
    assert cmd[1:].tolist() == [[0.0, 0.0], [0.0, 0.0]]


@pytest.mark.parametrize("name", ["pf", "dwa", "vfh", "dwa_classic"])
def test_a_declared_noise_wider_than_the_detection_zone_stops_the_reactive_filters(name):
    # σ = 20 m: a return anywhere in r_det could lie anywhere in it. Closed loop on a
    # clutter world, as the probe ran it: dwa and vfh drove at up to 0.98 m/s and
    # collided. Now no forward motion at all; σ = 0.5 m (SPEC's largest) still drives.
    world = load_scenario("single_obstacle")
    r = simulate(world, PIDController(), make_filter(name), lidar=LidarParams(noise_std=20.0))
    assert r.outcome[0] != "collision"
    assert np.abs(r.states[: r.end_tick[0] + 1, 0, 3]).max() < 1e-9
    r = simulate(world, PIDController(), make_filter(name), lidar=LidarParams(noise_std=0.5))
    assert r.states[: r.end_tick[0] + 1, 0, 3].max() > 0.1
