"""Reactive obstacle-avoidance filters of SPEC §4 and their registry by name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from toolbox.avoidance.base import Filter, PassThrough, PassThroughMemory

__all__ = ["FILTERS", "Filter", "PassThrough", "PassThroughMemory", "make_filter"]

#: Registry: name -> filter factory taking optional parameters.
FILTERS: dict[str, Callable[..., Any]] = {
    "none": lambda params=None: PassThrough(),
}


def make_filter(name: str, params: Any = None) -> Any:
    """Build an avoidance filter from the registry.

    Parameters
    ----------
    name : str
        Registry key, one of :data:`FILTERS`.
    params : optional
        The filter's parameter set; its defaults when omitted.

    Returns
    -------
    Filter
        The filter.

    Examples
    --------
    >>> make_filter("none").name
    'none'
    """
    if name not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {name!r}")
    return FILTERS[name](params)
