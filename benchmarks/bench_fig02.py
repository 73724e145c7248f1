"""Fig. 2 case: HBM branch with Floquet stability at every point vs the NI sweep on the same grid.

Run: python benchmarks/bench_fig02.py [--ni-every K]
Prints the points, the time per point of each method and their ratio, measured in the same process.
The NI sweep runs on the branch's own Lambda values (sorted; every K-th one by default, which keeps
their distribution, dense near the resonances and at low Lambda where an NI period is long).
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
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import IntegrationOptions, sweep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--harmonics", type=int, default=3)
    ap.add_argument("--time-points", type=int, default=512)
    ap.add_argument("--aft", default="sampled", choices=("sampled", "resolved"),
                    help="AFT quadrature (resolved: with the crossing correction; try --time-points 128)")
    ap.add_argument("--ni-every", type=int, default=5,
                    help="NI on every K-th Lambda of the branch (1: all of them, about 20 s)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    model = gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))
    hb = HarmonicBalance(model, args.harmonics, args.time_points, aft=args.aft)
    opts = ContinuationOptions(ds=0.01, ds_max=0.05)
    stab = FloquetOptions()
    continuation(hb, "Lambda", 0.2, 2.6, options=opts, stability=stab)  # warm-up: JIT of every level, caches

    best = np.inf
    for _ in range(args.repeat):
        t = time.perf_counter()
        br = continuation(hb, "Lambda", 0.2, 2.6, options=opts, stability=stab)
        best = min(best, time.perf_counter() - t)
    n_hb = len(br)
    per_hb = best / n_hb

    # Without stability, to show where the time goes.
    t = time.perf_counter()
    br0 = continuation(hb, "Lambda", 0.2, 2.6, options=opts)
    per_hb0 = (time.perf_counter() - t) / len(br0)

    grid = np.unique(br.param)[::max(1, args.ni_every)]
    t = time.perf_counter()
    sw = sweep(model, grid, "up", options=IntegrationOptions())
    per_ni = (time.perf_counter() - t) / len(grid)

    print(f"HBM branch (R={args.harmonics}, Q={args.time_points}, aft {args.aft}) with Floquet: {n_hb} points, "
          f"{per_hb * 1e3:.3f} ms/point (best of {args.repeat}); without Floquet {per_hb0 * 1e3:.3f} ms/point")
    print(f"NI sweep up on the branch's Lambda grid (every {args.ni_every}th value): {len(grid)} points, "
          f"{per_ni * 1e3:.1f} ms/point")
    print(f"ratio NI/HBM per point: {per_ni / per_hb:.0f}x;  NI on the HBM's {n_hb} points would take "
          f"{per_ni * n_hb:.1f} s vs {best:.3f} s")
    print(f"max Liouville error on the branch: {np.nanmax(br.liouville_error):.2e}")


if __name__ == "__main__":
    main()
