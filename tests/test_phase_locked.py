"""Period-one HB at phase-locked points of a torus sweep (gearhbm.numerics.phase_locked)."""
from fractions import Fraction

import numpy as np
import pytest

from gearhbm import fourier
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.floquet import Floquet
from gearhbm.numerics.floquet_options import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import IntegrationOptions, simulate
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.phase_locked import LockedHB, PeriodicOrbit, period_coefficients
from gearhbm.numerics.torus_stability import monodromy_stability
from gearhbm.numerics.torus_sweep import TorusSweepOptions, sweep_torus

PARAMS = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=Fraction(3, 2))
R, Q = 12, 128          # mesh 2 (order 3 of Lambda / 2) to its 4th harmonic


def test_period_coefficients_recover_a_known_series_from_any_window():
    rng = np.random.default_rng(3)
    c = rng.normal(size=(2, 2 * 5 + 1))
    w0 = 0.37
    t = np.arange(5 * 64) * (2 * np.pi / w0) / 64 + 1.234          # starts off the period grid
    z = fourier.evaluate(c, w0 * t)
    got = period_coefficients(t, z, 64, 5, w0)
    assert np.allclose(got, c, atol=1e-12)
    # more harmonics than 64 samples resolve (31): those are zero, the others the series' (0 above 5)
    got = period_coefficients(t, z, 64, 40, w0)
    assert np.allclose(got[:, :11], c, atol=1e-12) and np.allclose(got[:, 11:63], 0, atol=1e-12)
    assert not got[:, 63:].any()


@pytest.mark.parametrize("Lambda", [0.7, 1.3])
def test_monodromy_of_a_periodic_orbit_matches_floquet(Lambda):
    model = GearTrainModel(PARAMS)
    hb = HarmonicBalance(model, R, Q)
    sol = hb.solve(Lambda)
    mf = MultiFrequencyHB(PARAMS, [2, 2], [8, 8])
    mono = monodromy_stability(PeriodicOrbit(sol, mf.excitation.rates, 2), mf.excitation, 2)
    fl = Floquet(model, R, options=FloquetOptions(method="cvodes")).analyse(sol.x, sol.P)
    assert mono.stable == fl.stable
    assert abs(abs(mono.multipliers[0]) - fl.mu_abs_max) < 2e-2 * fl.mu_abs_max
    assert mono.liouville_error < 1e-6


def test_locked_hb_solves_an_ni_record_and_matches_its_rms():
    Lambda = 1.3
    mf = MultiFrequencyHB(PARAMS, [2, 2], [8, 8])
    locked = LockedHB(mf, R, Q)
    spc = 32                                                      # samples per mesh-1 cycle
    t, Y = simulate(GearTrainModel(PARAMS), Lambda, periods=200, samples_per_period=2 * spc,
                    options=IntegrationOptions(rtol=1e-10, atol=1e-12))
    point = locked.solve(Lambda, t, Y[:, :2].T, 2, spc)
    assert point.harmonics == R
    assert np.max(np.abs(point.hb_rms / point.ni_rms - 1)) < 1e-3
    hb = HarmonicBalance(GearTrainModel(PARAMS), R, Q).solve(Lambda)
    assert np.allclose(point.hb_rms, hb.rms(), rtol=1e-8)
    assert point.stable is True
    with pytest.raises(ArgumentError, match="period"):
        locked.solve(Lambda, t, Y[:, :2].T, 3, spc)


def test_locked_hb_refuses_incommensurate_bases():
    mf = MultiFrequencyHB(PARAMS, [3, 3], [16, 16], ratios=[1.0, 2 ** 0.5])
    with pytest.raises(ArgumentError, match="commensurate"):
        LockedHB(mf, R)


def test_sweep_uses_period_one_hb_where_the_torus_solve_fails(monkeypatch):
    mf = MultiFrequencyHB(PARAMS, [2, 2], [8, 8])

    def no_torus(*args, **kwargs):
        raise ConvergenceError("no torus here")
    monkeypatch.setattr(mf, "solve", no_torus)
    opts = TorusSweepOptions(transient=100, record=64, max_period=4)
    cols = sweep_torus(mf, [1.3], opts, locked=LockedHB(mf, R, Q))
    assert cols["period"][0] == 2 and cols["hb_locked"][0] == 1
    assert cols["hb_max_rel_diff"][0] < 1e-3 and cols["hb_stable"][0] == 1
    plain = sweep_torus(mf, [1.3], opts)
    assert "hb_locked" not in plain and np.isnan(plain["hb_max_rel_diff"][0])
