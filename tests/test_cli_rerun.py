"""`arbiter simulate --out` records the run; `arbiter rerun` rebuilds it bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.runfile import META_KEY, toolbox_version


def simulate_out(tmp_path, *extra):
    argv = ["simulate", "--scenario", "clutter", "--seed", "4", "--controller", "pid"]
    assert main([*argv, "--noise", "0.03", *extra, "--out", str(tmp_path)]) == 0
    (npz,) = tmp_path.glob("*.npz")
    return npz


def resave(path, edit):
    """Load a run file, let ``edit`` change its arrays, write it back."""
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    edit(arrays)
    np.savez_compressed(path, **arrays)


def test_the_file_records_scenario_seed_parameters_and_version(tmp_path, capsys):
    npz = simulate_out(tmp_path, "--filter", "vfh")
    with np.load(npz, allow_pickle=False) as f:  # a string array: no pickle needed
        meta = json.loads(str(f[META_KEY][()]))
    assert meta["toolbox_version"] == toolbox_version()
    assert meta["seed"] == 4 and meta["scenario"]["seed"] == 4
    assert meta["scenario"]["name"] == "clutter-4" and meta["scenario_source"] == "clutter"
    assert meta["controller"]["name"] == "pid" and meta["controller"]["params"][0]["kp_lin"] == 0.8
    assert meta["filter"]["name"] == "vfh" and meta["filter"]["params"]["n_bins"] == 36
    assert meta["lidar"]["noise_std"] == 0.03 and meta["sim"]["backend"] in ("c", "vm")
    assert set(meta["robot"]) >= {"k_act", "v_max", "robot_radius"}


@pytest.mark.parametrize("filter_name", ["vfh", "qp"])
def test_rerun_reproduces_a_saved_run_bit_for_bit(tmp_path, capsys, filter_name):
    npz = simulate_out(tmp_path, "--filter", filter_name)
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 0
    out, err = capsys.readouterr()
    assert f"{npz}: reproduced bit for bit (" in out
    assert err == ""
    if filter_name == "qp":  # the OSQP solve time is wall time
        assert "not compared, being wall time: filter_memory.solve_time" in out


def test_an_edited_array_is_reported_and_exits_1(tmp_path, capsys):
    npz = simulate_out(tmp_path)

    def nudge(arrays):
        arrays["states"][7, 0, 0] += 1e-12

    resave(npz, nudge)
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert (
        err.strip()
        == f"{npz}: 1 of {len(np.load(npz).files) - 1} arrays differ from the rerun: states"
    )


def test_a_dropped_array_is_reported(tmp_path, capsys):
    npz = simulate_out(tmp_path)
    resave(npz, lambda arrays: arrays.pop("commands"))
    assert main(["rerun", str(npz)]) == 1
    assert "commands (only in the rerun)" in capsys.readouterr().err


def test_another_version_is_a_warning_not_an_error(tmp_path, capsys):
    npz = simulate_out(tmp_path)

    def older(arrays):
        meta = json.loads(str(arrays[META_KEY][()]))
        meta["toolbox_version"] = "0.0.1"
        arrays[META_KEY] = np.array(json.dumps(meta))

    resave(npz, older)
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 0
    out, err = capsys.readouterr()
    assert "reproduced bit for bit" in out
    (line,) = err.strip().splitlines()
    assert line.startswith("arbiter rerun: warning: ") and "arbiter-toolbox 0.0.1" in line


def test_a_record_asking_for_a_huge_run_is_refused(tmp_path, capsys):
    npz = simulate_out(tmp_path)

    def huge(arrays):
        meta = json.loads(str(arrays[META_KEY][()]))
        meta["scenario"]["t_max"] = 1e12
        arrays[META_KEY] = np.array(json.dumps(meta))

    resave(npz, huge)
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "arbiter rerun: error: rerunning clutter-4 to t_max = 1e+12 s needs at most" in line


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda p: None, "does not exist"),
        (lambda p: p.write_text("not a zip"), "is not a run file (.npz)"),
        (lambda p: np.savez(p, x=np.zeros(2)), "holds no meta.json record"),
        (lambda p: np.savez(p, **{META_KEY: np.array("{oops")}), "record is not JSON"),
        (lambda p: np.savez(p, **{META_KEY: np.array('{"format": "x"}')}), "format"),
    ],
)
def test_bad_run_files_give_one_line_and_exit_2(tmp_path, capsys, make, fragment):
    path = tmp_path / "run.npz"
    make(path)
    code = main(["rerun", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and fragment in err[0], err
    assert err[0].startswith("arbiter rerun: error: ")


def test_rerun_in_a_fresh_process_reproduces_too(tmp_path, capsys):
    # No cached Functions or compiled code of this process: the record alone rebuilds it.
    npz = simulate_out(tmp_path, "--filter", "dwa")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-m", "toolbox.cli", "rerun", str(npz)],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    assert done.returncode == 0, done.stderr
    assert "reproduced bit for bit" in done.stdout


def _corrupt(path):
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = b"\x00" * 64  # inside a compressed member
    path.write_bytes(bytes(data))


def _edited_meta(value):
    def edit(arrays):
        meta = json.loads(str(arrays[META_KEY][()]))
        meta["controller"] = value
        arrays[META_KEY] = np.array(json.dumps(meta))

    return edit


@pytest.mark.parametrize(
    "spoil",
    [
        "corrupt",
        "empty",
        "npy",
        "controller is a number",
        "controller is a list",
        "deeply nested record",
    ],
)
def test_a_file_that_is_not_a_run_exits_2_with_one_line(tmp_path, capsys, spoil):
    # Each of these once gave a traceback (zlib.error, EOFError, TypeError, AttributeError,
    # RecursionError), which exits 1 like a real difference: a script could not tell them
    # apart. A file that cannot be read as a run is the user's input: exit 2, one line.
    npz = simulate_out(tmp_path)
    if spoil == "corrupt":
        _corrupt(npz)
    elif spoil == "empty":
        npz.write_bytes(b"")
    elif spoil == "npy":
        npz = tmp_path / "plain.npy"
        np.save(npz, np.zeros(3))
    elif spoil == "controller is a number":
        resave(npz, _edited_meta(7))
    elif spoil == "controller is a list":
        resave(npz, _edited_meta([1, 2]))
    else:

        def deep(arrays):
            arrays[META_KEY] = np.array("[" * 100_000 + "]" * 100_000)

        resave(npz, deep)
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("arbiter rerun: error: "), err


def test_an_internal_error_exits_3_with_one_line(monkeypatch, capsys):
    import toolbox.cli as cli

    def broken():
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "_cmd_scenarios", broken)
    assert main(["scenarios"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: ZeroDivisionError: a bug" in err[0]
