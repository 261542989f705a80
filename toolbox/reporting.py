"""Report folders: written atomically, numbers in JSON, and the regression check.

A report is ``reports/<name>/`` holding ``report.md``, ``numbers.json`` (every number the text
quotes), ``manifest.json`` (versions, git revision and state, parameters, run time, wall-clock
measurements), ``fig_*.png``, other text files, ``timing.md`` when the report shows
wall-clock measurements, ``index.html`` (the text and figures as a web page, with links to
the report's replays) and the replays themselves (``replay_*.html``, :mod:`toolbox.replay`).
Wall-clock values never enter ``numbers.json``, ``report.md``, the other text files or the
pages: they are :attr:`Report.timing` (recorded in ``manifest.json``) and
:attr:`Report.timing_text` (``timing.md``, which ``report.md`` links), so that regenerating an
unchanged report changes only ``manifest.json`` and ``timing.md``.

:func:`write_report` writes everything into a temporary folder beside the target and swaps it
into place only when complete, so a failed or killed run never leaves half a report and never
loses the previous one; the next run removes what a killed run left behind.
:func:`check_report` is the ``--check``: the regenerated numbers against the committed ones
within tolerances that each driver declares once, and the regenerated text files against the
committed ones. ``index.html`` and the replays are not compared: the index is made from
``report.md``, which is, and a replay shows runs whose numbers are.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fnmatch
import functools
import hashlib
import json
import math
import os
import platform
import re
import secrets
import shutil
import socket
import stat
import string
import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "INDEX_FILE",
    "TIMING_FILE",
    "CheckResult",
    "Moved",
    "NumbersDiff",
    "Replay",
    "Report",
    "ReportTemplate",
    "Tolerance",
    "check_report",
    "compare_numbers",
    "compare_text",
    "diff_numbers",
    "flatten",
    "format_number",
    "format_share",
    "format_shares",
    "git_state",
    "index_page",
    "join_words",
    "load_numbers",
    "load_template",
    "manifest",
    "remove_leftovers",
    "to_json",
    "validate_report",
    "write_report",
]

#: Distributions whose versions every manifest records.
DEPENDENCIES = ("arbiter-toolbox", "casadi", "control", "osqp", "numpy", "scipy", "matplotlib")
#: Figures are saved with these settings so an unchanged report regenerates unchanged files.
FIGURE_DPI = 110
FIGURE_METADATA: dict[str, Any] = {"Software": None}
#: The file of wall-clock measurements beside ``report.md``; neither it nor ``manifest.json``
#: is compared by ``--check``.
TIMING_FILE = "timing.md"
#: The web page of a report folder: its text, figures and replays; made by write_report.
INDEX_FILE = "index.html"
#: Files every report folder has, which a driver cannot supply through ``Report.files``.
_RESERVED = frozenset({"report.md", "numbers.json", "manifest.json", TIMING_FILE, INDEX_FILE})
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_REPLAY_NAME = re.compile(r"replay_[A-Za-z0-9_.-]*\.html")


@dataclass(frozen=True)
class Replay:
    """A replay of runs in a report folder (:func:`toolbox.replay.replay_html`).

    Attributes
    ----------
    caption : str
        What it shows: the link text in ``index.html``.
    html : str
        The self-contained page.
    """

    caption: str
    html: str


@dataclass(frozen=True)
class Tolerance:
    """Allowed difference ``|new - old| <= atol + rtol |old|`` for numbers matching a pattern.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerance.
    """

    rtol: float = 0.0
    atol: float = 0.0

    def allowed(self, old: float) -> float:
        """The largest difference allowed from the committed value ``old``.

        Parameters
        ----------
        old : float
            The committed value.

        Returns
        -------
        float
            ``atol + rtol |old|``.
        """
        return self.atol + self.rtol * abs(old)

    def __str__(self) -> str:
        if self.rtol == 0.0 and self.atol == 0.0:
            return "exact"
        return f"rtol {self.rtol:.3g}, atol {self.atol:.3g}"


@dataclass
class Report:
    """A report before it is written.

    Attributes
    ----------
    name : str
        Folder name under ``reports/``.
    text : str
        Markdown of ``report.md``. No wall-clock values: it links ``timing.md`` instead
        (``[timing.md](timing.md)``) when :attr:`timing_text` is set.
    numbers : dict
        Nested numbers for ``numbers.json``: every number the text quotes, and nothing that
        depends on the machine's speed.
    figures : dict of str to matplotlib Figure
        ``fig_<key>.png`` files.
    files : dict of str to str
        Other text files (tables), by file name; compared by ``--check`` like ``report.md``.
    blobs : dict of str to bytes
        Binary files (animations), by file name; not compared.
    replays : dict of str to Replay
        Replays of runs (``replay_<what>.html``), linked from ``index.html``; not compared
        (a driver may leave them out under ``--check``).
    parameters : dict
        Settings recorded in ``manifest.json``.
    seconds : float
        Wall time of the computation, recorded in ``manifest.json``.
    timing : dict
        Wall-clock measurements the report made (solve times, time per tick), nested like
        :attr:`numbers`; recorded under ``"timing"`` in ``manifest.json``, never compared.
    timing_text : str
        Markdown of ``timing.md``, formatted from :attr:`timing`; empty for a report that shows
        no wall-clock values (then no ``timing.md`` is written). Never compared.
    """

    name: str
    text: str = ""
    numbers: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    blobs: dict[str, bytes] = field(default_factory=dict)
    replays: dict[str, Replay] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    timing: dict[str, Any] = field(default_factory=dict)
    timing_text: str = ""


def validate_report(report: Report) -> None:
    r"""Check that a report can be written and checked: its name, file names and timing link.

    Parameters
    ----------
    report : Report
        The report.

    Raises
    ------
    ValueError
        Naming the report and what is wrong: a name that is not a plain folder name, a file
        name that is reserved or not plain, ``timing.md`` given as an ordinary file, or
        ``report.md`` linking ``timing.md`` without timing text (or not linking it with).

    Examples
    --------
    >>> validate_report(Report("demo", text="see [timing.md](timing.md)", timing_text="# t\n"))
    >>> validate_report(Report("demo", timing_text="# t\n"))
    Traceback (most recent call last):
    ...
    ValueError: report 'demo': report.md must link [timing.md](timing.md) when it has timing text
    """
    if not _NAME.fullmatch(report.name):
        raise ValueError(
            f"report name must be a plain folder name (letters, digits, _ . -, not starting "
            f"with . or -), got {report.name!r}"
        )
    where = f"report {report.name!r}"
    for fname in [*report.files, *report.blobs]:
        if not _NAME.fullmatch(fname):
            raise ValueError(f"{where}: file name {fname!r} must be a plain file name")
        if fname == TIMING_FILE:
            raise ValueError(f"{where}: {TIMING_FILE} comes from Report.timing_text, not files")
        if fname in _RESERVED or fnmatch.fnmatchcase(fname, "fig_*.png"):
            raise ValueError(f"{where}: file name {fname!r} is reserved")
    overlap = set(report.files) & set(report.blobs)
    if overlap:
        raise ValueError(f"{where}: {sorted(overlap)} given both as text and as binary files")
    for fname in report.replays:
        if not _REPLAY_NAME.fullmatch(fname):
            raise ValueError(
                f"{where}: replay file name must be replay_<letters, digits, _ . ->.html, got "
                f"{fname!r}"
            )
        if fname in report.files or fname in report.blobs:
            raise ValueError(f"{where}: {fname!r} given both as a replay and as another file")
    linked = f"]({TIMING_FILE})" in report.text
    if report.timing_text and not linked:
        raise ValueError(
            f"{where}: report.md must link [{TIMING_FILE}]({TIMING_FILE}) when it has timing text"
        )
    if linked and not report.timing_text:
        raise ValueError(f"{where}: report.md links {TIMING_FILE} but the report has no timing")


def _plain(value: Any) -> Any:
    """Turn NumPy values into JSON-ready Python ones; infinities become strings."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        x = float(value)
        if math.isnan(x):
            raise ValueError("numbers.json must not hold NaN; a report number is always defined")
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if value is None or isinstance(value, str):
        return value
    raise ValueError(f"cannot write {type(value).__name__} {value!r} to JSON")


def to_json(data: Mapping[str, Any]) -> str:
    """Serialise numbers: sorted keys, no NaN, ``inf`` as the string ``"inf"``.

    Examples
    --------
    >>> print(to_json({"b": np.float64(1.5), "a": float("inf")}), end="")
    {
      "a": "inf",
      "b": 1.5
    }
    """
    return json.dumps(_plain(data), indent=2, sort_keys=True, allow_nan=False) + "\n"


def format_number(value: Any, digits: int = 3) -> str:
    """Format a report number for text: ``digits`` significant figures, ``∞`` for infinity.

    Examples
    --------
    >>> format_number(0.012345), format_number(float("inf")), format_number("inf")
    ('0.0123', '∞', '∞')
    """
    if value in ("inf", "-inf"):
        return "∞" if value == "inf" else "-∞"
    x = float(value)
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    return f"{x:.{digits}g}"


def format_share(rate: float) -> str:
    """A share as a whole percentage: halves round up, and only none reads 0 % or all 100 %.

    ``round`` rounds halves to even (2.5 % would read 2 %, 3.5 % 4 %); a share above zero that
    rounds to 0 reads ``< 1 %``, and one below one that rounds to 100 reads ``> 99 %``.

    Parameters
    ----------
    rate : float
        The share, from 0 to 1.

    Returns
    -------
    str
        The share as text, such as ``42 %``.

    Examples
    --------
    >>> format_share(0.025), format_share(0.001), format_share(0.999)
    ('3 %', '< 1 %', '> 99 %')
    """
    value = 100.0 * float(rate)
    whole = math.floor(value + 0.5 + 1e-9)  # 1e-9: 2.5 stored as 2.4999999999999996
    if value > 0 and whole == 0:
        return "< 1 %"
    if value < 100 and whole == 100:
        return "> 99 %"
    return f"{whole} %"


def format_shares(counts: Mapping[str, int], keys: Sequence[str]) -> dict[str, str]:
    """The shares of one row of counts as whole percentages that sum to 100.

    Largest remainders: each share is floored, and the points left go to the largest
    fractional parts (ties to the earlier key), so a row of goal / collision / stalled /
    timeout sums to 100 % where rounding each would give 99 or 101. A count above zero never
    reads 0 % (``< 1 %``), nor one short of all 100 % (``> 99 %``).

    Parameters
    ----------
    counts : mapping of str to int
        Every count of the row (the total is their sum).
    keys : sequence of str
        The counts to write, in order; a key missing from ``counts`` counts 0.

    Returns
    -------
    dict of str to str
        Per key, its share as text; ``—`` for every key when the row is empty.

    Examples
    --------
    >>> format_shares({"goal": 5, "collision": 7, "stalled": 188}, ["goal", "collision"])
    {'goal': '3 %', 'collision': '3 %'}
    """
    total = sum(int(v) for v in counts.values())
    if total == 0:
        return {k: "—" for k in keys}
    exact = {k: 100.0 * int(v) / total for k, v in counts.items()}
    whole = {k: math.floor(e + 1e-9) for k, e in exact.items()}
    left = 100 - sum(whole.values())
    order = sorted(exact, key=lambda k: -(exact[k] - whole[k]))
    for k in order[:left]:
        whole[k] += 1
    out = {}
    for k in keys:
        c = int(counts.get(k, 0))
        if c > 0 and whole.get(k, 0) == 0:
            out[k] = "< 1 %"
        elif c < total and whole.get(k, 0) == 100:
            out[k] = "> 99 %"
        else:
            out[k] = f"{whole.get(k, 0)} %"
    return out


def join_words(items: Sequence[str], empty: str = "none") -> str:
    """A list in words: ``a``, ``a and b``, ``a, b and c``.

    Parameters
    ----------
    items : sequence of str
        The words.
    empty : str
        What an empty list reads.

    Returns
    -------
    str
        The words joined.

    Examples
    --------
    >>> join_words(["p", "pid", "pp"]), join_words([])
    ('p, pid and pp', 'none')
    """
    items = list(items)
    if not items:
        return empty
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


# ------------------------------------------------------------------------------ templates

#: The placeholders of a template's text: ``$name`` or ``${name}`` (``$$`` is a dollar sign).
_PLACEHOLDER = re.compile(r"\$(?:\$|([A-Za-z_][A-Za-z0-9_]*)|\{([A-Za-z_][A-Za-z0-9_]*)\})")
#: The line that opens a phrase of a template: ``<!-- phrase NAME VARIANT -->``.
_PHRASE = re.compile(r"^<!-- phrase ([A-Za-z_][A-Za-z0-9_]*) ([A-Za-z0-9_]+) -->$", re.MULTILINE)


@dataclass(frozen=True)
class ReportTemplate:
    """The words of a report: a body with ``$placeholders`` and phrases chosen by findings.

    A driver computes its numbers, formats the values the text quotes and decides, from the
    numbers, which variant of each phrase applies (a finding that holds or does not); the
    template holds the words. :meth:`fill` refuses a placeholder left unfilled, a value that
    the template quotes nowhere, a phrase left unchosen and a variant that does not exist, so
    a template and its driver cannot drift apart silently.

    Attributes
    ----------
    body : str
        Markdown with :class:`string.Template` placeholders (``$name`` or ``${name}``); ends
        with one newline.
    phrases : dict of str to dict of str to str
        Per phrase, its variants' text (itself a template, filled from the same values); a
        phrase is quoted in the body, or in another phrase, as ``$<phrase name>``.
    """

    body: str
    phrases: dict[str, dict[str, str]] = field(default_factory=dict)

    @classmethod
    def parse(cls, text: str) -> ReportTemplate:
        r"""Read a template: the body, then phrases, each opened by a marker line.

        A marker line is ``<!-- phrase NAME VARIANT -->``; the phrase's text runs to the next
        marker or the end, without the newlines around it. Everything before the first marker
        is the body.

        Parameters
        ----------
        text : str
            The template file's text.

        Returns
        -------
        ReportTemplate
            Its body and phrases.

        Raises
        ------
        ValueError
            When a variant of a phrase is given twice.

        Examples
        --------
        >>> t = ReportTemplate.parse(
        ...     "It is $verdict.\n\n<!-- phrase verdict true -->\nstable\n"
        ...     "<!-- phrase verdict false -->\nunstable, at $x\n"
        ... )
        >>> t.body, t.phrases["verdict"]["false"]
        ('It is $verdict.\n', 'unstable, at $x')
        """
        parts = _PHRASE.split(text)
        body = parts[0].rstrip("\n") + "\n"
        phrases: dict[str, dict[str, str]] = {}
        for name, variant, words in zip(parts[1::3], parts[2::3], parts[3::3], strict=True):
            variants = phrases.setdefault(name, {})
            if variant in variants:
                raise ValueError(f"phrase {name!r}: variant {variant!r} given twice")
            variants[variant] = words.strip("\n")
        return cls(body, phrases)

    def fill(
        self, values: Mapping[str, str], choices: Mapping[str, str | bool] | None = None
    ) -> str:
        r"""The report's text: each phrase's chosen variant and the values put in place.

        Parameters
        ----------
        values : mapping of str to str
            The formatted values the body and the chosen phrases quote, by placeholder.
        choices : mapping of str to str or bool, optional
            The variant of every phrase, by phrase name; ``True`` and ``False`` choose the
            variants ``true`` and ``false``.

        Returns
        -------
        str
            The filled body.

        Raises
        ------
        KeyError
            When a placeholder has no value, or a phrase is not chosen, or a chosen variant
            does not exist.
        ValueError
            When a value is given that the template quotes nowhere, or a choice of a phrase
            it lacks.

        Examples
        --------
        >>> t = ReportTemplate.parse(
        ...     "It is $verdict.\n<!-- phrase verdict true -->\nstable\n"
        ...     "<!-- phrase verdict false -->\nunstable, at $x\n"
        ... )
        >>> t.fill({"x": "3 s"}, {"verdict": False})
        'It is unstable, at 3 s.\n'
        """
        choices = dict(choices or {})
        unknown = set(choices) - set(self.phrases)
        if unknown:
            raise ValueError(f"choices for phrases the template lacks: {sorted(unknown)}")
        missing = set(self.phrases) - set(choices)
        if missing:
            raise KeyError(f"phrases not chosen: {sorted(missing)}")

        def quotes(text: str) -> set[str]:
            return {m.group(1) or m.group(2) for m in _PLACEHOLDER.finditer(text)} - {None}

        chosen: dict[str, str] = {}
        for name, choice in choices.items():
            variant = ("true" if choice else "false") if isinstance(choice, bool) else choice
            if variant not in self.phrases[name]:
                raise KeyError(f"phrase {name!r} has no variant {variant!r}")
            chosen[name] = self.phrases[name][variant]
        clash = set(values) & set(chosen)
        if clash:
            raise ValueError(f"values named like phrases: {sorted(clash)}")
        # A value only the variants not chosen quote is allowed: a driver need not know which
        # values its choices leave out.
        quoted = quotes(self.body).union(
            *(quotes(t) for variants in self.phrases.values() for t in variants.values())
        )
        unused = set(values) - quoted
        if unused:
            raise ValueError(f"values the template does not quote: {sorted(unused)}")
        # Phrases may quote phrases: fill them in the order they are needed.
        filled: dict[str, str] = {}

        def phrase(name: str, stack: tuple[str, ...] = ()) -> str:
            if name in stack:
                raise ValueError(f"phrases quote each other: {' -> '.join((*stack, name))}")
            if name not in filled:
                text = chosen[name]
                inner = {k: phrase(k, (*stack, name)) for k in quotes(text) if k in chosen}
                filled[name] = string.Template(text).substitute({**values, **inner})
            return filled[name]

        return string.Template(self.body).substitute(
            {**values, **{k: phrase(k) for k in quotes(self.body) if k in chosen}}
        )


def load_template(path: str | Path) -> ReportTemplate:
    """Read a report template file (UTF-8); see :meth:`ReportTemplate.parse`.

    Parameters
    ----------
    path : str or Path
        The template, say ``analysis/templates/<report>.md``.

    Returns
    -------
    ReportTemplate
        Its body and phrases.
    """
    return ReportTemplate.parse(Path(path).read_text(encoding="utf-8"))


# ------------------------------------------------------------------------------ manifest


def _git(root: Path, *args: str) -> str | None:
    """Output of ``git args`` run in ``root``; None when git is absent or fails."""
    try:
        out = subprocess.run(
            ["git", *args],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_state(root: Path, exclude: Path | None = None) -> dict[str, Any]:
    """The git revision of the tree holding ``root`` and whether that tree has local changes.

    ``git status --porcelain`` counts modified, staged, deleted and untracked (not ignored)
    paths. Paths under ``exclude`` do not count: :func:`write_report` excludes the reports
    folder it writes to, because reports are the output, not the input, of a run (and
    ``make report``, which regenerates them one after the other, would otherwise record every
    report after the first as made from a dirty tree).

    Parameters
    ----------
    root : Path
        A folder inside the work tree.
    exclude : Path, optional
        A folder whose changes are ignored.

    Returns
    -------
    dict
        ``git_revision`` (the commit, or ``"unknown"``), ``git_dirty`` (True, False, or
        ``"unknown"`` when git is absent or ``root`` is not in a work tree) and
        ``git_dirty_paths`` (the changed paths outside ``exclude``, relative to the top of the
        work tree, sorted; ``"unknown"`` likewise).
    """
    unknown = {"git_revision": "unknown", "git_dirty": "unknown", "git_dirty_paths": "unknown"}
    head = _git(root, "rev-parse", "HEAD")
    top = _git(root, "rev-parse", "--show-toplevel")
    status = _git(root, "status", "--porcelain=v1", "-z", "--untracked-files=normal")
    if head is None or top is None or status is None:
        return {**unknown, "git_revision": head.strip() if head else "unknown"}
    skip = None
    if exclude is not None:
        with contextlib.suppress(ValueError):  # a folder outside the tree excludes nothing
            skip = Path(exclude).resolve().relative_to(Path(top.strip()).resolve()).as_posix()
    entries = status.split("\0")
    paths: list[str] = []
    i = 0
    while i < len(entries):
        entry = entries[i]
        i += 1
        if len(entry) < 4:
            continue
        code, path = entry[:2], entry[3:]
        if "R" in code or "C" in code:
            i += 1  # a rename or copy is followed by its source path
        bare = path.rstrip("/")
        if skip is not None and (skip == "." or bare == skip or bare.startswith(skip + "/")):
            continue
        paths.append(path)
    return {
        "git_revision": head.strip(),
        "git_dirty": bool(paths),
        "git_dirty_paths": sorted(paths),
    }


def manifest(
    report: Report, root: Path | None = None, *, exclude: Path | None = None
) -> dict[str, Any]:
    """The manifest of a report: versions, git state, CasADi backend, parameters, wall time.

    Parameters
    ----------
    report : Report
        The report.
    root : Path, optional
        Folder whose git revision and state are recorded; the current directory when omitted.
    exclude : Path, optional
        Folder whose changes do not make the tree dirty (see :func:`git_state`).

    Returns
    -------
    dict
        Also every wall-clock value: ``seconds`` (the whole computation) and ``timing``
        (:attr:`Report.timing`).
    """
    versions = {}
    for dist in DEPENDENCIES:
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    from toolbox.codegen import find_compiler

    compiler = find_compiler()
    return {
        "report": report.name,
        # How the CasADi Functions (laws, ticks, rollouts) ran: the default backend "auto"
        # compiles them to C where a compiler is found, else CasADi's virtual machine.
        "casadi_backend": "vm" if compiler is None else f"c ({Path(compiler).name})",
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "versions": versions,
        **git_state(root or Path.cwd(), exclude),
        "parameters": report.parameters,
        "seconds": round(report.seconds, 2),
        "timing": report.timing,
    }


# --------------------------------------------------------------------------- writing

#: Temporary folders are ``.tmp-<name>-<host>-<pid>-<token>`` and, for the fallback swap,
#: ``.old-<name>-<host>-<pid>-<token>``: created by one call of mkdir, so they carry their
#: owner from the first moment, and a later run can tell a dead writer's leftovers from a
#: live writer's work in progress.
_LEFTOVER = re.compile(
    r"\.(?P<kind>tmp|old)-(?P<name>.+)-(?P<host>[0-9a-f]{8})-(?P<pid>\d+)-[0-9a-f]{8}"
)
#: This machine, hashed to 8 hex digits: process ids only mean something on the machine (and
#: in the container) that issued them, so leftovers of other hosts sharing a folder are left
#: alone.
_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
#: renameat2's number for the C libraries that lack the wrapper (glibc < 2.28).
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276}


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine; True when it cannot be told."""
    if os.name != "posix" or pid <= 0:
        # Off POSIX os.kill(pid, 0) would not probe but terminate: never clean up there.
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists, owned by someone else
        return True
    return True


def remove_leftovers(root: str | Path) -> list[Path]:
    """Remove what killed report writers left in a reports folder; restore a lost report.

    A leftover is a ``.tmp-*`` or ``.old-*`` folder whose writer (the process id in its name,
    on this host) no longer runs; the folders of a writer that is still running, or of
    another host, are left alone. A ``.old-<name>-*`` folder holds the previous report while
    the fallback swap of :func:`write_report` runs; when its writer died between the two
    renames and ``<name>`` is missing, the previous report is renamed back into place first.

    Parameters
    ----------
    root : str or Path
        The reports folder.

    Returns
    -------
    list of Path
        The folders removed.
    """
    base = Path(root)
    removed: list[Path] = []
    if not base.is_dir():
        return removed
    for entry in sorted(base.iterdir()):
        m = _LEFTOVER.fullmatch(entry.name)
        if m is None or m["host"] != _HOST or _alive(int(m["pid"])):
            continue
        if entry.is_symlink():  # a report folder that was a link, swapped out by the write
            entry.unlink()
            removed.append(entry)
            continue
        if not entry.is_dir():
            continue
        if m["kind"] == "old" and _NAME.fullmatch(m["name"]):
            previous, target = entry / m["name"], base / m["name"]
            if previous.is_dir() and not target.exists():
                # Another cleaner may win the race; then its restore stands.
                with contextlib.suppress(OSError):
                    previous.rename(target)
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


def _owned_dir(base: Path, kind: str, name: str) -> Path:
    """Create ``.<kind>-<name>-<host>-<pid>-<token>`` in ``base`` with the umask's mode."""
    for _ in range(100):
        path = base / f".{kind}-{name}-{_HOST}-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            # Not tempfile.mkdtemp, whose 0o700 would become the report folder's mode: the
            # umask applies here as to any folder the user makes.
            path.mkdir(mode=0o777)
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"no free temporary folder name for report {name!r} in {base}")


@functools.cache
def _renameat2() -> Callable[..., int] | None:
    """renameat2(2) through ctypes, or None where the system has none (not Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return _renameat2_syscall(libc)
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def _renameat2_syscall(libc: ctypes.CDLL) -> Callable[..., int] | None:
    """renameat2 by its system-call number, for C libraries without the wrapper."""
    number, syscall = _SYS_RENAMEAT2.get(platform.machine()), getattr(libc, "syscall", None)
    if number is None or syscall is None:
        return None
    syscall.restype = ctypes.c_long

    def via_syscall(olddirfd: int, old: bytes, newdirfd: int, new: bytes, flags: int) -> int:
        return int(
            syscall(
                ctypes.c_long(number),
                ctypes.c_int(olddirfd),
                ctypes.c_char_p(old),
                ctypes.c_int(newdirfd),
                ctypes.c_char_p(new),
                ctypes.c_uint(flags),
            )
        )

    return via_syscall


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (``renameat2(RENAME_EXCHANGE)``).

    Returns
    -------
    bool
        True when swapped; False when the system or the file system cannot swap (nothing
        happened then).

    Raises
    ------
    OSError
        Any other failure of the call.
    """
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    # ENOSYS: a kernel older than 3.15; EINVAL: a file system without RENAME_EXCHANGE.
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def write_report(report: Report, root: str | Path = "reports") -> Path:
    """Write a report folder atomically.

    First the leftovers of killed writers are removed (:func:`remove_leftovers`). Everything
    then goes into a temporary folder beside the target, ``.tmp-<name>-<host>-<pid>-<token>``;
    only when all files are written does the folder replace the target. On Linux the two are
    swapped by one ``renameat2(RENAME_EXCHANGE)``, so there is no moment without a report
    folder, and the old report, now in the temporary folder, is deleted. Where the system or
    the file system cannot swap, the fallback is two renames: the old folder into
    ``.old-<name>-...``, the new one into place; between the two the report folder is missing
    for a moment, and a writer killed right there leaves the old report in the ``.old``
    folder, which the next run renames back. An exception on the way leaves the previous
    report untouched and removes the temporary folder; a killed run leaves only folders that
    the next run removes.

    The new folder gets the mode of the folder it replaces, or the umask's (``0o777 &
    ~umask``) when there was none; files get the umask's (``0o666 & ~umask``).

    Parameters
    ----------
    report : Report
        What to write.
    root : str or Path
        Parent folder (``reports``).

    Returns
    -------
    Path
        The report folder.

    Raises
    ------
    ValueError
        When :func:`validate_report` refuses the report.
    """
    import matplotlib.pyplot as plt

    validate_report(report)
    base = Path(root)
    base.mkdir(parents=True, exist_ok=True)
    remove_leftovers(base)
    target = base / report.name
    tmp = _owned_dir(base, "tmp", report.name)
    try:
        (tmp / "report.md").write_text(report.text, encoding="utf-8")
        (tmp / "numbers.json").write_text(to_json(report.numbers), encoding="utf-8")
        for key, fig in report.figures.items():
            fig.savefig(tmp / f"fig_{key}.png", dpi=FIGURE_DPI, metadata=FIGURE_METADATA)
            plt.close(fig)
        for fname, content in report.files.items():
            (tmp / fname).write_text(content, encoding="utf-8")
        for fname, data in report.blobs.items():
            (tmp / fname).write_bytes(data)
        if report.timing_text:
            (tmp / TIMING_FILE).write_text(report.timing_text, encoding="utf-8")
        for fname, replay in report.replays.items():
            (tmp / fname).write_text(replay.html, encoding="utf-8")
        (tmp / INDEX_FILE).write_text(index_page(report), encoding="utf-8")
        (tmp / "manifest.json").write_text(
            json.dumps(_plain(manifest(report, base, exclude=base)), indent=2, sort_keys=True)
            + "\n",
            encoding="utf-8",
        )
        if not target.exists():
            tmp.rename(target)
        else:
            os.chmod(tmp, stat.S_IMODE(target.stat().st_mode))
            if _exchange(tmp, target):
                # tmp now holds the old report. A failure to delete it is no failure of the
                # write: the next run removes it.
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                _replace_by_renames(tmp, target, report.name)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def index_page(report: Report) -> str:
    """The ``index.html`` of a report: its text, figures and replays as one web page.

    Made from what the folder holds, nothing else (no wall-clock values: ``timing.md`` is
    linked, as ``report.md`` links it), so an unchanged report regenerates it unchanged.

    Parameters
    ----------
    report : Report
        The report.

    Returns
    -------
    str
        The page (:func:`toolbox.replay.report_index`).
    """
    from toolbox.replay import report_index

    files = ["numbers.json", "manifest.json"]
    files += [TIMING_FILE] if report.timing_text else []
    files += sorted(report.files)
    return report_index(
        report.name,
        report.text,
        figures=[f"fig_{key}.png" for key in report.figures],
        replays={fname: replay.caption for fname, replay in report.replays.items()},
        files=files,
    )


def _replace_by_renames(tmp: Path, target: Path, name: str) -> None:
    """The fallback of the swap: move ``target`` aside, ``tmp`` into place, delete the old."""
    old = _owned_dir(target.parent, "old", name)
    try:
        target.rename(old / name)
        try:
            tmp.rename(target)
        except BaseException:
            with contextlib.suppress(OSError):
                (old / name).rename(target)  # put the previous report back
            raise
    finally:
        # Keep the previous report only where it is the sole copy: the next run restores it.
        if target.exists() or not (old / name).exists():
            shutil.rmtree(old, ignore_errors=True)


# -------------------------------------------------------------------------- checking


def load_numbers(path: str | Path) -> dict[str, Any]:
    """Read a committed ``numbers.json``.

    Raises
    ------
    ValueError
        When the file is missing or not JSON.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"no committed numbers at {p}; run `make report` first") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p} must hold a JSON object")
    return data


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping to dotted keys; lists keep their place as ``key[i]``.

    Examples
    --------
    >>> flatten({"a": {"b": 1, "c": [2, 3]}})
    {'a.b': 1, 'a.c[0]': 2, 'a.c[1]': 3}
    """
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                if isinstance(item, Mapping):
                    out.update(flatten(item, f"{name}[{i}]"))
                else:
                    out[f"{name}[{i}]"] = item
            if not value:
                out[name] = []
        else:
            out[name] = value
    return out


def _as_float(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("inf", "-inf"):
        return math.inf if value == "inf" else -math.inf
    return None


@dataclass(frozen=True)
class Moved:
    """A number that moved beyond its tolerance (or a string, flag or infinity that changed).

    Attributes
    ----------
    key : str
        Dotted key.
    old, new : Any
        Committed and regenerated value.
    tolerance : Tolerance or None
        The tolerance that applied; None for values that must agree exactly (strings, flags,
        infinities).
    allowed : float
        The difference the tolerance allowed (0 for exact values).
    """

    key: str
    old: Any
    new: Any
    tolerance: Tolerance | None
    allowed: float = 0.0

    def describe_tolerance(self) -> str:
        """The tolerance column of the ``--check`` table."""
        if self.tolerance is None:
            return "exact (not a finite number)"
        return f"{self.tolerance} (allowed {self.allowed:.3g})"


@dataclass
class NumbersDiff:
    """Regenerated numbers against the committed ones.

    Attributes
    ----------
    moved : list of Moved
        Keys beyond their tolerance.
    added, removed : list of str
        Keys only in the regenerated, only in the committed numbers.
    within : dict of str to (float, float)
        Finite numbers that differ but within their tolerance: ``key -> (old, new)``.
    """

    moved: list[Moved] = field(default_factory=list)
    added: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    within: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when no key moved beyond tolerance, none was added and none removed."""
        return not (self.moved or self.added or self.removed)

    def changed(self) -> dict[str, tuple[float, float]]:
        """Every finite number that differs, within tolerance or not: ``key -> (old, new)``."""
        out = dict(self.within)
        for m in self.moved:
            xo, xn = _as_float(m.old), _as_float(m.new)
            if xo is not None and xn is not None and math.isfinite(xo) and math.isfinite(xn):
                out[m.key] = (xo, xn)
        return out


def diff_numbers(
    new: Mapping[str, Any],
    old: Mapping[str, Any],
    tolerances: Mapping[str, Tolerance],
) -> NumbersDiff:
    """Compare regenerated with committed numbers, key by key, within declared tolerances.

    Parameters
    ----------
    new, old : mapping
        Regenerated and committed numbers (nested; compared by dotted key).
    tolerances : mapping of str to Tolerance
        Glob patterns of dotted keys to tolerances; the first matching pattern in order
        applies, keys matching none must agree exactly. Strings, booleans and infinities
        always must.

    Returns
    -------
    NumbersDiff

    Examples
    --------
    >>> d = diff_numbers({"a": 1.05, "b": 3}, {"a": 1.0, "c": 2}, {"a": Tolerance(rtol=0.1)})
    >>> d.ok, d.added, d.removed, d.within
    (False, ['b'], ['c'], {'a': (1.0, 1.05)})
    """
    fn, fo = flatten(_plain(new)), flatten(_plain(old))
    diff = NumbersDiff(added=sorted(set(fn) - set(fo)), removed=sorted(set(fo) - set(fn)))
    for key in sorted(set(fn) & set(fo)):
        a, b = fn[key], fo[key]
        xa, xb = _as_float(a), _as_float(b)
        if xa is None or xb is None or math.isinf(xa) or math.isinf(xb):
            # Types too: True == 1 in Python, but a flag that became a count did change.
            if type(a) is not type(b) or a != b:
                diff.moved.append(Moved(key, b, a, None))
            continue
        if xa == xb:
            continue
        tol = next(
            (t for pattern, t in tolerances.items() if fnmatch.fnmatchcase(key, pattern)),
            Tolerance(),
        )
        allowed = tol.allowed(xb)
        if abs(xa - xb) > allowed:
            diff.moved.append(Moved(key, b, a, tol, allowed))
        else:
            diff.within[key] = (xb, xa)
    return diff


def compare_numbers(
    new: Mapping[str, Any],
    old: Mapping[str, Any],
    tolerances: Mapping[str, Tolerance],
) -> list[str]:
    """Differences between regenerated and committed numbers, beyond the declared tolerances.

    Parameters
    ----------
    new, old : mapping
        Regenerated and committed numbers (nested; compared by dotted key).
    tolerances : mapping of str to Tolerance
        As for :func:`diff_numbers`.

    Returns
    -------
    list of str
        One line per difference; empty when the check passes.

    Examples
    --------
    >>> compare_numbers({"a": 1.05}, {"a": 1.0}, {"a": Tolerance(rtol=0.1)})
    []
    >>> compare_numbers({"a": 1.5}, {"a": 1.0}, {"*": Tolerance(rtol=0.1)})
    ['a: 1.5 differs from committed 1.0 by 0.5, allowed 0.1']
    """
    d = diff_numbers(new, old, tolerances)
    problems = [f"{k}: missing from the regenerated numbers" for k in d.removed]
    problems += [f"{k}: new, not in the committed numbers" for k in d.added]
    for m in d.moved:
        if m.tolerance is None:
            problems.append(f"{m.key}: {m.new!r} differs from committed {m.old!r}")
        else:
            problems.append(
                f"{m.key}: {m.new!r} differs from committed {m.old!r} by "
                f"{abs(m.new - m.old):.3g}, allowed {m.allowed:.3g}"
            )
    return problems


#: A number as the text prints it: an optional minus, digits (with thousands commas), a
#: fraction, an exponent; not part of an identifier such as ``p99`` or ``fig_2``.
_TEXT_NUMBER = re.compile(
    r"(?<![\w.])-?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?(?!\w)"
)
#: Factors by which a text quotes a number of numbers.json: as is, in percent, in milli- or
#: micro-units, in degrees of a value in radians, each with either sign.
_TEXT_SCALES = np.array(
    [s * f for s in (1.0, -1.0) for f in (1.0, 100.0, 1e3, 1e6, 1e-3, 1e-2, 180.0 / math.pi)]
)
_MASK = "\x00"


def _unit(token: str) -> float:
    """One unit in the last printed digit of a number as printed: ``0.01`` for ``1.25``."""
    mantissa, _, exponent = token.replace(",", "").lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def _explained(old: str, new: str, moves: np.ndarray) -> bool:
    """Whether a number of numbers.json that moved explains a printed number that changed.

    True when some moved value, committed ``a`` and regenerated ``b``, quoted under one of
    the scales ``c``, rounds to both printed numbers: ``|old - c a|`` and ``|new - c b|`` within
    half a unit of their last printed digits.
    """
    if moves.size == 0:
        return False
    vo, vn = float(old.replace(",", "")), float(new.replace(",", ""))
    # Half a unit, and a hair more for the binary representation of the printed decimals.
    ho, hn = 0.5 * _unit(old) * (1 + 1e-9), 0.5 * _unit(new) * (1 + 1e-9)
    ca = moves[:, :1] * _TEXT_SCALES  # (moves, scales)
    cb = moves[:, 1:] * _TEXT_SCALES
    return bool(np.any((np.abs(vo - ca) <= ho) & (np.abs(vn - cb) <= hn)))


def compare_text(
    new: str,
    old: str,
    within: Mapping[str, tuple[float, float]] | None = None,
    name: str = "report.md",
) -> list[str]:
    """Differences between a regenerated and a committed text file of a report.

    The rule, for tolerances above zero: the text with every number masked must be equal,
    character for character; the numbers are then compared in order. A number printed the
    same passes. A number printed differently passes only when a number of numbers.json
    moved (within its tolerance, as ``within`` lists) and explains it: quoted as is, in
    percent, in milli- or micro-units or in degrees, the moved number's committed and
    regenerated values round to the committed and the regenerated printed number. So a
    number that legitimately moves within tolerance may change its last printed digits, while
    with numbers.json unchanged (``within`` empty, the usual case: the reports are
    deterministic on one platform) the text must be equal exactly, and an edited number
    always fails unless it happens to be a rounding of a number that moved. A number that the
    text derives from several moved ones (a ratio, a difference) and whose printed digits
    change fails: regenerate the report then.

    Parameters
    ----------
    new, old : str
        Regenerated and committed text.
    within : mapping of str to (float, float), optional
        Numbers of numbers.json that moved, ``key -> (committed, regenerated)``
        (:attr:`NumbersDiff.within`).
    name : str
        File name for the messages.

    Returns
    -------
    list of str
        One line per difference; empty when the texts agree.

    Examples
    --------
    >>> compare_text("v = 0.124 m/s", "v = 0.123 m/s", {"v": (0.12349, 0.12351)})
    []
    >>> compare_text("v = 0.124 m/s", "v = 0.123 m/s")
    ["report.md line 1: committed 0.123, regenerated 0.124 ('v = 0.124 m/s')"]
    """
    if new == old:
        return []
    masked_new, masked_old = _TEXT_NUMBER.sub(_MASK, new), _TEXT_NUMBER.sub(_MASK, old)
    if masked_new != masked_old:
        import difflib

        lines_new, lines_old = new.splitlines(), old.splitlines()
        shown = []
        matcher = difflib.SequenceMatcher(
            a=masked_old.splitlines(), b=masked_new.splitlines(), autojunk=False
        )
        for tag, i1, i2, j1, j2 in matcher.get_opcodes():
            if tag == "equal":
                continue
            shown += [f"  - {_clip(line)}" for line in lines_old[i1:i2]]
            shown += [f"  + {_clip(line)}" for line in lines_new[j1:j2]]
        more = f" (first 20 of {len(shown)} lines)" if len(shown) > 20 else ""
        return [
            f"{name}: the text differs from the committed one, not only in its numbers "
            f"(- committed, + regenerated){more}:",
            *shown[:20],
        ]
    moves = np.array(list((within or {}).values()), dtype=float).reshape(-1, 2)
    problems = []
    for m_new, m_old in zip(_TEXT_NUMBER.finditer(new), _TEXT_NUMBER.finditer(old), strict=True):
        a, b = m_old.group(), m_new.group()
        if a == b or _explained(a, b, moves):
            continue
        line = new.count("\n", 0, m_new.start()) + 1
        text = new.splitlines()[line - 1]
        problems.append(f"{name} line {line}: committed {a}, regenerated {b} ({_clip(text)!r})")
    return problems


def _clip(line: str, width: int = 160) -> str:
    return line if len(line) <= width else line[: width - 1] + "…"


@dataclass
class CheckResult:
    """What ``--check`` found: numbers, text files and the files a report consists of.

    Attributes
    ----------
    name : str
        The report.
    numbers : NumbersDiff
        numbers.json.
    text : dict of str to list of str
        Per text file (``report.md`` and the driver's files), its differences.
    files : list of str
        Figures and text files generated but not committed, or committed but no longer
        generated.
    """

    name: str
    numbers: NumbersDiff
    text: dict[str, list[str]] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the regenerated report agrees with the committed one."""
        return self.numbers.ok and not self.files and not any(self.text.values())

    def format(self) -> str:
        """The findings as text; one line when the check passes.

        Numbers beyond tolerance as a table ``key | old | new | tolerance``, then the keys
        added and removed, the text differences and the files generated or committed alone.
        """
        if self.ok:
            compared = ", ".join(["numbers.json", *self.text])
            return f"{self.name}: {compared} match the committed report"
        out = [f"{self.name}: the regenerated report differs from the committed one"]
        d = self.numbers
        if d.moved:
            out.append(f"numbers.json: {len(d.moved)} key(s) moved beyond tolerance:")
            rows = [("key", "old", "new", "tolerance")] + [
                (m.key, _cell(m.old), _cell(m.new), m.describe_tolerance()) for m in d.moved
            ]
            widths = [max(len(r[i]) for r in rows) for i in range(3)]
            for i, row in enumerate(rows):
                cells = [c.ljust(w) for c, w in zip(row[:3], widths, strict=True)]
                out.append("  " + " | ".join([*cells, row[3]]).rstrip())
                if i == 0:
                    out.append("  " + "-|-".join("-" * w for w in [*widths, len(row[3])]))
        if d.added:
            out.append(f"numbers.json: {len(d.added)} key(s) added: " + ", ".join(d.added))
        if d.removed:
            out.append(f"numbers.json: {len(d.removed)} key(s) removed: " + ", ".join(d.removed))
        for problems in self.text.values():
            out += problems
        out += self.files
        return "\n".join(out)


def _cell(value: Any) -> str:
    return repr(value) if isinstance(value, str) else json.dumps(value)


def check_report(
    report: Report, folder: str | Path, tolerances: Mapping[str, Tolerance]
) -> CheckResult:
    """Compare a regenerated report with the committed folder: the ``--check``.

    numbers.json is compared within ``tolerances`` (:func:`diff_numbers`); ``report.md`` and
    every file of :attr:`Report.files` by the rule of :func:`compare_text`; the figures and
    text files by name (a figure or a file that is no longer generated, or not committed,
    fails). Not compared: ``manifest.json`` and ``timing.md`` (wall-clock values, versions,
    the git state), the pixels of the figures, the binary files, ``index.html`` (made from
    ``report.md``, which is compared) and the replays.

    Parameters
    ----------
    report : Report
        The regenerated report.
    folder : str or Path
        The committed report folder.
    tolerances : mapping of str to Tolerance
        As for :func:`diff_numbers`.

    Returns
    -------
    CheckResult
        Whether the report matches, and every number and line that moved.

    Raises
    ------
    ValueError
        When the folder holds no numbers.json, or the report is not valid.
    """
    validate_report(report)
    path = Path(folder)
    numbers = diff_numbers(report.numbers, load_numbers(path / "numbers.json"), tolerances)
    result = CheckResult(report.name, numbers)
    texts = {"report.md": report.text, **report.files}
    for fname, content in texts.items():
        committed = path / fname
        if not committed.is_file():
            result.files.append(f"{fname}: generated, but not in the committed report")
            continue
        # Text that follows from a number beyond tolerance is not reported twice.
        result.text[fname] = compare_text(
            content, committed.read_text(encoding="utf-8"), numbers.changed(), fname
        )
    figures = {f"fig_{key}.png" for key in report.figures}
    for entry in sorted(path.iterdir()):
        fname = entry.name
        if fname in texts or fname in figures or fname in _RESERVED or fname in report.blobs:
            continue
        # Binary files (animations) may be skipped by a driver under --check; figures and
        # text files may not.
        if fnmatch.fnmatchcase(fname, "fig_*.png") or fname.endswith((".md", ".txt", ".csv")):
            result.files.append(f"{fname}: committed, but no longer generated")
    result.files += [
        f"{fname}: generated, but not in the committed report"
        for fname in sorted(figures)
        if not (path / fname).is_file()
    ]
    return result
