"""Model parameters, Table 1 reduction and sign conventions (gearhbm.params, gearhbm.gears)."""
import math
from fractions import Fraction

import numpy as np
import pytest

import gearhbm
from gearhbm import ConfigError, GearData, ModelParams
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import gear_data, load_parameter_set
from gearhbm.model.params import as_fraction

NAME = "al-shyyab-kahraman-2005"

# Table 1 of Al-shyyab & Kahraman (2005), typed in here independently of the package.
R1, R2, R3, R4 = 0.10, 0.05, 0.10, 0.05
I1, I2, I3, I4 = 0.074, 0.0046, 0.0375, 0.0023
K1, K2 = 5e8, 2.5e8
T1, BC = 100.0, 30e-6


def table1_omega_c():
    I23 = I2 + I3
    m1 = I1 * I23 / (R1**2 * I23 + I1 * R2**2)   # Eq. 5a
    return math.sqrt(K1 / m1)


@pytest.fixture(scope="module")
def paper():
    return load_parameter_set(NAME)


@pytest.fixture(scope="module")
def physical():
    return load_parameter_set(NAME, convention="physical")


# --- Table 1 -> Eq. 6 ---------------------------------------------------------------------------
def test_natural_frequencies_match_paper(paper):
    wn = paper.natural_frequencies()
    assert wn[0] == pytest.approx(0.962, abs=1e-3)
    assert wn[1] == pytest.approx(1.865, abs=1e-3)
    # the paper rounds them to 0.96 and 1.86
    assert wn == pytest.approx([0.96, 1.86], abs=6e-3)


def test_characteristic_frequency(paper):
    wc = gear_data(NAME).characteristic_frequency()
    assert wc == pytest.approx(table1_omega_c(), rel=1e-12)
    assert wc == pytest.approx(9862, abs=1.0)
    assert wc == pytest.approx(9874, rel=2e-3)   # the paper's quoted value, 0.12 % away
    assert paper.meta["omega_c"] == pytest.approx(wc, rel=1e-12)


def test_paper_convention_coefficients(paper):
    np.testing.assert_allclose(paper.stiffness, [[1.0, 0.3053], [0.6106, 3.4045]], rtol=0, atol=5e-5)
    np.testing.assert_allclose(paper.damping, [[0.0537, 0.0164], [0.0328, 0.1827]], rtol=0, atol=5e-5)
    np.testing.assert_allclose(paper.force, [0.0463, 0.1863], rtol=0, atol=5e-5)
    # the paper: f2 = 4 f1 = 0.184 .. 0.185
    assert paper.force[1] == pytest.approx(4 * paper.force[0], rel=1e-2)
    np.testing.assert_array_equal(paper.backlash, [1.0, 1.0])
    np.testing.assert_allclose(paper.mesh_stiffness, [[[0.3, 0.0]], [[0.3, 0.0]]])
    assert paper.mesh_ratio == 1 and paper.mesh_phase == 0.0


def test_coefficients_from_first_principles(paper):
    """Eq. 5 and 6c evaluated by hand from Table 1."""
    wc = table1_omega_c()
    I23 = I2 + I3
    m1 = I1 * I23 / (R1**2 * I23 + I1 * R2**2)
    m2 = I23 / (R2 * R3)
    m3 = I4 * I23 / (R4**2 * I23 + I4 * R3**2)
    W = np.array([[K1 / m1, K2 / m2], [K1 / m2, K2 / m3]]) / wc**2
    np.testing.assert_allclose(paper.stiffness, W, rtol=1e-12)
    T4 = T1 * R2 * R4 / (R1 * R3)
    f = [R1 * T1 / (I1 * wc**2 * BC), R4 * T4 / (I4 * wc**2 * BC)]
    np.testing.assert_allclose(paper.force, f, rtol=1e-12)


def test_physical_convention_signs_and_static_mesh_forces(physical):
    W, C = physical.stiffness, physical.damping
    assert W[0, 1] < 0 and W[1, 0] < 0 and C[0, 1] < 0 and C[1, 0] < 0
    assert np.all(np.diag(W) > 0) and np.all(np.diag(C) > 0)
    assert np.all(physical.force > 0)
    # First principles: mesh force F1 = T1 / r1, F2 = F1 r2 / r3 (shaft of gears 2-3 in balance),
    # static deflection F / k, in units of b_c.
    F1 = T1 / R1
    F2 = F1 * R2 / R3
    expected = np.array([F1 / K1, F2 / K2]) / BC
    np.testing.assert_allclose(expected, [2e-6 / BC] * 2, rtol=1e-12)     # 2 um each
    np.testing.assert_allclose(physical.static_mesh_force(), expected, rtol=1e-10)
    assert physical.static_mesh_force() == pytest.approx([0.0667, 0.0667], abs=5e-5)
    np.testing.assert_allclose(physical.static_deflection(), expected + 1.0, rtol=1e-10)


def test_output_torque_balance():
    g = gear_data(NAME)
    assert g.output_torque() == pytest.approx(-T1 * R2 * R4 / (R1 * R3), rel=1e-14)
    assert g.output_torque() == pytest.approx(-25.0, rel=1e-12)
    # rigid train at rest in the paper's coordinates: gear 1: r1 F1 = T1; shaft 2-3: r2 F1 + r3 F2 = 0;
    # gear 4: r4 F2 = T4.
    F1 = T1 / R1
    F2 = -R2 * F1 / R3
    assert R4 * F2 == pytest.approx(g.output_torque(), rel=1e-14)


def test_raw_coordinates_give_opposite_mesh_forces(paper):
    """In the paper's own coordinates (Eq. 3) the consistent f2 is negative, and so is mesh force 2."""
    raw = paper.replace(force=np.array([paper.force[0], -paper.force[1]]))
    np.testing.assert_allclose(raw.static_mesh_force(), [2e-6 / BC, -2e-6 / BC], rtol=1e-10)


def test_conventions_share_natural_frequencies(paper, physical):
    np.testing.assert_allclose(paper.natural_frequencies(), physical.natural_frequencies(), rtol=1e-13)
    # and |W_ij|, |C_ij|, f are the same numbers
    np.testing.assert_allclose(np.abs(physical.stiffness), paper.stiffness, rtol=1e-14)
    np.testing.assert_allclose(np.abs(physical.damping), paper.damping, rtol=1e-14)
    np.testing.assert_allclose(physical.force, paper.force, rtol=1e-14)


def test_physical_is_paper_with_p2_flipped(paper, physical):
    """physical(t, S y) = S raw(t, y) with S = diag(1, -1, 1, -1) and raw = paper with f2 -> -f2.

    Substituting p2 = -q2 in Eq. 6 (the dead zone is odd) and multiplying equation 2 by -1 flips
    W12, W21, C12, C21 and f2. The paper's printed f2 = +|f2| already is the flipped value, so
    the physical model is the p2-flipped version of the paper model *with f2 negated*.
    """
    S = np.diag([1.0, -1.0, 1.0, -1.0])
    raw = paper.replace(force=np.array([paper.force[0], -paper.force[1]]))
    f_raw, f_phys, f_paper = (GearTrainModel(m).rhs() for m in (raw, physical, paper))
    rng = np.random.default_rng(1)
    Lambda = 0.83
    P_raw, P_phys, P_paper = (GearTrainModel(m).P(Lambda) for m in (raw, physical, paper))
    worst_paper = 0.0
    for _ in range(20):
        # states on every side of the clearance (|p| < b and |p| > b on both flanks)
        y = np.concatenate([rng.uniform(-2.5, 2.5, 2), rng.uniform(-1, 1, 2)])
        t = rng.uniform(0, 20)
        lhs = np.asarray(f_phys(t, S @ y, P_phys)).ravel()
        rhs = S @ np.asarray(f_raw(t, y, P_raw)).ravel()
        np.testing.assert_allclose(lhs, rhs, rtol=1e-13, atol=1e-15)
        worst_paper = max(worst_paper, np.max(np.abs(lhs - S @ np.asarray(f_paper(t, y, P_paper)).ravel())))
    # without negating f2 the mapping fails by 2 f2 in the second acceleration
    assert worst_paper == pytest.approx(2 * paper.force[1], rel=1e-12)


def test_omega_c_override_scales_coefficients(paper):
    wc0 = paper.meta["omega_c"]
    wc = 9874.0
    q = load_parameter_set(NAME, omega_c=wc)
    assert q.meta["omega_c"] == wc
    np.testing.assert_allclose(q.stiffness, paper.stiffness * (wc0 / wc) ** 2, rtol=1e-13)
    np.testing.assert_allclose(q.damping, paper.damping * (wc0 / wc), rtol=1e-13)
    np.testing.assert_allclose(q.force, paper.force * (wc0 / wc) ** 2, rtol=1e-13)
    np.testing.assert_allclose(q.natural_frequencies(), paper.natural_frequencies() * wc0 / wc, rtol=1e-12)
    with pytest.raises(ConfigError) as ei:
        load_parameter_set(NAME, omega_c=-1.0)
    assert ei.value.field == "model.omega_c"


def test_damping_ratio_reproduces_table1_damping():
    g = gear_data(NAME, damping_ratio=0.05)
    c = g.damping_coefficients()
    m12 = I1 * I2 / (R1**2 * I2 + R2**2 * I1)
    m34 = I3 * I4 / (R3**2 * I4 + R4**2 * I3)
    np.testing.assert_allclose(c, [2 * 0.05 * math.sqrt(K1 * m12), 2 * 0.05 * math.sqrt(K2 * m34)], rtol=1e-12)
    # Table 1 lists 2721 and 1360 N s/m (the formula gives 2714 and 1359: the paper's zeta is rounded)
    assert c[0] == pytest.approx(2721, rel=3e-3)
    assert c[1] == pytest.approx(1360, rel=1e-3)
    m = load_parameter_set(NAME, damping_ratio=0.05)
    np.testing.assert_allclose(m.damping, load_parameter_set(NAME).damping, rtol=3e-3)


def test_gear_data_needs_exactly_one_damping():
    with pytest.raises(ConfigError) as ei:
        gear_data(NAME, mesh_damping=None)
    assert ei.value.field == "gears.mesh_damping"


def test_unknown_convention_and_preset():
    with pytest.raises(ConfigError) as ei:
        load_parameter_set(NAME, convention="sideways")
    assert ei.value.field == "model.convention"
    with pytest.raises(ConfigError) as ei:
        load_parameter_set("al-shyyab-kahraman-2006")
    assert ei.value.field == "model.preset"
    assert load_parameter_set("Al_Shyyab Kahraman 2005").stiffness.shape == (2, 2)


# --- ModelParams validation -------------------------------------------------------------------------
def single(**kw):
    d = dict(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0])
    d.update(kw)
    return ModelParams(**d)


@pytest.mark.parametrize("kw,field", [
    (dict(backlash=[-1.0]), "model.backlash"),
    (dict(backlash=[0.0]), "model.backlash"),
    (dict(backlash=[1.0, 1.0]), "model.backlash"),
    (dict(stiffness=[[1.0, 0.2]]), "model.stiffness"),
    (dict(stiffness=[[1.0, 0.2], [0.1, 1.0], [0, 0]]), "model.stiffness"),
    (dict(stiffness=[[-1.0]]), "model.stiffness"),
    (dict(stiffness=[[np.nan]]), "model.stiffness"),
    (dict(damping=[[0.1, 0], [0, 0.1]]), "model.damping"),
    (dict(force=[0.1, 0.2]), "model.force"),
    (dict(force=["a"]), "model.force"),
    (dict(mesh_stiffness=[[1.2, 0.0]]), "model.mesh1_stiffness"),
    (dict(mesh_stiffness=[[[0.6, 0.0], [-0.5, 0.0]]]), "model.mesh1_stiffness"),
    (dict(mesh_stiffness=[[[0.3, 0.0, 0.1]]]), "model.mesh1_stiffness"),
    (dict(force_harmonics=[[[0.1]]]), "model.force1_harmonics"),
    (dict(mesh_ratio=-2), "model.mesh_ratio"),
    (dict(mesh_ratio=0), "model.mesh_ratio"),
    (dict(mesh_ratio="two"), "model.mesh_ratio"),
    (dict(mesh_ratio=math.pi), "model.mesh_ratio"),
    (dict(mesh_phase="x"), "model.mesh_phase"),
    (dict(mesh_phase=np.inf), "model.mesh_phase"),
])
def test_model_params_errors_name_the_field(kw, field):
    with pytest.raises(ConfigError) as ei:
        single(**kw)
    assert ei.value.field == field
    assert field in str(ei.value)


def test_two_mesh_stiffness_harmonic_making_kappa2_negative():
    p = load_parameter_set(NAME)
    with pytest.raises(ConfigError) as ei:
        p.replace(mesh_stiffness=[[[0.3, 0.0]], [[0.7, 0.8]]])      # min kappa_2 = 1 - 1.063 < 0
    assert ei.value.field == "model.mesh2_stiffness"
    ok = p.replace(mesh_stiffness=[[[0.3, 0.0]], [[0.5, 0.5]]])
    assert ok.min_mesh_stiffness(1) == pytest.approx(1 - math.sqrt(0.5), abs=1e-6)


def test_unstable_stiffness_matrix_refused():
    with pytest.raises(ConfigError) as ei:
        ModelParams(stiffness=[[1.0, 2.0], [2.0, 1.0]], damping=np.eye(2) * 0.1, force=[0, 0], backlash=[1, 1])
    assert ei.value.field == "model.stiffness"


def test_model_params_are_frozen_and_derived_quantities():
    p = single(mesh_stiffness=[[[0.2, 0.1]]], force_harmonics=[[[0.05, 0.0], [0.0, 0.01]]])
    assert p.n_mesh == 1 and p.n_stiffness_harmonics == 1 and p.n_force_harmonics == 2
    assert p.min_mesh_stiffness(0) == pytest.approx(1 - math.hypot(0.2, 0.1), abs=1e-6)
    with pytest.raises(ValueError):
        p.stiffness[0, 0] = 2.0
    assert p.static_mesh_force() == pytest.approx([0.1])
    assert p.static_deflection() == pytest.approx([1.1])
    # reversed load: the other flank (g = p + b) carries it
    assert single(force=[-0.1]).static_deflection() == pytest.approx([-1.1])


@pytest.mark.parametrize("value,expected", [
    ("3/2", Fraction(3, 2)), (" 6/4 ", Fraction(3, 2)), (1.5, Fraction(3, 2)), (2, Fraction(2)),
    ([3, 2], Fraction(3, 2)), ((34, 17), Fraction(2)), (0.25, Fraction(1, 4)), ("1", Fraction(1)),
    (Fraction(5, 3), Fraction(5, 3)),
])
def test_as_fraction(value, expected):
    fr = as_fraction("model.mesh_ratio", value)
    assert fr == expected and isinstance(fr, Fraction)


@pytest.mark.parametrize("value", ["abc", -1, 0, "0/1", "1/0", True, None, math.pi, 1 / 3 + 1e-9, [1, 0], "1/65"])
def test_as_fraction_errors(value):
    with pytest.raises(ConfigError) as ei:
        as_fraction("gears.mesh_ratio", value)
    assert ei.value.field == "gears.mesh_ratio"


def test_gear_data_validation_names_fields():
    with pytest.raises(ConfigError) as ei:
        gear_data(NAME, base_radius=(0.1, 0.05, -0.1, 0.05))
    assert ei.value.field == "gears.base_radius"
    with pytest.raises(ConfigError) as ei:
        gear_data(NAME, mesh_ratio="x")
    assert ei.value.field == "gears.mesh_ratio"
