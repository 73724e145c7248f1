"""One registry of the in-process caches of built CasADi functions, so they can be cleared together.

A module that keeps built functions registers its cache here at import
(``FLOQUET_CACHE = caches.register("floquet", {})``); :func:`clear` empties every registered one
(tests, benchmarks of the cold path, a notebook that changed a model in place).
"""
from __future__ import annotations

from collections.abc import MutableMapping

_REGISTRY: dict[str, MutableMapping] = {}


def register(name: str, cache: MutableMapping) -> MutableMapping:
    """Register ``cache`` under ``name`` and return it (one name, one cache)."""
    if name in _REGISTRY and _REGISTRY[name] is not cache:
        raise ValueError(f"a cache named {name!r} is registered already")
    _REGISTRY[name] = cache
    return cache


def clear(name: str | None = None) -> None:
    """Empty every registered cache, or the one called ``name``."""
    for key, cache in _REGISTRY.items():
        if name is None or key == name:
            cache.clear()


def sizes() -> dict[str, int]:
    """Entries per registered cache (for ``gearhbm cache info`` and tests)."""
    return {key: len(cache) for key, cache in _REGISTRY.items()}
