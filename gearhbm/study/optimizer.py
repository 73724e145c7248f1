"""The work of an optimization study: multistart IPOPT, verification of every optimum, the grid reference."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from gearhbm.errors import ConvergenceError
from gearhbm.io import read_csv, write_json, write_rows_csv, atomic_write_bytes
from gearhbm.design.optimize import response_rows, verify_design
from gearhbm.progress import log
from gearhbm.study.optimization_schema import TRIED, load_optimization

RESULT_FILES = ("results/designs_tried.csv", "results/response_before_after.csv", "results/grid.csv",
                "results/summary.json")
FIGURE_FILES = ("figures/before_after.png", "figures/grid_objective.png")
FIGURE_DPI = 120


class OptimizationConfig:
    """An optimization study as the runner sees it: kind "optimization", its hashes and header."""

    kind = "optimization"

    def __init__(self, study):
        self.optimization = study
        self.path = study.path
        self.study = study.base.study
        self.cases = ()

    def config_hash(self) -> str:
        return self.optimization.config_hash

    def to_dict(self) -> dict:
        return {"base": self.optimization.base.to_dict(), "own": self.optimization.raw}

    def params(self):
        return self.optimization.base.params()

    def manifest_extras(self, directory) -> dict:
        return manifest_extras(directory)


def load_optimization_config(directory) -> OptimizationConfig:
    return OptimizationConfig(load_optimization(directory))       # every ConfigError first


# --- the runner -----------------------------------------------------------------------------------
def _recorded(directory: Path, h: str, name: str) -> list[dict]:
    p = directory / name
    if not p.is_file():
        return []
    cols = read_csv(p)
    cols.pop("wall_time_s", None)           # tables written before the wall times moved to timing.json
    n = len(next(iter(cols.values()))) if cols else 0
    return [{k: cols[k][i] for k in cols} for i in range(n) if str(cols.get("config_hash", [""] * n)[i]) == h]


def _design_cols(prefix, names, d):
    return {f"{prefix}{n}": float(x) for n, x in zip(names, d)}


def run_grid(study, exact, directory, h, show, times=None, force: bool = False):
    """Reference: exact continuation at every grid value of one variable (resumable).

    The wall time of each point goes to `times` (the run record), not into grid.csv. `force`
    recomputes every point, as ``--force`` does the starts (a resumed point is read back from
    the CSV, to 12 digits: a forced run gives the same summary as a first one).
    """
    times = [] if times is None else times
    name, points = study.grid
    k = [v.name for v in study.variables].index(name)
    v = study.variables[k]
    # [0, 2 pi) for a periodic phase: the end point would repeat the start.
    values = np.linspace(v.lower, v.upper, points, endpoint=not name.lower() in ("phase", "gamma", "mesh_phase"))
    rows = [] if force else _recorded(directory, h, "results/grid.csv")
    done = {round(float(r[name]), 10) for r in rows}
    for i, val in enumerate(values):
        if round(float(val), 10) in done:
            continue
        d = study.starts[0].copy() * 0 + np.array([x.initial for x in study.variables])
        d[k] = val
        before = exact.counter.total
        t0 = time.perf_counter()
        ver = verify_design(exact, d)
        rows.append({"config_hash": h, name: float(val), "objective": ver.objective,
                     "hb_evaluations": exact.counter.total - before, "unstable_fraction": ver.unstable_fraction})
        times.append({"grid": float(val), "wall_time_s": round(time.perf_counter() - t0, 3)})
        write_rows_csv(directory / "results/grid.csv", rows)
        log(f"grid {i + 1}/{points}: {name} = {val:.4f}: peak {ver.objective:.5f}", show)
    return rows


def _verify_and_correct(study, prob, exact, rows, names, h, directory, branches, show, times):
    """Verify the best NLP optimum; while the verified peak and the NLP's disagree, correct the model.

    A round: exact continuation with Floquet at the candidate (the honest HBM objective); if it
    differs from the NLP value by more than nlp.verify_tol (relative), the peaks and their
    stability biases are re-taken from that verified branch and the NLP is solved again from
    there (trust region), and the new candidate is verified. At most nlp.verify_rounds
    verifications. Every row is recorded (stage verify / correct) with its HB evaluations.
    """
    cand = sorted([r for r in rows if int(r["nlp_success"])] or rows, key=lambda r: float(r["nlp_objective"]))
    best = np.inf
    for r in cand:
        # Candidates in the order of their NLP value, until none can beat the best verified one
        # (an NLP value is optimistic only where the model misses a peak, which verification shows).
        if float(r["nlp_objective"]) >= best:
            break
        rows = _verify_chain(study, prob, exact, rows, names, h, directory, branches, show, r, times)
        ver = [float(x["verified_hbm_stable"]) for x in rows if str(x["stage"]).startswith("verify")]
        best = min([v for v in ver if np.isfinite(v)] + [np.inf])
    return rows


def _verify_chain(study, prob, exact, rows, names, h, directory, branches, show, r, times):
    o = study.nlp
    d, nlp_val, src = np.array([float(r[n]) for n in names]), float(r["nlp_objective"]), int(r["start"])
    for k in range(o.verify_rounds):
        c0, e0, t0 = prob.counter.total, exact.counter.total, time.perf_counter()
        ver = verify_design(exact, d)
        branches[tuple(np.round(d, 12))] = ver.branch
        rows.append({"config_hash": h, "stage": f"verify{k}", "start": src, **_design_cols("start_", names, d),
                     **_design_cols("", names, d), "nlp_objective": nlp_val, "nlp_status": "", "nlp_success": 1,
                     "nlp_iterations": 0, "n_peaks": 0, "verified_hbm_stable": ver.hbm_stable,
                     "unstable_fraction": ver.unstable_fraction,
                     "hb_evaluations": prob.counter.total - c0 + exact.counter.total - e0})
        times.append({"stage": f"verify{k}", "start": src, "wall_time_s": round(time.perf_counter() - t0, 2)})
        write_rows_csv(directory / TRIED, rows)
        log(f"verify {k}: {np.round(d, 5).tolist()}: NLP {nlp_val:.5f}, verified (HBM) {ver.hbm_stable:.5f}", show)
        if not np.isfinite(ver.hbm_stable) or abs(ver.hbm_stable - nlp_val) <= o.verify_tol * ver.hbm_stable \
                or k == o.verify_rounds - 1:
            break
        c0, t0 = prob.counter.total, time.perf_counter()
        ws = prob.warm_start(d, branch=ver.branch)       # peaks and biases of the verified branch
        res = prob.optimize_from(ws, log=lambda m: log(m, show))
        rows.append({"config_hash": h, "stage": f"correct{k}", "start": src, **_design_cols("start_", names, d),
                     **_design_cols("", names, res.d), "nlp_objective": res.objective, "nlp_status": res.status,
                     "nlp_success": int(res.success), "nlp_iterations": res.iterations, "n_peaks": len(ws.peaks),
                     "verified_hbm_stable": np.nan, "unstable_fraction": np.nan,
                     "hb_evaluations": prob.counter.total - c0})
        times.append({"stage": f"correct{k}", "start": src, "wall_time_s": round(time.perf_counter() - t0, 2)})
        write_rows_csv(directory / TRIED, rows)
        if not res.success:
            break
        d, nlp_val = res.d, res.objective
    return rows


def optimize_study(study, directory: Path, force: bool = False, progress: bool = True) -> tuple[dict, list[str], dict]:
    """Multistart NLP, verification of the optimum and the baseline, the grid reference.

    Resumes from results/designs_tried.csv (and grid.csv) rows recorded with this config hash.
    Returns the summary (also results/summary.json), the files written, and the wall times of
    this run's starts, verifications and grid points (for timing.json: the tables hold none, so
    a rerun writes them byte for byte).
    """
    times: list = []
    directory = Path(directory)
    h = study.config_hash
    names = [v.name for v in study.variables]
    nlp_prob = study.problem(smoothing=study.nlp.smoothing)
    exact = study.problem()
    peaks_only = study.nlp.formulation == "peaks"
    rows = [] if force else _recorded(directory, h, TRIED)
    if peaks_only:      # the verify/correct rounds are redone on a resume; the starts are not
        rows = [r for r in rows if str(r.get("stage", "start")) == "start"]
    done = {int(r["start"]) for r in rows}
    for j, d0 in enumerate(study.starts):
        if j in done:
            log(f"start {j}: recorded with this config, skipped", progress)
            continue
        log(f"start {j}: d0 = {d0.tolist()}", progress)
        c0, e0, t0 = nlp_prob.counter.total, exact.counter.total, time.perf_counter()
        ws = nlp_prob.warm_start(d0)
        res = nlp_prob.optimize_from(ws, log=lambda m: log(m, progress))
        # "peaks": only the most promising NLP optimum is verified (below); "grid": every one.
        ver = None if peaks_only else verify_design(exact, res.d)
        rows.append({"config_hash": h, "stage": "start", "start": j, **_design_cols("start_", names, d0),
                     **_design_cols("", names, res.d), "nlp_objective": res.objective,
                     "nlp_status": res.status, "nlp_success": int(res.success), "nlp_iterations": res.iterations,
                     "n_peaks": len(ws.peaks),
                     "verified_hbm_stable": np.nan if ver is None else ver.hbm_stable,
                     "unstable_fraction": np.nan if ver is None else ver.unstable_fraction,
                     "hb_evaluations": nlp_prob.counter.total - c0 + exact.counter.total - e0})
        times.append({"stage": "start", "start": j, "wall_time_s": round(time.perf_counter() - t0, 2)})
        write_rows_csv(directory / TRIED, rows)     # written as it goes: audit and resume
        log(f"start {j}: NLP {res.objective:.5f} ({res.status})"
            + ("" if ver is None else f", verified (HBM) {ver.hbm_stable:.5f}"), progress)
    branches = {}
    if peaks_only:
        rows = _verify_and_correct(study, nlp_prob, exact, rows, names, h, directory, branches, progress, times)
    ok = [r for r in rows if not np.isnan(float(r["verified_hbm_stable"]))]
    if not ok:
        raise ConvergenceError("no NLP optimum could be verified (every continuation left the band)")
    best = min(ok, key=lambda r: float(r["verified_hbm_stable"]))
    d_best = np.array([float(best[n]) for n in names])
    d_base = np.array([v.initial for v in study.variables])
    log("verifying the baseline and the optimum (continuation + NI up/down)", progress)
    e0 = exact.counter.total
    key = tuple(np.round(d_best, 12))
    v_best = verify_design(exact, d_best, ni=study.base.ni, branch=branches.get(key))
    cost_final = exact.counter.total - e0
    v_base = verify_design(exact, d_base, ni=study.base.ni)
    resp = response_rows("baseline", v_base, study.objective) + response_rows("optimum", v_best, study.objective)
    write_rows_csv(directory / "results/response_before_after.csv", resp)
    opt_cost = int(sum(float(r["hb_evaluations"]) for r in rows)) + cost_final
    summary = {"baseline": {**_design_cols("", names, d_base), **v_base.as_row()},
               "optimum": {**_design_cols("", names, d_best), **v_best.as_row(), "start": int(best["start"]),
                           "nlp_objective": float(best["nlp_objective"])},
               "improvement": 1 - v_best.objective / v_base.objective,
               "optimizer_hb_evaluations": opt_cost}
    if study.grid is not None:
        grid_times: list = []
        grid_rows = run_grid(study, exact, directory, h, progress, grid_times, force=force)
        g_best = min(grid_rows, key=lambda r: np.inf if np.isnan(float(r["objective"])) else float(r["objective"]))
        grid_cost = int(sum(float(r["hb_evaluations"]) for r in grid_rows))
        summary["grid"] = {"points": len(grid_rows), "best_objective": float(g_best["objective"]),
                           study.grid[0]: float(g_best[study.grid[0]]), "hb_evaluations": grid_cost,
                           "optimizer_vs_grid_objective": v_best.objective / float(g_best["objective"]) - 1,
                           "optimizer_hbm_vs_grid_objective": v_best.hbm_stable / float(g_best["objective"]) - 1,
                           "optimizer_vs_grid_cost": opt_cost / grid_cost}
        log(f"optimizer: verified peak {v_best.objective:.5f} (HBM {v_best.hbm_stable:.5f}), "
            f"{opt_cost} HB evaluations; grid best {float(g_best['objective']):.5f}, {grid_cost} HB evaluations; "
            f"ratio {opt_cost / grid_cost:.3f}", progress)
    write_json(directory / "results/summary.json", summary)
    outs = [p for p in RESULT_FILES if (directory / p).is_file()]
    timing = {"designs_tried": times}
    if study.grid is not None:
        timing["grid"] = grid_times
    return summary, outs, timing


def draw_optimization_figures(directory: Path, study) -> list[str]:
    """figures/before_after.png (and grid_objective.png) from the stored results."""
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    directory = Path(directory)
    cols = read_csv(directory / "results/response_before_after.csv")
    summary = json.loads((directory / "results/summary.json").read_text(encoding="utf-8"))
    opt = summary["optimum"]
    title = (f"verified peak {summary['baseline']['verified_objective']:.4f} -> "
             f"{opt['verified_objective']:.4f}")
    fig = plotting.figure_before_after(cols, study.objective.band, title=title)
    atomic_write_bytes(directory / "figures/before_after.png", plotting.figure_bytes(fig, "png", FIGURE_DPI))
    if study.grid is not None and (directory / "results/grid.csv").is_file():
        g = read_csv(directory / "results/grid.csv")
        name = study.grid[0]
        fig = plotting.figure_grid_objective(g[name], g["objective"], name,
                                             optimum=(opt[name], opt["verified_objective"]))
        atomic_write_bytes(directory / "figures/grid_objective.png", plotting.figure_bytes(fig, "png", FIGURE_DPI))
    return [p for p in FIGURE_FILES if (directory / p).is_file()]


def manifest_extras(directory: Path) -> dict:
    """What an optimization's manifest adds: the summary of its results."""
    p = Path(directory) / "results/summary.json"
    try:
        return {"summary": json.loads(p.read_text(encoding="utf-8"))}
    except (OSError, ValueError):
        return {}
