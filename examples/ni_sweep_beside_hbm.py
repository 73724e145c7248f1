"""
An NI sweep beside the HB branch, in your own axes
==================================================

Numerical integration (CasADi CVODES) swept up and down in Lambda over the mode-1 resonance,
drawn with ``plotting.plot_sweep`` into a matplotlib axes of your own, beside the HB branch
drawn by ``plotting.plot_branch(branch, ax=ax)``. The up sweep stays on the lower branch until
the jump-up at 0.836, the down sweep on the upper one until the jump-down near 0.57.
"""
import numpy as np
import matplotlib.pyplot as plt
from gearhbm import (ContinuationOptions, FloquetOptions, GearTrainModel, HarmonicBalance,
                     continuation, load_parameter_set, sweep)
from gearhbm import plotting

model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"), smoothing=0.0)
hb = HarmonicBalance(model, harmonics=3, time_points=512)
branch = continuation(hb, "Lambda", 0.4, 1.1, options=ContinuationOptions(ds=0.01),
                      stability=FloquetOptions())

# NI costs about 200x more per point than HB: a coarse grid of 15 frequencies each way
Lambdas = np.round(np.arange(0.45, 1.05 + 1e-9, 0.04), 4)
up = sweep(model, Lambdas, "up")
down = sweep(model, Lambdas[::-1], "down")

fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
plotting.plot_branch(branch, y="p1_rms", ax=ax)
plotting.plot_sweep(up, y="p1_rms", ax=ax)
plotting.plot_sweep(down, y="p1_rms", ax=ax)
ax.axvline(0.836, color="0.7", linewidth=0.8, zorder=0)   # the paper's jump-up frequency
ax.legend(fontsize=8, loc="upper left")
for s in (up, down):
    print(s.direction, "periods found:", sorted(set(int(p) for p in s.period)))
