"""Gear-train topologies (gearhbm.model.train): the reduction, the kinematics and the refusals."""
import dataclasses
from fractions import Fraction

import numpy as np
import pytest

from gearhbm.errors import ArgumentError
from gearhbm.model import parameter_sets, reduction
from gearhbm.model.parameter_sets import trains
from gearhbm.model.train import Gear, GearTrain, Mesh, Shaft



def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- the paper's train ---------------------------------------------------------------------------
def test_paper_train_gives_the_physical_preset_to_1e12():
    ref = parameter_sets.load_parameter_set("al-shyyab-kahraman-2005", convention="physical")
    p = trains.paper_train().to_model()
    for name in ("stiffness", "damping", "force", "backlash"):
        assert rel(getattr(p, name), getattr(ref, name)) < 1e-12, name
    assert np.array_equal(p.mesh_stiffness, ref.mesh_stiffness)
    assert p.mesh_ratio == ref.mesh_ratio == 1 and p.mesh_phase == ref.mesh_phase
    assert abs(p.meta["omega_c"] / ref.meta["omega_c"] - 1) < 1e-12
    assert p.meta["b_c"] == ref.meta["b_c"]


def test_paper_train_with_damping_ratio_gives_the_preset_with_damping_ratio():
    ref = parameter_sets.load_parameter_set("al-shyyab-kahraman-2005", convention="physical", damping_ratio=0.05)
    t = trains.paper_train()
    t = dataclasses.replace(t, meshes=tuple(dataclasses.replace(m, damping=None, damping_ratio=0.05) for m in t.meshes))
    assert rel(t.to_model().damping, ref.damping) < 1e-12


def test_mesh_ratio_is_z3_over_z2_not_the_papers_z2_over_z3():
    t = trains.paper_train(gears=(Gear("g1", 80, 0.074, base_radius=0.10), Gear("g2", 40, 0.0046, base_radius=0.05),
                                  Gear("g3", 60, 0.0375, base_radius=0.10), Gear("g4", 30, 0.0023, base_radius=0.05)))
    assert t.mesh_ratios() == (Fraction(1), Fraction(60, 40))
    assert t.to_model().mesh_ratio == Fraction(3, 2)


def test_omega_c_given_replaces_the_formula():
    p = trains.paper_train().to_model(omega_c=9874.0)
    ref = parameter_sets.load_parameter_set("al-shyyab-kahraman-2005", convention="physical", omega_c=9874.0)
    assert rel(p.stiffness, ref.stiffness) < 1e-12 and rel(p.force, ref.force) < 1e-12


def test_only_the_physical_convention():
    with pytest.raises(ArgumentError, match="train.convention"):
        trains.paper_train().to_model(convention="paper")


def test_single_pair_is_one_mesh_of_unit_frequency():
    p = trains.single_pair().to_model()
    assert p.n_mesh == 1 and p.stiffness[0, 0] == pytest.approx(1.0, rel=1e-14)
    assert p.force[0] > 0


# --- the reducer -----------------------------------------------------------------------------
@pytest.mark.parametrize("factory", [trains.three_stage_reducer, trains.three_stage_reducer_flexible,
                                     trains.pinion_two_gears, trains.paper_train])
def test_reduction_is_a_positive_definite_tree_with_balanced_static_loads(factory):
    red = factory().reduce()
    n_el, n_b = red.A.shape
    assert n_el == n_b - 1 and np.linalg.matrix_rank(red.A) == n_el
    assert np.allclose(red.A @ red.rigid_mode, 0, atol=1e-14 * np.abs(red.A).max())
    assert abs(red.rigid_mode @ red.torque) < 1e-12 * abs(red.torque).max()      # no net power
    assert np.allclose(red.A.T @ red.static_force, red.torque, rtol=0, atol=1e-9 * abs(red.torque).max())
    mesh = [i for i, e in enumerate(red.elements) if e == "mesh"]
    assert np.all(red.static_force[mesh] > 0)
    # W = G K / omega_c^2: K^(1/2) G K^(1/2) is symmetric positive definite (mass-normalized).
    W = red.G * red.stiffness[None, :] / red.omega_c**2
    sk = np.sqrt(red.stiffness)
    S = (sk[:, None] * red.G * sk[None, :]) / red.omega_c**2
    assert np.allclose(S, S.T, rtol=1e-13)
    assert np.all(np.linalg.eigvalsh(S) > 0)
    assert np.allclose(np.sort(np.linalg.eigvals(W).real), np.sort(np.linalg.eigvalsh(S)), rtol=1e-10)
    assert W[0, 0] == pytest.approx(1.0, rel=1e-14)
    # the dimensionless static balance W g = f gives the static forces: g_l = F_l / (k_l b_c)
    W2, _, f, _ = reduction.dimensionless(red)
    assert np.allclose(W2, W, rtol=1e-14)
    g = np.linalg.solve(W2, f)
    assert np.allclose(g * red.stiffness * red.b_c, red.static_force, rtol=1e-10)


def test_reducer_kinematics_and_scales():
    t = trains.three_stage_reducer()
    assert t.mesh_ratios() == (Fraction(1), Fraction(1, 3), Fraction(1, 9))
    red = t.reduce()
    assert red.torque[-1] == pytest.approx(27 * 100.0)              # 27:1, all power out
    out = trains.pinion_two_gears().reduce()
    assert out.static_force[0] == pytest.approx(out.static_force[1])  # equal shares, one pinion
    assert trains.pinion_two_gears().mesh_ratios() == (1, 1)


def test_flexible_shaft_adds_a_twist_coordinate():
    red = trains.three_stage_reducer_flexible().reduce()
    assert red.elements == ("mesh", "mesh", "mesh", "shaft")
    r_ref = trains.three_stage_reducer_flexible().gear("g2").radius
    assert red.stiffness[3] == pytest.approx(2.0e5 / r_ref**2)
    assert red.backlash[3] == 0


@pytest.mark.parametrize("factory", [trains.three_stage_reducer, trains.three_stage_reducer_flexible])
def test_general_trains_build_with_the_new_fields(factory):
    p = factory().to_model()
    assert p.n_mesh == len(factory().reduce().elements)
    assert tuple(p.mesh_ratios)[:3] == (1, Fraction(1, 3), Fraction(1, 9))


def test_presets_round_trip_through_their_toml():
    import tomllib
    for name, factory in trains.TRAINS.items():
        d = tomllib.loads(trains.toml_snippet(name))["train"]
        assert GearTrain.from_dict(d) == factory(), name
    assert parameter_sets.gear_train("single_pair") == trains.single_pair()


# --- refusals --------------------------------------------------------------------------------
def refused(field, make):
    with pytest.raises(ArgumentError) as err:
        make()
    assert err.value.field == field, str(err.value)
    assert "\n" not in str(err.value)


def replaced(parts, i, **changes):
    parts = list(parts)
    parts[i] = dataclasses.replace(parts[i], **changes)
    return tuple(parts)


def test_bad_topologies_are_refused_naming_the_field():
    t = trains.paper_train()
    g, s, m = t.gears, t.shafts, t.meshes
    build = lambda **c: dataclasses.replace(t, **c)           # noqa: E731
    # a mesh between two gears of one shaft
    refused("train.meshes[1].gears", lambda: build(meshes=replaced(m, 1, gears=("g2", "g3"))))
    # a gear on no shaft
    refused("train.gears[3]", lambda: build(shafts=s[:2]))
    # a disconnected train: a fifth gear on its own shaft, meshed with nothing
    refused("train.meshes", lambda: build(gears=g + (Gear("g5", 20, 1e-3, base_radius=0.05),),
                                          shafts=s + (Shaft("loose", ("g5",)),)))
    # zero teeth
    refused("train.gears[1].teeth", lambda: build(gears=replaced(g, 1, teeth=0)))
    refused("train.gears[1].teeth", lambda: build(gears=replaced(g, 1, teeth=-4)))
    # a loop: a third mesh joining the input and output shafts
    refused("train.meshes[2].gears", lambda: build(meshes=m + (dataclasses.replace(m[1], gears=("g1", "g4")),)))
    # radii inconsistent with the tooth counts
    refused("train.meshes[0].gears", lambda: build(gears=replaced(g, 1, teeth=41)))
    # other fields
    refused("train.meshes[0].gears", lambda: build(meshes=replaced(m, 0, gears=("g1", "gx"))))
    refused("train.shafts[1].gears", lambda: build(shafts=replaced(s, 1, gears=("g2", "g1"))))
    refused("train.gears[0].base_radius", lambda: build(gears=replaced(g, 0, module=0.003)))
    refused("train.meshes[1].damping_ratio", lambda: build(meshes=replaced(m, 1, damping_ratio=0.05)))
    refused("train.meshes[0].backlash", lambda: build(meshes=replaced(m, 0, backlash=0.0)))
    refused("train.meshes[1].kind", lambda: build(meshes=replaced(m, 1, kind="helical")))
    refused("train.meshes[0].phase", lambda: build(meshes=replaced(m, 0, phase=0.5)))
    refused("train.input_gear", lambda: build(input_gear="g9"))
    refused("train.output_gears", lambda: build(output_gears=("g1",)))
    refused("train.output_shares", lambda: build(output_shares=(0.7,), output_gears=("g4",)))
    refused("train.shafts[1].stiffness", lambda: build(shafts=replaced(s, 1, stiffness=-1.0)))


def test_a_flexible_segment_between_two_gears_of_a_longer_shaft():
    t = trains.three_stage_reducer()
    g = t.gears + (Gear("extra", 24, 1e-3, module=0.004),)
    s = replaced(t.shafts, 1, gears=("g2", "g3", "extra"), stiffness=1e5, between=("g2", "g3"))
    red = dataclasses.replace(t, gears=g, shafts=s).reduce()
    assert red.topology.bodies[1:3] == (("g2",), ("g3", "extra"))
    refused("train.shafts[1].between", lambda: dataclasses.replace(
        t, gears=g, shafts=replaced(t.shafts, 1, gears=("g2", "g3", "extra"), stiffness=1e5,
                                    between=("g2", "extra"))))


def test_internal_mesh_keeps_the_sense_of_rotation():
    ring = trains.single_pair(
        gears=(Gear("pinion", 20, 1e-3, base_radius=0.02), Gear("ring", 80, 0.05, base_radius=0.08)),
        shafts=(Shaft("in", ("pinion",)), Shaft("out", ("ring",))),
        meshes=(Mesh(("pinion", "ring"), 4e8, 30e-6, damping_ratio=0.05, kind="internal"),),
        input_gear="pinion", output_gears=("ring",))
    red = ring.reduce()
    assert red.rigid_mode[1] == pytest.approx(0.25)                  # same sense, 4:1
    assert red.static_force[0] == pytest.approx(100.0 / 0.02)


@pytest.mark.parametrize("factory", [trains.three_stage_reducer_flexible, trains.pinion_two_gears])
def test_reduced_equations_are_the_body_equations(factory):
    """Integrate M theta'' = T - A^T F(A theta, A theta') of the bodies and the reduced
    z'' + G F(z, z') = A M^-1 T from the same state: z = A theta throughout (dead zones, a
    time-varying mesh stiffness and a flexible shaft included)."""
    from scipy.integrate import solve_ivp
    red = factory().reduce()
    A, M, T, k, c, b = red.A, red.inertia, red.torque, red.stiffness, red.damping, red.backlash
    mesh = np.array([e == "mesh" for e in red.elements])
    w = 0.7 * red.omega_c

    def force(z, dz, t):
        g = np.where(mesh, np.maximum(z - b, 0) + np.minimum(z + b, 0), z)
        kappa = np.where(mesh, 1 + 0.3 * np.cos(w * t * np.arange(1, len(z) + 1)), 1.0)
        return k * kappa * g + c * dz

    n = M.size

    def bodies(t, y):
        th, om = y[:n], y[n:]
        return np.concatenate([om, (T - A.T @ force(A @ th, A @ om, t)) / M])

    G, rhs = (A / M) @ A.T, A @ (T / M)

    def reduced(t, y):
        z, dz = y[: len(k)], y[len(k):]
        return np.concatenate([dz, rhs - G @ force(z, dz, t)])

    rng = np.random.default_rng(1)
    th0, om0 = rng.normal(size=n) * 1e-5, rng.normal(size=n) * 0.1
    times = np.linspace(0, 40 / red.omega_c, 9)
    opts = dict(method="DOP853", rtol=1e-11, atol=1e-15, t_eval=times)
    yb = solve_ivp(bodies, times[[0, -1]], np.concatenate([th0, om0]), **opts).y
    yr = solve_ivp(reduced, times[[0, -1]], np.concatenate([A @ th0, A @ om0]), **opts).y
    z_bodies = A @ yb[:n]
    assert np.max(np.abs(z_bodies - yr[: len(k)])) < 1e-7 * np.max(np.abs(yr[: len(k)]))
