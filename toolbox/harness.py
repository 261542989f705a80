"""The report harness and the progress bar: what every report driver and the CLI share.

:func:`report_main` is the command-line entry of one report driver (write ``reports/<name>/``
or ``--check`` it); :class:`Progress` shows long work on stderr; :class:`OneLineParser`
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
    """Progress of long work on stderr: a bar on a terminal, plain lines elsewhere.

    On a terminal the bar is redrawn in place at every step. Written to a file or a pipe (a
    log, CI), where a redrawn bar would be one endless line, it writes a plain line at the
    first step, at every tenth of the work, at least every ``interval`` seconds while steps
    come, and at the end.

    Parameters
    ----------
    total : int
        Number of steps.
    label : str
        Text in front of the bar.
    stream : file, optional
        Where to draw; ``sys.stderr`` when omitted.
    enabled : bool, optional
        False silences it; on by default.
    interval : float
        Most seconds between two plain lines [s].
    """

    def __init__(
        self,
        total: int,
        label: str = "",
        stream: TextIO | None = None,
        enabled: bool | None = None,
        interval: float = 10.0,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = True if enabled is None else enabled
        self.tty = bool(self.stream.isatty())
        self.interval = interval
        self.done = 0
        self.t0 = time.perf_counter()
        self._last_line: float | None = None  # when the last plain line was written
        self._tenths = 0  # tenths of the work the plain lines have reported

    def __call__(self, steps: int = 1) -> None:
        """Advance by ``steps`` and redraw (a terminal) or maybe write a line (elsewhere)."""
        self.done = min(self.done + steps, self.total)
        if not self.enabled:
            return
        frac = self.done / self.total
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        if not self.tty:
            tenths = int(10 * frac)
            now = time.perf_counter()
            due = (
                self._last_line is None
                or tenths > self._tenths
                or now - self._last_line >= self.interval
                or self.done >= self.total
            )
            if due:
                self._last_line, self._tenths = now, tenths
                self.stream.write(
                    f"{self.label}: {self.done}/{self.total} ({100 * frac:.0f} %), "
                    f"{elapsed:.1f} s elapsed, about {eta:.1f} s left\n"
                )
                self.stream.flush()
            return
        width = 30
        bar = "#" * round(width * frac) + "-" * (width - round(width * frac))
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
    *,
    takes_robot: bool = False,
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
    takes_robot : bool
        The driver computes its report for any robot: it takes ``--robot FILE`` (a robot
        TOML, :meth:`~toolbox.params.RobotParams.from_toml`, handed to ``build`` as
        ``args.robot``; None without the option) and ``--out DIR`` (the report is written
        to ``DIR/<name>/``, or checked against it). A report of another robot is never
        written over the committed ``reports/``: ``--robot`` without ``--out`` is refused.

    Returns
    -------
    int
        0 on success, 1 when ``--check`` finds differences, 2 on bad input (one line on
        stderr: a bad argument, an unreadable or invalid robot file).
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
    if takes_robot:
        parser.add_argument(
            "--robot",
            type=Path,
            default=None,
            metavar="FILE",
            help="compute the report for the robot of a robot TOML (SPEC §10: a [robot] table "
            "of RobotParams fields, k_act, beta_lin, beta_ang, v_max, omega_max, wheel_base, "
            "robot_radius, goal_tolerance; a field left out keeps SPEC's value) instead of "
            "SPEC's; needs --out, so that the committed report is never overwritten",
        )
        parser.add_argument(
            "--out",
            type=Path,
            default=None,
            metavar="DIR",
            help=f"write the report to DIR/{name}/ (with --check: compare with it) instead of "
            "the --reports folder",
        )
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    prog = f"arbiter report {name}"
    if takes_robot:
        if args.robot is not None and args.out is None:
            print(
                f"{prog}: error: --robot needs --out DIR: a report of another robot is not "
                "written over the committed reports/",
                file=sys.stderr,
            )
            return 2
        if args.out is not None and args.reports != Path("reports"):
            print(f"{prog}: error: give --out DIR or --reports DIR, not both", file=sys.stderr)
            return 2
        if args.out is not None:
            args.reports = args.out
        if args.robot is not None:
            from toolbox.params import RobotParams

            try:
                args.robot = RobotParams.from_toml(args.robot)
            except ValueError as exc:
                print(f"{prog}: error: --robot: {' '.join(str(exc).split())}", file=sys.stderr)
                return 2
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
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
