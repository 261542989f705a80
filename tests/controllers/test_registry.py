"""Properties every registered controller must have."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import CONTROLLERS, clamp, make_controller

NAMES = list(CONTROLLERS)


def random_batch(n, seed=0):
    rng = np.random.default_rng(seed)
    state = np.column_stack(
        [rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n), rng.normal(size=(n, 2))]
    )
    target = rng.uniform(-3, 3, (n, 2))
    return state, target


@pytest.mark.parametrize("name", NAMES)
def test_registry_names_and_defaults(name):
    ctrl = make_controller(name)
    assert ctrl.name == name and ctrl.dt == 0.02 and ctrl.batch_size is None
    _, params_type = CONTROLLERS[name]
    assert ctrl.params == (params_type(),)


@pytest.mark.parametrize("name", NAMES)
def test_batched_gains_equal_one_robot_at_a_time(name):
    _, params_type = CONTROLLERS[name]
    rng = np.random.default_rng(1)
    import dataclasses

    from toolbox.params import gain_box

    box = gain_box(params_type)
    sets = [
        params_type(**{k: rng.uniform(lo, hi) for k, (lo, hi) in box.items()}) for _ in range(6)
    ]
    if name == "sm":  # the state machine has no SPEC-ranged gains; vary its thresholds instead
        sets = [dataclasses.replace(params_type(), tol=rng.uniform(0.1, 1.0)) for _ in range(6)]
    elif name == "mpc":  # nor has the MPC; vary its weights
        sets = [
            dataclasses.replace(params_type(), w_position=rng.uniform(1.0, 20.0), v_nom=0.2)
            for _ in range(6)
        ]
    batch = make_controller(name, sets)
    assert batch.batch_size == 6
    state, target = random_batch(6)
    mem = batch.init(6)
    singles = [make_controller(name, s) for s in sets]
    single_mem = [c.init(1) for c in singles]
    for _ in range(4):  # several ticks, so that memory matters
        cmd, mem = batch.step(state, target, mem)
        for i, c in enumerate(singles):
            one, single_mem[i] = c.step(state[i : i + 1], target[i : i + 1], single_mem[i])
            np.testing.assert_array_equal(cmd[i : i + 1], one)
        state = state + 0.01


@pytest.mark.parametrize("name", NAMES)
def test_outputs_are_finite_and_memory_is_not_mutated(name):
    ctrl = make_controller(name)
    state, target = random_batch(50)
    target[0] = state[0, :2]  # a robot exactly at its target
    mem = ctrl.init(50)
    before = [np.array(m, copy=True) for m in mem]
    cmd, new = ctrl.step(state, target, mem)
    assert cmd.shape == (50, 2) and np.all(np.isfinite(cmd))
    for b, m in zip(before, mem, strict=True):
        np.testing.assert_array_equal(b, m)
    assert type(new) is type(mem)


@pytest.mark.parametrize("name", NAMES)
def test_bad_construction(name):
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        make_controller(name, dt=0.0)
    with pytest.raises(ValueError, match="params must be a"):
        make_controller(name, params=[])
    other = "pid" if name != "pid" else "p"
    _, wrong = CONTROLLERS[other]
    with pytest.raises(ValueError, match="params must"):
        make_controller(name, params=wrong())


def test_unknown_controller():
    with pytest.raises(
        ValueError, match="controller must be one of p, pid, pp, sm, mpc, got 'lqr'"
    ):
        make_controller("lqr")


def test_clamp_by_hand():
    cmd = np.array([[1.5, -3.0], [-2.0, 0.5], [0.3, 2.0]])
    np.testing.assert_array_equal(clamp(cmd, 1.0, 2.0), [[1.0, -2.0], [-1.0, 0.5], [0.3, 2.0]])
    # Per-robot limits.
    np.testing.assert_array_equal(
        clamp(cmd, [1.0, 3.0, 0.1], 2.0), [[1.0, -2.0], [-2.0, 0.5], [0.1, 2.0]]
    )
    assert math.isfinite(clamp([[1e300, -1e300]], 1.0, 2.0).sum())


def test_a_class_redefined_under_the_same_name_runs_its_own_law():
    # A subclass that keeps the built-in's name (as re-running a notebook cell gives) must not
    # be handed the built-in's cached law: this one commands the stop whatever the state.
    from toolbox.controllers import PController as BuiltIn
    from toolbox.simulate import simulate
    from toolbox.world import load_scenario

    state, target = random_batch(4)
    built, _ = BuiltIn().step(state, target, BuiltIn().init(4))
    assert np.abs(built).max() > 0.1  # the built-in law is in the caches now

    class PController(BuiltIn):
        @classmethod
        def expressions(cls, x, target, memory, gains, dt, variant):
            return x[:2] * 0.0, memory

    mine, _ = PController().step(state, target, PController().init(4))
    np.testing.assert_array_equal(mine, 0.0)
    run = simulate(load_scenario("open_field"), PController())
    assert np.all(run.commands == 0.0)


def test_each_redefinition_of_a_class_under_one_name_runs_its_own_law():
    # Issue 22: the law cache was keyed by the class's name, so the second class of a name
    # ran the first one's law. Define a class that commands the stop, run it, then redefine
    # a class of the same name that drives straight on at 0.3 m/s, in the same process.
    from toolbox.controllers import PController as BuiltIn
    from toolbox.simulate import simulate
    from toolbox.world import load_scenario

    open_field = load_scenario("open_field")  # at rest at the origin, heading +x

    class PController(BuiltIn):
        @classmethod
        def expressions(cls, x, target, memory, gains, dt, variant):
            return x[:2] * 0.0, memory

    still = simulate(open_field, PController())

    class PController(BuiltIn):  # type: ignore[no-redef]
        @classmethod
        def expressions(cls, x, target, memory, gains, dt, variant):
            return x[:2] * 0.0 + np.array([0.3, 0.0]), memory

    ahead = simulate(open_field, PController())
    # A [0, 0] law leaves the robot where it started, at rest.
    np.testing.assert_array_equal(still.states[:, 0, :], 0.0)
    # A constant v = 0.3 m/s, ω = 0 moves it along its heading (+x) and never sideways: the
    # speed rises toward 0.3 m/s (the actuator lag), the heading and y stay 0.
    end = ahead.states[int(ahead.end_tick[0]), 0]
    assert end[0] > 1.0 and 0.29 < end[3] <= 0.3
    np.testing.assert_array_equal(ahead.states[:, 0, [1, 2, 4]], 0.0)
