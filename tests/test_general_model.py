"""The general model (issue 11 item 1): L coordinates, per-mesh ratios and phases, shaft elements."""
from fractions import Fraction

import numpy as np
import pytest

from gearhbm.errors import ConfigError
from gearhbm.model.equations import GearTrainModel, ParameterLayout, Shape
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.model.params import ModelParams
from gearhbm.numerics import integrate
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance

NAME = "al-shyyab-kahraman-2005"
NO_JIT = FloquetOptions(jit=False)
# A three-coordinate train with cross couplings (positive eigenvalues, light damping).
W3 = [[1.0, 0.3, 0.1], [0.6, 3.4, 0.4], [0.2, 0.5, 2.0]]
C3 = (0.05 * np.array(W3)).tolist()


def three_mesh(**kw):
    """Three meshes, the third at n_3 = 3/2 of mesh 1 with its own phase (q = 2)."""
    d = dict(stiffness=W3, damping=C3, force=[0.02, 0.06, 0.03], backlash=[1, 1, 1],
             mesh_stiffness=[[[0.2, 0]], [[0.2, 0]], [[0.2, 0]]], mesh_ratios=[1, 1, "3/2"],
             mesh_phases=[0, 0, 0.4])
    d.update(kw)
    return ModelParams(**d)


def with_shaft(**kw):
    """Two meshes (the second at n_2 = 3/2) and a torsionally flexible shaft as coordinate 3."""
    d = dict(stiffness=W3, damping=C3, force=[0.02, 0.06, 0.03], backlash=[1, 1, 0],
             mesh_stiffness=[[[0.2, 0]], [[0.2, 0]], [[0, 0]]], mesh_ratios=[1, "3/2", 1],
             mesh_phases=[0, 0.4, 0], elements=["mesh", "mesh", "shaft"])
    d.update(kw)
    return ModelParams(**d)


def hb_from_ni(model, Lam, R, Q):
    """NI steady state at Lam, then HB (resolved AFT) started from its Fourier coefficients."""
    ss = integrate.steady_state(model, Lam)
    assert ss["period"] == 1
    hb = HarmonicBalance(model, R, Q, aft="resolved")
    x0 = np.zeros((model.n_mesh, hb.nc))
    n = min(hb.nc, ss["coefficients"].shape[1])
    x0[:, :n] = ss["coefficients"][:, :n]
    return ss, hb, hb.solve(Lam, x0=x0.ravel())


# --- ModelParams and the parameter layout -----------------------------------------------------
def test_defaults_and_derived_properties():
    paper = load_parameter_set(NAME)
    assert paper.mesh_ratios == (1, 1) and paper.mesh_phases == (0.0, 0.0)
    assert paper.elements == ("mesh", "mesh") and paper.meshes == (0, 1) and paper.n_meshes == 2
    assert not paper.is_general and paper.common_denominator == 1
    r = paper.replace(mesh_ratio=Fraction(3, 2), mesh_phase=0.7)
    assert r.mesh_ratios == (1, Fraction(3, 2)) and r.mesh_phases == (0.0, 0.7) and r.common_denominator == 2
    r2 = paper.replace(mesh_ratios=[1, "5/3"])
    assert r2.mesh_ratio == Fraction(5, 3) and r2.common_denominator == 3
    p = three_mesh(mesh_ratios=[1, "2/3", "3/4"])
    assert p.common_denominator == 12 and p.mesh_ratio == Fraction(2, 3)
    p2 = p.replace(mesh_ratio=Fraction(5, 4), mesh_phase=0.3)       # entry 2 of the lists
    assert p2.mesh_ratios == (1, Fraction(5, 4), Fraction(3, 4)) and p2.mesh_phases == (0.0, 0.3, 0.4)
    s = with_shaft()
    assert s.meshes == (0, 1) and s.n_meshes == 2 and s.n_mesh == 3 and s.is_general
    # summary: the new fields only beyond the paper's form (manifests of old studies unchanged)
    assert "elements" not in paper.summary() and "mesh_ratios" not in r.summary()
    sm = s.summary()
    assert sm["elements"] == ["mesh", "mesh", "shaft"] and sm["mesh_ratios"] == ["1", "3/2", "1"]
    assert sm["mesh_phases"] == [0.0, 0.4, 0.0] and sm["common_denominator"] == 2


def test_old_shapes_and_layouts_are_unchanged():
    paper = load_parameter_set(NAME)
    sh = Shape.of(paper, smooth=False)
    assert sh == Shape(2, 1, 0, 1, 1, False) and hash(sh) == hash(Shape(2, 1, 0, 1, 1, False))
    assert sh.structure() == [2, 1, 0, 1, 1, False]
    lay = ParameterLayout(sh)
    assert lay.names[-1] == "phase" and "phase2" not in lay.names
    assert lay.aliases()["phase2"] == ["phase"] and lay.aliases()["mesh_phase"] == ["phase"]
    assert lay.aliases()["b"] == ["b1", "b2"] and lay.aliases()["kappa"] == ["k1_c1", "k2_c1"]


def test_general_layout_names_phases_per_mesh_and_round_trips():
    p = three_mesh(mesh_phases=[0, 0.2, 0.4])
    m = GearTrainModel(p)
    assert m.shape.mesh_cycles == (2, 2, 3) and m.shape.ratio_den == 2
    lay = m.layout
    assert lay.names[-2:] == ["phase2", "phase3"] and "phase" not in lay.names
    assert lay.aliases()["phase"] == ["phase2"]
    P = m.P(0.9)
    assert P[lay.index["phase3"]] == 0.4
    back = lay.unpack(P, p)
    assert back.mesh_phases == (0.0, 0.2, 0.4) and back.mesh_ratios == p.mesh_ratios
    s = GearTrainModel(with_shaft())
    assert s.layout.names[-1] == "phase2" and "phase3" not in s.layout.names
    assert s.layout.aliases()["b"] == ["b1", "b2"] and s.layout.aliases()["kappa"] == ["k1_c1", "k2_c1"]
    assert np.isclose(m.excitation_period(0.9), 2 * np.pi * 2 / 0.9)


@pytest.mark.parametrize("kw,field", [
    (dict(backlash=[1, 1, 0.5]), "model.backlash"),                 # a shaft has no clearance
    (dict(backlash=[1, 0, 0]), "model.backlash"),                   # a mesh needs b > 0
    (dict(mesh_ratios=[1, "3/2"]), "model.mesh_ratios"),            # wrong length
    (dict(mesh_ratios=[2, "3/2", 1]), "model.mesh_ratios"),         # n_1 != 1
    (dict(mesh_ratios=[1, "3/2", 2]), "model.mesh_ratios"),         # a shaft turns at no mesh frequency
    (dict(mesh_phases=[0.1, 0, 0]), "model.mesh_phases"),           # Gamma_1 != 0
    (dict(mesh_phases=[0, 0, 0.3]), "model.mesh_phases"),           # a shaft has no phase
    (dict(elements=["mesh", "mesh", "spring"]), "model.elements"),  # bad kind
    (dict(elements=["mesh", "shaft"]), "model.elements"),           # wrong length
    (dict(elements=["shaft", "shaft", "shaft"], backlash=[0, 0, 0], mesh_stiffness=None), "model.elements"),
    (dict(mesh_stiffness=[[[0.2, 0]], [[0.2, 0]], [[0.1, 0]]]), "model.mesh3_stiffness"),
    # with a shaft as coordinate 1, mesh 1 is coordinate 2: n = 1 and Gamma = 0 there
    (dict(elements=["shaft", "mesh", "mesh"], backlash=[0, 1, 1], mesh_ratios=[1, "3/2", 1],
          mesh_phases=None, mesh_stiffness=None), "model.mesh_ratios"),
    (dict(elements=["shaft", "mesh", "mesh"], backlash=[0, 1, 1], mesh_ratios=None,
          mesh_phases=[0, 0.4, 0], mesh_stiffness=None), "model.mesh_phases"),
])
def test_bad_general_models_are_refused_with_one_line_naming_the_field(kw, field):
    with pytest.raises(ConfigError) as ei:
        with_shaft(**kw)
    assert ei.value.field == field
    assert field in str(ei.value) and "\n" not in str(ei.value)


def test_two_mesh_scalars_must_agree_with_the_lists():
    with pytest.raises(ConfigError) as ei:
        three_mesh(mesh_ratios=None, mesh_phases=None, mesh_ratio=Fraction(3, 2))
    assert ei.value.field == "model.mesh_ratio"
    with pytest.raises(ConfigError) as ei:
        load_parameter_set(NAME).replace(mesh_ratios=[1, "3/2"], mesh_ratio=Fraction(5, 3))
    assert ei.value.field == "model.mesh_ratio"


# --- a decoupled third mesh changes nothing for meshes 1-2 -------------------------------------
def decoupled_pair():
    """The paper's train (L = 2) and the same train with a third mesh coupled to nothing."""
    p2 = load_parameter_set(NAME)
    W = np.zeros((3, 3))
    W[:2, :2], W[2, 2] = p2.stiffness, 1.7
    C = np.zeros((3, 3))
    C[:2, :2], C[2, 2] = p2.damping, 0.08
    ks = np.zeros((3, 1, 2))
    ks[:2], ks[2] = p2.mesh_stiffness, [[0.25, 0.1]]
    p3 = ModelParams(stiffness=W, damping=C, force=[*p2.force, 0.1], backlash=[*p2.backlash, 1.0],
                     mesh_stiffness=ks, mesh_ratios=[1, 1, 1])
    return p2, p3


def test_decoupled_third_mesh_gives_the_two_mesh_numbers():
    p2, p3 = decoupled_pair()
    m2, m3 = GearTrainModel(p2), GearTrainModel(p3)
    assert m3.shape.general and not m2.shape.general
    R, Q = 5, 128
    hb2, hb3 = HarmonicBalance(m2, R, Q), HarmonicBalance(m3, R, Q)
    n = hb2.n
    # HB residual and Jacobian at an arbitrary point, both AFT rules
    rng = np.random.default_rng(1)
    x3 = hb3.initial_guess(m3.P(1.1)) + 0.3 * rng.standard_normal(hb3.n)
    for aft in ("sampled", "resolved"):
        h2, h3 = HarmonicBalance(m2, R, Q, aft=aft), HarmonicBalance(m3, R, Q, aft=aft)
        r2, J2 = h2.jacobian(x3[:n], m2.P(1.1))
        r3, J3 = h3.jacobian(x3, m3.P(1.1))
        np.testing.assert_array_equal(r3[:n], r2)          # bit for bit
        np.testing.assert_array_equal(J3[:n, :n], J2)
        assert np.all(J3[:n, n:] == 0)
    # a continuation point of the two-mesh branch solves the three-mesh equations
    br = continuation(hb2, "Lambda", 0.6, 0.75, options=ContinuationOptions(ds=0.02, ds_max=0.05))
    lam, x2 = float(br.param[-1]), np.asarray(br.x[-1])
    x0 = np.concatenate([x2, hb3.initial_guess(m3.P(lam))[n:]])
    s3 = hb3.solve(lam, x0=x0, tol=1e-12)
    np.testing.assert_allclose(s3.x[:n], x2, rtol=0, atol=1e-9)
    assert np.max(np.abs(hb2.residual(s3.x[:n], m2.P(lam)))) < 1e-11
    # Floquet: the three-mesh multipliers are the two-mesh ones and the lone third mesh's
    f2, f3 = Floquet(m2, R, options=NO_JIT), Floquet(m3, R, options=NO_JIT)
    M2, M3 = f2.monodromy(x2, m2.P(lam)), f3.monodromy(s3.x, s3.P)
    keep = [0, 1, 3, 4]                     # [p1, p2, p1', p2'] of [p1, p2, p3, p1', p2', p3']
    np.testing.assert_allclose(M3[np.ix_(keep, keep)], M2, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(f3.monodromy(np.concatenate([x2, s3.x[n:]]), s3.P)[np.ix_(keep, keep)], M2)
    mu2 = f2.analyse(x2, m2.P(lam)).multipliers
    mu3 = f3.analyse(s3.x, s3.P).multipliers
    assert len(mu3) == 6
    for mu in mu2:
        assert np.min(np.abs(mu3 - mu)) < 1e-10


# --- a mesh at n_3 = 3/2: the common fundamental Lambda / 2 ------------------------------------
def test_mesh_at_three_halves_runs_on_lambda_over_two_and_matches_ni():
    m = GearTrainModel(three_mesh())
    Lam = 0.9
    ss, hb, sol = hb_from_ni(m, Lam, 32, 512)
    assert hb.q == 2 and hb.fundamental(Lam) == Lam / 2
    assert Floquet(m, 32, options=NO_JIT).period(sol.P) == pytest.approx(4 * np.pi / Lam, rel=1e-15)
    assert np.isclose(ss["t"][-1] + ss["t"][1], 4 * np.pi / Lam)
    # mesh 3's stiffness is at harmonic 3 of Lambda / 2 in the model itself
    kap, _ = _kappa_samples(m, Lam)
    assert np.allclose(kap[2], 1 + 0.2 * np.cos(1.5 * Lam * _T(Lam) + 0.4))
    assert np.all(hb.contact(sol.x, sol.P) == 1)            # tooth separation on every mesh
    fr = Floquet(m, 32, options=NO_JIT).analyse(sol.x, sol.P)
    assert fr.stable and fr.liouville_error < 1e-6
    np.testing.assert_allclose(sol.rms(), ss["rms"], rtol=1e-3)


def _T(Lam, n=64):
    return np.arange(n) * (4 * np.pi / Lam) / n


def _kappa_samples(model, Lam):
    """kappa_l and f_l of the model's own equations at the times _T(Lam)."""
    import casadi as ca
    from gearhbm.model.equations import excitation
    t = ca.SX.sym("t")
    P = ca.DM(model.P(Lam))
    kap, frc = excitation(model.layout, P, Lam * t)
    f = ca.Function("k", [t], [ca.vertcat(*kap), ca.vertcat(*frc)])
    out = [np.array(f(ti)) for ti in _T(Lam)]
    return np.hstack([o[0] for o in out]), np.hstack([o[1] for o in out])


# --- a shaft element ------------------------------------------------------------------------------
def test_shaft_element_linear_limit_is_the_analytic_solution():
    """Large mean force, no separation, no stiffness harmonics: the train is linear and HB must
    give (W - w^2 + i w C) X = F at every force harmonic, W g0 = f0 for the mean."""
    fh = [[[0.05, 0.02], [0.01, -0.03]], [[0.0, 0.04], [0.02, 0.0]], [[0.03, 0.0], [0.0, 0.01]]]
    p = with_shaft(force=[2.0, 5.0, 3.0], mesh_stiffness=None, force_harmonics=fh)
    m = GearTrainModel(p)
    Lam, R = 0.7, 6                     # q = 2: harmonic j of Lambda is order 2j of the basis
    hb = HarmonicBalance(m, R, 64, aft="resolved")
    sol = hb.solve(Lam, tol=1e-13)
    assert np.all(hb.contact(sol.x, sol.P) == 0)
    c = sol.coefficients()
    W, C = np.array(W3), np.array(C3)
    g0 = np.linalg.solve(W, p.force)
    np.testing.assert_allclose(c[:, 0], g0 + np.array([1, 1, 0]), rtol=1e-12)
    expect = np.zeros_like(c)
    expect[:, 0] = c[:, 0]
    for j in (1, 2):
        w = j * Lam
        F = np.array([fh[l][j - 1][0] - 1j * fh[l][j - 1][1] for l in range(3)])
        X = np.linalg.solve(W - w**2 * np.eye(3) + 1j * w * C, F)
        expect[:, 2 * (2 * j) - 1], expect[:, 2 * (2 * j)] = X.real, -X.imag
    np.testing.assert_allclose(c, expect, rtol=0, atol=1e-12)


def test_shaft_element_with_stiffness_harmonics_hb_matches_ni_and_liouville_holds():
    m = GearTrainModel(with_shaft())
    Lam = 0.9
    ss, hb, sol = hb_from_ni(m, Lam, 32, 512)
    assert list(hb.contact(sol.x, sol.P)) == [1, 1, 0]       # meshes separate; the shaft has no regime
    assert list(ss["contact"]) == [1, 1, 0]
    for method in ("rk4", "cvodes"):
        fr = Floquet(m, 32, options=FloquetOptions(method=method, jit=False)).analyse(sol.x, sol.P)
        assert fr.stable and fr.liouville_error < 1e-6
    np.testing.assert_allclose(sol.rms(), ss["rms"], rtol=1e-3)


def test_general_form_matrices_rebuild_the_equations():
    p = with_shaft()
    g = p.general_form()
    C, K, B, S = (np.array(g[k]) for k in ("C", "K", "B", "S"))
    assert B.shape == (3, 2) and S.shape == (2, 3) and g["b"] == [1.0, 1.0]
    assert g["mesh_ratios"] == ["1", "3/2"] and g["mesh_phases"] == [0.0, 0.4]
    # y'' + C y' + K y + B (kappa g(S y)) == z'' + C z' + W diag(kappa) g(z), kappa_shaft = 1
    y = np.array([1.3, -0.2, 0.05])
    kg = np.array([1.1, 0.9]) * (np.abs(S @ y) - 1).clip(0) * np.sign(S @ y)
    full = np.array([kg[0], kg[1], y[2]])
    np.testing.assert_allclose(K @ y + B @ kg, np.array(W3) @ full, rtol=1e-15)
    paper = load_parameter_set(NAME).general_form()
    assert np.all(np.array(paper["K"]) == 0) and np.array_equal(paper["S"], np.eye(2))
    assert paper["B"] == load_parameter_set(NAME).stiffness.tolist()


@pytest.mark.parametrize("smoothing,aft", [(0.0, "sampled"), (0.0, "resolved"), (0.05, "sampled")])
def test_exact_jacobian_of_a_train_with_a_shaft_matches_finite_differences(smoothing, aft):
    m = GearTrainModel(with_shaft(), smoothing=smoothing)
    hb = HarmonicBalance(m, 4, 64, aft=aft)
    P = m.P(0.9)
    rng = np.random.default_rng(3)
    x = hb.initial_guess(P) + 0.4 * rng.standard_normal(hb.n)
    r, J = hb.jacobian(x, P)
    h = 1e-7
    Jfd = np.column_stack([(hb.residual(x + h * e, P) - hb.residual(x - h * e, P)) / (2 * h)
                           for e in np.eye(hb.n)])
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6)
    nc = hb.nc
    # the shaft column is linear: its block of d(AFT)/dx is exactly W[:, 3] times the identity
    rs = 1 / (1 + (fourier_orders(4) * hb.fundamental(0.9)) ** 2)      # the row scaling
    block = J[:nc, 2 * nc:] / rs[:, None]
    lin = C3[0][2] * hb.fundamental(0.9) * derivative(4) + W3[0][2] * np.eye(nc)
    np.testing.assert_allclose(block, lin, rtol=0, atol=1e-14)


def fourier_orders(R):
    from gearhbm import fourier
    return fourier.harmonic_orders(R)


def derivative(R):
    from gearhbm import fourier
    return fourier.derivative_matrix(R)


def test_branch_with_a_shaft_element_keeps_liouville_at_every_point():
    m = GearTrainModel(with_shaft())
    hb = HarmonicBalance(m, 12, 256, aft="resolved")
    br = continuation(hb, "Lambda", 0.5, 1.3, stability=NO_JIT)
    assert br.status == "completed" and len(br) > 20
    assert np.max(br.liouville_error) < 1e-6
    assert any(s.kind == "fold" for s in br.special_points)        # the nonlinear resonance turns back
    for lam, x in zip(br.param[::10], br.x[::10]):
        assert np.max(np.abs(hb.residual(x, m.P(lam)))) < 1e-9
    assert np.all(br.contact[:, 2] == 0)


def test_ni_integrates_the_general_form_it_prints():
    """scipy on y'' + C y' + K y + B (kappa(t) g(S y)) = f(t), built from general_form() alone,
    gives gearhbm's NI (CasADi, CVODES) time history of a train with a shaft and n_2 = 3/2."""
    from scipy.integrate import solve_ivp
    fh = [[[0.01, 0.0]], [[0.0, 0.02]], [[0.005, 0.0]]]
    p = with_shaft(force_harmonics=fh, mesh_stiffness=[[[0.2, 0.05], [0.05, 0]], [[0.15, 0], [0, 0.04]], [[0, 0], [0, 0]]])
    g = p.general_form()
    C, K, B, S = (np.array(g[k]) for k in ("C", "K", "B", "S"))
    b, f0, F = np.array(g["b"]), np.array(g["f"]), np.array(g["force_harmonics"])
    n = np.array([float(Fraction(r)) for r in g["mesh_ratios"]])
    ph, ks = np.array(g["mesh_phases"]), np.array(g["mesh_stiffness"])
    Lam = 0.9

    def rhs(t, y):
        z, v = y[:3], y[3:]
        th = n * Lam * t + ph
        h = np.arange(1, ks.shape[1] + 1)
        kap = 1 + np.sum(ks[:, :, 0] * np.cos(np.outer(th, h)) + ks[:, :, 1] * np.sin(np.outer(th, h)), axis=1)
        d = S @ z
        gz = np.maximum(d - b, 0) + np.minimum(d + b, 0)
        j = np.arange(1, F.shape[1] + 1)
        f = f0 + np.sum(F[:, :, 0] * np.cos(j * Lam * t) + F[:, :, 1] * np.sin(j * Lam * t), axis=1)
        return np.concatenate([v, f - C @ v - K @ z - B @ (kap * gz)])

    m = GearTrainModel(p)
    opts = integrate.IntegrationOptions(rtol=1e-10, atol=1e-12)
    t, Y = integrate.simulate(m, Lam, periods=3, samples_per_period=32, options=opts)
    ref = solve_ivp(rhs, (0, t[-1]), Y[0], t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853")
    assert np.max(np.abs(Y[:, :3] - np.array(ref.y).T[:, :3]).max(axis=0) / np.ptp(Y[:, :3], axis=0)) < 1e-5
