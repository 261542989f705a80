"""The registry's MPC on a scenario with a path tracks the path, as ``MPCController(path=...)``.

The cross-track error is measured here, independently of the toolbox: by brute force, the
distance of each position to every chord of a dense sampling of the lemniscate of Gerono
``x = 2 sin t``, ``y = sin t cos t`` (SPEC (18)), not with
:func:`toolbox.trajectories.cross_track_error`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.controllers import MPCController, make_controller
from toolbox.simulate import simulate
from toolbox.world import load_scenario

#: Chords of the dense curve: 20,000 over a lap, 0.6 mm long, so a chord lies within
#: h² / (8 R) ≈ 1e-7 m of the curve (R ≥ 0.46 m), far below the errors compared.
CHORDS = 20_000


def _rms_to_curve(xy: np.ndarray) -> float:
    """RMS distance of positions ``(k, 2)`` to the figure-eight, by brute force [m]."""
    t = np.linspace(0.0, 2.0 * np.pi, CHORDS + 1)
    curve = np.stack([2.0 * np.sin(t), np.sin(t) * np.cos(t)], axis=1)
    a, ab = curve[:-1], np.diff(curve, axis=0)
    ab2 = np.sum(ab * ab, axis=1)
    out = np.empty(xy.shape[0])
    for i in range(0, xy.shape[0], 64):
        ap = xy[i : i + 64, None, :] - a[None]  # (chunk, chords, 2)
        u = np.clip(np.sum(ap * ab, axis=2) / ab2, 0.0, 1.0)
        foot = ap - u[:, :, None] * ab
        out[i : i + 64] = np.sqrt(np.min(np.sum(foot * foot, axis=2), axis=1))
    return float(np.sqrt(np.mean(out**2)))


def _lap() -> np.ndarray:
    """One lap of SPEC §6's 200 waypoints, closed at the start (computed here, not imported)."""
    t = 2.0 * np.pi * np.arange(200) / 200
    points = np.stack([2.0 * np.sin(t), np.sin(t) * np.cos(t)], axis=1)
    return np.concatenate([points, points[:1]])


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory):
    """A scenario file with the figure-eight's path, as a user writes one."""
    folder = tmp_path_factory.mktemp("eight")
    rows = ",\n".join(f"  [{float(x)!r}, {float(y)!r}]" for x, y in _lap())
    text = (
        'name = "eight"\n'
        f"start = [0.0, 0.0, {math.atan2(1.0, 2.0)!r}]\n"
        "t_max = 75.0\n"
        "lookahead = 0.4\n"
        f"path = [\n{rows},\n]\n"
    )
    path = folder / "eight.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _run_rms(r) -> float:
    return _rms_to_curve(r.states[: int(r.end_tick[0]) + 1, 0, :2])


@pytest.fixture(scope="module")
def references(scenario_file):
    """The report's MPC (given the path) and PID on the scenario: their runs and RMS."""
    world = load_scenario(str(scenario_file))
    given = simulate(world, MPCController(path=world.path))
    pid = simulate(world, make_controller("pid"))
    assert given.outcome[0] == "goal" and pid.outcome[0] == "goal"
    return {"given": given, "given_rms": _run_rms(given), "pid_rms": _run_rms(pid)}


def test_the_registrys_mpc_tracks_the_scenarios_path_closer_than_pid(scenario_file, references):
    world = load_scenario(str(scenario_file))
    r = simulate(world, make_controller("mpc"))
    rms = _run_rms(r)
    # Before the path was handed over the registry's MPC chased the look-ahead point:
    # 0.062 m on this lap against PID's 0.032 m. Tracking the path it is about 0.17 mm.
    assert r.outcome[0] == "goal"
    assert rms < references["pid_rms"] / 10
    assert rms == pytest.approx(references["given_rms"], rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(r.states, references["given"].states, rtol=0, atol=1e-9)


def test_arbiter_simulate_with_mpc_tracks_the_scenarios_path(
    scenario_file, references, tmp_path, capsys
):
    code = main(
        [
            "simulate",
            "--scenario",
            str(scenario_file),
            "--controller",
            "mpc",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert "eight mpc/none: goal" in capsys.readouterr().out
    run = np.load(tmp_path / "eight_mpc_none.npz")
    end = int(run["end_tick"][0])
    rms = _rms_to_curve(run["states"][: end + 1, 0, :2])
    assert rms < references["pid_rms"] / 10
    assert rms == pytest.approx(references["given_rms"], rel=1e-9, abs=1e-12)


def test_a_path_of_its_own_is_kept_and_a_goal_run_is_unchanged():
    line = np.array([[0.0, 0.0], [3.0, 0.0]])
    own = MPCController(path=line)
    assert own.with_path(np.array([[0.0, 0.0], [0.0, 3.0]])) is own
    bare = make_controller("mpc")
    handed = bare.with_path(line)
    assert bare.path is None and handed.path is not None and handed.path.total == 3.0
    assert handed.params == bare.params and handed.dt == bare.dt
    assert bare.with_path(line.copy()) is handed  # kept for the same path
    # Point-to-point runs get no path: the registry's MPC runs as before.
    world = load_scenario("open_field")
    a, b = simulate(world, make_controller("mpc")), simulate(world, MPCController())
    np.testing.assert_array_equal(a.states, b.states)
