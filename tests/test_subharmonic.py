"""Period-m basis changes and response quantities; period-2 HB against NI on the paper case."""
import numpy as np
import pytest

import gearhbm
from gearhbm import GearTrainModel
from gearhbm.errors import ArgumentError
from gearhbm.numerics import branch_switching as bs
from gearhbm import fourier
from gearhbm.numerics import subharmonic as sh
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import steady_state


@pytest.fixture(scope="module")
def paper_model():
    return GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))


def test_embed_restrict_roundtrip_and_orders():
    rng = np.random.default_rng(1)
    x = rng.normal(size=2 * 7)                            # two meshes, R = 3
    y = sh.embed(x, 2, 2)
    assert y.size == 2 * 13
    c, d = x.reshape(2, 7), y.reshape(2, 13)
    np.testing.assert_array_equal(d[:, [0, 3, 4, 7, 8, 11, 12]], c)
    np.testing.assert_array_equal(d[:, [1, 2, 5, 6, 9, 10]], 0)
    np.testing.assert_array_equal(sh.restrict(y, 2, 2), x)
    assert sh.subharmonic_norm(y, 2, 2) == 0
    # the same signal: equal at every time when the period-2 time runs twice as slow
    tau = np.linspace(0, 4 * np.pi, 50)
    np.testing.assert_allclose(fourier.evaluate(d, tau / 2), fourier.evaluate(c, tau), atol=1e-13)
    z = sh.embed(x, 2, 4, harmonics=5)                   # truncated: orders 4 only
    np.testing.assert_array_equal(z.reshape(2, 11)[:, 7:9], c[:, 1:3])
    np.testing.assert_array_equal(sh.resize(sh.resize(x, 2, 5), 2, 3), x)


def test_mask_and_quantities():
    x = np.zeros(9)                                       # one mesh, R = 4, period 2
    x[[0, 1, 3, 6]] = [1.0, 0.3, 0.4, 0.5]                # mean, cos order 1, cos 2, sin 3
    np.testing.assert_array_equal(sh.subharmonic_mask(4, 1, 2), [0, 1, 1, 0, 0, 1, 1, 0, 0])
    assert sh.subharmonic_norm(x, 1, 2) == pytest.approx(0.5)
    np.testing.assert_allclose(sh.excitation_amplitudes(x, 1, 2), [[0.4, 0.0]])
    k, a = sh.subharmonic_amplitudes(x, 1, 2)
    np.testing.assert_allclose(k, [0.5, 1.5])
    np.testing.assert_allclose(a, [[0.3, 0.5]])
    assert sh.period_rms(x, 1, 2, rms_harmonics=1)[0] == pytest.approx(np.hypot(0.3, 0.4))
    assert sh.mean(x, 1)[0] == 1.0


def test_errors():
    with pytest.raises(ArgumentError, match="^factor"):
        sh.embed(np.zeros(3), 1, 0)
    with pytest.raises(ArgumentError, match="^x = "):
        sh.embed(np.zeros(4), 1, 2)
    with pytest.raises(ArgumentError, match="^base"):
        sh.subharmonic_mask(3, 1, 3, base=2)
    with pytest.raises(ArgumentError, match="^ss = 0"):
        sh.coefficients_from_steady_state({"period": 0, "Lambda": 1.8}, 2, 6, 2)
    with pytest.raises(ArgumentError, match="^period_multiple"):
        sh.coefficients_from_steady_state({"period": 2, "Lambda": 1.9}, 2, 6, 3)


def test_embedded_period1_solves_period2_residual(paper_model):
    hb1 = HarmonicBalance(paper_model, 3, 256)
    hb2 = HarmonicBalance(paper_model, 6, 512, period_multiple=2)
    for Lam in (0.4, 2.3):
        sol = hb1.solve(Lam)
        assert sh.embedded_residual(hb2, sol.x, sol.P) < 1e-12
        # and the 2m Jacobian is block diagonal there (odd orders apart from even ones)
        _, J = hb2.jacobian(sh.embed(sol.x, 2, 2), sol.P)
        odd = sh.subharmonic_mask(6, 2, 2)
        assert np.abs(J[np.ix_(odd, ~odd)]).max() < 1e-14
        assert np.abs(J[np.ix_(~odd, odd)]).max() < 1e-14


def test_coefficients_from_synthetic_window():
    # a period-2 signal sampled over 2 periods lands on the period-2 (and period-4) basis
    Q, L = 64, 1
    s = np.arange(2 * Q) / Q                               # time in excitation periods
    p = 1.0 + 0.2 * np.cos(np.pi * s) + 0.1 * np.sin(2 * np.pi * s)
    ss = {"period": 2, "Lambda": 1.9, "window_periods": 2, "samples": np.column_stack([p, 0 * p])}
    x2 = sh.coefficients_from_steady_state(ss, L, 4, 2)
    np.testing.assert_allclose(x2[[0, 1, 4]], [1.0, 0.2, 0.1], atol=1e-14)
    x4 = sh.coefficients_from_steady_state(ss, L, 8, 4)
    np.testing.assert_allclose(x4, sh.embed(x2, 1, 2), atol=1e-14)


@pytest.mark.parametrize("Lam", [1.9, 2.0])
def test_period2_hb_from_ni_matches_ni(paper_model, Lam):
    # Inside the unstable band NI settles on period 2; HB (R = 6 orders of Lambda / 2, i.e.
    # 3 harmonics of Lambda) started from it converges on a stable period-2 solution with the
    # same rms over the harmonics of Lambda / 2 (measured: 8e-5 at 1.9, 2e-5 at 2.0).
    ss = steady_state(paper_model, Lam)
    assert ss["period"] == 2
    hb = HarmonicBalance(paper_model, 6, 1024, period_multiple=2)
    sol = sh.solve_from_steady_state(hb, ss)
    assert sh.subharmonic_norm(sol.x, 2, 2) > 0.01
    np.testing.assert_allclose(sh.period_rms(sol.x, 2, 2), ss["rms"], rtol=5e-3)
    np.testing.assert_allclose(sh.mean(sol.x, 2), ss["mean"], rtol=1e-4)
    assert Floquet(paper_model, 6, period_multiple=2).analyse(sol.x, sol.P).stable


def test_switch_at_upper_doubling_meets_ni(paper_model):
    # From the period doubling at the upper end of the band the period-2 branch runs down into
    # the band, stable, through the NI period-2 points.
    hb1 = HarmonicBalance(paper_model, 3, 512)
    sol = hb1.solve(2.0548)
    br, dp = bs.switch_at_period_doubling(paper_model, (2.0548, sol.x), harmonics=6, time_points=1024,
                                          bounds=(1.89, 2.1), both=False, stability=FloquetOptions())
    assert dp.located and abs(dp.param - 2.0548) < 1e-3 and dp.floquet_cosine > 0.999
    assert br.status == "completed" and br.param[-1] == pytest.approx(1.89)
    tab = sh.branch_table(br)
    for Lam in (1.9, 2.0):
        ss = steady_state(paper_model, Lam)
        i = int(np.argmin(np.abs(br.param - Lam)))
        hb2 = HarmonicBalance(paper_model, 6, 1024, period_multiple=2)
        s2 = hb2.solve(Lam, x0=br.x[i])
        np.testing.assert_allclose(sh.period_rms(s2.x, 2, 2), ss["rms"], rtol=5e-3)
        assert br.stable[i]
    assert tab["sub_max"][-1] > 0.03
