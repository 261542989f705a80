"""Failure diagnostics of the comparison: braking, the stop budget, stall re-runs, tallies."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolbox.compare import (
    Comparison,
    compare,
)
from toolbox.controllers import make_controller
from toolbox.diagnostics import (
    braking_distance,
    collision_totals,
    emergency_stop_budget,
    end_contact,
    gap_turn_away_share,
    side_reversals,
    stall_check,
    stall_totals,
)
from toolbox.params import LidarParams, RobotParams, ZoneParams
from toolbox.simulate import simulate
from toolbox.world import load_scenario

SINGLE = load_scenario("single_obstacle")


def _fake(metrics, extras=None, scenarios=("w0", "w1")):
    controllers = tuple(dict.fromkeys(c for c, _ in metrics))
    filters = tuple(dict.fromkeys(f for _, f in metrics))
    return Comparison(scenarios, controllers, filters, metrics, extras=extras or {})


def test_braking_distance_is_the_exponential_decay_of_the_actuator():
    # v̇ = -(k_act + β) v from v_max: distance v_max / (k_act + β).
    robot = RobotParams(k_act=4.0, beta_lin=0.5, v_max=0.8)
    assert braking_distance(robot) == pytest.approx(0.8 / 4.5, rel=1e-6)


def test_emergency_stop_budget_by_hand():
    # Braking from v_max: v_max / (k_act + β); the scan is up to v_max / rate old; the stop
    # fits r_crit - R from speed v iff v / (k_act + β) + v / rate <= r_crit - R.
    robot = RobotParams(k_act=4.0, beta_lin=0.5, v_max=0.8, robot_radius=0.1)
    b = emergency_stop_budget(robot, LidarParams(rate=20.0), ZoneParams(r_crit=0.4))
    assert b["stop_margin_m"] == pytest.approx(0.3)
    assert b["braking_distance_m"] == pytest.approx(0.8 / 4.5, rel=1e-6)
    assert b["scan_latency_distance_m"] == pytest.approx(0.04)
    assert b["stop_safe_speed_m_s"] == pytest.approx(0.3 / (1 / 4.5 + 1 / 20.0), rel=1e-6)
    assert b["corridor_outside_cone_m"] == pytest.approx(0.1 / math.sin(math.radians(30.0)))


def test_stall_check_reruns_only_the_stalled_runs_without_the_rule():
    world = load_scenario("open_field")
    alone = compare(world, ["pid"], ["none"], keep_results=False).run("pid", "none")
    assert alone["outcome"] == "goal"
    # Pretend the open-field run stalled at 7 s: rerun without stall detection it arrives as
    # it does in an ordinary run; the second world's run is left alone.
    metrics = {
        ("pid", "none"): {
            "outcome": np.array(["stalled", "goal"]),
            "end_time_s": np.array([7.0, 3.0]),
        }
    }
    fake = _fake(metrics, scenarios=(world.name, "other"))
    other = dataclasses.replace(world, name="other")
    calls = []
    out = stall_check(fake, [world, other], progress=calls.append)
    entry = out["pid"]["none"]
    assert entry["stalled"] == 1 and calls == [1]
    assert entry["without_stall_detection"] == {
        "goal": 1,
        "collision": 0,
        "stalled": 0,
        "timeout": 0,
        "diverged": 0,
    }
    assert entry["stalled_at_median_s"] == 7.0
    assert entry["ended_without_median_s"] == pytest.approx(alone["end_time_s"])
    with pytest.raises(ValueError, match="missing 'other'"):
        stall_check(fake, [world])


def test_stall_totals_by_hand():
    a = {
        "pid": {
            "pf": {
                "stalled": 3,
                "without_stall_detection": {"goal": 1, "collision": 0, "stalled": 0, "timeout": 2},
            },
            "none": {"stalled": 0},
        }
    }
    b = {"sm": {"dwa": {"stalled": 1, "without_stall_detection": {"collision": 1}}}}
    assert stall_totals([a, b]) == {
        "stalled_runs": 4,
        "goal": 1,
        "collision": 1,
        "timeout": 2,
        "diverged": 0,
    }


def test_collision_totals_by_hand():
    extras = {
        ("pid", "none"): {"collisions": 5, "impact_outside_stop_cone": 0},
        ("pid", "dwa"): {"collisions": 4, "impact_outside_stop_cone": 1},
        ("sm", "dwa"): {"collisions": 4, "impact_outside_stop_cone": 3},
    }
    fake = _fake({k: {} for k in extras}, extras)
    assert collision_totals(fake) == {"collisions": 8, "outside": 4, "outside_share": 0.5}
    assert collision_totals(fake, ["none"]) == {
        "collisions": 5,
        "outside": 0,
        "outside_share": 0.0,
    }
    with pytest.raises(ValueError, match="failure_diagnostics"):
        collision_totals(_fake({("pid", "none"): {}}))


def test_end_contact_bearing_of_the_obstacle():
    r = simulate(SINGLE, make_controller("pid"))  # straight into the circle ahead
    speed, bearing = end_contact(r)
    assert r.outcome[0] == "collision" and abs(bearing[0]) < 1e-6 and speed[0] > 0.5


def test_gap_turn_away_share_and_side_reversals_on_synthetic_memory():
    r = simulate(load_scenario("open_field"), make_controller("pid"))
    k = int(r.end_tick[0])
    gap, active, side = np.zeros(k), np.zeros(k, dtype=bool), np.zeros(k, dtype=np.int8)
    gap[:4] = [math.pi, 0.1, -2.0, 0.5]
    active[:3] = True  # the fourth gap is on an inactive tick: it does not count
    side[:8] = [0, 1, 1, 0, -1, -1, 1, 0]
    memory = {"gap_angle": gap[:, None], "active": active[:, None], "side": side[:, None]}
    fake = dataclasses.replace(r, filter_memory=memory)
    # Target direction of the first ticks, by hand: the goal (4, 3) from the start (0, 0, 0)
    # is atan2(3, 4) = 36.9° to the left; the robot has barely turned in three ticks.
    beta = math.atan2(3.0, 4.0)
    away = [abs((g - beta + math.pi) % (2 * math.pi) - math.pi) > math.pi / 2 for g in gap[:3]]
    assert away == [True, False, True]
    assert gap_turn_away_share(fake)[0] == pytest.approx(2 / 3)
    assert side_reversals(fake)[0] == 2  # 1 → -1 at tick 4, -1 → 1 at tick 6
    with pytest.raises(ValueError, match="needs a VFH run"):
        gap_turn_away_share(r)
