"""The textbook sampled DWA ``dwa_classic`` (SPEC §4): window, rollouts, admissibility, choice."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

import toolbox.codegen as codegen
from toolbox.avoidance import DWAClassic, make_filter
from toolbox.controllers import make_controller
from toolbox.model import build_model, rk4
from toolbox.params import DWAClassicParams, RobotParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.sensors import scan_from_returns as scan
from toolbox.simulate import simulate
from toolbox.world import clearance, load_scenario

ROBOT = RobotParams()
A = ROBOT.k_act + ROBOT.beta_lin  # decay rate of v, (4)
B = ROBOT.k_act + ROBOT.beta_ang  # decay rate of ω, (5)
KEEP = ROBOT.robot_radius + DWAClassicParams().margin  # 0.25 m
TARGET = np.array([[5.0, 0.0]])
FULL = np.array([[1.0, 0.0]])  # a controller asking full speed
HAS_C = codegen.find_compiler() is not None
TOL_RK4 = 2e-6  # RK4 at the tick against the exact first-order response over 0.2 s


def reached(v0: float, u: float, rate: float, gain: float, t: float) -> float:
    """First-order response of (4)-(5) in closed form: v(t) for a command held from v0."""
    v_ss = gain * u / rate
    return v_ss + (v0 - v_ss) * math.exp(-rate * t)


def wall(x: float, half_width: float = 1.5) -> np.ndarray:
    """Circles of radius 0.1 m every 0.15 m along the line x = const."""
    ys = np.arange(-half_width, half_width + 1e-9, 0.15)
    return np.column_stack([np.full(ys.size, x), ys, np.full(ys.size, 0.1)])


def segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point q to the segment [a, b], by projection."""
    t = np.clip(np.dot(q - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0.0, 1.0)
    return float(np.hypot(*(a + t * (b - a) - q)))


def returns_of(s: Scan, i: int = 0) -> list[tuple[float, float]]:
    return [tuple(q) for q, hit in zip(s.points[i], ~s.no_return[i], strict=True) if hit]


def test_at_rest_in_open_space_it_drives_straight_at_the_window_top():
    # SPEC's heading and speed terms: straight ahead at the fastest sample. The textbook
    # planner (the command ignored) plans even on an empty scan.
    f = DWAClassic(DWAClassicParams(follow_command=False))
    v_top = reached(0.0, ROBOT.v_max, A, ROBOT.k_act, 0.2)  # 0.98 (1 - e^{-1.02})
    out, mem = f.step(FULL, scan({}), np.zeros((1, 5)), TARGET, f.init(1))
    assert out[0, 0] == pytest.approx(v_top, abs=1e-6) and out[0, 1] == 0.0
    assert mem.replanned[0] and mem.n_admissible[0] == f.n_samples


def test_at_cruise_the_choice_is_full_speed_straight():
    f = DWAClassic(DWAClassicParams(follow_command=False))
    v0 = ROBOT.k_act * ROBOT.v_max / A  # the steady state of full speed
    state = np.array([[0.0, 0.0, 0.0, v0, 0.0]])
    out, _ = f.step(FULL, scan({}), state, TARGET, f.init(1))
    # The window's top is v_max itself minus what drag costs: the steady state again.
    assert out[0, 0] == pytest.approx(v0, abs=1e-6) and out[0, 1] == 0.0


def test_following_the_command_it_plans_once_a_return_is_in_reach():
    f = DWAClassic()
    cmd = np.array([[0.8, -0.4]])
    out, mem = f.step(cmd, scan({}), np.zeros((1, 5)), TARGET, f.init(1))
    np.testing.assert_array_equal(out, cmd)  # nothing in reach: the command passes
    assert not mem.active[0]
    out, mem = f.step(cmd, scan({180: 1.5}), np.zeros((1, 5)), TARGET, f.init(1))
    assert mem.active[0] and mem.replanned[0]
    assert out[0, 0] == pytest.approx(reached(0, 1, A, ROBOT.k_act, 0.2), abs=1e-6)
    assert out[0, 1] == 0.0  # the planner's ω, not the controller's


def test_the_controller_caps_the_speed_and_sets_the_direction():
    f = DWAClassic()
    state = np.zeros((3, 5))
    cmd = np.array([[0.3, 0.0], [-0.5, 0.0], [0.0, 1.0]])
    s = scan({180: 1.5}, {0: 1.5}, {90: 1.5})
    plan = f.plan(cmd, s, state, np.array([[5.0, 0.0], [-5.0, 0.0], [0.0, 5.0]]))
    v = plan.commands[..., 0]
    assert v[0].min() == 0.0 and v[0].max() == 0.3
    assert v[1].min() == -0.5 and v[1].max() == 0.0
    assert np.all(v[2] == 0.0)  # a controller turning in place: the planner turns in place
    assert plan.command[0, 0] == 0.3 and plan.command[2, 1] > 0


def test_the_window_against_the_first_order_solution():
    f = DWAClassic(DWAClassicParams(follow_command=False))
    rng = np.random.default_rng(5)
    n = 40
    state = np.zeros((n, 5))
    state[:, 3] = rng.uniform(-1.2, 1.2, n)
    state[:, 4] = rng.uniform(-2.5, 2.5, n)
    window, commands = f.samples(state)
    t = f.params.window_time
    for i in range(n):
        v0, w0 = state[i, 3], state[i, 4]
        v_lo = reached(v0, -ROBOT.v_max, A, ROBOT.k_act, t)
        v_hi = reached(v0, ROBOT.v_max, A, ROBOT.k_act, t)
        w_lo = reached(w0, -ROBOT.omega_max, B, ROBOT.k_act, t)
        w_hi = reached(w0, ROBOT.omega_max, B, ROBOT.k_act, t)
        box_v = np.clip([v_lo, v_hi], -ROBOT.v_max, ROBOT.v_max)
        box_w = np.clip([w_lo, w_hi], -ROBOT.omega_max, ROBOT.omega_max)
        # The filter steps the model's RK4 at the 0.02 s tick: within 2e-6 of e^{-aT}.
        np.testing.assert_allclose(window[i], [box_v, box_w], rtol=0, atol=TOL_RK4)
        u = commands[i]
        assert np.all(np.abs(u[:, 0]) <= ROBOT.v_max) and np.all(np.abs(u[:, 1]) <= ROBOT.omega_max)
        # Held over one period, every sampled command reaches a velocity inside the window.
        for v_cmd, w_cmd in u:
            assert v_lo - TOL_RK4 <= reached(v0, v_cmd, A, ROBOT.k_act, t) <= v_hi + TOL_RK4
            assert w_lo - TOL_RK4 <= reached(w0, w_cmd, B, ROBOT.k_act, t) <= w_hi + TOL_RK4
    # The grid: 11 x 21, v major, both ends of each interval exactly.
    assert commands.shape == (n, 231, 2)
    np.testing.assert_array_equal(commands[:, 0], window[:, :, 0])
    np.testing.assert_array_equal(commands[:, -1], window[:, :, 1])


@pytest.mark.parametrize(
    "backend",
    ["vm", pytest.param("c", marks=pytest.mark.skipif(not HAS_C, reason="no C compiler"))],
)
def test_rollouts_equal_rk4_stepped_in_a_python_loop(backend):
    f = DWAClassic(DWAClassicParams(backend=backend))
    assert f.backend == backend
    step = rk4(build_model(), f.params.rollout_dt)
    p = ROBOT.model_parameters
    state = np.array([[1.0, -2.0, 0.7, 0.4, -0.3], [0.0, 0.0, -3.0, -0.2, 1.5]])
    commands = np.array(
        [[[0.6, 1.2], [0.0, 0.0], [-0.3, -2.0]], [[1.0, 0.0], [0.2, 0.5], [0.0, -1.0]]]
    )
    traj = f.rollout(state, commands)
    assert traj.shape == (2, 3, f.n_hold + f.n_tail + 1, 5)
    for i in range(2):
        for j in range(3):
            x = state[i].copy()
            ref = [x]
            for k in range(f.n_hold + f.n_tail):
                u = commands[i, j] if k < f.n_hold else np.zeros(2)
                x = np.asarray(step(x, u, p)).ravel()
                ref.append(x)
            np.testing.assert_allclose(traj[i, j], np.array(ref), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "backend",
    ["vm", pytest.param("c", marks=pytest.mark.skipif(not HAS_C, reason="no C compiler"))],
)
def test_the_grid_rollout_keeps_the_per_sample_rollouts_to_the_bit(backend):
    # CSE may only share work, never change arithmetic: x, y, the heading at the horizon's
    # end and the last speed of every sample equal the one-sample function's exactly.
    f = DWAClassic(DWAClassicParams(backend=backend, n_v=4, n_omega=5))
    state = np.array([[1.0, -2.0, 0.7, 0.4, -0.3], [0.0, 0.0, -3.0, -0.2, 1.5]])
    _, commands = f.samples(state, np.array([[1.0, 0.0], [-0.5, 0.3]]))
    full = f.rollout(state, commands)  # (n, S, K, 5), one sample at a time
    grid = f._grid_rollout(state, commands)  # (n, n_omega, n_v, 2 K + 2)
    k = full.shape[2]
    for i_v, i_w in itertools.product(range(4), range(5)):
        got, ref = grid[:, i_w, i_v], full[:, i_v * 5 + i_w]
        np.testing.assert_array_equal(got[:, :k], ref[:, :, 0])
        np.testing.assert_array_equal(got[:, k : 2 * k], ref[:, :, 1])
        np.testing.assert_array_equal(got[:, -2], ref[:, f.n_hold, 2])
        np.testing.assert_array_equal(got[:, -1], ref[:, -1, 3])


def test_the_compiled_distance_kernel_agrees_with_the_numpy_reference():
    from tests.references import rollout_distances as _rollout_distances
    from toolbox.kernels import rollout_distances

    rng = np.random.default_rng(3)
    n, s, k, r = 3, 17, 9, 40
    rollouts = rng.uniform(-3, 3, (n, s, 2 * k + 2))
    x0, y0 = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    qx, qy = rng.uniform(-5, 5, (n, r)), rng.uniform(-5, 5, (n, r))
    has_return = rng.random((n, r)) < 0.6
    has_return[2] = False  # a robot without returns: every distance is inf
    got = rollout_distances(rollouts, k, x0, y0, qx, qy, has_return, 0.5)
    ref = _rollout_distances(rollouts, k, x0, y0, qx, qy, has_return, 0.5)
    for a, b in zip(got, ref, strict=True):
        # The reference expands |p - q|^2 for a matrix product: its rounding grows with
        # |p|^2 + |q|^2 (here up to ~70 m^2), about 1e-14 m^2 in double precision.
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert np.all(np.isinf(got[0][2])) and np.all(np.isinf(got[1][2]))
    # A brute-force check of one robot, independent of both.
    px, py = rollouts[0, :, :k] - x0[0], rollouts[0, :, k : 2 * k] - y0[0]
    extent = np.sqrt(np.max(px**2 + py**2))
    kept = has_return[0] & (np.hypot(qx[0], qy[0]) <= extent + 0.5)
    d = (px[:, :, None] - qx[0, kept]) ** 2 + (py[:, :, None] - qy[0, kept]) ** 2
    np.testing.assert_array_equal(got[0][0], d[:, :-1].min(axis=(1, 2)))
    np.testing.assert_array_equal(got[1][0], d[:, -1].min(axis=1))


def test_plans_with_the_compiled_kernels_and_the_numpy_references_agree(monkeypatch):
    from tests import references

    world = load_scenario("clutter").obstacles
    rng = np.random.default_rng(8)
    n = 40
    state = np.column_stack(
        [
            rng.uniform(0, 8, n),
            rng.uniform(-2, 2, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-0.2, 1, n),
            rng.uniform(-1, 1, n),
        ]
    )
    s = lidar_scan(state[:, :3], world)
    command = np.column_stack([rng.uniform(-0.5, 1, n), rng.uniform(-1, 1, n)])
    target = np.tile([10.0, 0.0], (n, 1))
    f = DWAClassic()
    a = f.plan(command, s, state, target)
    with monkeypatch.context() as m:
        references.install(m)
        b = f.plan(command, s, state, target)
    assert a.admissible.any() and not a.admissible.all()
    np.testing.assert_array_equal(a.admissible, b.admissible)
    np.testing.assert_allclose(a.clearance, b.clearance, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.score, b.score, rtol=1e-12)
    np.testing.assert_array_equal(a.best, b.best)


@pytest.mark.skipif(not HAS_C, reason="no C compiler")
def test_compiled_and_vm_plans_agree_to_round_off():
    s = lidar_scan([[0.0, 0.0, 0.1]], wall(1.2))
    state, cmd = np.array([[0.0, 0.0, 0.1, 0.5, 0.1]]), FULL
    a = DWAClassic(DWAClassicParams(backend="c")).plan(cmd, s, state, TARGET)
    b = DWAClassic(DWAClassicParams(backend="vm")).plan(cmd, s, state, TARGET)
    np.testing.assert_allclose(a.trajectories, b.trajectories, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.admissible, b.admissible)
    np.testing.assert_allclose(a.score, b.score, rtol=1e-12)
    assert a.best.tolist() == b.best.tolist()


def test_the_stop_tail_brings_a_full_speed_sample_to_rest_within_a_centimetre():
    f = DWAClassic()
    assert (f.n_hold, f.n_tail, f.plan_every) == (20, 6, 10)
    assert f.decay == pytest.approx(A)
    traj = f.rollout(np.array([[0.0, 0.0, 0.0, 0.98, 0.0]]), np.array([[[1.0, 0.0]]]))
    v_end = traj[0, 0, -1, 3]
    assert v_end / A < 0.01
    # Under the zero command v' = -a v, whose RK4 step is exactly the quartic Taylor factor.
    z = -A * f.params.rollout_dt
    factor = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    v_h = traj[0, 0, f.n_hold, 3]
    assert v_end == pytest.approx(v_h * factor**f.n_tail, rel=1e-12)
    assert factor == pytest.approx(math.exp(z), rel=5e-4)


def test_the_chosen_rollout_keeps_the_margin_to_a_wall_ahead():
    f = DWAClassic()
    pose = [0.0, 0.0, 0.05]
    s = lidar_scan([pose], wall(1.0))
    state = np.array([[*pose, 0.6, 0.0]])
    plan = f.plan(FULL, s, state, TARGET)
    best = int(plan.best[0])
    assert best >= 0 and plan.admissible[0, best]
    traj = plan.trajectories[0, best]
    for q in returns_of(s):  # brute force: every point of the rollout against every return
        for k, point in enumerate(traj):
            d = math.hypot(point[0] - q[0], point[1] - q[1])
            assert d >= KEEP - 1e-12
            if k == len(traj) - 1:  # the rest of the stop: what it still rolls
                assert d >= KEEP + abs(point[3]) / A - 1e-12
    # ... and the admissibility of a sample of the others agrees with the same loop.
    for j in range(0, f.n_samples, 7):
        ok = True
        for k, point in enumerate(plan.trajectories[0, j]):
            extra = abs(point[3]) / A if k == len(plan.trajectories[0, j]) - 1 else 0.0
            ok &= all(
                math.hypot(point[0] - q[0], point[1] - q[1]) >= KEEP + extra for q in returns_of(s)
            )
        assert bool(plan.admissible[0, j]) == ok


def test_clearance_is_the_rollout_distance_minus_the_radius_capped_at_r_det():
    f = DWAClassic()
    s = scan({0: 1.0})
    plan = f.plan(FULL, s, np.zeros((1, 5)), TARGET)
    (q,) = returns_of(s)
    for j in (0, 57, 115, 230):
        d = min(math.hypot(p[0] - q[0], p[1] - q[1]) for p in plan.trajectories[0, j])
        assert plan.clearance[0, j] == pytest.approx(min(d - ROBOT.robot_radius, 2.0), abs=1e-12)


def test_boxed_in_while_moving_there_is_no_admissible_sample_and_it_stops():
    f = DWAClassic()
    ring = scan({deg: 0.3 for deg in range(-180, 180, 5)})
    state = np.array([[0.0, 0.0, 0.0, 0.5, 0.0]])  # braking alone rolls 0.1 m into the ring
    out, mem = f.step(FULL, ring, state, TARGET, f.init(1))
    np.testing.assert_array_equal(out, [[0.0, 0.0]])
    assert mem.blocked[0] and mem.n_admissible[0] == 0


def test_boxed_in_at_rest_at_the_margin_it_may_only_turn_in_place():
    f = DWAClassic()
    ring = scan({deg: KEEP for deg in range(-180, 180, 5)})
    plan = f.plan(FULL, ring, np.zeros((1, 5)), np.array([[0.0, 5.0]]))
    assert plan.admissible[0].any()
    assert np.all(plan.commands[0, plan.admissible[0], 0] == 0.0)
    assert plan.command[0, 0] == 0.0 and plan.command[0, 1] > 0  # turning toward the target


def test_a_non_finite_range_reads_as_a_return_at_range_min():
    # SPEC §8: never free space; the filter plans around it as around a real return.
    f = DWAClassic()
    state, cmd, target = np.zeros((2, 5)), np.tile(FULL, (2, 1)), np.tile(TARGET, (2, 1))
    for bad in (np.nan, np.inf, -1.0, 0.0, 11.0):
        s = scan({0: 1.0}, {90: 1.0})
        s.ranges[0, 10] = bad
        s.no_return[0, 10] = bad == np.inf
        near = scan({0: 1.0, -130: s.range_min}, {90: 1.0})
        out, _ = f.step(cmd, s, state, target, f.init(2))
        expected, _ = f.step(cmd, near, state, target, f.init(2))
        np.testing.assert_array_equal(out, expected)
        assert np.all(np.isfinite(out))


@pytest.mark.parametrize("where", ["state", "command", "target"])
def test_a_non_finite_input_gives_the_stop_and_a_finite_output(where):
    f = DWAClassic()
    s = scan({0: 1.0}, {90: 1.0})
    state, cmd, target = np.zeros((2, 5)), np.tile(FULL, (2, 1)), np.tile(TARGET, (2, 1))
    if where == "state":
        state[0, 3] = np.inf
    elif where == "command":
        cmd[0, 1] = np.nan
    else:
        target[0, 0] = np.nan
    out, mem = f.step(cmd, s, state, target, f.init(2))
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[0], [0.0, 0.0])
    assert mem.blocked[0] and not mem.blocked[1] and out[1, 0] > 0
    for value in mem:
        assert np.all(~np.isnan(np.asarray(value, dtype=float)))


def test_the_plan_is_held_for_window_time_and_then_renewed():
    f = DWAClassic()
    s = scan({180: 1.5})
    state = np.zeros((1, 5))
    mem = f.init(1)
    outs, ages, plans = [], [], []
    for k in range(25):
        # Between plans the scan changes; only a plan (or the emergency stop) would see it.
        out, mem = f.step(FULL, s if k % 10 == 0 else scan({90: 1.5}), state, TARGET, mem)
        outs.append(out[0].copy())
        ages.append(int(mem.age[0]))
        plans.append(bool(mem.replanned[0]))
    assert [k for k, planned in enumerate(plans) if planned] == [0, 10, 20]
    assert ages[:12] == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0, 1]
    for k in range(1, 10):
        np.testing.assert_array_equal(outs[k], outs[0])


def test_a_held_plan_faster_than_the_new_command_is_slowed_along_its_arc():
    f = DWAClassic()
    s = scan({180: 1.5})
    first, mem = f.step(FULL, s, np.zeros((1, 5)), TARGET, f.init(1))
    assert first[0, 0] > 0.2
    out, mem = f.step(np.array([[0.2, 0.0]]), s, np.zeros((1, 5)), TARGET, mem)
    assert not mem.replanned[0]  # the plan waits for its period
    # v at the controller's bound, ω scaled alike: the same curvature ω / v.
    np.testing.assert_allclose(out[0], first[0] * 0.2 / first[0, 0], rtol=1e-12)
    stop, _ = f.step(np.array([[-0.3, 0.0]]), s, np.zeros((1, 5)), TARGET, mem)
    np.testing.assert_array_equal(stop[0], [0.0, 0.0])  # no forward speed allowed: the stop


def test_a_batch_equals_single_runs():
    f = DWAClassic()
    poses = np.array([[0.0, 0.0, 0.0], [0.3, -0.4, 0.8], [-0.2, 0.5, -2.0]])
    state = np.column_stack([poses, [0.5, 0.0, -0.2], [0.0, 0.3, -1.0]])
    s = lidar_scan(poses, wall(1.1))
    target = np.array([[5.0, 0.0], [4.0, 3.0], [-3.0, -1.0]])
    cmd = np.array([[1.0, 0.0], [0.7, 0.2], [-0.4, 0.0]])
    out, mem = f.step(cmd, s, state, target, f.init(3))
    for i in range(3):
        one = Scan(s.ranges[i : i + 1], s.no_return[i : i + 1], s.angles, s.poses[i : i + 1])
        o, m = f.step(cmd[i : i + 1], one, state[i : i + 1], target[i : i + 1], f.init(1))
        np.testing.assert_allclose(o, out[i : i + 1], rtol=0, atol=1e-12)
        for a, b in zip(m, mem, strict=True):
            np.testing.assert_allclose(
                np.asarray(a, float), np.asarray(b, float)[i : i + 1], atol=1e-12
            )


def test_a_target_behind_an_obstacle_is_aimed_past_its_left_edge():
    f = DWAClassic()
    s = scan({0: 1.0})
    aim, angle = f.aim(s.points, ~s.no_return, np.zeros((1, 5)), TARGET)
    # The smallest 5° step whose corridor (half-width 0.25 m) clears a return 1 m ahead.
    assert math.degrees(angle[0]) == pytest.approx(15.0)
    assert math.degrees(math.asin(KEEP / 1.0)) < 15.0
    assert np.hypot(*aim[0]) == pytest.approx(5.0)  # the target turned about the robot
    off = DWAClassic(DWAClassicParams(detour=False))
    np.testing.assert_array_equal(
        off.aim(s.points, ~s.no_return, np.zeros((1, 5)), TARGET)[0], TARGET
    )
    # A return beside the corridor does not turn it.
    s = scan({30: 1.0})
    assert f.aim(s.points, ~s.no_return, np.zeros((1, 5)), TARGET)[1][0] == 0.0


def test_a_rollout_through_the_target_counts_as_reaching_it():
    # Every rollout at speed overshoots a target 0.3 m ahead: the ones through it have heading
    # π, and the fastest of them is chosen rather than one creeping up to the target.
    f = DWAClassic()
    target = np.array([[0.3, 0.0]])
    plan = f.plan(FULL, scan({180: 1.5}), np.zeros((1, 5)), target)
    straight = plan.commands[0, :, 1] == 0.0
    assert np.all(plan.heading[0, straight] == np.pi)
    best = int(plan.best[0])
    assert plan.heading[0, best] == np.pi and plan.command[0, 0] == plan.commands[0, :, 0].max()
    path = plan.trajectories[0, best, :, :2]
    closest = min(segment_distance(target[0], a, b) for a, b in itertools.pairwise(path))
    assert closest < ROBOT.goal_tolerance


def test_single_obstacle_closed_loop_reaches_the_goal():
    world = load_scenario("single_obstacle")
    result = simulate(world, make_controller("pid"), DWAClassic())
    assert result.outcome.tolist() == ["goal"]
    gap = clearance(result.states.reshape(-1, 5), world.obstacles, ROBOT.robot_radius)
    assert gap.min() > 0.0
    assert result.filter_memory["replanned"].any() and result.filter == "dwa_classic"


def test_the_registry_builds_it():
    f = make_filter("dwa_classic", DWAClassicParams(n_v=5))
    assert isinstance(f, DWAClassic) and f.n_samples == 5 * 21
    with pytest.raises(ValueError, match="DWAClassicParams"):
        make_filter("dwa_classic", RobotParams())


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"horizon": 2.05}, r"DWAClassicParams.horizon must be a whole number >= 1 of rollout_dt"),
        ({"window_time": 0.21}, r"DWAClassicParams.window_time must be a whole number"),
        ({"window_time": 0.01}, r"DWAClassicParams.window_time must be a whole number >= 1"),
        ({"n_v": 1}, r"DWAClassicParams.n_v must be >= 2, got 1"),
        ({"n_omega": 3.0}, r"DWAClassicParams.n_omega must be an integer"),
        ({"margin": -0.1}, r"DWAClassicParams.margin must be finite and >= 0, got -0.1"),
        ({"alpha_heading": 0.0, "alpha_clearance": 0.0, "alpha_speed": 0.0}, "positive weight"),
        ({"robot": 1.0}, "DWAClassicParams.robot must be a RobotParams"),
        ({"backend": "gpu"}, r"DWAClassicParams.backend must be one of 'auto', 'c', 'vm'"),
        ({"follow_command": 1}, "DWAClassicParams.follow_command must be True or False"),
    ],
)
def test_params_are_validated(changes, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(DWAClassicParams(), **changes)


def test_without_a_compiler_auto_falls_back_to_the_vm_and_c_refuses(monkeypatch):
    # Patch the namespaces the filter's code really runs in (doctest collection may import a
    # second copy of a module), with empty caches so nothing compiled is reused.
    filter_globals = DWAClassic.rollout.__globals__
    monkeypatch.setitem(
        filter_globals["compile_function"].__globals__, "find_compiler", lambda: None
    )
    # The one cache (toolbox.cache), emptied for the test and restored after it.
    from collections import OrderedDict

    monkeypatch.setitem(filter_globals["cached"].__globals__, "_ENTRIES", OrderedDict())
    assert DWAClassic(DWAClassicParams(backend="auto")).backend == "vm"
    with pytest.raises(RuntimeError, match="needs a C compiler"):
        _ = DWAClassic(DWAClassicParams(backend="c")).backend


@pytest.mark.skipif(not HAS_C, reason="no C compiler")
def test_compiled_functions_are_cached_on_disk(tmp_path):
    import casadi as ca

    x = ca.SX.sym("x", 2)
    f = ca.Function("cache_probe", [x], [ca.sin(x) * x])
    g = codegen.compile_function(f, folder=tmp_path)
    assert g is not None and len(list(tmp_path.glob("cache_probe_*.so"))) == 1
    assert codegen.compile_function(f, folder=tmp_path) is g
    np.testing.assert_allclose(np.asarray(g([0.3, -2.0])), np.asarray(f([0.3, -2.0])), rtol=1e-15)
