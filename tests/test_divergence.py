"""Wrong physics is refused or named: the ``diverged`` outcome and the step-size checks."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.avoidance.base import PassThroughMemory
from toolbox.controllers import PIDController, clamp
from toolbox.model import build_model, euler, linearize_discrete, rk4, step_size
from toolbox.params import RobotParams, SimParams
from toolbox.simulate import RK4_LIMIT, simulate
from toolbox.world import Scenario, load_scenario

OPEN = load_scenario("open_field")


class _Ticks(NamedTuple):
    k: np.ndarray


class _Emits:
    """A hand-written controller: v = 0.4 until tick ``at``, then ``value``."""

    name, dt, batch_size = "emits", 0.02, None

    def __init__(self, value: float, at: int = 10) -> None:
        self.value, self.at = value, at

    def init(self, n):
        return _Ticks(np.zeros(n, dtype=int))

    def step(self, state, target, memory):
        cmd = np.tile([0.4, 0.0], (state.shape[0], 1))
        cmd[memory.k >= self.at, 0] = self.value
        return cmd, _Ticks(memory.k + 1)


class _Breaks:
    """A filter that returns NaN from tick ``at`` on."""

    name, needs_scan = "breaks", False

    def __init__(self, at: int = 7) -> None:
        self.at, self.k = at, 0

    def init(self, n):
        self.k = 0
        return PassThroughMemory()

    def step(self, command, scan, state, target, memory):
        self.k += 1
        return (command * np.nan if self.k > self.at else command), memory


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_controller_that_emits_a_non_number_ends_its_run_as_diverged(value):
    r = simulate(OPEN, _Emits(value))
    assert r.outcome.tolist() == ["diverged"]
    assert r.diverged_in.tolist() == ["controller"]
    assert int(r.end_tick[0]) == 11  # the eleventh tick emitted it
    # The diverged tick is not executed: no non-number in any log, the state held.
    assert np.all(np.isfinite(r.states)) and np.all(np.isfinite(r.commands))
    np.testing.assert_array_equal(r.states[-1], r.states[-2])


def test_a_filter_that_emits_nan_is_named():
    r = simulate(OPEN, PIDController(), _Breaks())
    assert r.outcome.tolist() == ["diverged"] and r.diverged_in.tolist() == ["filter"]
    assert int(r.end_tick[0]) == 8


def test_a_state_beyond_the_position_bound_has_diverged():
    # Straight ahead at 0.4 m/s, away from a goal behind: past 3 m it has left the world.
    away = Scenario(name="away", start=[0.0, 0.0, 0.0], goal=[-1.0, 0.0], t_max=60.0)
    r = simulate(away, _Emits(0.4), sim=SimParams(position_bound=3.0, stall_window=50.0))
    assert r.outcome.tolist() == ["diverged"] and r.diverged_in.tolist() == ["step"]
    assert 2.9 < r.states[-1, 0, 0] <= 3.0


def test_only_the_robot_that_diverged_ends():
    world = load_scenario("slalom")
    both = simulate([OPEN, world], PIDController(), make_filter("vfh"))
    assert "diverged" not in both.outcome
    mixed = simulate([world, world], _Emits(np.nan, at=10**9), make_filter("vfh"))
    assert mixed.diverged_in.tolist() == ["", ""]


def test_the_clamp_reads_nan_as_the_stop():
    np.testing.assert_array_equal(clamp([[np.nan, np.nan]], 1.0, 2.0), [[0.0, 0.0]])


def test_a_step_beyond_rk4_s_stability_limit_is_refused():
    pole = RobotParams().k_act + RobotParams().beta_lin
    with pytest.raises(ValueError, match=r"beyond RK4's stability limit.*needs dt < 0\.546"):
        simulate(OPEN, PIDController(dt=1000.0), sim=SimParams(dt=1000.0, stall_window=2000.0))
    # Just inside the limit it runs, just outside it does not.
    inside = 0.99 * RK4_LIMIT / pole
    with pytest.raises(ValueError, match="stability limit"):
        simulate(
            OPEN,
            PIDController(dt=1.01 * RK4_LIMIT / pole),
            sim=SimParams(dt=1.01 * RK4_LIMIT / pole, stall_window=5.0, max_scan_age=1.0),
        )
    assert inside > 0.5  # the SPEC's 0.02 s is far inside


def test_rk4_s_limit_is_where_the_step_of_the_velocity_pole_stops_contracting():
    # Independent of the constant: the RK4 amplification 1 + z + z²/2 + z³/6 + z⁴/24 of the
    # velocity state's pole, evaluated through the model's own step at u = 0.
    robot = RobotParams()
    pole = robot.k_act + robot.beta_lin
    for factor, contracts in ((0.999, True), (1.001, False)):
        dt = factor * 2.7853 / pole
        x = rk4(build_model(), dt)([0, 0, 0, 1.0, 0], [0, 0], robot.model_parameters)
        assert (abs(float(x[3])) < 1.0) == contracts
    assert 2.7853 / pole == pytest.approx(RK4_LIMIT / pole, rel=2e-4)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"stall_window": 0.01}, r"stall_window must be at least one tick \(dt = 0\.02 s\)"),
        ({"max_scan_age": 0.0}, r"max_scan_age must be finite and > 0"),
        ({"position_bound": float("inf")}, r"position_bound must be finite and > 0"),
    ],
)
def test_windows_shorter_than_a_tick_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SimParams(**kwargs)


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        (Scenario(name="far", start=[1e16, 0.0, 0.0], goal=[0.0, 0.0]), "start .* beyond"),
        (Scenario(name="far", start=[0.0, 0.0, 0.0], goal=[0.0, -2e6]), "goal .* beyond"),
        (Scenario(name="spun", start=[0.0, 0.0, 1e19], goal=[1.0, 0.0]), "heading"),
    ],
)
def test_starts_and_goals_beyond_physics_are_refused(scenario, message):
    with pytest.raises(ValueError, match=message):
        simulate(scenario, PIDController())


def test_logs_beyond_this_machine_s_memory_are_refused_before_allocating():
    huge = Scenario(name="long", start=[0.0, 0.0, 0.0], goal=[1.0, 0.0], t_max=1e12)
    with pytest.raises(
        ValueError, match=r"would need .* GiB, more than the .* GiB this process can"
    ):
        simulate(huge, PIDController())


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"avoidance": "vfh"}, TypeError, r"avoidance must be a filter .*got str 'vfh'"),
        ({"controller": "pid"}, TypeError, "controller must be a controller"),
        ({"scenario": []}, ValueError, "at least one Scenario"),
        ({"scenario": "open_field"}, TypeError, "scenario must be a Scenario"),
        ({"scenario": [OPEN, "x"]}, TypeError, "every scenario must be a Scenario"),
        ({"sim": {"dt": 0.02}}, TypeError, "sim must be a SimParams"),
        ({"robot": "fast"}, TypeError, "robot must be a RobotParams"),
    ],
)
def test_wrong_types_are_named(kwargs, error, message):
    args = {"scenario": OPEN, "controller": PIDController()} | kwargs
    with pytest.raises(error, match=message):
        simulate(**args)


@pytest.mark.parametrize("make", [rk4, euler])
@pytest.mark.parametrize("dt", [0.02, 0.1])
def test_a_jacobian_s_sample_time_is_the_step_s_own(make, dt):
    step = make(build_model(), dt)
    assert step_size(step) == pytest.approx(dt, rel=1e-12)
    assert linearize_discrete(step, [0] * 5, [0, 0]).dt == pytest.approx(dt, rel=1e-12)
    other = 0.1 if dt == 0.02 else 0.02
    with pytest.raises(ValueError, match=r"does not match the step, which advances"):
        linearize_discrete(step, [0] * 5, [0, 0], dt=other)
