"""The OSQP model-predictive tracker: exact tracking, constraints, fallback, untrusted input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolbox.controllers.mpc import MPC_STATUSES, MPCController
from toolbox.model import build_model, rk4
from toolbox.params import MPCParams, RobotParams
from toolbox.simulate import simulate
from toolbox.trajectories import cross_track_error, figure_eight
from toolbox.world import Scenario, load_scenario

DT = 0.02


def _loop(mpc, x0, ticks, target=(50.0, 0.0), memory=None):
    """The controller on the model's RK4 step, clamped as the simulator does."""
    step = rk4(build_model(), DT)
    robot = RobotParams()
    x = np.asarray(x0, dtype=float)[None]
    memory = mpc.init(1) if memory is None else memory
    states, commands, memories = [x[0].copy()], [], []
    for _ in range(ticks):
        u, memory = mpc.step(x, np.array([target]), memory)
        u = np.clip(u, [-robot.v_max, -robot.omega_max], [robot.v_max, robot.omega_max])
        x = np.asarray(step(x[0], u[0], robot.model_parameters)).reshape(1, 5)
        states.append(x[0].copy())
        commands.append(u[0])
        memories.append(memory)
    return np.array(states), np.array(commands), memories


def test_started_on_a_straight_reference_with_no_error_it_tracks_it_with_no_error():
    # On the path, along it, at the reference speed, with the steady command: no error, ever.
    path = np.stack([np.linspace(0.0, 20.0, 201), np.zeros(201)], axis=1)
    p = MPCParams(c_kappa=0.0)
    mpc = MPCController(p, path=path)
    robot = RobotParams()
    # "No error" includes the plan: the command that holds v_nom against the drag, (4).
    steady = p.v_nom * (robot.k_act + robot.beta_lin) / robot.k_act
    start = mpc.init(1)._replace(plan_v=np.full((1, p.horizon), steady))
    states, commands, memories = _loop(mpc, [0.0, 0.0, 0.0, p.v_nom, 0.0], 200, memory=start)
    assert np.max(np.abs(states[:, 1])) < 1e-12 and np.max(np.abs(states[:, 2])) < 1e-12
    assert np.max(np.abs(commands[:, 1])) < 1e-12
    # Along the path it keeps the reference's pace exactly: the plan it started with is the
    # QP's optimum (zero residuals, zero rate, zero proximal term), to solver tolerance.
    np.testing.assert_allclose(states[:, 3], p.v_nom, atol=1e-9)
    along = states[:, 0] - p.v_nom * DT * np.arange(states.shape[0])
    assert np.max(np.abs(along)) < 1e-9
    np.testing.assert_allclose(commands[:, 0], steady, atol=1e-9)
    assert all(MPC_STATUSES[int(m.status[0])] == "solved" for m in memories)


def test_every_solution_satisfies_its_constraints():
    points, _ = figure_eight()
    mpc = MPCController(path=np.concatenate([points, points[:1]]))
    robot = RobotParams()
    _, _, memories = _loop(mpc, [0.0, 0.0, math.atan2(1.0, 2.0), 0.0, 0.0], 300)
    for m in memories:
        assert MPC_STATUSES[int(m.status[0])] == "solved"
        assert np.all(np.abs(m.plan_v) <= robot.v_max + 1e-9)
        assert np.all(np.abs(m.plan_omega) <= robot.omega_max + 1e-9)


def test_it_tracks_the_figure_eight_closer_than_pure_pursuit():
    points, _ = figure_eight()
    path = np.concatenate([points, points[:1]])
    world = Scenario(name="eight", start=(0.0, 0.0, math.atan2(1.0, 2.0)), path=path, t_max=70.0)
    r = simulate(world, MPCController(path=path))
    from toolbox.controllers import PurePursuit

    pp = simulate(world, PurePursuit())
    mpc_rms = float(np.sqrt(np.mean(cross_track_error(r.states[: r.end_tick[0] + 1, 0, :2]) ** 2)))
    pp_rms = float(np.sqrt(np.mean(cross_track_error(pp.states[: pp.end_tick[0] + 1, 0, :2]) ** 2)))
    assert r.outcome[0] == "goal" and mpc_rms < 0.01 < pp_rms


def test_a_failed_solve_falls_back_to_the_shifted_plan_then_stops():
    mpc = MPCController(MPCParams(horizon=5))
    memory = mpc.init(1)
    state = np.array([[0.0, 0.0, 0.0, 0.0, 0.0]])
    cmd, memory = mpc.step(state, np.array([[1.0, 0.0]]), memory)
    assert MPC_STATUSES[int(memory.status[0])] == "solved"
    planned = memory.plan_v[0].copy()
    # From now on every solve fails (one iteration cannot reach eps): the old plan, shifted.
    failing = MPCController(dataclasses.replace(mpc.params[0], max_iter=1))
    memory = memory._replace(workspace=type(memory.workspace)())  # its own OSQP problems
    seen = []
    for k in range(7):
        cmd, memory = failing.step(state, np.array([[1.0, 0.0]]), memory)
        seen.append(MPC_STATUSES[int(memory.status[0])])
        if k == 0:
            assert cmd[0, 0] == planned[1]
    assert seen == ["fallback"] * 5 + ["stop"] * 2
    np.testing.assert_array_equal(cmd, [[0.0, 0.0]])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_untrusted_input_gives_the_stop_never_a_nan(bad):
    mpc = MPCController()
    state = np.array([[0.0, 0.0, bad, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    cmd, memory = mpc.step(state, np.array([[1.0, 0.0], [1.0, 0.0]]), mpc.init(2))
    assert np.all(np.isfinite(cmd)) and cmd[0].tolist() == [0.0, 0.0] and cmd[1, 0] > 0
    assert [MPC_STATUSES[int(s)] for s in memory.status] == ["stop", "solved"]


def test_a_batch_equals_single_runs():
    worlds = [load_scenario("open_field"), load_scenario("goal_behind")]
    batch = simulate(worlds, MPCController())
    for i, w in enumerate(worlds):
        one = simulate(w, MPCController())
        k = int(one.end_tick[0])
        assert batch.end_tick[i] == k
        np.testing.assert_allclose(batch.states[: k + 1, i], one.states[:, 0], rtol=0, atol=1e-9)


def test_bad_parameters():
    with pytest.raises(ValueError, match=r"MPCParams\.horizon must be >= 2"):
        MPCParams(horizon=1)
    with pytest.raises(ValueError, match="params must be a MPCParams"):
        MPCController(RobotParams())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="horizon must be the same"):
        MPCController([MPCParams(horizon=10), MPCParams(horizon=20)])
    with pytest.raises(ValueError, match="path must be finite"):
        MPCController(path=np.zeros((1, 2)))
