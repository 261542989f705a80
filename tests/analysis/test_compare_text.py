"""How the comparison report writes: shares (rounding, rows that sum to 100, no false 0 %), and
phrases chosen by its numbers."""

from __future__ import annotations

import copy
import re
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from analysis.compare_words import OUTCOME_COLUMNS, report_text
from toolbox.params import DT
from toolbox.reporting import format_share, format_shares, load_numbers


@pytest.mark.parametrize(
    ("rate", "text"),
    [
        (0.0, "0 %"),
        (1.0, "100 %"),
        (0.025, "3 %"),  # 2.5 %: half up, where round() would give 2
        (0.035, "4 %"),
        (0.005, "1 %"),  # 1 of 200
        (0.001, "< 1 %"),  # 1 of 1,000 is not none
        (0.999, "> 99 %"),
        (0.42, "42 %"),
    ],
)
def test_a_share_reads_as_its_whole_percentage(rate, text):
    assert format_share(rate) == text


@given(st.lists(st.integers(0, 300), min_size=4, max_size=4).filter(lambda c: sum(c) > 0))
def test_a_row_sums_to_100_and_no_count_reads_zero(counts):
    row = dict(zip(OUTCOME_COLUMNS, counts, strict=True))
    out = format_shares(row, OUTCOME_COLUMNS)
    total = sum(counts)
    exact = {k: Fraction(100 * v, total) for k, v in row.items()}
    numbers = {}
    for k, text in out.items():
        if text == "< 1 %":
            assert row[k] > 0 and exact[k] < 1
            numbers[k] = 0
        elif text == "> 99 %":
            assert row[k] < total and exact[k] > 99
            numbers[k] = 100
        else:
            numbers[k] = int(text.removesuffix(" %"))
            # Largest remainders: every share within one point of its exact value.
            assert abs(numbers[k] - exact[k]) < 1
            assert (numbers[k] == 0) == (row[k] == 0) or exact[k] >= 1
    if not any(t in ("< 1 %", "> 99 %") for t in out.values()):
        assert sum(numbers.values()) == 100


def test_the_rounding_that_made_a_row_101_sums_to_100():
    # 2.5 / 3.5 / 94: rounding each half up gives 3 + 4 + 94 = 101.
    out = format_shares({"goal": 5, "collision": 7, "stalled": 188, "timeout": 0}, OUTCOME_COLUMNS)
    assert sum(int(v.removesuffix(" %")) for v in out.values()) == 100


# ------------------------------------------------ the report's words follow its numbers

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def committed() -> dict:
    return load_numbers(ROOT / "reports" / "compare" / "numbers.json")


def _text(n: dict) -> str:
    return report_text(n, n["setup"]["filters"], n["setup"]["controllers"], DT)


def test_the_committed_numbers_fill_every_template(committed):
    text = _text(committed)
    assert "$" not in text.replace("$$", "")
    assert "No check found a collision." in text
    assert "## Sensor faults (SPEC §8)" in text


def test_a_collision_in_the_envelope_s_check_turns_its_verdict(committed):
    n = copy.deepcopy(committed)
    n["qp"]["envelope"]["claim"]["collisions"] = 3
    text = _text(n)
    assert "No check found a collision." not in text
    total = 3 + n["qp"]["envelope"]["closed_loop"]["collisions"]
    assert f"The checks found {total} collisions: the envelope as stated does not hold." in text


def test_the_vfh_verdict_is_read_off_the_rates(committed):
    n = copy.deepcopy(committed)
    nearest = n["variants"]["vfh_nearest"]["monte_carlo"]
    for c in n["setup"]["controllers"]:
        mc = n["monte_carlo"][c]["vfh"]["rates"]
        nearest[c]["vfh-nearest"]["rates"]["goal"] = mc["goal"] + 0.1
        nearest[c]["vfh-nearest"]["rates"]["collision"] = mc["collision"] / 2
    assert "and the collisions fall as well" in _text(n)
    for c in n["setup"]["controllers"]:
        nearest[c]["vfh-nearest"]["rates"]["goal"] = 0.0
    assert "does not raise the goal rate of every controller" in _text(n)


def test_stalls_that_would_have_arrived_change_rarely_to_not_always(committed):
    n = copy.deepcopy(committed)
    assert "and rarely one that would still have arrived" in _text(n)
    n["stall_totals"]["goal"] = n["stall_totals"]["stalled_runs"] // 2
    assert "and not always one that would still have arrived" in _text(n)


def test_the_state_machine_s_qp_line_follows_its_collisions(committed):
    n = copy.deepcopy(committed)
    assert "It stalls by design, never collides." in _text(n)
    n["monte_carlo"]["sm"]["qp"]["counts"]["collision"] = 4
    n["monte_carlo"]["sm"]["qp"]["rates"]["collision"] = 0.02
    text = _text(n)
    assert "never collides" not in text
    assert "of the clutter worlds and collides in 2 %" in text


def test_a_blind_sensor_without_collisions_says_so(committed):
    n = copy.deepcopy(committed)
    for f in n["faults"]["filters"]:
        n["faults"]["blind"]["cells"][f]["collision"] = 0
    assert "; no filter collides." in _text(n)


def test_the_blinding_faults_sentence_names_the_filters_that_still_collide(committed):
    # The cells where the sensor shows nothing: the most NaN rays, the earliest freeze,
    # delays at or past the age limit. A filter is said to stop the robot only where none
    # of its runs there collided.
    n = copy.deepcopy(committed)
    table, filters = n["faults"]["table"], n["faults"]["filters"]
    late = [d for d in table["delay"] if float(d) >= n["faults"]["stale_delay_periods"]]
    cells = [("nan", max(table["nan"], key=float)), ("frozen", min(table["frozen"], key=float))]
    cells += [("delay", d) for d in late]
    hits = {f: sum(table[k][lv][f]["collision"] for k, lv in cells) for f in filters}
    text = _text(n)
    line = text.split("Where a fault blinds the sensor")[1].split("\n")[0]
    for f in filters:
        assert bool(re.search(rf"\b{f} {hits[f]}\b", line)) == (hits[f] > 0), (f, line)
    for k, lv in cells:
        for f in filters:
            table[k][lv][f]["collision"] = 0
    assert "every filter stops the robot: no run collides" in _text(n)


def test_stalls_that_end_late_are_not_called_long_before_their_limit(committed):
    n = copy.deepcopy(committed)
    assert "typically long before their time limit" in _text(n)
    for per in n["stall_check"]["monte_carlo"].values():
        for cell in per.values():
            if cell.get("stalled") and cell.get("ended_without_median_s"):
                cell["stalled_at_median_s"] = 0.9 * cell["ended_without_median_s"]
    text = _text(n)
    assert "typically long before" not in text
    assert "often not long before their reruns end anyway" in text
