"""`arbiter simulate ... --html FILE`: one self-contained replay of the run."""

from __future__ import annotations

from toolbox.avoidance import make_filter
from toolbox.cli import main
from toolbox.controllers import make_controller
from toolbox.replay import embedded_data
from toolbox.simulate import simulate
from toolbox.world import load_scenario


def test_simulate_html_writes_the_runs_replay(tmp_path, capsys):
    target = tmp_path / "sub" / "run.html"
    argv = ["simulate", "--scenario", "u_trap", "--controller", "sm", "--filter", "vfh"]
    assert main([*argv, "--html", str(target)]) == 0
    assert f"wrote {target} (" in capsys.readouterr().out
    robot = embedded_data(target.read_text(encoding="utf-8"))["robots"][0]
    run = simulate(load_scenario("u_trap"), make_controller("sm"), make_filter("vfh"))
    assert robot["outcome"] == run.outcome[0]
    assert robot["final_pose"] == run.states[int(run.end_tick[0]), 0, :3].tolist()
    assert robot["scans"] is not None
    assert [p.name for p in target.parent.iterdir()] == ["run.html"]  # no temporary left


def test_simulate_html_refuses_another_suffix_before_the_run(tmp_path, capsys):
    argv = ["simulate", "--scenario", "open_field", "--controller", "p"]
    assert main([*argv, "--html", str(tmp_path / "run.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"arbiter simulate: error: --html must end in .html or .htm, got '{tmp_path / 'run.txt'}'"
    ]
    assert not list(tmp_path.iterdir())
