"""The fault table of the comparison report: every fault, every severity, every filter."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from toolbox.avoidance import FILTERS
from toolbox.compare import clutter_worlds
from toolbox.robustness import FAULTS, fault_setting, fault_table, format_fault_table

NUMBERS = Path(__file__).resolve().parents[1] / "reports" / "compare" / "numbers.json"


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(NUMBERS.read_text(encoding="utf-8"))["faults"]


def test_the_committed_table_covers_every_fault_severity_and_filter(committed):
    table = committed["table"]
    assert set(table) == {"healthy", *FAULTS}
    for kind, severities in FAULTS.items():
        assert set(table[kind]) == {f"{float(s):g}" for s in severities}
    readers = {f for f in FILTERS if f != "none"}
    for by_severity in table.values():
        for cells in by_severity.values():
            assert set(cells) == readers
            for cell in cells.values():
                assert (
                    sum(cell[o] for o in ("goal", "collision", "stalled", "timeout", "diverged"))
                    == committed["worlds"]
                )


def test_qp_never_collides_in_the_committed_table(committed):
    rows = [
        (kind, sev, cells["qp"])
        for kind, by_sev in committed["table"].items()
        for sev, cells in by_sev.items()
    ]
    assert len(rows) == 1 + sum(len(s) for s in FAULTS.values())
    for kind, sev, cell in rows:
        assert cell["collision"] == 0, (kind, sev)
        assert cell["min_clearance_m"] >= 0.0, (kind, sev)
    assert committed["collisions"]["qp"] == 0


def test_the_report_text_shows_the_table_its_numbers_give(committed):
    text = (NUMBERS.parent / "report.md").read_text(encoding="utf-8")
    assert format_fault_table(committed["table"], committed["filters"]) in text


def test_qp_at_the_worst_severity_of_each_fault_does_not_collide_here():
    # A live run, independent of the committed numbers: the severest row of every fault on
    # two worlds the report's table does not use.
    worst = {kind: [severities[-1]] for kind, severities in FAULTS.items()}
    t = fault_table(clutter_worlds([101, 102]), "pid", ["qp"], faults=worst)
    assert t.collisions("qp") == 0
    assert len(t.rows) == 1 + len(FAULTS)


def test_fault_setting_refuses_what_it_does_not_know():
    with pytest.raises(ValueError, match="fault must be one of healthy, dropout"):
        fault_setting("fog", 0.1)
    with pytest.raises(ValueError, match="whole number of periods"):
        fault_setting("delay", 1.5)


def test_the_committed_report_shows_a_blind_sensor_for_every_filter(committed):
    blind = committed["blind"]
    assert blind["dropout"] == 1.0
    readers = {f for f in FILTERS if f != "none"}
    assert set(blind["cells"]) == readers
    text = (NUMBERS.parent / "report.md").read_text(encoding="utf-8")
    for f in readers:
        cell = blind["cells"][f]
        assert (
            sum(cell[o] for o in ("goal", "collision", "stalled", "timeout", "diverged"))
            == (committed["worlds"])
        )
        assert f"{f} {cell['collision']} of {committed['worlds']}" in text


def test_healthy_can_be_left_out_of_an_extra_table():
    t = fault_table(clutter_worlds([103]), "pid", ["vfh"], faults={"dropout": [1.0]}, healthy=False)
    assert [(r.fault, r.severity) for r in t.rows] == [("dropout", 1.0)]
    # Every ray dropped reads as free space: VFH sees nothing and passes the command.
    assert t.rows[0].counts["goal"] + t.rows[0].counts["collision"] == 1
