"""One summary row per case of a multi-case study, and the stability chart data.

Everything here is computed from a case's ``branch.csv`` and ``special_points.csv`` (12
significant digits), never from in-memory solver state: a row is then the same whether the case
was just computed (locally or on a cluster) or skipped as up to date, and ``results/summary.csv``
is a pure function of the study file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gearhbm.io import read_csv
from gearhbm.results.records import CONTACT_LABELS


def _num(v) -> float:
    return float(np.float64(f"{float(v):.12g}"))


def _join(values) -> str:
    return ";".join(f"{_num(v):.12g}" for v in values)


def _stable(branch: dict) -> np.ndarray:
    return np.asarray(branch.get("stable", np.full(len(branch.get("p1_rms", [])), -1)), dtype=float) == 1


def _pairs(branch: dict):
    """Index pairs (i, i+1) of neighbouring points on the same branch segment."""
    ids = np.asarray(branch.get("branch", np.zeros(len(branch["p1_rms"]))))
    return [i for i in range(len(ids) - 1) if ids[i] == ids[i + 1]]


def stable_intervals(branch: dict, special: dict, parameter: str = "Lambda") -> list[tuple[float, float]]:
    """Parameter intervals along which the branch has a stable point, one per neighbouring pair.

    A pair with one stable end is covered up to the located special point between them (the
    stability change), if there is one. Intervals are not merged: coexisting stable solutions
    give overlapping intervals (see :func:`stable_count`).
    """
    lam = np.asarray(branch[parameter], dtype=float)
    stable = _stable(branch)
    edges = {}
    if special and len(special.get("kind", [])):
        for idx, p in zip(special["index"], special[parameter]):
            edges[int(idx)] = float(p)
    out = []
    for i in _pairs(branch):
        a, b = stable[i], stable[i + 1]
        if a and b:
            out.append(tuple(sorted((lam[i], lam[i + 1]))))
        elif a != b and i in edges:
            s = lam[i] if a else lam[i + 1]
            out.append(tuple(sorted((s, edges[i]))))
    out += [(x, x) for x in lam[stable]]          # isolated stable points count too
    return out


def _union(intervals) -> list[tuple[float, float]]:
    merged = []
    for lo, hi in sorted(intervals):
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def unstable_bands(branch: dict, special: dict, parameter: str = "Lambda", min_width: float = 1e-6):
    """Intervals of the branch's parameter range with no stable period-1 solution."""
    lam = np.asarray(branch[parameter], dtype=float)
    if not len(lam):
        return []
    lo, hi = float(lam.min()), float(lam.max())
    bands, x = [], lo
    for a, b in _union(stable_intervals(branch, special, parameter)):
        if a - x > min_width:
            bands.append((x, a))
        x = max(x, b)
    if hi - x > min_width:
        bands.append((x, hi))
    return bands


def stable_count(branch: dict, special: dict, grid, parameter: str = "Lambda") -> np.ndarray:
    """Number of stable period-1 solutions at each grid value (0: none, 2+: coexistence)."""
    grid = np.asarray(grid, dtype=float)
    count = np.zeros(len(grid), dtype=int)
    for lo, hi in stable_intervals(branch, special, parameter):
        if hi > lo:
            count += (grid >= lo) & (grid < hi)
    return count


def _amplitude(branch: dict, i: int, n_mesh: int) -> float:
    return float(np.sqrt(sum(branch[f"p{m + 1}_rms"][i] ** 2 for m in range(n_mesh))))


def jumps(branch: dict, special: dict, parameter: str = "Lambda", n_mesh: int = 2):
    """(jump-up, jump-down) parameter values: folds where a stable branch ends.

    At a fold between a stable and an unstable point, the stable side is the lower-amplitude
    branch (the response jumps up when it ends) or the upper one (it jumps down). Folds between
    two unstable points are no jump.
    """
    up, down = [], []
    if not special or not len(special.get("kind", [])):
        return up, down
    stable = _stable(branch)
    n = len(stable)
    for kind, idx, p in zip(special["kind"], special["index"], special[parameter]):
        i = int(idx)
        if kind != "fold" or not 0 <= i < n - 1:
            continue
        # The discrete stability change can fall one point past the located fold.
        before, after = list(range(max(0, i - 1), i + 1)), list(range(i + 1, min(n, i + 3)))
        if all(stable[before]) and not all(stable[after]):
            s, u = i, next(j for j in after if not stable[j])
        elif all(stable[after]) and not all(stable[before]):
            s, u = i + 1, next(j for j in reversed(before) if not stable[j])
        else:
            continue
        (up if _amplitude(branch, s, n_mesh) < _amplitude(branch, u, n_mesh) else down).append(float(p))
    return sorted(up), sorted(down)


def _peak(branch: dict, col: str, parameter: str, mask) -> tuple:
    vals = np.where(mask, np.asarray(branch[col], dtype=float), -np.inf)
    if not np.any(mask):
        return "", ""
    i = int(np.argmax(vals))
    return _num(vals[i]), _num(branch[parameter][i])


def _regimes(contact, mask) -> str:
    met = set(np.asarray(contact, dtype=object)[mask].tolist())
    return ";".join(r for r in CONTACT_LABELS if r in met)


def branch_summary(branch: dict, special: dict, parameter: str = "Lambda", n_mesh: int = 2) -> dict:
    """The numerical columns of a case's summary row."""
    stable = _stable(branch)
    every = np.ones(len(stable), dtype=bool)
    row = {"points": len(stable), "unstable_points": int(np.sum(np.asarray(branch.get("stable", []), float) == 0))}
    for m in range(n_mesh):
        col = f"p{m + 1}_rms"
        row[f"p{m + 1}_peak_rms_stable"], row[f"p{m + 1}_peak_{parameter}_stable"] = _peak(branch, col, parameter, stable)
        row[f"p{m + 1}_peak_rms"], row[f"p{m + 1}_peak_{parameter}"] = _peak(branch, col, parameter, every)
    up, down = jumps(branch, special, parameter, n_mesh)
    bands = unstable_bands(branch, special, parameter)
    kinds = list(special.get("kind", [])) if special else []
    row.update(folds=kinds.count("fold"), period_doublings=kinds.count("period_doubling"),
               jump_up=_join(up), jump_down=_join(down),
               unstable_bands=";".join(f"{_num(a):.12g}-{_num(b):.12g}" for a, b in bands),
               unstable_width=_num(sum(b - a for a, b in bands)))
    for m in range(n_mesh):       # engineering columns: branch.csv of a model with gear-train scales
        col = f"dynamic_factor{m + 1}"
        if col in branch:
            row[f"{col}_peak_stable"], _ = _peak(branch, col, parameter, stable)
            row[f"{col}_peak"], _ = _peak(branch, col, parameter, every)
    if "contact" in branch:
        row["contact_regimes"] = _regimes(branch["contact"], every)
        row["contact_regimes_stable"] = _regimes(branch["contact"], stable)
    return row


def read_case(folder: Path) -> tuple[dict, dict]:
    """branch.csv and special_points.csv of a case folder."""
    folder = Path(folder)
    return read_csv(folder / "branch.csv"), read_csv(folder / "special_points.csv")


def numeric_columns(parameter: str = "Lambda", n_mesh: int = 2, engineering: bool = False) -> list[str]:
    """Summary columns that hold one number (the ones a heat map can show); `engineering`: the
    model has gear-train scales, so the peak dynamic factor of every mesh is among them."""
    cols = ["points", "unstable_points"]
    for m in range(1, n_mesh + 1):
        cols += [f"p{m}_peak_rms_stable", f"p{m}_peak_{parameter}_stable", f"p{m}_peak_rms", f"p{m}_peak_{parameter}"]
    if engineering:
        cols += [f"dynamic_factor{m}_peak{s}" for m in range(1, n_mesh + 1) for s in ("_stable", "")]
    return cols + ["folds", "period_doublings", "unstable_width"]


def summary_columns(axes, parameter: str = "Lambda", n_mesh: int = 2, engineering: bool = False) -> list[str]:
    """The header of results/summary.csv: the case, its axis values, its status, its numbers."""
    return (["name", *axes, "status", "solver_status", "message"] + numeric_columns(parameter, n_mesh, engineering)[:-3]
            + ["folds", "period_doublings", "jump_up", "jump_down", "unstable_bands", "unstable_width",
               "contact_regimes", "contact_regimes_stable"])


def grid_of(rows: list[dict], x: str, y: str, column: str):
    """(xs, ys, Z) of a summary column over two axes; NaN where a case failed or is missing."""
    xs = sorted({r[x] for r in rows if isinstance(r.get(x), (int, float))})
    ys = sorted({r[y] for r in rows if isinstance(r.get(y), (int, float))})
    Z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        v = r.get(column)
        if isinstance(v, (int, float)) and r.get(x) in xs and r.get(y) in ys:
            Z[ys.index(r[y]), xs.index(r[x])] = v
    return np.array(xs, float), np.array(ys, float), Z


def chart_cases(rows: list[dict], axis: str, axes: list[str], design: dict) -> list[dict]:
    """The rows of a one-axis slice: the other axes at the design values (or their first values)."""
    others = [a for a in axes if a != axis]
    fixed = {}
    for a in others:
        vals = [r.get(a) for r in rows if r.get(a) != ""]
        fixed[a] = design.get(a, vals[0] if vals else "")
    picked = [r for r in rows if all(r.get(a) == v for a, v in fixed.items())]
    return sorted(picked, key=lambda r: r[axis])
