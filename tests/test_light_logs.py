"""Light logs (SimParams.log_every): the same metrics as full logs, and logs that are a subset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.compare import clutter_worlds
from toolbox.controllers import make_controller
from toolbox.metrics import METRICS, path_length, run_metrics
from toolbox.params import PIDParams, SimParams
from toolbox.simulate import simulate
from toolbox.trajectories import figure_eight
from toolbox.world import Scenario

#: Sums taken tick by tick against numpy's sums over the logs: the same terms, possibly in
#: another order (numpy may sum pairwise), so the totals agree to a few ulps of ~3000 terms.
RTOL = 1e-12


def lobe() -> Scenario:
    """Half of the figure-eight as a path run, with an obstacle beside it."""
    pts, _ = figure_eight(n=200)
    return Scenario(
        name="lobe",
        start=[0.0, 0.0, math.atan2(pts[1, 1], pts[1, 0])],
        path=pts[:101],
        obstacles=[[2.0, 0.3, 0.2]],
        t_max=40.0,
    )


def runs(filter_name: str, every: int, scenario: str = "clutter"):
    worlds = clutter_worlds(range(6)) if scenario == "clutter" else [lobe()] * 3
    gains = [PIDParams(kp_lin=k) for k in (0.3, 0.5, 0.8, 1.0, 1.5, 2.0)][: len(worlds)]
    sim = SimParams(record_scans=False, log_every=every)
    return simulate(worlds, make_controller("pid", gains), make_filter(filter_name), sim=sim)


def assert_same(light, full):
    for name in METRICS:
        a, b = light[name], full[name]
        if name == "tick_time_s":
            assert np.all(a > 0), name  # measured: compared for being there, not its value
        elif a.dtype.kind in "fc":
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=0, err_msg=name)
        else:
            assert a.tolist() == b.tolist(), name


@pytest.mark.parametrize("filter_name", ["none", "vfh", "qp"])
@pytest.mark.parametrize("every", [0, 7])
def test_light_logs_give_the_metrics_of_full_logs(filter_name, every):
    full = runs(filter_name, 1)
    light = runs(filter_name, every)
    assert full.metrics is None and light.metrics is not None
    assert {*full.outcome} - {"goal"}, "the batch should hold failures too"
    assert_same(run_metrics(light), run_metrics(full))


def test_path_runs_with_light_logs_give_the_same_metrics():
    for filter_name in ("none", "vfh"):
        full, light = runs(filter_name, 1, "lobe"), runs(filter_name, 5, "lobe")
        assert_same(run_metrics(light), run_metrics(full))
        ticks = np.rint(light.t / light.dt).astype(int)
        np.testing.assert_array_equal(light.target_index, full.target_index[ticks[1:] - 1])


@pytest.mark.parametrize("filter_name", ["none", "vfh"])
def test_light_logs_are_the_full_logs_at_the_logged_ticks(filter_name):
    full, light = runs(filter_name, 1), runs(filter_name, 10)
    ticks = np.rint(light.t / light.dt).astype(int)
    assert ticks[0] == 0 and ticks[-1] == full.commands.shape[0]
    assert np.all(ticks[1:-1] % 10 == 0) and np.all(np.diff(ticks) > 0)
    np.testing.assert_array_equal(light.states, full.states[ticks])
    # commands[r] led to states[r + 1]: the tick before each logged state.
    np.testing.assert_array_equal(light.commands, full.commands[ticks[1:] - 1])
    np.testing.assert_array_equal(light.targets, full.targets[ticks[1:] - 1])
    for key, values in full.controller_memory.items():
        np.testing.assert_array_equal(light.controller_memory[key], values[ticks[1:] - 1])
    assert light.end_tick.tolist() == full.end_tick.tolist()


def test_metrics_only_keeps_the_first_and_last_states():
    full, light = runs("none", 1), runs("none", 0)
    assert light.states.shape[0] == 2 and light.commands.shape[0] == 1
    np.testing.assert_array_equal(light.states[-1], full.states[-1])  # every final pose


def test_a_metric_of_light_logs_is_refused_rather_than_wrong():
    with pytest.raises(ValueError, match="needs the logs of every tick"):
        path_length(runs("none", 4))


def test_one_robot_of_a_light_run_keeps_its_own_metrics():
    light = runs("none", 3)
    one = light.robot(2)
    assert one.n == 1 and one.metrics is not None
    assert one.metrics["path_length_m"][0] == light.metrics["path_length_m"][2]
    assert one.states.shape[0] <= int(light.end_tick[2]) // 3 + 2


def test_log_every_is_validated():
    with pytest.raises(ValueError, match=r"SimParams.log_every must be >= 0, got -1"):
        dataclasses.replace(SimParams(), log_every=-1)
