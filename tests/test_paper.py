"""The paper's published numbers (Al-shyyab & Kahraman 2005, section 4.1, Fig. 2) and HBM vs NI.

Paper preset (Eq. 6 as printed), omega_c by formula. The paper reports jump-up 0.836 and jump-down
0.57 (mode 1), 1.53 / 1.24 (mode 2), no stable period-1 motion on 1.71-2.05 and first tooth
separation near Lambda = 0.5 (Fig. 3: the means are constant below 0.5).
"""
import numpy as np
import pytest

import gearhbm
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import IntegrationOptions, steady_state


@pytest.fixture(scope="module")
def paper_model():
    return gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))


@pytest.fixture(scope="module")
def branch_r3(paper_model):
    hb = HarmonicBalance(paper_model, harmonics=3, time_points=512)
    return continuation(hb, "Lambda", 0.2, 2.6, options=ContinuationOptions(ds=0.01, ds_max=0.05),
                        stability=FloquetOptions())


def _kinds(branch, kind):
    return np.array(sorted(s.param for s in branch.special_points if s.kind == kind))


def test_branch_completes(branch_r3):
    assert branch_r3.status == "completed"
    assert branch_r3.param[-1] == pytest.approx(2.6)


def test_folds_match_paper(branch_r3):
    folds = _kinds(branch_r3, "fold")
    for target in (0.836, 0.567, 1.534, 1.242):
        assert np.min(np.abs(folds - target)) < 0.005, (target, folds)


def test_unstable_band_with_period_doubling_at_both_ends(branch_r3):
    pd = _kinds(branch_r3, "period_doubling")
    assert np.min(np.abs(pd - 1.736)) < 0.01, pd
    assert np.min(np.abs(pd - 2.055)) < 0.01, pd
    inside = (branch_r3.param > 1.75) & (branch_r3.param < 2.04)
    assert inside.sum() > 5
    assert not np.any(branch_r3.stable[inside])


def test_liouville_on_every_point(branch_r3):
    assert np.all(branch_r3.liouville_error < 1e-6)


def test_first_tooth_separation_near_047(branch_r3):
    sep = np.max(branch_r3.contact, axis=1) > 0
    first = branch_r3.param[np.argmax(sep)]
    assert 0.44 < first < 0.50, first
    # Below it the motion is linear time-varying: the means stay nearly constant (Fig. 3), close
    # to the static deflection (the stiffness modulation shifts them slightly).
    low = branch_r3.param < first - 0.02
    mean = branch_r3.mean()[low]
    assert np.ptp(mean, axis=0).max() < 2e-3
    np.testing.assert_allclose(mean, np.broadcast_to(paper_model_static(), mean.shape), rtol=5e-3)
    assert np.ptp(branch_r3.mean()[branch_r3.param > first + 0.2], axis=0).max() > 0.05


def paper_model_static():
    return gearhbm.load_parameter_set("al-shyyab-kahraman-2005").static_deflection()


@pytest.mark.parametrize("Lam, start", [(0.4, None), (0.7, None), (0.8, "upper"), (1.0, None),
                                        (1.4, None), (1.6, None), (2.3, None)])
def test_hbm_r9_matches_ni_to_0p1_percent(paper_model, Lam, start):
    hb = HarmonicBalance(paper_model, harmonics=9, time_points=1024)
    y0 = None
    if start == "upper":  # the static start lands on the separating branch here (both coexist)
        y0 = np.concatenate([paper_model.params.static_deflection(), [0.0, 0.0]])
    ss = steady_state(paper_model, Lam, y0=y0, options=IntegrationOptions())
    assert ss["period"] == 1
    x0 = np.zeros(hb.n)
    c = ss["coefficients"]
    x0.reshape(hb.n_mesh, hb.nc)[:, : min(hb.nc, c.shape[1])] = c[:, : hb.nc]
    sol = hb.solve(Lam, x0=x0)
    fr = gearhbm.numerics.floquet.Floquet(paper_model, hb.R).analyse(sol.x, sol.P)
    assert fr.stable
    np.testing.assert_allclose(sol.rms(3), ss["rms"], rtol=1e-3)
    np.testing.assert_allclose(sol.mean(), ss["mean"], rtol=1e-3)


@pytest.mark.parametrize("Lam", [1.8, 1.9, 2.0])
def test_ni_not_period_one_inside_unstable_band(paper_model, Lam):
    ss = steady_state(paper_model, Lam, options=IntegrationOptions())
    assert ss["period"] != 1


@pytest.mark.slow
def test_converged_r9_lower_fold(paper_model):
    hb = HarmonicBalance(paper_model, harmonics=9, time_points=1024)
    br = continuation(hb, "Lambda", 0.2, 1.0, options=ContinuationOptions(ds=0.01, ds_max=0.05))
    folds = _kinds(br, "fold")
    assert np.min(np.abs(folds - 0.560)) < 0.003, folds
