"""The HB side of a torus sweep point (gearhbm.numerics.torus_sweep): where it starts, and the
coexistence check where NI is off the torus."""
import numpy as np

from gearhbm.errors import ConvergenceError
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics import torus_sweep
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_record import TorusTest
from gearhbm.numerics.torus_sweep import TorusSweepOptions, sweep_torus

PARAMS = load_parameter_set("al-shyyab-kahraman-2005")
OPTS = TorusSweepOptions(transient=60, record=200, max_period=4)     # 200 cycles: enough for the torus test
LAMS = [1.60, 1.62, 1.64]


def _hb():
    return MultiFrequencyHB(PARAMS, [4, 3], [16, 12], ratios=[1.0, 2 ** 0.5])


def test_hb_starts_from_the_record_on_the_torus():
    cols = sweep_torus(_hb(), LAMS, OPTS)
    assert list(cols["hb_seed"]) == [0, 0, 0]
    assert np.all(cols["on_torus"] == 1) and np.all(cols["hb_max_rel_diff"] < 1e-3)


def test_off_the_torus_hb_falls_back_to_the_previous_point_and_checks_coexistence(monkeypatch):
    """NI declared off the torus (the test patched) and HB from the record made to fail after the
    first point: HB starts from the previous point's solution, converges to the same torus as a
    direct solve, and, being stable, NI is run from it (coexist_on_torus is 0 or 1, not -1)."""
    hb = _hb()
    real_solve, seen = hb.solve, set()

    def solve(lam, x0=None, **kw):
        if lam != LAMS[0] and lam not in seen:       # the first try at a point: the record's fit
            seen.add(lam)
            raise ConvergenceError("patched")
        return real_solve(lam, x0=x0, **kw)
    monkeypatch.setattr(hb, "solve", solve)
    monkeypatch.setattr(torus_sweep, "torus_test", lambda *a, **k: TorusTest(False, 1.0, 10))
    cols = sweep_torus(hb, LAMS, OPTS)
    assert list(cols["hb_seed"]) == [0, 1, 1]
    direct = real_solve(LAMS[2]).own_order_rms(hb.excitation.base_of)
    assert np.allclose([cols["hb_p1_rms"][2], cols["hb_p2_rms"][2]], direct, rtol=1e-8)
    stable = cols["hb_stable"] == 1
    assert stable.any() and np.all(cols["coexist_on_torus"][stable] >= 0)
