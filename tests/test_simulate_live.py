"""The live loop: one tick per call, the same run as simulate, events replayed bit for bit."""

import json

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.params import PParams
from toolbox.runfile import differing, run_arrays
from toolbox.simulate import simulate
from toolbox.simulate.live import Stepper, replay
from toolbox.world import load_scenario


@pytest.mark.parametrize("controller", list(CONTROLLERS))
@pytest.mark.parametrize("filt", ["none", "vfh"])
def test_left_alone_it_runs_what_simulate_runs(controller, filt):
    world = load_scenario("single_obstacle")
    ran = simulate(world, make_controller(controller), make_filter(filt))
    live = Stepper(world, make_controller(controller), make_filter(filt))
    end = int(ran.end_tick[0])
    for _ in range(end):
        live.step()
    got = live.result()
    assert np.array_equal(got.states[:, 0], ran.states[: end + 1, 0])
    for name in ("commands_raw", "commands_filtered", "commands", "targets"):
        assert np.array_equal(getattr(got, name)[:, 0], getattr(ran, name)[:end, 0]), name
    if ran.outcome[0] in ("goal", "collision"):
        assert live.outcome == ran.outcome[0]


def _session():
    live = Stepper(load_scenario("single_obstacle"), make_controller("pid"), make_filter("pf"))
    for _ in range(40):
        live.step()
    live.set_target(2.0, 1.5)
    for _ in range(30):
        live.step()
    live.configure(avoidance=make_filter("vfh"))
    live.configure(controller=make_controller("p", PParams(kp_lin=1.5)))
    for _ in range(25):
        live.step()
    live.reset()
    live.step()
    live.configure(scenario=load_scenario("slalom"), controller=make_controller("sm"))
    for _ in range(20):
        live.step()
    return live


def test_a_session_replays_bit_for_bit_from_its_events():
    live = _session()
    assert [e["kind"] for e in live.events] == ["target", "config", "config", "reset", "config"]
    assert [e["tick"] for e in live.events] == [40, 70, 70, 95, 96]
    events = json.loads(json.dumps(live.events))
    again = Stepper(load_scenario("single_obstacle"), make_controller("pid"), make_filter("pf"))
    replay(again, events, live.tick)
    differ, _ = differing(run_arrays(live.result()), run_arrays(again.result()))
    assert differ == []
    assert (
        again.config()
        == live.config()
        == {
            "scenario": "slalom",
            "controller": "sm",
            "filter": "vfh",
            "gains": again.config()["gains"],
            "filter_params": again.config()["filter_params"],
        }
    )


def test_the_target_changes_where_the_robot_goes():
    live = Stepper(load_scenario("open_field"), make_controller("pid"))
    live.set_target(-1.0, 1.0)
    for _ in range(1000):
        if live.step() != "running":
            break
    assert live.outcome == "goal"
    assert np.hypot(live.state[0] + 1.0, live.state[1] - 1.0) < 0.1
    held = live.state.copy()
    live.step()
    assert np.array_equal(live.state, held)  # held at its target
    live.set_target(0.5, 0.0)
    assert live.outcome == "running"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1e9, "1", None, True])
def test_a_bad_target_is_refused_and_never_used(bad):
    live = Stepper(load_scenario("open_field"), make_controller("p"))
    with pytest.raises(ValueError, match="target x must be a finite number"):
        live.set_target(bad, 0.0)
    assert live.events == []
    assert np.array_equal(live.target, [4.0, 3.0])


def test_a_refused_configuration_changes_nothing():
    live = Stepper(load_scenario("open_field"), make_controller("p"))
    live.step()
    with pytest.raises(ValueError, match="discretised"):
        live.configure(controller=make_controller("pid", dt=0.01))
    assert live.controller.name == "p" and live.events == []
    live.step()
    assert live.tick == 2
