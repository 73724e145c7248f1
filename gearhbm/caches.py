"""One registry of the in-process caches of built CasADi functions, so they can be cleared together.

A module that keeps built functions registers its cache here at import
(``FLOQUET_CACHE = caches.register("floquet", {})``); :func:`clear` empties every registered one
(tests, benchmarks of the cold path, a notebook that changed a model in place).
"""
from __future__ import annotations

from collections.abc import Callable, MutableMapping

_REGISTRY: dict[str, MutableMapping] = {}
_ON_CLEAR: dict[str, Callable[[], None]] = {}


def register(name: str, cache: MutableMapping, on_clear: Callable[[], None] | None = None) -> MutableMapping:
    """Register ``cache`` under ``name`` and return it (one name, one cache).

    on_clear : called before the cache is emptied, for state kept beside it (e.g. the Floquet
        kernels record their interpreted time and build times), so clearing through the
        registry and through a module's own ``clear_cache`` is the same thing.
    """
    if name in _REGISTRY and _REGISTRY[name] is not cache:
        raise ValueError(f"a cache named {name!r} is registered already")
    _REGISTRY[name] = cache
    if on_clear is not None:
        _ON_CLEAR[name] = on_clear
    return cache


def clear(name: str | None = None) -> None:
    """Empty every registered cache, or the one called ``name``."""
    for key, cache in _REGISTRY.items():
        if name is None or key == name:
            if key in _ON_CLEAR:
                _ON_CLEAR[key]()
            cache.clear()


def sizes() -> dict[str, int]:
    """Entries per registered cache (for ``gearhbm cache info`` and tests)."""
    return {key: len(cache) for key, cache in _REGISTRY.items()}
