"""The subharmonics stage of a study: period-2, 4, ... branches switched from the period-1 branch.

Reads the stage's inputs from the study folder (results/branch.*, results/sweep_*.csv), switches onto
the doubled-period branches at every located period doubling (gearhbm.branch_switching), compares
every NI point of period m >= 2 with the period-m HB solution at the same Lambda, and writes

    results/period2_branches.csv        one row per branch point (subharmonic.branch_table columns)
    results/period2_special_points.csv  the special points of those branches (their own doublings)
    results/period2_vs_ni.csv           NI period-m points against HB (rms over the orders of Lambda/m)
    results/period2_summary.json        switch points, Floquet cross-checks, R, Q, wall times

It draws nothing: the figures stage draws the overlay ([subharmonics] figure) from these files.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gearhbm.numerics import branch_switching as bs
from gearhbm.numerics import subharmonic as sh
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.io import read_csv, write_csv, write_json, write_rows_csv
from gearhbm.results.records import Branch

OUTPUTS = ("results/period2_branches.csv", "results/period2_special_points.csv",
           "results/period2_vs_ni.csv", "results/period2_summary.json")


def concat_tables(tables: list[dict]) -> dict:
    keys = list(dict.fromkeys(k for t in tables for k in t))       # union, first-seen order
    n = [len(next(iter(t.values()))) for t in tables]
    return {k: np.concatenate([np.asarray(t[k]) if k in t else np.full(ni, np.nan)
                               for t, ni in zip(tables, n)]) for k in keys}


def compare_periodic_with_ni(model, branches, sweeps, harmonics, time_points, rms_harmonics=3):
    """Rows: every NI point of period m with the HB solution of period m nearest to it."""
    rows = []
    solvers: dict = {}
    for direction, sw in sweeps.items():
        lam, per = np.asarray(sw["Lambda"], float), np.asarray(sw["period"], int)
        for j in np.flatnonzero(per >= 2):
            m, L = int(per[j]), float(lam[j])
            cands = [b for b in branches if b.period_multiple == m]
            best = None
            for bid, b in enumerate(branches):
                if b.period_multiple != m:
                    continue
                ni_rms = np.array([sw[f"p{i + 1}_rms"][j] for i in range(model.n_mesh)], float)
                for i in np.argsort(np.abs(b.param - L))[:6]:    # nearest rows (any fold sheet)
                    if abs(b.param[i] - L) > 0.05:
                        continue
                    key = (b.harmonics, m)
                    if key not in solvers:
                        solvers[key] = (HarmonicBalance(model, b.harmonics, time_points * m // 2, period_multiple=m),
                                        Floquet(model, b.harmonics, period_multiple=m))
                    hb, fl = solvers[key]
                    sol = hb.solve(L, x0=b.x[i], on_failure="record")
                    if not sol.success or sh.subharmonic_norm(sol.x, model.n_mesh, m) < 1e-4:
                        continue
                    rms = sh.period_rms(sol.x, model.n_mesh, m, rms_harmonics, model.params.rms_grid())
                    err = float(np.max(np.abs(rms / ni_rms - 1)))
                    if best is None or err < best["rel_err_max"]:
                        fr = fl.analyse(sol.x, sol.P)
                        best = {"sweep": direction, "Lambda": L, "period": m, "branch": bid,
                                "harmonics": b.harmonics,
                                **{f"ni_p{i + 1}_rms": ni_rms[i] for i in range(model.n_mesh)},
                                **{f"hb_p{i + 1}_rms": rms[i] for i in range(model.n_mesh)},
                                "rel_err_max": err, "hb_stable": int(fr.stable), "hb_mu_abs_max": fr.mu_abs_max}
            if cands:
                rows.append(best or {"sweep": direction, "Lambda": L, "period": m, "branch": -1,
                                     "harmonics": -1,
                                     **{f"ni_p{i + 1}_rms": sw[f"p{i + 1}_rms"][j] for i in range(model.n_mesh)},
                                     **{f"hb_p{i + 1}_rms": np.nan for i in range(model.n_mesh)},
                                     "rel_err_max": np.nan, "hb_stable": -1, "hb_mu_abs_max": np.nan})
    return rows


def run_subharmonics(model, directory: Path, *, harmonics: int, time_points: int, depth: int,
                     lo: float, hi: float, progress=None, sub: str = "results") -> tuple[dict, list[str], list]:
    """Compute, write and summarize the subharmonic branches of a finished study (or case).

    Returns the stage info, the files written (relative to `directory`) and the branches.
    """
    directory = Path(directory)
    res = directory / sub
    t0 = time.perf_counter()
    p1 = Branch.load(res / "branch")
    sweeps = {d: read_csv(res / f"sweep_{d}.csv") for d in ("up", "down") if (res / f"sweep_{d}.csv").is_file()}
    branches = bs.subharmonic_branches(model, p1, harmonics=harmonics, time_points=time_points,
                                       depth=depth, bounds=(lo, hi), stability=FloquetOptions(),
                                       progress=progress)
    t_branches = time.perf_counter() - t0
    tables = [sh.branch_table(b, branch_id=i, orders=6 * b.period_multiple) for i, b in enumerate(branches)]
    write_csv(res / "period2_branches.csv", concat_tables(tables) if tables else {"branch": []})
    sps = []
    for i, b in enumerate(branches):
        for s in b.special_points:
            row = {"branch": i, "period": b.period_multiple, **s.as_row(b.parameter, b.n_mesh)}
            for k, v in enumerate(sh.period_rms(s.x, b.n_mesh, b.period_multiple, grid=b.rms_grid)):
                row[f"p{k + 1}_rms"] = v
            sps.append(row)
    write_rows_csv(res / "period2_special_points.csv", sps)
    t1 = time.perf_counter()
    ni_rows = compare_periodic_with_ni(model, branches, sweeps, harmonics, time_points)
    write_rows_csv(res / "period2_vs_ni.csv", ni_rows)
    matched = [r for r in ni_rows if r["branch"] >= 0]
    summary = {
        "harmonics_period2": harmonics, "time_points_period2": time_points, "depth": depth,
        "bounds": [lo, hi],
        "branches": [{"branch": i, "period": b.period_multiple, "harmonics": b.harmonics,
                      "points": len(b), "status": b.status, "message": b.message,
                      "Lambda_range": [float(b.param.min()), float(b.param.max())],
                      "switch": b.meta.get("switch"),
                      "special_points": [(s.kind, s.param) for s in b.special_points]}
                     for i, b in enumerate(branches)],
        "ni_period2_points": sum(1 for r in ni_rows if r["period"] == 2),
        "ni_points_matched": len(matched),
        "ni_max_rel_err_by_period": {str(m): max((r["rel_err_max"] for r in matched if r["period"] == m), default=None)
                                     for m in sorted({r["period"] for r in matched})},
        "ni_matched_all_on_stable_hb": all(r["hb_stable"] == 1 for r in matched),
        # NI points labelled period m with no period-m HB solution at that Lambda, e.g. the slowly
        # decaying period-doubling transient of the stable period-1 motion just outside the band
        "ni_unmatched": [(r["sweep"], r["Lambda"], r["period"], r["ni_p1_rms"]) for r in ni_rows if r["branch"] < 0],
    }
    write_json(res / "period2_summary.json", summary)
    outputs = [f"{sub}/{Path(rel).name}" for rel in OUTPUTS]
    info = {"branches": len(branches), "period_multiples": sorted({b.period_multiple for b in branches}),
            "ni_points_matched": len(matched), "ni_max_rel_err_by_period": summary["ni_max_rel_err_by_period"],
            # wall times differ from run to run: the stage moves them to timing.json, out of the files
            "timing": {"branches_s": t_branches, "ni_compare_s": time.perf_counter() - t1,
                       "branch_wall_time_s": [b.meta.get("wall_time") for b in branches]}}
    return info, outputs, branches
