"""A robot TOML (SPEC §10): RobotParams.from_toml reads it strictly, to_toml writes it exactly."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from toolbox.params import MAX_ROBOT_TOML_BYTES, RobotParams


def _positive() -> st.SearchStrategy[float]:
    return st.floats(min_value=1e-300, max_value=1e300, allow_nan=False, allow_infinity=False)


def _nonnegative() -> st.SearchStrategy[float]:
    return st.floats(min_value=0.0, max_value=1e300, allow_nan=False, allow_infinity=False)


robots = st.builds(
    RobotParams,
    k_act=_positive(),
    beta_lin=_nonnegative(),
    beta_ang=_nonnegative(),
    v_max=_positive(),
    omega_max=_positive(),
    wheel_base=_positive(),
    robot_radius=_positive(),
    goal_tolerance=_positive(),
)


@given(robots)
def test_round_trip_is_exact(tmp_path_factory: pytest.TempPathFactory, robot: RobotParams) -> None:
    path = tmp_path_factory.mktemp("robot") / "robot.toml"
    robot.to_toml(path)
    again = RobotParams.from_toml(path)
    assert again == robot
    # Bit for bit, field by field (== would let 0.0 equal -0.0).
    for name in ("k_act", "beta_lin", "beta_ang", "v_max", "omega_max", "wheel_base"):
        assert getattr(again, name).hex() == float(getattr(robot, name)).hex()


def test_written_file_is_plain_toml_of_every_field(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    RobotParams(k_act=2.0, wheel_base=0.1 + 0.2).to_toml(path)
    text = path.read_text(encoding="utf-8")
    assert "[robot]" in text
    assert re.search(r"^k_act = 2\.0\b", text, re.M)
    assert re.search(r"^wheel_base = 0\.30000000000000004\b", text, re.M)
    assert re.search(r"^goal_tolerance = 0\.05\b", text, re.M)
    assert not list(tmp_path.glob(".*"))  # no temporary file left beside it


def test_partial_table_takes_spec_defaults_and_integers_are_numbers(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    path.write_text("[robot]\nk_act = 2\nv_max = 0.5\n", encoding="utf-8")
    robot = RobotParams.from_toml(path)
    assert robot == RobotParams(k_act=2.0, v_max=0.5)
    assert isinstance(robot.k_act, float)
    assert robot.omega_max == 2.0 and robot.wheel_base == 0.30


def _error(tmp_path: Path, content: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError, match="robot file") as info:
        RobotParams.from_toml(path)
    message = str(info.value)
    assert str(path) in message  # every error names the file
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        ("[robot]\nk_act = 2.0\nspeed = 3.0\n", r"no field 'speed' \(= 3\.0\); allowed: k_act, "),
        ("k_act = 2.0\n", r"top-level key 'k_act'; .*only the table \[robot\]"),
        ("[robo]\nk_act = 2.0\n", r"top-level key 'robo'"),
        ("", r"has no \[robot\] table; a robot TOML holds \[robot\] with the fields k_act"),
        ("robot = 3\n", r"robot = 3, not a table"),
        ('[robot]\nk_act = "5"\n', r"\[robot\] k_act must be a number, got str '5'"),
        ("[robot]\nv_max = true\n", r"\[robot\] v_max must be a number, got bool True"),
        ("[robot]\nk_act = [1.0]\n", r"k_act must be a number, got list \[1\.0\]"),
        ("[robot]\nk_act = nan\n", r"\[robot\] RobotParams\.k_act must be finite and > 0, got nan"),
        ("[robot]\nomega_max = inf\n", r"RobotParams\.omega_max must be finite and > 0, got inf"),
        ("[robot]\nk_act = 1e400\n", r"RobotParams\.k_act must be finite and > 0, got inf"),
        ("[robot]\nv_max = 0.0\n", r"RobotParams\.v_max must be finite and > 0, got 0\.0"),
        ("[robot]\nbeta_lin = -0.1\n", r"RobotParams\.beta_lin must be finite and >= 0, got -0\.1"),
        ("[robot]\nk_act = 2.0\nk_act = 3.0\n", r"is not valid TOML"),
        ("[robot\nk_act = 2.0\n", r"is not valid TOML"),
    ],
)
def test_each_bad_file_is_one_clear_error(tmp_path: Path, content: str, pattern: str) -> None:
    assert re.search(pattern, _error(tmp_path, content)), _error(tmp_path, content)


def test_missing_folder_and_oversize_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"robot file '.*nothing\.toml' does not exist"):
        RobotParams.from_toml(tmp_path / "nothing.toml")
    with pytest.raises(ValueError, match=r"cannot be read: it is a folder"):
        RobotParams.from_toml(tmp_path)
    big = tmp_path / "big.toml"
    big.write_text("[robot]\n" + "#" * MAX_ROBOT_TOML_BYTES + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"more than the 65,536 a robot file may hold"):
        RobotParams.from_toml(big)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"[robot]\nk_act = 2.0 # \xff\n")
    with pytest.raises(ValueError, match=r"cannot be read"):
        RobotParams.from_toml(binary)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_being_opened(tmp_path: Path) -> None:
    fifo = tmp_path / "robot.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"not a regular file"):
        RobotParams.from_toml(fifo)


def test_to_toml_into_a_missing_folder_is_a_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"robot\.toml"):
        RobotParams().to_toml(tmp_path / "no" / "such" / "robot.toml")


def test_defaults_round_trip_to_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "r.toml"
    RobotParams().to_toml(path)
    assert RobotParams.from_toml(path) == RobotParams()
    assert math.isclose(RobotParams.from_toml(path).robot_radius, 0.2)
