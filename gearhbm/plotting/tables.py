"""What the plotting functions accept: results objects, CSV paths or dicts of columns."""
from __future__ import annotations

import numpy as np

from gearhbm.io import read_csv


def columns(obj, rms_harmonics: int = 3) -> dict:
    """Dict of columns of a Branch, SweepResult, CSV path or dict (returned as is)."""
    if obj is None:
        return {}
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, "special_points"):          # Branch
        return obj.table(rms_harmonics)
    if hasattr(obj, "table"):                   # SweepResult
        return obj.table()
    return read_csv(obj)


def special_rows(obj, parameter: str = "Lambda") -> list[dict]:
    """Special points as rows: a Branch, a list of rows, or special_points.csv columns."""
    if obj is None:
        return []
    if hasattr(obj, "special_points"):
        return [sp.as_row(obj.parameter, obj.n_mesh) for sp in obj.special_points]
    if isinstance(obj, list):
        return obj
    cols = columns(obj)
    n = len(cols.get("kind", []))
    return [{k: v[i] for k, v in cols.items()} for i in range(n)]


def stability_runs(stable: np.ndarray, branch: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index ranges of constant stability within one branch id (stop exclusive)."""
    n = len(stable)
    if n == 0:
        return []
    cut = np.flatnonzero((stable[1:] != stable[:-1]) | (branch[1:] != branch[:-1])) + 1
    edges = np.concatenate([[0], cut, [n]])
    return list(zip(edges[:-1], edges[1:]))


def joined_runs(flags) -> list[tuple[int, int]]:
    """(first, last) index of each run of equal values; consecutive runs share their end point,
    so the drawn pieces of a curve touch."""
    flags = np.asarray(flags)
    cut = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    edges = np.concatenate([[0], cut, [len(flags)]])
    return [(int(a), int(min(b, len(flags) - 1))) for a, b in zip(edges[:-1], edges[1:])]
