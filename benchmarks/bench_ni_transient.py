"""NI sweeps of a study with the fixed transient against the adaptive one (issue 13 item 4).

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/bench_ni_transient.py [--study DIR] [--settle-tol X]
Runs the study's NI sweeps (its own [ni] settings; default the Fig. 2 study, up and down; of a
multi-case study the first case with NI) twice in one process: with settle_tol = 0 (the fixed
transient of transient_periods periods) and with the adaptive transient. Prints the time per
point of each and their ratio, the points whose period differs, the largest relative rms
difference over every p_i (all points, and the points that are periodic in both runs), the mean
transient length, and the load average at start and end. Then
the adaptive transient point by point from the fixed sweep's own entry states (the stopping rule
alone, without the sweep carrying the difference on), and with --control the fixed sweep from a
start state perturbed by 1e-12 (what the integrator's noise alone changes).
A chaotic point's rms is a sample of a chaotic motion: it cannot agree between two runs whose
starting states differ by the integrator's noise, so it is reported on its own line.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from gearhbm.numerics import integrate
from gearhbm.study.config import build_model, load_study

REPO = Path(__file__).resolve().parents[1]


def run(model, grid, direction, opts):
    lam = grid if direction == "up" else grid[::-1]
    t0 = time.perf_counter()
    res = integrate.sweep(model, lam, direction=direction, options=opts, on_failure="raise")
    return res, time.perf_counter() - t0


def pointwise(model, fixed_sweep, y0, fixed, adaptive):
    """Fixed and adaptive steady state at every point of the fixed sweep, from that sweep's own entry state.

    The two alternate point by point, so a change of the machine's load hits both alike; the
    fixed one repeats the sweep's own point (checked bit for bit).
    """
    rows, t_fixed, t_adaptive = [], 0.0, 0.0
    for i, lam in enumerate(fixed_sweep.Lambda):
        start = y0 if i == 0 else fixed_sweep.final_state[i - 1]
        t0 = time.perf_counter()
        again = integrate.steady_state(model, float(lam), start, fixed)
        t1 = time.perf_counter()
        rows.append(integrate.steady_state(model, float(lam), start, adaptive))
        t_fixed, t_adaptive = t_fixed + t1 - t0, t_adaptive + time.perf_counter() - t1
        assert np.array_equal(again["rms"], fixed_sweep.rms[i]), "the fixed transient is not repeatable"
    return (np.array([r["rms"] for r in rows]), np.array([r["period"] for r in rows]),
            np.array([r["transient_periods"] for r in rows]), t_fixed, t_adaptive)


def exits(model, rf, ra, opts, runs, seed=0):
    """Fixed-transient sweeps from the state entering the first non-periodic point, perturbed by 1e-12.

    Returns, per run, the points (from that one on) whose period differs from the fixed sweep and
    from the adaptive one: which attractors the sweep leaves a chaotic band on, by the integrator's
    noise alone.
    """
    chaotic = np.flatnonzero(rf.period == 0)
    if not chaotic.size or chaotic[0] == 0:
        return []
    i0 = int(chaotic[0])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(runs):
        y = rf.final_state[i0 - 1] * (1 + 1e-12 * rng.standard_normal(rf.final_state.shape[1]))
        r = integrate.sweep(model, rf.Lambda[i0:], direction=rf.direction, y0=y, options=opts)
        out.append((int(np.sum(r.period != rf.period[i0:])), int(np.sum(r.period != ra.period[i0:]))))
    return [(float(rf.Lambda[i0]), *o) for o in out]


def rel_diff(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300), axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--study", default=str(REPO / "studies" / "fig02_frequency_response"))
    ap.add_argument("--settle-tol", type=float, default=None, help="default: the library default")
    ap.add_argument("--save", default=None, help="write the per-point numbers to this .npz")
    ap.add_argument("--control", action="store_true",
                    help="also the fixed sweep from a start state perturbed by 1e-12 (relative): how many "
                         "periods a perturbation at the integrator's noise level changes on its own")
    ap.add_argument("--exits", type=int, default=0, metavar="K",
                    help="also K fixed sweeps from the state entering the first chaotic point, perturbed by "
                         "1e-12 in random directions: their period differences to the fixed and adaptive sweeps")
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()}")
    cfg = load_study(args.study)
    if cfg.kind == "cases":           # the first case with NI sweeps (fig10: the R = 6 case)
        cfg = next((c.config for c in cfg.cases if c.config.ni is not None), cfg)
    if cfg.ni is None or cfg.hbm.multi_frequency:
        raise SystemExit(f"{args.study}: no single-frequency [ni] section")
    model = build_model(cfg, smoothing=cfg.ni.smoothing)
    adaptive = cfg.ni.make_options()
    if args.settle_tol is not None:
        adaptive = adaptive.replace(settle_tol=args.settle_tol)
    fixed = adaptive.replace(settle_tol=0.0)
    grid = cfg.ni.grid()
    print(f"{cfg.study.name}: {len(grid)} points per sweep, directions {cfg.ni.directions}, "
          f"transient_periods {fixed.transient_periods}, settle_tol {adaptive.settle_tol:g}")
    saved = {}
    totals = {"fixed": 0.0, "adaptive": 0.0, "n": 0, "period_diff": 0, "rms_periodic": 0.0, "rms_all": 0.0}
    for d in cfg.ni.directions:
        rf, tf = run(model, grid, d, fixed)
        ra, ta = run(model, grid, d, adaptive)
        n = len(rf.Lambda)
        diff = rel_diff(ra.rms, rf.rms)
        periodic = (rf.period > 0) & (ra.period > 0)
        changed = np.flatnonzero(rf.period != ra.period)
        print(f"{d:>4}: fixed {tf / n * 1e3:.1f} ms/point, adaptive {ta / n * 1e3:.1f} ms/point, "
              f"ratio {tf / ta:.2f}x; mean transient {np.mean(ra.transient):.0f} periods "
              f"({np.sum(ra.transient == fixed.transient_periods)} points ran all {fixed.transient_periods})")
        print(f"      period differs at {changed.size} points"
              + (f" (Lambda {', '.join(f'{rf.Lambda[i]:.3g}: {rf.period[i]}->{ra.period[i]}' for i in changed)})"
                 if changed.size else ""))
        if periodic.any():
            i = int(np.argmax(np.where(periodic, diff, -1)))
            print(f"      largest relative rms difference, periodic points: {diff[i]:.2e} "
                  f"(Lambda {rf.Lambda[i]:.3g}, period {rf.period[i]})")
        if (~periodic).any():
            print(f"      chaotic or period > max_period ({int(np.sum(~periodic))} points): largest relative "
                  f"rms difference {np.max(diff[~periodic]):.2e}")
        # Point by point, from the fixed sweep's own entry states: the transient rule alone.
        y0 = np.concatenate([model.params.static_deflection(), np.zeros(model.n_mesh)])
        prms, pper, _, pf, pa = pointwise(model, rf, y0, fixed, adaptive)
        pd, pperiodic = rel_diff(prms, rf.rms), (rf.period > 0) & (pper > 0)
        print(f"      point by point from the fixed sweep's states, the two alternating: fixed {pf / n * 1e3:.1f}, "
              f"adaptive {pa / n * 1e3:.1f} ms/point, ratio {pf / pa:.2f}x; period differs at "
              f"{int(np.sum(pper != rf.period))} points; largest relative rms difference "
              f"{np.max(pd[pperiodic], initial=0.0):.2e} (periodic points)")
        if args.control:
            rc = integrate.sweep(model, rf.Lambda, direction=d, y0=y0 * (1 + 1e-12), options=fixed)
            cd = rel_diff(rc.rms, rf.rms)
            moved = np.flatnonzero(rc.period != rf.period)
            print(f"      control, fixed transient from a start state perturbed by 1e-12: period differs at "
                  f"{moved.size} points (Lambda {', '.join(f'{rf.Lambda[i]:.3g}' for i in moved)}); "
                  f"largest relative rms difference "
                  f"{np.max(cd[(rf.period > 0) & (rc.period > 0)], initial=0.0):.2e} (periodic points)")
        for lam0, to_fixed, to_adaptive in exits(model, rf, ra, fixed, args.exits):
            print(f"      fixed sweep from the state entering Lambda {lam0:.3g} perturbed by 1e-12: period differs "
                  f"from the fixed sweep at {to_fixed}, from the adaptive sweep at {to_adaptive} points")
        totals["pointwise_period_diff"] = totals.get("pointwise_period_diff", 0) + int(np.sum(pper != rf.period))
        totals["pointwise_rms"] = max(totals.get("pointwise_rms", 0.0), float(np.max(pd[pperiodic], initial=0.0)))
        totals["pw_fixed"] = totals.get("pw_fixed", 0.0) + pf
        totals["pw_adaptive"] = totals.get("pw_adaptive", 0.0) + pa
        totals["fixed"] += tf
        totals["adaptive"] += ta
        totals["n"] += n
        totals["period_diff"] += changed.size
        totals["rms_periodic"] = max(totals["rms_periodic"], float(np.max(diff[periodic], initial=0.0)))
        totals["rms_all"] = max(totals["rms_all"], float(np.max(diff)))
        saved.update({f"{d}_Lambda": rf.Lambda, f"{d}_rms_fixed": rf.rms, f"{d}_rms_adaptive": ra.rms,
                      f"{d}_period_fixed": rf.period, f"{d}_period_adaptive": ra.period,
                      f"{d}_transient": ra.transient, f"{d}_pointwise_rms": prms, f"{d}_pointwise_period": pper})
    n = totals["n"]
    print(f"all sweeps: fixed {totals['fixed'] / n * 1e3:.1f} ms/point, adaptive {totals['adaptive'] / n * 1e3:.1f} "
          f"ms/point, ratio {totals['fixed'] / totals['adaptive']:.2f}x; period differs at {totals['period_diff']} "
          f"points; largest relative rms difference {totals['rms_periodic']:.2e} (periodic points), "
          f"{totals['rms_all']:.2e} (all)")
    print(f"point by point (alternating): ratio {totals['pw_fixed'] / totals['pw_adaptive']:.2f}x; period differs at "
          f"{totals['pointwise_period_diff']} points; largest relative rms "
          f"difference {totals['pointwise_rms']:.2e} (periodic points)")
    if args.save:
        np.savez(args.save, **saved)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
