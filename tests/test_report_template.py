"""Report templates: the words in a file, the findings choosing among them, nothing drifting."""

from __future__ import annotations

import pytest

from toolbox.reporting import ReportTemplate, load_template

TEXT = """# Title

The loop is $verdict; its margin is $margin dB.

<!-- phrase verdict true -->
stable, $why
<!-- phrase verdict false -->
unstable from $when
<!-- phrase why true -->
because the margin is positive
<!-- phrase why false -->
although nothing says why
"""


def test_the_chosen_variants_and_the_values_make_the_text():
    t = ReportTemplate.parse(TEXT)
    assert set(t.phrases) == {"verdict", "why"}
    out = t.fill({"margin": "6.1"}, {"verdict": True, "why": True})
    assert (
        out
        == "# Title\n\nThe loop is stable, because the margin is positive; its margin is 6.1 dB.\n"
    )
    # A phrase the chosen text does not quote is still chosen, and nothing of it shows.
    out = t.fill({"margin": "-2", "when": "3 s"}, {"verdict": "false", "why": False})
    assert out == "# Title\n\nThe loop is unstable from 3 s; its margin is -2 dB.\n"


def test_a_template_and_its_driver_cannot_drift_apart():
    t = ReportTemplate.parse(TEXT)
    with pytest.raises(KeyError, match="margin"):
        t.fill({"when": "1 s"}, {"verdict": False, "why": False})
    with pytest.raises(ValueError, match=r"does not quote.*'stale'"):
        t.fill({"margin": "1", "stale": "2"}, {"verdict": False, "why": False})
    # A value only an unchosen variant quotes is no drift: the driver need not know it.
    assert "stable, because" in t.fill(
        {"margin": "1", "when": "2 s"}, {"verdict": True, "why": True}
    )
    with pytest.raises(KeyError, match=r"not chosen.*'why'"):
        t.fill({"margin": "1"}, {"verdict": True})
    with pytest.raises(KeyError, match="no variant 'maybe'"):
        t.fill({"margin": "1"}, {"verdict": "maybe", "why": False})
    with pytest.raises(ValueError, match=r"lacks.*'other'"):
        t.fill({"margin": "1"}, {"verdict": True, "why": False, "other": True})


def test_a_variant_given_twice_and_phrases_quoting_each_other_are_refused():
    with pytest.raises(ValueError, match="given twice"):
        ReportTemplate.parse("x\n<!-- phrase a true -->\n1\n<!-- phrase a true -->\n2\n")
    loop = ReportTemplate.parse("$a\n<!-- phrase a true -->\n$b\n<!-- phrase b true -->\n$a\n")
    with pytest.raises(ValueError, match="a -> b -> a"):
        loop.fill({}, {"a": True, "b": True})


def test_a_template_file_is_read_as_utf8(tmp_path):
    path = tmp_path / "t.md"
    path.write_text("κ = $kappa 1/m\n", encoding="utf-8")
    assert load_template(path).fill({"kappa": "2.15"}) == "κ = 2.15 1/m\n"
