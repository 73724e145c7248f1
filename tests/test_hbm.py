"""Harmonic balance (gearhbm.hbm): analytic limits, an independent integrator, exact derivatives."""
import casadi as ca
import numpy as np
import pytest

import gearhbm
from gearhbm import ConvergenceError, ModelParams
from gearhbm.errors import ArgumentError
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import IntegrationOptions, steady_state
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.params import as_fraction

NAME = "al-shyyab-kahraman-2005"
NI = IntegrationOptions(transient_periods=150)


@pytest.fixture(scope="module")
def paper():
    return gearhbm.load_parameter_set(NAME)


def coefficient_of(U, k, R):
    """Real coefficients [a_k, b_k] of Re(U e^{i k w0 t}) placed in a 2R+1 vector."""
    c = np.zeros(2 * R + 1)
    c[2 * k - 1], c[2 * k] = U.real, -U.imag
    return c


# --- linear time-invariant limit ---------------------------------------------------------------
@pytest.mark.parametrize("side", [1.0, -1.0], ids=["drive", "coast"])
@pytest.mark.parametrize("Lambda", [0.3, 0.9, 1.0, 1.05, 1.7, 3.0])
def test_lti_single_mesh_equals_frf(Lambda, side):
    """p'' + 0.1 p' + g(p) = 2 + 0.05 cos + 0.02 sin, b = 0.1: in contact g = p - b, so
    p = 2.1 + Re[(0.05 - 0.02 i) e^{i Lambda t} / (1 - Lambda^2 + 0.1 i Lambda)].
    With the mean force reversed (coast side, g = p + b) the mean is -2.1, the FRF the same."""
    params = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[2.0 * side], backlash=[0.1],
                         force_harmonics=[[[0.05, 0.02]]])
    hb = HarmonicBalance(GearTrainModel(params), harmonics=3, time_points=64)
    sol = hb.solve(Lambda, tol=1e-13)
    R = 3
    U = (0.05 - 0.02j) / (1 - Lambda**2 + 0.1j * Lambda)
    expected = coefficient_of(U, 1, R)
    expected[0] = 2.1 * side
    np.testing.assert_allclose(sol.x, expected, rtol=0, atol=1e-10)
    assert np.min(side * hb.samples(sol.x)) > 0.1  # the teeth never separate: the limit applies
    assert sol.amplitudes()[0, 0] == pytest.approx(abs(U), rel=1e-9)
    assert hb.time_residual(sol.x, sol.P) < 1e-12


@pytest.mark.parametrize("ratio", ["1", "2", "3/2"])
@pytest.mark.parametrize("Lambda", [0.5, 0.95, 1.4, 1.87, 2.5])
def test_lti_two_mesh_equals_complex_solve(paper, ratio, Lambda):
    """(W - w^2 I + i w C) u = F with the paper's W and C and a mean large enough for contact."""
    W, C = paper.stiffness, paper.damping
    g_mean = np.array([3.0, 2.5])
    fc = np.array([[0.02, 0.01], [0.03, -0.02]])                   # [cos, sin] of f_l at Lambda
    params = ModelParams(stiffness=W, damping=C, force=W @ g_mean, backlash=[1.0, 0.5],
                         mesh_stiffness=[[], []], force_harmonics=[[fc[0]], [fc[1]]],
                         mesh_ratio=as_fraction("r", ratio))
    model = GearTrainModel(params)
    q = model.shape.ratio_den
    R = 3 * q
    hb = HarmonicBalance(model, harmonics=R, time_points=64)
    sol = hb.solve(Lambda, tol=1e-13)
    F = fc[:, 0] - 1j * fc[:, 1]
    u = np.linalg.solve(W - Lambda**2 * np.eye(2) + 1j * Lambda * C, F)
    expected = np.zeros((2, 2 * R + 1))
    expected[:, 0] = g_mean + np.array([1.0, 0.5])
    for l in range(2):
        expected[l] = expected[l] + coefficient_of(u[l], q, R)   # Lambda is harmonic q of Lambda/q
    np.testing.assert_allclose(sol.coefficients(), expected, rtol=0, atol=1e-10)
    assert np.all(hb.samples(sol.x).min(axis=1) > params.backlash)
    assert hb.time_residual(sol.x, sol.P) < 1e-11


# --- linear time-varying limit (Mathieu-Hill) -----------------------------------------------------
@pytest.fixture(scope="module")
def hill():
    params = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[2.0], backlash=[0.1],
                         mesh_stiffness=[[[0.2, 0.0]]])
    return GearTrainModel(params)


def test_hill_converges_exponentially_in_R(hill):
    Lambda = 0.7
    res, amps = {}, {}
    for R in (2, 4, 6, 8):
        hb = HarmonicBalance(hill, harmonics=R, time_points=128)
        sol = hb.solve(Lambda)
        assert hb.samples(sol.x).min() > 0.1            # contact throughout: linear time-varying
        res[R] = hb.time_residual(sol.x, sol.P)
        amps[R] = sol.amplitudes()[0]
    assert res[4] < 1e-2 * res[2]
    assert res[6] < 1e-2 * res[4]
    assert res[8] < 1e-8 * res[2]
    # the harmonics themselves decay geometrically
    a = amps[8]
    assert np.all(a[1:6] / a[:5] < 0.15)


def test_hill_matches_numerical_integration(hill):
    Lambda = 0.7
    hb = HarmonicBalance(hill, harmonics=8, time_points=128)
    sol = hb.solve(Lambda)
    ni = steady_state(hill, Lambda, options=NI)
    assert ni["period"] == 1
    np.testing.assert_allclose(sol.amplitudes()[0], ni["amplitudes"][0, :8], rtol=0, atol=1e-6)
    assert sol.mean()[0] == pytest.approx(ni["mean"][0], abs=1e-6)
    assert sol.rms()[0] == pytest.approx(ni["rms"][0], abs=1e-6)


# --- exact Jacobians ---------------------------------------------------------------------------------
def crossing_point(hb, rng):
    """Coefficients whose orbit crosses the clearance of both meshes, away from the kinks."""
    P = hb.model.P(0.83)
    b = P[[hb.model.layout.index["b1"], hb.model.layout.index["b2"]]]
    for _ in range(100):
        x = hb.initial_guess(P)
        x = x + 0.25 * rng.standard_normal(hb.n) / np.tile(np.r_[1, np.repeat(np.arange(1, hb.R + 1), 2)], 2)
        p = hb.samples(x)
        dist = np.min(np.abs(np.abs(p) - b[:, None]))
        crosses = np.all(p.min(axis=1) < b) and np.all(p.max(axis=1) > b)
        if crosses and dist > 1e-5:
            return x, P
    raise AssertionError("no suitable point")


@pytest.fixture(scope="module", params=[0.0, 1e-2], ids=["exact", "smoothed"])
def jac_case(request, paper):
    params = paper.replace(mesh_phase=0.4, force_harmonics=[[[0.01, 0.02]], [[0.0, 0.01]]])
    model = GearTrainModel(params, smoothing=request.param)
    hb = HarmonicBalance(model, harmonics=3, time_points=64)
    x, P = crossing_point(hb, np.random.default_rng(7))
    return hb, x, P


def central_fd(f, z, h):
    cols = []
    for i in range(len(z)):
        e = np.zeros(len(z))
        e[i] = h
        cols.append((f(z + e) - f(z - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_jacobian_equals_ad_and_finite_differences(jac_case):
    hb, x, P = jac_case
    r, J = hb.jacobian(x, P)
    np.testing.assert_allclose(r, hb.residual(x, P), rtol=0, atol=1e-15)
    xs, Ps, res = hb.symbolic
    J_ad = np.asarray(ca.Function("J", [xs, Ps], [ca.jacobian(res, xs)])(x, P))
    scale = np.max(np.abs(J))
    np.testing.assert_allclose(J, J_ad, rtol=0, atol=1e-12 * scale)
    J_fd = central_fd(lambda z: hb.residual(z, P), x, 1e-7)
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-7 * scale)
    # the point is nonlinear: the Jacobian differs from the all-contact one
    assert np.max(np.abs(J - hb.jacobian(hb.initial_guess(P), P)[1])) > 1e-3 * scale


def test_parameter_derivatives_equal_finite_differences(jac_case):
    hb, x, P = jac_case
    layout = hb.model.layout
    JP = hb.jacobian_P(x, P)
    JP_fd = central_fd(lambda Q: hb.residual(x, Q), P, 1e-7)
    scale = np.max(np.abs(JP))
    np.testing.assert_allclose(JP, JP_fd, rtol=0, atol=1e-7 * scale)
    # eps is an input only of the smoothed residual
    assert (np.max(np.abs(JP[:, layout.index["eps"]])) > 0) == hb.model.shape.smooth
    for name in ("Lambda", "kappa", "phase", "f2", "W12", "b", "damping_scale"):
        base, d = layout.path(name, P)
        lam0 = layout.value(name, P)
        np.testing.assert_allclose(base + lam0 * d, P, rtol=0, atol=1e-15)
        _, _, jp = hb.jacobian(x, P, d)
        h = 1e-6
        fd = (hb.residual(x, base + (lam0 + h) * d) - hb.residual(x, base + (lam0 - h) * d)) / (2 * h)
        assert np.max(np.abs(jp)) > 0, name
        np.testing.assert_allclose(jp, fd, rtol=0, atol=1e-7 * max(1.0, np.max(np.abs(fd)))), name
        np.testing.assert_allclose(jp, JP @ d, rtol=0, atol=1e-12 * scale)


# --- mesh ratio n != 1 -------------------------------------------------------------------------------
@pytest.mark.parametrize("ratio,phase,Rs", [("2", 0.0, (3, 6, 9, 12)), ("3/2", 0.0, (6, 12, 18, 24)),
                                             ("3/2", 0.7, (6, 12, 18, 24))])
def test_mesh_ratio_hb_converges_and_matches_ni(paper, ratio, phase, Rs):
    """time_residual evaluates the ODE through model.rhs (an independent path for kappa_2 and the
    mesh phase), so a wrong harmonic placement or phase in the AFT would stall the residual."""
    model = GearTrainModel(paper.replace(mesh_ratio=as_fraction("r", ratio), mesh_phase=phase))
    Lambda = 0.3
    res, last = [], None
    for R in Rs:
        hb = HarmonicBalance(model, harmonics=R, time_points=512)
        assert hb.fundamental(Lambda) == pytest.approx(Lambda / model.shape.ratio_den)
        last = hb.solve(Lambda)
        res.append(hb.time_residual(last.x, last.P))
        assert np.all(hb.contact(last.x, last.P) == 0)        # teeth stay in contact
    assert all(b < a for a, b in zip(res, res[1:])), res
    assert res[-1] < 1e-3 * res[0]
    ni = steady_state(model, Lambda, options=NI)
    assert ni["period"] == 1 and np.all(ni["contact"] == 0)
    np.testing.assert_allclose(last.rms(), ni["rms"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(last.mean(), ni["mean"], rtol=0, atol=1e-4)
    # the coupling puts harmonics of both mesh frequencies into both p_l: e.g. for n = 2, p2 has a
    # harmonic at Lambda (= w0), which the paper's Eq. 9b basis (multiples of n Lambda only) drops
    assert np.all(last.amplitudes()[:, :3] > 1e-5)


# --- convergence in Q at a nonlinear point --------------------------------------------------------
@pytest.fixture(scope="module")
def upper_branch_point(paper):
    hb = HarmonicBalance(GearTrainModel(paper), harmonics=3, time_points=512)
    br = continuation(hb, "Lambda", 0.2, 1.0, options=ContinuationOptions(ds=0.01, ds_max=0.05))
    folds = [s for s in br.special_points if s.kind == "fold"]
    assert len(folds) >= 2
    after = np.arange(folds[1].index + 1, len(br.param))
    j = after[np.argmin(np.abs(br.param[after] - 0.7))]
    assert abs(br.param[j] - 0.7) < 0.05
    return br.x[j]


def test_convergence_in_Q(paper, upper_branch_point):
    model = GearTrainModel(paper)
    xs = {}
    for Q in (256, 512, 1024, 2048):
        hb = HarmonicBalance(model, harmonics=3, time_points=Q)
        sol = hb.solve(0.7, x0=upper_branch_point)
        p = hb.samples(sol.x)
        assert p[0].min() < 1.0                    # the upper branch: mesh 1 separates
        assert sol.rms()[0] > 0.09
        xs[Q] = sol.x
    d = [np.max(np.abs(xs[a] - xs[b])) for a, b in ((256, 512), (512, 1024), (1024, 2048))]
    assert d[0] > d[1] > d[2], d
    assert d[2] < 1e-5


def test_convergence_in_smoothing(paper, upper_branch_point):
    """The smoothed clearance converges to the exact one as eps -> 0 (at fixed R, Q)."""
    x0 = HarmonicBalance(GearTrainModel(paper), 3, 1024).solve(0.7, x0=upper_branch_point).x
    d = []
    for eps in (1e-2, 1e-3, 1e-4):
        hb = HarmonicBalance(GearTrainModel(paper, smoothing=eps), 3, 1024)
        d.append(np.max(np.abs(hb.solve(0.7, x0=x0).x - x0)))
    assert d[0] > d[1] > d[2]
    assert d[2] < 1e-3


# --- failures -------------------------------------------------------------------------------------
def test_solve_failures(paper):
    hb = HarmonicBalance(GearTrainModel(paper), harmonics=3, time_points=64)
    bad = hb.initial_guess(hb.model.P(0.8)) + 0.5
    with pytest.raises(ConvergenceError):
        hb.solve(0.8, x0=bad, max_iter=0)
    sol = hb.solve(0.8, x0=bad, max_iter=0, on_failure="record")
    assert not sol.success and sol.status == "not_converged" and sol.nit == 0 and sol.residual_norm > 1e-10
    for Lambda in (0.0, -0.5, float("nan")):
        with pytest.raises(ArgumentError) as ei:
            hb.solve(Lambda)
        assert ei.value.field == "Lambda"
    with pytest.raises(ArgumentError):
        hb.solve()
    P = hb.model.P(0.8)
    P[0] = 0.0
    with pytest.raises(ArgumentError):
        hb.solve(P=P)


def test_construction_errors(paper):
    model = GearTrainModel(paper)
    with pytest.raises(ArgumentError) as ei:
        HarmonicBalance(model, harmonics=3, time_points=6)
    assert ei.value.field.split(".")[-1] == "time_points"
    with pytest.raises(ArgumentError) as ei:
        HarmonicBalance(model, harmonics=0, time_points=64)
    assert ei.value.field.split(".")[-1] == "harmonics"
    with pytest.raises(ArgumentError) as ei:
        HarmonicBalance(model, harmonics=3, time_points=64, period_multiple=0)
    assert ei.value.field == "period_multiple"
    with pytest.raises(ArgumentError) as ei:
        GearTrainModel(paper, smoothing=-1e-3)
    assert ei.value.field.split(".")[-1] == "smoothing"
    # force harmonic 2 of Lambda with n = 3/2 sits at harmonic 4 of Lambda/2: R = 3 cannot hold it
    p = paper.replace(mesh_ratio=as_fraction("r", "3/2"), force_harmonics=[[[0, 0], [0.01, 0]], [[0, 0], [0, 0]]])
    with pytest.raises(ArgumentError) as ei:
        HarmonicBalance(GearTrainModel(p), harmonics=3, time_points=64)
    assert ei.value.field == "harmonics"
    HarmonicBalance(GearTrainModel(p), harmonics=4, time_points=64)
