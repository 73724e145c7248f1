"""Checks of user-given values: each names the field and the valid range in a one-line ConfigError.

The type tests (``is_int``, ``is_number``) are shared with the library option classes; the
checks (``number``, ``integer``, ``string``, ...) are the building blocks of the study-file
schema. In both, a bool is not a number (TOML ``true`` must not pass for 1).
"""
from __future__ import annotations

import difflib
import math

import numpy as np

from gearhbm.errors import ConfigError


def is_int(v) -> bool:
    """A Python or NumPy integer, not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def is_number(v) -> bool:
    """A Python int or float, not a bool (what TOML gives for a number)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def suggest(key, known) -> str:
    """`` (did you mean 'x'?)`` for the closest of `known`, or an empty string."""
    best = difflib.get_close_matches(key, list(known), n=1, cutoff=0.5)
    return f" (did you mean {best[0]!r}?)" if best else ""


def check_keys(section: str, table: dict, known) -> None:
    """ConfigError on the first key of `table` not in `known` (with a suggestion)."""
    known = tuple(known)
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{section}.{key}" if section else key, value,
                              f"a key of [{section}]: {', '.join(known)}{suggest(key, known)}"
                              if section else f"a section {', '.join(known)}{suggest(key, known)}")


def range_text(gt=None, ge=None, lt=None, le=None) -> str:
    """`` > 0 and < 1`` (empty without bounds)."""
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    return (" " + " and ".join(parts)) if parts else ""


def number(name, v, *, gt=None, ge=None, lt=None, le=None, finite=True) -> float:
    """A finite number within the bounds, as float."""
    if not is_number(v):
        raise ConfigError(name, v, "a number" + range_text(gt, ge, lt, le))
    v = float(v)
    if (finite and not math.isfinite(v)) or (gt is not None and not v > gt) or \
            (ge is not None and not v >= ge) or (lt is not None and not v < lt) or \
            (le is not None and not v <= le):
        raise ConfigError(name, v, "a finite number" + range_text(gt, ge, lt, le))
    return v


def integer(name, v, *, ge=None, le=None) -> int:
    """An integer (not a bool, not 3.0) within the bounds."""
    if not isinstance(v, int) or isinstance(v, bool) or (ge is not None and v < ge) or \
            (le is not None and v > le):
        rng = " and ".join(x for x in (f">= {ge}" if ge is not None else "",
                                       f"<= {le}" if le is not None else "") if x)
        raise ConfigError(name, v, "an integer" + (f" {rng}" if rng else ""))
    return int(v)


def string(name, v, choices=None) -> str:
    """A string, one of `choices` if given (with a did-you-mean hint)."""
    if not isinstance(v, str) or (choices is not None and v not in choices):
        valid = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"
        extra = suggest(v, choices) if choices and isinstance(v, str) else ""
        raise ConfigError(name, v, valid + extra)
    return v


def boolean(name, v) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(name, v, "true or false")
    return v


def table(name, v) -> dict:
    if not isinstance(v, dict):
        raise ConfigError(name, v, "a table ([section] or {key = value})")
    return v


def numbers(name, v):
    """A number or a (nested) list of numbers, returned with every number as float.

    NumPy would quietly turn the string "1.0" into a number, so leaves are checked here.
    """
    if isinstance(v, list):
        return [numbers(name, x) for x in v]
    if not is_number(v):
        raise ConfigError(name, v, "numbers (or lists of numbers), not strings or booleans")
    if not math.isfinite(float(v)):
        raise ConfigError(name, v, "finite numbers")
    return float(v)
