"""Report folders are written atomically; numbers.json and the regression check."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from toolbox.reporting import (
    Report,
    Tolerance,
    compare_numbers,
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
