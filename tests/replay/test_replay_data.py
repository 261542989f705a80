"""The replay builder: the embedded data is the run's, within its rounding; size; no network."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.avoidance.safety_filter import STATUSES
from toolbox.controllers import PIDController, make_controller
from toolbox.controllers.state_machine import Mode
from toolbox.params import PIDParams, SimParams
from toolbox.replay import (
    MAX_BYTES,
    decode_ranges,
    embedded_data,
    encode_ranges,
    frame_stride,
    replay_data,
    replay_html,
)
from toolbox.simulate import simulate
from toolbox.world import load_scenario

#: Embedded poses and speeds keep 4 decimals, scans and plans 3.
STATE_TOL, COARSE_TOL = 0.5e-4 + 1e-12, 0.5e-3 + 1e-12


def _state_rows(result, robot, ticks):
    end = int(result.end_tick[robot])
    return result.states[np.minimum(ticks, end), robot]


def test_embedded_data_round_trips_the_run(slalom_run):
    page = replay_html(slalom_run)
    data = embedded_data(page)
    assert data == json.loads(json.dumps(replay_data(slalom_run)))
    ticks = np.array(data["frame_ticks"])
    end = int(slalom_run.end_tick[0])
    # At most 25 frames a second at 50 Hz, from the first tick to the run's end.
    assert data["stride"] == 2 and ticks[0] == 0 and ticks[-1] == end
    assert np.all(np.diff(ticks) <= 2)
    (robot,) = data["robots"]
    assert len(robot["x"]) == len(ticks)  # the only robot: it ends with the replay
    rows = _state_rows(slalom_run, 0, ticks)
    for key, col in (("x", 0), ("y", 1), ("theta", 2), ("v", 3), ("omega", 4)):
        np.testing.assert_allclose(robot[key], rows[:, col], rtol=0, atol=STATE_TOL)
    assert robot["outcome"] == slalom_run.outcome[0]
    assert robot["end_tick"] == end
    # The final pose is exact: the page prints it at the end.
    assert robot["final_pose"] == slalom_run.states[end, 0, :3].tolist()
    k = np.clip(np.minimum(ticks, end - 1), 0, None)
    np.testing.assert_allclose(
        np.array(robot["target"]).T, slalom_run.targets[k, 0], rtol=0, atol=STATE_TOL
    )
    np.testing.assert_allclose(
        np.array(robot["command"]).T, slalom_run.commands[k, 0], rtol=0, atol=STATE_TOL
    )
    assert robot["goal"] == slalom_run.goals[0].tolist()
    world = data["world"]
    np.testing.assert_allclose(world["obstacles"], slalom_run.obstacles, atol=STATE_TOL)
    assert world["zones"] == {"r_det": 2.0, "r_warn": 0.7, "r_crit": 0.3}


def test_held_scans_are_the_scans_the_filter_was_handed(slalom_run):
    data = replay_data(slalom_run)
    scans = data["robots"][0]["scans"]
    ticks = data["frame_ticks"]
    end = int(slalom_run.end_tick[0])
    assert len(scans["frame_scan"]) == len(ticks)
    # Ten scans a second at SPEC's settings: the held scan changes every fifth tick.
    assert np.all(np.diff(scans["ticks"]) == 5)
    ranges = decode_ranges(scans["ranges"])
    assert ranges.shape == (len(scans["ticks"]), slalom_run.scans.shape[2])
    for f, tick in enumerate(ticks):
        s = scans["frame_scan"][f]
        if tick >= end:
            assert s == -1  # a run that ended draws no rays
            continue
        held = slalom_run.scan_at(tick, 0)
        np.testing.assert_allclose(ranges[s], held.ranges[0], rtol=0, atol=COARSE_TOL)
        np.testing.assert_allclose(scans["poses"][s], held.poses[0], rtol=0, atol=STATE_TOL)


def test_controller_and_filter_internals_are_embedded_without_wall_time():
    scenario = load_scenario("single_obstacle")
    sm = simulate(scenario, make_controller("sm"), make_filter("qp"))
    robot = replay_data(sm)["robots"][0]
    mode = robot["controller_memory"]["mode"]
    assert mode["kind"] == "enum" and mode["names"]["1"] == "TURN" and mode["names"]["0"] == "DRIVE"
    assert set(mode["values"]) <= {int(m) for m in Mode}
    status = robot["filter_memory"]["status"]
    assert [status["names"][str(i)] for i in range(len(STATUSES))] == list(STATUSES)
    assert {"n_active", "n_rows"} <= set(robot["filter_memory"])
    assert "solve_time" not in robot["filter_memory"]  # wall clock: never in a replay
    vfh = simulate(scenario, make_controller("pid"), make_filter("vfh"))
    data = replay_data(vfh)
    ticks = np.array(data["frame_ticks"])
    k = np.minimum(ticks, int(vfh.end_tick[0]) - 1)
    hist = np.array(data["robots"][0]["filter_vectors"]["histogram"])
    np.testing.assert_allclose(hist, vfh.filter_memory["histogram"][k, 0], atol=COARSE_TOL)
    gap = data["robots"][0]["filter_memory"]["gap_start"]["values"]
    assert gap == vfh.filter_memory["gap_start"][k, 0].tolist()
    mpc = simulate(load_scenario("open_field"), make_controller("mpc"))
    vectors = replay_data(mpc)["robots"][0]["controller_vectors"]
    assert np.array(vectors["plan_x"]).shape[1] == mpc.controller_memory["plan_x"].shape[2]
    assert "solve_time" not in replay_data(mpc)["robots"][0]["controller_memory"]


def test_a_batch_keeps_every_robot_and_its_own_end():
    gains = [PIDParams(kp_ang=k) for k in (1.0, 2.5, 6.0)]
    batch = simulate(load_scenario("single_obstacle"), PIDController(gains), make_filter("vfh"))
    data = replay_data(batch, labels=["slow", "mid", "fast"])
    assert [r["label"] for r in data["robots"]] == ["slow", "mid", "fast"]
    assert data["frame_ticks"][-1] == int(batch.end_tick.max())
    ticks = np.array(data["frame_ticks"])
    for i, robot in enumerate(data["robots"]):
        assert robot["outcome"] == batch.outcome[i]
        # A robot's frames stop at its first frame at or after its end: it stays there.
        end = int(batch.end_tick[i])
        own = ticks[: len(robot["x"])]
        assert own[-1] >= end and (own.size == 1 or own[-2] < end)
        assert (
            len(robot["target"][0]) == len(robot["filter_memory"]["active"]["values"]) == own.size
        )
        np.testing.assert_allclose(
            robot["x"], batch.states[np.minimum(own, end), i, 0], rtol=0, atol=STATE_TOL
        )
    assert len({len(r["x"]) for r in data["robots"]}) > 1  # they did end at different ticks
    assert [r["label"] for r in replay_data(batch)["robots"]] == [
        "pid/vfh #0",
        "pid/vfh #1",
        "pid/vfh #2",
    ]


def test_the_page_stays_below_its_size_limit_by_thinning_frames(slalom_run):
    full = replay_html(slalom_run)
    assert len(full.encode()) < MAX_BYTES
    # Half the page: its frames must give way (the viewer's code, about 36 kB with the
    # shared drawing and the worlds beyond circles, is the part that cannot).
    cap = len(full.encode()) // 2
    thin = replay_html(slalom_run, max_bytes=cap)
    assert len(thin.encode()) <= cap
    data = embedded_data(thin)
    assert data["stride"] >= 2
    assert data["frame_ticks"][-1] == int(slalom_run.end_tick[0])  # the end is always a frame
    with pytest.raises(ValueError, match="max_bytes"):
        replay_html(slalom_run, max_bytes=20_000)


def test_the_page_fetches_nothing(slalom_run):
    page = replay_html(slalom_run)
    assert "http://" not in page and "https://" not in page
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page)
    assert not re.search(r"<link\b|@import|url\(|@font-face|fetch\(|XMLHttpRequest", page)
    assert page.count("<script") == 2  # the data and the viewer, both inline


def test_a_title_cannot_break_out_of_its_elements(slalom_run):
    title = "</script><script src='x.js'></script>"
    page = replay_html(slalom_run, title=title)
    assert page.count("<script") == 2 and page.count("</script>") == 2
    assert embedded_data(page)["title"] == title


def test_the_same_run_gives_the_same_page(slalom_run):
    again = simulate(load_scenario("slalom"), make_controller("pid"), make_filter("qp"))
    assert replay_html(again) == replay_html(slalom_run)


def test_scan_ranges_encode_to_the_millimetre_and_keep_faults():
    ranges = np.array([[0.0, 0.1234, 9.9995, 10.0, np.nan, -1.0, np.inf]])
    back = decode_ranges(encode_ranges(ranges, 10.0))
    np.testing.assert_allclose(back[0, :4], [0.0, 0.123, 10.0, 10.0], atol=1e-12)
    assert np.isnan(back[0, 4:]).all()  # not a range: shown as no reading
    assert encode_ranges(ranges, 100.0)["scale"] == pytest.approx(0.01)


def test_frame_stride_keeps_at_most_max_rate():
    assert frame_stride(0.02, 25.0) == 2
    assert frame_stride(0.02, 7.0) == 8  # 6.25 frames/s, not 8.3
    assert frame_stride(0.05, 100.0) == 1


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"labels": ["one", "two"]}, "labels must be one string per robot"),
        ({"labels": "one"}, "labels must be one string per robot"),
        ({"max_rate": 0.0}, "max_rate must be finite and > 0"),
        ({"max_rate": float("nan")}, "max_rate must be finite and > 0"),
        ({"stride": 0}, "stride must be an integer >= 1"),
        ({"path": np.zeros((3, 3))}, "path must have shape"),
    ],
)
def test_bad_options_name_the_parameter(slalom_run, kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        replay_data(slalom_run, **kwargs)


def test_bad_runs_name_the_parameter(slalom_run):
    with pytest.raises(ValueError, match="runs must hold at least one"):
        replay_data([])
    with pytest.raises(ValueError, match="runs must be RunResult"):
        replay_data([slalom_run, "not a run"])
    other = simulate(load_scenario("single_obstacle"), make_controller("pid"))
    with pytest.raises(ValueError, match="runs must share one world"):
        replay_data([slalom_run, other])
    light = simulate(load_scenario("open_field"), make_controller("p"), sim=SimParams(log_every=5))
    with pytest.raises(ValueError, match="runs must have full logs"):
        replay_data(light)
    with pytest.raises(ValueError, match="runs must share one tick dt"):
        replay_data([slalom_run, dataclasses.replace(slalom_run, dt=0.01)])
    with pytest.raises(ValueError, match="max_bytes must be an integer >= 1"):
        replay_html(slalom_run, max_bytes=0)


def test_a_run_without_scans_has_no_rays():
    run = simulate(
        load_scenario("single_obstacle"), make_controller("p"), sim=SimParams(record_scans=False)
    )
    assert replay_data(run)["robots"][0]["scans"] is None


def test_a_world_of_circles_embeds_the_world_it_always_did(slalom_run):
    # No polygons, walls, map or movers: the world's keys are as before SPEC §9's worlds.
    assert set(replay_data(slalom_run)["world"]) == {"obstacles", "zones", "path", "bounds"}


def test_polygons_walls_maps_and_movers_are_embedded():
    import base64

    from toolbox.shapes import mover_circles

    office = simulate(load_scenario("office"), make_controller("pid"))
    data = replay_data(office)["world"]
    grid = load_scenario("office").grid
    cells = np.frombuffer(base64.b64decode(data["map"]["cells"]), dtype=np.uint8)
    assert (data["map"]["rows"], data["map"]["cols"]) == grid.shape
    np.testing.assert_array_equal(cells.reshape(grid.shape).astype(bool), grid.blocked)
    assert data["map"]["resolution"] == grid.resolution
    assert data["bounds"][:2] <= [-0.8 + 1e-9, -0.8 + 1e-9]  # the whole map, with its margin
    world = load_scenario("polygons")
    data = replay_data(simulate(world, make_controller("pid")))["world"]
    assert [np.array(p).tolist() for p in data["polygons"]] == [p.tolist() for p in world.polygons]
    world = load_scenario("corridor_crossing")
    run = simulate(world, make_controller("pid"))
    full = replay_data(run)
    data = full["world"]
    assert np.allclose(data["walls"], world.walls)
    # Each mover where its path puts it at each frame's time.
    for f in (0, len(full["frame_ticks"]) // 2, -1):
        t = full["frame_ticks"][f] * run.dt
        want = mover_circles(world.movers, t)
        got = [[m["x"][f], m["y"][f], m["radius"]] for m in data["movers"]]
        np.testing.assert_allclose(got, want, atol=1e-4)
