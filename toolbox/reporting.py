"""Report folders: written atomically, numbers in JSON, and the regression check.

A report is ``reports/<name>/`` holding ``report.md``, ``numbers.json`` (every number the text
quotes), ``manifest.json`` (versions, git revision, parameters, run time) and ``fig_*.png``.
:func:`write_report` writes everything into a temporary folder beside the target and renames
it into place only when complete, so a failed run never leaves half a report and never loses
the previous one. :func:`compare_numbers` is the ``--check``: regenerated numbers against the
committed ones within tolerances that each driver declares once.
"""

from __future__ import annotations

import fnmatch
import json
import math
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "Report",
    "Tolerance",
    "compare_numbers",
    "flatten",
    "format_number",
    "load_numbers",
    "manifest",
    "to_json",
    "write_report",
]

#: Distributions whose versions every manifest records.
DEPENDENCIES = ("arbiter-toolbox", "casadi", "control", "osqp", "numpy", "scipy", "matplotlib")
#: Figures are saved with these settings so an unchanged report regenerates unchanged files.
FIGURE_DPI = 110
FIGURE_METADATA: dict[str, Any] = {"Software": None}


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


@dataclass
class Report:
    """A report before it is written.

    Attributes
    ----------
    name : str
        Folder name under ``reports/``.
    text : str
        Markdown of ``report.md``.
    numbers : dict
        Nested numbers for ``numbers.json``.
    figures : dict of str to matplotlib Figure
        ``fig_<key>.png`` files.
    files : dict of str to str
        Other text files (tables), by file name.
    blobs : dict of str to bytes
        Binary files (animations), by file name.
    parameters : dict
        Settings recorded in ``manifest.json``.
    seconds : float
        Wall time of the computation, recorded in ``manifest.json``.
    """

    name: str
    text: str = ""
    numbers: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    blobs: dict[str, bytes] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0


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


def _git_revision(root: Path) -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def manifest(report: Report, root: Path | None = None) -> dict[str, Any]:
    """The manifest of a report: versions, git revision, CasADi backend, parameters, run time.

    Parameters
    ----------
    report : Report
        The report.
    root : Path, optional
        Folder whose git revision is recorded; the current directory when omitted.

    Returns
    -------
    dict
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
        "git_revision": _git_revision(root or Path.cwd()),
        "parameters": report.parameters,
        "seconds": round(report.seconds, 2),
    }


def write_report(report: Report, root: str | Path = "reports") -> Path:
    """Write a report folder atomically.

    Everything goes into a temporary folder beside the target first; only when all files are
    written is the old folder moved aside, the new one renamed into place, and the old one
    deleted. An exception on the way leaves the previous report untouched.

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
    """
    import matplotlib.pyplot as plt

    base = Path(root)
    base.mkdir(parents=True, exist_ok=True)
    target = base / report.name
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{report.name}-", dir=base))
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
        (tmp / "manifest.json").write_text(
            json.dumps(_plain(manifest(report, base)), indent=2, sort_keys=True) + "\n",
            encoding="utf-8",
        )
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".old-{report.name}-", dir=base))
            target.rename(old / report.name)
        tmp.rename(target)
        if old is not None:
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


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
        Glob patterns of dotted keys to tolerances; the first matching pattern in order
        applies, keys matching none must agree exactly. Strings and booleans always must.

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
    fn, fo = flatten(_plain(new)), flatten(_plain(old))
    problems = [f"{k}: missing from the regenerated numbers" for k in sorted(set(fo) - set(fn))]
    problems += [f"{k}: new, not in the committed numbers" for k in sorted(set(fn) - set(fo))]
    for key in sorted(set(fn) & set(fo)):
        a, b = fn[key], fo[key]
        xa, xb = _as_float(a), _as_float(b)
        if xa is None or xb is None:
            if a != b:
                problems.append(f"{key}: {a!r} differs from committed {b!r}")
            continue
        if math.isinf(xa) or math.isinf(xb):
            if xa != xb:
                problems.append(f"{key}: {a!r} differs from committed {b!r}")
            continue
        tol = next(
            (t for pattern, t in tolerances.items() if fnmatch.fnmatchcase(key, pattern)),
            Tolerance(),
        )
        allowed = tol.atol + tol.rtol * abs(xb)
        if abs(xa - xb) > allowed:
            problems.append(
                f"{key}: {a!r} differs from committed {b!r} by {abs(xa - xb):.3g}, "
                f"allowed {allowed:.3g}"
            )
    return problems
