"""The ``arbiter`` console script: :func:`toolbox.cli.main`, with Ctrl-C caught from the start.

``toolbox.cli`` imports numpy and more before its own handling of Ctrl-C is in place; a
Ctrl-C there printed a ``KeyboardInterrupt`` traceback. This module imports nothing heavy
(``toolbox`` itself imports its names on first use), so the interrupt is caught while the
command line loads, too: ``arbiter: interrupted``, exit code 130.
"""

from __future__ import annotations

import sys


def main() -> int:
    """Load the command line and run it; Ctrl-C while it loads exits 130 in one line.

    Returns
    -------
    int
        The exit code of :func:`toolbox.cli.main` (130 when interrupted while loading).
    """
    try:
        from toolbox.cli import main as run
    except KeyboardInterrupt:
        print("arbiter: interrupted", file=sys.stderr)
        return 130
    return run()


if __name__ == "__main__":  # pragma: no cover - `python -m toolbox._entry`
    sys.exit(main())
