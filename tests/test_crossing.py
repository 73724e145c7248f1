"""Crossing-corrected AFT (hbm.aft = "resolved"): gap formulas, exact Jacobian, smooth folds,
convergence in Q, validation."""
import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

import gearhbm
from gearhbm import ConfigError, GearTrainModel
from gearhbm.errors import ArgumentError
from gearhbm.study.config import loads_study
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.crossing import dead_zone_gaps
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import CONTACT_LABELS

NAME = "al-shyyab-kahraman-2005"


@pytest.fixture(scope="module")
def model():
    return GearTrainModel(gearhbm.load_parameter_set(NAME))


def test_gaps_are_the_weighted_integrals_of_the_chord_gap():
    p0s, p1s, b = ca.SX.sym("p0"), ca.SX.sym("p1"), ca.SX.sym("b")
    f = ca.Function("g", [p0s, p1s, b], list(dead_zone_gaps(p0s, p1s, b)))
    g = lambda p, bb: np.maximum(p - bb, 0) + np.minimum(p + bb, 0)
    rng = np.random.default_rng(3)
    for p0, p1 in list(rng.uniform(-3, 3, (200, 2))) + [(-2.5, 2.5), (0.5, 2.0), (1.0, 1.0), (-0.3, 0.2)]:
        out = [float(v) for v in f(p0, p1, 1.0)]
        gap = lambda s: g(p0 + s * (p1 - p0), 1.0) - ((1 - s) * g(p0, 1.0) + s * g(p1, 1.0))
        brk = [] if p1 == p0 else [s for s in ((1 - p0) / (p1 - p0), (-1 - p0) / (p1 - p0)) if 0 < s < 1]
        ia = quad(lambda s: gap(s) * (1 - s), 0, 1, points=brk or None, epsabs=1e-14)[0]
        ib = quad(lambda s: gap(s) * s, 0, 1, points=brk or None, epsabs=1e-14)[0]
        assert out[0] == pytest.approx(ia, abs=1e-12) and out[1] == pytest.approx(ib, abs=1e-12)
        h = 1e-6
        for k, (dp0, dp1) in enumerate(((h, 0), (0, h))):
            up = [float(v) for v in f(p0 + dp0, p1 + dp1, 1.0)]
            dn = [float(v) for v in f(p0 - dp0, p1 - dp1, 1.0)]
            assert out[2 + k] == pytest.approx((up[0] - dn[0]) / (2 * h), abs=1e-6)
            assert out[4 + k] == pytest.approx((up[1] - dn[1]) / (2 * h), abs=1e-6)


def separated_orbit(hb, model, Lambda=0.6):
    x = hb.solve(Lambda).x
    x[1] += 1.5                     # both meshes now cross both clearances
    x[hb.nc + 1] += 0.9
    return x, model.P(Lambda)


@pytest.mark.parametrize("Q", [64, 127])
def test_jacobian_is_exact(model, Q):
    hb = HarmonicBalance(model, 3, Q, aft="resolved")
    x, P = separated_orbit(hb, model)
    r, J = hb.jacobian(x, P)
    xs, Ps, res = hb.symbolic
    J_ad = np.array(ca.Function("j", [xs, Ps], [ca.jacobian(res, xs)])(x, P))
    np.testing.assert_allclose(J, J_ad, atol=1e-13)
    J_fd = np.column_stack([(hb.residual(x + e, P) - hb.residual(x - e, P)) / 2e-7
                            for e in 1e-7 * np.eye(hb.n)])
    np.testing.assert_allclose(J, J_fd, atol=1e-7)


def test_no_crossing_means_no_correction(model):
    sampled, resolved = HarmonicBalance(model, 3, 128), HarmonicBalance(model, 3, 128, aft="resolved")
    sol = sampled.solve(0.3)                                  # in full contact
    assert np.all(sampled.contact(sol.x, sol.P) == CONTACT_LABELS.index("no_impact"))
    np.testing.assert_array_equal(resolved.residual(sol.x, sol.P), sampled.residual(sol.x, sol.P))
    x, P = separated_orbit(sampled, model)
    assert np.max(np.abs(resolved.residual(x, P) - sampled.residual(x, P))) > 1e-5


def jump_down_folds(model, Q, aft, ds=5e-4):
    hb = HarmonicBalance(model, 3, Q, aft=aft)
    br = continuation(hb, "Lambda", 0.5, 0.9, options=ContinuationOptions(ds=ds, ds_max=ds))
    f = np.array([s.param for s in br.special_points if s.kind == "fold"])
    return f[f < 0.7], f[f > 0.7]


def test_resolved_folds_are_single_and_converge_in_Q(model):
    """Fine steps: the sampled AFT shows a staircase of folds at the lower mode-1 fold, the
    resolved one a single fold at every Q, converging (second order) to the sampled Q = 4096."""
    stair, _ = jump_down_folds(model, 512, "sampled")
    assert len(stair) > 1
    ref = jump_down_folds(model, 4096, "sampled", ds=0.01)[0].mean()
    err = []
    for Q in (128, 256, 512):
        down, up = jump_down_folds(model, Q, "resolved")
        assert len(down) == 1 and len(up) == 1
        assert up[0] == pytest.approx(0.83547, abs=1e-4)
        err.append(abs(down[0] - ref))
    assert err[0] > err[1] > err[2] and err[2] < 1e-4 and err[0] < 1e-3


def test_validation():
    smooth = GearTrainModel(gearhbm.load_parameter_set(NAME), smoothing=0.01)
    for aft in ("resolved", "exact"):            # the library names its own argument
        with pytest.raises(ArgumentError) as info:
            HarmonicBalance(smooth, 3, 128, aft=aft)
        assert info.value.field == "aft" and not isinstance(info.value, ConfigError)
    base = ('[model]\npreset = "%s"\n[continuation]\nstart = 0.5\nstop = 0.9\n'
            '[hbm]\nharmonics = 3\ntime_points = 128\n' % NAME)
    assert loads_study(base + 'aft = "resolved"\n').hbm.aft == "resolved"
    assert "aft" not in loads_study(base).hbm.to_dict()          # the default leaves hashes alone
    with pytest.raises(ConfigError) as info:
        loads_study(base + 'aft = "resolvd"\n')
    assert info.value.field == "hbm.aft"
    with pytest.raises(ConfigError) as info:
        loads_study(base + 'aft = "resolved"\nsmoothing = 0.01\n')
    assert info.value.field == "hbm.aft"
