"""Animated runs: frames, panels, formats and the command line."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from toolbox.cli import main
from toolbox.controllers import PController, PIDController
from toolbox.params import PParams, SimParams
from toolbox.plotting.animation import MAX_PANELS, animate_run, frame_ticks, save_animation
from toolbox.simulate import simulate
from toolbox.trajectories import figure_eight
from toolbox.world import Scenario, load_scenario


@pytest.fixture(scope="module")
def short_run():
    # P with a fast gain reaches a goal 1 m away in about a second and a half.
    world = load_scenario("open_field")
    near = Scenario(name="near", start=world.start, goal=(1.0, 0.0), obstacles=world.obstacles)
    return simulate(near, PController(PParams(kp_lin=2.0)))


def test_frames_every_stride_ticks_and_the_last(short_run):
    k = short_run.commands.shape[0]
    ticks = frame_ticks(short_run, 5)
    assert ticks.tolist() == sorted(set(range(0, k + 1, 5)) | {k})
    with pytest.raises(ValueError, match="stride must be an integer >= 1"):
        frame_ticks(short_run, 0)


def test_a_gif_of_a_short_run_has_the_expected_frames(short_run, tmp_path):
    out = tmp_path / "run.gif"
    steps = []
    frames = save_animation(short_run, out, stride=5, progress=steps.append)
    expected = len(frame_ticks(short_run, 5))
    assert frames == expected and len(steps) == expected
    with Image.open(out) as gif:
        assert gif.n_frames == expected
        assert gif.size[0] >= 640  # readable by default (it was 259 px wide)
    assert not list(tmp_path.glob(".*partial*"))  # written beside and renamed into place


def test_a_batch_draws_one_panel_per_robot_up_to_nine():
    world = load_scenario("open_field")
    batch = simulate(world, PIDController(), n=3, sim=SimParams(record_scans=False))
    anim = animate_run(batch, stride=50)
    visible = [ax for ax in anim.figure.axes if ax.get_visible()]
    assert len(visible) == 3
    many = simulate(world, PIDController(), n=MAX_PANELS + 1, sim=SimParams(record_scans=False))
    assert len([a for a in animate_run(many, stride=50).figure.axes if a.get_visible()]) == 9
    with pytest.raises(ValueError, match="robots must name 1 to 9"):
        animate_run(many, robots=list(range(10)))
    with pytest.raises(ValueError, match=r"robots must be in \[0, 3\)"):
        animate_run(batch, robots=[3])


def test_a_path_run_draws_its_path_and_target(tmp_path):
    points, _ = figure_eight(n=60)
    path = np.concatenate([points, points[:1]])
    world = Scenario(name="eight", start=(0.0, 0.0, 0.46), path=path, t_max=3.0, lookahead=0.4)
    r = simulate(world, PIDController())
    anim = animate_run(r, path, stride=25)
    ax = anim.figure.axes[0]
    anim._func(anim.frame_count - 2)  # type: ignore[attr-defined]
    labels = [line.get_label() for line in ax.get_lines()]
    assert "path" in labels and "target" in labels
    target = next(line for line in ax.get_lines() if line.get_label() == "target")
    tick = int(frame_ticks(r, 25)[-2])
    np.testing.assert_allclose(np.ravel(target.get_data()), r.targets[tick, 0])


def test_bad_formats_are_refused(short_run, tmp_path):
    with pytest.raises(ValueError, match=r"must end in \.gif or \.mp4"):
        save_animation(short_run, tmp_path / "run.avi")


def test_the_command_line_writes_an_animation(tmp_path, capsys):
    out = tmp_path / "cli.gif"
    code = main(
        ["simulate", "--scenario", "open_field", "--controller", "p", "--animate", str(out)]
    )
    assert code == 0 and out.exists()
    assert f"wrote {out}" in capsys.readouterr().out
    assert (
        main(["simulate", "--scenario", "open_field", "--controller", "p", "--animate", "x.avi"])
        == 2
    )


def test_an_mp4_without_ffmpeg_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    import importlib

    from matplotlib.animation import writers

    sim_module = importlib.import_module("toolbox.simulate")

    def no_run(*args, **kwargs):
        raise AssertionError("the run started before the refusal")

    monkeypatch.setattr(writers, "is_available", lambda name: False)
    monkeypatch.setattr(sim_module, "simulate", no_run)
    argv = ["simulate", "--scenario", "open_field", "--controller", "p"]
    assert main([*argv, "--animate", str(tmp_path / "run.mp4")]) == 2
    assert "needs ffmpeg" in capsys.readouterr().err


def test_the_mpcs_plan_is_drawn():
    from toolbox.controllers import MPCController

    world = load_scenario("open_field")
    near = Scenario(name="near", start=world.start, goal=(1.0, 0.0), obstacles=world.obstacles)
    r = simulate(near, MPCController())
    anim = animate_run(r, stride=10)
    anim._func(1)  # type: ignore[attr-defined]
    plan = next(line for line in anim.figure.axes[0].get_lines() if line.get_label() == "plan")
    x, y = plan.get_data()
    np.testing.assert_array_equal(x, r.controller_memory["plan_x"][10, 0])
    np.testing.assert_array_equal(y, r.controller_memory["plan_y"][10, 0])
