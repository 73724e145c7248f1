"""Floquet monodromy: Liouville, LTI limit, finite differences of the flow map, Mathieu tongue,
convergence of RK4 to cvodes, option validation."""
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import gearhbm
from gearhbm import ConfigError, GearTrainModel, ModelParams
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.fourier import coefficients_from_samples, evaluate
from gearhbm.numerics.floquet import (Floquet, FloquetOptions, FloquetResult, classify_crossing,
                             crossing_between)
from gearhbm.model.params import as_fraction

R3 = 3
NC3 = 2 * R3 + 1
INTERP = FloquetOptions(jit=False)
CVODES = FloquetOptions(method="cvodes")
CVODES_TIGHT = FloquetOptions(method="cvodes", rtol=1e-13, atol=1e-15)


@pytest.fixture(scope="module")
def preset():
    return gearhbm.load_parameter_set("al-shyyab-kahraman-2005")


def crossing_orbit():
    """Not a solution, but a curve that leaves contact on both meshes (b = 1)."""
    x = np.zeros(2 * NC3)
    x[[0, 1, 3]] = [1.0, 0.8, 0.1]
    x[[NC3, NC3 + 1, NC3 + 2]] = [1.05, 0.3, 0.1]
    return x


def shifted(x, phi, R):
    """The same orbit delayed by phi (in tau): moves the crossings relative to the RK4 grid."""
    nc = 2 * R + 1
    y = x.copy()
    for l in range(x.size // nc):
        for k in range(1, R + 1):
            a, b = x[l * nc + 2 * k - 1], x[l * nc + 2 * k]
            c, s = math.cos(k * phi), math.sin(k * phi)
            y[l * nc + 2 * k - 1], y[l * nc + 2 * k] = a * c + b * s, b * c - a * s
    return y


def single_mesh(e=0.2, c=0.1):
    return GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[c]], force=[3.0], backlash=[0.1],
                                      mesh_stiffness=[[[e, 0.0]]]))


# --- Liouville ------------------------------------------------------------------------------
@pytest.mark.parametrize("opts", [FloquetOptions(), CVODES], ids=["rk4-jit-default", "cvodes"])
def test_liouville_on_orbit_crossing_the_clearance(preset, opts):
    model = GearTrainModel(preset)
    x, P = crossing_orbit(), model.P(1.3)
    tau = np.linspace(0, 2 * np.pi, 400)
    for l in range(2):               # the curve really loses contact and regains it
        p = evaluate(x[l * NC3:(l + 1) * NC3], tau)
        assert p.min() < 1.0 < p.max()
    r = Floquet(model, R3, options=opts).analyse(x, P)
    assert isinstance(r, FloquetResult)
    T = 2 * np.pi / 1.3
    assert r.period == pytest.approx(T)
    assert r.liouville_error < 1e-6 and r.accurate
    assert abs(np.linalg.det(r.monodromy) / math.exp(-np.trace(preset.damping) * T) - 1) < 1e-6
    assert np.all(np.diff(np.abs(r.multipliers)) <= 0)
    assert r.mu_abs_max == pytest.approx(abs(r.multipliers[0]))
    assert r.stable == (r.mu_abs_max <= 1 + 1e-6)


def test_rk4_and_cvodes_agree_on_the_crossing_orbit(preset):
    model = GearTrainModel(preset)
    x, P = crossing_orbit(), model.P(1.3)
    Mc = Floquet(model, R3, options=CVODES_TIGHT).monodromy(x, P)
    Mr = Floquet(model, R3).monodromy(x, P)
    # measured 4e-6 with the default 512 steps and averaged slopes
    assert np.abs(Mr - Mc).max() / np.abs(Mc).max() < 5e-5


# --- linear time-invariant limit --------------------------------------------------------------
@pytest.mark.parametrize("harmonics", ["zero-amplitude", "none"])
@pytest.mark.parametrize("opts", [INTERP, CVODES], ids=["rk4", "cvodes"])
def test_lti_limit_matches_matrix_exponential(preset, harmonics, opts):
    params = preset.replace(mesh_stiffness=np.zeros((2, 1, 2)) if harmonics == "zero-amplitude" else None)
    model = GearTrainModel(params)
    x = np.zeros(2 * NC3)
    x[[0, 1, NC3, NC3 + 2]] = [1.03, 0.01, 1.05, 0.02]      # stays in contact (p > b = 1)
    Lam = 1.3
    T = 2 * np.pi / Lam
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-params.stiffness, -params.damping]])
    r = Floquet(model, R3, options=opts).analyse(x, model.P(Lam))
    assert np.abs(r.monodromy - sla.expm(A * T)).max() < 2e-8
    for mu in np.exp(np.linalg.eigvals(A) * T):
        assert np.min(np.abs(r.multipliers - mu)) < 2e-8
    assert r.stable


# --- finite differences of the flow map -------------------------------------------------------
def flow_map_fd(model, P, y0, T, delta, rtol=1e-12, atol=1e-13):
    """Central differences of the time-T map of the full ODE (scipy, independent of casadi)."""
    rhs = model.rhs()

    def flow(y):
        sol = solve_ivp(lambda t, z: np.asarray(rhs(t, z, P)).ravel(), (0, T), y,
                        method="DOP853", rtol=rtol, atol=atol)
        assert sol.success
        return sol.y[:, -1]

    n = y0.size
    return np.column_stack([(flow(y0 + delta * e) - flow(y0 - delta * e)) / (2 * delta) for e in np.eye(n)])


@pytest.mark.parametrize("opts", [INTERP, CVODES, FloquetOptions(method="cvodes", cvodes_method="bdf")],
                         ids=["rk4", "cvodes-adams", "cvodes-bdf"])
def test_monodromy_equals_flow_map_derivative_in_contact(opts):
    # Always in contact (p ~ 3.1 > b = 0.1): the variational equation does not depend on the
    # orbit, so M is the derivative of the flow map at any state that stays in contact.
    model = single_mesh()
    Lam = 1.7
    P, T = model.P(Lam), 2 * np.pi / Lam
    Mfd = flow_map_fd(model, P, np.array([3.1, 0.0]), T, 1e-3)
    M = Floquet(model, 1, options=opts).monodromy(np.array([3.1, 0.05, 0.0]), P)
    assert np.abs(M - Mfd).max() < 1e-7


@pytest.fixture(scope="module")
def ni_orbit(preset):
    """A stable period-1 orbit of the preset at Lambda = 1.5 by numerical integration: mesh 2
    loses contact every period (min p2 = 0.89 < b2 = 1)."""
    model = GearTrainModel(preset)
    Lam = 1.5
    P, T = model.P(Lam), 2 * np.pi / Lam
    t, y, Ps = ca.SX.sym("t"), ca.SX.sym("y", 4), ca.SX.sym("P", model.layout.size)
    dae = {"x": y, "t": t, "p": Ps, "ode": model.symbolic_rhs(t, y, Ps)}
    step = ca.integrator("period", "cvodes", dae, 0, T, {"abstol": 1e-12, "reltol": 1e-12})
    y0 = np.array([1.03, 1.05, 0.0, 0.0])
    for _ in range(300):
        y0 = np.asarray(step(x0=y0, p=P)["xf"]).ravel()
    assert np.abs(np.asarray(step(x0=y0, p=P)["xf"]).ravel() - y0).max() < 1e-8
    Q = 256
    ts = T * np.arange(1, Q) / Q
    grid = ca.integrator("grid", "cvodes", dae, 0, ts.tolist(), {"abstol": 1e-12, "reltol": 1e-12})
    Y = np.hstack([y0[:, None], np.asarray(grid(x0=y0, p=P)["xf"])])
    assert Y[1].min() < 1.0
    return model, P, T, y0, Y


@pytest.mark.parametrize("opts", [FloquetOptions(jit=False, steps=2048), CVODES], ids=["rk4", "cvodes"])
def test_monodromy_equals_flow_map_derivative_on_a_true_nonsmooth_orbit(ni_orbit, opts):
    # The vector field is continuous with a jump in its Jacobian at p = +-b, crossed
    # transversally: the flow is C^1 and its derivative is the monodromy (no saltation term).
    model, P, T, y0, Y = ni_orbit
    Mfd = flow_map_fd(model, P, y0, T, 1e-5)
    R = 64     # the orbit's Fourier series converges like R^-3 (p''' jumps); 2e-6 at R = 64
    x = np.concatenate([coefficients_from_samples(Y[0], R), coefficients_from_samples(Y[1], R)])
    r = Floquet(model, R, options=opts).analyse(x, P)
    assert np.abs(r.monodromy - Mfd).max() / np.abs(Mfd).max() < 1e-5
    assert r.stable and r.accurate       # NI converged to it, so it must be stable


# --- Mathieu-type parametric resonance ---------------------------------------------------------
def test_mathieu_first_tongue():
    # p'' + c p' + (1 + e cos Lambda t)(p - b) = f, always in contact: a damped Mathieu equation.
    e, c = 0.1, 0.01
    model = single_mesh(e, c)
    x = np.array([3.1, 0.0, 0.0])
    F = Floquet(model, 1, options=INTERP)
    r = F.analyse(x, model.P(2.0))                  # Lambda = 2 omega_n: first parametric resonance
    assert not r.stable
    assert abs(r.multipliers[0].imag) == 0 and r.multipliers[0].real < -1
    assert classify_crossing(r.multipliers[0]) == "period_doubling"
    assert r.multipliers[0].real == pytest.approx(
        Floquet(model, 1, options=CVODES).analyse(x, model.P(2.0)).multipliers[0].real, rel=1e-7)
    for Lam in (1.0, 1.5, 3.0):
        assert F.analyse(x, model.P(Lam)).stable, Lam
    # Tongue edges against the first-harmonic balance of the variational equation:
    # (1 - w^2)^2 + c^2 w^2 = e^2 / 4 with w = Lambda / 2 (error O(e^2): measured 3e-4).
    g = lambda L: F.analyse(x, model.P(L)).mu_abs_max - 1
    lo, hi = brentq(g, 1.8, 2.0, xtol=1e-9), brentq(g, 2.0, 2.2, xtol=1e-9)
    w2 = np.sort(np.roots([1, -(2 - c**2), 1 - e**2 / 4]).real)
    assert lo == pytest.approx(2 * math.sqrt(w2[0]), abs=1e-3)
    assert hi == pytest.approx(2 * math.sqrt(w2[1]), abs=1e-3)


def test_classify_crossing():
    assert classify_crossing(1.0) == "fold"
    assert classify_crossing(1.0 + 1e-5j) == "fold"
    assert classify_crossing(-1.0) == "period_doubling"
    assert classify_crossing(-1.0 - 1e-5j) == "period_doubling"
    assert classify_crossing(np.exp(1j * 0.8)) == "neimark_sacker"
    assert classify_crossing(np.exp(-1j * 2.5)) == "neimark_sacker"
    with pytest.raises(ValueError):
        classify_crossing(0.0)
    with pytest.raises(ValueError):
        classify_crossing(complex(np.nan, 0))
    assert crossing_between([0.9, 0.5], [0.95, 0.4]) is None
    assert crossing_between([-0.99, 0.5], [-1.01, -0.4]) == "period_doubling"
    assert crossing_between([1.02, 0.5], [0.98, 0.5]) == "fold"
    assert crossing_between(np.array([0.6 + 0.8j, 0.6 - 0.8j]) * 1.001, [0.5j, -0.5j]) == "neimark_sacker"


# --- convergence of RK4 ------------------------------------------------------------------------
def rk4_errors(model, slope, steps, phases):
    """Worst relative error of M over several time shifts of the orbit (a single orbit gives
    an erratic error: it depends on where the crossings fall on the grid)."""
    x, P = crossing_orbit(), model.P(1.3)
    refs = [Floquet(model, R3, options=CVODES_TIGHT).monodromy(shifted(x, ph, R3), P) for ph in phases]
    errs = []
    for n in steps:
        F = Floquet(model, R3, options=FloquetOptions(jit=False, steps=n, slope=slope))
        errs.append(max(np.abs(F.monodromy(shifted(x, ph, R3), P) - M).max() / np.abs(M).max()
                        for ph, M in zip(phases, refs)))
    rate = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
    return np.array(errs), rate


@pytest.mark.parametrize("eps, slope, min_rate, max_err_512", [
    (0.0, "sample", 0.7, 2e-2),     # g' jumps: first order (measured rate 0.92, 5e-3 at 512)
    (0.0, "average", 1.7, 3e-5),    # crossing resolved in the step: second order (2.16, 8e-6)
    (0.05, "sample", 3.5, 1e-7),    # smooth clearance: fourth order (4.65, 1e-8)
], ids=["exact-sample", "exact-average", "smoothed-sample"])
def test_rk4_converges_to_cvodes(preset, eps, slope, min_rate, max_err_512):
    model = GearTrainModel(preset, smoothing=eps)
    steps = [64, 128, 256, 512, 1024, 2048]
    errs, rate = rk4_errors(model, slope, steps, np.linspace(0, 2 * np.pi, 5, endpoint=False) + 0.3)
    print(f"eps={eps} slope={slope}: errors {' '.join(f'{e:.1e}' for e in errs)}, rate {rate:.2f}")
    assert rate >= min_rate
    assert errs[-1] < errs[0] / 2 ** (min_rate * 5 - 1)
    assert errs[steps.index(512)] < max_err_512


def test_liouville_guard_flags_a_too_coarse_grid(preset):
    model = GearTrainModel(preset)
    x, P = crossing_orbit(), model.P(1.3)
    coarse = Floquet(model, R3, options=FloquetOptions(jit=False, steps=8)).analyse(x, P)
    assert coarse.liouville_error > 1e-6 and not coarse.accurate
    assert Floquet(model, R3, options=INTERP).analyse(x, P).accurate


def test_auto_slope_rule(preset):
    assert Floquet(GearTrainModel(preset), R3, options=INTERP).slope == "average"
    assert Floquet(GearTrainModel(preset, smoothing=1e-3), R3, options=INTERP).slope == "average"
    assert Floquet(GearTrainModel(preset, smoothing=0.05), R3, options=INTERP).slope == "sample"
    assert Floquet(GearTrainModel(preset), R3, options=CVODES).slope is None


def test_averaged_slopes_make_multipliers_continuous_in_the_orbit(preset):
    # With sampled g' and the exact dead zone, M only depends on which stages are in contact:
    # a staircase in x. Averaging makes it continuous, which bifurcation location needs.
    model = GearTrainModel(preset)
    P = model.P(1.3)
    steps = {}
    for slope in ("sample", "average"):
        F = Floquet(model, R3, options=FloquetOptions(jit=False, steps=256, slope=slope))
        v = []
        for a in np.linspace(0.79, 0.80, 101):
            x = crossing_orbit()
            x[1] = a
            v.append(F.analyse(x, P).mu_abs_max)
        steps[slope] = np.abs(np.diff(v))
    assert np.median(steps["sample"]) == 0 and steps["sample"].max() > 1e-4
    assert steps["average"].min() > 0.2 * np.median(steps["average"])
    assert steps["average"].max() < 3 * np.median(steps["average"])


# --- other shapes: mesh ratio, phase, sine harmonics, period multiple -------------------------
@pytest.mark.parametrize("ratio, m", [("2", 1), ("3/2", 1), ("1", 2), ("3/2", 2)])
def test_rk4_matches_cvodes_for_mesh_ratios_and_period_multiples(preset, ratio, m):
    params = preset.replace(mesh_ratio=as_fraction("r", ratio), mesh_phase=0.7,
                            mesh_stiffness=np.array([[[0.3, 0.1]], [[0.2, -0.15]]]))
    model = GearTrainModel(params)
    R, nc = 4, 9
    x = np.zeros(2 * nc)
    x[[0, 1, 4, nc, nc + 1, nc + 2]] = [1.0, 0.8, 0.1, 1.05, 0.3, 0.2]
    P = model.P(1.3)
    q = model.shape.ratio_den
    rc = Floquet(model, R, m, options=CVODES).analyse(x, P)
    rr = Floquet(model, R, m, options=INTERP).analyse(x, P)
    assert rr.period == pytest.approx(2 * np.pi * q * m / 1.3) and rc.period == rr.period
    assert rc.liouville_error < 1e-6 and rr.liouville_error < 1e-6
    assert np.abs(rr.monodromy - rc.monodromy).max() / np.abs(rc.monodromy).max() < 1e-4


# --- caching, batching, errors ----------------------------------------------------------------
def test_functions_are_shared_and_lambda_is_an_input(preset):
    a = Floquet(GearTrainModel(preset), R3, options=INTERP)
    b = Floquet(GearTrainModel(preset.replace(force=[0.1, 0.2])), R3, options=INTERP)
    assert a.function is b.function
    x = crossing_orbit()
    assert not np.allclose(a.monodromy(x, a.model.P(1.2)), a.monodromy(x, a.model.P(1.4)))
    # unstable_tol only judges: same function
    c = Floquet(GearTrainModel(preset), R3, options=FloquetOptions(jit=False, unstable_tol=1e-3))
    assert c.function is a.function
    assert Floquet(GearTrainModel(preset), R3, 2, options=INTERP).function is not a.function


def test_analyse_many_matches_analyse(preset):
    model = GearTrainModel(preset)
    F = Floquet(model, R3, options=INTERP)
    X = np.array([crossing_orbit() * s for s in (0.99, 1.0, 1.01)])
    Ps = np.array([model.P(L) for L in (1.2, 1.3, 1.4)])
    many = F.analyse_many(X, Ps)
    for x, P, r in zip(X, Ps, many):
        one = F.analyse(x, P)
        np.testing.assert_allclose(r.monodromy, one.monodromy, rtol=1e-13, atol=1e-13)
        assert r.stable == one.stable
    same_P = F.analyse_many(X, model.P(1.3))
    np.testing.assert_allclose(same_P[1].monodromy, many[1].monodromy, rtol=1e-13)
    threaded = F.analyse_many(X, Ps, parallelization="thread")
    for r, t in zip(many, threaded):
        np.testing.assert_allclose(t.monodromy, r.monodromy, rtol=1e-13, atol=1e-13)
    with pytest.raises(ArgumentError, match="^parallelization"):
        F.analyse_many(X, Ps, parallelization="gpu")


def test_bad_inputs_name_the_field(preset):
    model = GearTrainModel(preset)
    F = Floquet(model, R3, options=INTERP)
    with pytest.raises(ArgumentError, match="^x = "):
        F.monodromy(np.zeros(5), model.P(1.0))
    with pytest.raises(ArgumentError, match="^P = "):
        F.monodromy(crossing_orbit(), np.zeros(3))
    with pytest.raises(ArgumentError, match="^Lambda"):
        F.monodromy(crossing_orbit(), model.P(-1.0))
    with pytest.raises(ArgumentError, match="^x = "):
        F.monodromy(np.full(2 * NC3, np.nan), model.P(1.0))
    with pytest.raises(ArgumentError, match="^harmonics"):
        Floquet(model, 0)
    with pytest.raises(ArgumentError, match="^period_multiple"):
        Floquet(model, 3, period_multiple=0)


def test_cvodes_failure_is_a_convergence_error(preset):
    model = GearTrainModel(preset)
    F = Floquet(model, R3, options=FloquetOptions(method="cvodes", max_num_steps=100))
    with pytest.raises(ConvergenceError):
        F.monodromy(crossing_orbit(), model.P(1.3))


@pytest.mark.parametrize("field, value", [
    ("method", "euler"), ("steps", 3), ("steps", 512.0), ("steps", True), ("jit", "yes"),
    ("rtol", 0.0), ("rtol", 0.5), ("atol", -1e-9), ("atol", float("nan")), ("unstable_tol", 0),
    ("liouville_tol", float("inf")), ("cvodes_method", "rk45"), ("max_num_steps", 10),
    ("slope", "mean"),
])
def test_option_validation_names_the_field(field, value):
    # The library names its own argument (not a ConfigError); the study schema adds "stability.".
    with pytest.raises(ArgumentError) as err:
        FloquetOptions(**{field: value})
    assert not isinstance(err.value, ConfigError)
    assert err.value.field == field
    assert str(err.value).startswith(f"{field} = ")
    assert err.value.prefixed("stability").field == f"stability.{field}"


def test_default_options_are_valid_and_hashable():
    o = FloquetOptions()
    assert (o.method, o.steps, o.jit, o.slope) == ("rk4", 512, True, "auto")
    assert hash(o) == hash(FloquetOptions())


def test_batched_analysis_is_bit_identical_across_refinement_levels(preset):
    """analyse_batch (what continuation uses) groups orbits by step refinement level and runs
    each group as one CasADi map over threads: same compiled code, so the same bits as
    analyse() orbit by orbit, at every level (Lambda 0.25 / 0.5 / 1.3 are levels 2 / 1 / 0)."""
    model = GearTrainModel(preset)
    F = Floquet(model, R3, options=FloquetOptions())
    lams = [0.25, 0.5, 1.3, 0.5, 1.3, 0.25, 2.0]
    assert sorted({F.level(model.P(L)) for L in lams}) == [0, 1, 2]
    X = np.array([crossing_orbit() * (1 + 0.01 * i) for i in range(len(lams))])
    Ps = np.array([model.P(L) for L in lams])
    for threads in (1, 2):
        batch = F.analyse_batch(X, Ps, threads=threads)
        for x, P, b in zip(X, Ps, batch):
            one = F.analyse(x, P)
            np.testing.assert_array_equal(b.monodromy, one.monodromy)
            np.testing.assert_array_equal(b.multipliers, one.multipliers)
    with pytest.raises(ArgumentError, match="^threads"):
        FloquetOptions(threads=-1)


def test_built_functions_live_in_the_caches_registry(preset):
    from gearhbm import caches
    from gearhbm.numerics.floquet import clear_cache
    model = GearTrainModel(preset)
    clear_cache()
    assert caches.sizes()["floquet"] == 0
    Floquet(model, R3, options=INTERP)
    assert caches.sizes()["floquet"] == 1
    Floquet(model, R3, options=INTERP)          # another instance of the same shape: no rebuild
    assert caches.sizes()["floquet"] == 1
    caches.clear()
    assert caches.sizes()["floquet"] == 0
