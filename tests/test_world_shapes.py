"""Scenarios with polygons, walls and maps (SPEC §9): their files, and runs in them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from toolbox import PIDController, simulate
from toolbox.avoidance import SafetyFilter
from toolbox.metrics import min_clearance
from toolbox.params import RobotParams, SimParams
from toolbox.world import Scenario, load_scenario, scenario_names

R = RobotParams().robot_radius

MAP_YAML = """image: room.pgm
resolution: 0.5
origin: [4.0, -2.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def write_scenario(tmp_path, body, name="s"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\nstart = [0.0, 0.0, 0.0]\ngoal = [8.0, 0.0]\n{body}')
    return path


def write_room(folder):
    # 8 rows × 4 columns at 0.5 m from (4, -2): the image's third column is black, so the
    # map's cells x in [5, 5.5], y in [-2, 2] are occupied; the rest is white.
    pixels = np.full((8, 4), 255, dtype=np.uint8)
    pixels[:, 2] = 0
    (folder / "room.pgm").write_bytes(b"P5\n4 8\n255\n" + pixels.tobytes())
    (folder / "room.yaml").write_text(MAP_YAML)


def test_a_scenario_file_with_polygons_walls_and_a_map(tmp_path):
    sub = tmp_path / "maps"
    sub.mkdir()
    write_room(sub)
    path = write_scenario(
        tmp_path,
        """
[[polygons]]
points = [[2.0, 1.0], [3.0, 1.0], [3.0, 3.0], [2.5, 2.0], [2.0, 3.0]]

[[walls]]
a = [0.0, -1.0]
b = [3.0, -1.0]
thickness = 0.2

[[walls]]
a = [-1.0, 2.0]
b = [-1.0, 3.0]

[map]
yaml = "maps/room.yaml"
""",
    )
    s = load_scenario(path)
    assert len(s.polygons) == 1 and s.polygons[0].shape == (5, 2)
    np.testing.assert_array_equal(s.walls, [[0, -1, 3, -1, 0.2], [-1, 2, -1, 3, 0]])
    assert s.grid is not None and s.grid.shape == (8, 4) and int(s.grid.cells.sum()) == 8
    # The robot at the start sees the wall 1 m to its right (less its half thickness) and
    # the map's occupied column straight ahead at x = 5.
    d = s.clearance([[0.0, 0.0], [4.9, 0.0], [5.2, 0.0]], 0.0)
    np.testing.assert_allclose(d, [0.9, 0.1, -0.2], atol=1e-12)
    # It rebuilds from its dict, and the dict survives JSON.
    again = Scenario(**json.loads(json.dumps(s.to_dict())))
    np.testing.assert_array_equal(again.grid.cells, s.grid.cells)
    np.testing.assert_array_equal(again.walls, s.walls)
    np.testing.assert_array_equal(again.polygons[0], s.polygons[0])


def test_circle_worlds_keep_their_dict():
    # No polygons, walls or map: the dict (a run file's scenario) is as it always was.
    for name in scenario_names():
        s = load_scenario(name)
        assert not s.has_shapes and s.shapes is None
        assert set(s.to_dict()) == {
            "name", "start", "obstacles", "goal", "path", "t_max", "seed", "lookahead",
            "description",
        }  # fmt: skip


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("[[polygons]]\npoints = [[0, 5], [1, 5]]\n", r"s\.toml: polygons\[0\]\.points .*3"),
        (
            "[[polygons]]\npoints = [[0, 5], [1, 6], [1, 5], [0, 6]]\n",
            r"s\.toml: polygons\[0\]\.points must not intersect itself",
        ),
        (
            "[[polygons]]\npoints = [[0, 5], [nan, 6], [1, 5]]\n",
            r"polygons\[0\]\.points\[1\] must be finite",
        ),
        ("[[polygons]]\npts = [[0, 5], [1, 6], [1, 5]]\n", r"unknown key 'polygons\[0\]\.pts'"),
        ("[[walls]]\na = [0, 5]\n", r"missing key 'walls\[0\]\.b'"),
        ("[[walls]]\na = [0, 5]\nb = [1, inf]\n", r"walls\[0\].*finite"),
        ("[[walls]]\na = [0, 5]\nb = [1, 5]\nthickness = -1\n", r"walls\[0\]\.thickness"),
        ('[map]\nyaml = "none.yaml"\n', r"s\.toml: map\.yaml: map file .*none\.yaml' does not"),
        ('[map]\nfile = "none.yaml"\n', r"unknown key 'map\.file'"),
        ("[[walls]]\na = [4, -1]\nb = [4, 1]\n", "the goal|the start|overlaps a polygon, wall"),
        ("[[walls]]\na = [-1, 0.1]\nb = [1, 0.1]\n", "at the start .* overlaps a polygon, wall"),
    ],
)
def test_bad_scenario_shapes_name_the_file_and_key(tmp_path, body, match):
    if "4, -1" in body:  # a wall across the goal
        body = body.replace("[4, -1]", "[8, -1]").replace("[4, 1]", "[8, 1]")
    with pytest.raises(ValueError, match=match):
        load_scenario(write_scenario(tmp_path, body))


def run_into_wall(avoidance=None, **kw):
    world = Scenario(
        name="wall", start=[0.0, 0.0, 0.0], goal=[6.0, 0.0], t_max=20.0,
        walls=[[3.0, -4.0, 3.0, 4.0, 0.2]], **kw,
    )  # fmt: skip
    return simulate(world, PIDController(), avoidance)


def test_a_robot_driving_into_a_wall_collides_where_its_disc_meets_the_face():
    r = run_into_wall()
    assert r.outcome.tolist() == ["collision"]
    x = r.states[: int(r.end_tick[0]) + 1, 0, 0]
    face = 3.0 - 0.1 - R  # the wall's face, less the disc's radius
    assert x[-1] > face and x[-2] <= face  # the first state past it ends the run
    assert x[-1] - x[-2] <= RobotParams().v_max * SimParams().dt + 1e-12
    assert min_clearance(r)[0] == pytest.approx(face - x[-1], abs=1e-12)
    # The LiDAR saw the wall ahead: the last scan's forward ray reads the face's distance.
    pose = r.final_scan.poses[0]
    assert r.final_scan.ranges[0, 36] == pytest.approx(
        (2.9 - pose[0]) / math.cos(pose[2]), abs=1e-9
    )


def test_under_qp_a_robot_with_a_wall_ahead_stops_short_of_it():
    r = run_into_wall(SafetyFilter())
    assert r.outcome[0] != "collision"
    x = r.states[: int(r.end_tick[0]) + 1, 0, 0]
    assert x.max() < 3.0 - 0.1 - R
    assert 0.0 <= min_clearance(r)[0] < 0.3  # it came close, and stopped


def test_a_robot_runs_into_the_occupied_cells_of_a_map(tmp_path):
    write_room(tmp_path)
    path = write_scenario(tmp_path, '[map]\nyaml = "room.yaml"\n', name="m")
    world = load_scenario(path)
    world = Scenario(**{**world.to_dict(), "goal": [3.0, 0.0], "t_max": 20.0})
    r = simulate(world, PIDController())
    assert r.outcome[0] == "goal"  # the map's free cells do not stop it
    far = Scenario(**{**world.to_dict(), "goal": [7.0, 0.0]})
    r = simulate(far, PIDController())
    assert r.outcome.tolist() == ["collision"]
    x = r.states[: int(r.end_tick[0]) + 1, 0, 0]
    assert x[-1] > 5.0 - R >= x[-2]
