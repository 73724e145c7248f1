"""The example two-mesh train of Al-shyyab & Kahraman, J. Sound Vib. 284 (2005) 151-172, Table 1.

Base radii r1..r4 = 0.10, 0.05, 0.10, 0.05 m; inertias 0.074, 0.0046, 0.0375, 0.0023 kg m^2;
mean mesh stiffnesses 5e8 and 2.5e8 N/m; mesh damping 2721 and 1360 N s/m (zeta = 0.05 by the
paper's pair-mass definition); T1 = 100 N m; b_c = 30 um, b1 = b2 = 1 (60 um total backlash);
kappa = 0.3 on both meshes (contact ratio 1.7), K = 1, n = 1, Gamma = 0.

``mesh_ratio`` is kept as the paper defines it, n = Z2/Z3 (Eq. 7 and the nomenclature). The
kinematics of the train give mesh 2 at Z3/Z2 times mesh 1 when gears 2 and 3 share a shaft; the
two agree for the paper's Z2 = Z3. The same train as a topology
(``gearhbm.model.parameter_sets.trains.paper_train``, the ``[train]`` study section) derives
Z3/Z2 from its tooth counts.
"""
from gearhbm.model.gears import GearData


def get_gear_data(**overrides) -> GearData:
    values = dict(
        base_radius=(0.10, 0.05, 0.10, 0.05),
        inertia=(0.074, 0.0046, 0.0375, 0.0023),
        mesh_stiffness=(5e8, 2.5e8),
        mesh_damping=(2721.0, 1360.0),
        torque=100.0,
        characteristic_length=30e-6,
        backlash=(30e-6, 30e-6),
        mesh1_stiffness=[[0.3, 0.0]],
        mesh2_stiffness=[[0.3, 0.0]],
        mesh_ratio=1,
        mesh_phase=0.0,
    )
    if "damping_ratio" in overrides:
        values.pop("mesh_damping")
    values.update(overrides)
    return GearData(**values)
