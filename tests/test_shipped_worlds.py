"""The shipped scenarios of SPEC §9's worlds: ``office``, ``polygons``, ``corridor_crossing``,
``swap``: their files, their geometry measured, and a run of each with PID and ``qp``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from toolbox import PIDController, simulate
from toolbox.avoidance import make_filter
from toolbox.cli import main
from toolbox.params import RobotParams
from toolbox.scenarios import office_map
from toolbox.shapes import load_map
from toolbox.world import WORLDS_BEYOND_CIRCLES, load_scenario, scenario_names

FOLDER = Path(office_map.__file__).parent


def test_the_new_worlds_are_shipped_and_kept_out_of_the_circle_catalogue():
    assert set(WORLDS_BEYOND_CIRCLES) <= set(scenario_names())
    circles = scenario_names(circles_only=True)
    assert not set(WORLDS_BEYOND_CIRCLES) & set(circles)
    # The committed reports' catalogue is the worlds of circles it always was.
    assert circles == [
        "clutter", "goal_behind", "narrow_gap", "open_field", "single_obstacle", "slalom",
        "u_trap",
    ]  # fmt: skip


@pytest.mark.parametrize("name", WORLDS_BEYOND_CIRCLES)
def test_each_runs_to_its_end_with_pid_and_qp(name):
    world = load_scenario(name)  # loads and validates
    assert world.description
    r = simulate(world, PIDController(), make_filter("qp"))
    assert r.n == world.n_robots
    assert set(r.outcome.tolist()) <= {"goal", "collision", "stalled", "timeout"}
    assert np.all(np.isfinite(r.states)) and np.all(np.isfinite(r.commands))
    assert np.all(r.end_time <= world.t_max + 1e-9)


def test_the_office_map_is_what_its_plan_draws_and_has_doors_of_08_to_1_m():
    # The committed files are the module's output, byte for byte.
    assert (FOLDER / "office.pgm").read_bytes() == office_map.office_pgm()
    assert (FOLDER / "office.yaml").read_text(encoding="utf-8") == office_map.OFFICE_YAML
    grid = load_map(FOLDER / "office.yaml")
    assert grid.resolution == 0.05 and max(grid.shape) <= 400
    blocked = grid.blocked
    # Measured on the loaded map: the corridor is the rows free from wall to wall ...
    free_rows = np.flatnonzero(~blocked[:, 2:-2].any(axis=1))
    assert free_rows.size * grid.resolution == pytest.approx(1.40)
    assert np.all(np.diff(free_rows) == 1)
    # ... and the doors are the free runs of the walls either side of it.
    widths = []
    for row in (free_rows[0] - 1, free_rows[-1] + 1):
        line = np.concatenate([[True], blocked[row], [True]])
        edges = np.flatnonzero(np.diff(line.astype(int)))
        widths += list((edges[1::2] - edges[::2]) * grid.resolution)
    assert len(widths) == 5
    assert all(0.8 - 1e-9 <= w <= 1.0 + 1e-9 for w in widths), widths


def test_the_office_run_follows_its_path_through_the_doors():
    r = simulate(load_scenario("office"), PIDController(), make_filter("qp"))
    assert r.outcome.tolist() == ["goal"]
    # It passed the south door (x 1.5-2.4 m at y = 3.45 m) and the north one (x 9-10 m).
    xy = r.states[:, 0, :2]
    for y, (lo, hi) in ((3.45, (1.5, 2.4)), (4.95, (9.0, 10.0))):
        k = int(np.argmax(xy[:, 1] > y))
        assert lo + 0.2 < xy[k, 0] < hi - 0.2


def _convex(points):
    edges = np.diff(np.vstack([points, points[:1]]), axis=0)
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    return bool(np.all(cross > 0) or np.all(cross < 0))


def test_polygons_holds_non_convex_shapes_and_blocks_the_straight_line():
    world = load_scenario("polygons")
    assert len(world.polygons) == 3 and not any(_convex(p) for p in world.polygons)
    line = np.column_stack([np.linspace(0.0, 10.0, 201), np.zeros(201)])
    assert world.clearance(line, 0.0).min() < 0  # the straight line runs into the L
    assert simulate(world, PIDController()).outcome.tolist() == ["collision"]


def test_corridor_crossing_movers_cross_the_robots_way():
    world = load_scenario("corridor_crossing")
    assert len(world.movers) == 2
    for m in world.movers:
        ys = m.path[:, 1]
        assert ys.min() < -1.0 and ys.max() > 1.0  # across the whole corridor
        assert 0 < m.speed <= 0.5
    # Without a filter the robot meets a mover (a wall it never touches on its line).
    r = simulate(world, PIDController())
    assert r.outcome.tolist() == ["collision"]
    assert world.clearance(r.states[-1, :, :2], RobotParams().robot_radius)[0] > 0


def test_swap_robots_swap_places(capsys):
    world = load_scenario("swap")
    starts = np.array([s.start[:2] for s in world.robot_scenarios])
    goals = np.array([s.goal for s in world.robot_scenarios])
    assert world.n_robots == 4
    # Every goal is another robot's start, across the room.
    for g in goals:
        d = np.hypot(*(starts - g).T)
        assert d.min() < 1e-9
    assert np.allclose(np.hypot(*(goals - starts).T), 5.0)
    assert main(["simulate", "--scenario", "swap", "--controller", "pid"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(" pid/")[0] for line in lines] == [f"swap robot {i}" for i in range(4)]
    assert all(" collision at t = " in line for line in lines)
    assert math.isfinite(float(lines[0].split("path ")[1].split(" m")[0]))
