"""The ``index.html`` of a report folder: its text, its figures and links to its replays.

The reports' Markdown uses a small subset (headings, paragraphs, pipe tables, ``-`` lists,
fenced code, images, links, inline code, bold and italics); :func:`markdown_html` converts
exactly that subset, so the page needs no script and nothing from the network. Text that
falls outside the subset is shown as it is written, escaped.
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping, Sequence

__all__ = ["markdown_html", "report_index"]

_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_LIST_ITEM = re.compile(r"^(\s*)[-*]\s+(.*)$")
_TABLE_RULE = re.compile(r"^\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_CODE = re.compile(r"`([^`]+)`")
_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_BOLD = re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*")
_ITALIC = re.compile(r"(?<![\w*])\*(?=[^\s*])([^*]+?)(?<=[^\s*])\*(?![\w*])")
_HOLD = "\x00{}\x00"


def _url(target: str) -> str:
    """A link target: a report's Markdown file opens as its page where there is one."""
    return html.escape(target, quote=True)


def _inline(text: str) -> str:
    """Inline Markdown of one block, escaped: code, images, links, bold, italics."""
    held: list[str] = []

    def hold(fragment: str) -> str:
        held.append(fragment)
        return _HOLD.format(len(held) - 1)

    out = _CODE.sub(lambda m: hold(f"<code>{html.escape(m.group(1))}</code>"), text)
    out = _IMAGE.sub(
        lambda m: hold(
            f'<img src="{_url(m.group(2))}" alt="{html.escape(m.group(1), quote=True)}">'
        ),
        out,
    )
    out = _LINK.sub(
        lambda m: hold(f'<a href="{_url(m.group(2))}">{html.escape(m.group(1))}</a>'), out
    )
    out = html.escape(out, quote=False)
    out = _BOLD.sub(r"<strong>\1</strong>", out)
    out = _ITALIC.sub(r"<em>\1</em>", out)
    # Held fragments may hold others (a link around code): put them back until none is left.
    while "\x00" in out:
        out = re.sub("\x00(\\d+)\x00", lambda m: held[int(m.group(1))], out)
    return out


def _cells(line: str) -> list[str]:
    body = line.strip()
    body = body[1:] if body.startswith("|") else body
    body = body[:-1] if body.endswith("|") else body
    return [c.strip() for c in body.split("|")]


def markdown_html(text: str) -> str:
    r"""HTML of the Markdown subset the reports are written in.

    Parameters
    ----------
    text : str
        Markdown.

    Returns
    -------
    str
        HTML fragment (block elements), every text escaped.

    Examples
    --------
    >>> md = "# Title\n\nSome `code` and **bold**.\n\n| a | b |\n|---|---|\n| 1 | 2 |"
    >>> print(markdown_html(md))
    <h1>Title</h1>
    <p>Some <code>code</code> and <strong>bold</strong>.</p>
    <table>
    <thead><tr><th>a</th><th>b</th></tr></thead>
    <tbody>
    <tr><td>1</td><td>2</td></tr>
    </tbody>
    </table>
    """
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        if line.lstrip().startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].lstrip().startswith("```"):
                j += 1
            out.append("<pre><code>" + html.escape("\n".join(lines[i + 1 : j])) + "</code></pre>")
            i = j + 1
            continue
        m = _HEADING.match(line)
        if m:
            level = len(m.group(1))
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
            i += 1
            continue
        if line.lstrip().startswith("|") and i + 1 < len(lines) and _TABLE_RULE.match(lines[i + 1]):
            head = _cells(line)
            rows = []
            j = i + 2
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                rows.append(_cells(lines[j]))
                j += 1
            out.append("<table>")
            out.append(
                "<thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr></thead>"
            )
            out.append("<tbody>")
            out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows]
            out.append("</tbody>")
            out.append("</table>")
            i = j
            continue
        if _LIST_ITEM.match(line):
            items: list[str] = []
            j = i
            while j < len(lines) and lines[j].strip():
                item = _LIST_ITEM.match(lines[j])
                if item and len(item.group(1)) < 2:
                    items.append(item.group(2))
                elif items:
                    items[-1] += " " + lines[j].strip()  # a continuation line
                j += 1
            out.append("<ul>")
            out += [f"<li>{_inline(item)}</li>" for item in items]
            out.append("</ul>")
            i = j
            continue
        para = []
        j = i
        while j < len(lines) and lines[j].strip():
            if j > i and (_HEADING.match(lines[j]) or lines[j].lstrip().startswith(("|", "```"))):
                break
            para.append(lines[j].strip())
            j += 1
        block = " ".join(para)
        image = _IMAGE.fullmatch(block)
        if image:
            out.append(
                f'<figure><a href="{_url(image.group(2))}">{_inline(block)}</a>'
                f"<figcaption>{html.escape(image.group(1))}</figcaption></figure>"
            )
        else:
            out.append(f"<p>{_inline(block)}</p>")
        i = j
    return "\n".join(out)


_STYLE = """
:root { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial,
  sans-serif; color: #1d232a; background: #fff; line-height: 1.5; }
body { margin: 0 auto; padding: 1rem 1.2rem 3rem; max-width: 72rem; }
nav.replays { background: #f5f7f9; border: 1px solid #d8dde2; border-radius: 4px;
  padding: 0.5rem 1rem; margin: 0 0 1rem; }
nav.replays h2 { font-size: 1rem; margin: 0.2rem 0; }
nav.files { color: #5c6670; font-size: 0.9rem; margin-bottom: 0.8rem; }
img { max-width: 100%; height: auto; }
figure { margin: 1rem 0; }
figcaption { color: #5c6670; font-size: 0.9rem; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; display: block;
  overflow-x: auto; }
th, td { border: 1px solid #d8dde2; padding: 0.2rem 0.5rem; text-align: left;
  vertical-align: top; }
th { background: #f5f7f9; }
code, pre { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, "DejaVu Sans Mono",
  monospace; font-size: 0.9em; }
pre { background: #f5f7f9; padding: 0.5rem; overflow-x: auto; }
"""


def report_index(
    name: str,
    text: str,
    figures: Sequence[str] = (),
    replays: Mapping[str, str] | None = None,
    files: Sequence[str] = (),
) -> str:
    r"""The ``index.html`` of a report folder.

    Parameters
    ----------
    name : str
        The report's name (the page's title when its text has no heading).
    text : str
        The Markdown of ``report.md``, shown converted (:func:`markdown_html`).
    figures : sequence of str
        File names of the figures; those the text does not show are added at the end.
    replays : mapping of str to str, optional
        File name of each replay beside the index to its caption, linked at the top.
    files : sequence of str
        Other files of the folder, linked in one line (``numbers.json``, tables).

    Returns
    -------
    str
        The page: no script, nothing fetched, every link relative.

    Examples
    --------
    >>> text = "# Demo\n\n![a figure](fig_a.png)"
    >>> page = report_index("demo", text, ["fig_a.png", "fig_b.png"], {"replay_x.html": "a replay"})
    >>> 'href="replay_x.html"' in page, page.count("<img"), "<script" in page
    (True, 2, False)
    """
    heading = next((m.group(2) for m in map(_HEADING.match, text.splitlines()) if m), name)
    body = markdown_html(text)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(heading)}</title>",
        f"<style>{_STYLE}</style>",
        "</head>",
        "<body>",
    ]
    links = ['<a href="report.md">report.md</a>'] + [
        f'<a href="{_url(f)}">{html.escape(f)}</a>' for f in files
    ]
    parts.append(f'<nav class="files">{html.escape(name)}: ' + " · ".join(links) + "</nav>")
    if replays:
        parts.append('<nav class="replays">')
        parts.append("<h2>Replays (open in any browser, offline)</h2>")
        parts.append("<ul>")
        parts += [
            f'<li><a href="{_url(fname)}">{html.escape(caption)}</a></li>'
            for fname, caption in replays.items()
        ]
        parts.append("</ul>")
        parts.append("</nav>")
    parts.append("<main>")
    parts.append(body)
    shown = set(_IMAGE.findall(text))
    shown_files = {src for _, src in shown}
    rest = [f for f in figures if f not in shown_files]
    if rest:
        parts.append("<h2>Figures</h2>")
        parts += [
            f'<figure><a href="{_url(f)}"><img src="{_url(f)}" alt="{html.escape(f, quote=True)}">'
            f"</a><figcaption>{html.escape(f)}</figcaption></figure>"
            for f in rest
        ]
    parts.append("</main>")
    parts.append("</body>")
    parts.append("</html>")
    return "\n".join(parts) + "\n"
