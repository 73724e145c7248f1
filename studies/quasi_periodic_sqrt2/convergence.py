"""HB against NI in R_j and Q_j where R = 5 fell short: python studies/quasi_periodic_sqrt2/convergence.py
(about two minutes).

A down sweep of this study's NI (smoothing 1e-3, as the study) from 0.95 to 0.60, which stays on
the upper mode-1 branch, is fitted on each basis and HB is solved from each fit, as the ni_down
stage does; the table gives the largest relative difference of p1 or p2 rms (mesh orders) at the
three points where R = 5 missed 0.5 %. A last row repeats the finest basis with a 1500-cycle
transient and an 800-cycle record: the NI side is settled.
"""
from pathlib import Path

import numpy as np

from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_sweep import TorusSweepOptions, sweep_torus
from gearhbm.study.config import build_model, load_study

CFG = load_study(Path(__file__).with_name("study.toml"))
LAMBDAS = np.round(np.arange(0.95, 0.5999, -0.05), 12)
SHOWN = (0.9, 0.85, 0.6)
GRID = [((5, 5), (32, 32)), ((7, 7), (32, 32)), ((9, 9), (40, 40)), ((9, 9), (64, 64)), ((11, 11), (48, 48)),
        ((13, 7), (56, 32))]


def differences(R, Q, options=TorusSweepOptions()):
    hb = MultiFrequencyHB(build_model(CFG).params, list(R), list(Q), "box", ratios=CFG.hbm.mesh_ratios,
                          smoothing=CFG.hbm.smoothing)
    cols = sweep_torus(hb, LAMBDAS, options, stability=False)
    return {float(lam): float(d) for lam, d in zip(cols["Lambda"], cols["hb_max_rel_diff"])}, hb.n


if __name__ == "__main__":
    print("| R_j | Q_j | unknowns | " + " | ".join(f"at {t}" for t in SHOWN) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in SHOWN) + " |")
    rows = [(R, Q, None) for R, Q in GRID] + [(GRID[-1][0], GRID[-1][1], TorusSweepOptions(transient=1500,
                                                                                           record=800))]
    for R, Q, opts in rows:
        d, n = differences(R, Q, *(() if opts is None else (opts,)))
        tag = "" if opts is None else " (NI 1500 + 800 cycles)"
        print(f"| {list(R)} | {list(Q)}{tag} | {n} | " + " | ".join(f"{100 * d[t]:.2f} %" for t in SHOWN) + " |")
