"""
Mesh-phase optimization
=======================

The mesh phase Gamma that minimizes the worst mesh's peak rms over the band 0.5-1.7 of the
Table 1 train (``studies/opt_mesh_phase`` in small): IPOPT on the harmonic-balance equations
with the resonance peaks as unknowns, from one start, then the optimum verified by a full
continuation with Floquet stability. The committed study, with four starts, NI and a 72-point
grid, finds Gamma = 5.135 (peak 0.1738 against 0.1958 at Gamma = 0).
"""
import csv
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import gearhbm

STUDY = """
[study]
name = "opt_mesh_phase_small"
description = "mesh phase Gamma, one start (example)"

[model]
preset = "al-shyyab-kahraman-2005"

[hbm]
harmonics = 3
time_points = 512

[continuation]
start = 0.3
stop = 1.75

[stability]
method = "rk4"

[design]
variables = [{ name = "phase", lower = 0.0, upper = 6.283185307179586, initial = 4.71238898038469 }]

[objective]
band = [0.5, 1.7]
measure = "peak"
response = "max"

[nlp]
formulation = "peaks"
max_iter = 30
trust_radius = 0.05
max_radius = 0.1
warm_ds_max = 0.1
"""

with tempfile.TemporaryDirectory() as tmp:
    folder = Path(tmp) / "opt"
    gearhbm.Study.load(text=STUDY).run(out=folder)
    with open(folder / "results" / "designs_tried.csv", newline="") as f:
        tried = list(csv.DictReader(f))
    before_after = plt.imread(folder / "figures" / "before_after.png")

# %%
# Every start, verification and correction is a row of ``designs_tried.csv``.
for row in tried:
    print(f"{row['stage']:8s} Gamma = {float(row['phase']):.4f}  NLP objective {float(row['nlp_objective']):.5f}"
          f"  {row['nlp_status']}")

# %%
# The study's own figure: the response before (Gamma = 0) and after.
fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
ax.imshow(before_after)
ax.set_axis_off()
