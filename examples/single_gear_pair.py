"""
The single gear pair
====================

One mesh is the same model with 1 x 1 matrices: ``p'' + 0.1 p' + (1 + 0.2 cos(Lambda t)) g(p) = 0.1``
with half backlash b = 1. The harmonic balance carries 15 harmonics; the branch is followed
through the folds of the softening primary resonance and of the parametric one near Lambda = 2.
"""
import matplotlib.pyplot as plt
from gearhbm import (ContinuationOptions, FloquetOptions, GearTrainModel, HarmonicBalance,
                     ModelParams, continuation)
from gearhbm import plotting

# Every coefficient explicit: W = omega^2, C = 2 zeta omega, mean force, half backlash,
# and the [cos, sin] amplitudes of the stiffness harmonics (one harmonic here).
params = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                     mesh_stiffness=[[[0.2, 0.0]]])
hb = HarmonicBalance(GearTrainModel(params, smoothing=0.0), harmonics=15, time_points=256)
branch = continuation(hb, "Lambda", 0.5, 3.0, options=ContinuationOptions(ds=0.01),
                      stability=FloquetOptions())

fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
plotting.plot_branch(branch, y="p1_rms", ax=ax)
plotting.plot_special_points(branch, y="p1_rms", ax=ax, branch=branch)
ax.set_title("single gear pair, 15 harmonics")
ax.legend(fontsize=8)
print(f"{len(branch)} points, status {branch.status}")
for sp in branch.special_points:
    print(f"{sp.kind:16s} Lambda = {sp.param:.4f}")
