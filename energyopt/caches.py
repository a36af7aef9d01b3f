"""Bounded process-level caches: a long-running process (a sweep over many robots, the online twin) keeps at most
a fixed number of entries of each cache, the oldest dropped first."""

from __future__ import annotations

from typing import Any, TypeVar

V = TypeVar("V")

#: entries per cache (compiled steps and runners are a few MB each; parsed files, warnings: small)
DEFAULT_LIMIT = 64


def remember(cache: dict, key: Any, value: V, limit: int = DEFAULT_LIMIT) -> V:
    """Store ``value`` under ``key`` in ``cache``, first dropping the oldest entries beyond ``limit - 1``;
    returns ``value``."""
    while len(cache) >= limit:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value
