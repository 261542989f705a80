"""How the comparison report writes a share: rounding, rows that sum to 100, no false 0 %."""

from __future__ import annotations

from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from analysis.compare import OUTCOME_COLUMNS, _pct, _row_pcts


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
    assert _pct(rate) == text


@given(st.lists(st.integers(0, 300), min_size=4, max_size=4).filter(lambda c: sum(c) > 0))
def test_a_row_sums_to_100_and_no_count_reads_zero(counts):
    row = dict(zip(OUTCOME_COLUMNS, counts, strict=True))
    out = _row_pcts(row, OUTCOME_COLUMNS)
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
    out = _row_pcts({"goal": 5, "collision": 7, "stalled": 188, "timeout": 0}, OUTCOME_COLUMNS)
    assert sum(int(v.removesuffix(" %")) for v in out.values()) == 100
