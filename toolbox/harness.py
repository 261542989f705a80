"""The report harness and the progress bar: what every report driver and the CLI share.

:func:`report_main` is the command-line entry of one report driver (write ``reports/<name>/``
or ``--check`` it); :class:`Progress` draws long work on a terminal; :class:`OneLineParser`
makes bad arguments one line and exit code 2. They live in the library so that the drivers
(:mod:`analysis`) and the ``arbiter`` command (:mod:`toolbox.cli`) both import them from
here, and the imports run one way: ``toolbox.cli`` → ``analysis`` → ``toolbox``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NoReturn, TextIO

from toolbox.reporting import Report, Tolerance, check_report, write_report

__all__ = ["OneLineParser", "Progress", "report_main"]


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message (see --help)`` and exit with code 2."""
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


class Progress:
    """A one-line progress bar on stderr, silent when stderr is not a terminal.

    Parameters
    ----------
    total : int
        Number of steps.
    label : str
        Text in front of the bar.
    stream : file, optional
        Where to draw; ``sys.stderr`` when omitted.
    enabled : bool, optional
        Force the bar on or off; on exactly when ``stream`` is a terminal by default.
    """

    def __init__(
        self, total: int, label: str = "", stream: TextIO | None = None, enabled: bool | None = None
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.done = 0
        self.t0 = time.perf_counter()

    def __call__(self, steps: int = 1) -> None:
        """Advance by ``steps`` and redraw."""
        self.done = min(self.done + steps, self.total)
        if not self.enabled:
            return
        frac = self.done / self.total
        width = 30
        bar = "#" * round(width * frac) + "-" * (width - round(width * frac))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        self.stream.write(
            f"\r{self.label} [{bar}] {self.done}/{self.total} "
            f"{elapsed:5.1f}s elapsed, {eta:5.1f}s left"
        )
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def report_main(
    name: str,
    build: Callable[[argparse.Namespace], Report],
    tolerances: Mapping[str, Tolerance],
    argv: Sequence[str] | None = None,
    description: str = "",
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
) -> int:
    """Command-line entry of one report driver: write ``reports/<name>/`` or ``--check`` it.

    Parameters
    ----------
    name : str
        Report name (the folder under ``reports/``).
    build : callable
        ``build(args) -> Report``: computes everything; writes nothing.
    tolerances : mapping of str to Tolerance
        Declared once in the driver: how far a regenerated number may move before ``--check``
        fails (glob patterns of dotted keys, first match wins, exact otherwise).
    argv : sequence of str, optional
        Arguments; ``sys.argv[1:]`` when omitted.
    description : str
        Help text.
    add_arguments : callable, optional
        Adds the driver's own options to the parser.

    Returns
    -------
    int
        0 on success, 1 when ``--check`` finds differences, 2 on bad input.
    """
    parser = OneLineParser(prog=f"arbiter report {name}", description=description)
    parser.add_argument(
        "--check",
        action="store_true",
        help="regenerate in memory and compare with the committed report: numbers.json within "
        "the driver's declared tolerances, report.md and the other text files with their "
        "numbers compared the same way, the figures and files by name (manifest.json and "
        "timing.md, which hold the wall-clock values, are not compared); writes nothing; exit "
        "code 1 on any difference, with a table of what moved",
    )
    parser.add_argument(
        "--reports",
        type=Path,
        default=Path("reports"),
        metavar="DIR",
        help="parent folder of the report folders (default: %(default)s)",
    )
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        t0 = time.perf_counter()
        report = build(args)
        report.seconds = time.perf_counter() - t0
        if args.check:
            result = check_report(report, args.reports / name, tolerances)
            if not result.ok:
                print(result.format(), file=sys.stderr)
                return 1
            print(f"{result.format()} ({report.seconds:.1f} s)")
            return 0
        path = write_report(report, args.reports)
        print(f"{name}: wrote {path} ({report.seconds:.1f} s)")
        return 0
    except ValueError as exc:
        print(f"arbiter report {name}: error: {exc}", file=sys.stderr)
        return 2
