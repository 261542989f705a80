"""Every bad input of the catalogue gets its error, and the README's table is the catalogue."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.catalogue import CATALOGUE, Case, render
from toolbox.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"
BEGIN, END = "<!-- bad-inputs:begin -->", "<!-- bad-inputs:end -->"


def test_the_catalogue_holds_at_least_60_bad_inputs():
    assert len(CATALOGUE) >= 60
    assert len({c.given for c in CATALOGUE}) == len(CATALOGUE)  # no row twice


@pytest.mark.parametrize("case", CATALOGUE, ids=[c.given for c in CATALOGUE])
def test_a_bad_input_gets_its_error(case: Case, capsys: pytest.CaptureFixture[str]) -> None:
    if case.surface == "library":
        assert callable(case.run) and isinstance(case.error, type)
        with pytest.raises(case.error) as info:
            case.run()
        assert case.message in str(info.value)
        return
    assert isinstance(case.run, list) and isinstance(case.error, int)
    try:
        code = main(case.run)
    except SystemExit as exc:  # argparse exits on its own
        code = exc.code
    err = capsys.readouterr().err
    assert code == case.error
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one line, no traceback
    assert case.message in lines[0]


def test_the_readme_table_is_the_catalogue():
    text = README.read_text(encoding="utf-8")
    assert BEGIN in text and END in text, "README.md lacks the bad-input table's markers"
    table = text.split(BEGIN, 1)[1].split(END, 1)[0].strip() + "\n"
    # Regenerate with `python -m tests.catalogue` and paste between the markers.
    assert table == render()
