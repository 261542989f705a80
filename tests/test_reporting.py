"""Report folders are written atomically; numbers.json, the manifest and the check."""

from __future__ import annotations

import ctypes
import errno
import json
import math
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from toolbox import reporting
from toolbox.reporting import (
    Report,
    Tolerance,
    compare_numbers,
    compare_text,
    flatten,
    load_numbers,
    to_json,
    write_report,
)


def small_report(name="demo", value=1.0):
    fig = Figure()
    fig.add_subplot().plot([0, 1], [0, value])
    return Report(
        name=name,
        text="# demo\n",
        numbers={"a": {"b": value}, "margin": math.inf},
        figures={"line": fig},
    )


def test_write_report_creates_the_folder(tmp_path):
    path = write_report(small_report(), tmp_path)
    assert sorted(p.name for p in path.iterdir()) == [
        "fig_line.png",
        "index.html",
        "manifest.json",
        "numbers.json",
        "report.md",
    ]
    numbers = json.loads((path / "numbers.json").read_text())
    assert numbers == {"a": {"b": 1.0}, "margin": "inf"}
    manifest = json.loads((path / "manifest.json").read_text())
    assert {"python", "versions", "git_revision", "parameters", "seconds"} <= set(manifest)
    assert "casadi" in manifest["versions"]
    from toolbox.codegen import find_compiler

    assert manifest["casadi_backend"].startswith("vm" if find_compiler() is None else "c (")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_unchanged_report_regenerates_identical_files(tmp_path):
    a = write_report(small_report(), tmp_path / "one")
    b = write_report(small_report(), tmp_path / "two")
    for name in ("fig_line.png", "numbers.json", "report.md"):
        assert (a / name).read_bytes() == (b / name).read_bytes()


class Broken:
    def savefig(self, *args, **kwargs):
        raise RuntimeError("disk full")


def test_failed_write_keeps_the_previous_report(tmp_path):
    write_report(small_report(value=1.0), tmp_path)
    bad = small_report(value=2.0)
    bad.figures["broken"] = Broken()
    with pytest.raises(RuntimeError, match="disk full"):
        write_report(bad, tmp_path)
    assert json.loads((tmp_path / "demo" / "numbers.json").read_text())["a"]["b"] == 1.0
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]  # no temporary folders left


def test_replacing_a_report(tmp_path):
    write_report(small_report(value=1.0), tmp_path)
    write_report(small_report(value=3.0), tmp_path)
    assert load_numbers(tmp_path / "demo" / "numbers.json")["a"]["b"] == 3.0
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


def test_json_refuses_nan_and_writes_inf_as_a_string():
    assert json.loads(to_json({"x": np.float64(-np.inf), "y": np.arange(2)})) == {
        "x": "-inf",
        "y": [0, 1],
    }
    with pytest.raises(ValueError, match="must not hold NaN"):
        to_json({"x": math.nan})
    with pytest.raises(ValueError, match="cannot write"):
        to_json({"x": object()})


def test_flatten():
    assert flatten({"a": {"b": [1, {"c": 2}]}, "d": []}) == {"a.b[0]": 1, "a.b[1].c": 2, "d": []}


def test_compare_numbers():
    old = {"a": {"x": 1.0, "y": 2.0, "s": "goal", "m": "inf"}, "gone": 1}
    new = {"a": {"x": 1.0 + 1e-7, "y": 2.5, "s": "collision", "m": 3.0}, "extra": 2}
    problems = compare_numbers(new, old, {"a.x": Tolerance(rtol=1e-6), "a.*": Tolerance(atol=0.1)})
    text = "\n".join(problems)
    assert "a.x" not in text
    assert "a.y: 2.5 differs from committed 2.0 by 0.5, allowed 0.1" in text
    assert "a.s: 'collision' differs from committed 'goal'" in text
    assert "a.m: 3.0 differs from committed 'inf'" in text
    assert "gone: missing from the regenerated numbers" in text
    assert "extra: new, not in the committed numbers" in text
    assert compare_numbers(old, old, {}) == []


def test_load_numbers_errors(tmp_path):
    with pytest.raises(ValueError, match="no committed numbers"):
        load_numbers(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="is not valid JSON"):
        load_numbers(bad)


# ------------------------------------------------------------------- atomic replacement

ROOT = Path(__file__).resolve().parents[1]


def snapshot(folder):
    """Every file of a folder: relative path -> (bytes, mode); and the folder's mode."""
    files = {
        p.relative_to(folder).as_posix(): (p.read_bytes(), stat.S_IMODE(p.stat().st_mode))
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }
    return stat.S_IMODE(folder.stat().st_mode), files


def hidden(root):
    return sorted(p.name for p in root.iterdir() if p.name.startswith("."))


def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


#: A writer of reports/demo that stops (sleeps) at one moment of write_report, after writing
#: a marker file naming the temporary folder, so that the test can kill it right there.
KILLED_WRITER = r"""
import shutil, sys, time
from pathlib import Path
from toolbox import reporting
from toolbox.reporting import Report, write_report

root, marker, moment = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]


def stop(what):
    marker.write_text(str(what))
    time.sleep(120)


class SlowFigure:
    def savefig(self, path, **kwargs):
        stop(Path(path).parent)  # while the temporary folder is half written


if moment == "between-renames":  # the fallback: old folder moved aside, new not yet in place
    reporting._exchange = lambda a, b: False
    rename = Path.rename

    def slow_rename(self, target):
        out = rename(self, target)
        if Path(target).parent.name.startswith(".old-"):
            stop(target)
        return out

    Path.rename = slow_rename
if moment == "after-exchange":  # swapped: the old report waits in the temporary folder
    reporting.shutil.rmtree = lambda path, **kwargs: stop(path)

figures = {"slow": SlowFigure()} if moment == "writing" else {}
write_report(Report(name="demo", text="# new\n", numbers={"a": 2.0}, figures=figures), root)
"""


@pytest.mark.parametrize("moment", ["writing", "between-renames", "after-exchange"])
def test_a_killed_run_leaves_the_report_and_the_next_run_cleans_up(tmp_path, moment):
    if moment == "after-exchange" and reporting._renameat2() is None:
        pytest.skip("no renameat2 on this system")
    committed = write_report(small_report(value=1.0), tmp_path)
    before = snapshot(committed)
    marker = tmp_path.parent / f"{tmp_path.name}-marker"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(tmp_path), str(marker), moment], env=env
    )
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert proc.poll() is None, "the writer ended before the moment to kill it"
            assert time.monotonic() < deadline, "the writer never reached the moment"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    left = hidden(tmp_path)
    assert left, "the killed writer left nothing: the test did not kill it part-way"
    assert all(name.endswith(f"-{proc.pid}-" + name.rsplit("-", 1)[1]) for name in left), left
    if moment == "writing":
        assert snapshot(committed) == before  # byte for byte, modes too
    elif moment == "between-renames":
        assert not committed.exists()  # the fallback's window: the next run puts it back
    else:
        assert json.loads((committed / "numbers.json").read_text()) == {"a": 2.0}

    write_report(small_report(name="other"), tmp_path)  # any report's next run cleans up
    assert hidden(tmp_path) == []
    if moment == "after-exchange":
        assert json.loads((committed / "numbers.json").read_text()) == {"a": 2.0}
    else:
        assert snapshot(committed) == before


def test_leftovers_of_live_writers_and_other_hosts_are_kept(tmp_path):
    host = reporting._HOST
    other = "0123abcd" if host != "0123abcd" else "fedc9876"
    live = tmp_path / f".tmp-demo-{host}-{os.getpid()}-deadbeef"
    foreign = tmp_path / f".tmp-demo-{other}-{dead_pid()}-deadbeef"
    dead = tmp_path / f".old-figure-eight-{host}-{dead_pid()}-0badf00d"
    legacy = tmp_path / ".tmp-demo-k2j3h4g5"  # not a name this writer makes: not touched
    for folder in (live, foreign, dead, legacy):
        folder.mkdir()
        (folder / "report.md").write_text("x")
    write_report(small_report(), tmp_path)
    assert sorted(hidden(tmp_path)) == sorted([live.name, foreign.name, legacy.name])
    # A dead writer's .old folder whose report is missing puts the report back.
    restore = tmp_path / f".old-lost-{host}-{dead_pid()}-0badf00d"
    (restore / "lost").mkdir(parents=True)
    (restore / "lost" / "report.md").write_text("the previous report")
    assert reporting.remove_leftovers(tmp_path) == [restore]
    assert (tmp_path / "lost" / "report.md").read_text() == "the previous report"


@pytest.mark.skipif(reporting._renameat2() is None, reason="no renameat2 on this system")
def test_exchange_swaps_two_folders(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "f").write_text("in a")
    (b / "g").write_text("in b")
    assert reporting._exchange(a, b)
    assert [p.name for p in a.iterdir()] == ["g"] and [p.name for p in b.iterdir()] == ["f"]
    with pytest.raises(OSError, match="No such file"):
        reporting._exchange(a, tmp_path / "missing")


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or os.uname().machine not in reporting._SYS_RENAMEAT2,
    reason="renameat2's system-call number is known only for Linux on x86_64 and aarch64",
)
def test_exchange_by_system_call_number(tmp_path):
    swap = reporting._renameat2_syscall(ctypes.CDLL(None, use_errno=True))
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "f").write_text("in a")
    assert swap(-100, bytes(a), -100, bytes(b), 2) == 0
    assert (b / "f").read_text() == "in a" and not (a / "f").exists()


def unsupported(*args):
    ctypes.set_errno(errno.EINVAL)  # what a file system without RENAME_EXCHANGE answers
    return -1


@pytest.mark.parametrize("exchange", ["renameat2", "unsupported", "absent"])
def test_replacing_keeps_the_folder_mode_and_leaves_nothing(tmp_path, monkeypatch, exchange):
    if exchange == "renameat2" and reporting._renameat2() is None:
        pytest.skip("no renameat2 on this system")
    if exchange == "unsupported":
        monkeypatch.setattr(reporting, "_renameat2", lambda: unsupported)
    if exchange == "absent":
        monkeypatch.setattr(reporting, "_renameat2", lambda: None)
    old_umask = os.umask(0o027)
    try:
        path = write_report(small_report(value=1.0), tmp_path)
        mode, files = snapshot(path)
        assert mode == 0o750  # 0o777 & ~umask for a new folder, not mkdtemp's 0o700
        assert {m for _, m in files.values()} == {0o640}
        path.chmod(0o705)
        write_report(small_report(value=3.0), tmp_path)
        mode, files = snapshot(path)
        assert mode == 0o705  # the mode of the folder it replaced
        assert {m for _, m in files.values()} == {0o640}
    finally:
        os.umask(old_umask)
    assert load_numbers(path / "numbers.json")["a"]["b"] == 3.0
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


@pytest.mark.skipif(reporting._renameat2() is None, reason="no renameat2 on this system")
def test_the_report_folder_is_never_missing_while_it_is_replaced(tmp_path):
    write_report(small_report(), tmp_path)
    numbers = tmp_path / "demo" / "numbers.json"
    missing, done = [], threading.Event()

    def watch():
        while not done.is_set():
            if not numbers.is_file():
                missing.append(time.monotonic())

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        for i in range(40):
            write_report(Report(name="demo", text=f"# {i}\n", numbers={"i": i}), tmp_path)
    finally:
        done.set()
        watcher.join()
    assert missing == []
    assert load_numbers(numbers) == {"i": 39}


def test_reports_are_refused_with_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="plain folder name"):
        write_report(Report(name="../x"), tmp_path)
    with pytest.raises(ValueError, match="reserved"):
        write_report(Report(name="demo", files={"numbers.json": "{}"}), tmp_path)
    with pytest.raises(ValueError, match=r"comes from Report\.timing_text"):
        write_report(Report(name="demo", files={"timing.md": "x"}), tmp_path)
    with pytest.raises(ValueError, match=r"must link \[timing\.md\]"):
        write_report(Report(name="demo", timing_text="# t\n"), tmp_path)
    with pytest.raises(ValueError, match="has no timing"):
        write_report(Report(name="demo", text="[timing.md](timing.md)"), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_timing_goes_to_timing_md_and_the_manifest_only(tmp_path):
    report = small_report()
    report.text += "\nWall times: [timing.md](timing.md).\n"
    report.timing = {"solve_median_s": 1.5e-4}
    report.timing_text = "# Wall times\n\n- solve: 0.15 ms median\n"
    path = write_report(report, tmp_path)
    assert (path / "timing.md").read_text() == report.timing_text
    assert json.loads((path / "manifest.json").read_text())["timing"] == report.timing
    assert "solve" not in (path / "numbers.json").read_text()


# -------------------------------------------------------------------------- git state


def git(repo, *args):
    subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
        cwd=repo,
        check=True,
        capture_output=True,
    )


def test_the_manifest_records_a_dirty_tree(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    git(repo, "init", "-q")
    (repo / "model.py").write_text("K = 1\n")
    (repo / "reports").mkdir()
    git(repo, "add", "model.py")
    git(repo, "commit", "-q", "-m", "init")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, check=True
    ).stdout.strip()

    def written():
        path = write_report(small_report(), repo / "reports")
        return json.loads((path / "manifest.json").read_text())

    clean = written()  # reports/demo is untracked now, but reports are outputs: not counted
    assert (clean["git_revision"], clean["git_dirty"], clean["git_dirty_paths"]) == (
        head,
        False,
        [],
    )
    git(repo, "add", "reports")
    git(repo, "commit", "-q", "-m", "reports")
    assert written()["git_dirty"] is False  # the manifest changed, inside reports/: not dirty
    (repo / "model.py").write_text("K = 2\n")
    (repo / "notes.txt").write_text("untracked\n")
    dirty = written()
    assert dirty["git_dirty"] is True
    assert dirty["git_dirty_paths"] == ["model.py", "notes.txt"]


def test_the_git_state_is_unknown_without_git(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    state = reporting.git_state(tmp_path)  # not inside a work tree
    assert state == {
        "git_revision": "unknown",
        "git_dirty": "unknown",
        "git_dirty_paths": "unknown",
    }
    monkeypatch.setenv("PATH", str(tmp_path))  # no git program at all
    assert reporting.git_state(ROOT)["git_dirty"] == "unknown"
    path = write_report(small_report(), tmp_path)
    assert json.loads((path / "manifest.json").read_text())["git_dirty"] == "unknown"


# --------------------------------------------------------------------- text comparison

MOVED = {"share": (0.25499, 0.25501), "t": (6.98, 7.0), "n": (12.0, 12.000001)}


@pytest.mark.parametrize(
    ("old", "new", "passes"),
    [
        ("25 % of the ticks", "26 % of the ticks", True),  # the share, in percent
        ("ends at 6.98 s", "ends at 7 s", True),  # one tick: a tolerance of more than a digit
        ("255 per mille", "255 per mille", True),
        ("ends at 6.98 s", "ends at 7.01 s", False),  # 7.01 is no rounding of 7.0
        ("1,280 points", "1,281 points", False),  # no moved number is 1,280
        ("seed 12", "seed 13", False),
        ("p99 of fig_2", "p98 of fig_2", False),  # identifiers are text, compared exactly
        ("25 % of the ticks", "25 % of all ticks", False),
    ],
)
def test_compare_text_rule(old, new, passes):
    assert (compare_text(new, old, MOVED) == []) is passes


def test_compare_text_without_moved_numbers_is_exact():
    assert compare_text("26 % of 1,280", "26 % of 1,280") == []
    assert compare_text("26 % of 1,280", "25 % of 1,280") == [
        "report.md line 1: committed 25, regenerated 26 ('26 % of 1,280')"
    ]
