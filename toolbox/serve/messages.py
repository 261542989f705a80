"""The live page's messages, checked: untrusted JSON in, a refusal naming the field out.

Every message of the HTTP API and of the WebSocket passes :func:`parse` and then
:func:`check`; nothing reaches the loop that is not a finite number, a known name or a
gain within its declared range. A refusal is a :class:`MessageError` whose text names the
field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["KINDS", "MAX_BYTES", "SPEED_RANGE", "MessageError", "check", "parse"]

#: Largest message accepted [bytes] (HTTP body or WebSocket text).
MAX_BYTES = 65536
#: Playback speeds, relative to real time (SPEC §11's page: 0.25× to 8×).
SPEED_RANGE = (0.25, 8.0)
#: The messages and their fields: ``target``, ``config``, ``reset``, ``pause``, ``step``,
#: ``speed``, ``save``.
KINDS: dict[str, tuple[str, ...]] = {
    "target": ("x", "y"),
    "config": ("scenario", "controller", "filter", "gains"),
    "reset": (),
    "pause": ("paused",),
    "step": (),
    "speed": ("speed",),
    "save": (),
}


class MessageError(ValueError):
    """A refused message; :attr:`field` names what was wrong in it.

    Parameters
    ----------
    field : str
        The field (``"x"``, ``"gains.kp_lin"``, ``"body"`` for the message as a whole).
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def _no_constant(name: str) -> Any:
    raise MessageError("body", f"{name} is not a JSON number (finite numbers only)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise MessageError("body", f"{text} overflows a float (finite numbers only)")
    return value


def parse(text: str | bytes) -> dict[str, Any]:
    """The JSON object of a message, refused if it is not one.

    Parameters
    ----------
    text : str or bytes
        The message (UTF-8), at most :data:`MAX_BYTES`.

    Returns
    -------
    dict
        The object.

    Raises
    ------
    MessageError
        On a message too large, not UTF-8, not JSON, nested too deeply, holding NaN or an
        infinity, or not an object.

    Examples
    --------
    >>> parse('{"x": 1.5, "y": 2}')
    {'x': 1.5, 'y': 2}
    >>> parse('{"x": NaN}')
    Traceback (most recent call last):
    ...
    toolbox.serve.messages.MessageError: body: NaN is not a JSON number (finite numbers only)
    """
    if len(text) > MAX_BYTES:
        raise MessageError("body", f"larger than {MAX_BYTES} bytes ({len(text)})")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise MessageError("body", "is not UTF-8 text") from None
    try:
        value = json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except MessageError:
        raise
    except RecursionError:
        raise MessageError("body", "is nested too deeply") from None
    except ValueError as exc:  # json.JSONDecodeError, a huge integer literal
        raise MessageError("body", f"is not JSON ({exc})") from None
    if not isinstance(value, dict):
        raise MessageError("body", f"must be a JSON object, got {type(value).__name__}")
    return value


def _number(message: Mapping[str, Any], key: str, lo: float, hi: float) -> float:
    value = message.get(key)
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or not lo <= value <= hi
    ):
        raise MessageError(key, f"must be a finite number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _name(message: Mapping[str, Any], key: str, allowed: Any) -> str | None:
    value = message.get(key)
    if value is None:
        return None
    if not isinstance(value, str) or value not in allowed:
        shown = repr(value) if len(repr(value)) < 80 else repr(value)[:77] + "..."
        raise MessageError(key, f"must be one of {', '.join(allowed)}, got {shown}")
    return value


def check(kind: str, message: Mapping[str, Any], *, bound: float = 1e6) -> dict[str, Any]:
    """The checked fields of a message of ``kind`` (:data:`KINDS`).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    message : mapping
        The parsed message (a ``type`` key, the WebSocket's, is ignored).
    bound : float
        Largest ``|x|`` and ``|y|`` of a target [m] (``SimParams.position_bound``).

    Returns
    -------
    dict
        ``target``: ``x``, ``y``; ``config``: ``scenario``, ``controller``, ``filter`` (None
        when not given) and ``gains`` (a dict of numbers, checked against the controller's
        parameter class by the session); ``pause``: ``paused``; ``speed``: ``speed``.

    Raises
    ------
    MessageError
        On an unknown kind or field, or a value of the wrong type or out of range.

    Examples
    --------
    >>> check("target", {"x": 1, "y": -2.5})
    {'x': 1.0, 'y': -2.5}
    >>> check("speed", {"speed": 20})
    Traceback (most recent call last):
    ...
    toolbox.serve.messages.MessageError: speed: must be a finite number in [0.25, 8], got 20
    """
    from toolbox.avoidance import FILTERS
    from toolbox.controllers import CONTROLLERS
    from toolbox.world import scenario_names

    if kind not in KINDS:
        raise MessageError("type", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    unknown = sorted(k for k in message if k not in KINDS[kind] and k != "type")
    if unknown:
        shown = unknown[0] if len(unknown[0]) < 40 else unknown[0][:37] + "..."
        raise MessageError(
            shown, f"is no field of a {kind} message (fields: {', '.join(KINDS[kind]) or 'none'})"
        )
    if kind == "target":
        return {
            "x": _number(message, "x", -bound, bound),
            "y": _number(message, "y", -bound, bound),
        }
    if kind == "speed":
        return {"speed": _number(message, "speed", *SPEED_RANGE)}
    if kind == "pause":
        if not isinstance(message.get("paused"), bool):
            raise MessageError("paused", f"must be true or false, got {message.get('paused')!r}")
        return {"paused": message["paused"]}
    if kind != "config":
        return {}
    out: dict[str, Any] = {
        "scenario": _name(message, "scenario", scenario_names()),
        "controller": _name(message, "controller", list(CONTROLLERS)),
        "filter": _name(message, "filter", list(FILTERS)),
        "gains": None,
    }
    gains = message.get("gains")
    if gains is not None:
        if not isinstance(gains, dict):
            raise MessageError("gains", f"must be an object of numbers, got {type(gains).__name__}")
        for key, value in gains.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MessageError(f"gains.{key}"[:60], f"must be a number, got {value!r}"[:120])
        out["gains"] = dict(gains)
    return out


def gains_params(params_type: type, base: Any, gains: Mapping[str, float]) -> Any:
    """``base`` (a parameter set of ``params_type``) with ``gains`` replaced, checked.

    Parameters
    ----------
    params_type : type
        The controller's parameter class.
    base : object or None
        The set to start from; the class's defaults when None.
    gains : mapping of str to float
        Field to value.

    Returns
    -------
    object
        A new parameter set.

    Raises
    ------
    MessageError
        On a field the class does not have, or a value its checks refuse.
    """
    names = [f.name for f in dataclasses.fields(params_type)]
    for key in gains:
        if key not in names:
            raise MessageError(
                f"gains.{key}"[:60], f"is no field of {params_type.__name__} ({', '.join(names)})"
            )
    base = params_type() if base is None or type(base) is not params_type else base
    try:
        return dataclasses.replace(base, **gains)
    except (ValueError, TypeError) as exc:
        key = next(iter(gains), "gains")
        for name in gains:
            if name in str(exc):
                key = name
        raise MessageError(f"gains.{key}", str(exc)) from None
