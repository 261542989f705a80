"""Every command line of the README's examples, run in a scratch clone, leaves it clean.

The README's ``sh`` blocks are read as a user would copy them: each line that starts with
``arbiter`` runs, in order, in a fresh ``git clone`` of this repository (the committed
tree), and afterwards ``git status`` must show nothing: every file they write lies under
``out/``, which git ignores. Two kinds of line are left out, each named here: the lines
with ``...`` (a placeholder for options, not a command) and ``arbiter report`` (it
regenerates the committed reports by design; ``make test`` runs ``report all --check``).
A seed count above 2 runs as 2: the files a line writes do not depend on it, and 5,000
worlds would take many minutes.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    lines: list[str] = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        lines += [ln.strip() for ln in block.splitlines() if ln.strip().startswith("arbiter")]
    return lines


def _runnable(line: str) -> bool:
    return " ... " not in line and not line.startswith("arbiter report")


def _cheaper(argv: list[str]) -> list[str]:
    out = list(argv)
    for i, arg in enumerate(out[:-1]):
        if arg == "--seeds" and int(out[i + 1]) > 2:
            out[i + 1] = "2"
    return out


def test_the_readme_has_the_example_lines_this_test_runs():
    lines = _readme_commands()
    runnable = [ln for ln in lines if _runnable(ln)]
    # The commands a user tries first: simulate, rerun, animate, a replay, compare, sweep.
    for word in ("simulate", "rerun", "--animate", "--html", "compare", "sweep", "scenarios"):
        assert any(word in ln for ln in runnable), word
    left_out = [ln for ln in lines if not _runnable(ln)]
    assert all(" ... " in ln or ln.startswith("arbiter report") for ln in left_out)


@pytest.mark.skipif(
    subprocess.run(["git", "-C", str(ROOT), "rev-parse"], capture_output=True).returncode != 0,
    reason="needs the repository's git history (a source tree without .git cannot be cloned)",
)
def test_every_readme_command_line_leaves_a_scratch_clone_clean(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {**os.environ, "PYTHONPATH": str(clone), "MPLBACKEND": "Agg"}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    for line in filter(_runnable, _readme_commands()):
        argv = _cheaper(shlex.split(line, comments=True))
        run = subprocess.run(
            [sys.executable, "-m", "toolbox.cli", *argv[1:]],
            cwd=clone,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        assert run.returncode == 0, (line, run.stderr[-2000:])
    status = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=clone,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert status == "", status
    # And the lines did write their files, where git ignores them.
    assert (clone / "out" / "u_trap_pid_dwa.npz").exists()
    assert (clone / "out" / "run.gif").exists() and (clone / "out" / "sweep.csv").exists()
