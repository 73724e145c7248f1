"""
Continuation in kappa and in load
=================================

Any parameter of the model can be the continuation parameter, with the mesh frequency held
fixed: here the stiffness fluctuation ``kappa`` (both meshes' first harmonic) at Lambda = 0.8,
just below the mode-1 jump-up, and the load scale (the mean forces times a factor) at the same
Lambda.
"""
import matplotlib.pyplot as plt
from gearhbm import (ContinuationOptions, FloquetOptions, GearTrainModel, HarmonicBalance,
                     continuation, load_parameter_set)
from gearhbm import plotting

model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"), smoothing=0.0)
hb = HarmonicBalance(model, harmonics=3, time_points=512)
opts = ContinuationOptions(ds=0.01)

# kappa from 0.05 to 0.4 at Lambda = 0.8 (the paper's value is 0.3)
by_kappa = continuation(hb, "kappa", 0.05, 0.4, Lambda=0.8, options=opts, stability=FloquetOptions())
# the transmitted load from half to twice the paper's, at the same frequency
by_load = continuation(hb, "load_scale", 0.5, 2.0, Lambda=0.8, options=opts, stability=FloquetOptions())

fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
plotting.plot_branch(by_kappa, y="p1_rms", ax=axes[0])
plotting.plot_branch(by_load, y="p1_rms", ax=axes[1])
axes[0].set_title("Lambda = 0.8, stiffness fluctuation kappa")
axes[1].set_title("Lambda = 0.8, load scale")
axes[0].legend(fontsize=8)
for name, b in (("kappa", by_kappa), ("load_scale", by_load)):
    print(f"{name}: {len(b)} points from {b.param[0]:.3f} to {b.param[-1]:.3f}, status {b.status}, "
          f"{int(b.stable.sum())} stable")
