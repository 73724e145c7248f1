"""
Fig. 2 in ten lines
===================

The paper's Fig. 2: the period-1 frequency response of the Table 1 train by harmonic balance
(R = 3 harmonics, Q = 512 time points, exact dead zone), traced by pseudo-arclength continuation
through its folds, with Floquet stability at every point.
"""
import matplotlib.pyplot as plt
from gearhbm import (ContinuationOptions, FloquetOptions, GearTrainModel, HarmonicBalance,
                     continuation, load_parameter_set)
from gearhbm import plotting

model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"), smoothing=0.0)
hb = HarmonicBalance(model, harmonics=3, time_points=512)
branch = continuation(hb, "Lambda", 0.2, 2.6, options=ContinuationOptions(ds=0.01),
                      stability=FloquetOptions())
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
for ax, y in zip(axes, ("p1_rms", "p2_rms")):
    plotting.plot_branch(branch, y=y, ax=ax)
    plotting.plot_special_points(branch, y=y, ax=ax, branch=branch)
axes[0].legend(fontsize=8)

# %%
# The folds are the jumps of the softening resonances; the period doublings bound the band
# without a stable period-1 motion (1.7364-2.0548; the paper: 1.71-2.05).
print(f"{len(branch)} points, status {branch.status}")
for sp in branch.special_points:
    print(f"{sp.kind:16s} Lambda = {sp.param:.4f}")
