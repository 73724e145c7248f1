"""Numerical-integration reference (gearhbm.integrate): each test is a claim that could fail."""
import numpy as np
import pytest

import gearhbm
from gearhbm import ConfigError, ConvergenceError, ModelParams
from gearhbm import caches
from gearhbm.errors import ArgumentError
from gearhbm.numerics import integrate as ni
from gearhbm.model.clearance import dead_zone_np
from gearhbm.numerics.integrate import IntegrationOptions, simulate, steady_state, sweep
from gearhbm.model.equations import GearTrainModel


@pytest.fixture(scope="module")
def paper():
    return GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))


def forced_linear_oscillator():
    """p'' + 0.1 p' + g(p) = 2 + 0.05 cos(w t), b = 0.1: the mean 2.1 keeps it in contact."""
    return GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[2.0],
                                      backlash=[0.1], mesh_stiffness=[[]],
                                      force_harmonics=[[[0.05, 0.0]]]))


def parametric_pair():
    """p'' + 0.1 p' + (1 + 0.4 cos(W t)) g(p) = 0.1, b = 1 (principal parametric resonance W ~ 2)."""
    return GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1],
                                      backlash=[1.0], mesh_stiffness=[[[0.4, 0.0]]]))


def numpy_rhs(params, Lambda):
    """Eq. 6 written independently of the CasADi model, for scipy."""
    L = params.n_mesh
    n = float(params.mesh_ratio)

    def f(t, y):
        p, v = y[:L], y[L:]
        kap, force = np.ones(L), params.force.copy()
        for i in range(L):
            th = Lambda * t if i == 0 else n * Lambda * t + params.mesh_phase
            for h, (a, b) in enumerate(params.mesh_stiffness[i]):
                kap[i] += a * np.cos((h + 1) * th) + b * np.sin((h + 1) * th)
            for j, (c, s) in enumerate(params.force_harmonics[i]):
                force[i] += c * np.cos((j + 1) * Lambda * t) + s * np.sin((j + 1) * Lambda * t)
        g = kap * dead_zone_np(p, params.backlash)
        return np.concatenate([v, force - params.damping @ v - params.stiffness @ g])

    return f


# --- the integrator itself ------------------------------------------------------------------------
def test_cvodes_matches_scipy_dop853(paper):
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    Lambda = 0.8
    # A velocity kick makes both meshes separate, so the dead zone's kinks are crossed.
    y0 = np.concatenate([paper.params.static_deflection(), [0.3, -0.3]])
    t, Y = simulate(paper, Lambda, y0, periods=4, samples_per_period=64)
    assert np.all(np.min(Y[:, :2], axis=0) < paper.params.backlash), "test must cross the kinks"
    ref = solve_ivp(numpy_rhs(paper.params, Lambda), (0.0, t[-1]), y0, method="DOP853",
                    rtol=1e-12, atol=1e-14, t_eval=t)
    assert ref.success
    assert np.max(np.abs(ref.y.T - Y)) < 1e-6                     # default rtol = 1e-9
    _, Yt = simulate(paper, Lambda, y0, 4, 64, IntegrationOptions(rtol=1e-12, atol=1e-14))
    assert np.max(np.abs(ref.y.T - Yt)) < 1e-7


def test_simulate_grid_and_initial_state(paper):
    y0 = np.concatenate([paper.params.static_deflection(), [0.0, 0.0]])
    t, Y = simulate(paper, 1.3, y0, periods=3, samples_per_period=10)
    T = paper.excitation_period(1.3)
    assert Y.shape == (31, 4) and t.shape == (31,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(3 * T, rel=1e-14)
    assert np.array_equal(Y[0], y0)


def test_integrator_built_once_per_shape(paper):
    caches.clear("integrate")
    assert caches.sizes()["integrate"] == 0
    steady_state(paper, 0.6, options=IntegrationOptions(transient_periods=5))
    n = caches.sizes()["integrate"]
    assert n > 0
    steady_state(paper, 0.9, options=IntegrationOptions(transient_periods=5))
    assert caches.sizes()["integrate"] == n        # a new Lambda reuses the compiled integrators
    ni.clear_cache()
    assert caches.sizes()["integrate"] == 0


def test_one_period_detector_for_steady_states_and_maps():
    # steady_state's period and residuals come from the same detector as the Poincare sweeps.
    from gearhbm.numerics.periods import detect_period, period_residuals
    cycle = np.array([[0.0, 1.0], [1.0, 0.0], [2.0, -1.0]])
    x = np.tile(cycle, (8, 1)) + 1e-9 * np.arange(24)[:, None]
    m, res = detect_period(x, 4, 1e-6, 2.0, residuals=True)
    assert m == 3 and res.shape == (4,) and res[2] < 1e-6 < res[0]
    np.testing.assert_array_equal(res, period_residuals(x, 4, 2.0))
    assert detect_period(x, 2, 1e-6, 2.0) == 0
    assert detect_period(x, 4, 1e-6) == 3        # scale: the largest |x| on the map


def test_divergence_raises_convergence_error():
    # Negative damping: the motion grows like e^t until CVODES gives up or overflows.
    bad = GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[-2.0]], force=[0.1],
                                     backlash=[1.0]))
    with pytest.raises(ConvergenceError, match="Lambda = 1"):
        steady_state(bad, 1.0, [1.2, 0.0], IntegrationOptions(max_steps=2000))


def test_sweep_failure_policy():
    # One failure policy: "record" (default) keeps the points before the failure, "raise" raises.
    from gearhbm.results.status import Status
    bad = GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[-2.0]], force=[0.1], backlash=[1.0]))
    opts = IntegrationOptions(max_steps=2000)
    res = sweep(bad, [1.0, 1.1], y0=[1.2, 0.0], options=opts)
    assert res.meta["status"] is Status.FAILED and res.meta["status"] == "failed"
    assert not Status(res.meta["status"]).success and "Lambda = 1" in res.meta["message"]
    assert len(res.Lambda) == 0
    with pytest.raises(ConvergenceError, match="Lambda = 1"):
        sweep(bad, [1.0, 1.1], y0=[1.2, 0.0], options=opts, on_failure="raise")
    with pytest.raises(ArgumentError, match="^on_failure"):
        sweep(bad, [1.0], on_failure="ignore")
    ok = steady_state(forced_linear_oscillator(), 0.5, options=IntegrationOptions(transient_periods=5))
    assert ok["status"] is Status.COMPLETED and ok["success"] and ok["message"] == ""


# --- steady states --------------------------------------------------------------------------------
@pytest.mark.parametrize("w", [0.5, 1.0, 1.7])
def test_linear_limit_matches_analytic_response(w):
    r = steady_state(forced_linear_oscillator(), w, options=IntegrationOptions(transient_periods=200))
    H = 0.05 / (1 - w**2 + 0.1j * w)          # p = 2.1 + Re(H e^{i w t}), window starts at t = kT
    assert r["period"] == 1
    assert r["contact"].tolist() == [0]
    assert r["rms"][0] == pytest.approx(abs(H), rel=1e-6)
    assert r["amplitudes"][0, 0] == pytest.approx(abs(H), rel=1e-6)
    assert r["coefficients"][0, 1] == pytest.approx(H.real, abs=1e-6 * abs(H))
    assert r["coefficients"][0, 2] == pytest.approx(-H.imag, abs=1e-6 * abs(H))
    assert r["mean"][0] == pytest.approx(2.1, abs=1e-8)
    assert np.all(r["amplitudes"][0, 1:] < 1e-7)


def test_period_two_parametric_resonance():
    r = steady_state(parametric_pair(), 2.0)
    assert r["period"] == 2
    assert r["window_periods"] == 2
    x = r["poincare"]
    assert np.max(np.abs(x[1] - x[0])) > 0.1                  # alternates between two points
    assert np.max(np.abs(x[2:] - x[:-2])) < 1e-5
    # The subharmonic W/2 dominates and is counted in the rms, but not among the harmonics of W.
    sub = np.hypot(*r["coefficients"][0, 1:3])
    assert sub > 5 * r["amplitudes"][0, 0]
    assert r["rms"][0] > sub
    assert r["contact"].tolist() == [1]


def test_period_one_outside_parametric_resonance():
    r = steady_state(parametric_pair(), 1.6)
    assert r["period"] == 1
    assert r["rms"][0] == pytest.approx(np.sqrt(np.sum(r["amplitudes"][0, :3] ** 2)), rel=1e-12)


@pytest.mark.parametrize("Lambda", [0.3, 0.7, 1.4])
def test_paper_preset_period_one(paper, Lambda):
    assert steady_state(paper, Lambda)["period"] == 1


def test_paper_preset_unstable_band_not_period_one(paper):
    # Inside the paper's band 1.71-2.05 of unstable period-1 motion (Fig. 2).
    r = steady_state(paper, 1.9)
    assert r["period"] != 1
    assert r["period_residuals"][0] > 1e-2


# --- sweeps ---------------------------------------------------------------------------------------
FAST = IntegrationOptions(transient_periods=40, max_period=4, record_periods=2,
                          samples_per_period=64, harmonics=5)


@pytest.mark.parametrize("direction", ["up", "down"])
def test_sweep_shapes_order_and_continuation(paper, direction):
    grid = [0.9, 0.5, 0.7]
    calls = []
    res = sweep(paper, grid, direction, options=FAST, progress=lambda i, n, lam: calls.append((i, n, lam)))
    expect = sorted(grid) if direction == "up" else sorted(grid, reverse=True)
    assert res.direction == direction
    assert res.Lambda.tolist() == expect
    assert res.rms.shape == (3, 2) and res.mean.shape == (3, 2)
    assert res.period.shape == (3,) and res.contact.shape == (3, 2)
    assert res.amplitudes.shape == (3, 2, 5) and res.final_state.shape == (3, 4)
    assert len(res.poincare) == 3 and res.poincare[0].shape == (2 * 4 + 1, 4)
    assert res.meta["status"] == "completed" and res.meta["options"]["harmonics"] == 5
    assert calls == [(i + 1, 3, lam) for i, lam in enumerate(expect)]
    # Point 2 starts from point 1's final state, point 1 from the static deflection.
    first = steady_state(paper, expect[0], None, FAST)
    second = steady_state(paper, expect[1], first["final_state"], FAST)
    np.testing.assert_allclose(res.rms[1], second["rms"], rtol=1e-12)
    np.testing.assert_allclose(res.final_state[1], second["final_state"], rtol=1e-12)
    assert len(res.table()["Lambda"]) == 3


def test_sweep_keyboard_interrupt_keeps_finished_points(paper):
    def stop(i, n, lam):
        if i == 2:
            raise KeyboardInterrupt

    res = sweep(paper, [0.5, 0.6, 0.7, 0.8], "up", options=FAST, progress=stop)
    assert res.meta["status"] == "interrupted"
    assert res.Lambda.tolist() == [0.5, 0.6]
    assert res.rms.shape == (2, 2) and len(res.poincare) == 2


# --- options ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value", [
    ("rtol", -1e-9), ("atol", 0.0), ("transient_periods", 1.5), ("max_period", 0),
    ("period_tol", 2.0), ("record_periods", 0), ("harmonics", True), ("rms_harmonics", 0),
    ("samples_per_period", 10), ("method", "rk4"),
])
def test_bad_option_names_field(field, value):
    with pytest.raises(ArgumentError) as e:
        IntegrationOptions(**{field: value})
    assert e.value.field == field and not isinstance(e.value, ConfigError)


def test_bad_call_arguments(paper):
    with pytest.raises(ArgumentError, match="^nope"):
        IntegrationOptions.from_dict({"nope": 1})
    # Call arguments are named as they are in the call (ArgumentError, not a study-file error).
    with pytest.raises(ArgumentError, match="^direction"):
        sweep(paper, [0.5], "sideways")
    with pytest.raises(ArgumentError, match="^y0"):
        steady_state(paper, 0.5, [1.0, 1.0])
    with pytest.raises(ArgumentError, match="^Lambda"):
        simulate(paper, -1.0, None, 2)
    with pytest.raises(ArgumentError, match="^Lambdas"):
        sweep(paper, [], "up")


def test_default_tolerances_give_rms_to_1e5(paper):
    r = steady_state(paper, 0.8)
    tight = steady_state(paper, 0.8, options=IntegrationOptions(rtol=1e-12, atol=1e-14))
    assert r["contact"][0] == 1                        # a separating (non-smooth) motion
    np.testing.assert_allclose(r["rms"], tight["rms"], rtol=1e-5)


def test_paper_jumps_of_fig2(paper):
    # Fig. 2(a): p1 jumps up at Lambda = 0.836 sweeping up and down at 0.57 sweeping down.
    # Both sweeps start outside the band 0.57-0.836 where two stable motions coexist (from the
    # static deflection inside it the motion may settle on either branch).
    up = sweep(paper, [0.50, 0.65, 0.75, 0.80, 0.82, 0.83, 0.84, 0.86], "up")
    assert up.contact[:, 0].tolist() == [0] * 6 + [1, 1]
    assert up.rms[6, 0] > 1.5 * up.rms[5, 0]
    down = sweep(paper, [0.86, 0.78, 0.70, 0.64, 0.60, 0.58, 0.57, 0.56, 0.55], "down")
    assert down.contact[:, 0].tolist() == [1] * 7 + [0, 0]
    assert down.rms[6, 0] > 5 * down.rms[7, 0]
    assert np.all(down.period == 1) and np.all(up.period == 1)
