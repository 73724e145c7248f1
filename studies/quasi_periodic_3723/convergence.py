"""Convergence of the multi-frequency HB of this study in R_j and Q_j (aliasing), at three Lambda
on the stable torus: python studies/quasi_periodic_3723/convergence.py (about a minute).

Each (R, Q) branch is traced from Lambda = 0.3 by pseudo-arclength and solved at the first pass
of each target Lambda (0.5 and 0.7 on the lower branch, 1.3 past the mode-1 folds); the table gives p1 and p2 rms at each mesh's
own orders and the largest relative change against the finest discretization.
"""
from fractions import Fraction

from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_continuation import trace

PARAMS = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(37, 23))
TARGETS = (0.5, 0.7, 1.3)
GRID = [(4, 32), (5, 20), (5, 32), (5, 48), (6, 32), (8, 48)]


def solve_at(R, Q):
    mf = MultiFrequencyHB(PARAMS, [R, R], [Q, Q], smoothing=1e-3)
    branch = trace(mf, 0.3, max(TARGETS) + 0.05, ds=0.02, ds_max=0.04, stability=False)
    lam, out = branch.Lambda, {}
    for t in TARGETS:
        i = next(i for i in range(len(lam) - 1) if (lam[i] - t) * (lam[i + 1] - t) <= 0)   # first pass
        w = (t - lam[i]) / (lam[i + 1] - lam[i])
        s = mf.solve(t, x0=(1 - w) * branch.x[i] + w * branch.x[i + 1])
        out[t] = (s.mesh_order_rms(0)[0], s.mesh_order_rms(1)[1])
    return out


if __name__ == "__main__":
    results = {(R, Q): solve_at(R, Q) for R, Q in GRID}
    ref = results[GRID[-1]]
    print("| R_j | Q_j | " + " | ".join(f"p1, p2 rms at {t}" for t in TARGETS) + " | max rel. change vs (8, 48) |")
    print("| --- | --- | " + " | ".join("---" for _ in TARGETS) + " | --- |")
    for (R, Q), res in results.items():
        cells = [f"{res[t][0]:.6f}, {res[t][1]:.6f}" for t in TARGETS]
        change = max(abs(res[t][i] / ref[t][i] - 1) for t in TARGETS for i in (0, 1))
        print(f"| {R} | {Q} | " + " | ".join(cells) + f" | {change:.1e} |")
