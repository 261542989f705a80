"""The tuning report's text: made from numbers.json by its template, each finding chosen by
the value it states."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from analysis import tuning

REPORT = Path(__file__).resolve().parents[2] / "reports" / "tuning"


def _numbers() -> dict:
    return json.loads((REPORT / "numbers.json").read_text())


def test_the_committed_text_is_its_numbers_in_the_template() -> None:
    assert tuning._text(_numbers()) == (REPORT / "report.md").read_text(encoding="utf-8")


def test_the_committed_report_holds_what_the_issue_asks() -> None:
    n = _numbers()
    s = n["settings"]
    tuning_seeds = set(range(s["tuning_seeds"][0], s["tuning_seeds"][1] + 1))
    held = set(range(s["held_out_seeds"][0], s["held_out_seeds"][1] + 1))
    assert not tuning_seeds & held  # held-out worlds the tuning never saw
    for c in ("p", "pid", "pp"):
        per = n["controllers"][c]
        assert per["held_out"]["improvement"]["low"] > 0.0  # the interval excludes 0
        for m in per["margins"]["tuned"].values():
            assert m["gain_margin_db"] >= s["gain_margin_db"]
            assert m["phase_margin_deg"] >= s["phase_margin_deg"]
        h = per["tuning"]["history"]
        assert len(h) == s["generations"] + 1 and h == sorted(h, reverse=True)


def test_the_findings_follow_the_numbers() -> None:
    n = _numbers()
    text = tuning._text(n)
    assert "the interval excludes no improvement" in text
    m = copy.deepcopy(n)
    imp = m["controllers"]["p"]["held_out"]["improvement"]
    imp["low"], imp["mean"] = -1.0, 2.0
    assert "p: the mean cost falls by 2 s per world (a negative value is a rise)" in tuning._text(m)
    imp["high"], imp["mean"] = -0.5, -3.0
    assert "raise the mean cost by 3 s per world" in tuning._text(m)
    assert "they do worse on unseen worlds" in tuning._text(m)
    m["controllers"]["pid"]["margins"]["designed"]["linear"]["phase_margin_deg"] = 50.0
    assert "The designed gains miss their design's phase margin" in tuning._text(m)
    m["controllers"]["pid"]["margins_met"] = False
    assert "The tuned pid gains miss a margin" in tuning._text(m)
    m["controllers"]["p"]["gains"]["tuned"]["kp_ang"] = 5.0
    assert "p's does not (from 2.5 to 5)" in tuning._text(m)
