"""A user's robot and model flow through every entry point (issue 22 item 6, issue 23 item 4).

Registry builders, sweep, compare and run records: each hands the robot and the model to
what uses them, and refuses what it cannot honour. A slow robot (``v_max = 0.1 m/s``) is the
reference that needs no toolbox: 30 s at 0.1 m/s cover 3 m, and open_field's goal is 5 m
away, so no run of that robot can reach it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.test_user_model import drag_model
from toolbox.avoidance import make_filter
from toolbox.compare import compare
from toolbox.controllers import make_controller
from toolbox.metrics import run_metrics
from toolbox.model import default_model, model_key
from toolbox.params import QPParams, RobotParams
from toolbox.runfile import DEFAULT_MODEL, differing, rebuild, run_arrays, run_meta
from toolbox.simulate import simulate
from toolbox.sweep import RunSpec, sweep
from toolbox.world import load_scenario

OPEN = load_scenario("open_field")
SLOW = RobotParams(v_max=0.1)
SOFT = RobotParams(k_act=2.0)


def test_open_field_is_out_of_reach_of_the_slow_robot():
    start, goal = np.array(OPEN.start[:2]), np.array(OPEN.final_point)
    assert float(np.hypot(*(goal - start))) > SLOW.v_max * OPEN.t_max + 1.0


def test_make_filter_builds_the_robot_into_the_filters_that_use_one():
    assert make_filter("qp", robot=SOFT).params.robot == SOFT
    assert make_filter("dwa_classic", robot=SOFT).params.robot == SOFT
    assert make_filter("vfh", robot=SOFT).params == make_filter("vfh").params  # none used
    # A set whose robot is SPEC's takes the one given; one with its own other robot clashes.
    assert make_filter("qp", QPParams(), robot=SOFT).params.robot == SOFT
    with pytest.raises(ValueError, match=r"params\.robot = .* and robot = .* differ"):
        make_filter("qp", QPParams(robot=SLOW), robot=SOFT)
    with pytest.raises(ValueError, match=r"robot must be a RobotParams or None, got dict"):
        make_filter("qp", robot={"k_act": 2.0})


def test_make_filter_hands_the_model_to_the_filters_that_predict():
    user = drag_model()
    assert make_filter("qp", model=user).model is user
    assert make_filter("qp").model is default_model()
    with pytest.raises(ValueError, match=r"DWAClassic: model must be SPEC's"):
        make_filter("dwa_classic", model=user)
    make_filter("dwa_classic", model=default_model())  # SPEC's is the one it is built for
    make_filter("vfh", model=user)  # predicts nothing, takes nothing


def test_make_controller_hands_robot_and_model_to_the_mpc():
    user = drag_model()
    mpc = make_controller("mpc", robot=SOFT, model=user)
    assert mpc.robot == SOFT and mpc.model is user
    assert make_controller("pid", robot=SOFT, model=user).name == "pid"  # a law uses neither
    with pytest.raises(ValueError, match=r"robot must be a RobotParams or None, got str"):
        make_controller("mpc", robot="soft.toml")


def test_simulate_refuses_a_controller_written_for_another_robot():
    with pytest.raises(ValueError, match=r"controller 'mpc' is written for RobotParams\("):
        simulate(OPEN, make_controller("mpc"), robot=SOFT)


def test_sweep_runs_the_robot_it_is_given():
    specs = [RunSpec("open_field", "pid"), RunSpec("open_field", "pid", filter="qp")]
    assert list(sweep(specs).metrics["outcome"]) == ["goal", "goal"]
    slow = sweep(specs, robot=SLOW)
    assert list(slow.metrics["outcome"]) == ["timeout", "timeout"]
    # The same numbers as the run simulated directly for that robot.
    alone = simulate(OPEN, make_controller("pid"), robot=SOFT)
    soft = sweep(specs[:1], robot=SOFT)
    assert soft.metrics["time_to_goal_s"][0] == run_metrics(alone)["time_to_goal_s"][0]
    assert soft.metrics["time_to_goal_s"][0] != sweep(specs[:1]).metrics["time_to_goal_s"][0]


def test_sweep_runs_the_model_it_is_given_on_every_executor():
    user = drag_model(20.0)  # drag 2 1/s: a top speed of k/(k + 2 β) of the command
    specs = [RunSpec("open_field", "pid")]
    inline = sweep(specs, model=user)
    alone = simulate(OPEN, make_controller("pid"), model=user)
    assert inline.metrics["time_to_goal_s"][0] == run_metrics(alone)["time_to_goal_s"][0]
    assert inline.metrics["time_to_goal_s"][0] != sweep(specs).metrics["time_to_goal_s"][0]
    pooled = sweep(specs * 2, model=user, workers=2, batch_size=1)  # the model is pickled
    assert list(pooled.metrics["time_to_goal_s"]) == [inline.metrics["time_to_goal_s"][0]] * 2
    with pytest.raises(TypeError, match=r"sweep: robot must be a RobotParams or None"):
        sweep(specs, robot=1.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"sweep: model must be a toolbox\.model\.Model"):
        sweep(specs, model="unicycle")  # type: ignore[arg-type]


def test_compare_builds_registry_names_for_its_robot_and_model():
    # qp and mpc are written for a robot: before, another robot was refused by simulate.
    slow = compare(OPEN, ["pid", "mpc"], ["none", "qp"], robot=SLOW)
    for ctrl in ("pid", "mpc"):
        for filt in ("none", "qp"):
            assert slow.run(ctrl, filt)["outcome"] == "timeout"
    user = drag_model(20.0)
    c = compare(OPEN, ["pid"], ["none"], model=user)
    alone = simulate(OPEN, make_controller("pid"), model=user)
    assert c.run("pid", "none")["time_to_goal_s"] == run_metrics(alone)["time_to_goal_s"][0]


def test_a_run_record_names_its_model_and_reruns_only_under_it():
    ctrl = make_controller("mpc", robot=SOFT)
    filt = make_filter("qp", robot=SOFT)
    result = simulate(OPEN, ctrl, filt, robot=SOFT)
    meta = json.loads(json.dumps(run_meta(OPEN, ctrl, filt, robot=SOFT, result=result)))
    assert meta["model"] == DEFAULT_MODEL
    again = rebuild(meta)
    assert again.controller.robot == SOFT and again.avoidance.params.robot == SOFT
    differ, _ = differing(run_arrays(result), run_arrays(again.run()))
    assert differ == []
    # A record of a user's model: the model's key, refused without that very model.
    user = drag_model()
    pid = make_controller("pid")
    run = simulate(OPEN, pid, model=user)
    record = json.loads(json.dumps(run_meta(OPEN, pid, result=run, model=user)))
    assert record["model"] == f"sha256:{model_key(user)}"
    with pytest.raises(ValueError, match=r"simulated with a model other than SPEC's"):
        rebuild(record)
    with pytest.raises(ValueError, match=r"the model passed in .* is not the run's"):
        rebuild(record, model=drag_model(3.0))
    with pytest.raises(ValueError, match=r"the model passed in .* is not the run's"):
        rebuild(meta, model=user)
    rerun = rebuild(record, model=drag_model()).run()  # an equal model, built again
    assert differing(run_arrays(run), run_arrays(rerun)) == ([], [])
    # A record from before models were recorded ran on SPEC's.
    del meta["model"]
    assert rebuild(meta).model is None
    assert math.isfinite(float(result.end_time[0]))
