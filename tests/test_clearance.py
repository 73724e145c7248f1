"""Dead-zone clearance g(p; b) of Eq. 6b (gearhbm.clearance): exact and smoothed."""
import casadi as ca
import numpy as np
import pytest

from gearhbm.model.clearance import dead_zone, dead_zone_np, dead_zone_slope_np


def reference(p, b):
    """Eq. 6b written piecewise: p - b (p > b), 0 (|p| <= b), p + b (p < -b)."""
    p = np.asarray(p, dtype=float)
    return np.where(p > b, p - b, np.where(p < -b, p + b, 0.0))


def casadi_eval(p, b, eps=None):
    """dead_zone() through a compiled CasADi Function of symbolic p (and b, eps)."""
    ps, bs = ca.SX.sym("p"), ca.SX.sym("b")
    if eps is None:
        f = ca.Function("g", [ps, bs], [dead_zone(ps, bs)])
        return np.array([float(f(pi, b)) for pi in np.ravel(p)])
    es = ca.SX.sym("e")
    f = ca.Function("g", [ps, bs, es], [dead_zone(ps, bs, es)])
    return np.array([float(f(pi, b, eps)) for pi in np.ravel(p)])


B = [0.1, 1.0, 2.5]


@pytest.mark.parametrize("b", B)
def test_exact_values(b):
    inside = np.array([-b, -0.5 * b, 0.0, 0.3 * b, b])
    np.testing.assert_array_equal(dead_zone_np(inside, b), np.zeros_like(inside))
    above = b + np.array([1e-9, 0.1, 1.0, 7.3])
    np.testing.assert_allclose(dead_zone_np(above, b), above - b, rtol=1e-15, atol=1e-15)
    below = -b - np.array([1e-9, 0.1, 1.0, 7.3])
    np.testing.assert_allclose(dead_zone_np(below, b), below + b, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("b", B)
def test_odd_symmetry(b):
    p = np.linspace(-4 * b - 1, 4 * b + 1, 1001)
    np.testing.assert_array_equal(dead_zone_np(-p, b), -dead_zone_np(p, b))
    for eps in (1e-1, 1e-3):
        np.testing.assert_allclose(dead_zone_np(-p, b, eps), -dead_zone_np(p, b, eps), rtol=0, atol=1e-15)


@pytest.mark.parametrize("b", B)
def test_smoothed_converges_with_max_error_at_the_kinks(b):
    p = np.unique(np.concatenate([np.linspace(-3 * b - 1, 3 * b + 1, 20001), [-b, b]]))
    exact = reference(p, b)
    errors = []
    epss = [1e-1, 1e-2, 1e-3, 1e-4]
    for eps in epss:
        e = dead_zone_np(p, b, eps) - exact
        err_max = float(np.max(np.abs(e)))
        # the largest deviation is at p = +-b ...
        assert np.abs(e[np.searchsorted(p, b)]) == pytest.approx(err_max, rel=1e-12)
        assert np.abs(e[np.searchsorted(p, -b)]) == pytest.approx(err_max, rel=1e-12)
        # ... where it equals eps/2 - (sqrt(4 b^2 + eps^2) - 2 b)/2 = eps/2 (1 - eps/(4b) + ...)
        at_b = eps / 2 - (np.sqrt(4 * b**2 + eps**2) - 2 * b) / 2
        assert dead_zone_np(b, b, eps) == pytest.approx(at_b, rel=1e-9)
        assert err_max == pytest.approx(eps / 2, rel=eps / (2 * b))
        assert err_max <= eps / 2
        errors.append(err_max)
    small = [i for i, eps in enumerate(epss) if eps <= b / 10]     # eps << b: the asymptotic regime
    assert len(small) >= 3
    rate = np.polyfit(np.log(np.take(epss, small)), np.log(np.take(errors, small)), 1)[0]
    assert rate == pytest.approx(1.0, abs=0.01)       # O(eps)


@pytest.mark.parametrize("b", [0.1, 1.0])
@pytest.mark.parametrize("eps", [None, 0.0, 1e-1, 1e-3])
def test_casadi_and_numpy_agree(b, eps):
    p = np.concatenate([np.linspace(-3 * b - 0.5, 3 * b + 0.5, 201), [-b, b]])
    got = casadi_eval(p, b, None if eps in (None, 0.0) else eps)
    np.testing.assert_allclose(got, dead_zone_np(p, b, eps or 0.0), rtol=0, atol=1e-14)
    # eps = 0 passed as a number selects the exact form in dead_zone as well
    if eps == 0.0:
        np.testing.assert_allclose(np.array([float(dead_zone(ca.DM(pi), b, 0.0)) for pi in p]),
                                   reference(p, b), rtol=0, atol=1e-15)


@pytest.mark.parametrize("b", [0.1, 1.0])
def test_exact_slope_is_zero_or_one(b):
    p = np.array([-3 * b, -b - 1e-9, -0.5 * b, 0.0, 0.5 * b, b + 1e-9, 3 * b])
    np.testing.assert_array_equal(dead_zone_slope_np(p, b), [1, 1, 0, 0, 0, 1, 1])
    # CasADi AD of the exact form gives the same 0/1 slope away from the kinks
    ps = ca.SX.sym("p")
    ds = ca.Function("dg", [ps], [ca.jacobian(dead_zone(ps, b), ps)])
    np.testing.assert_array_equal([float(ds(pi)) for pi in p], [1, 1, 0, 0, 0, 1, 1])


@pytest.mark.parametrize("b", [0.1, 1.0])
def test_smoothed_slope_is_the_derivative_and_approaches_zero_one(b):
    p = np.linspace(-3 * b, 3 * b, 601)
    away = np.abs(np.abs(p) - b) > 0.05 * b
    prev = np.inf
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):
        s = dead_zone_slope_np(p, b, eps)
        assert np.all((s >= 0) & (s <= 1))
        # it is the derivative of the smoothed dead zone (central differences, and CasADi AD)
        h = 1e-4 * eps
        fd = (dead_zone_np(p + h, b, eps) - dead_zone_np(p - h, b, eps)) / (2 * h)
        np.testing.assert_allclose(s, fd, rtol=0, atol=1e-6)
        ps, es = ca.SX.sym("p"), ca.SX.sym("e")
        ad = ca.Function("dg", [ps, es], [ca.jacobian(dead_zone(ps, b, es), ps)])
        np.testing.assert_allclose([float(ad(pi, eps)) for pi in p[::20]], s[::20], rtol=0, atol=1e-12)
        # away from the kinks it approaches the exact 0/1 slope
        err = float(np.max(np.abs(s[away] - dead_zone_slope_np(p[away], b))))
        assert err < prev
        assert err <= eps**2 / (2 * (0.05 * b) ** 2)    # O(eps^2) at a fixed distance from the kinks
        prev = err
        # the slope at the kinks is about 1/2
        assert dead_zone_slope_np(b, b, eps) == pytest.approx(0.5, abs=eps / b)
    assert prev < 2e-4
