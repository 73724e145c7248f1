"""Bifurcation diagrams by numerical integration (the paper's Fig. 12).

A sweep in Lambda that records, after a transient, ``points`` samples of the Poincare map (the
state once per excitation period T = 2 pi q / Lambda) and classifies each Lambda by the smallest
period m <= max_period with |x_{k+m} - x_k| <= period_tol * scale on the map (0: not periodic,
shown as "C", chaotic or quasi-periodic, or periodic above max_period).

Each Lambda starts from the last state of the previous one, so the sweep follows one attractor.
To follow the *upper* branch of a primary resonance (Fig. 11(a)), every chunk of the range starts
from the HBM period-1 solution of largest p1_rms at its first Lambda (``start_from =
"hbm_upper"``; the branch comes from the study's [continuation]), converted to a state at t = 0.
Chunks are fixed by the study file, not by --jobs, so the results do not depend on how many
workers ran them.

Files: ``results/branch.*`` (the HBM start branch), ``results/chunks/chunk_<k>_periods.csv`` and
``_poincare.csv`` per chunk, merged into ``results/bifurcation.csv`` (Lambda, period, p1_min,
p1_max, n_distinct) and ``results/poincare.csv`` (long format: Lambda, k, p1, p2, v1, v2) when the
merge stage runs; the HB overlay (period-1 branch and the period-2, 4 branches switched from it)
goes to ``results/overlay_branches.csv`` (the overlay stage). The figures stage only reads them.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gearhbm.results.poincare_table import poincare_table
from gearhbm.io import atomic_write_bytes, read_csv, sha256_file, write_csv
from gearhbm.numerics.branch_switching import subharmonic_branches
from gearhbm.numerics.poincare import poincare_sweep, upper_state
from gearhbm.progress import log
from gearhbm.results.records import Branch
from gearhbm.study.config import StudyConfig, build_model

RESULTS = "results"
MERGED = (f"{RESULTS}/bifurcation.csv", f"{RESULTS}/poincare.csv")
OVERLAY = f"{RESULTS}/overlay_branches.csv"


def chunk_grids(bif) -> list[np.ndarray]:
    """The Lambda grid split into bif.chunks contiguous pieces, each in sweep order."""
    grid = bif.grid()
    grid = grid[::-1] if bif.direction == "down" else grid
    return [g for g in np.array_split(grid, bif.chunks) if g.size]


def _tables(res: dict, n_mesh: int) -> tuple[dict, dict]:
    lam, per, P = res["Lambda"], res["period"], res["poincare"]
    npts = P.shape[1]
    distinct = [int(np.unique(np.round(p[:, 0] / max(np.max(np.abs(p[:, 0])), 1e-300), 6)).size) for p in P]
    periods = {"Lambda": lam, "period": per, "p1_min": P[:, :, 0].min(axis=1),
               "p1_max": P[:, :, 0].max(axis=1), "n_distinct": np.array(distinct)}
    points = {"Lambda": np.repeat(lam, npts), "k": np.tile(np.arange(npts), lam.size)}
    for j in range(n_mesh):
        points[f"p{j + 1}"] = P[:, :, j].ravel()
    for j in range(n_mesh):
        points[f"v{j + 1}"] = P[:, :, n_mesh + j].ravel()
    return periods, points


# --- tasks (run in workers through gearhbm.study.executors) -----------------------------------------
def compute_chunk(config: dict, directory: str, k: int, lams: list, show: bool = True) -> dict:
    """One chunk of the bifurcation diagram into results/chunks/chunk_<k>_*.csv."""
    t0 = time.perf_counter()
    cfg = StudyConfig.from_dict(config)
    bif = cfg.bifurcation
    model = build_model(cfg, smoothing=0.0)
    d = Path(directory)
    y0, start = None, "rest"
    if bif.start_from == "hbm_upper":
        branch = Branch.load(d / RESULTS / "branch")
        q = model.params.mesh_ratio.denominator if model.n_mesh == 2 else 1
        y0 = upper_state(branch, float(lams[0]), q)
        start = "hbm_upper" if y0 is not None else "rest (the HBM branch does not reach the first Lambda)"
    step = max(1, len(lams) // 10)

    def report(i, n, L):
        if show and (i % step == 0 or i == n):
            log(f"  chunk {k}: Lambda = {L:.4f} ({i}/{n}, {time.perf_counter() - t0:.0f} s)")

    res = poincare_sweep(model, lams, y0=y0, transient_periods=bif.transient_periods, points=bif.points,
                         max_period=bif.max_period, period_tol=bif.period_tol, rtol=bif.rtol, atol=bif.atol,
                         progress=report)
    periods, points = _tables(res, model.n_mesh)
    outs = [f"{RESULTS}/chunks/chunk_{k}_periods.csv", f"{RESULTS}/chunks/chunk_{k}_poincare.csv"]
    write_csv(d / outs[0], periods)
    write_csv(d / outs[1], points)
    counts = {str(m): int(np.sum(res["period"] == m)) for m in sorted(set(res["period"].tolist()))}
    return {"status": "completed", "info": {"points": len(lams), "start": start, "periods": counts},
            "outputs": {r: sha256_file(d / r) for r in outs}, "wall_time_s": round(time.perf_counter() - t0, 3)}


# --- merge, overlay, figure ------------------------------------------------------------------------
def merged_tables(cfg, directory: Path) -> tuple[dict, dict]:
    """All chunks' periods and Poincare points, sorted by Lambda."""
    per, pts = [], []
    for k in range(1, len(chunk_grids(cfg.bifurcation)) + 1):
        per.append(read_csv(directory / RESULTS / "chunks" / f"chunk_{k}_periods.csv"))
        pts.append(read_csv(directory / RESULTS / "chunks" / f"chunk_{k}_poincare.csv"))

    def cat(tables, key):
        cols = {c: np.concatenate([np.asarray(t[c]) for t in tables]) for c in tables[0]}
        order = np.argsort(cols[key], kind="stable")
        return {c: v[order] for c, v in cols.items()}
    return cat(per, "Lambda"), cat(pts, "Lambda")


def write_merged(cfg, directory: Path) -> tuple[list[str], tuple[dict, dict]]:
    """results/bifurcation.csv and poincare.csv from the chunks."""
    periods, points = merged_tables(cfg, directory)
    write_csv(directory / MERGED[0], periods)
    write_csv(directory / MERGED[1], points)
    return list(MERGED), (periods, points)


def overlay_branches(cfg, directory: Path) -> dict:
    """The start branch and the period-2 (4, ...) branches switched from its period doublings
    inside the diagram's range, as Poincare values p(t = k T) (the HB overlay of Fig. 12)."""
    bif = cfg.bifurcation
    model = build_model(cfg)
    p1 = Branch.load(directory / RESULTS / "branch")
    subs = subharmonic_branches(model, p1, harmonics=bif.overlay_harmonics, time_points=bif.overlay_time_points,
                                depth=bif.overlay_depth, bounds=(bif.start, bif.stop),
                                stability=cfg.stability.make_options(), both=False)
    return poincare_table([p1] + [b for b in subs if len(b) > 1])


def draw_bifurcation_figure(cfg, directory: Path, overlay: bool) -> list[str]:
    """Fig. 12 from results/bifurcation.csv, poincare.csv (and overlay_branches.csv)."""
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    periods = read_csv(directory / MERGED[0])
    points = read_csv(directory / MERGED[1])
    table = read_csv(directory / OVERLAY) if overlay else None
    bif = cfg.bifurcation
    fig = plotting.figure_bifurcation(periods, points, panels=bif.panels, title=cfg.study.name, overlay=table)
    rel = f"figures/{cfg.figures.names.get('bifurcation', 'bifurcation')}.{cfg.figures.format}"
    atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, cfg.figures.format, cfg.figures.dpi))
    return [rel]
