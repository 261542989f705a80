"""Worlds of several robots (SPEC §9's ``[[robots]]``): files, scans, collisions, batches."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from toolbox import PIDController, simulate
from toolbox.avoidance import SafetyFilter
from toolbox.metrics import min_clearance
from toolbox.params import QPParams, RobotParams
from toolbox.world import RobotTask, Scenario, load_scenario, validate_scenario

R = RobotParams().robot_radius
V_MAX = RobotParams().v_max


def write_scenario(tmp_path, body, name="s"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\nstart = [0.0, 0.0, 0.0]\ngoal = [6.0, 0.0]\n{body}')
    return path


def duel(seed, spread=0.6):
    """Two robots on a circle of 3 m, each bound for the other's side, crossing near 0."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.0, 2.0 * math.pi)
    b = a + math.pi + rng.uniform(-spread, spread)
    p, q = 3.0 * np.array([math.cos(a), math.sin(a)]), 3.0 * np.array([math.cos(b), math.sin(b)])
    return Scenario(
        name=f"duel-{seed}",
        start=[*p, a + math.pi],
        goal=-p,
        robots=[RobotTask([*q, b + math.pi], -q)],
        t_max=20.0,
        seed=seed,
    )


def test_robots_load_from_a_file_and_round_trip(tmp_path):
    path = write_scenario(
        tmp_path,
        "[[robots]]\nstart = [6.0, 0.0, 3.14159]\ngoal = [0.0, 0.0]\n"
        "[[robots]]\nstart = [3.0, 3.0, -1.5]\ngoal = [3.0, -3.0]\n",
    )
    s = load_scenario(path)
    assert s.n_robots == 3
    np.testing.assert_array_equal(s.robots[1].start, [3.0, 3.0, -1.5])
    rows = s.robot_scenarios
    assert [r.goal.tolist() for r in rows] == [[6.0, 0.0], [0.0, 0.0], [3.0, -3.0]]
    assert all(not r.robots for r in rows)
    again = Scenario(**json.loads(json.dumps(s.to_dict())))
    assert again.n_robots == 3
    np.testing.assert_array_equal(again.robots[0].goal, s.robots[0].goal)
    # A world of one robot keeps its dict as it was.
    assert "robots" not in Scenario(name="w", start=[0, 0, 0], goal=[1, 0]).to_dict()


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('controller = "mpc"', r"robots\[0\]\.controller is not supported"),
        ('filter = "qp"', r"robots\[0\]\.filter is not supported"),
        ("gains = { kp = 1.0 }", r"robots\[0\]\.gains is not supported"),
        ("path = [[0.0, 1.0], [2.0, 1.0]]", r"robots\[0\]\.path is not supported"),
        ("colour = 1", r"unknown key 'robots\[0\]\.colour'"),
    ],
)
def test_per_robot_settings_are_refused(tmp_path, body, match):
    path = write_scenario(
        tmp_path, f"[[robots]]\nstart = [6.0, 0.0, 3.14]\ngoal = [0.0, 0.0]\n{body}\n"
    )
    with pytest.raises(ValueError, match=match):
        load_scenario(path)


def test_a_robot_without_a_goal_or_overlapping_another_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"missing key 'robots\[0\]\.goal'"):
        load_scenario(write_scenario(tmp_path, "[[robots]]\nstart = [6.0, 0.0, 0.0]\n"))
    # Starts 0.3 m apart: two discs of 0.2 m overlap.
    overlap = "[[robots]]\nstart = [0.3, 0.0, 0.0]\ngoal = [0.0, 3.0]\n"
    with pytest.raises(ValueError, match="robots 0 and 1 overlap at their starts"):
        load_scenario(write_scenario(tmp_path, overlap))
    # Goals 0.1 m apart: refused where the world is validated (simulate does).
    near = Scenario(
        name="w", start=[0, 0, 0], goal=[5, 0], robots=[{"start": [0, 2, 0], "goal": [5, 0.1]}]
    )
    with pytest.raises(ValueError, match="robots 0 and 1 overlap at their goals"):
        validate_scenario(near)
    with pytest.raises(ValueError, match="robots 0 and 1 overlap at their goals"):
        simulate(near, PIDController())
    with pytest.raises(ValueError, match="not the scenario a path"):
        Scenario(
            name="w", start=[0, 0, 0], path=[[0, 0], [5, 0]], robots=[RobotTask([0, 2, 0], [5, 2])]
        )
    with pytest.raises(ValueError, match="robots must be a sequence"):
        Scenario(name="w", start=[0, 0, 0], goal=[5, 0], robots={"start": [0, 2, 0]})
    with pytest.raises(ValueError, match=r"robots\[0\]: robot goal must be \[x, y\]"):
        Scenario(name="w", start=[0, 0, 0], goal=[5, 0], robots=[{"start": [0, 2, 0], "goal": 1}])


def head_on():
    return Scenario(
        name="head_on",
        start=[0.0, 0.0, 0.0],
        goal=[6.0, 0.0],
        robots=[RobotTask([6.0, 0.0, math.pi], [0.0, 0.0])],
        t_max=20.0,
    )


def test_robots_see_each_other_in_their_scans_and_collide_without_a_filter():
    r = simulate(head_on(), PIDController())
    assert r.n == 2 and r.fleet.tolist() == [0, 0]
    # The first scan: each robot's forward ray meets the other's disc 6 m - R away; alone
    # in the world the same ray has no return.
    forward = int(np.argmin(np.abs(r.final_scan.angles)))
    np.testing.assert_allclose(r.scans[0, :, forward], 6.0 - R, atol=1e-9)
    alone = simulate(Scenario(name="alone", start=[0, 0, 0], goal=[6, 0]), PIDController())
    assert alone.scans[0, 0, forward] == alone.range_max
    # Driving at each other, both runs end in one collision at the same tick: the discs
    # overlap then, and did not a tick before.
    assert r.outcome.tolist() == ["collision", "collision"]
    k = int(r.end_tick[0])
    assert r.end_tick[1] == k
    gap = lambda i: math.dist(r.states[i, 0, :2], r.states[i, 1, :2]) - 2 * R  # noqa: E731
    assert gap(k) < 0 <= gap(k - 1)
    np.testing.assert_allclose(min_clearance(r), gap(k))


def test_a_robot_that_ended_stays_an_obstacle_where_it_stopped():
    # The second robot starts inside its goal's tolerance (its run ends at k = 0) on the
    # first robot's line: parked there, its disc is what the first runs into.
    parked = Scenario(
        name="parked",
        start=[0.0, 0.0, 0.0],
        goal=[6.0, 0.0],
        robots=[RobotTask([3.0, 0.0, 0.0], [3.0, 0.0])],
    )
    r = simulate(parked, PIDController())
    assert r.outcome.tolist() == ["collision", "goal"]
    assert r.end_tick[1] == 0
    end = r.states[int(r.end_tick[0]), 0, :2]
    assert math.dist(end, [3.0, 0.0]) < 2 * R
    np.testing.assert_array_equal(r.states[-1, 1, :2], [3.0, 0.0])


@pytest.mark.parametrize("seed", range(4))
def test_qp_with_the_robots_speed_keeps_robots_apart(seed):
    world = duel(seed)
    # Without a filter they meet (a reference that the crossing is a real one) ...
    assert simulate(world, PIDController()).outcome.tolist() == ["collision", "collision"]
    # ... under qp, told that obstacles move at up to the robots' top speed, they do not.
    qp = SafetyFilter(QPParams(obstacle_speed=V_MAX))
    r = simulate(world, PIDController(), qp)
    assert "collision" not in r.outcome.tolist()
    assert np.all(min_clearance(r) > 0)


def test_qp_without_the_robots_speed_lets_crossing_robots_touch():
    # The reference for the margin: qp's static claim holds each robot's stopping path clear
    # of where the other was seen, not of where it is going (measured: by millimetres).
    worlds = [duel(seed) for seed in range(4)]
    r = simulate(worlds, PIDController(), SafetyFilter())
    assert "collision" in r.outcome.tolist()
    assert min_clearance(r).min() > -0.02


@pytest.mark.parametrize("filtered", [False, True])
def test_worlds_of_one_batch_do_not_interact(filtered):
    # Two worlds whose robots would meet if they shared a world: the batch's rows of each
    # are what that world alone gives, bit for bit.
    a = head_on()
    b = Scenario(
        name="other",
        start=[3.0, -3.0, math.pi / 2],
        goal=[3.0, 3.0],
        robots=[RobotTask([3.0, 3.0, -math.pi / 2], [3.0, -3.0]), RobotTask([-2, 0, 0], [8, 0])],
        obstacles=[[3.0, 1.0, 0.3]],
        t_max=20.0,
    )
    qp = (lambda: SafetyFilter(QPParams(obstacle_speed=V_MAX))) if filtered else (lambda: None)
    both = simulate([a, b], PIDController(), qp())
    assert both.n == 5 and both.fleet.tolist() == [0, 0, 1, 1, 1]
    for rows, world in ((slice(0, 2), a), (slice(2, 5), b)):
        alone = simulate(world, PIDController(), qp())
        ticks = alone.states.shape[0]
        np.testing.assert_array_equal(both.states[:ticks, rows], alone.states)
        np.testing.assert_array_equal(both.outcome[rows], alone.outcome)
        np.testing.assert_array_equal(both.end_tick[rows], alone.end_tick)
        np.testing.assert_array_equal(both.commands[: ticks - 1, rows], alone.commands)


def test_a_sweep_refuses_a_world_of_several_robots():
    from toolbox.sweep import RunSpec, sweep

    with pytest.raises(ValueError, match=r"specs\[1\]\.scenario 'swap' holds 4 robots"):
        sweep([RunSpec("open_field", "pid"), RunSpec("swap", "pid")])
    with pytest.raises(ValueError, match="'head_on' holds 2 robots"):
        sweep([RunSpec(head_on(), "pid")])


def test_a_run_file_of_several_robots_reruns_bit_for_bit(tmp_path, capsys):
    from toolbox.cli import main

    assert (
        main(["simulate", "--scenario", "swap", "--controller", "pid", "--out", str(tmp_path)]) == 0
    )
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == 1
    capsys.readouterr()
    assert main(["rerun", str(files[0])]) == 0
    assert "reproduced bit for bit" in capsys.readouterr().out


def test_a_file_of_too_many_robots_is_refused_before_its_tables_are_read(tmp_path):
    from toolbox.world import MAX_ROBOTS

    body = "[[robots]]\nstart = [1.0, 1.0, 0.0]\ngoal = [2.0, 2.0]\n" * MAX_ROBOTS
    with pytest.raises(ValueError, match=f"at most {MAX_ROBOTS - 1} further robots"):
        load_scenario(write_scenario(tmp_path, body))
    with pytest.raises(ValueError, match=f"at most {MAX_ROBOTS - 1} further robots"):
        Scenario(
            name="w",
            start=[0, 0, 0],
            goal=[1, 0],
            robots=[RobotTask([0, 1, 0], [1, 1])] * MAX_ROBOTS,
        )
