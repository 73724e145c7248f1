"""Stability of a torus point with commensurate bases by the monodromy over the common period
(issue 12 item 3), checked against the period-one Floquet analysis of the same trajectory."""
from fractions import Fraction

import numpy as np
import pytest

from gearhbm import fourier
from gearhbm.errors import ArgumentError
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.floquet import Floquet, FloquetOptions
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_stability import (common_cycles, lyapunov_exponents, monodromy_stability,
                                              torus_point_stability)


def test_common_cycles_of_base_ratios():
    assert common_cycles((1.0, 37 / 23)) == 23
    assert common_cycles((1.0, 1.5, 7 / 5)) == 10
    assert common_cycles((1.0, 2 ** 0.5)) is None
    assert common_cycles((1.0, 101 / 97)) is None           # q = 97 > MAX_MONODROMY_CYCLES
    with pytest.raises(ArgumentError, match="cycles"):
        monodromy_stability(None, None, 0)


@pytest.fixture(scope="module")
def seven_fifths():
    """The paper's train at n = 7/5 (q = 5): multi-frequency HB with R = [4, 4], and the period-one
    Floquet set-up of the same model on Lambda / 5 with every combination order 5 k1 + 7 k2."""
    params = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(7, 5))
    model = GearTrainModel(params)
    mf = MultiFrequencyHB(params, [4, 4], [16, 16], "box", smoothing=0.0)
    return model, mf, 5 * 4 + 7 * 4


def _period_one_multipliers(model, ts, R, options):
    """|mu| of the period-one Floquet analysis of the torus point's own trajectory (its DFT over
    the common period 5 T holds it exactly: every order 5 k1 + 7 k2 <= R)."""
    lam = ts.Lambda
    t = np.arange(4 * R) * (2 * np.pi * 5 / lam) / (4 * R)
    c = fourier.coefficients_from_samples(ts.samples(t), R)
    fr = Floquet(model, R, options=options).analyse(c.ravel(), model.P(lam))
    return np.sort(np.abs(fr.multipliers))[::-1], fr.stable


def test_monodromy_equals_period_one_floquet_without_impacts(seven_fifths):
    model, mf, R = seven_fifths
    ts = mf.solve(0.5, x0=mf.static_guess())
    st = torus_point_stability(ts, mf.excitation)
    assert st.method == "monodromy" and st.cycles == 5
    mu, stable = _period_one_multipliers(model, ts, R, FloquetOptions(jit=False, method="cvodes"))
    np.testing.assert_allclose(np.abs(st.multipliers), mu, rtol=1e-6)
    assert st.stable is stable is True
    assert st.liouville_error < 1e-7


def test_monodromy_converges_to_the_cvodes_multipliers_with_impacts(seven_fifths):
    model, mf, R = seven_fifths
    ts = mf.solve(1.0, x0=mf.static_guess())
    ref, stable = _period_one_multipliers(model, ts, R, FloquetOptions(jit=False, method="cvodes"))
    errs = [abs(abs(monodromy_stability(ts, mf.excitation, 5, steps=s).multipliers[0]) - ref[0]) / ref[0]
            for s in (96, 384, 1536)]
    assert errs[2] < 2e-3 and errs[2] < errs[1] < errs[0]       # first order: the slope g' jumps
    st = monodromy_stability(ts, mf.excitation, 5)
    assert st.stable is stable and st.liouville_error < 1e-7
    # the Lyapunov estimate of the same point agrees on the exponent to its documented accuracy
    ly = lyapunov_exponents(ts, mf.excitation)
    assert ly.stable is stable and abs(ly.largest - st.largest) < 2e-3


def test_ni_started_on_a_stable_hb_torus_stays_on_it():
    from gearhbm.numerics.torus_sweep import TorusSweepOptions, ni_from_torus
    params = load_parameter_set("al-shyyab-kahraman-2005")
    hb = MultiFrequencyHB(params, [5, 5], [32, 32], "box", ratios=[1, 2 ** 0.5], smoothing=1e-3)
    sol = hb.solve(0.5, x0=hb.static_guess())
    assert torus_point_stability(sol, hb.excitation).stable
    on, diff = ni_from_torus(hb, sol, TorusSweepOptions(transient=60, record=120))
    assert on == 1 and diff < 1e-3
    with pytest.raises(ArgumentError, match="hb"):
        ni_from_torus(MultiFrequencyHB(params, [5], [32], "box", smoothing=1e-3), sol)


def test_liouville_holds_over_a_long_common_period():
    """37/23 at Lambda = 0.3: q T = 482, the decayed multipliers fall below eps |mu_max| (their
    eigenvalues are noise), yet |det M| from the running QR keeps the Liouville identity."""
    params = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(37, 23))
    mf = MultiFrequencyHB(params, [3, 3], [16, 16], "box", smoothing=1e-3)
    st = torus_point_stability(mf.solve(0.3, x0=mf.static_guess()), mf.excitation)
    assert st.method == "monodromy" and st.cycles == 23
    assert st.liouville_error < 1e-6 and st.stable is True and np.isfinite(st.largest)


def test_cycle_propagators_in_blocks_equal_one_block(monkeypatch):
    """Low Lambda needs many steps per cycle: the propagators are built a block of cycles at a
    time (bounded memory), with the same result."""
    from gearhbm.numerics import torus_stability
    params = load_parameter_set("al-shyyab-kahraman-2005")
    mf = MultiFrequencyHB(params, [3, 3], [16, 16], "box", ratios=[1, 2 ** 0.5], smoothing=1e-3)
    sol = mf.solve(0.4, x0=mf.static_guess())
    whole = torus_stability.cycle_propagators(sol, mf.excitation, 7, 96)
    monkeypatch.setattr(torus_stability, "MAX_BLOCK_STEPS", 3 * 700)      # blocks of 2-3 cycles
    np.testing.assert_allclose(torus_stability.cycle_propagators(sol, mf.excitation, 7, 96), whole,
                               rtol=0, atol=1e-13)
