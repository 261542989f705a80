"""The API reference against the public API, and numpydoc's validation of its docstrings.

The reference is the autosummary tables of ``docs/api/*.rst``. This module reads them (no
Sphinx build needed) and answers two questions:

* which public names (``__all__`` of :data:`PUBLIC_MODULES`) the reference leaves out, or
  lists without a page of their own (``tests/test_docs.py``);
* which documented objects, and which public methods and properties of the documented
  classes, break the checks of ``[tool.numpydoc_validation]`` in ``pyproject.toml``
  (``python docs/apicheck.py``, run by ``make lint``).

Validation imports the objects (``numpydoc.validate``) rather than parsing the source, so a
dataclass is checked against the ``__init__`` it really has and a property is not asked for a
Returns section.
"""

from __future__ import annotations

import enum
import importlib
import inspect
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # the toolbox of this tree, whatever is installed
API = ROOT / "docs" / "api"
#: The modules whose ``__all__`` is the public API the reference must cover.
PUBLIC_MODULES = (
    "toolbox",
    "toolbox.controllers",
    "toolbox.avoidance",
    "toolbox.linear",
    "toolbox.stability",
    "toolbox.tune",
    "toolbox.plotting",
    "toolbox.sweep",
    "toolbox.compare",
    "toolbox.replay",
    "toolbox.budget",
    "toolbox.runfile",
    "toolbox.diagnostics",
    "toolbox.integration",
    "toolbox.codegen",
    "toolbox.cache",
    "toolbox.kernels",
    "toolbox.shapes",
    "toolbox.avoidance.envelope",
    "toolbox.identify",
    "toolbox.simulate.live",
    "toolbox.serve",
)


@dataclass(frozen=True)
class Entry:
    """One row of an autosummary table.

    Attributes
    ----------
    module : str
        The ``currentmodule`` in force.
    name : str
        The row as written.
    page : bool
        Whether the table generates a page for it (``:toctree:``).
    source : str
        The ``.rst`` file, relative to the repository.
    """

    module: str
    name: str
    page: bool
    source: str

    @property
    def qualname(self) -> str:
        """The dotted name the row documents."""
        return f"{self.module}.{self.name}"


def entries(folder: Path = API) -> list[Entry]:
    """Every row of every autosummary table in the reference's sources.

    Parameters
    ----------
    folder : Path
        Folder of the reference's ``.rst`` files.

    Returns
    -------
    list of Entry
        In file order.
    """
    found: list[Entry] = []
    for path in sorted(folder.glob("*.rst")):
        module = ""
        in_table = page = False
        for line in path.read_text(encoding="utf-8").splitlines():
            text = line.strip()
            if text.startswith(".. currentmodule::"):
                module, in_table = text.split("::", 1)[1].strip(), False
            elif text.startswith(".. autosummary::"):
                in_table, page = True, False
            elif in_table and line and not line[0].isspace():
                in_table = False
            elif in_table and text.startswith(":toctree:"):
                page = True
            elif in_table and text and not text.startswith(":"):
                found.append(Entry(module, text, page, str(path.relative_to(ROOT))))
    return found


def resolve(qualname: str) -> Any:
    """Import the object a dotted name refers to (module attribute, class member).

    Parameters
    ----------
    qualname : str
        ``package.module.name`` or ``package.module.Class.member``.

    Returns
    -------
    object
        The object.
    """
    parts = qualname.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(qualname)


def public_names() -> Iterator[tuple[str, str]]:
    """Every ``(module, name)`` of the public API.

    Yields
    ------
    tuple of str
        A module of :data:`PUBLIC_MODULES` and one name of its ``__all__``.
    """
    for modname in PUBLIC_MODULES:
        for name in importlib.import_module(modname).__all__:
            yield modname, name


def _identity(obj: Any, name: str) -> tuple[str, ...]:
    """What makes two references the same public object, robust to a module imported twice.

    A class or function is its defining module and qualified name; a constant is its name and
    type (pytest's importlib mode may import a module a second time for its doctests, which
    makes new objects of the same constants).
    """
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str):
        return (module, qualname)
    return (name, type(obj).__name__)


def coverage_problems(rows: list[Entry] | None = None) -> list[str]:
    """What the reference lacks or lists wrongly.

    A public name is covered when a row with the same name refers to the same object (so a
    name re-exported at the top level is covered by its subpackage's page); every row must
    resolve, and every object a row links must have a page of its own.

    Parameters
    ----------
    rows : list of Entry, optional
        The rows; those of ``docs/api`` when omitted.

    Returns
    -------
    list of str
        One line per problem; empty when the reference is complete.
    """
    rows = entries() if rows is None else rows
    problems: list[str] = []
    listed: set[tuple[str, ...]] = set()
    pages: set[tuple[str, ...]] = set()
    links: list[tuple[Entry, tuple[str, ...]]] = []
    for row in rows:
        name = row.name.rpartition(".")[2]
        try:
            key = _identity(resolve(row.qualname), name)
        except (ImportError, AttributeError):
            problems.append(f"{row.source}: {row.qualname} does not exist")
            continue
        listed.add(key)
        if row.page:
            pages.add(key)
        else:
            links.append((row, key))
    problems += [
        f"{row.source}: {row.qualname} is linked but has no page"
        for row, key in links
        if key not in pages
    ]
    for modname, name in public_names():
        key = _identity(getattr(importlib.import_module(modname), name), name)
        if key not in listed:
            problems.append(f"{modname}.{name} is public but not in the API reference")
    return problems


def _members(cls: type, qualname: str) -> Iterator[str]:
    """The public methods and properties a class defines itself, as dotted names."""
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, (staticmethod, classmethod)):
            value = value.__func__
        if isinstance(value, property) or inspect.isfunction(value):
            yield f"{qualname}.{name}"


def validated_objects(rows: list[Entry] | None = None) -> list[str]:
    """The dotted names whose docstrings :func:`docstring_problems` validates.

    Parameters
    ----------
    rows : list of Entry, optional
        The rows; those of ``docs/api`` when omitted.

    Returns
    -------
    list of str
        Every function and class with a page, then each such class's public methods and
        properties (constants are documented by ``#:`` comments, which the build checks).
    """
    rows = entries() if rows is None else rows
    names: list[str] = []
    for row in rows:
        if not row.page:
            continue
        obj = resolve(row.qualname)
        if inspect.isclass(obj):
            names.append(row.qualname)
            names.extend(_members(obj, row.qualname))
        elif inspect.isfunction(obj):
            names.append(row.qualname)
    return names


def configured_checks(pyproject: Path = ROOT / "pyproject.toml") -> set[str]:
    """The checks of ``[tool.numpydoc_validation]``.

    Parameters
    ----------
    pyproject : Path
        The project file.

    Returns
    -------
    set of str
        numpydoc error codes (``PR01``, ...).
    """
    with pyproject.open("rb") as f:
        config = tomllib.load(f)
    return set(config["tool"]["numpydoc_validation"]["checks"])


def docstring_problems(checks: set[str] | None = None) -> list[str]:
    """Validate, with numpydoc, every documented object, reduced to the configured checks.

    Parameters
    ----------
    checks : set of str, optional
        Error codes to report; :func:`configured_checks` when omitted.

    Returns
    -------
    list of str
        ``name: CODE message`` per failure.
    """
    from numpydoc.validate import validate

    checks = configured_checks() if checks is None else checks
    problems = []
    for name in validated_objects():
        report = validate(name)
        for code, message in report["errors"]:
            if code in checks and not (code == "PR01" and _fields_documented(name)):
                problems.append(f"{name}: {code} {message}")
    return problems


def _fields_documented(qualname: str) -> bool:
    """Whether PR01 on a class is answered by its docstring's Attributes, or does not apply.

    A record (a dataclass or named tuple the toolbox returns: ``RunResult``, ``Margins``)
    documents its fields under Attributes, which are its constructor's parameters too; an
    enumeration's or a protocol's constructor is not called by users.
    """
    from numpydoc.docscrape import ClassDoc

    obj = resolve(qualname)
    if not inspect.isclass(obj):
        return False
    if issubclass(obj, enum.Enum) or getattr(obj, "_is_protocol", False):
        return True
    documented = {
        part.strip() for item in ClassDoc(obj)["Attributes"] for part in item.name.split(",")
    }
    parameters = {
        p.name
        for p in inspect.signature(obj).parameters.values()
        if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    }
    return bool(documented) and parameters <= documented


def main() -> int:
    """Print every coverage and docstring problem; exit status 1 when there is one.

    Returns
    -------
    int
        The exit status.
    """
    problems = coverage_problems() + docstring_problems()
    for line in problems:
        print(line)
    checks = ", ".join(sorted(configured_checks()))
    print(
        f"docs/apicheck.py: {len(validated_objects())} docstrings checked ({checks}): "
        f"{len(problems)} problem(s)"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
