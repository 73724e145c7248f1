"""NI sweeps through casadi.integrator against the direct CVODES driver (issue 13 item 4).

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/bench_ni_driver.py [--study DIR] [--points N]
The study's NI sweeps (default Fig. 2, up and down, its own [ni] settings) in one process:
1. fixed transient through casadi.integrator (what GEARHBM_COMPILE=never runs);
2. fixed transient through the direct driver (gearhbm.numerics.cvodes_direct, compiled before
   the clock starts): time per point, ratio, and whether every number (rms, mean, period,
   harmonic amplitudes, Poincare samples, final state) is bit for bit the same;
3. the adaptive transient (ni.settle_tol, ADAPTIVE_SETTLE_TOL unless --settle-tol) through the
   driver: ratio to 1, points whose period differs, largest relative rms difference;
4. point by point from the fixed sweep's entry states, casadi.integrator and the driver
   alternating at every point (a change of the machine's load hits both alike).
Prints the load average at start and end. --points N takes N points of each sweep, evenly spread
(the sweep is then coarser, so its states differ from the full sweep's; the comparison is
still like for like).
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from gearhbm.numerics import cvodes_direct, integrate
from gearhbm.study.config import build_model, load_study

REPO = Path(__file__).resolve().parents[1]
FIELDS = ("rms", "mean", "period", "amplitudes", "final_state")


def use(policy: str) -> None:
    """casadi.integrator ("never") or the driver ("eager") from here on."""
    os.environ["GEARHBM_COMPILE"] = policy
    cvodes_direct.clear()


def timed_sweep(model, lam, direction, opts):
    t0 = time.perf_counter()
    res = integrate.sweep(model, lam, direction=direction, options=opts, on_failure="raise")
    return res, time.perf_counter() - t0


def identical(a, b) -> bool:
    same = all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)
    return same and all(np.array_equal(x, y) for x, y in zip(a.poincare, b.poincare))


def rel_diff(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300), axis=1)


def pointwise(model, ref, y0, opts):
    """casadi.integrator and the driver, alternating, from the reference sweep's entry states
    (the driver is built before: the switch is the environment variable alone)."""
    use("eager")
    integrate.steady_state(model, float(ref.Lambda[0]), y0, opts.replace(transient_periods=1))
    t_casadi = t_direct = 0.0
    same = True
    for i, lam in enumerate(ref.Lambda):
        start = y0 if i == 0 else ref.final_state[i - 1]
        os.environ["GEARHBM_COMPILE"] = "never"      # read at every call; the runner is kept
        t0 = time.perf_counter()
        a = integrate.steady_state(model, float(lam), start, opts)
        t1 = time.perf_counter()
        os.environ["GEARHBM_COMPILE"] = "eager"
        t2 = time.perf_counter()
        b = integrate.steady_state(model, float(lam), start, opts)
        t3 = time.perf_counter()
        t_casadi, t_direct = t_casadi + t1 - t0, t_direct + t3 - t2
        same = same and all(np.array_equal(a[k], b[k]) for k in ("rms", "poincare", "final_state"))
    return t_casadi, t_direct, same


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--study", default=str(REPO / "studies" / "fig02_frequency_response"))
    ap.add_argument("--points", type=int, default=0, help="N points per sweep, evenly spread (0 = all)")
    ap.add_argument("--settle-tol", type=float, default=integrate.ADAPTIVE_SETTLE_TOL)
    ap.add_argument("--no-pointwise", action="store_true", help="skip step 4")
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()}")
    cfg = load_study(args.study)
    if cfg.kind == "cases":
        cfg = next((c.config for c in cfg.cases if c.config.ni is not None), cfg)
    model = build_model(cfg, smoothing=cfg.ni.smoothing)
    fixed = cfg.ni.make_options().replace(settle_tol=0.0)
    adaptive = fixed.replace(settle_tol=args.settle_tol)
    grid = cfg.ni.grid()
    if args.points:
        grid = grid[np.unique(np.linspace(0, len(grid) - 1, args.points).round().astype(int))]
    # Build and compile outside the clock (the first call of each path builds its integrators).
    y0 = np.concatenate([model.params.static_deflection(), np.zeros(model.n_mesh)])
    key = (type(model), model.shape)
    for policy in ("never", "eager"):
        use(policy)
        t0 = time.perf_counter()
        integrate.steady_state(model, float(grid[0]), y0, fixed.replace(transient_periods=2))
        print(f"first call, GEARHBM_COMPILE={policy}: {time.perf_counter() - t0:.2f} s "
              f"(integrators built{', driver compiled or loaded' if policy == 'eager' else ''}; "
              f"path: {cvodes_direct.state(key)})")
    print(f"{cfg.study.name}: {len(grid)} points per sweep, directions {cfg.ni.directions}, "
          f"transient_periods {fixed.transient_periods}, adaptive settle_tol {adaptive.settle_tol:g}")
    tot = {"casadi": 0.0, "direct": 0.0, "adaptive": 0.0, "pw_casadi": 0.0, "pw_direct": 0.0, "n": 0}
    for d in cfg.ni.directions:
        lam = grid if d == "up" else grid[::-1]
        use("never")
        rc, tc = timed_sweep(model, lam, d, fixed)
        use("eager")
        rd, td = timed_sweep(model, lam, d, fixed)
        ra, ta = timed_sweep(model, lam, d, adaptive)
        assert cvodes_direct.state(key) == "direct"
        n = len(lam)
        print(f"{d:>4}: casadi.integrator {tc / n * 1e3:.1f} ms/point, driver {td / n * 1e3:.1f} ms/point "
              f"({tc / td:.2f}x), bit-identical: {identical(rd, rc)}; adaptive + driver "
              f"{ta / n * 1e3:.1f} ms/point ({tc / ta:.2f}x)")
        same = (rc.period > 0) & (ra.period == rc.period)
        diff = rel_diff(ra.rms, rc.rms)
        print(f"      adaptive: period differs at {int(np.sum(ra.period != rc.period))} points, largest relative "
              f"rms difference {np.max(diff[same], initial=0.0):.2e} (periodic points of the same period), mean transient "
              f"{np.mean(ra.transient):.0f} periods")
        if not args.no_pointwise:
            pc, pd, same = pointwise(model, rc, y0, fixed)
            print(f"      point by point, alternating: casadi.integrator {pc / n * 1e3:.1f}, driver "
                  f"{pd / n * 1e3:.1f} ms/point ({pc / pd:.2f}x), bit-identical: {same}")
            tot["pw_casadi"] += pc
            tot["pw_direct"] += pd
        tot["casadi"] += tc
        tot["direct"] += td
        tot["adaptive"] += ta
        tot["n"] += n
    n = tot["n"]
    print(f"all sweeps: casadi.integrator {tot['casadi'] / n * 1e3:.1f} ms/point, driver "
          f"{tot['direct'] / n * 1e3:.1f} ({tot['casadi'] / tot['direct']:.2f}x), adaptive + driver "
          f"{tot['adaptive'] / n * 1e3:.1f} ({tot['casadi'] / tot['adaptive']:.2f}x)"
          + (f"; point by point {tot['pw_casadi'] / tot['pw_direct']:.2f}x" if tot["pw_direct"] else ""))
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
