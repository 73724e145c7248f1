"""Quasi-periodic response at real tooth counts: multi-frequency HB against period-one HB.

The paper's train with Z2 = 37, Z3 = 23 (mesh ratio n = 37/23, period-one fundamental Lambda/23).
Period-one HB needs R = 111 harmonics of Lambda/23 to hold three harmonics of mesh 2 (446
unknowns, Q = 512); multi-frequency HB on the two mesh frequencies needs R = (4, 4) (162
unknowns, Q = 16 x 16). Both, in the same process, at the same Lambda points (each solved from
the previous one, as a sweep does), stable parts of the response away from the folds:

    python benchmarks/bench_multi_frequency.py [--json out.json] [--no-branch]

Reports the build time of each, the cost per point of a whole traced branch (the issue's
measure: pseudo-arclength continuation over the same Lambda ranges, ``continuation`` for
period-one and ``torus_continuation.trace`` for multi-frequency, without and with the stability
of every point), the mean time per point of the Newton solve and of the
stability decision (period-one: Floquet monodromy over 23 mesh cycles; multi-frequency:
Lyapunov exponents over 100 mesh cycles, and the torus monodromy over the 23-cycle common
period that the 37/23 study uses), their ratios, and the agreement of the rms at each
mesh's own orders against period-one at R = 111 and at R = 222 (converged). Run it on a quiet machine with OPENBLAS_NUM_THREADS=1 (on a loaded machine a
multi-threaded OpenBLAS spends 10-50x longer in these small solves), and read the ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from fractions import Fraction

import numpy as np

from gearhbm import fourier
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.continuation import continuation
from gearhbm.numerics.floquet import Floquet
from gearhbm.numerics.floquet_options import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_continuation import trace
from gearhbm.numerics.torus_stability import lyapunov_exponents, monodromy_stability

Z2, Z3 = 37, 23
SEGMENTS = (np.round(np.arange(0.30, 0.801, 0.05), 4), np.round(np.arange(2.40, 1.399, -0.10), 4))
STABILITY_POINTS = (0.40, 2.0)
# Branch ranges (start, stop): below the resonance region and down from above it.
BRANCHES = ((0.30, 0.60), (2.40, 1.60))


def period_one_rms(sol, q: int, p: int) -> np.ndarray:
    """rms at mesh orders from a period-one solution on Lambda/q: mesh 1 at orders q, 2q, 3q and
    mesh 2 at p, 2p, 3p (p = Z2 here)."""
    amps = fourier.amplitudes(sol.coefficients())
    return np.array([np.sqrt(np.sum(amps[0, [q - 1, 2 * q - 1, 3 * q - 1]] ** 2)),
                     np.sqrt(np.sum(amps[1, [p - 1, 2 * p - 1, 3 * p - 1]] ** 2))])


def branch_costs(p1, mf) -> list:
    """Seconds per point of whole branches over BRANCHES, each method with its own continuation,
    without and with the stability of every point (period-one: Floquet over the 23 mesh cycles of
    its period, its kernels built before the clock starts; multi-frequency: the torus monodromy)."""
    out = []
    Floquet(p1.model, p1.R)                         # build the Floquet kernels outside the timing
    for a, b in BRANCHES:
        for stab in (False, True):
            t = time.perf_counter()
            br = continuation(p1, "Lambda", a, b, stability=FloquetOptions() if stab else None)
            t1 = time.perf_counter() - t
            t = time.perf_counter()
            tb = trace(mf, a, b, stability=stab)
            t2 = time.perf_counter() - t
            out.append({"start": a, "stop": b, "stability": stab, "period_one_points": len(br),
                        "period_one_s_per_point": t1 / len(br), "multi_points": len(tb),
                        "multi_s_per_point": t2 / len(tb), "ratio": (t1 / len(br)) / (t2 / len(tb))})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the summary here")
    ap.add_argument("--no-branch", action="store_true", help="skip the whole-branch comparison (~1-2 min)")
    args = ap.parse_args()
    params = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(Z2, Z3))
    load = os.getloadavg()[0]
    t = time.perf_counter()
    p1 = HarmonicBalance(GearTrainModel(params), harmonics=3 * Z2, time_points=512)
    build_p1 = time.perf_counter() - t
    t = time.perf_counter()
    mf = MultiFrequencyHB(params, [4, 4], [16, 16])
    build_mf = time.perf_counter() - t
    # converged period-one (R = 222 holds six harmonics of mesh 2; R = 333 gives the same digits):
    # R = 111 drops the combination tones above 4.8 Lambda, which matter at the low points
    p1_ref = HarmonicBalance(GearTrainModel(params), harmonics=6 * Z2, time_points=1024)
    rows, t_p1, t_mf = [], [], []
    for segment in SEGMENTS:
        x1 = xm = None
        for lam in segment:
            t = time.perf_counter()
            s1 = p1.solve(float(lam), x0=x1)
            t_p1.append(time.perf_counter() - t)
            t = time.perf_counter()
            sm = mf.solve(float(lam), x0=xm)
            t_mf.append(time.perf_counter() - t)
            x1, xm = s1.x, sm.x
            r1 = period_one_rms(s1, Z3, Z2)
            rm = np.array([sm.mesh_order_rms(0)[0], sm.mesh_order_rms(1)[1]])
            r_ref = p1_ref.solve(float(lam), x0=None).rms()
            rows.append({"Lambda": float(lam), "p1_rms_period_one": r1[0], "p1_rms_multi": rm[0],
                         "p2_rms_period_one": r1[1], "p2_rms_multi": rm[1],
                         "max_rel_diff": float(np.max(np.abs(rm / r1 - 1))),
                         "max_rel_diff_converged": float(np.max(np.abs(rm / r_ref - 1)))})
    floquet = Floquet(GearTrainModel(params), p1.R)
    stab = []
    for lam in STABILITY_POINTS:
        s1, sm = p1.solve(lam), mf.solve(lam)
        t = time.perf_counter()
        fr = floquet.analyse(s1.x, s1.P)
        tf = time.perf_counter() - t
        t = time.perf_counter()
        ly = lyapunov_exponents(sm, mf.excitation, cycles=100)
        tl = time.perf_counter() - t
        t = time.perf_counter()
        mo = monodromy_stability(sm, mf.excitation, Z3)
        tm = time.perf_counter() - t
        stab.append({"Lambda": lam, "floquet_s": tf, "lyapunov_s": tl, "floquet_stable": bool(fr.stable),
                     "lyapunov_stable": ly.stable, "lyapunov_max": ly.largest, "liouville_error": ly.liouville_error,
                     "monodromy_s": tm, "monodromy_stable": mo.stable, "monodromy_mu_abs_max": float(abs(mo.multipliers[0])),
                     "floquet_mu_abs_max": float(fr.mu_abs_max), "monodromy_liouville_error": mo.liouville_error})
    branches = [] if args.no_branch else branch_costs(p1, mf)
    summary = {
        "branches": branches,
        "load_average_1min": load, "period_one": {"R": p1.R, "Q": p1.Q, "unknowns": p1.n, "build_s": build_p1,
                                                  "solve_s_per_point": float(np.mean(t_p1))},
        "multi_frequency": {"R": list(mf.basis.R), "Q": list(mf.basis.Q), "unknowns": mf.n, "build_s": build_mf,
                            "solve_s_per_point": float(np.mean(t_mf))},
        "solve_ratio": float(np.mean(t_p1) / np.mean(t_mf)),
        "stability": stab,
        "stability_ratio": float(np.mean([s["floquet_s"] for s in stab]) / np.mean([s["lyapunov_s"] for s in stab])),
        "max_rel_diff_rms": float(max(r["max_rel_diff"] for r in rows)),
        "max_rel_diff_rms_converged": float(max(r["max_rel_diff_converged"] for r in rows)),
        "points": rows,
    }
    print(f"load average {load:.2f}")
    print(f"period-one  R={p1.R} Q={p1.Q} n={p1.n}: build {build_p1:.2f} s, {np.mean(t_p1) * 1e3:.1f} ms per point")
    print(f"multi-freq  R={mf.basis.R} Q={mf.basis.Q} n={mf.n}: build {build_mf:.2f} s, "
          f"{np.mean(t_mf) * 1e3:.1f} ms per point  -> {summary['solve_ratio']:.1f}x")
    for s in stab:
        print(f"stability at Lambda={s['Lambda']}: Floquet {s['floquet_s']:.2f} s ({s['floquet_stable']}), "
              f"Lyapunov {s['lyapunov_s']:.2f} s ({s['lyapunov_stable']}, Liouville {s['liouville_error']:.1e}), "
              f"torus monodromy {s['monodromy_s']:.2f} s ({s['monodromy_stable']}, max|mu| {s['monodromy_mu_abs_max']:.4f} "
              f"against Floquet's {s['floquet_mu_abs_max']:.4f}, Liouville {s['monodromy_liouville_error']:.1e})")
    for b in branches:
        print(f"branch {b['start']:.2f} -> {b['stop']:.2f}{' with stability' if b['stability'] else ''}: "
              f"period-one {b['period_one_points']} points at {b['period_one_s_per_point'] * 1e3:.1f} ms, "
              f"multi-frequency {b['multi_points']} at {b['multi_s_per_point'] * 1e3:.2f} ms per point "
              f"-> {b['ratio']:.1f}x")
    print(f"largest rms difference over {len(rows)} points: {summary['max_rel_diff_rms']:.2e} against period-one "
          f"R = {p1.R}, {summary['max_rel_diff_rms_converged']:.2e} against R = {p1_ref.R}")
    for r in rows:
        print(f"  Lambda {r['Lambda']:.2f}: {r['max_rel_diff']:.1e} (R = {p1.R}), "
              f"{r['max_rel_diff_converged']:.1e} (R = {p1_ref.R})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=1)


if __name__ == "__main__":
    main()
