"""The direct CVODES driver of the NI (gearhbm.numerics.cvodes_direct): the same numbers as
casadi.integrator, to the last bit, or no driver at all."""
import sys

import numpy as np
import pytest

import gearhbm
from gearhbm import ConvergenceError, ModelParams
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics import cvodes_direct, integrate
from gearhbm.numerics.integrate import IntegrationOptions, simulate, steady_state, sweep

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the driver is Linux-only")


@pytest.fixture()
def policy(monkeypatch):
    """Run a block with GEARHBM_COMPILE set, from an empty runner table each time."""
    def use(value):
        monkeypatch.setenv("GEARHBM_COMPILE", value)
        cvodes_direct.clear()
    yield use
    cvodes_direct.clear()


def key(model):
    return (type(model), model.shape)


def test_sweep_is_bit_identical_to_casadi_integrator(policy):
    # Two meshes, exact dead zone, through tooth separation (Lambda 0.55-0.65 of the paper train).
    model = GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))
    opts = IntegrationOptions(transient_periods=20, max_period=2, record_periods=2)
    lam = [0.55, 0.6, 0.65]
    policy("never")
    ref = sweep(model, lam, options=opts)
    assert cvodes_direct.state(key(model)) == "undecided"
    policy("eager")
    fast = sweep(model, lam, options=opts)
    assert cvodes_direct.state(key(model)) == "direct", "the driver must be in use here"
    for name in ("rms", "mean", "period", "amplitudes", "final_state", "coefficients"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    for a, b in zip(fast.poincare, ref.poincare):
        np.testing.assert_array_equal(a, b)
    # The BDF method and a time history with many output points, too.
    bdf = opts.replace(method="bdf")
    y0 = np.concatenate([model.params.static_deflection(), [0.3, -0.3]])
    t, Y = simulate(model, 0.8, y0, periods=3, samples_per_period=64, options=bdf)
    policy("never")
    t0, Y0 = simulate(model, 0.8, y0, periods=3, samples_per_period=64, options=bdf)
    np.testing.assert_array_equal(Y, Y0)


def test_cvodes_failure_reads_the_same_through_the_driver(policy):
    # Negative damping diverges: both paths stop with CVODES's error, worded alike.
    bad = GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[-2.0]], force=[0.1], backlash=[1.0]))
    opts = IntegrationOptions(max_steps=2000)
    messages = []
    for value in ("never", "eager"):
        policy(value)
        with pytest.raises(ConvergenceError, match="Lambda = 1") as err:
            steady_state(bad, 1.0, [1.2, 0.0], opts)
        messages.append(str(err.value).split(": ")[-1])     # CasADi's adds its source line before
    assert messages[0] == messages[1] and messages[0].startswith('CVode returned "CV_TOO_MUCH_WORK"')
    assert cvodes_direct.state(key(bad)) == "direct"
    assert cvodes_direct.flag_name(-1) == "CV_TOO_MUCH_WORK" and cvodes_direct.flag_name(-999) == "flag -999"


def test_rent_or_buy_compiles_only_after_a_compile_worth_of_casadi_time(policy, monkeypatch, tmp_path):
    monkeypatch.setenv("GEARHBM_CACHE_DIR", str(tmp_path))      # nothing compiled yet
    model = GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1],
                                       backlash=[1.0], mesh_stiffness=[[[0.2, 0.0]]]))
    opts = IntegrationOptions(transient_periods=4, max_period=1, record_periods=1)
    policy("auto")
    monkeypatch.setattr(cvodes_direct, "expected_compile_seconds", lambda: 1e9)
    steady_state(model, 1.0, options=opts)
    assert cvodes_direct.state(key(model)) == "undecided" and cvodes_direct.charged_seconds(key(model)) > 0
    monkeypatch.setattr(cvodes_direct, "expected_compile_seconds", lambda: 0.0)
    steady_state(model, 1.0, options=opts)
    assert cvodes_direct.state(key(model)) == "direct"
    # A new process (nothing charged yet) finds the compiled library in the cache.
    cvodes_direct.clear()
    monkeypatch.setattr(cvodes_direct, "expected_compile_seconds", lambda: 1e9)
    steady_state(model, 1.0, options=opts)
    assert cvodes_direct.state(key(model)) == "direct"


def test_a_driver_that_differs_is_dropped(policy, monkeypatch):
    model = GearTrainModel(ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1],
                                       backlash=[1.0], mesh_stiffness=[[[0.2, 0.0]]]))
    opts = IntegrationOptions(transient_periods=4, max_period=1, record_periods=1)
    policy("never")
    ref = steady_state(model, 1.0, options=opts)
    policy("eager")
    real = cvodes_direct.DirectRunner.integrate
    monkeypatch.setattr(cvodes_direct.DirectRunner, "integrate",
                        lambda self, *a: np.nextafter(real(self, *a), np.inf))   # one ulp off
    again = steady_state(model, 1.0, options=opts)
    assert cvodes_direct.state(key(model)) == "casadi"      # the self-check failed: CasADi from now on
    np.testing.assert_array_equal(again["rms"], ref["rms"])
    assert integrate.IntegrationOptions().method == "adams"
