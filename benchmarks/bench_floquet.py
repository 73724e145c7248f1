"""Cost and accuracy of the Floquet monodromy paths (R = 3, two meshes, paper preset).

Run:  python benchmarks/bench_floquet.py [--repeat 200]

Prints, for every path, the build (incl. JIT compile) time, the per-call time of monodromy()
and analyse() (best of several batches, so load from other processes inflates it least), the
time as a ratio to the cvodes path measured in the same run, the Liouville error, and the
error of M against a tight cvodes reference, on an orbit that crosses the clearance.
"""
from __future__ import annotations

import argparse
import os

# The timed paths are the compiled ones: compile at first use, as these benchmarks always measured
# (the default rule interprets until a compile pays off, which would time a warm-up artefact).
os.environ.setdefault("GEARHBM_COMPILE", "eager")
import time

import numpy as np

import gearhbm
from gearhbm.numerics.floquet import Floquet, FloquetOptions, clear_cache


def per_call(fn, *args, repeat=200, batches=7) -> float:
    fn(*args)
    best = np.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200, help="calls per timing batch")
    ap.add_argument("--Lambda", type=float, default=1.3)
    args = ap.parse_args(argv)

    model = gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))
    R, nc = 3, 7
    x = np.zeros(2 * nc)
    x[[0, 1, 3]] = [1.0, 0.8, 0.1]                 # p1 = 1 + 0.8 cos + 0.1 cos 2: crosses b1 = 1
    x[[nc, nc + 1, nc + 2]] = [1.05, 0.3, 0.1]     # p2 crosses b2 = 1 too
    P = model.P(args.Lambda)

    tight = FloquetOptions(method="cvodes", rtol=1e-13, atol=1e-15)
    ref = Floquet(model, R, options=tight).monodromy(x, P)
    cases = [("cvodes adams (default)", FloquetOptions(method="cvodes")),
             ("cvodes bdf", FloquetOptions(method="cvodes", cvodes_method="bdf"))]
    for steps in (256, 512, 1024):
        for jit in (False, True):
            cases.append((f"rk4 {steps:4d} {'jit' if jit else 'interp'}", FloquetOptions(steps=steps, jit=jit)))
    cases.append(("rk4  512 jit slope=sample", FloquetOptions(steps=512, slope="sample")))

    clear_cache()
    rows = []
    for name, opts in cases:
        t0 = time.perf_counter()
        F = Floquet(model, R, options=opts)
        build = time.perf_counter() - t0
        r = F.analyse(x, P)
        t_m = per_call(F.monodromy, x, P, repeat=args.repeat)
        t_a = per_call(F.analyse, x, P, repeat=args.repeat)
        err = np.abs(r.monodromy - ref).max() / np.abs(ref).max()
        rows.append((name, build, t_m, t_a, r.liouville_error, err))

    base = rows[0][2]
    print(f"Floquet monodromy, preset, R = {R}, L = 2, Lambda = {args.Lambda}, orbit crossing the clearance")
    print(f"{'path':28s} {'build s':>8s} {'mono us':>9s} {'analyse us':>11s} {'/cvodes':>8s} "
          f"{'Liouville':>10s} {'err(M)':>9s}")
    for name, build, t_m, t_a, lerr, err in rows:
        print(f"{name:28s} {build:8.3f} {t_m * 1e6:9.1f} {t_a * 1e6:11.1f} {t_m / base:8.3f} "
              f"{lerr:10.1e} {err:9.1e}")


if __name__ == "__main__":
    main()
