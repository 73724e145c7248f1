"""Point-by-point verification of harmonic balance against numerical integration.

For every NI point that settled on a period-1 motion, the HB equations are solved at that Lambda
starting from the DFT of the NI period (so HB lands on the same branch, including inside the
bands where two stable solutions coexist), its Floquet stability is computed, and the rms and
means are compared. This is the check behind "HBM and NI agree to 0.1 % on stable period-1
points": it needs no interpolation between the two grids.
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ConvergenceError
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import SweepResult


def compare_with_ni(model, sweep: SweepResult, harmonics: int = 9, time_points: int = 1024,
                    stability: FloquetOptions | None = None, rms_harmonics: int = 3,
                    aft: str = "sampled", rms_orders: str = "mesh") -> dict:
    """Table (dict of columns) comparing HB (R = harmonics, the AFT rule `aft`) with each
    period-1 NI point; the rms of both by the same rule (``rms_harmonics``, ``rms_orders``,
    as :func:`gearhbm.results.mesh_order_rms`)."""
    hb = HarmonicBalance(model, harmonics, time_points, aft=aft)
    floq = Floquet(model, hb.R, options=stability or FloquetOptions())
    cols = {k: [] for k in ("Lambda", "direction", "hb_converged", "hb_stable")}
    L = model.n_mesh
    for i in range(L):
        for k in (f"p{i + 1}_rms_ni", f"p{i + 1}_rms_hb", f"p{i + 1}_rms_rel_diff", f"p{i + 1}_mean_rel_diff"):
            cols[k] = []
    for j, Lam in enumerate(sweep.Lambda):
        if int(sweep.period[j]) != 1:
            continue
        x0 = _coefficients_from_sweep(sweep, j, hb)
        try:
            sol = hb.solve(float(Lam), x0=x0)
            fr = floq.analyse(sol.x, sol.P)
            ok, stable, rms, mean = True, fr.stable, sol.rms(rms_harmonics, rms_orders), sol.mean()
        except ConvergenceError:
            ok, stable, rms, mean = False, False, np.full(L, np.nan), np.full(L, np.nan)
        cols["Lambda"].append(float(Lam))
        cols["direction"].append(sweep.direction)
        cols["hb_converged"].append(int(ok))
        cols["hb_stable"].append(int(stable))
        for i in range(L):
            ni_rms, ni_mean = sweep.rms[j, i], sweep.mean[j, i]
            cols[f"p{i + 1}_rms_ni"].append(ni_rms)
            cols[f"p{i + 1}_rms_hb"].append(rms[i])
            cols[f"p{i + 1}_rms_rel_diff"].append(abs(rms[i] - ni_rms) / abs(ni_rms))
            cols[f"p{i + 1}_mean_rel_diff"].append(abs(mean[i] - ni_mean) / abs(ni_mean))
    return {k: np.asarray(v) for k, v in cols.items()}


def _coefficients_from_sweep(sweep: SweepResult, j: int, hb: HarmonicBalance) -> np.ndarray:
    """Starting guess from the NI point's period-1 Fourier coefficients (a fresh steady state
    from the stored final state when the sweep did not keep them)."""
    if sweep.coefficients is not None:
        c = np.asarray(sweep.coefficients[j])
    else:
        from gearhbm.numerics.integrate import steady_state
        c = steady_state(hb.model, float(sweep.Lambda[j]), y0=sweep.final_state[j])["coefficients"]
    x0 = np.zeros((hb.n_mesh, hb.nc))
    n = min(hb.nc, c.shape[1])
    x0[:, :n] = c[:, :n]
    return x0.ravel()


def summarize(table: dict, n_mesh: int) -> dict:
    """Largest relative rms difference on the points where HB converged and is stable."""
    ok = (table["hb_converged"] == 1) & (table["hb_stable"] == 1)
    out = {"points": int(len(table["Lambda"])), "stable_points": int(ok.sum())}
    for i in range(n_mesh):
        d = table[f"p{i + 1}_rms_rel_diff"][ok]
        out[f"p{i + 1}_rms_rel_diff_max"] = float(np.max(d)) if d.size else float("nan")
    return out
