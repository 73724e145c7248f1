"""Convergence of the Fig. 2 special points in R, Q and smoothing eps, and the sign conventions.

Run: python studies/fig02_frequency_response/convergence.py
Writes results/convergence.csv (one row per discretisation) next to this file.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import gearhbm
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.io import write_rows_csv

CASES = [  # (label, convention, R, Q, eps[, aft]); aft "sampled" unless given
    ("paper R=3 Q=256", "paper", 3, 256, 0.0),
    ("paper R=3 Q=512", "paper", 3, 512, 0.0),
    ("paper R=3 Q=1024", "paper", 3, 1024, 0.0),
    ("paper R=3 Q=2048", "paper", 3, 2048, 0.0),
    ("paper R=5 Q=1024", "paper", 5, 1024, 0.0),
    ("paper R=7 Q=1024", "paper", 7, 1024, 0.0),
    ("paper R=9 Q=1024", "paper", 9, 1024, 0.0),
    ("paper R=12 Q=2048", "paper", 12, 2048, 0.0),
    ("paper R=3 Q=512 eps=1e-2", "paper", 3, 512, 1e-2),
    ("paper R=3 Q=512 eps=1e-3", "paper", 3, 512, 1e-3),
    ("paper R=3 Q=512 eps=1e-4", "paper", 3, 512, 1e-4),
    ("paper R=3 Q=128 resolved", "paper", 3, 128, 0.0, "resolved"),
    ("paper R=3 Q=256 resolved", "paper", 3, 256, 0.0, "resolved"),
    ("paper R=3 Q=512 resolved", "paper", 3, 512, 0.0, "resolved"),
    ("paper R=9 Q=512 resolved", "paper", 9, 512, 0.0, "resolved"),
    ("physical R=3 Q=512", "physical", 3, 512, 0.0),
    ("physical R=9 Q=1024", "physical", 9, 1024, 0.0),
]


def main():
    rows = []
    for label, conv, R, Q, eps, *rule in CASES:
        aft = rule[0] if rule else "sampled"
        model = gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005", convention=conv),
                                       smoothing=eps)
        hb = HarmonicBalance(model, R, Q, aft=aft)
        t = time.perf_counter()
        br = continuation(hb, "Lambda", 0.2, 2.6, options=ContinuationOptions(ds=0.01, ds_max=0.05),
                          stability=FloquetOptions())
        wall = time.perf_counter() - t
        sp = {}
        for s in br.special_points:
            sp.setdefault(s.kind, []).append(round(s.param, 4))
        sep = br.param[np.argmax(np.max(br.contact, axis=1) > 0)]
        row = {"case": label, "convention": conv, "R": R, "Q": Q, "eps": eps, "aft": aft, "points": len(br),
               "folds": " ".join(map(str, sorted(sp.get("fold", [])))),
               "period_doubling": " ".join(map(str, sorted(sp.get("period_doubling", [])))),
               "neimark_sacker": " ".join(map(str, sorted(sp.get("neimark_sacker", [])))),
               "branch_points": " ".join(map(str, sorted(sp.get("branch_point", [])))),
               "first_separation": round(float(sep), 4),
               "max_p1_rms": round(float(np.max(br.rms()[:, 0])), 5),
               "max_p2_rms": round(float(np.max(br.rms()[:, 1])), 5),
               "max_liouville_error": float(np.max(br.liouville_error)), "status": br.status,
               "wall_s": round(wall, 2)}
        print(row)
        rows.append(row)
    write_rows_csv(Path(__file__).parent / "results" / "convergence.csv", rows)


if __name__ == "__main__":
    main()
