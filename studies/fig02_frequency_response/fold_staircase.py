"""The lower (jump-down) folds of Fig. 2 as the sampled dead zone resolves them, for Q = 512,
1024 and 2048: with fine continuation steps each is a short staircase of folds (the HB Jacobian
jumps whenever an AFT sample crosses the clearance), and the staircase narrows as Q grows.

Run: python studies/fig02_frequency_response/fold_staircase.py   (about 30 s)
"""
import numpy as np

import gearhbm
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.hbm import HarmonicBalance

FINE = ContinuationOptions(ds=5e-4, ds_max=5e-4)


def folds(Q, start, stop, R=3):
    model = gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))
    hb = HarmonicBalance(model, R, Q)
    br = continuation(hb, "Lambda", start, stop, options=FINE)
    return np.array([s.param for s in br.special_points if s.kind == "fold"])


def main():
    print("Q      mode-1 jump-down folds (branch traced over Lambda 0.5-0.9)   width")
    for Q in (512, 1024, 2048):
        f = folds(Q, 0.5, 0.9)
        f = f[f < 0.7]                       # leave out the jump-up fold (0.8355)
        print(f"{Q:<6d} {len(f):2d} folds on {f.min():.5f}-{f.max():.5f}{'':24s} {np.ptp(f):.1e}")
    f = folds(512, 1.1, 1.7)
    f = f[f < 1.4]                           # leave out the jump-up fold (1.5340)
    print(f"mode-2 jump-down, Q = 512: {len(f)} folds on {f.min():.5f}-{f.max():.5f} (width {np.ptp(f):.1e})")


if __name__ == "__main__":
    main()
