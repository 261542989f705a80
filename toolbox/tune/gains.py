"""Gain files: a TOML table named after the controller, holding its parameter set's fields.

::

    [pid]
    kp_lin = 1.2
    ki_lin = 0.05

Read strictly (``tomllib``): a table that is no registered controller's, a key that is no field
of the parameter set, a value of the wrong type, a NaN or a value outside the field's range is
a ``ValueError`` that names the file, the key, the value and what is allowed. Fields the table
leaves out keep SPEC's defaults. ``arbiter tune --out`` writes such a file; ``simulate``,
``compare`` and ``sweep`` read it with ``--gains``.
"""

from __future__ import annotations

import dataclasses
import math
import stat
import sys
from pathlib import Path
from typing import Any

from toolbox.controllers import CONTROLLERS
from toolbox.params import ControllerParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["MAX_GAINS_TOML_BYTES", "gains_toml", "parse_gains", "read_gains"]


def _allowed(f: dataclasses.Field[Any]) -> tuple[str, tuple[type, ...]]:
    """What a field accepts, as words and as Python types."""
    meta = f.metadata
    if "choices" in meta:
        return "one of " + ", ".join(repr(c) for c in meta["choices"]), (str,)
    if "bool" in meta:
        return "true or false", (bool,)
    if "int" in meta:
        hi = meta.get("int_max")
        text = (
            f"an integer >= {meta['int']}" if hi is None else f"an integer in [{meta['int']}, {hi}]"
        )
        return text, (int,)
    if "lo" in meta:
        lo, hi = meta["lo"], meta.get("hi")
        left = "(" if meta.get("lo_open") else "["
        text = (
            f"a number in {left}{lo:g}, {hi:g}]"
            if hi is not None
            else (f"a number {'>' if meta.get('lo_open') else '>='} {lo:g}")
        )
        return text, (int, float)
    return "a value", (object,)


def _in_range(f: dataclasses.Field[Any], value: Any) -> bool:
    """Whether a value of the right type lies in the field's declared range."""
    meta = f.metadata
    if "choices" in meta:
        return value in meta["choices"]
    if "int" in meta:
        return bool(value >= meta["int"] and value <= meta.get("int_max", value))
    if "lo" in meta:
        lo, hi = meta["lo"], meta.get("hi")
        above = value > lo if meta.get("lo_open") else value >= lo
        return bool(math.isfinite(value) and above and (hi is None or value <= hi))
    return True


def parse_gains(text: str, controller: str, source: str = "<gains>") -> ControllerParams:
    r"""The parameter set of ``controller`` from a gain file's text.

    Parameters
    ----------
    text : str
        TOML.
    controller : str
        Registry name (:data:`toolbox.controllers.CONTROLLERS`); its table is read.
    source : str
        The file's name, for the messages.

    Returns
    -------
    ControllerParams
        The table's fields, SPEC's defaults for the others.

    Raises
    ------
    ValueError
        On invalid TOML, no table for ``controller``, a top-level key that is no registered
        controller's table, an unknown key, a wrong type, a NaN or a value out of range: the
        message names ``source``, the key, the value and what is allowed.

    Examples
    --------
    >>> parse_gains("[pid]\nkp_lin = 1.2\n", "pid").kp_lin
    1.2
    >>> parse_gains("[pid]\nkp_lin = 9.0\n", "pid")
    Traceback (most recent call last):
    ...
    ValueError: <gains>: [pid] kp_lin = 9.0 is out of range; allowed: a number in [0.1, 5]
    """
    if controller not in CONTROLLERS:
        raise ValueError(
            f"controller must be one of {', '.join(map(repr, CONTROLLERS))}, got {controller!r}"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per level of nesting
        raise ValueError(f"{source}: nests its arrays or tables too deeply") from None
    for key, value in data.items():
        if key not in CONTROLLERS or not isinstance(value, dict):
            raise ValueError(
                f"{source}: unknown top-level key {key!r} = {value!r}; allowed: a table named "
                f"after a controller ({', '.join(f'[{c}]' for c in CONTROLLERS)})"
            )
    if controller not in data:
        raise ValueError(
            f"{source}: no table [{controller}] for controller {controller!r}; the file has "
            f"{', '.join(f'[{k}]' for k in data) or 'no table'}"
        )
    _, params_type = CONTROLLERS[controller]
    fields = {f.name: f for f in dataclasses.fields(params_type)}  # type: ignore[arg-type]
    table = data[controller]
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise ValueError(
                f"{source}: [{controller}] unknown key {key!r} = {value!r}; allowed: "
                f"{', '.join(fields)}"
            )
        words, types = _allowed(fields[key])
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            raise ValueError(
                f"{source}: [{controller}] {key} = {value!r} has the wrong type "
                f"({type(value).__name__}); allowed: {words}"
            )
        if isinstance(value, float) and math.isnan(value):
            raise ValueError(f"{source}: [{controller}] {key} = nan; allowed: {words}")
        values[key] = float(value) if float in types and not isinstance(value, bool) else value
        if not _in_range(fields[key], value):
            raise ValueError(
                f"{source}: [{controller}] {key} = {value!r} is out of range; allowed: {words}"
            )
    try:
        return params_type(**values)
    except ValueError as exc:  # a relation between fields (hysteresis < tol)
        raise ValueError(f"{source}: [{controller}] {exc}") from None


#: Most bytes a gain file may hold (a table of a few gains is a few hundred bytes).
MAX_GAINS_TOML_BYTES = 65536


def read_gains(path: str | Path, controller: str) -> ControllerParams:
    """The parameter set of ``controller`` from a gain file (see :func:`parse_gains`).

    Read as the robot TOML is (:meth:`toolbox.params.RobotParams.from_toml`): a regular file
    (a FIFO is refused before it is opened) of at most :data:`MAX_GAINS_TOML_BYTES`, UTF-8.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    controller : str
        Registry name.

    Returns
    -------
    ControllerParams
        The table's fields, SPEC's defaults for the others.

    Raises
    ------
    ValueError
        As :func:`parse_gains`, and on a file that does not exist, is not a regular file, is
        too large or cannot be read (naming it).
    """
    p = Path(path)
    where = f"gain file {str(p)!r}"
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise ValueError(f"{where} cannot be read: it is {kind}")
        with p.open("rb") as stream:
            raw = stream.read(MAX_GAINS_TOML_BYTES + 1)
        if len(raw) > MAX_GAINS_TOML_BYTES:
            raise ValueError(f"{where} holds more than {MAX_GAINS_TOML_BYTES:,} bytes")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"{where} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where} cannot be read: {exc}") from None
    return parse_gains(text, controller, where)


def gains_toml(params: ControllerParams, comment: str = "") -> str:
    """A gain file's text for one parameter set: its table and every field.

    Parameters
    ----------
    params : ControllerParams
        The gains.
    comment : str
        Lines written above the table as ``#`` comments.

    Returns
    -------
    str
        TOML that :func:`parse_gains` reads back to ``params``.

    Examples
    --------
    >>> from toolbox.params import PParams
    >>> print(gains_toml(PParams(kp_lin=1.5)))
    [p]
    kp_lin = 1.5
    kp_ang = 2.5
    <BLANKLINE>
    """
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines.append(f"[{params.name}]")
    for f in dataclasses.fields(params):  # type: ignore[arg-type]
        value = getattr(params, f.name)
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, str):
            text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        else:
            text = repr(float(value)) if isinstance(value, float) else str(int(value))
        lines.append(f"{f.name} = {text}")
    return "\n".join(lines) + "\n"
