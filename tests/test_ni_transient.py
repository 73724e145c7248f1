"""The adaptive NI transient (IntegrationOptions.settle_tol): same answers as the fixed transient, sooner."""
from __future__ import annotations

import numpy as np
import pytest

import gearhbm
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.numerics.integrate import ADAPTIVE_SETTLE_TOL, IntegrationOptions, steady_state, sweep
from gearhbm.numerics.settling import settled_period
from gearhbm.results.records import SweepResult
from gearhbm.study.config import loads_study


@pytest.fixture(scope="module")
def paper():
    return gearhbm.GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005"))


FIXED = IntegrationOptions()                       # the default: the fixed transient
ADAPTIVE = FIXED.replace(settle_tol=ADAPTIVE_SETTLE_TOL)


# Fig. 2 frequencies: fast and slow period-1 points, next to the folds at 0.566 and 0.835, and a
# period-2 point (between the period doublings at 1.736 and 2.055).
@pytest.mark.parametrize("Lambda", [0.3, 0.57, 0.84, 1.2, 2.0])
def test_adaptive_transient_gives_the_fixed_answer(paper, Lambda):
    fixed = steady_state(paper, Lambda, options=FIXED)
    adaptive = steady_state(paper, Lambda, options=ADAPTIVE)
    assert adaptive["period"] == fixed["period"]
    np.testing.assert_allclose(adaptive["rms"], fixed["rms"], rtol=1e-6, atol=0)
    assert fixed["transient_periods"] == 300
    assert adaptive["transient_periods"] < 300
    assert adaptive["poincare"].shape == fixed["poincare"].shape
    # The window starts on the same orbit point as the fixed transient's (the phase of a period-m motion).
    assert (adaptive["transient_periods"] - 300) % adaptive["period"] == 0
    if Lambda == 2.0:
        assert fixed["period"] == 2


def test_a_motion_that_never_settles_runs_the_whole_transient(paper):
    opts = ADAPTIVE.replace(transient_periods=40, max_period=4, record_periods=2)
    r = steady_state(paper, 1.77, options=opts)      # chaotic on both Fig. 2 sweeps
    assert r["period"] == 0
    assert r["transient_periods"] == 40


def test_sweep_records_the_transient_of_each_point(paper, tmp_path):
    opts = ADAPTIVE.replace(transient_periods=60)
    res = sweep(paper, [0.3, 0.31], options=opts)
    assert res.transient.shape == (2,) and np.all(res.transient <= 60)
    table = res.table()
    assert list(table)[-1] == "transient_periods"
    np.testing.assert_array_equal(table["transient_periods"], res.transient)
    res.save(tmp_path / "sweep_up")
    back = SweepResult.load(tmp_path / "sweep_up")
    np.testing.assert_array_equal(back.transient, res.transient)
    fixed = sweep(paper, [0.3], options=opts.replace(settle_tol=0))
    assert fixed.transient is None and "transient_periods" not in fixed.table()   # older CSVs unchanged


def test_fixed_transient_is_todays_single_integration(paper):
    """settle_tol = 0 integrates transient + map in one call, as before the adaptive transient."""
    r = steady_state(paper, 0.3, options=FIXED.replace(transient_periods=20, max_period=2, record_periods=1))
    assert r["transient_periods"] == 20 and r["poincare"].shape == (5, 4)


@pytest.mark.parametrize("value", [-1e-9, 2e-6, float("nan"), "1e-8", True])
def test_settle_tol_is_validated(value):
    with pytest.raises(ArgumentError) as err:
        IntegrationOptions(settle_tol=value)
    assert err.value.field == "settle_tol"
    assert "period_tol" in err.value.valid


def test_settle_tol_up_to_period_tol():
    assert IntegrationOptions(settle_tol=0).settle_tol == 0
    assert IntegrationOptions(period_tol=1e-4, settle_tol=1e-5).settle_tol == 1e-5
    IntegrationOptions(period_tol=ADAPTIVE.settle_tol, settle_tol=ADAPTIVE.settle_tol)
    IntegrationOptions(period_tol=ADAPTIVE.settle_tol / 2)      # the default (fixed) has no bound
    with pytest.raises(ArgumentError) as err:         # a period_tol below the settle_tol
        IntegrationOptions(period_tol=ADAPTIVE.settle_tol / 2, settle_tol=ADAPTIVE.settle_tol)
    assert err.value.field == "settle_tol"


STUDY = """
[model]
preset = "al-shyyab-kahraman-2005"
[continuation]
start = 0.3
stop = 0.5
[ni]
step = 0.1
{extra}
"""


def test_study_file_key():
    cfg = loads_study(STUDY.format(extra=""))
    assert cfg.ni.make_options().settle_tol == 0 and "settle_tol" not in cfg.to_dict()["ni"]   # old hashes
    cfg = loads_study(STUDY.format(extra=f"settle_tol = {ADAPTIVE_SETTLE_TOL}"))
    assert cfg.ni.make_options().settle_tol == ADAPTIVE_SETTLE_TOL and "settle_tol" in cfg.to_dict()["ni"]
    with pytest.raises(ConfigError) as err:
        loads_study(STUDY.format(extra="settle_tol = 0.5"))
    assert err.value.field == "ni.settle_tol"


# --- the stopping test on synthetic Poincare sequences ------------------------------------------

def geometric(n, rate, start=1e-2, period=1, floor=0.0, seed=0):
    """x_k = orbit point (k mod period) + start * rate^k (+ noise of size floor), 2 components."""
    rng = np.random.default_rng(seed)
    orbit = np.array([[1.0, 0.5], [0.7, -0.2], [0.9, 0.1], [0.6, 0.3]])[:period]
    k = np.arange(n)
    x = orbit[k % period] + start * rate ** k[:, None] * np.array([1.0, -0.5])
    return x + floor * rng.standard_normal(x.shape)


def test_settles_once_the_geometric_tail_is_small():
    x = geometric(120, 0.8)
    tail = 1e-2 * 0.8 ** 119 / (1 - 0.8)
    assert settled_period(x, 4, 1e-6, 10 * tail, 1.0) == 1
    assert settled_period(x, 4, 1e-6, tail / 10, 1.0) == 0
    assert settled_period(x[:60], 4, 1e-6, 1e-7, 1.0) == 0     # 0.8^59 * 1e-2 / 0.2 = 1e-7 * 9


def test_period_two_orbit_settles_with_its_period():
    assert settled_period(geometric(200, 0.8, period=2), 4, 1e-6, 1e-8, 1.0) == 2


def test_noise_floor_counts_as_settled_when_small():
    x = geometric(200, 0.7, floor=1e-10)
    assert settled_period(x, 4, 1e-6, 1e-8, 1.0) == 1
    assert settled_period(geometric(200, 0.7, floor=1e-7), 4, 1e-6, 1e-8, 1.0) == 0


def test_slow_flip_transient_is_not_taken_for_period_two():
    """Multiplier -0.99: lag-2 differences are small while the motion is still far from period 1."""
    k = np.arange(300)
    x = np.column_stack([1 + 2e-6 * (-0.99) ** k, 0.5 + 0 * k])
    assert settled_period(x[:150], 4, 1e-6, 1e-7, 1.0) == 0


def test_a_motion_that_leaves_is_not_settled():
    k = np.arange(100)
    x = np.column_stack([1 + 1e-12 * 1.3 ** k, 0.5 + 0 * k])
    assert settled_period(x, 4, 1e-6, 1e-7, 1.0) == 0
