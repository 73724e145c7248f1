"""Multi-frequency harmonic balance (quasi-periodic motions) against period-one HB, an independent
frequency-domain solution of the linear time-varying limit, and numerical integration."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from gearhbm.errors import ArgumentError
from gearhbm.model.clearance import dead_zone_np
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_basis import TorusBasis
from gearhbm.numerics.torus_continuation import trace
from gearhbm.numerics.torus_record import fit_torus, torus_test
from gearhbm.numerics.torus_stability import lyapunov_exponents

PAPER = load_parameter_set("al-shyyab-kahraman-2005")
ROOT2 = 2 ** 0.5


def test_the_torus_grid_projects_every_basis_function_exactly():
    for R, Q, trunc in (([2, 3], [5, 7], "box"), ([4, 4], [9, 11], "diamond"), ([1, 2, 1], [3, 5, 4], "box")):
        b = TorusBasis(R, Q, trunc)
        assert np.allclose(b.analysis_matrix() @ b.synthesis_matrix(), np.eye(b.n_coefficients), atol=1e-13)
    assert TorusBasis([2, 3], [5, 7]).n_harmonics == (5 * 7 - 1) // 2


def test_one_base_frequency_is_period_one_hb():
    hb = HarmonicBalance(GearTrainModel(PAPER), harmonics=5, time_points=64)
    mf = MultiFrequencyHB(PAPER, [5], [64])
    x = np.random.default_rng(1).normal(size=mf.n) * 0.5 + hb.solve(0.8).x
    P = hb.model.P(0.8)
    # the same doubles as period-one HB on its plain sample grid; the folded grid (what
    # hb.residual evaluates at an even Q) sums in another order
    plain = np.asarray(hb.build_functions(fold=False).residual(x, P)).ravel()
    assert np.array_equal(mf.residual(x, 0.8), plain)
    np.testing.assert_allclose(mf.residual(x, 0.8), hb.residual(x, P), rtol=0, atol=1e-13 * np.abs(plain).max())
    assert np.abs(mf.solve(0.8).x - hb.solve(0.8).x).max() < 1e-12


def test_the_jacobian_is_exact():
    mf = MultiFrequencyHB(PAPER, [3, 3], [8, 8], ratios=[1, ROOT2])
    x = mf.static_guess() + np.random.default_rng(2).normal(size=mf.n) * 0.05
    r, J, dl = mf.jacobian(x, 0.9)
    h = 1e-6
    for i in (0, 5, mf.nc + 3):
        e = np.zeros(mf.n)
        e[i] = h
        fd = (mf.residual(x + e, 0.9) - mf.residual(x - e, 0.9)) / (2 * h)
        assert np.abs(fd - J[:, i]).max() < 1e-7
    assert np.abs((mf.residual(x, 0.9 + h) - mf.residual(x, 0.9 - h)) / (2 * h) - dl).max() < 1e-7


def linear_time_varying_response(params, Lambda, rates, R):
    """Complex-exponential Galerkin solution of the contact (no separation) limit, built
    independently of the AFT: z = sum_k Z_k exp(i k.theta) over the box |k_j| <= R, with the
    stiffness product a convolution."""
    L = params.n_mesh
    box = list(itertools.product(*[range(-R, R + 1)] * len(rates)))
    where = {k: i for i, k in enumerate(box)}
    n = len(box) * L
    M = np.zeros((n, n), complex)
    rhs = np.zeros(n, complex)
    W, C, b = params.stiffness, params.damping, params.backlash
    for k in box:
        i = where[k]
        w = Lambda * np.dot(k, rates)
        M[i * L:(i + 1) * L, i * L:(i + 1) * L] += -w**2 * np.eye(L) + 1j * w * C
        for l in range(L):               # W[:, l] kappa_l (z_l - b_l): kappa_l = 1 + a cos(theta_l + Gamma_l)
            a, s = params.mesh_stiffness[l, 0]
            gam = 0.0 if l == 0 else params.mesh_phase
            terms = {(0,) * len(rates): 1.0}
            e = tuple(int(j == l) for j in range(len(rates)))
            terms[e] = (a - 1j * s) / 2 * np.exp(1j * gam)
            terms[tuple(-v for v in e)] = (a + 1j * s) / 2 * np.exp(-1j * gam)
            for m, kap in terms.items():
                src = tuple(kv - mv for kv, mv in zip(k, m))
                if src in where:
                    M[i * L:(i + 1) * L, where[src] * L + l] += W[:, l] * kap
                if all(v == 0 for v in src):
                    rhs[i * L:(i + 1) * L] += W[:, l] * kap * b[l]
        if all(v == 0 for v in k):
            rhs[i * L:(i + 1) * L] += params.force
    Z = np.linalg.solve(M, rhs).reshape(len(box), L)
    return {k: Z[where[k]] for k in box}


def test_linear_limit_matches_the_independent_frequency_domain_solution():
    # Three times the load and milder stiffness ripples (with sine parts and a mesh phase): the
    # teeth never separate, so the train is linear time-varying.
    heavy = PAPER.replace(force=PAPER.force * 3, mesh_stiffness=[[[0.2, 0.05]], [[0.2, -0.03]]], mesh_phase=0.7)
    R = 4
    mf = MultiFrequencyHB(heavy, [R, R], [2 * R + 2, 2 * R + 2], ratios=[1, ROOT2])   # Q >= 2R+2: no aliasing
    sol = mf.solve(1.1)
    z = sol.coefficients() @ mf.basis.synthesis_matrix().T
    assert z.min(axis=1).min() > heavy.backlash.max()       # in contact everywhere: the linear regime
    Z = linear_time_varying_response(heavy, 1.1, mf.excitation.rates, R)
    c = sol.coefficients()
    assert np.allclose(c[:, 0], Z[(0, 0)].real, rtol=1e-10, atol=1e-12)
    for i, k in enumerate(mf.basis.orders):
        Zk = Z[tuple(k)]
        assert np.allclose(c[:, 1 + 2 * i], 2 * Zk.real, atol=1e-11)
        assert np.allclose(c[:, 2 + 2 * i], -2 * Zk.imag, atol=1e-11)
    assert np.abs(c[:, 1:]).max() > 1e-3                    # and the response is not trivial


def _numpy_rhs(params, rates, Lambda, eps=0.0):
    W, C, f, b = params.stiffness, params.damping, params.force, params.backlash
    a = params.mesh_stiffness[:, 0, 0]
    gam = np.array([0.0, params.mesh_phase])

    def rhs(t, y):
        z, v = y[:2], y[2:]
        kap = 1 + a * np.cos(np.asarray(rates) * Lambda * t + gam)
        g = dead_zone_np(z, b, eps)
        return np.concatenate([v, f - C @ v - W @ (kap * g)])
    return rhs


@pytest.mark.parametrize("Lambda, approach", [pytest.param(0.75, 0.3, marks=pytest.mark.slow), (1.4, 2.0)])
def test_quasi_periodic_response_matches_numerical_integration(Lambda, approach):
    """Irrational ratio sqrt(2), with tooth separation: HB (R = 8, Q = 24) and a long NI record
    fitted on the same basis agree to 0.5 % in the rms at both meshes' orders."""
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    mf = MultiFrequencyHB(PAPER, [8, 8], [24, 24], ratios=[1, ROOT2])
    x = None
    for lam in np.linspace(approach, Lambda, 10):
        x = mf.solve(lam, x0=x).x
    hb = mf.solve(Lambda, x0=x)
    z = hb.coefficients() @ mf.basis.synthesis_matrix().T
    assert (z.min(axis=1) < PAPER.backlash).any()           # teeth separate: a nonlinear motion
    y0 = np.concatenate([hb.samples([0.0])[:, 0], np.zeros(2)])
    # 200 mesh-1 cycles after the transient: the curve test needs that many section points (with 47
    # at Lambda = 0.75 their largest phase gap is 0.27 of the spread, above its threshold)
    T0 = 250.0
    T1 = T0 + 200 * 2 * np.pi / Lambda
    sol = solve_ivp(_numpy_rhs(PAPER, mf.excitation.rates, Lambda), (0, T1), y0, method="DOP853",
                    rtol=1e-8, atol=1e-10, dense_output=True, max_step=0.2)
    t = np.arange(T0, T1, 0.05)
    ni = fit_torus(t, sol.sol(t)[:2], mf.basis, mf.excitation.rates, Lambda)
    for base in (0, 1):
        np.testing.assert_allclose(hb.mesh_order_rms(base), ni.mesh_order_rms(base), rtol=5e-3)
    # The mesh-1 Poincare section of the record is a closed curve in the phase of mesh 2.
    tn = np.arange(np.ceil(T0 * Lambda / (2 * np.pi)), np.floor(T1 * Lambda / (2 * np.pi))) * 2 * np.pi / Lambda
    assert torus_test(sol.sol(tn).T, tn, Lambda, ROOT2).on_torus
    scattered = np.random.default_rng(3).permutation(sol.sol(tn).T)     # the same points, order lost
    assert not torus_test(scattered, tn, Lambda, ROOT2).on_torus


def test_bad_bases_are_refused_before_building():
    with pytest.raises(ArgumentError, match="harmonics"):
        MultiFrequencyHB(PAPER, [3], [8], ratios=[1, ROOT2])            # two bases need two R
    with pytest.raises(ArgumentError, match="time_points"):
        MultiFrequencyHB(PAPER, [3, 3], [8, 6], ratios=[1, ROOT2])      # Q_2 < 2 R_2 + 1
    with pytest.raises(ArgumentError, match="commensurate"):
        MultiFrequencyHB(PAPER, [3, 3], [8, 8], ratios=[1, 1.5])        # k = (3, -2) has zero frequency
    with pytest.raises(ArgumentError, match="ratios"):
        MultiFrequencyHB(PAPER, [3, 3], [8, 8], ratios=[1.2, ROOT2])
    with pytest.raises(ArgumentError, match="harmonics"):
        TorusBasis([2.5, 3], [8, 8])


# --- stability and continuation of torus points ---------------------------------------------------
def test_lyapunov_exponents_of_a_time_invariant_train_are_its_eigenvalues():
    """kappa constant and no separation: the exponents are the real parts of the eigenvalues of
    the linear train (each twice: complex pairs), and they sum to -trace(C)."""
    lti = PAPER.replace(mesh_stiffness=[[[0.0, 0.0]], [[0.0, 0.0]]])
    mf = MultiFrequencyHB(lti, [2, 2], [6, 6], ratios=[1, ROOT2])
    st = lyapunov_exponents(mf.solve(1.0), mf.excitation, cycles=300)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-lti.stiffness, -lti.damping]])
    exact = np.sort(np.linalg.eigvals(A).real)[::-1]
    assert abs(st.largest - exact[0]) < 1e-3 * abs(exact[0])
    assert st.liouville_error < 1e-6 and st.stable


def test_a_torus_branch_passes_its_fold_and_its_middle_is_unstable():
    """Mode-1 resonance at ratio sqrt(2): the branch climbs to the fold near Lambda = 0.807, turns
    and comes back on the middle part. Lyapunov: stable before the fold, unstable after it, the
    Liouville sum within 1e-6; NI started on the middle point leaves it, on the first it stays."""
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    mf = MultiFrequencyHB(PAPER, [4, 4], [12, 12], ratios=[1, ROOT2], smoothing=1e-3)
    br = trace(mf, 0.76, 0.85, ds=0.02, ds_max=0.04, stability=False)
    lam = br.Lambda
    fold = int(np.argmax(lam))
    assert 0 < fold < len(br) - 3 and lam[-1] < 0.76            # it turned and came back past its start
    mid = (fold + len(br)) // 2
    for i, expect in ((0, True), (mid, False)):
        p = br.point(i)
        st = lyapunov_exponents(p, mf.excitation, cycles=100)
        assert st.stable is expect and st.liouville_error < 1e-6
        y0 = np.concatenate([p.samples([0.0])[:, 0], p.velocities([0.0])[:, 0]])
        sol = solve_ivp(_numpy_rhs(PAPER, mf.excitation.rates, p.Lambda, eps=1e-3), (0, 400.0), y0,
                        method="DOP853", rtol=1e-9, atol=1e-11, dense_output=True, max_step=0.2)
        t = np.arange(250.0, 400.0, 0.05)
        drift = np.abs(sol.sol(t)[:2] - p.samples(t)).max() / np.abs(p.samples(t) - p.mean()[:, None]).max()
        assert (drift < 2e-2) == expect, (i, drift)


@pytest.mark.parametrize("R, truncation", [([4, 4], "box"), ([13, 7], "box"), ([5, 3, 2], "diamond"),
                                           ([6], "box"), ([3, 5, 2], "box")])
def test_factorised_evaluation_equals_the_synthesis_matrix(R, truncation):
    """TorusBasis.evaluate (base by base, powers of one exponential) against E @ c, at long times."""
    b = TorusBasis(R, [2 * r + 3 for r in R], truncation)
    rng = np.random.default_rng(len(R))
    c = rng.normal(size=(3, b.n_coefficients))
    th = rng.uniform(0, 2 * np.pi * 50, size=(500, len(R)))
    ref = c @ b.synthesis_matrix(th).T
    assert np.max(np.abs(b.evaluate(c, th) - ref)) < 1e-12 * np.max(np.abs(ref))
