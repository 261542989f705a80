"""Obstacles, the collision test, scenarios and their files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.params import RobotParams
from toolbox.world import (
    Scenario,
    clearance,
    closed_gap_share,
    clutter,
    collides,
    load_scenario,
    load_scenarios,
    scenario_names,
    surface_bounds,
    validate_scenario,
)

SHIPPED = [
    "clutter",
    "goal_behind",
    "narrow_gap",
    "open_field",
    "single_obstacle",
    "slalom",
    "u_trap",
]


def test_clearance_and_collision_by_hand():
    obs = [[1.0, 0.0, 0.5], [0.0, 3.0, 1.0]]
    # Centre distances 1 and 3: gaps 1 - 0.5 - 0.2 = 0.3 and 3 - 1 - 0.2 = 1.8.
    np.testing.assert_allclose(clearance([[0.0, 0.0]], obs, 0.2), [0.3])
    assert clearance([[0.0, 0.0]], np.zeros((0, 3)), 0.2)[0] == math.inf
    # Touching is not a collision; any overlap is (binary-exact numbers: 0.75 - 0.5 - 0.25 = 0).
    assert not collides([[0.25, 0.0]], obs, 0.25)[0]
    assert collides([[0.25 + 1e-9, 0.0]], obs, 0.25)[0]
    # Per-robot radii and per-robot worlds with padding.
    np.testing.assert_allclose(clearance([[0.0, 0.0], [0.0, 0.0]], obs, [0.2, 0.1]), [0.3, 0.4])
    worlds = np.array([[[1.0, 0.0, 0.5], [0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 2.0, 0.5]]])
    np.testing.assert_allclose(clearance([[0.0, 0.0], [0.0, 0.0]], worlds, 0.2), [0.3, 1.3])


def test_surface_bounds_by_hand_and_padding_ignored():
    obs = [[2.0, 0.0, 0.5], [4.0, 1.0, 1.0], [100.0, 100.0, 0.0]]
    assert surface_bounds(obs) == (1.5, 5.0, -0.5, 2.0)
    with pytest.raises(ValueError, match="radius > 0"):
        surface_bounds(np.zeros((0, 3)))


def test_closed_gap_share_by_hand():
    def world(obstacles):
        return Scenario(name="w", start=[0.0, 0.0, 0.0], goal=[20.0, 0.0], obstacles=obstacles)

    # Surface gaps: 0.2 m between the first two, 1.5 m to the third; a lone circle elsewhere.
    three = world([[3.0, 0.0, 0.5], [4.2, 0.0, 0.5], [4.2, 2.5, 0.5]])
    lone = world([[10.0, 0.0, 1.0]])
    assert closed_gap_share([three, lone], 0.6) == pytest.approx(2 / 4)
    assert closed_gap_share([three, lone], 2.0) == pytest.approx(3 / 4)
    assert closed_gap_share([three], 0.1) == 0.0
    assert closed_gap_share([world(np.zeros((0, 3)))], 1.0) == 0.0
    with pytest.raises(ValueError, match="width"):
        closed_gap_share([three], -1.0)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_are_valid(name):
    assert name in scenario_names()
    s = load_scenario(name)
    assert s.name.startswith(name)
    assert s.start.shape == (3,) and s.goal is not None and s.goal.shape == (2,)
    assert s.t_max > 0
    assert clearance(s.start[None, :2], s.obstacles, RobotParams().robot_radius)[0] >= 0


def test_shipped_geometry_does_what_it_says():
    line = np.column_stack([np.linspace(0, 6, 601), np.zeros(601)])
    single = load_scenario("single_obstacle")
    assert collides(line, single.obstacles, 0.2).any()  # the obstacle is on the straight line
    behind = load_scenario("goal_behind")
    bearing = math.atan2(behind.goal[1] - behind.start[1], behind.goal[0] - behind.start[0])
    assert abs(bearing - behind.start[2]) > math.radians(150)
    trap = load_scenario("u_trap")
    line = np.column_stack([np.linspace(0, 6, 601), np.zeros(601)])
    assert collides(line, trap.obstacles, 0.2).any()
    gap = load_scenario("narrow_gap")
    assert not collides(
        np.column_stack([np.linspace(0, 6, 601), np.zeros(601)]), gap.obstacles, 0.2
    ).any()
    assert collides([[3.0, 0.2]], gap.obstacles, 0.2)[0]  # only 0.15 m to spare either side


def test_clutter_is_seeded_separated_and_clear_of_start_and_goal():
    a, b, c = clutter(11), clutter(11), clutter(12)
    np.testing.assert_array_equal(a.obstacles, b.obstacles)
    assert not np.array_equal(a.obstacles, c.obstacles)
    for seed in range(30):
        w = clutter(seed)
        obs = w.obstacles
        assert 0 < len(obs) <= 12
        # Pairwise surface gaps above the robot diameter: the free space is connected.
        d = np.hypot(obs[:, None, 0] - obs[None, :, 0], obs[:, None, 1] - obs[None, :, 1])
        gaps = d - obs[:, None, 2] - obs[None, :, 2]
        assert np.all(gaps[~np.eye(len(obs), dtype=bool)] >= 0.5)
        assert clearance(w.start[None, :2], obs, 0.2)[0] >= 0.6
        assert clearance(w.goal[None], obs, 0.2)[0] >= 0.6
    assert load_scenario("clutter", seed=5).name == "clutter-5"
    np.testing.assert_array_equal(load_scenario("clutter", seed=5).obstacles, clutter(5).obstacles)


def test_validation_refuses_start_or_goal_in_an_obstacle():
    s = Scenario(name="bad", start=[0, 0, 0], goal=[5, 0], obstacles=[[0.3, 0.0, 0.2]])
    with pytest.raises(
        ValueError,
        match=r"scenario 'bad': the robot disc .* at the start \(0, 0\) overlaps obstacle 0",
    ):
        validate_scenario(s)
    g = Scenario(name="g", start=[0, 0, 0], goal=[5, 0], obstacles=[[5.0, 0.1, 0.5]])
    with pytest.raises(ValueError, match=r"at the goal \(5, 0\) overlaps obstacle 0"):
        validate_scenario(g)
    assert validate_scenario(Scenario(name="ok", start=[0, 0, 0], goal=[5, 0])).name == "ok"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"start": [0, 0]}, r"start must be \[x, y, theta\]"),
        ({"start": [0, 0, math.nan]}, "start must be finite"),
        ({"obstacles": [[1, 1, 0]]}, "obstacle radii must be > 0"),
        ({"obstacles": [[1, 1]]}, r"obstacles must be a list of \[x, y, radius\]"),
        ({"goal": None}, "give exactly one of goal and path"),
        ({"path": [[0, 0], [1, 1]]}, "give exactly one of goal and path"),
        ({"t_max": 0.0}, r"t_max must be finite and > 0"),
        ({"t_max": math.inf}, r"t_max must be finite and > 0"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.5}, "seed must be an integer >= 0"),
        ({"lookahead": 0.0}, "lookahead must be finite and > 0"),
    ],
)
def test_bad_scenarios(kwargs, message):
    base = {"name": "s", "start": [0, 0, 0], "goal": [1, 0]}
    with pytest.raises(ValueError, match=message):
        Scenario(**(base | kwargs))


def test_path_scenario():
    s = Scenario(name="p", start=[0, 0, 0], path=[[0, 0], [1, 0], [2, 0]])
    assert s.final_point.tolist() == [2.0, 0.0]
    with pytest.raises(ValueError, match="path needs at least 2 waypoints"):
        Scenario(name="p", start=[0, 0, 0], path=[[0, 0]])


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_scenario_file_round_trip(tmp_path):
    p = write(
        tmp_path,
        'name = "mine"\nstart = [0, 0, 0]\ngoal = [3, 1]\n'
        "obstacles = [[1.5, 2, 0.3]]\nt_max = 12\n",
    )
    s = load_scenario(p)
    assert s.name == "mine" and s.t_max == 12 and s.obstacles.tolist() == [[1.5, 2.0, 0.3]]
    assert load_scenario(str(p), seed=4).seed == 4


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            'name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\nspeed = 3\n',
            r"unknown key 'speed'; allowed:",
        ),
        ('name = "x"\ngoal = [1, 0]\n', r"missing key 'start'"),
        (
            'name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\n[clutter]\nfoo = 1\n',
            r"unknown key 'clutter.foo'",
        ),
        (
            'name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\nt_max = "long"\n',
            r"t_max must be finite and > 0",
        ),
        (
            'name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\nobstacles = [[0.1, 0, 0.3]]\n',
            r"overlaps obstacle 0",
        ),
        ('name = "x"\nstart = [0, 0, 0\n', r"is not valid TOML"),
        ('name = "x"\nstart = ["a", 0, 0]\ngoal = [1, 0]\n', r"start must be \[x, y, theta\]"),
    ],
)
def test_bad_scenario_files(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        load_scenario(write(tmp_path, text))


def test_unknown_names_and_missing_files(tmp_path):
    with pytest.raises(
        ValueError, match=r"scenario must be one of clutter, .* or a \.toml file, got 'nowhere'"
    ):
        load_scenario("nowhere")
    with pytest.raises(ValueError, match=r"scenario file .* does not exist"):
        load_scenario(tmp_path / "missing.toml")


def test_clutter_refuses_unreachable_settings():
    with pytest.raises(ValueError, match="min_gap must exceed the robot diameter"):
        clutter(0, min_gap=0.3)
    with pytest.raises(ValueError, match="radius_min <= radius_max"):
        clutter(0, radius_min=0.5, radius_max=0.2)
    with pytest.raises(ValueError, match="n_obstacles must be an integer"):
        clutter(0, n_obstacles=-1)
    with pytest.raises(ValueError, match="area must be"):
        clutter(0, area=(1, 0, 0, 1))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"area": (1.0, math.inf, -2.5, 2.5)}, ValueError, r"clutter area must be finite"),
        ({"area": (1.0, math.nan, -2.5, 2.5)}, ValueError, r"clutter area must be finite"),
        ({"area": (1.0, 7.0)}, ValueError, r"clutter area must be .* got shape \(2,\)"),
        ({"area": "big"}, ValueError, r"clutter area must be \[x_min, x_max, y_min, y_max\]"),
        ({"n_obstacles": -3}, ValueError, r"n_obstacles must be an integer in \[0, 1000\]"),
        ({"n_obstacles": 10**9}, ValueError, r"n_obstacles must be .* got 1000000000"),
        ({"n_obstacles": 2.5}, TypeError, r"n_obstacles must be an integer .* got float 2.5"),
        ({"radius_max": math.inf}, ValueError, r"radius_max must be finite"),
        ({"radius_min": "small"}, TypeError, r"radius_min must be a number \[m\], got str"),
        ({"min_gap": math.nan}, ValueError, r"min_gap must be finite"),
        ({"keep_out": -0.1}, ValueError, r"keep_out must be >= 0"),
        ({"start": (0.0, 0.0)}, ValueError, r"clutter start must be \[x, y, theta\]"),
        ({"goal": (math.inf, 0.0)}, ValueError, r"clutter goal must be finite"),
    ],
)
def test_clutter_names_the_bad_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        clutter(0, **kwargs)


@pytest.mark.parametrize(
    ("seed", "error"), [(-1, ValueError), (1.5, TypeError), ("3", TypeError), (True, TypeError)]
)
def test_clutter_seed_must_be_a_non_negative_integer(seed, error):
    with pytest.raises(error, match="clutter seed must be an integer >= 0"):
        clutter(seed)


def test_clutter_accepts_numpy_integers_and_gives_the_same_world():
    np.testing.assert_array_equal(
        clutter(np.int64(4), n_obstacles=np.int64(12)).obstacles, clutter(4).obstacles
    )


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ("area = [1.0, inf, -2.5, 2.5]", r"clutter.toml: clutter area must be finite"),
        ("n_obstacles = -1", r"clutter.toml: clutter n_obstacles must be an integer in"),
        ('radius_min = "x"', r"clutter.toml: clutter radius_min must be a number"),
    ],
)
def test_bad_clutter_files_name_the_file(tmp_path, table, match):
    path = tmp_path / "clutter.toml"
    path.write_text(f'name = "c"\nstart = [0, 0, 0]\n[clutter]\n{table}\n')
    with pytest.raises(ValueError, match=match):
        load_scenario(path)


def test_a_folder_or_an_undecodable_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="cannot be read"):
        load_scenario(tmp_path)  # a folder that exists, no .toml suffix
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="cannot be read"):
        load_scenario(binary)


def test_load_scenarios_reads_once_and_equals_load_scenario():
    many = load_scenarios("clutter", [3, 8])
    for seed, world in zip((3, 8), many, strict=True):
        alone = load_scenario("clutter", seed=seed)
        assert world.name == alone.name
        np.testing.assert_array_equal(world.obstacles, alone.obstacles)


@pytest.mark.parametrize("name", SHIPPED)
def test_to_dict_rebuilds_the_scenario_bit_for_bit_through_json(name):
    import json

    s = load_scenario(name, seed=7)
    back = Scenario(**json.loads(json.dumps(s.to_dict())))
    for key, value in s.to_dict().items():
        got = getattr(back, key)
        if isinstance(got, np.ndarray):
            assert got.tobytes() == getattr(s, key).tobytes(), key
        else:
            assert got == value, key


def test_scenario_files_are_regular_bounded_and_shallow(tmp_path):
    import os

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="cannot be read: it is not a regular file"):
        load_scenario(fifo)  # refused from stat, never opened (opening would wait)
    big = tmp_path / "big.toml"
    with big.open("wb") as f:
        f.truncate(2**20 + 1)
    with pytest.raises(ValueError, match="more than the 1,048,576 a scenario file may hold"):
        load_scenario(big)
    deep = tmp_path / "deep.toml"
    deep.write_text('name = "d"\nstart = [0, 0, 0]\ngoal = [1, 0]\nx = ' + "[" * 5000 + "]" * 5000)
    with pytest.raises(ValueError, match="nested too deeply"):
        load_scenario(deep)


def test_a_scenario_holds_at_most_max_obstacles():
    from toolbox.world import MAX_OBSTACLES

    row = np.column_stack(
        [20.0 + 0.5 * np.arange(MAX_OBSTACLES + 1), np.full((MAX_OBSTACLES + 1, 2), [5.0, 0.1])]
    )
    assert len(Scenario(name="s", start=[0, 0, 0], goal=[1, 0], obstacles=row[:-1]).obstacles)
    with pytest.raises(
        ValueError, match="obstacles must hold at most 1000000 circles, got 1000001"
    ):
        Scenario(name="s", start=[0, 0, 0], goal=[1, 0], obstacles=row)
