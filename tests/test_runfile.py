"""A run's arrays and the record that rebuilds it: bit-for-bit reruns, refusals."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.controllers import make_controller
from toolbox.params import LidarParams, PIDParams, SimParams, VFHParams
from toolbox.runfile import FORMAT, differing, rebuild, run_arrays, run_meta
from toolbox.simulate import simulate
from toolbox.world import load_scenario


def record(scenario, controller, avoidance, lidar, sim):
    result = simulate(scenario, controller, avoidance, lidar=lidar, sim=sim)
    meta = run_meta(scenario, controller, avoidance, lidar=lidar, sim=sim, result=result)
    return result, json.loads(json.dumps(meta, allow_nan=False))  # as the file holds it


@pytest.mark.parametrize(
    ("controller", "filter_name"), [("pid", "none"), ("sm", "vfh"), ("pp", "qp"), ("mpc", "dwa")]
)
def test_a_rebuilt_run_reproduces_bit_for_bit(controller, filter_name):
    world = load_scenario("clutter", seed=3)
    lidar = LidarParams(noise_std=0.02)  # seeded noise: the scenario's seed must come back
    result, meta = record(
        world, make_controller(controller), make_filter(filter_name), lidar, SimParams()
    )
    again = rebuild(meta).run()
    differ, skipped = differing(run_arrays(result), run_arrays(again))
    assert differ == []
    # The OSQP solve times are wall time: saved, not compared.
    expected = {"mpc": ["controller_memory.solve_time"], "qp": ["filter_memory.solve_time"]}
    assert skipped == expected.get(controller, []) + expected.get(filter_name, [])


def test_parameters_off_their_defaults_come_back():
    world = load_scenario("slalom")
    ctrl = make_controller("pid", PIDParams(kp_lin=0.6, ki_ang=0.0))
    filt = make_filter("vfh", VFHParams(n_bins=24, gap_rule="nearest_to_target"))
    sim = SimParams(record_scans=False, stall_window=3.0)
    _, meta = record(world, ctrl, filt, LidarParams(n_rays=36), sim)
    back = rebuild(meta)
    assert back.controller.params == ctrl.params
    assert back.avoidance.params == filt.params  # nested zones included
    assert back.lidar == LidarParams(n_rays=36)
    assert dataclasses.replace(back.sim, backend="auto") == sim
    assert back.scenario.to_dict() == world.to_dict()
    assert meta["seed"] == world.seed and meta["format"] == FORMAT


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda m: m.update(format="other/9"), r"format 'arbiter-run/1', got 'other/9'"),
        (lambda m: m.pop("sim"), r"lacks 'sim'"),
        (lambda m: m["controller"].update(name="lqr"), r"controller must be one of .* got 'lqr'"),
        (lambda m: m["robot"].update(wheels=3), r"robot has no RobotParams field 'wheels'"),
        (lambda m: m["sim"].update(dt=-1.0), r"SimParams.dt must be finite and > 0"),
        (lambda m: m["scenario"].update(colour="red"), r"scenario: .*colour"),
    ],
)
def test_a_broken_record_is_refused_with_what_is_wrong(edit, match):
    _, meta = record(
        load_scenario("open_field"), make_controller("p"), None, LidarParams(), SimParams()
    )
    edit(meta)
    with pytest.raises(ValueError, match=match):
        rebuild(meta)


def test_differing_names_changed_and_one_sided_arrays():
    a = {"x": np.zeros(3), "y": np.arange(3), "meta.json": np.array("{}")}
    b = {"x": np.zeros(3), "y": np.arange(3.0), "z": np.ones(1)}
    assert differing(a, b) == (["y", "z (only in the rerun)"], [])
    b2 = {"x": np.zeros((3, 1)), "y": np.arange(3)}
    assert differing(a, b2) == (["x"], [])
    nan = {"x": np.array([np.nan])}
    assert differing(nan, {"x": np.array([np.nan])}) == ([], [])  # same bits, though nan != nan
