"""The OSQP safety filter ``qp``: barrier, rows, QP, fallbacks, invariance and closed loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.avoidance import SafetyFilter, make_filter
from toolbox.avoidance.envelope import min_obstacle_radius
from toolbox.avoidance.invariance import invariance_check
from toolbox.avoidance.safety_filter import STATUSES, RobotQP, barrier_function, barrier_rows
from toolbox.codegen import find_compiler
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.model import BatchStep, build_model, rk4
from toolbox.params import QPParams, RobotParams, SimParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.simulate import simulate
from toolbox.world import load_scenario, scenario_names

P = QPParams()
PM = P.robot.model_parameters
STEP = rk4(build_model(), P.dt)
C = [P.robot.robot_radius + P.margin_m, P.capsule_min, P.capsule_max, P.capsule_time]
H = barrier_function()


def _h(x, q):
    return float(H(x, PM, q, C))


def _status(mem, i=0):
    return STATUSES[int(mem.status[i])]


def test_rest_point_is_where_the_stopped_robot_comes_to_rest():
    # Oracle: integrate the stop (u = 0) for 6 s with many small RK4 steps; at rest the capsule
    # has its rest length, so h to a point far ahead is its distance minus capsule and d_safe.
    fine = rk4(build_model(), 0.001)
    x = np.array([0.3, -0.2, 0.4, 0.8, 0.9])
    rest = x.copy()
    for _ in range(6000):
        rest = np.array(fine(rest, [0.0, 0.0], PM)).ravel()
    q = rest[:2] + 5.0 * np.array([np.cos(rest[2]), np.sin(rest[2])])
    expected = 5.0 - P.capsule_min - C[0]
    assert _h(rest, q) == pytest.approx(expected, abs=1e-9)
    # The barrier of the moving state sees the same rest point and heading (a = b here);
    # only the capsule is longer while the robot moves.
    length = min(P.capsule_max, P.capsule_min + P.capsule_time * x[3])
    assert _h(x, q) == pytest.approx(5.0 - length - C[0], abs=1e-6)


def test_rows_equal_a_finite_difference_of_the_barrier_through_the_rk4_step():
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.array([0, 0, rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-2, 2)])
        q = rng.uniform(-1.5, 1.5, 2)
        h, h_stop, g = barrier_rows(x[None], q[None, None])
        assert h[0, 0] == pytest.approx(_h(x, q), abs=1e-12)
        assert h_stop[0, 0] == pytest.approx(_h(np.array(STEP(x, [0, 0], PM)).ravel(), q), 1e-12)
        eps = 1e-6
        fd = [
            (
                _h(np.array(STEP(x, e * eps, PM)).ravel(), q)
                - _h(np.array(STEP(x, -e * eps, PM)).ravel(), q)
            )
            / (2 * eps)
            for e in np.eye(2)
        ]
        # Central differences of a smooth function: error O(eps²) plus round-off 1e-16/eps.
        np.testing.assert_allclose(g[0, 0], fd, atol=1e-8)


def test_a_batch_of_rows_equals_rows_one_robot_at_a_time():
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.normal(size=(3, 3)), rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)])
    q = rng.normal(size=(3, 5, 2))
    batch = barrier_rows(x, q)
    for i in range(3):
        one = barrier_rows(x[i : i + 1], q[i : i + 1])
        for a, b in zip(batch, one, strict=True):
            np.testing.assert_array_equal(a[i], b[0])


def _scene(state, obstacles):
    state = np.atleast_2d(np.asarray(state, dtype=float))
    return state, lidar_scan(state[:, :3], obstacles)


def test_a_command_that_satisfies_every_row_comes_back_unchanged():
    f = SafetyFilter()
    # An obstacle beside the path, within r_det: it gives rows, none of them violated.
    state, scan = _scene([0, 0, 0, 0.5, 0], [[1.0, 1.2, 0.3]])
    cmd = np.array([[0.5, 0.1]])
    out, mem = f.step(cmd, scan, state, np.zeros((1, 2)), f.init(1))
    assert np.isfinite(mem.min_h[0]) and mem.min_h[0] > 0
    np.testing.assert_array_equal(out, cmd)
    assert _status(mem) == "nominal" and mem.intervention[0] == 0.0


def test_the_qp_returns_a_feasible_nominal_command_to_solver_tolerance():
    qp = RobotQP(4, P)
    g = np.array([[-1.0, 0.0], [0.0, 1.0]])  # v <= 0.8, ω >= -1
    b = np.array([-0.8, -1.0])
    sol = qp.solve(g, b, np.array([0.5, 0.3]))
    assert STATUSES[sol.status] == "solved"
    np.testing.assert_allclose(sol.command, [0.5, 0.3], atol=1e-4)


def test_a_solved_command_satisfies_every_row_and_the_barrier_condition():
    rng = np.random.default_rng(7)
    f = SafetyFilter(QPParams(break_symmetry=False))
    solved = 0
    for _ in range(60):
        x = np.array([0, 0, rng.uniform(-np.pi, np.pi), rng.uniform(0, 1), rng.uniform(-2, 2)])
        obstacle = [[*rng.uniform(0.55, 1.0) * np.array([1, 0]) @ _rot(x[2]), 0.2]]
        state, scan = _scene(x, obstacle)
        out, mem = f.step(np.array([[1.0, 0.0]]), scan, state, np.zeros((1, 2)), f.init(1))
        if _status(mem) not in ("solved", "backtracked"):
            continue
        solved += 1
        assert np.all(np.abs(out[0]) <= [P.robot.v_max, P.robot.omega_max])
        use = ~scan.no_return[0] & (scan.ranges[0] < P.zones.r_det)
        h, h_stop, g = barrier_rows(state, scan.points, P)
        b = np.minimum((1 - P.gamma) * h - h_stop, -P.relief)[0, use]
        rows = g[0, use]
        norm = np.linalg.norm(rows, axis=1)
        assert np.all((rows @ out[0] - b) / norm >= -P.check_tol)
        # The nonlinear barrier after the RK4 step, on every return: the capped, relieved
        # condition, never below 0 from h >= 0 (the filter checks it and backtracks).
        nxt = np.array(STEP(x, out[0], PM)).ravel()
        h_next = np.array([_h(nxt, q) for q in scan.points[0, use]])
        bound = np.minimum((1 - P.gamma) * h[0, use], h_stop[0, use]) - P.relief
        bound = np.where(h[0, use] >= 0, np.maximum(bound, 0.0), bound)
        assert np.all(h_next >= bound - 1e-9)
    assert solved >= 20  # the draw really exercised the QP


def _rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, s], [-s, c]])


def test_an_infeasible_problem_ends_in_the_slack_qp():
    qp = RobotQP(4, P)
    g = np.array([[1.0, 0.0], [-1.0, 0.0]])  # v >= 0.5 and v <= -0.5
    b = np.array([0.5, 0.5])
    sol = qp.solve(g, b, np.array([0.2, 0.0]))
    assert STATUSES[sol.status] == "slack"
    assert np.all(np.isfinite(sol.command)) and abs(sol.command[0]) <= 0.5 + 1e-4


def test_a_solver_that_fails_twice_gives_the_stop_never_an_unsolved_x():
    qp = RobotQP(4, QPParams(max_iter=1))
    g = np.array([[1.0, 0.3], [-1.0, 0.2]])
    b = np.array([0.3, 0.1])
    sol = qp.solve(g, b, np.array([1.0, 1.0]))
    assert STATUSES[sol.status] == "stop"
    np.testing.assert_array_equal(sol.command, [0.0, 0.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -0.5, 0.0, 10.5])
@pytest.mark.parametrize("ray", [10, 36])
def test_a_range_it_cannot_trust_reads_as_a_return_at_range_min(bad, ray):
    # SPEC §8: not an invalid input (the filter still steers by the other rays) and never
    # free space: the same command as for a return at range_min on that ray.
    f = SafetyFilter()
    state, scan = _scene([[0, 0, 0, 0.5, 0], [0, 0, 0, 0.5, 0]], [[1.5, 0.0, 0.3]])
    cmd = np.array([[0.5, 0.2], [0.5, 0.2]])
    lying, near = scan.ranges.copy(), scan.ranges.copy()
    lying[0, ray], near[0, ray] = bad, scan.range_min
    flags = scan.no_return.copy()
    flags[0, ray] = False
    out, mem = f.step(
        cmd,
        Scan(lying, scan.no_return, scan.angles, scan.poses),
        state,
        np.zeros((2, 2)),
        f.init(2),
    )
    expected, _ = f.step(
        cmd, Scan(near, flags, scan.angles, scan.poses), state, np.zeros((2, 2)), f.init(2)
    )
    assert _status(mem, 0) != "invalid_input"
    if ray == 36:
        # Ahead, an untrusted ray stops forward motion (no barrier can hold on a return read
        # inside the robot); the turn passes.
        assert out[0, 0] == 0.0 and expected[0, 0] > 0.0
        np.testing.assert_array_equal(out[:, 1], expected[:, 1])
        np.testing.assert_array_equal(out[1], expected[1])
        assert mem.stopped[0]
    else:
        np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("where", ["state", "command"])
def test_a_non_finite_input_gives_invalid_input_and_the_stop(where):
    f = SafetyFilter()
    state, scan = _scene([[0, 0, 0, 0.5, 0], [0, 0, 0, 0.5, 0]], [[1.5, 0.0, 0.3]])
    cmd = np.array([[0.5, 0.2], [0.5, 0.2]])
    if where == "state":
        state[0, 3] = np.inf
    else:
        cmd[0, 1] = np.nan
    out, mem = f.step(cmd, scan, state, np.zeros((2, 2)), f.init(2))
    assert _status(mem, 0) == "invalid_input"
    np.testing.assert_array_equal(out[0], [0.0, 0.0])
    assert _status(mem, 1) != "invalid_input" and np.all(np.isfinite(out))
    assert np.all(np.isfinite(mem.intervention))


@settings(max_examples=60, deadline=None)
@given(
    distance=st.floats(0.42, 1.4),
    bearing=st.floats(-np.pi, np.pi),
    heading=st.floats(-np.pi, np.pi),
    v=st.floats(-1.0, 1.0),
    omega=st.floats(-2.0, 2.0),
    v_cmd=st.floats(-1.0, 1.0),
    w_cmd=st.floats(-2.0, 2.0),
    radius=st.floats(0.15, 0.4),
)
def test_one_tick_keeps_every_barrier_non_negative(
    distance, bearing, heading, v, omega, v_cmd, w_cmd, radius
):
    x = np.array([0.0, 0.0, heading, v, omega])
    centre = (distance + radius) * np.array([np.cos(bearing), np.sin(bearing)])
    state, scan = _scene(x, [[*centre, radius]])
    use = ~scan.no_return[0] & (scan.ranges[0] < P.zones.r_det)
    h = np.array([_h(x, q) for q in scan.points[0, use]])
    if h.size == 0 or h.min() < 0:
        return  # outside the property's premise
    f = SafetyFilter()
    out, _ = f.step(np.array([[v_cmd, w_cmd]]), scan, state, np.zeros((1, 2)), f.init(1))
    nxt = np.array(STEP(x, out[0], PM)).ravel()
    h_next = np.array([_h(nxt, q) for q in scan.points[0, use]])
    # The nonlinear check keeps h >= 0 whatever the status; a fallback (the stop) keeps it too.
    assert h_next.min() >= -1e-9


def test_the_invariance_check_finds_no_collision_and_counts_its_states():
    r = invariance_check(2000, chunk=1000, max_clearance=0.5)
    assert r.n == 2000 and r.drawn >= 2000
    assert r.collisions == 0
    assert sum(r.status_counts.values()) == 2000
    assert r.violated == 0 and r.min_h_after >= 0


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_no_collision_with_any_controller_on_any_shipped_scenario(controller):
    # The worlds of circles, the claim's (the default qp assumes static obstacles: the
    # movers and robots of SPEC §9's worlds are tested in tests/test_world_robots.py).
    worlds = [load_scenario(name) for name in scenario_names(circles_only=True)]
    r = simulate(worlds, make_controller(controller), make_filter("qp"))
    assert "collision" not in set(r.outcome.tolist())
    assert np.all(np.isfinite(r.commands))


def test_the_symmetry_rule_breaks_a_head_on_deadlock():
    # A single obstacle dead ahead on the line to the goal: a symmetric approach.
    world = load_scenario("single_obstacle")
    assert abs(world.obstacles[0, 1]) < 1e-12  # the obstacle sits on the line
    sim = SimParams(record_scans=False)
    on = simulate(world, make_controller("p"), SafetyFilter(), sim=sim)
    off = simulate(
        world, make_controller("p"), SafetyFilter(QPParams(break_symmetry=False)), sim=sim
    )
    assert on.outcome[0] == "goal"
    assert off.outcome[0] == "stalled"


def test_the_emergency_stop_ablation_runs_after_the_qp():
    f = SafetyFilter(QPParams(emergency_stop=True, break_symmetry=False))
    state, scan = _scene([0, 0, 0, 0, 0], [[0.45, 0.0, 0.2]])  # surface 0.25 m ahead
    out, mem = f.step(np.array([[0.5, 0.3]]), scan, state, np.zeros((1, 2)), f.init(1))
    assert out[0, 0] == 0.0 or not mem.stopped[0]


def test_params_are_validated():
    with pytest.raises(ValueError, match=r"QPParams.gamma must be in \(0.0, 1.0\]"):
        QPParams(gamma=0.0)
    with pytest.raises(ValueError, match="capsule_max must be >= capsule_min"):
        QPParams(capsule_min=0.5, capsule_max=0.2)
    with pytest.raises(ValueError, match=r"QPParams\.robot must be a RobotParams"):
        QPParams(robot="big")  # type: ignore[arg-type]


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_compiled_rows_equal_the_virtual_machine_s():
    from toolbox.avoidance.safety_filter import _row_functions, _rows_for
    from toolbox.model import default_model

    vm, fast = _row_functions(P.dt, default_model()), _rows_for(P.dt, default_model())
    assert fast.pair_rows is not vm.pair_rows
    rng = np.random.default_rng(11)

    def close(a, b):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)

    for _ in range(20):
        x = np.concatenate([rng.normal(size=3), rng.uniform(-1, 1, 1), rng.uniform(-2, 2, 1)])
        u, q = rng.uniform(-1, 1, 2), rng.normal(size=2)
        close([vm.robot_sweeps(x, PM, C)], [fast.robot_sweeps(x, PM, C)])
        caps = np.asarray(vm.robot_sweeps(x, PM, C)).ravel()
        close(vm.pair_rows(q, caps, C), fast.pair_rows(q, caps, C))
        close([vm.sweeps_after(x, u, PM, C)], [fast.sweeps_after(x, u, PM, C)])
        cap = np.asarray(vm.sweeps_after(x, u, PM, C)).ravel()
        close([vm.clearance(q, cap, C)], [fast.clearance(q, cap, C)])


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_the_rows_called_from_the_compiled_loop_equal_the_mapped_functions_bit_for_bit(
    monkeypatch,
):
    # The filter calls its compiled sweeps and pair rows from one compiled loop; without a
    # C compiler it maps them through CasADi. The same C code either way: every decision
    # and every logged number of a mixed batch in clutter must be the same, bit for bit.
    from toolbox.avoidance import safety_filter
    from toolbox.compare import clutter_worlds

    worlds = clutter_worlds(range(6))

    def run():
        f = SafetyFilter()
        r = simulate(worlds, make_controller("pp"), f, sim=SimParams(record_scans=False))
        return f._entries, r

    entries, fused = run()
    assert entries  # the compiled loop ran
    with monkeypatch.context() as m:
        m.setattr(safety_filter, "_entries_for", lambda dt, model: None)
        entries, mapped = run()
    assert entries == ()
    np.testing.assert_array_equal(fused.commands_filtered, mapped.commands_filtered)
    np.testing.assert_array_equal(fused.states, mapped.states)
    for name in ("status", "min_h", "n_rows", "n_active", "held", "side", "back_ticks"):
        np.testing.assert_array_equal(fused.filter_memory[name], mapped.filter_memory[name])
    assert (fused.filter_memory["n_active"] > 0).any()  # rows bound: the QP was solved


def test_the_per_robot_and_per_pair_pieces_compose_to_the_barrier():
    # The rows split h(x⁺(u)) into the capsule of the robot's step and the clearance of each
    # return to it; composed, they must be the barrier of the stepped state itself.
    from toolbox.avoidance.safety_filter import _row_functions
    from toolbox.model import default_model

    fns = _row_functions(P.dt, default_model())
    rng = np.random.default_rng(12)
    for _ in range(20):
        x = np.concatenate([rng.normal(size=3), rng.uniform(-1, 1, 1), rng.uniform(-2, 2, 1)])
        u, q = rng.uniform(-1, 1, 2), rng.normal(size=2)
        cap = np.asarray(fns.sweeps_after(x, u, PM, C)).ravel()
        after = float(np.min(np.asarray(fns.clearance(q, cap, C))))
        assert after == pytest.approx(_h(np.array(STEP(x, u, PM)).ravel(), q), abs=1e-12)


def test_a_filter_that_has_stepped_pickles_and_steps_alike():
    # Filters travel to pool and Dask workers after they have run (a comparison reuses its
    # filter objects): the C entry points looked up on the first step must not stop that.
    import pickle

    world = load_scenario("slalom")
    first = SafetyFilter()
    a = simulate(world, make_controller("pid"), first, sim=SimParams(record_scans=False))
    copy = pickle.loads(pickle.dumps(first))
    b = simulate(world, make_controller("pid"), copy, sim=SimParams(record_scans=False))
    np.testing.assert_array_equal(a.commands_filtered, b.commands_filtered)


def test_a_held_scan_s_returns_are_reused_without_changing_a_command():
    # The filter derives a scan's returns once and reuses them while the scan is held (it
    # is taken at 10 Hz, the filter runs at 50 Hz): the commands must be those of a filter
    # that derives them afresh every tick, and a new memory (a compacted batch) must miss.
    f = SafetyFilter(QPParams(held_scans=3))
    obstacles = [[1.2, 0.1, 0.3], [0.8, -0.9, 0.2], [1.6, 1.0, 0.25]]
    state = np.array([[0.0, 0.0, 0.0, 0.8, 0.1], [0.2, -0.3, 0.4, 0.5, -0.2]])
    cmd = np.array([[1.0, 0.0], [0.9, 0.3]])
    target = np.array([[5.0, 0.0], [5.0, 0.0]])
    cached, fresh = f.init(2), f.init(2)
    for tick in range(12):
        if tick % 5 == 0:  # a new scan every fifth tick, from the pose of that tick
            scan = lidar_scan(state[:, :3], obstacles)
        if cached.workspace is not None:  # reused exactly while the scan is held
            assert (cached.workspace.returns(scan, cached) is not None) == (tick % 5 != 0)
        a, cached = f.step(cmd, scan, state, target, cached)
        # A memory rebuilt field by field has new arrays: its step derives the returns anew.
        fresh = fresh._replace(
            held_points=None if fresh.held_points is None else fresh.held_points.copy()
        )
        b, fresh = f.step(cmd, scan, state, target, fresh)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(cached.min_h, fresh.min_h)
        np.testing.assert_array_equal(cached.n_rows, fresh.n_rows)
        state = np.asarray(STEP.map(2)(state.T, a.T, np.tile(PM, (2, 1)).T)).T


def test_qp_plane_rebuilds_the_rows_the_filter_solved():
    # With one held scan (the rows come from the latest scan alone, as qp_plane rebuilds
    # them) the plane has exactly the binding rows the filter logged, and the command it
    # applied lies in every half-plane.
    from toolbox.avoidance.safety_filter import qp_plane

    params = QPParams(held_scans=1)
    r = simulate(
        load_scenario("slalom"),
        make_controller("pid"),
        SafetyFilter(params),
        sim=SimParams(record_scans=True),
    )
    mem = r.filter_memory
    solved = np.flatnonzero(mem["status"][:, 0] == STATUSES.index("solved"))
    assert solved.size > 10
    for tick in solved[:: max(1, solved.size // 10)]:
        plane = qp_plane(r, int(tick), params=params)
        assert plane.b.size == mem["n_rows"][tick, 0]
        assert np.all(plane.g @ plane.solution >= plane.b - params.check_tol)
        np.testing.assert_allclose(np.hypot(*plane.g.T), 1.0, rtol=1e-12)


def _true_clearance(xy, obstacles, radius):
    d = np.hypot(xy[:, None, 0] - obstacles[None, :, 0], xy[:, None, 1] - obstacles[None, :, 1])
    return np.min(d - obstacles[None, :, 2], axis=1) - radius


@pytest.mark.parametrize("rho", [0.3, 0.025])
@pytest.mark.parametrize("bearing_deg", [0, 30, 60, 90, 135, 180])
def test_a_robot_inside_its_margin_moves_out_never_in(bearing_deg, rho):
    # Robots at rest 2-20 mm from a circle (inside the ~25 mm margin, every h < 0 toward it):
    # a wide one, and a pole near the envelope's smallest (0.023 m for SPEC's robot), whose
    # surface between two rays lies up to mm nearer than its returns (the flanks' case). The
    # circle at `bearing_deg` off the heading, either side, under adversarial nominal
    # commands for 4 s: ramming it at v_max and ω_max, a constant forward push and ±ω_max
    # redrawn every tick. The truth is the disc's clearance to the true circle (no barrier
    # evaluated), ticked with the model's RK4 step and scanned at 10 Hz as the simulator does.
    rng = np.random.default_rng(bearing_deg)
    n, radius = 12, P.robot.robot_radius
    gap = rng.uniform(0.002, 0.02, n)
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    heading = rng.uniform(-np.pi, np.pi, n)
    phi = heading + side * np.radians(bearing_deg)
    obstacles = np.zeros((n, 1, 3))
    obstacles[:, 0, 0] = (rho + radius + gap) * np.cos(phi)
    obstacles[:, 0, 1] = (rho + radius + gap) * np.sin(phi)
    obstacles[:, 0, 2] = rho
    state = np.zeros((n, 5))
    state[:, 2] = heading
    f = SafetyFilter()
    mem = f.init(n)
    step = BatchStep(STEP, n)
    start = np.array(
        [_true_clearance(state[i : i + 1, :2], obstacles[i], radius)[0] for i in range(n)]
    )
    worst = start.copy()
    box = np.array([P.robot.v_max, P.robot.omega_max])
    scan = None
    for k in range(200):
        if k % 5 == 0:
            scan = lidar_scan(state[:, :3], obstacles, time=k * P.dt)
        family = np.arange(n) % 3
        toward = np.arctan2(obstacles[:, 0, 1] - state[:, 1], obstacles[:, 0, 0] - state[:, 0])
        err = np.arctan2(np.sin(toward - state[:, 2]), np.cos(toward - state[:, 2]))
        cmd = np.zeros((n, 2))
        cmd[:, 0] = box[0]
        cmd[:, 1] = np.where(
            family == 0,
            np.clip(4.0 * err, -box[1], box[1]),
            np.where(family == 1, 0.0, rng.choice([-1.0, 1.0], n) * box[1]),
        )
        out, mem = f.step(cmd, scan, state, np.zeros((n, 2)), mem)
        assert np.all(np.isfinite(out))
        state = step(state, np.clip(out, -box, box), PM)
        now = np.array(
            [_true_clearance(state[i : i + 1, :2], obstacles[i], radius)[0] for i in range(n)]
        )
        worst = np.minimum(worst, now)
    # Tolerance: the returns sample the circle 5° apart, so a return is up to
    # ρ - sqrt(ρ² - (σ r)²) farther than the surface's nearest point (σ = sin 2.5°, r the
    # range, here at most ρ_robot + 0.02 m): 0.14 mm; the clearance may move by that, no more.
    sigma_r = np.sin(np.pi / 72) * (radius + 0.02)
    tol = rho - np.sqrt(rho**2 - sigma_r**2)
    assert np.all(worst >= start - tol), (start - worst).max()
    # And the robots do move out: not all of them sit where they started.
    assert np.any(now > start + 0.01)


def test_every_ray_at_range_min_commands_no_forward_speed():
    # Noise clipped to range_min reads as trusted returns inside the disc, all around: an
    # obstacle touching the robot. Every row is below zero, so no command may lower any h:
    # no forward (nor backward) speed, at rest or moving.
    f = SafetyFilter()
    state = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.3, 0.8, 0.5]])
    scan = lidar_scan(state[:, :3], np.zeros((0, 3)))
    scan = Scan(
        np.full_like(scan.ranges, scan.range_min),
        np.zeros_like(scan.no_return),
        scan.angles,
        scan.poses,
    )
    out, mem = f.step(np.array([[1.0, 0.0], [1.0, 1.0]]), scan, state, np.zeros((2, 2)), f.init(2))
    assert np.all(np.abs(out[:, 0]) <= 1e-9)
    assert np.all(mem.min_h < 0)


def test_a_robot_inside_its_margin_moves_off_a_pole_between_two_rays():
    # The closed-loop check's worst start before the flanks: at rest 0.029 mm from a 17.5 mm
    # pole (above the envelope's smallest for this robot), 48° off the heading, driven at
    # v_max with ±ω_max redrawn every tick. Its returns lie up to 2.3 mm farther than the
    # pole's nearest point, so moving away from the returns alone could close in on the pole
    # (it did: 0.027 mm into it). The truth is the disc's clearance to the true pole.
    robot = RobotParams(k_act=4.654, beta_lin=0.982, beta_ang=0.649, v_max=0.312, omega_max=2.119)
    params = replace(QPParams(), robot=robot, zones=replace(P.zones, r_det=2.0))
    assert min_obstacle_radius(robot, params) <= 0.01746
    pole = np.array([[-0.09126873, -0.19740812, 0.01745634]])
    state = np.array([[0.0, 0.0, -2.84198874, 0.0, 0.0]])
    f, rng = SafetyFilter(params), np.random.default_rng(1)
    mem = f.init(1)
    step = BatchStep(rk4(build_model(), params.dt), 1)
    start = _true_clearance(state[:, :2], pole, robot.robot_radius)[0]
    assert 0 < start < 1e-4
    worst = start
    box = np.array([robot.v_max, robot.omega_max])
    for k in range(150):
        if k % 5 == 0:
            scan = lidar_scan(state[:, :3], pole, time=k * params.dt)
        cmd = np.array([[robot.v_max, robot.omega_max * (1 if rng.random() < 0.5 else -1)]])
        out, mem = f.step(cmd, scan, state, np.zeros((1, 2)), mem)
        state = step(state, np.clip(out, -box, box), robot.model_parameters[None])
        worst = min(worst, _true_clearance(state[:, :2], pole, robot.robot_radius)[0])
    assert worst >= start - 1e-9
    assert state[0, 3] > 0.1  # and it drove off: not held at the stop throughout


@pytest.mark.parametrize("offset", [0.0, 0.15, -0.3])
def test_a_sensor_that_goes_blind_keeps_what_it_saw(offset):
    # One healthy scan sees a circle 0.8 m ahead of the disc (offset sideways); from then on
    # every ray drops out (reads nothing, as a dropout does), scan after scan at 10 Hz, for
    # 4 s, while the nominal command drives straight at v_max. Forgetting a held point when
    # returns stop (the ring of held scans alone, 0.6 s) would drive the disc into the
    # circle within 1.2 s; kept until evidence of free space, the points hold the robot
    # off. Judged by the disc's true clearance, ticked with the model's RK4 step.
    radius = P.robot.robot_radius
    obstacles = np.array([[[1.2, offset, 0.2]]])
    state = np.zeros((1, 5))
    f = SafetyFilter()
    mem = f.init(1)
    step = BatchStep(STEP, 1)
    box = np.array([P.robot.v_max, P.robot.omega_max])
    worst = np.inf
    for k in range(200):
        if k % 5 == 0:
            scan = lidar_scan(state[:, :3], obstacles, time=k * P.dt)
            if k:
                scan = replace(
                    scan,
                    ranges=np.full_like(scan.ranges, scan.range_max),
                    no_return=np.ones_like(scan.no_return),
                )
        out, mem = f.step(np.array([[box[0], 0.0]]), scan, state, np.zeros((1, 2)), mem)
        state = step(state, np.clip(out, -box, box), PM)
        worst = min(worst, _true_clearance(state[:, :2], obstacles[0], radius)[0])
    assert worst >= 0.0, worst
    # And it did drive toward it: the points held it, not a stop from the start.
    assert state[0, 0] > 0.3


def test_a_declared_noise_the_margin_cannot_bear_stops_the_robot():
    # σ = 20 m: its margin (0.5 σ = 10 m) reaches past r_det, so no return could be kept
    # clear of; the robot stops (it drove on before). σ = 0.5 m still drives.
    scan = lidar_scan([[0.0, 0.0, 0.0]], [[[3.0, 1.5, 0.2]]])
    f = SafetyFilter()
    cmd = np.array([[0.8, 0.3]])
    state = np.array([[0.0, 0.0, 0.0, 0.5, 0.0]])
    out, mem = f.step(cmd, replace(scan, noise_std=20.0), state, np.zeros((1, 2)), f.init(1))
    assert out.tolist() == [[0.0, 0.0]] and _status(mem) == "stop"
    out, mem = f.step(cmd, replace(scan, noise_std=0.5), state, np.zeros((1, 2)), f.init(1))
    assert out[0, 0] > 0.0
