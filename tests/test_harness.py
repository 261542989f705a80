"""``arbiter report NAME --check``: what it compares, and the table it prints when it fails."""

from __future__ import annotations

import json

import pytest
from matplotlib.figure import Figure

from toolbox.harness import report_main
from toolbox.reporting import Report, Tolerance, format_number

TOLERANCES = {"speed.*": Tolerance(rtol=1e-3), "*": Tolerance()}


def driver(speed=0.12349, count=5877, extra=None, table="| a | 1 |\n", figures=("path",)):
    """A report driver's ``build``: a text quoting its numbers, a table, timing, figures."""

    def build(args):
        numbers = {"speed": {"mean_m_s": speed, "share": 0.25}, "ticks": count, **(extra or {})}
        text = (
            "# Demo\n\n"
            f"The robot drives at {format_number(speed)} m/s ({100 * 0.25:.0f} % of the lap), "
            f"{count:,} ticks. Wall times are in [timing.md](timing.md).\n"
        )
        figs = {}
        for key in figures:
            fig = Figure()
            fig.add_subplot().plot([0, 1], [0, speed])
            figs[key] = fig
        return Report(
            name="demo",
            text=text,
            numbers=numbers,
            figures=figs,
            files={"table.md": table},
            timing={"solve_s": 1e-4},
            timing_text="# Wall times\n\n- solve 0.1 ms\n",
        )

    return build


def run(build, reports, *args):
    return report_main("demo", build, TOLERANCES, ["--reports", str(reports), *args])


@pytest.fixture
def committed(tmp_path):
    assert run(driver(), tmp_path) == 0
    return tmp_path


def test_an_unchanged_report_passes_and_timing_and_manifest_are_not_compared(committed, capsys):
    folder = committed / "demo"
    (folder / "timing.md").write_text("# Wall times\n\n- solve 9 ms\n")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["seconds"] = 1234.5
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert run(driver(), committed, "--check") == 0
    out = capsys.readouterr().out
    assert "demo: numbers.json, report.md, table.md match the committed report" in out


def test_an_edited_number_in_report_md_fails(committed, capsys):
    md = committed / "demo" / "report.md"
    md.write_text(md.read_text().replace("5,877 ticks", "5,878 ticks"))
    assert run(driver(), committed, "--check") == 1
    err = capsys.readouterr().err
    assert "report.md line 3: committed 5,878, regenerated 5,877" in err


def test_edited_words_fail_with_the_lines(committed, capsys):
    table = committed / "demo" / "table.md"
    table.write_text("| b | 1 |\n")
    assert run(driver(), committed, "--check") == 1
    err = capsys.readouterr().err
    assert "table.md: the text differs from the committed one" in err
    assert "  - | b | 1 |" in err and "  + | a | 1 |" in err


def test_a_number_moving_within_tolerance_may_change_its_last_printed_digit(committed, capsys):
    # 0.12349 prints 0.123 and 0.12351 prints 0.124: within rtol 1e-3, so the text may follow.
    assert run(driver(speed=0.12351), committed, "--check") == 0
    # Without the move numbers.json is unchanged, and then the text must be exactly equal:
    md = committed / "demo" / "report.md"
    md.write_text(md.read_text().replace("0.123 m/s", "0.124 m/s"))
    assert run(driver(), committed, "--check") == 1
    assert "committed 0.124, regenerated 0.123" in capsys.readouterr().err


def test_numbers_beyond_tolerance_are_a_table(committed, capsys):
    assert run(driver(speed=0.2, count=5878), committed, "--check") == 1
    err = capsys.readouterr().err.splitlines()
    assert "numbers.json: 2 key(s) moved beyond tolerance:" in err
    header = err.index("numbers.json: 2 key(s) moved beyond tolerance:") + 1
    cells = [[c.strip() for c in line.split("|")] for line in err[header : header + 4]]
    assert cells[0] == ["key", "old", "new", "tolerance"]
    assert set(cells[1][0]) == {"-"}  # the rule under the header
    assert cells[2][:3] == ["speed.mean_m_s", "0.12349", "0.2"]
    assert cells[2][3].startswith("rtol 0.001, atol 0 (allowed 0.000123")
    assert cells[3] == ["ticks", "5877", "5878", "exact (allowed 0)"]
    # The text's numbers follow from numbers that moved: not reported a second time.
    assert not any("report.md line" in line for line in err)


def test_added_and_removed_keys_are_named(committed, capsys):
    assert run(driver(extra={"new_key": 1.0}), committed, "--check") == 1
    assert "numbers.json: 1 key(s) added: new_key" in capsys.readouterr().err
    numbers = committed / "demo" / "numbers.json"
    data = json.loads(numbers.read_text())
    data["gone"] = {"x": 1}
    numbers.write_text(json.dumps(data))
    assert run(driver(), committed, "--check") == 1
    assert "numbers.json: 1 key(s) removed: gone.x" in capsys.readouterr().err


def test_figures_and_files_are_compared_by_name(committed, capsys):
    assert run(driver(figures=("path", "speed")), committed, "--check") == 1
    assert "fig_speed.png: generated, but not in the committed report" in capsys.readouterr().err
    (committed / "demo" / "stale.md").write_text("old\n")
    assert run(driver(), committed, "--check") == 1
    assert "stale.md: committed, but no longer generated" in capsys.readouterr().err


def test_a_missing_committed_report_is_a_clear_error(tmp_path, capsys):
    assert run(driver(), tmp_path, "--check") == 2
    assert "no committed numbers at" in capsys.readouterr().err
