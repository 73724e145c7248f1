"""Cost of each continuation corrector on the Fig. 2 branch (issue 16), measured in one process.

Run: python benchmarks/bench_correctors.py [--repeat N] [--stability]
For newton, rootfinder and ipopt: points, special points, wall time of the whole branch (median
of N runs after one warm-up run, so the HB Functions are built; the CasADi corrector of
rootfinder/ipopt is built inside every run, as continuation does) and ms per point, and the
ratio to newton. Every corrector solves the same bordered system with the same step control.
"""
from __future__ import annotations

import argparse
import statistics
import time

import gearhbm
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--stability", action="store_true", help="Floquet multipliers at every point")
    a = ap.parse_args(argv)
    hb = HarmonicBalance(gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005")),
                         harmonics=3, time_points=512)
    stab = FloquetOptions() if a.stability else None
    base = None
    print(f"Fig. 2 branch, R = 3, Q = 512, Lambda 0.2-2.6, stability: {'yes' if stab else 'no'}")
    print(f"{'corrector':<11} {'points':>6} {'time [s]':>9} {'ms/point':>9} {'x newton':>9}  special points")
    for corrector in ("newton", "rootfinder", "ipopt"):
        opts = ContinuationOptions(corrector=corrector)
        continuation(hb, "Lambda", 0.2, 2.6, options=opts, stability=stab)      # warm-up
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            br = continuation(hb, "Lambda", 0.2, 2.6, options=opts, stability=stab)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        base = base or t
        sp = ", ".join(f"{s.kind[:2]} {s.param:.4f}" for s in br.special_points)
        print(f"{corrector:<11} {len(br):>6} {t:>9.3f} {1e3 * t / len(br):>9.2f} {t / base:>9.1f}  {sp}")


if __name__ == "__main__":
    main()
