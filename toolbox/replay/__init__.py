"""The self-contained HTML viewer of runs: one file per replay, opened offline in any browser.

:func:`replay_html` turns runs (:class:`~toolbox.simulate.RunResult`) into one HTML page with
the viewer's script and style inline and the runs' data embedded (decimated to at most 25
frames per second and below :data:`MAX_BYTES`); :func:`replay_data` is that data;
:func:`comparison_replays` the pages of a comparison's runs, run again with their scans;
:func:`report_index` is the ``index.html`` of a report folder (its text, figures and replays).
"""

from toolbox.replay.comparison import comparison_replays
from toolbox.replay.data import (
    FORMAT_VERSION,
    decode_ranges,
    encode_ranges,
    frame_stride,
    replay_data,
)
from toolbox.replay.index import markdown_html, report_index
from toolbox.replay.page import MAX_BYTES, embedded_data, render_page, replay_html

__all__ = [
    "FORMAT_VERSION",
    "MAX_BYTES",
    "comparison_replays",
    "decode_ranges",
    "embedded_data",
    "encode_ranges",
    "frame_stride",
    "markdown_html",
    "render_page",
    "replay_data",
    "replay_html",
    "report_index",
]
