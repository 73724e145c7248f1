"""
A small grid with a map
=======================

A multi-case study written to a temporary folder and run through the public API: a 3 x 3 grid
over the stiffness fluctuation kappa and the damping ratio zeta of the Table 1 train, one full
frequency response (HB branch with Floquet stability) per case. The study's ``summary.csv`` has
one row per case; here its peak rms is drawn as a map in our own axes.
"""
import csv
import tempfile
from pathlib import Path

import numpy as np
import matplotlib.pyplot as plt
import gearhbm

STUDY = """
[study]
name = "tiny_grid"
description = "3 x 3 grid over kappa and zeta (example)"

[model]
preset = "al-shyyab-kahraman-2005"

[hbm]
harmonics = 3
time_points = 512

[continuation]
start = 0.3
stop = 2.4

[figures]
kinds = []

[grid]
model.set.kappa = [0.1, 0.2, 0.3]
model.overrides.damping_ratio = [0.03, 0.05, 0.07]

[maps]
x = "model.set.kappa"
y = "model.overrides.damping_ratio"
quantities = ["p1_peak_rms_stable", "unstable_width"]
"""

with tempfile.TemporaryDirectory() as tmp:
    folder = Path(tmp) / "tiny_grid"
    study = gearhbm.Study.load(text=STUDY)
    result = study.run(out=folder)             # writes the folder: results/, figures/, manifest
    with open(folder / "results" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    print(sorted(p.name for p in (folder / "figures").glob("*.png")))

# %%
# ``summary.csv``: one row per case, named by its grid values.
kappa = sorted({float(r["model.set.kappa"]) for r in rows})
zeta = sorted({float(r["model.overrides.damping_ratio"]) for r in rows})
peak = np.full((len(zeta), len(kappa)), np.nan)
for r in rows:
    i = zeta.index(float(r["model.overrides.damping_ratio"]))
    j = kappa.index(float(r["model.set.kappa"]))
    peak[i, j] = float(r["p1_peak_rms_stable"])

fig, ax = plt.subplots(figsize=(5, 3.8), layout="constrained")
mesh = ax.pcolormesh(kappa, zeta, peak, shading="nearest", cmap="viridis")
fig.colorbar(mesh, ax=ax, label="p1 peak rms (stable HBM)")
ax.set_xlabel("stiffness fluctuation kappa")
ax.set_ylabel("damping ratio zeta")
for r in rows:
    print(r["case"] if "case" in r else "", r["model.set.kappa"], r["model.overrides.damping_ratio"],
          r["p1_peak_rms_stable"], r["unstable_width"])
