"""index.html of a report folder: its text, figures and replays; written, never compared."""

from __future__ import annotations

import re

import pytest
from matplotlib.figure import Figure

from toolbox.replay import markdown_html, report_index
from toolbox.reporting import INDEX_FILE, Replay, Report, check_report, write_report

TEXT = """# Demo report

Some `code`, **bold**, *italic* and a [link](timing.md); 3 < 4 & 5 > 2.

| a | b |
|---|---|
| 1 | `x|y` |

- one item
  continued
- two

![the line](fig_line.png)

```
raw <b>code</b>
```

See [timing.md](timing.md).
"""


def _report(replays=None):
    fig = Figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    fig2 = Figure()
    fig2.add_subplot().plot([0, 1], [1, 0])
    return Report(
        name="demo",
        text=TEXT,
        numbers={"a": 1.0},
        figures={"line": fig, "other": fig2},
        replays=replays or {},
        timing={"t": 1.0},
        timing_text="# timing\n",
    )


def test_markdown_of_the_reports_converts_to_escaped_html():
    out = markdown_html(TEXT)
    assert "<h1>Demo report</h1>" in out
    assert "<code>code</code>, <strong>bold</strong>, <em>italic</em>" in out
    assert '<a href="timing.md">link</a>' in out
    assert "3 &lt; 4 &amp; 5 &gt; 2" in out
    assert out.count("<tr>") == 2 and "<th>a</th>" in out
    assert "<li>one item continued</li>" in out and "<li>two</li>" in out
    assert '<img src="fig_line.png" alt="the line">' in out
    assert "<pre><code>raw &lt;b&gt;code&lt;/b&gt;</code></pre>" in out
    assert "<b>" not in out  # nothing of the text becomes markup by itself


def test_write_report_writes_the_index_and_the_replays(tmp_path):
    replay = Replay("a run", "<!DOCTYPE html><title>r</title>")
    folder = write_report(_report({"replay_demo.html": replay}), tmp_path)
    assert (folder / "replay_demo.html").read_text() == replay.html
    page = (folder / INDEX_FILE).read_text(encoding="utf-8")
    assert '<a href="replay_demo.html">a run</a>' in page
    # Both figures: the one the text shows, and the other added at the end.
    assert sorted(re.findall(r'<img src="(fig_[a-z]+\.png)"', page)) == [
        "fig_line.png",
        "fig_other.png",
    ]
    assert '<a href="timing.md">timing.md</a>' in page
    assert "<script" not in page and "http" not in page
    # Made from the report alone: an unchanged report writes it unchanged (no wall times).
    again = write_report(_report({"replay_demo.html": replay}), tmp_path / "again")
    assert (again / INDEX_FILE).read_text(encoding="utf-8") == page


def test_check_compares_neither_the_index_nor_the_replays(tmp_path):
    replay = Replay("a run", "<!DOCTYPE html>")
    folder = write_report(_report({"replay_demo.html": replay}), tmp_path)
    (folder / INDEX_FILE).write_text("edited", encoding="utf-8")
    # Regenerated under --check without its replays (a driver skips them): still passes.
    result = check_report(_report(), folder, {})
    assert result.ok, result.format()
    edited = _report()
    edited.text = TEXT.replace("two", "three")
    assert not check_report(edited, folder, {}).ok  # report.md itself still is compared


@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("index.html", "replay file name must be"),
        ("replay demo.html", "replay file name must be"),
        ("replay_demo.htm", "replay file name must be"),
    ],
)
def test_bad_replay_names_are_refused(tmp_path, name, fragment):
    with pytest.raises(ValueError, match=fragment):
        write_report(_report({name: Replay("x", "")}), tmp_path)


def test_index_without_replays_has_no_replay_box():
    page = report_index("demo", "no heading here", ["fig_a.png"])
    assert "Replays" not in page and "<title>demo</title>" in page
    assert '<img src="fig_a.png"' in page
