"""Convergence of period-one HB at the phase-locked NI point Lambda = 0.85 of this study, in R and
Q: python studies/quasi_periodic_3723/locked.py (about 5 minutes).

NI is swept 0.80 -> 0.85 as in the study (smoothing 1e-3, the same record); at 0.85 the torus
solve fails and period-one HB on Lambda/23 is solved from one NI period with each (R, Q). The
table gives its rms at each mesh's own orders, the difference from NI's (one NI period) and
the stability from the orbit's monodromy.
"""
from fractions import Fraction

from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.phase_locked import LockedHB
from gearhbm.numerics.torus_sweep import TorusSweepOptions, sweep_torus

PARAMS = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(37, 23))
GRID = [(111, 444), (222, 888), (333, 1332), (333, 1998), (444, 1776)]

if __name__ == "__main__":
    mf = MultiFrequencyHB(PARAMS, [5, 5], [32, 32], smoothing=1e-3)
    print("| R | Q | HB p1, p2 rms | NI p1, p2 rms | max rel. difference | stable |")
    print("| --- | --- | --- | --- | --- | --- |")
    for R, Q in GRID:
        cols = sweep_torus(mf, [0.80, 0.85], TorusSweepOptions(max_period=23), locked=LockedHB(mf, R, Q))
        if not cols["hb_locked"][-1]:
            print(f"| {R} | {Q} | did not converge | | | |")
            continue
        print(f"| {R} | {Q} | {cols['hb_p1_rms'][-1]:.6f}, {cols['hb_p2_rms'][-1]:.6f} | "
              f"{cols['p1_rms'][-1]:.6f}, {cols['p2_rms'][-1]:.6f} | {cols['hb_max_rel_diff'][-1]:.2e} | "
              f"{int(cols['hb_stable'][-1])} |", flush=True)
