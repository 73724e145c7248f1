"""``gearhbm verify``: rerun a stored study in a temporary folder and compare its tables."""
from __future__ import annotations

import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from gearhbm.io import read_csv
from gearhbm.study.config import STUDY_FILE
from gearhbm.study.manifest import StudyError, read_manifest
from gearhbm.study.runner import load_config, run_study
from gearhbm.study.stages.base import RESULTS

# Columns that record how long something took, not what it computed (a rerun differs there).
TIMING_COLUMNS = ("wall_time_s",)
# A number written in a text cell ("0.8354;1.5339" fold lists, "1.7364-2.0548" bands).
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def text_numbers_diff(stored, new):
    """Largest difference of the numbers written in two text columns, relative to the largest
    |number| of the stored column, or None when the texts differ otherwise (another count of
    numbers, other words or separators: a discrete change)."""
    if len(stored) != len(new):
        return None
    old_nums, new_nums = [], []
    for a, b in zip(stored.astype(str), new.astype(str)):
        if NUMBER.sub("#", a) != NUMBER.sub("#", b):
            return None
        old_nums += [float(v) for v in NUMBER.findall(a)]
        new_nums += [float(v) for v in NUMBER.findall(b)]
    if not old_nums:
        return 0.0
    old_nums, new_nums = np.array(old_nums), np.array(new_nums)
    scale = max(float(np.max(np.abs(old_nums))), 1e-300)
    return float(np.max(np.abs(old_nums - new_nums))) / scale


def compare_tables(stored: dict, new: dict, rtol: float = 1e-6, ignore=()) -> dict:
    """Compare two CSV tables column by column.

    Numbers agree when |new - stored| <= rtol * max(|stored| over the column, 1e-12 ... ) i.e. a
    relative tolerance on the column's scale (values near zero, such as imaginary parts of
    real multipliers, are judged against the column, not against themselves); NaN equals NaN.
    Text columns must be equal, except the numbers written in them (fold lists, bands), which
    are judged the same way against the largest number of the column.
    """
    out = {"ok": True, "rows": None, "max_rel_diff": 0.0, "worst_column": None, "message": ""}
    if list(stored) != list(new):
        missing = [c for c in stored if c not in new]
        extra = [c for c in new if c not in stored]
        out.update(ok=False, message=f"columns differ (missing {missing}, extra {extra})")
        return out
    n_old = len(next(iter(stored.values()))) if stored else 0
    n_new = len(next(iter(new.values()))) if new else 0
    out["rows"] = n_old
    if n_old != n_new:
        out.update(ok=False, message=f"{n_new} rows instead of {n_old}")
        return out
    for col in stored:
        if col in ignore:
            continue
        a, b = stored[col], new[col]
        if a.dtype == object or b.dtype == object:
            if not np.array_equal(a.astype(str), b.astype(str)):
                d = text_numbers_diff(a, b)
                if d is None:
                    bad = int(np.argmax(a.astype(str) != b.astype(str)))
                    out.update(ok=False, worst_column=col, message=f"column {col} differs at row {bad}")
                    return out
                if d > out["max_rel_diff"]:
                    out.update(max_rel_diff=d, worst_column=col)
            continue
        scale = max(float(np.nanmax(np.abs(a))) if np.any(np.isfinite(a)) else 0.0, 1e-300)
        nan_mismatch = np.isnan(a) != np.isnan(b)
        diff = np.where(np.isnan(a) | np.isnan(b), 0.0, np.abs(a - b)) / scale
        if nan_mismatch.any():
            out.update(ok=False, worst_column=col, message=f"column {col}: NaN at different rows")
            return out
        d = float(np.max(diff)) if diff.size else 0.0
        if d > out["max_rel_diff"]:
            out.update(max_rel_diff=d, worst_column=col)
    if out["max_rel_diff"] > rtol:
        out.update(ok=False, message=f"column {out['worst_column']} differs by {out['max_rel_diff']:.3g} "
                                     f"of its scale (rtol {rtol:g})")
    return out


def verify_study(directory, rtol: float = 1e-6, progress: bool = False, jobs: int = 1) -> dict:
    """Rerun a stored study in a temporary folder and compare every stored CSV with the new one.

    Single-case studies rerun only the parts with stored results; other kinds rerun everything
    (``jobs`` worker processes) and compare every stored CSV of every case (a case folder that is
    not on disk, e.g. not committed, is not compared). Figures are not compared (they depend on
    the fonts and the renderer), nor are wall-time columns. Returns a report
    ``{"ok", "rtol", "files": {name: {...}}, ...}``.
    """
    cfg = load_config(directory)
    directory = cfg.path.parent
    res = directory / RESULTS
    stored = sorted(p.relative_to(res).as_posix() for p in res.rglob("*.csv")) if res.is_dir() else []
    # Only what the study's stages wrote (the manifest says which): a CSV a side script put in
    # results/ (e.g. a convergence table) is not the study's to reproduce.
    outputs = read_manifest(directory).get("outputs") or {}
    if outputs:
        stored = [n for n in stored if f"{RESULTS}/{n}" in outputs]
    # The wall times and workers of a multi-case run are a record of the run, not a result
    # (timing.json now; results/timing.csv in folders written before it).
    stored = [n for n in stored if n != "timing.csv"]
    if not stored:
        raise StudyError(f"{directory} has no stored results/*.csv to verify (run it first)")
    has_hbm = "branch.csv" in stored
    has_ni = any(n.startswith("sweep_") for n in stored)
    only = None if (cfg.kind != "single" or (has_hbm and has_ni)) else ("hbm" if has_hbm else "ni")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gearhbm-verify-") as tmp:
        tmp = Path(tmp)
        shutil.copy2(cfg.path, tmp / STUDY_FILE)
        manifest = run_study(tmp, only=only, force=True, progress=progress, figures=False, jobs=jobs)
        files = {}
        for name in stored:
            new_path = tmp / RESULTS / name
            if not new_path.is_file():
                files[name] = {"ok": False, "message": "not produced by the rerun"}
                continue
            files[name] = compare_tables(read_csv(directory / RESULTS / name), read_csv(new_path), rtol,
                                         ignore=TIMING_COLUMNS)
    ok = all(f["ok"] for f in files.values()) and manifest["status"] == "completed"
    return {"ok": ok, "rtol": rtol, "directory": str(directory), "files": files,
            "rerun_status": manifest["status"], "wall_time_s": round(time.perf_counter() - t0, 3),
            "stages": {k: v.get("status") for k, v in manifest["stages"].items()}}
