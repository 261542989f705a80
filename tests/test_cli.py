"""The `arbiter` command: every controller on every shipped scenario, errors, outputs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.harness import Progress
from toolbox.simulate import simulate
from toolbox.world import load_scenario, scenario_names


@pytest.mark.parametrize("scenario", scenario_names(circles_only=True))
def test_simulate_every_controller_on_every_scenario(scenario, capsys):
    for ctrl in CONTROLLERS:
        assert main(["simulate", "--scenario", scenario, "--controller", ctrl]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(CONTROLLERS)
    for ctrl, line in zip(CONTROLLERS, lines, strict=True):
        # The line reports the outcome the library gives for the same run.
        alone = simulate(load_scenario(scenario), make_controller(ctrl))
        assert f" {alone.outcome[0]} at t = " in line
        assert "path" in line and "min clearance" in line


def test_open_field_reaches_the_goal_for_every_controller(capsys):
    for ctrl in CONTROLLERS:
        main(["simulate", "--scenario", "open_field", "--controller", ctrl])
    out = capsys.readouterr().out
    assert out.count(": goal at t = ") == len(CONTROLLERS)


def test_out_writes_arrays_and_a_figure(tmp_path, capsys):
    assert (
        main(
            ["simulate", "--scenario", "goal_behind", "--controller", "sm", "--out", str(tmp_path)]
        )
        == 0
    )
    npz = np.load(tmp_path / "goal_behind_sm_none.npz")
    assert npz["states"].shape[1:] == (1, 5)
    assert "controller_memory.mode" in npz.files
    assert (tmp_path / "goal_behind_sm_none.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["simulate", "--scenario", "nowhere", "--controller", "pid"], "scenario must be one of"),
        (["simulate", "--scenario", "open_field", "--controller", "lqr"], "invalid choice: 'lqr'"),
        (
            ["simulate", "--scenario", "open_field"],
            "the following arguments are required: --controller",
        ),
        (
            ["simulate", "--scenario", "open_field", "--controller", "p", "--noise", "-1"],
            "noise_std must be finite and >= 0",
        ),
        (["report", "nothing"], "report must be one of"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(argv, fragment, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert "Traceback" not in err[0]


def test_sweep_prints_outcome_counts_and_writes_one_csv_row_per_run(tmp_path, capsys):
    out = tmp_path / "deep" / "sweep.csv"
    argv = ["sweep", "--scenario", "clutter", "--seeds", "2", "--filters", "none,vfh"]
    argv += ["--gain", "kp_lin=0.3,0.6", "--gain", "kp_ang=1,2", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "16 runs in" in text
    # One summary line per controller, filter and grid point (4 points x 2 filters), each
    # counting its 2 seeds: the counts are not summed over the gains.
    lines = [ln.split() for ln in text.splitlines() if ln.startswith("pid ")]
    assert len(lines) == 8
    assert {(ln[1], ln[2], ln[3]) for ln in lines} == {
        (f, f"kp_lin={a}", f"kp_ang={b}")
        for f in ("none", "vfh")
        for a in (0.3, 0.6)
        for b in (1, 2)
    }
    assert all(sum(int(v) for v in ln[4:]) == 2 for ln in lines)
    # Tidy data: one column per swept gain, seed, controller and filter.
    import csv

    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert len(rows) == 16
    assert list(rows[0])[:7] == [
        "run",
        "scenario",
        "controller",
        "filter",
        "seed",
        "kp_lin",
        "kp_ang",
    ]
    assert "outcome" in rows[0] and "time_to_goal_s" in rows[0]
    first = rows[0]
    assert first["run"] == "clutter#0 pid(kp_lin=0.3, kp_ang=1.0) none"
    assert (first["scenario"], first["controller"], first["filter"], first["seed"]) == (
        "clutter",
        "pid",
        "none",
        "0",
    )
    assert float(first["kp_lin"]) == 0.3 and float(first["kp_ang"]) == 1.0
    assert not list(out.parent.glob(".*.tmp"))  # written atomically, nothing left beside it


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--gain", "kp=1"], "RunSpec.gains has no field 'kp'"),
        (["--gain", "kp_lin"], "--gain must look like NAME=V1,V2,..., got 'kp_lin'"),
        (["--gain", "kp_lin=9"], "PIDParams.kp_lin must be in [0.1, 5.0], got 9.0"),
        (["--filters", "bug"], "--filters must be a comma-separated list of"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--workers", "0"], "argument --workers: must be an integer >= 1, got '0'"),
        (["--batch-size", "x"], "argument --batch-size: must be an integer >= 1, got 'x'"),
    ],
)
def test_bad_sweep_arguments_give_one_line_and_exit_2(extra, fragment, capsys):
    try:
        code = main(["sweep", "--scenario", "open_field", *extra])
    except SystemExit as stop:  # argparse's own checks of an option's type
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_sweep_out_must_not_be_a_folder(tmp_path, capsys):
    assert main(["sweep", "--scenario", "open_field", "--out", str(tmp_path)]) == 2
    assert "--out must be a file path" in capsys.readouterr().err


def test_bad_scenario_file_gives_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\nwind = 3\n')
    assert main(["simulate", "--scenario", str(bad), "--controller", "p"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'wind'" in err[0]


def test_help_explains_every_subcommand():
    for argv in (
        ["--help"],
        ["simulate", "--help"],
        ["report", "--help"],
        ["sweep", "--help"],
        ["rerun", "--help"],
        ["report", "simulation", "--help"],
    ):
        out = subprocess.run(
            [sys.executable, "-m", "toolbox.cli", *argv],
            capture_output=True,
            text=True,
            check=False,
        )
        assert out.returncode == 0, out.stderr
        assert "usage:" in out.stdout
    sim_help = subprocess.run(
        [sys.executable, "-m", "toolbox.cli", "simulate", "--help"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    for option in ("--scenario", "--controller", "--filter", "--seed", "--noise", "--out"):
        assert option in sim_help


def test_scenarios_lists_the_shipped_worlds(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in scenario_names():
        assert name in out


class FakeTTY:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_bar_on_a_terminal():
    tty = FakeTTY(True)
    bar = Progress(2, "sweep", stream=tty)
    bar()
    bar()
    assert "sweep [" in tty.text and "2/2" in tty.text and tty.text.endswith("\n")
    assert tty.text.count("\n") == 1  # redrawn in place with \r, one line in the end


def test_progress_off_a_terminal_writes_plain_lines_at_tenths_and_the_end():
    log = FakeTTY(False)
    bar = Progress(100, "sweep", stream=log, interval=1e9)
    for _ in range(100):
        bar()
    lines = log.text.splitlines()
    assert "\r" not in log.text and "[" not in log.text
    # The first step, each tenth (10 %, 20 %, ..., 100 %): 11 lines, not 100.
    assert len(lines) == 11, lines
    assert lines[0].startswith("sweep: 1/100 (1 %), ") and "s elapsed, about" in lines[0]
    assert lines[-1].startswith("sweep: 100/100 (100 %)")


def test_progress_off_a_terminal_writes_a_line_every_interval():
    log = FakeTTY(False)
    bar = Progress(1000, "slow", stream=log, interval=0.0)  # every step is past the interval
    for _ in range(5):
        bar()
    assert len(log.text.splitlines()) == 5


def test_progress_can_be_silenced():
    log = FakeTTY(False)
    bar = Progress(3, "sweep", stream=log, enabled=False)
    for _ in range(3):
        bar()
    assert log.text == ""


def test_imports_run_one_way():
    # toolbox.cli -> analysis -> toolbox: the library never imports a driver, and no driver
    # imports the command line.
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def imported(path):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                yield node.module
            elif isinstance(node, ast.Import):
                yield from (a.name for a in node.names)

    for path in (root / "toolbox").rglob("*.py"):
        if path.name == "cli.py":
            continue
        bad = [m for m in imported(path) if m.split(".")[0] == "analysis"]
        assert not bad, (path, bad)
    for path in (root / "analysis").rglob("*.py"):
        assert "toolbox.cli" not in set(imported(path)), path


@pytest.mark.parametrize("name", ["figure-eight", "figure_eight"])
def test_a_report_is_named_as_listed_or_as_its_folder(name, capsys):
    # reports/figure_eight/ is the folder of the report `arbiter report all` lists as
    # figure-eight: both names reach its driver (its --help names it).
    with pytest.raises(SystemExit) as exc:
        main(["report", name, "--help"])
    assert exc.value.code == 0
    assert "figure-eight" in capsys.readouterr().out
    assert main(["report", "figure_eights"]) == 2


_CTRL_C_AS_THE_CLI_LOADS = """
import importlib.abc, os, signal, sys

# As from a terminal: a suite started in the background of a non-interactive shell runs with
# SIGINT ignored, and the child would inherit that.
signal.signal(signal.SIGINT, signal.default_int_handler)

class CtrlC(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "toolbox.cli":  # Ctrl-C while the command line loads
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, CtrlC())
from toolbox._entry import main
sys.exit(main())
"""


def test_ctrl_c_while_the_command_line_loads_exits_130_in_one_line():
    # The console script's entry (pyproject: toolbox._entry:main) catches an interrupt that
    # lands while toolbox.cli and its imports load; the command's own handler is not yet in
    # place then, and toolbox.cli:main as the entry printed a KeyboardInterrupt traceback.
    run = subprocess.run(
        [sys.executable, "-c", _CTRL_C_AS_THE_CLI_LOADS, "scenarios"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert run.returncode == 130, run.stderr
    assert run.stderr == "arbiter: interrupted\n"


def test_the_console_script_is_the_entry_that_catches_it():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    assert 'arbiter = "toolbox._entry:main"' in text


def test_import_toolbox_imports_none_of_the_heavy_libraries():
    code = (
        "import sys, toolbox; "
        "print(sorted(m for m in ('numpy', 'casadi', 'osqp', 'numba', 'control', "
        "'matplotlib', 'dask') if m in sys.modules))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"
