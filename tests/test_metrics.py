"""Per-run metrics against hand-computed synthetic runs, and on real closed loops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import PIDController
from toolbox.metrics import (
    METRICS,
    angular_acceleration,
    compute_time_per_tick,
    control_effort,
    filter_share,
    jerk,
    min_clearance,
    path_length,
    path_ratio,
    run_metrics,
    time_to_goal,
)
from toolbox.params import LidarParams
from toolbox.sensors import Scan
from toolbox.simulate import RunResult, simulate
from toolbox.world import load_scenario

DT = 0.1


def fake(
    states,
    end_tick,
    outcome,
    *,
    raw=None,
    filtered=None,
    applied=None,
    obstacles=None,
    goals=None,
    tick_seconds=None,
) -> RunResult:
    """A hand-made RunResult: states (T + 1, n, 5); commands (T, n, 2)."""
    states = np.asarray(states, dtype=float)
    t1, n, _ = states.shape
    zeros = np.zeros((t1 - 1, n, 2))
    return RunResult(
        t=np.arange(t1) * DT,
        states=states,
        targets=zeros,
        commands_raw=zeros if raw is None else np.asarray(raw, dtype=float),
        commands_filtered=zeros if filtered is None else np.asarray(filtered, dtype=float),
        commands=zeros if applied is None else np.asarray(applied, dtype=float),
        controller_memory={},
        filter_memory={},
        target_index=np.zeros((t1 - 1, n), dtype=int),
        scan_ticks=np.array([0]),
        scans=None,
        final_scan=Scan(
            np.full((n, 72), 10.0), np.ones((n, 72), bool), LidarParams().angles, states[-1, :, :3]
        ),
        outcome=np.array(outcome),
        end_tick=np.array(end_tick),
        obstacles=np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, dtype=float),
        goals=np.zeros((n, 2)) if goals is None else np.asarray(goals, dtype=float),
        robot_radius=np.full(n, 0.2),
        limits=np.tile([1.0, 2.0], (n, 1)),
        clamp_before_filter=True,
        tick_seconds=np.full(t1 - 1, 0.01) if tick_seconds is None else np.asarray(tick_seconds),
        scenario_names=("fake",) * n,
        controller="c",
        filter="f",
        dt=DT,
    )


def states_with(v=None, omega=None, xy=None, ticks=6, n=1):
    s = np.zeros((ticks + 1, n, 5))
    if v is not None:
        s[:, :, 3] = v
    if omega is not None:
        s[:, :, 4] = omega
    if xy is not None:
        s[:, :, :2] = xy
    return s


def test_jerk_of_a_quadratic_and_a_cubic_speed():
    t = np.arange(7) * DT
    garbage = 1e6 * (np.arange(7) > 4)  # after robot 1's end: must not count
    v = np.stack([t**2, t**3 + garbage], axis=1)
    r = fake(states_with(v=v, n=2), end_tick=[6, 4], outcome=["timeout", "collision"])
    mean, peak = jerk(r)
    # d²(t²)/dt² = 2 exactly; the second difference of t³ centred at t_k is 6 t_k, k = 1 .. 3.
    assert mean[0] == pytest.approx(2.0) and peak[0] == pytest.approx(2.0)
    assert mean[1] == pytest.approx(6 * DT * (1 + 2 + 3) / 3)
    assert peak[1] == pytest.approx(6 * DT * 3)


def test_angular_acceleration_forward_differences():
    t = np.arange(7) * DT
    omega = np.stack([3.0 * t, np.where(t < 0.25, 0.0, 0.5)], axis=1)  # ramp; one step
    r = fake(states_with(omega=omega, n=2), end_tick=[6, 6], outcome=["goal", "goal"])
    mean, peak = angular_acceleration(r)
    assert mean[0] == pytest.approx(3.0) and peak[0] == pytest.approx(3.0)
    assert peak[1] == pytest.approx(0.5 / DT) and mean[1] == pytest.approx(0.5 / DT / 6)


def test_runs_shorter_than_the_differences_have_zero_smoothness_metrics():
    r = fake(states_with(v=np.arange(7.0)[:, None]), end_tick=[1], outcome=["collision"])
    assert jerk(r)[0][0] == 0.0 and jerk(r)[1][0] == 0.0


def test_path_length_ratio_and_time_to_goal():
    xy = np.zeros((7, 2, 2))
    corners = [[0, 0], [3, 0], [3, 2], [3, 4], [3, 4], [9, 9], [9, 9]]  # 3 + 2 + 2 = 7 m, then away
    xy[:, 0] = corners
    xy[:, 1] = [[0, 0], [1, 0], [2, 0], [2, 0], [2, 0], [2, 0], [2, 0]]
    r = fake(
        states_with(xy=xy, n=2),
        end_tick=[4, 2],
        outcome=["goal", "collision"],
        goals=[[3, 4], [4, 0]],
    )
    np.testing.assert_allclose(path_length(r), [7.0, 2.0])
    np.testing.assert_allclose(path_ratio(r), [7.0 / 5.0, 2.0 / 4.0])
    assert time_to_goal(r).tolist() == [pytest.approx(0.4), math.inf]


def test_min_clearance_counts_only_the_run():
    xy = np.zeros((4, 1, 2))
    xy[:, 0] = [[0, 0], [1, 0], [2, 0], [3, 1]]  # the last state (after the end) is inside
    r = fake(
        states_with(xy=xy, ticks=3),
        end_tick=[2],
        outcome=["stalled"],
        obstacles=[[1.0, 1.0, 0.5], [3.0, 1.0, 0.5]],
    )
    # Nearest over ticks 0..2: robot at (1, 0), 1 m from the first centre: 1 - 0.5 - 0.2.
    assert min_clearance(r)[0] == pytest.approx(0.3)


def test_control_effort_of_held_wheel_speed_commands():
    applied = np.zeros((4, 1, 2))
    applied[:3, 0] = [1.0, 2.0]  # v = 1, ω = 2 for three ticks; the fourth is after the end
    applied[3, 0] = [50.0, 50.0]
    r = fake(states_with(ticks=4), end_tick=[3], outcome=["goal"], applied=applied)
    # wheels 1 ∓ 2 × 0.3 / 2 = 0.7 and 1.3: (0.49 + 1.69) / 2 = 1.09 per second, for 0.3 s.
    assert control_effort(r, wheel_base=0.3)[0] == pytest.approx(1.09 * 0.3)


def test_filter_share_and_compute_time():
    raw = np.zeros((4, 2, 2))
    filtered = raw.copy()
    filtered[1, 0, 0] = 0.5  # robot 0 changed on ticks 1 and 2 of 4
    filtered[2, 0, 1] = -0.1
    filtered[3, 1, 0] = 9.0  # robot 1's fourth tick is after its end
    r = fake(
        states_with(ticks=4, n=2),
        end_tick=[4, 2],
        outcome=["goal", "goal"],
        raw=raw,
        filtered=filtered,
        tick_seconds=[0.02, 0.04, 0.06, 1.0],
    )
    np.testing.assert_allclose(filter_share(r), [0.5, 0.0])
    # Each batch tick is shared by both robots: robot 0 (0.01 + 0.02 + 0.03 + 0.5) / 4, robot 1
    # (0.01 + 0.02) / 2.
    np.testing.assert_allclose(compute_time_per_tick(r), [0.14, 0.015])


def test_run_metrics_on_a_real_run():
    r = simulate(load_scenario("open_field"), PIDController())
    m = run_metrics(r)
    assert list(m) == list(METRICS)
    assert all(np.shape(v) == (1,) for v in m.values())
    assert m["outcome"][0] == "goal"
    assert m["time_to_goal_s"][0] == pytest.approx(r.end_time[0])
    assert 0.99 < m["path_ratio"][0] < 1.1 and np.isinf(m["min_clearance_m"][0])
    assert m["filter_share"][0] == 0.0 and m["tick_time_s"][0] > 0


def test_identity_filter_changes_nothing_even_when_the_controller_saturates():
    from toolbox.controllers import PController
    from toolbox.params import PParams

    r = simulate(load_scenario("open_field"), PController(PParams(kp_lin=5.0, kp_ang=8.0)))
    assert np.abs(r.commands_raw[..., 0]).max() > 1.0  # the raw output is beyond v_max
    assert filter_share(r)[0] == 0.0
