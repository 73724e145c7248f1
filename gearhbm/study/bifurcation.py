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
figures are drawn.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gearhbm.io import read_csv, sha256_file, sha256_text, write_csv
from gearhbm.progress import log

RESULTS = "results"


from gearhbm.numerics.poincare import poincare_sweep, upper_state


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


# --- tasks (run in workers through gearhbm.cases) ----------------------------------------------------
def compute_start_branch(config: dict, directory: str) -> dict:
    """The HBM branch the chunks start from (results/branch.*)."""
    from gearhbm.study.config import StudyConfig
    from gearhbm.study.runner import _run_hbm
    t0 = time.perf_counter()
    cfg = StudyConfig.from_dict(config)
    info, outs, outcome = _run_hbm(cfg, Path(directory), False)
    d = Path(directory)
    return {"status": outcome, "info": {"hbm": info}, "outputs": {r: sha256_file(d / r) for r in outs},
            "wall_time_s": round(time.perf_counter() - t0, 3)}


def compute_chunk(config: dict, directory: str, k: int, lams: list, show: bool = True) -> dict:
    """One chunk of the bifurcation diagram into results/chunks/chunk_<k>_*.csv."""
    from gearhbm.study.config import StudyConfig, build_model
    from gearhbm.results.records import Branch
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


def bifurcation_phases(cfg, directory: Path, show: bool = True) -> list[list]:
    """[[start branch task], [chunk tasks]]: the chunks need the branch first (``show``: the
    chunks report their progress)."""
    from gearhbm.study.cases import Task
    bif = cfg.bifurcation
    conf = cfg.to_dict()
    phases = []
    hbm_hash = cfg.section_hash("model", "hbm", "continuation", "stability")
    if bif.start_from == "hbm_upper":
        phases.append([Task("hbm", hbm_hash, compute_start_branch, (conf, str(directory)))])
    chunks = []
    for k, g in enumerate(chunk_grids(bif), 1):
        h = sha256_text(f"{hbm_hash if bif.start_from == 'hbm_upper' else ''}|{bif.to_dict()}|{k}|"
                        f"{cfg.section_hash('model')}")
        chunks.append(Task(f"chunk:{k}", h, compute_chunk, (conf, str(directory), k, g.tolist(), show)))
    phases.append(chunks)
    return phases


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


def _overlay_branches(cfg, directory: Path) -> dict:
    """The start branch and the period-2 (4, ...) branches switched from its period doublings
    inside the diagram's range, as Poincare values p(t = k T) (issue: overlay on Fig. 12)."""
    from gearhbm.numerics.branch_switching import subharmonic_branches
    from gearhbm.study.config import build_model
    from gearhbm.results.records import Branch
    from gearhbm.plotting import poincare_table
    bif = cfg.bifurcation
    model = build_model(cfg)
    p1 = Branch.load(directory / RESULTS / "branch")
    subs = subharmonic_branches(model, p1, harmonics=bif.overlay_harmonics, time_points=bif.overlay_time_points,
                                depth=bif.overlay_depth, bounds=(bif.start, bif.stop),
                                stability=cfg.stability.make_options(), both=False)
    return poincare_table([p1] + [b for b in subs if len(b) > 1])


def draw_bifurcation_figures(cfg, directory: Path) -> list[str]:
    """Merge the chunks into results/bifurcation.csv and poincare.csv; draw Fig. 12."""
    from gearhbm import plotting
    from gearhbm.io import atomic_write_bytes
    periods, points = merged_tables(cfg, directory)
    outs = [f"{RESULTS}/bifurcation.csv", f"{RESULTS}/poincare.csv"]
    write_csv(directory / outs[0], periods)
    write_csv(directory / outs[1], points)
    overlay = None
    bif = cfg.bifurcation
    if bif.overlay_depth > 0 and (directory / RESULTS / "branch.npz").is_file():
        overlay = _overlay_branches(cfg, directory)
        write_csv(directory / RESULTS / "overlay_branches.csv", overlay)
        outs.append(f"{RESULTS}/overlay_branches.csv")
    fig = plotting.figure_bifurcation(periods, points, panels=bif.panels, title=cfg.study.name, overlay=overlay)
    rel = f"figures/{cfg.figures.names.get('bifurcation', 'bifurcation')}.{cfg.figures.format}"
    atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, cfg.figures.format, cfg.figures.dpi))
    return outs + [rel]
