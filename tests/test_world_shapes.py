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
from toolbox.sensors import lidar_scan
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


def test_movers_follow_their_paths_by_hand():
    from toolbox.shapes import Mover

    # A 3-4-5 right triangle run as a loop: 12 m round; bounce runs 0 -> 7 m and back.
    tri = [[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]
    loop, bounce = Mover(0.2, tri, 2.0, "loop"), Mover(0.2, tri, 2.0, "bounce")
    np.testing.assert_allclose(loop.circle(0.0), [0.0, 0.0, 0.2])  # the first point at t = 0
    np.testing.assert_allclose(loop.circle(2.5), [3.0, 2.0, 0.2])  # 5 m: 2 m up the second
    np.testing.assert_allclose(loop.circle(4.5), [3.0 - 0.6 * 2.0, 4.0 - 0.8 * 2.0, 0.2])
    np.testing.assert_allclose(loop.circle(6.0 + 2.5), loop.circle(2.5))  # period 6 s
    np.testing.assert_allclose(bounce.circle(3.5), [3.0, 4.0, 0.2])  # the end at 7 m
    np.testing.assert_allclose(bounce.circle(5.0), [3.0, 1.0, 0.2])  # 3 m back down
    np.testing.assert_allclose(bounce.circle(7.0 + 0.5), [1.0, 0.0, 0.2])  # period 7 s
    for bad, match in (
        ({"radius": 0.0}, "radius must be finite and > 0"),
        ({"speed": -1.0}, "speed must be finite and >= 0"),
        ({"mode": "wrap"}, "mode must be 'loop' or 'bounce'"),
        ({"path": [[0.0, 0.0]]}, "at least 2 points"),
        ({"path": [[0.0, 0.0], [float("nan"), 1.0]]}, "finite"),
    ):
        kw = {"radius": 0.2, "path": tri, "speed": 1.0, "mode": "loop", **bad}
        with pytest.raises(ValueError, match=match):
            Mover(**kw)


def test_movers_in_a_file_are_seen_by_the_lidar_and_collided_with(tmp_path):
    # A mover crossing the robot's line at x = 3: from (3, -4) up to (3, 4) and back at
    # 1 m/s. At t = 4 s it is at (3, 0).
    path = write_scenario(
        tmp_path,
        "[[movers]]\nradius = 0.5\npath = [[3.0, -4.0], [3.0, 4.0]]\nspeed = 1.0\n"
        'mode = "bounce"\n',
    )
    world = load_scenario(path)
    assert len(world.movers) == 1 and world.movers[0].mode == "bounce"
    again = Scenario(**json.loads(json.dumps(world.to_dict())))
    np.testing.assert_array_equal(again.movers[0].path, world.movers[0].path)
    from toolbox.simulate.batch import _Movers

    movers = _Movers([world])
    np.testing.assert_allclose(movers.at(4.0)[0], [[3.0, 0.0, 0.5]])
    # The PID robot drives along y = 0 into the mover's path; it collides with it, and the
    # collision lies where the mover was at that tick.
    r = simulate(world, PIDController(), sim=SimParams(record_scans=True))
    end = int(r.end_tick[0])
    assert r.outcome.tolist() == ["collision"]
    centre = world.movers[0].circle(end * SimParams().dt)
    gap = math.hypot(*(r.states[end, 0, :2] - centre[:2])) - 0.5 - R
    assert gap < 0 and gap > -0.05
    assert min_clearance(r)[0] == pytest.approx(gap, abs=1e-12)
    # Each recorded scan saw the mover where it was at that scan's time.
    for k in (0, len(r.scan_ticks) // 2, len(r.scan_ticks) - 1):
        c = world.movers[0].circle(r.scan_ticks[k] * SimParams().dt)
        want = lidar_scan(r.scan_poses[k], [c]).ranges
        np.testing.assert_allclose(r.scans[k], want, rtol=0, atol=1e-12)
    assert (r.scans[-1, 0] < 10.0).sum() >= 3


def test_light_logs_count_shapes_and_movers_as_full_logs_do(tmp_path):
    from toolbox.shapes import Mover

    world = Scenario(
        name="mixed", start=[0.0, 0.0, 0.0], goal=[6.0, 0.0], t_max=20.0,
        walls=[[1.0, 0.6, 5.0, 0.6, 0.1]], polygons=[[[2.0, -1.5], [4.0, -1.5], [3.0, -0.7]]],
        movers=[Mover(0.3, [[5.0, -3.0], [5.0, 3.0]], 0.5, "bounce")],
    )  # fmt: skip
    full = simulate(world, PIDController())
    light = simulate(world, PIDController(), sim=SimParams(log_every=0, record_scans=False))
    assert full.outcome.tolist() == light.outcome.tolist()
    assert light.metrics is not None
    np.testing.assert_allclose(light.metrics["min_clearance_m"], min_clearance(full), atol=1e-12)
    with pytest.raises(ValueError, match="overlaps a mover at t = 0"):
        simulate(
            Scenario(**{**world.to_dict(), "movers": [Mover(0.3, [[0.1, 0], [1, 0]], 1, "loop")]}),
            PIDController(),
        )
