"""Branch switching on a Mathieu-type oscillator with an exactly known period-1 solution.

p'' + c p' + kappa(t) g(p) = f(t) with kappa = 1 + e cos(Lambda t) and f = f0 kappa(t): the
constant p = b + f0 solves it for every Lambda, in contact, and its variational equation is the
damped Mathieu equation z'' + c z' + (1 + e cos Lambda t) z = 0. With one half-harmonic,
z = a cos(Lambda t / 2) + b sin(Lambda t / 2), the first tongue's edges are the roots of
(1 - w^2)^2 = e^2 / 4 - c^2 w^2 (w = Lambda / 2), i.e. Lambda ~ 2 (1 -+ e / 4) for small e, c,
with the null shape (a, b) ~ (c w, -[(1 - w^2) + e / 2]). Loss of contact (the backlash) bounds
the period-2 motion.
"""
import numpy as np
import pytest
from scipy.optimize import brentq

from gearhbm import GearTrainModel, ModelParams
from gearhbm.errors import ArgumentError
from gearhbm.numerics import branch_switching as bs
from gearhbm.numerics import subharmonic as sh
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import IntegrationOptions, steady_state
from gearhbm.numerics.poincare import state_from_coefficients

E, C, F0, B = 0.2, 0.02, 0.5, 1.0


@pytest.fixture(scope="module")
def mathieu():
    return GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[C]], force=[F0], backlash=[B],
                                      mesh_stiffness=[[[E, 0.0]]], force_harmonics=[[[F0 * E, 0.0]]]))


def edges(e=E, c=C):
    g = lambda w: (1 - w * w) ** 2 - e * e / 4 + c * c * w * w
    return 2 * brentq(g, 0.7, 1.0), 2 * brentq(g, 1.0, 1.3)


def null_shape(Lam, e=E, c=C):
    w = Lam / 2
    v = np.array([c * w, -((1 - w * w) + e / 2)])
    return v / np.linalg.norm(v)


X1 = np.array([B + F0])


@pytest.fixture(scope="module")
def period1(mathieu):
    hb = HarmonicBalance(mathieu, 4, 64)
    return continuation(hb, "Lambda", 1.7, 2.3, x0=sh.resize(X1, 1, 4), stability=FloquetOptions())


@pytest.fixture(scope="module")
def upper_branch(mathieu, period1):
    pd = [s for s in period1.special_points if s.kind == "period_doubling"]
    return bs.switch_at_period_doubling(mathieu, max(pd, key=lambda s: s.param), harmonics=16,
                                        time_points=256, bounds=(1.7, 2.3), stability=FloquetOptions())


def test_constant_solution_is_exact(mathieu):
    hb = HarmonicBalance(mathieu, 2, 32, period_multiple=2)
    for Lam in (1.5, 2.0, 2.5):
        assert sh.embedded_residual(hb, X1, mathieu.P(Lam)) < 1e-14


@pytest.mark.parametrize("side", [0, 1])
def test_hb_doubling_at_analytic_tongue_edge_with_analytic_shape(mathieu, side):
    # With R2 = 2 the odd block holds exactly the one-half-harmonic balance above.
    Lam = edges()[side]
    dp = bs.locate_doubling(mathieu, X1, Lam + 0.003, harmonics=2, time_points=32)
    assert dp.located and dp.param == pytest.approx(Lam, abs=1e-9)
    assert dp.sigma < 1e-10
    d = dp.direction
    assert np.all(d[[0, 3, 4]] == 0)                      # only the half-harmonic
    assert abs(d[1:3] @ null_shape(Lam)) == pytest.approx(1.0, abs=1e-9)


def test_tongue_edges_converge_to_floquet_and_small_e_formula(mathieu, period1):
    pd = sorted(s.param for s in period1.special_points if s.kind == "period_doubling")
    assert len(pd) == 2
    hb_edges = [bs.locate_doubling(mathieu, X1, L, harmonics=8, time_points=64).param for L in pd]
    np.testing.assert_allclose(hb_edges, pd, atol=2e-6)    # Floquet (RK4) vs HB, R2 = 8
    np.testing.assert_allclose(pd, edges(), atol=0.3 * E**2 / 4)   # first order in e
    np.testing.assert_allclose(pd, [2 * (1 - E / 4), 2 * (1 + E / 4)], atol=0.3 * E**2 / 4 + C)


def test_floquet_eigenvector_matches_hb_null_vector(mathieu):
    Lam = edges()[1]
    dp = bs.locate_doubling(mathieu, X1, Lam, harmonics=8, time_points=64)
    d, mu = bs.floquet_direction(mathieu, sh.resize(X1, 1, 4), mathieu.P(dp.param), 1, 8)
    assert mu.real == pytest.approx(-1.0, abs=1e-4)
    assert abs(d @ dp.direction) > 0.9999


def test_period2_branch_from_upper_edge(upper_branch):
    br, dp = upper_branch
    assert br.period_multiple == 2 and br.status == "completed"
    assert dp.located and dp.floquet_cosine > 0.9999
    tab = sh.branch_table(br)
    # vertical while in contact (linear: any amplitude), then loses contact and bends to lower
    # Lambda (softening), stable inside the tongue
    lost = br.contact[:, 0] > 0
    assert lost.any()
    assert np.all(np.abs(br.param[~lost] - dp.param) < 1e-6)
    assert tab["sub_max"][lost].min() > F0 - 1e-3
    assert np.all(br.param[lost] < dp.param)
    inside = lost & (br.param > 1.95)
    assert np.all(br.stable[inside])
    # no fold at the start: those were the vertical segment
    assert all(abs(s.param - dp.param) > 1e-6 for s in br.special_points if s.kind == "fold")


def _half(br, which):
    """The rows of one half of a joined branch (each starts at the switching point)."""
    from gearhbm.results.records import Branch
    k = br.meta["start_index"]
    sel = slice(k, None) if which == "plus" else slice(k, None, -1)
    return Branch(parameter=br.parameter, param=br.param[sel], x=br.x[sel], n_mesh=br.n_mesh,
                  harmonics=br.harmonics, period_multiple=br.period_multiple, contact=br.contact[sel])


def _rms_at(br, lam):
    """p1 rms at lam, interpolated along the part of br that has lost contact (monotonic there)."""
    sel = br.contact[:, 0] > 0
    o = np.argsort(br.param[sel])
    return np.interp(lam, br.param[sel][o], sh.branch_table(br)["p1_rms"][sel][o])


def test_halves_are_time_shifts(upper_branch):
    # the two halves of the pitchfork of the period-2 system are one motion shifted by T
    br, _ = upper_branch
    for lam in (2.05, 2.0):
        assert _rms_at(_half(br, "minus"), lam) == pytest.approx(_rms_at(_half(br, "plus"), lam), rel=1e-6)
    x_plus, x_minus = _half(br, "plus").x[-1], _half(br, "minus").x[-1]
    odd = sh.subharmonic_mask(br.harmonics, 1, 2)
    np.testing.assert_allclose(x_minus[odd], -x_plus[odd], atol=1e-8)   # shift by T flips odd orders
    np.testing.assert_allclose(x_minus[~odd], x_plus[~odd], atol=1e-8)


def test_period2_hb_matches_ni(mathieu, upper_branch):
    br, _ = upper_branch
    k = br.meta["start_index"]
    rows = [i for i in range(k, len(br)) if br.stable[i] and br.contact[i, 0] > 0 and br.param[i] < 2.05]
    i = rows[len(rows) // 2]
    Lam = float(br.param[i])
    c = br.x[i].reshape(1, -1)
    y0 = state_from_coefficients(c, Lam / 2)               # start NI on the HB orbit
    ss = steady_state(mathieu, Lam, y0=y0, options=IntegrationOptions(transient_periods=200))
    assert ss["period"] == 2
    np.testing.assert_allclose(sh.period_rms(br.x[i], 1, 2), ss["rms"], rtol=5e-3)
    hb = HarmonicBalance(mathieu, 16, 256, period_multiple=2)
    sol = sh.solve_from_steady_state(hb, ss)              # and back: NI -> HB lands on the branch
    np.testing.assert_allclose(sol.x, br.x[i], atol=1e-7)


def test_branch_point_switch_finds_the_same_branch(mathieu, upper_branch):
    # In the period-2 basis the doubling is a pitchfork of the embedded constant solution.
    hb2 = HarmonicBalance(mathieu, 16, 256, period_multiple=2)
    emb = continuation(hb2, "Lambda", 2.0, 2.2, x0=sh.embed(X1, 1, 2, 16))
    bps = [s for s in emb.special_points if s.kind == "branch_point"]
    assert len(bps) == 1
    ref, dp = upper_branch
    assert bps[0].param == pytest.approx(dp.param, abs=1e-6)
    br = bs.switch_at_branch_point(hb2, emb, bps[0], bounds=(1.9, 2.2), both=False,
                                   options=ContinuationOptions(max_steps=200))
    assert sh.branch_table(br)["sub_max"].max() > F0
    assert _rms_at(br, 2.0) == pytest.approx(_rms_at(_half(ref, "plus"), 2.0), rel=1e-5)


def test_errors(mathieu):
    with pytest.raises(ArgumentError, match="^time_points"):
        bs.locate_doubling(mathieu, X1, 2.0, harmonics=4, time_points=63)
    hb = HarmonicBalance(mathieu, 4, 64)
    with pytest.raises(ArgumentError, match="^bounds"):
        bs.continue_along(hb, sh.resize(X1, 1, 4), 2.0, np.ones(hb.n), (2.1, 2.3))
    with pytest.raises(ArgumentError, match="^point"):
        from gearhbm.results.records import SpecialPoint
        bs.switch_at_period_doubling(mathieu, SpecialPoint("fold", 0, 2.0, X1, np.zeros(1)),
                                     harmonics=4, time_points=64, bounds=(1.9, 2.1))


def test_subharmonic_branches_and_overlay(mathieu, period1):
    brs = bs.subharmonic_branches(mathieu, period1, harmonics=8, time_points=128, depth=1,
                                  options=ContinuationOptions(max_steps=150))
    assert [b.period_multiple for b in brs] == [2, 2]
    assert sorted(b.meta["switch"]["param"] for b in brs) == pytest.approx(
        sorted(bs.locate_doubling(mathieu, X1, L, harmonics=8, time_points=128).param for L in edges()), abs=1e-8)
    from gearhbm.plotting.subharmonic import figure_subharmonic
    from gearhbm.plotting.branches import figure_bytes
    fig = figure_subharmonic(period1, brs, ys=("p1_rms",), xlim=(1.7, 2.3))
    assert figure_bytes(fig, "png", 50)[:4] == b"\x89PNG"
    with pytest.raises(ArgumentError, match="^depth"):
        bs.subharmonic_branches(mathieu, period1, depth=0)


def test_fig02_period2_branches_from_both_ends():
    # The acceptance on the paper case (about 6 s): a period-2 branch at each end of
    # the band, NI period-2 points on stable period-2 HB (R = 18 orders of Lambda/2) to 0.5 %,
    # and the period-2 branch's own doubling located and typed.
    import gearhbm
    model = GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))
    hb = HarmonicBalance(model, 3, 512)
    p1 = continuation(hb, "Lambda", 2.2, 1.6, stability=FloquetOptions())   # static start converges at 2.2
    pd = sorted(s.param for s in p1.special_points if s.kind == "period_doubling")
    assert len(pd) == 2 and abs(pd[0] - 1.736) < 2e-3 and abs(pd[1] - 2.055) < 2e-3
    brs = bs.subharmonic_branches(model, p1, harmonics=18, time_points=1024, depth=1, bounds=(1.6, 2.2),
                                  both=False)
    assert sorted(round(b.meta["switch"]["param"], 2) for b in brs) == [1.74, 2.05]
    upper = max(brs, key=lambda b: b.meta["switch"]["param"])
    pd2 = [s for s in upper.special_points if s.kind == "period_doubling"]
    assert len(pd2) == 1 and abs(pd2[0].param - 1.885) < 2e-3 and pd2[0].multiplier.real < -0.99
    hb2 = HarmonicBalance(model, 18, 1024, period_multiple=2)
    for Lam in (1.9, 1.95, 2.0, 2.05):
        ss = steady_state(model, Lam)
        assert ss["period"] == 2
        i = int(np.argmin(np.abs(upper.param - Lam)))
        sol = hb2.solve(Lam, x0=upper.x[i])
        np.testing.assert_allclose(sh.period_rms(sol.x, 2, 2), ss["rms"], rtol=5e-3)
        assert Floquet(model, 18, period_multiple=2).analyse(sol.x, sol.P).stable
