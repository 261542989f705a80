"""The closed-loop simulator: pipeline order, outcomes, determinism and batching."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.avoidance.base import PassThroughMemory
from toolbox.codegen import find_compiler
from toolbox.controllers import (
    CONTROLLERS,
    Mode,
    PController,
    PIDController,
    PurePursuit,
    make_controller,
)
from toolbox.params import (
    LidarParams,
    PIDParams,
    PParams,
    PurePursuitParams,
    RobotParams,
    SimParams,
)
from toolbox.simulate import simulate
from toolbox.trajectories import figure_eight
from toolbox.world import Scenario, clearance, clutter, load_scenario

OPEN = load_scenario("open_field")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_reaches_the_goal_in_the_open_field(name):
    r = simulate(OPEN, make_controller(name))
    assert r.outcome.tolist() == ["goal"]
    k = int(r.end_tick[0])
    d = np.hypot(*(r.states[:, 0, :2] - OPEN.goal).T)
    # The run ends on the first tick inside the tolerance.
    assert d[k] < 0.05 and np.all(d[:k] >= 0.05)
    assert r.end_time[0] == pytest.approx(k * 0.02)
    assert r.states.shape == (k + 1, 1, 5) and r.commands.shape == (k, 1, 2)


def test_commands_are_clamped_and_raw_ones_are_logged():
    robot = RobotParams(v_max=0.5, omega_max=1.0)
    r = simulate(OPEN, PController(PParams(kp_lin=5.0, kp_ang=8.0)), robot=robot)
    assert np.abs(r.commands_raw[..., 0]).max() > 0.5
    assert np.abs(r.commands[..., 0]).max() == pytest.approx(0.5)
    assert np.abs(r.commands[..., 1]).max() == pytest.approx(1.0)
    clamped = np.stack(
        [np.clip(r.commands_raw[..., 0], -0.5, 0.5), np.clip(r.commands_raw[..., 1], -1, 1)], -1
    )
    # The controller's output is clamped before the (identity) filter and again after it.
    np.testing.assert_array_equal(r.commands_filtered, clamped)
    np.testing.assert_array_equal(r.commands, clamped)
    off = simulate(
        OPEN,
        PController(PParams(kp_lin=5.0, kp_ang=8.0)),
        robot=robot,
        sim=SimParams(clamp_before_filter=False),
    )
    np.testing.assert_array_equal(off.commands_filtered, off.commands_raw)
    np.testing.assert_array_equal(off.commands, r.commands)


def test_the_plant_integrates_the_clamped_command():
    from toolbox.model import build_model, rk4

    r = simulate(OPEN, PIDController())
    step = rk4(build_model(), 0.02)
    p = RobotParams().model_parameters
    for k in (0, 1, 50, 200):
        nxt = np.asarray(step(r.states[k, 0], r.commands[k, 0], p)).ravel()
        np.testing.assert_allclose(r.states[k + 1, 0], nxt, rtol=1e-14, atol=1e-15)


def test_collision_ends_the_run_at_the_first_overlap():
    s = load_scenario("single_obstacle")
    r = simulate(s, PController())
    assert r.outcome.tolist() == ["collision"]
    k = int(r.end_tick[0])
    gaps = clearance(r.states[:, 0], s.obstacles, 0.2)
    assert gaps[k] < 0 and np.all(gaps[:k] >= 0)


def test_timeout():
    s = dataclasses.replace(OPEN, t_max=1.0)
    r = simulate(s, PIDController())
    assert r.outcome.tolist() == ["timeout"] and r.end_tick.tolist() == [50]


class RecordingMemory(NamedTuple):
    seen: np.ndarray


class Recorder:
    """A test filter that logs the first range of the scan it is handed, and can block v."""

    name = "recorder"

    def __init__(self, block=False):
        self.block = block

    def init(self, n):
        return RecordingMemory(np.zeros(n))

    def step(self, command, scan, state, target, memory):
        out = command.copy()
        if self.block:
            out[:, 0] = 0.0
        return out, RecordingMemory(scan.ranges[:, 36].copy())


def test_lidar_runs_every_fifth_tick_and_is_held_between():
    s = load_scenario("single_obstacle")
    r = simulate(s, PController(), Recorder())
    k = int(r.end_tick[0])
    assert r.scan_ticks.tolist() == list(range(0, k, 5))
    seen = r.filter_memory["seen"][:, 0]
    # The filter is handed the scan of the last multiple of 5: constant in between.
    for start in range(0, k, 5):
        assert np.all(seen[start : start + 5] == seen[start])
    # ... and that scan is the one taken from the pose at that tick.
    from toolbox.sensors import lidar_scan

    for tick in (0, 5, 25):
        want = lidar_scan(r.states[tick, :, :3], s.obstacles).ranges[0, 36]
        assert seen[tick] == want
    assert r.scans is not None and r.scans.shape == (len(r.scan_ticks), 1, 72)
    assert r.scans[3, 0, 36] == seen[15]


def test_stall_when_a_filter_holds_the_robot():
    r = simulate(OPEN, PIDController(), Recorder(block=True))
    assert r.outcome.tolist() == ["stalled"]
    assert r.end_time[0] == pytest.approx(SimParams().stall_window)


def test_slow_exponential_approach_is_not_a_stall():
    # Kp_lin = 0.1: the distance decays with a 10 s time constant; 5 s before arrival the
    # robot gains only centimetres, yet it is converging.
    s = dataclasses.replace(OPEN, t_max=120.0)
    r = simulate(s, PController(PParams(kp_lin=0.1, kp_ang=2.5)))
    assert r.outcome.tolist() == ["goal"]


def test_state_machine_mode_is_logged_per_tick():
    behind = load_scenario("goal_behind")
    r = simulate(behind, make_controller("sm"))
    mode = r.controller_memory["mode"][:, 0]
    assert mode.shape == (int(r.end_tick[0]),)
    assert mode[0] == Mode.TURN and mode[-1] == Mode.DRIVE
    turning = mode == Mode.TURN
    np.testing.assert_array_equal(r.commands_raw[turning, 0, 0], 0.0)


def test_determinism_with_noise():
    lidar = LidarParams(noise_std=0.02)
    s = clutter(4)
    a = simulate(s, PIDController(), Recorder(), lidar=lidar)
    b = simulate(s, PIDController(), Recorder(), lidar=lidar)
    for field in ("states", "commands", "targets", "scans", "outcome", "end_tick"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    other = simulate(dataclasses.replace(s, seed=5), PIDController(), Recorder(), lidar=lidar)
    assert not np.array_equal(a.scans, other.scans)


def test_one_batch_of_1000_gain_sets_equals_1000_single_runs():
    rng = np.random.default_rng(2024)
    sets = [
        PIDParams(
            kp_lin=rng.uniform(0.1, 5.0),
            ki_lin=rng.uniform(0, 1),
            kd_lin=rng.uniform(0, 1),
            kp_ang=rng.uniform(0.5, 8.0),
            ki_ang=rng.uniform(0, 1),
            kd_ang=rng.uniform(0, 1),
        )
        for _ in range(1000)
    ]
    # A short run past one obstacle, so collisions, goals and timeouts all occur in the batch.
    s = Scenario(
        name="short", start=[0, 0, 0.3], goal=[1.2, 0.4], obstacles=[[0.9, -0.3, 0.2]], t_max=2.0
    )
    batch = simulate(s, PIDController(sets))
    assert batch.n == 1000
    assert {"goal", "timeout"} <= set(batch.outcome.tolist())
    for i, g in enumerate(sets):
        one = simulate(s, PIDController(g))
        k = int(one.end_tick[0])
        assert batch.outcome[i] == one.outcome[0] and batch.end_tick[i] == k
        np.testing.assert_array_equal(batch.states[: k + 1, i], one.states[:, 0])
        np.testing.assert_array_equal(batch.commands[:k, i], one.commands[:, 0])


def test_batch_of_worlds_and_robots_equals_single_runs():
    worlds = [clutter(seed) for seed in range(6)]
    robots = [RobotParams(k_act=k) for k in (2.0, 3.0, 5.0, 8.0, 12.0, 20.0)]
    ctrl = make_controller("sm")
    batch = simulate(worlds, ctrl, Recorder(), robot=robots)
    for i in range(6):
        one = simulate(worlds[i], ctrl, Recorder(), robot=robots[i])
        view = batch.robot(i)
        assert view.outcome[0] == one.outcome[0]
        np.testing.assert_array_equal(view.states, one.states)
        np.testing.assert_array_equal(view.filter_memory["seen"], one.filter_memory["seen"])
        np.testing.assert_array_equal(view.scans, one.scans)


def test_pure_pursuit_follows_a_path_with_a_forward_index():
    pts, _ = figure_eight(n=200)
    path = pts[:101]  # half of the figure-eight: one lobe, from the crossover to the crossover
    s = Scenario(
        name="lobe", start=[0.0, 0.0, math.atan2(pts[1, 1], pts[1, 0])], path=path, t_max=60.0
    )
    r = simulate(s, PurePursuit(PurePursuitParams(lookahead=0.4, kp=1.0)))
    assert r.outcome.tolist() == ["goal"]
    index = r.target_index[:, 0]
    assert np.all(np.diff(index) >= 0) and index[-1] == 100
    # It stays near the path: within 0.15 m of some waypoint at every tick.
    dist = np.hypot(
        r.states[:, 0, None, 0] - path[None, :, 0], r.states[:, 0, None, 1] - path[None, :, 1]
    ).min(axis=1)
    assert dist.max() < 0.15
    # Controllers without a look-ahead of their own use the scenario's.
    r2 = simulate(s, PIDController())
    assert r2.outcome[0] in ("goal", "timeout", "stalled")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": PIDController(dt=0.01)}, r"discretised for dt=0\.01"),
        ({"lidar": LidarParams(rate=7.0)}, r"must divide the control rate"),
        (
            {"controller": PIDController([PIDParams()] * 3), "robot": [RobotParams()] * 2},
            "batch sizes disagree",
        ),
        ({"scenario": [OPEN] * 2, "n": 3}, "batch sizes disagree"),
        ({"n": 0}, "n must be an integer >= 1"),
    ],
)
def test_bad_simulations(kwargs, message):
    args = {"scenario": OPEN, "controller": PIDController()} | kwargs
    with pytest.raises(ValueError, match=message):
        simulate(**args)


def test_mixed_or_different_paths_are_refused():
    p1 = Scenario(name="a", start=[0, 0, 0], path=[[0, 0], [1, 0]])
    p2 = Scenario(name="b", start=[0, 0, 0], path=[[0, 0], [2, 0]])
    with pytest.raises(ValueError, match="cannot mix point-to-point and path runs"):
        simulate([OPEN, p1], PIDController())
    with pytest.raises(ValueError, match="must share the same path"):
        simulate([p1, p2], PIDController())


def test_start_inside_an_obstacle_is_refused():
    bad = Scenario(name="bad", start=[0, 0, 0], goal=[3, 0], obstacles=[[0.1, 0.0, 0.3]])
    with pytest.raises(ValueError, match="overlaps obstacle 0"):
        simulate(bad, PIDController())


def test_robot_view_and_bad_index():
    r = simulate([OPEN, dataclasses.replace(OPEN, t_max=1.0)], PIDController())
    assert r.robot(1).outcome.tolist() == ["timeout"]
    assert r.robot(1).states.shape == (51, 1, 5)
    with pytest.raises(ValueError, match=r"robot index must be in \[0, 2\)"):
        r.robot(2)


def test_start_at_the_goal_ends_at_once():
    s = Scenario(name="there", start=[1.0, 1.0, 0.0], goal=[1.01, 1.0])
    r = simulate(s, PIDController())
    assert r.outcome.tolist() == ["goal"] and r.end_tick.tolist() == [0]


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: only the VM path exists")
@pytest.mark.parametrize("name", ["p", "pid", "pp", "sm"])
@pytest.mark.parametrize("avoidance", [None, "vfh"])
def test_compiled_and_virtual_machine_ticks_agree(name, avoidance):
    worlds = [load_scenario("single_obstacle"), load_scenario("goal_behind")]
    runs = {}
    for backend in ("c", "vm"):
        runs[backend] = simulate(
            worlds,
            make_controller(name),
            None if avoidance is None else make_filter(avoidance),
            sim=SimParams(backend=backend),
        )
    c, vm = runs["c"], runs["vm"]
    assert (c.backend, vm.backend) == ("c", "vm")
    assert c.outcome.tolist() == vm.outcome.tolist()
    np.testing.assert_array_equal(c.end_tick, vm.end_tick)
    # Same operations in the same order, through the same libm: equal to round-off.
    np.testing.assert_allclose(c.states, vm.states, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.commands, vm.commands, rtol=1e-12, atol=1e-12)
    for key, value in c.controller_memory.items():
        np.testing.assert_allclose(value, vm.controller_memory[key], rtol=1e-12, atol=1e-12)


def test_a_finished_robot_stays_frozen_in_the_logs():
    # Compacted away when it ends, its rows still read as frozen state, zero commands and
    # its last memory until the batch ends.
    sets = [PIDParams(kp_lin=0.8), PIDParams(kp_lin=0.1)]
    r = simulate(load_scenario("open_field"), PIDController(sets))
    fast, slow = np.argsort(r.end_tick)
    k = int(r.end_tick[fast])
    assert k < r.end_tick[slow]
    np.testing.assert_array_equal(
        r.states[k:, fast], np.broadcast_to(r.states[k, fast], r.states[k:, fast].shape)
    )
    assert not r.commands[k:, fast].any() and not r.targets[k:, fast].any()
    for value in r.controller_memory.values():
        np.testing.assert_array_equal(
            value[k:, fast], np.broadcast_to(value[k - 1, fast], value[k:, fast].shape)
        )


class _Identity:
    """The identity filter, but not PassThrough: the simulator takes its general path."""

    name = "identity"

    def init(self, n):
        return PassThroughMemory()

    def step(self, command, scan, state, target, memory):
        return command, memory


@pytest.mark.parametrize("name", ["p", "pid", "pp", "sm"])
def test_fused_compacted_tick_equals_the_general_path(name):
    # The fused tick on live rows only against law / filter / RK4 on the whole batch.
    worlds = [load_scenario(s) for s in ("open_field", "single_obstacle", "goal_behind")]
    fused = simulate(worlds, make_controller(name), sim=SimParams(record_scans=False))
    general = simulate(
        worlds, make_controller(name), _Identity(), sim=SimParams(record_scans=False)
    )
    assert fused.outcome.tolist() == general.outcome.tolist()
    np.testing.assert_array_equal(fused.end_tick, general.end_tick)
    for key in ("states", "targets", "commands_raw", "commands_filtered", "commands"):
        np.testing.assert_allclose(getattr(fused, key), getattr(general, key), rtol=0, atol=1e-12)
    for key, value in fused.controller_memory.items():
        np.testing.assert_array_equal(value, general.controller_memory[key])


def test_a_hand_written_controller_runs_through_its_own_step():
    class Straight:
        """A controller of the protocol without a CasADi law: v = 0.5, ω = 0."""

        name, dt, batch_size = "straight", 0.02, None

        def init(self, n):
            return PassThroughMemory()

        def step(self, state, target, memory):
            return np.tile([0.5, 0.0], (state.shape[0], 1)), memory

    world = load_scenario("open_field")
    r = simulate(world, Straight())
    np.testing.assert_allclose(r.commands_raw[:, 0], [[0.5, 0.0]] * r.commands.shape[0])
    # Straight along the start heading, the speed rising toward 0.5 k/(k + β) as (4) says.
    k, beta = RobotParams().k_act, RobotParams().beta_lin
    theta = world.start[2]
    np.testing.assert_allclose(r.states[:, 0, 2], theta)
    travelled = r.states[:, 0, :2] - r.states[0, 0, :2]
    np.testing.assert_allclose(
        travelled[:, 0] * math.sin(theta), travelled[:, 1] * math.cos(theta), atol=1e-12
    )
    assert r.states[-1, 0, 3] == pytest.approx(0.5 * k / (k + beta), rel=1e-3)


class _Uncompacted:
    """A filter wrapped so that the simulator computes every row of the batch to the end."""

    compactable = False

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name

    def init(self, n):
        return self.inner.init(n)

    def step(self, command, scan, state, target, memory):
        return self.inner.step(command, scan, state, target, memory)


@pytest.mark.parametrize("filter_name", ["pf", "dwa", "vfh", "dwa_classic", "qp"])
def test_compacting_the_batch_changes_no_robot_s_run(filter_name):
    # The rows of finished robots are dropped (the filter and the LiDAR run on the live
    # robots only); every robot's run must be the one computed with every row kept.
    from toolbox.avoidance import make_filter
    from toolbox.compare import clutter_worlds

    worlds = clutter_worlds(range(8))
    gains = [PIDParams(kp_lin=k) for k in np.linspace(0.3, 2.0, 8)]
    sim = SimParams(record_scans=False)
    lidar = LidarParams(noise_std=0.01)  # per-robot noise streams, drawn by live robots only
    a = simulate(worlds, PIDController(gains), make_filter(filter_name), sim=sim, lidar=lidar)
    b = simulate(
        worlds, PIDController(gains), _Uncompacted(make_filter(filter_name)), sim=sim, lidar=lidar
    )
    assert len(set(a.end_tick.tolist())) > 2  # robots end at different ticks
    assert a.outcome.tolist() == b.outcome.tolist()
    assert a.end_tick.tolist() == b.end_tick.tolist()
    np.testing.assert_array_equal(a.states, b.states)
    for name in ("commands_raw", "commands_filtered", "commands", "targets"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for key, values in a.controller_memory.items():
        np.testing.assert_array_equal(values, b.controller_memory[key], err_msg=key)
    # Filter memory: equal while each robot runs (afterwards it is frozen, not recomputed).
    # A logged score may differ in its last bit: numpy's row sums (dwa_classic's term sums)
    # can round differently with the number of rows; the motion above is equal bit for bit.
    ran = np.arange(a.commands.shape[0])[:, None] < a.end_tick[None, :]
    for key, values in a.filter_memory.items():
        if key == "solve_time":  # wall time, not computed
            continue
        other = b.filter_memory[key]
        mask = ran.reshape(ran.shape + (1,) * (values.ndim - 2))
        x, y = np.where(mask, values, 0), np.where(mask, other, 0)
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-13, atol=0, err_msg=key)
        else:
            np.testing.assert_array_equal(x, y, err_msg=key)


def test_a_compacted_run_of_a_filter_that_reads_no_scan():
    # A filter of one's own that declares needs_scan = False still runs compacted.
    from toolbox.compare import clutter_worlds

    class Halve:
        name, needs_scan = "halve", False

        def init(self, n):
            return PassThrough().init(n)

        def step(self, command, scan, state, target, memory):
            assert scan is None
            return command * 0.5, memory

    from toolbox.avoidance.base import PassThrough

    gains = [PIDParams(kp_lin=k) for k in (0.3, 1.0, 2.0)]
    sim = SimParams(record_scans=False)  # no scan is taken at all
    r = simulate(clutter_worlds(range(3)), PIDController(gains), Halve(), sim=sim)
    assert len(set(r.end_tick.tolist())) > 1  # robots ended apart: rows were dropped
    np.testing.assert_allclose(
        r.commands_filtered, 0.5 * np.clip(r.commands_raw, -r.limits, r.limits)
    )
