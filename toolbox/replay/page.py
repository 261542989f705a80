"""One self-contained HTML file per replay: the viewer's script, style and the run's data inline.

The page needs nothing but a browser: no network, no external script, style sheet or font
(the text uses the system's own sans-serif). :func:`replay_html` embeds the data of
:func:`~toolbox.replay.data.replay_data` as JSON in a ``<script type="application/json">``
element, and ``draw.js`` (the 2-D drawing the live page of ``arbiter serve`` shares),
``viewer.js`` and ``viewer.css`` (package data beside this module) inline.
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.params import ZoneParams
from toolbox.replay.data import frame_stride, replay_data
from toolbox.simulate import RunResult

__all__ = ["DATA_ELEMENT_ID", "MAX_BYTES", "embedded_data", "render_page", "replay_html"]

#: A replay file stays below this size [bytes]; frames are thinned until it does.
MAX_BYTES = 5_000_000
#: The id of the element holding the JSON data.
DATA_ELEMENT_ID = "replay-data"


@cache
def _asset(name: str) -> str:
    return resources.files("toolbox.replay").joinpath(name).read_text(encoding="utf-8")


def _json_for_script(data: dict[str, Any]) -> str:
    """JSON that cannot end its ``<script>`` element early: every ``<`` escaped."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":"), sort_keys=True)
    return text.replace("<", "\\u003c").replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")


def render_page(data: dict[str, Any]) -> str:
    """The HTML page of replay data (as :func:`~toolbox.replay.data.replay_data` returns).

    Parameters
    ----------
    data : dict
        The replay's data.

    Returns
    -------
    str
        The whole page.

    Examples
    --------
    >>> page = render_page({"version": 1, "title": "a <b> run"})
    >>> "<title>a &lt;b&gt; run</title>" in page, page.count("<script")
    (True, 2)
    """
    page = _asset("template.html")
    # The data goes in last, so that nothing in it is taken for a placeholder.
    for key, value in (
        ("{{title}}", html.escape(str(data.get("title", "replay")))),
        ("{{css}}", _asset("viewer.css")),
        ("{{js}}", _asset("draw.js") + "\n" + _asset("viewer.js")),
    ):
        page = page.replace(key, value)
    return page.replace("{{data}}", _json_for_script(data))


def embedded_data(page: str) -> dict[str, Any]:
    """The data embedded in a replay page (the inverse of :func:`render_page`).

    Parameters
    ----------
    page : str
        A page :func:`replay_html` wrote.

    Returns
    -------
    dict
        The replay's data, as :func:`render_page` was handed it (JSON types: lists for the
        arrays).

    Raises
    ------
    ValueError
        When the page holds no replay data.

    Examples
    --------
    >>> embedded_data(render_page({"version": 1, "title": "</script> & more"}))["title"]
    '</script> & more'
    """
    start_tag = f'<script type="application/json" id="{DATA_ELEMENT_ID}">'
    start = page.find(start_tag)
    end = page.find("</script>", start + len(start_tag))
    if start < 0 or end < 0:
        raise ValueError(f"page must hold a <script id={DATA_ELEMENT_ID!r}> element of data")
    data: dict[str, Any] = json.loads(page[start + len(start_tag) : end])
    return data


def replay_html(
    runs: RunResult | Sequence[RunResult],
    *,
    path: NDArray[np.float64] | None = None,
    zones: ZoneParams | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    max_rate: float = 25.0,
    max_bytes: int = MAX_BYTES,
) -> str:
    """A self-contained HTML replay of every robot of ``runs``, below ``max_bytes``.

    Frames come at most ``max_rate`` per second; when the page would be larger than
    ``max_bytes`` the frames (and with them the scans drawn) are thinned, the stride doubled
    until it fits.

    Parameters
    ----------
    runs : RunResult or sequence of RunResult
        Full logs, one world, one ``dt`` (:func:`~toolbox.replay.data.replay_data`).
    path : ndarray, shape (k, 2), optional
        Reference path of path runs [m].
    zones : ZoneParams, optional
        Zones drawn about the obstacles; SPEC's when omitted.
    labels : sequence of str, optional
        One legend label per robot.
    title : str, optional
        The page's title.
    max_rate : float
        Frames per second at most [1/s].
    max_bytes : int
        Size limit of the page, UTF-8 encoded [bytes].

    Returns
    -------
    str
        The page (write it as UTF-8).

    Raises
    ------
    ValueError
        On bad runs or options (as :func:`~toolbox.replay.data.replay_data`), or when even one
        frame per run's end does not fit ``max_bytes``.

    Examples
    --------
    >>> from toolbox.controllers import PController
    >>> from toolbox.simulate import simulate
    >>> from toolbox.world import load_scenario
    >>> page = replay_html(simulate(load_scenario("open_field"), PController()))
    >>> page.startswith("<!DOCTYPE html>"), "http://" in page, len(page) < MAX_BYTES
    (True, False, True)
    """
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) or max_bytes < 1:
        raise ValueError(f"max_bytes must be an integer >= 1 [bytes], got {max_bytes!r}")
    items = [runs] if isinstance(runs, RunResult) else list(runs)
    dt = items[0].dt if items and isinstance(items[0], RunResult) else 0.02
    stride = frame_stride(dt, max_rate)
    longest = max((int(r.end_tick.max()) for r in items if isinstance(r, RunResult)), default=1)
    while True:
        data = replay_data(items, path=path, zones=zones, labels=labels, title=title, stride=stride)
        page = render_page(data)
        size = len(page.encode("utf-8"))
        if size <= max_bytes:
            return page
        if stride > longest:
            raise ValueError(
                f"max_bytes = {max_bytes} is too small for this replay: even one frame per run "
                f"takes {size} bytes"
            )
        stride *= 2
