"""The one cache of built Functions: keyed by what they are built from, one eviction rule."""

from __future__ import annotations

import pytest

from toolbox import cache
from toolbox.cache import cache_info, cached, clear_cache


def test_a_key_is_built_once_and_then_found():
    calls = []
    key = ("test-built-once", object())
    for _ in range(3):
        assert cached(key, lambda: calls.append(1) or "value") == "value"
    assert calls == [1]


def test_none_is_a_value_that_is_kept():
    # A compile that finds no compiler stores None: it must not be retried on every call.
    calls = []
    key = ("test-none",)
    clear_cache("test-none")
    assert cached(key, lambda: calls.append(1)) is None
    assert cached(key, lambda: calls.append(1)) is None
    assert calls == [1]


def test_the_least_recently_used_entry_is_dropped_beyond_the_bound(monkeypatch):
    monkeypatch.setattr(cache, "MAX_ENTRIES", 3)
    clear_cache()
    for i in range(3):
        cached(("lru", i), lambda i=i: i)
    cached(("lru", 0), lambda: "rebuilt")  # a hit: 0 is now the most recent
    before = cache_info()["evictions"]
    cached(("lru", 3), lambda: 3)  # over the bound: 1, the least recent, goes
    assert cache_info()["entries"] == 3 and cache_info()["evictions"] == before + 1
    assert cached(("lru", 0), lambda: "rebuilt") == 0
    assert cached(("lru", 1), lambda: "rebuilt") == "rebuilt"
    clear_cache()


def test_clearing_one_tag_keeps_the_others():
    cached(("tag-a", 1), lambda: "a")
    cached(("tag-b", 1), lambda: "b")
    clear_cache("tag-a")
    assert cached(("tag-a", 1), lambda: "again") == "again"
    assert cached(("tag-b", 1), lambda: "again") == "b"


@pytest.mark.parametrize("key", [(), "law", (["not", "hashable"],)])
def test_a_key_that_is_not_a_hashable_tuple_is_refused(key):
    with pytest.raises(TypeError, match="cached: key must be"):
        cached(key, lambda: None)
