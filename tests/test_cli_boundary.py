"""The `arbiter` command's boundary: one line and exit 2 for every user error, files
included; 130 on an interrupt; --version; atomic writes; runs refused by their estimate."""

from __future__ import annotations

import argparse
import errno
import importlib.metadata
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from toolbox.cli import _sweep_budget, main
from toolbox.sweep import RunSpec, estimate_sweep

ROOT = Path(__file__).resolve().parents[1]
QUICK = ["simulate", "--scenario", "open_field", "--controller", "p"]


def run(argv, capsys):
    """Exit code, stdout and the stderr lines of one in-process run of the command."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse exits from inside parse_args
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


def assert_one_error_line(code, err, fragment):
    assert code == 2, err
    assert len(err) == 1, err
    assert fragment in err[0], err
    assert err[0].startswith("arbiter") and ": error: " in err[0]
    assert "Traceback" not in err[0]


def scenario_file(tmp_path, text, name="world.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# ---- scenario files ----------------------------------------------------------------------


def test_a_missing_scenario_file(tmp_path, capsys):
    code, _, err = run([*QUICK[:1], "--scenario", str(tmp_path / "no.toml"), *QUICK[3:]], capsys)
    assert_one_error_line(code, err, "does not exist")


def test_an_invalid_toml_scenario_file(tmp_path, capsys):
    path = scenario_file(tmp_path, 'name = "x"\nstart = [0, 0\n')
    code, _, err = run(["simulate", "--scenario", path, "--controller", "p"], capsys)
    assert_one_error_line(code, err, "is not valid TOML")


def test_an_unreadable_scenario_file(tmp_path, capsys, monkeypatch):
    path = scenario_file(tmp_path, 'name = "x"\nstart = [0, 0, 0]\ngoal = [1, 0]\n')
    real = Path.read_text

    def denied(self, *args, **kwargs):
        # chmod cannot stop root from reading; the error the kernel gives anyone else.
        if str(self) == path:
            raise PermissionError(errno.EACCES, "Permission denied", path)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", denied)
    code, _, err = run(["simulate", "--scenario", path, "--controller", "p"], capsys)
    assert_one_error_line(code, err, "cannot be read: [Errno 13] Permission denied")


def test_a_folder_or_binary_file_as_the_scenario(tmp_path, capsys):
    code, _, err = run(["simulate", "--scenario", str(tmp_path), "--controller", "p"], capsys)
    assert_one_error_line(code, err, "cannot be read")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    code, _, err = run(["simulate", "--scenario", str(binary), "--controller", "p"], capsys)
    assert_one_error_line(code, err, "cannot be read")


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ("area = [1.0, inf, -2.5, 2.5]", "clutter area must be finite"),
        ("area = [1.0, nan, -2.5, 2.5]", "clutter area must be finite"),
        ("n_obstacles = -4", "clutter n_obstacles must be an integer in [0, 1000]"),
        ("n_obstacles = 100000000", "clutter n_obstacles must be an integer in [0, 1000]"),
        ('radius_max = "big"', "clutter radius_max must be a number [m], got str 'big'"),
    ],
)
def test_bad_clutter_settings(tmp_path, capsys, table, fragment):
    path = scenario_file(tmp_path, f'name = "c"\nstart = [0, 0, 0]\n[clutter]\n{table}\n')
    for argv in (
        ["simulate", "--scenario", path, "--controller", "p"],
        ["compare", "--scenario", path, "--seeds", "3", "--controllers", "p", "--filters", "none"],
    ):
        code, _, err = run(argv, capsys)
        assert_one_error_line(code, err, fragment)


# ---- outputs -----------------------------------------------------------------------------


def test_out_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("mine")
    code, _, err = run([*QUICK, "--out", str(target)], capsys)
    assert_one_error_line(code, err, "--out must be a folder, got the file")
    assert target.read_text() == "mine"


def test_out_below_a_file(tmp_path, capsys):
    (tmp_path / "taken").write_text("mine")
    code, _, err = run([*QUICK, "--out", str(tmp_path / "taken" / "runs")], capsys)
    assert_one_error_line(code, err, "is not a folder this user can write in: Not a directory")


def test_unwritable_out_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", denied)  # the probe of the folder
    code, out, err = run([*QUICK, "--out", str(tmp_path / "runs")], capsys)
    assert_one_error_line(code, err, "is not a folder this user can write in: Permission denied")
    assert out == ""  # refused before the run: no outcome line


def test_sweep_out_below_a_file_is_refused_before_the_sweep(tmp_path, capsys):
    (tmp_path / "taken").write_text("mine")
    argv = ["sweep", "--scenario", "open_field", "--out", str(tmp_path / "taken" / "s.csv")]
    code, out, err = run(argv, capsys)
    assert_one_error_line(code, err, "--out's folder")
    assert out == ""


def fill_then_fail(stream, *args, **kwargs):
    """A writer that gets half way and finds the disk full."""
    stream.write(b"PK\x03\x04 half a file")
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_leaves_no_partial_npz(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(np, "savez_compressed", fill_then_fail)
    code, _, err = run([*QUICK, "--out", str(tmp_path)], capsys)
    assert_one_error_line(code, err, "cannot write")
    assert "open_field_p_none.npz: No space left on device" in err[0]
    assert list(tmp_path.iterdir()) == []  # no .npz, no temporary, and the .png not begun


def test_a_full_disk_on_the_figure_keeps_the_complete_npz(tmp_path, capsys, monkeypatch):
    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, "savefig", lambda self, f, **kw: fill_then_fail(f))
    code, _, err = run([*QUICK, "--out", str(tmp_path)], capsys)
    assert_one_error_line(code, err, "open_field_p_none.png: No space left on device")
    assert [p.name for p in tmp_path.iterdir()] == ["open_field_p_none.npz"]
    assert "states" in np.load(tmp_path / "open_field_p_none.npz").files  # whole


def test_a_full_disk_on_the_sweep_csv_leaves_the_old_file(tmp_path, capsys, monkeypatch):
    out = tmp_path / "s.csv"
    out.write_text("the last sweep\n")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    code, _, err = run(["sweep", "--scenario", "open_field", "--out", str(out)], capsys)
    err = [line for line in err if not line.startswith("sweep (")]  # less the progress
    assert_one_error_line(code, err, "s.csv: No space left on device")
    assert out.read_text() == "the last sweep\n"
    assert [p.name for p in tmp_path.iterdir()] == ["s.csv"]


def test_written_files_get_the_usual_permissions(tmp_path, capsys):
    assert main([*QUICK, "--out", str(tmp_path)]) == 0
    umask = os.umask(0)
    os.umask(umask)
    for path in tmp_path.iterdir():  # not mkstemp's private 0600
        assert path.stat().st_mode & 0o777 == 0o666 & ~umask, path


# ---- estimates and limits ----------------------------------------------------------------


def test_a_huge_t_max_is_refused_with_the_estimate_at_once(tmp_path, capsys):
    path = scenario_file(tmp_path, 'name = "far"\nstart = [0, 0, 0]\ngoal = [1, 0]\nt_max = 1e12\n')
    t0 = time.perf_counter()
    code, out, err = run(["simulate", "--scenario", path, "--controller", "p"], capsys)
    assert time.perf_counter() - t0 < 2.0
    assert_one_error_line(code, err, "PiB of logs and about")
    assert "more than the memory limit" in err[0] and "--force" in err[0]
    assert out == ""


@pytest.mark.parametrize(
    "argv",
    [
        ["compare", "--seeds", "100000"],
        ["sweep", "--seeds", "100000", "--filters", "none,vfh,qp"],
        ["sweep", "--seeds", "1000", "--gain", "kp_lin=" + ",".join(["0.5"] * 1000)],
    ],
)
def test_huge_comparisons_and_sweeps_are_refused_within_a_second(argv, capsys):
    t0 = time.perf_counter()
    code, out, err = run(argv, capsys)
    # Before the worlds or the specs are made (a hundred thousand of either take a minute).
    assert time.perf_counter() - t0 < 1.5
    assert_one_error_line(code, err, "needs at most")
    assert "the time limit of about 2.0 h" in err[0] and out == ""


def test_the_limits_can_be_tightened_and_lifted(capsys):
    code, _, err = run([*QUICK, "--max-memory", "0.0001"], capsys)
    assert_one_error_line(code, err, "more than the memory limit of 104.9 KiB")
    code, _, err = run([*QUICK, "--max-time", "0.001"], capsys)
    assert_one_error_line(code, err, "more than the time limit of under 1 s")
    code, out, _ = run([*QUICK, "--max-memory", "0.0001", "--max-time", "0.001", "--force"], capsys)
    assert code == 0 and ": goal at t = " in out


@pytest.mark.parametrize("value", ["0", "-2", "nan", "many"])
def test_limits_must_be_positive_numbers(value, capsys):
    code, _, err = run([*QUICK, "--max-time", value], capsys)
    assert_one_error_line(code, err, f"argument --max-time: must be a number > 0, got {value!r}")


def test_the_sweep_estimate_from_counts_equals_the_one_from_specs():
    args = argparse.Namespace(scenario="clutter", batch_size=4, workers=2)
    specs = [
        RunSpec("clutter", c, gains={"kp_lin": k}, filter=f, seed=s)
        for c in ("pid", "p")
        for f in ("none", "vfh")
        for k in (0.4, 0.8)
        for s in range(5)
    ]
    from_counts = _sweep_budget(args, ["pid", "p"], ["none", "vfh"], 10, {})
    from_specs = estimate_sweep(specs, batch_size=4, workers=2)
    # The counts multiply a batch's time where the specs add it up: equal to round-off.
    assert from_counts.bytes == from_specs.bytes
    assert from_counts.robot_ticks == from_specs.robot_ticks
    assert from_counts.seconds == pytest.approx(from_specs.seconds, rel=1e-12)


def test_a_sweep_of_a_billion_runs_is_refused_from_its_counts(capsys):
    # The grid and the seeds are not made before the estimate refuses them.
    t0 = time.perf_counter()
    code, _, err = run(["sweep", "--seeds", "1000000000", "--gain", "kp_lin=0.3,0.5"], capsys)
    assert_one_error_line(code, err, "a sweep of 2,000,000,000 runs needs")
    assert time.perf_counter() - t0 < 5.0


def test_a_compare_of_a_billion_worlds_is_refused_from_its_count(capsys):
    t0 = time.perf_counter()
    code, _, err = run(["compare", "--seeds", "1000000000"], capsys)
    assert_one_error_line(code, err, "on 1000000000 world(s) needs")
    assert time.perf_counter() - t0 < 5.0


def test_a_fifo_as_the_scenario_is_refused_without_waiting(tmp_path, capsys):
    fifo = tmp_path / "world.toml"
    os.mkfifo(fifo)
    code, _, err = run(["simulate", "--scenario", str(fifo), "--controller", "p"], capsys)
    assert_one_error_line(code, err, "cannot be read: it is not a regular file")


def test_a_scenario_file_beyond_the_size_cap_is_refused_unread(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with big.open("wb") as f:  # sparse: 50 MB on paper, nothing on the disk
        f.truncate(50 * 10**6)
    code, _, err = run(["simulate", "--scenario", str(big), "--controller", "p"], capsys)
    assert_one_error_line(code, err, "is 50,000,000 bytes, more than the 1,048,576")


def test_long_paths_show_progress_off_a_terminal(capsys):
    argv = ["sweep", "--scenario", "clutter", "--seeds", "3", "--filters", "none,vfh"]
    code, _, err = run([*argv, "--batch-size", "2"], capsys)
    assert code == 0
    assert err[-1].startswith("sweep (6 runs): 6/6 (100 %)")
    code, _, err = run(
        ["compare", "--seeds", "3", "--controllers", "p", "--filters", "none"], capsys
    )
    assert code == 0 and err[-1].startswith("compare: 1/1 (100 %)")


# ---- version and interrupts --------------------------------------------------------------


def test_version(capsys):
    code, out, _ = run(["--version"], capsys)
    assert code == 0
    assert out.strip() == f"arbiter-toolbox {importlib.metadata.version('arbiter-toolbox')}"


def test_an_interrupt_prints_one_line_and_exits_130(tmp_path):
    # A run of minutes: a goal 5 km away, the VFH filter in the loop (about 30 s estimated,
    # so the command says it started with a note before it runs).
    path = scenario_file(
        tmp_path, 'name = "far"\nstart = [0, 0, 0]\ngoal = [5000, 0]\nt_max = 6000\n'
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argv = [sys.executable, "-m", "toolbox.cli", "simulate", "--scenario", path]
    # A suite started as a background job of a non-interactive shell (as CI may start it)
    # runs with SIGINT ignored, and an ignored signal stays ignored across exec: the command
    # would then rightly ignore Ctrl-C too. A Python handler is reset to the default on exec,
    # so with one installed while the child starts, the child starts as from a terminal.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(
            [*argv, "--controller", "pid", "--filter", "vfh"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        assert proc.stderr is not None
        note = proc.stderr.readline()  # the run has begun once the note is out
        assert "arbiter simulate: note: simulating far" in note, note
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.splitlines() == ["arbiter: interrupted"]
    assert out == ""
