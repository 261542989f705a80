"""A pool's workers end with their command: SIGTERM, SIGKILL, and a worker that dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from toolbox.sweep import WorkerDiedError, execute

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="reads the process table from /proc"
)

SWEEP = [
    sys.executable,
    "-m",
    "toolbox.cli",
    "sweep",
    "--scenario",
    "clutter",
    "--seeds",
    "400",
    "--filters",
    "vfh,pf",
    "--workers",
    "2",
    "--batch-size",
    "20",
    "--force",
]


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid``, from /proc."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may hold spaces, so split after its ')'.
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid:
            out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start_and_wait_for_workers(
    *extra: str, settle: float = 1.0
) -> tuple[subprocess.Popen[bytes], list[int]]:
    # As from a terminal: a suite run as a background job of a non-interactive shell has
    # SIGINT ignored, which an exec keeps; a Python handler is reset to the default instead.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen([*SWEEP, *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    finally:
        signal.signal(signal.SIGINT, previous)
    deadline = time.monotonic() + 90
    workers: list[int] = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.2)
        # The pool's workers (and its resource tracker, if any): every child process.
        workers = _children(proc.pid)
    assert len(workers) >= 2, "the sweep started no pool"
    time.sleep(settle)  # let them take their first batches
    assert proc.poll() is None, "the sweep ended before it could be stopped"
    return proc, workers


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_no_worker_outlives_its_command(sig):
    proc, workers = _start_and_wait_for_workers()
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert proc.stderr is not None
    err = proc.stderr.read().decode()
    proc.stderr.close()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:  # leave nothing behind, whatever the outcome
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} still ran 5 s after the command got {sig.name}"
    if sig == signal.SIGTERM:
        assert proc.returncode == 143
        assert "Traceback" not in err and "arbiter: terminated" in err
    if sig == signal.SIGINT:  # Ctrl-C: one line and 130 (a sweep once exited 0)
        assert proc.returncode == 130
        assert "Traceback" not in err and err.rstrip().endswith("arbiter: interrupted")


def _suicide(job: int) -> int:
    if job == 3:
        os.kill(os.getpid(), signal.SIGKILL)  # as the out-of-memory killer would
    time.sleep(0.05)
    return job


def test_a_worker_that_dies_is_one_error_naming_its_job():
    labels = [f"run-{i}" for i in range(6)]
    with pytest.raises(WorkerDiedError, match=r"a worker process died while running run-\d"):
        execute(_suicide, list(range(6)), workers=2, labels=labels)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_no_dask_worker_outlives_its_command(sig):
    # A local Dask cluster's workers are the command's children; killed outright, the
    # command cannot close them, and they must still end within seconds.
    proc, workers = _start_and_wait_for_workers("--dask", "local", settle=3.0)
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert proc.stderr is not None
    proc.stderr.close()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"Dask workers {left} still ran 5 s after the command got {sig.name}"
