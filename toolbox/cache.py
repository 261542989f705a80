"""The one cache of built CasADi Functions (and what is built with them), with one eviction rule.

Building a Function (a law, its Jacobians, a mapped or compiled copy, a model step) costs
milliseconds to seconds; running it costs microseconds. Every module that builds one keeps it
here, under a key made of what it is built from, never of a name that another object may
carry:

* a controller's law by the class object itself, its sample time and its variant (a class
  redefined under the same name, as re-running a notebook cell gives, is another key and gets
  its own law);
* a derived Function by what it derives from: the law's key, a batch size, a backend, a
  sample time, the model's parameters.

Every key starts with a tag naming what is built (``"law"``, ``"jacobian"``, ...), so keys of
two builders never collide.

The eviction rule, the only one: **least recently used, at most** :data:`MAX_ENTRIES`
**entries**. A lookup that finds its key makes it the most recent; storing a new key beyond
the bound drops the least recently used one. An evicted Function is simply built again on its
next use (and one held by a caller lives on with that caller), so eviction costs time, never
correctness.

Examples
--------
>>> calls = []
>>> def build():
...     calls.append(1)
...     return "built"
>>> cached(("doc-example", 1), build), cached(("doc-example", 1), build), len(calls)
('built', 'built', 1)
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

__all__ = ["MAX_ENTRIES", "cache_info", "cache_keys", "cached", "clear_cache"]

T = TypeVar("T")

#: Most entries the cache holds; beyond it the least recently used one is dropped. A run of
#: every report holds about a hundred (laws, their mapped and compiled copies per batch size,
#: Jacobians, model steps), so the bound is reached only by loops over many batch sizes or
#: redefined classes, which it keeps from growing without end.
MAX_ENTRIES = 512

_ENTRIES: OrderedDict[Hashable, Any] = OrderedDict()
_LOCK = threading.RLock()
_COUNTS = {"hits": 0, "misses": 0, "evictions": 0}


def cached(key: tuple[Hashable, ...], build: Callable[[], T]) -> T:
    """The value stored under ``key``, built by ``build()`` (and stored) when there is none.

    Parameters
    ----------
    key : tuple
        Hashable; its first element a tag naming what is built (``"law"``, ...), the rest
        what the value is built from (class objects, sample times, sizes, ...).
    build : callable
        Called without arguments on a miss; may itself call :func:`cached` (a compiled law
        builds the law first).

    Returns
    -------
    object
        The stored or newly built value (``None`` is a value like any other).

    Raises
    ------
    TypeError
        When ``key`` is not a non-empty tuple, or not hashable.
    """
    if not isinstance(key, tuple) or not key:
        raise TypeError(f"cached: key must be a non-empty tuple, got {key!r}")
    try:
        hash(key)
    except TypeError as err:
        raise TypeError(f"cached: key must be hashable, got {key!r}") from err
    with _LOCK:
        if key in _ENTRIES:
            _ENTRIES.move_to_end(key)
            _COUNTS["hits"] += 1
            return _ENTRIES[key]
        _COUNTS["misses"] += 1
    value = build()  # outside the lock's bookkeeping: a build may take seconds
    with _LOCK:
        _ENTRIES[key] = value
        _ENTRIES.move_to_end(key)
        while len(_ENTRIES) > MAX_ENTRIES:
            _ENTRIES.popitem(last=False)
            _COUNTS["evictions"] += 1
    return value


def clear_cache(tag: str | None = None) -> None:
    """Drop every entry, or those whose key starts with ``tag``.

    Parameters
    ----------
    tag : str, optional
        What to drop (``"law"``, ...); everything when omitted.
    """
    with _LOCK:
        if tag is None:
            _ENTRIES.clear()
        else:
            for key in [k for k in _ENTRIES if k[0] == tag]:  # type: ignore[index]
                del _ENTRIES[key]


def cache_keys(tag: str) -> list[tuple[Hashable, ...]]:
    """The keys held under ``tag``, least recently used first (what is built, for a test).

    Parameters
    ----------
    tag : str
        The builder's tag (``"tick"``, ``"law"``, ...).

    Returns
    -------
    list of tuple
        The keys whose first element is ``tag``.

    Examples
    --------
    >>> _ = cached(("doc-keys", 2), lambda: 0)
    >>> cache_keys("doc-keys")
    [('doc-keys', 2)]
    """
    with _LOCK:
        return [k for k in _ENTRIES if isinstance(k, tuple) and k[0] == tag]


def cache_info() -> dict[str, int]:
    """How full the cache is and how it has been used since the process started.

    Returns
    -------
    dict of str to int
        ``entries``, ``max_entries``, and the counts of ``hits``, ``misses`` and
        ``evictions``.

    Examples
    --------
    >>> cache_info()["max_entries"]
    512
    """
    with _LOCK:
        return {"entries": len(_ENTRIES), "max_entries": MAX_ENTRIES, **_COUNTS}
