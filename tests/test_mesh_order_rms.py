"""p{l}_rms at mesh orders (issue 11 item 4): the first N harmonics of mesh l's own frequency.

For n_l = 1 and q = 1 this is the paper's number (orders 1..N of Lambda, with the 1/m
subharmonics of a period-m motion); for n = 2 mesh 2 is read at 2, 4, 6 Lambda. Checked against
an FFT of the NI record written here (numpy only), against the amplitude columns of branch.csv,
and between HB and NI.
"""
from fractions import Fraction

import numpy as np
import pytest

from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.model.params import ModelParams
from gearhbm.numerics import integrate
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import mesh_order_rms, paper_rms, rms_bins
from gearhbm.study.config import loads_study

PAPER = load_parameter_set("al-shyyab-kahraman-2005")


def test_the_paper_rule_is_the_grid_none_and_bit_identical():
    rng = np.random.default_rng(1)
    a = rng.random((5, 2, 12))
    assert PAPER.rms_grid() is None
    for m in (1, 2, 4):
        np.testing.assert_array_equal(mesh_order_rms(a, None, 3, m), paper_rms(a, 3 * m))
    # the explicit grid of the paper rule gives the same numbers
    np.testing.assert_allclose(mesh_order_rms(a, ((1, 1), (1, 1)), 3, 2), paper_rms(a, 6), rtol=1e-15)


def test_grids_of_trains():
    assert PAPER.replace(mesh_ratio=2).rms_grid() == ((1, 1), (2, 2))
    assert PAPER.replace(mesh_ratio=Fraction(3, 2)).rms_grid() == ((2, 2), (3, 3))
    W = [[1.0, 0.3, 0.1], [0.6, 3.4, 0.4], [0.2, 0.5, 2.0]]
    shaft = ModelParams(stiffness=W, damping=(0.05 * np.array(W)).tolist(), force=[0.02, 0.06, 0.03],
                        backlash=[1, 1, 0], mesh_stiffness=[[[0.2, 0]], [[0.2, 0]], [[0, 0]]],
                        mesh_ratios=[1, "2/9", 1], elements=["mesh", "mesh", "shaft"])
    # q = 9: mesh 1 at orders 9, 18, 27; mesh 2 at 2, 4, 6; the shaft twist every order up to 27
    assert shaft.rms_grid() == ((9, 9), (2, 2), (1, 9))
    assert [list(b) for b in rms_bins(shaft.rms_grid(), 3, 3, 1, 27)] == [[9, 18, 27], [2, 4, 6], list(range(1, 28))]
    # a period-2 motion of the same train: the half orders of each mesh as well
    assert list(rms_bins(shaft.rms_grid(), 3, 3, 2, 60)[1]) == [2, 4, 6, 8, 10, 12]


def test_synthetic_amplitudes_are_summed_at_the_mesh_orders_only():
    a = np.zeros((2, 8))
    a[0, :3] = [3.0, 4.0, 12.0]             # mesh 1 (n = 1): orders 1, 2, 3
    a[1, [0, 2, 4]] = 100.0                 # mesh 2 (n = 2): odd orders are not its harmonics
    a[1, [1, 3, 5]] = [2.0, 3.0, 6.0]
    rms = mesh_order_rms(a, ((1, 1), (2, 2)), 3)
    np.testing.assert_allclose(rms, [13.0, 7.0])
    # orders beyond the basis are left out, not an error
    np.testing.assert_allclose(mesh_order_rms(a[:, :4], ((1, 1), (2, 2)), 3), [13.0, np.hypot(2, 3)])


@pytest.fixture(scope="module")
def n2():
    """The paper's train at n = 2 (Fig. 10), NI at Lambda = 0.5 and HB with R = 6 from it."""
    model = GearTrainModel(PAPER.replace(mesh_ratio=2))
    ss = integrate.steady_state(model, 0.5)
    assert ss["period"] == 1
    hb = HarmonicBalance(model, 6, 256)
    x0 = np.zeros((2, hb.nc))
    x0[:, :hb.nc] = ss["coefficients"][:, :hb.nc]
    return model, ss, hb.solve(0.5, x0=x0.ravel())


def test_ni_rms_is_the_fft_of_its_record_at_the_mesh_orders(n2):
    model, ss, _ = n2
    p = ss["samples"][:, :2].T                     # one period (window_periods = 1), no end point
    amps = 2 * np.abs(np.fft.rfft(p, axis=1)) / p.shape[1]
    expect = [np.sqrt(np.sum(amps[0, [1, 2, 3]] ** 2)), np.sqrt(np.sum(amps[1, [2, 4, 6]] ** 2))]
    np.testing.assert_allclose(ss["rms"], expect, rtol=1e-10)
    fund = integrate.steady_state(model, 0.5, options={"rms_orders": "fundamental"})["rms"]
    np.testing.assert_allclose(fund[1], np.sqrt(np.sum(amps[1, [1, 2, 3]] ** 2)), rtol=1e-10)
    assert abs(fund[1] / ss["rms"][1] - 1) > 0.01       # the two definitions really differ here


def test_hb_and_ni_agree_at_mesh_orders_and_the_paper_rule(n2):
    _, ss, sol = n2
    np.testing.assert_allclose(sol.rms(), ss["rms"], rtol=1e-3)
    A = sol.amplitudes()
    np.testing.assert_allclose(sol.rms()[1], np.sqrt(A[1, 1] ** 2 + A[1, 3] ** 2 + A[1, 5] ** 2), rtol=1e-14)
    np.testing.assert_allclose(sol.rms(orders="fundamental"), paper_rms(A), rtol=1e-14)


def test_branch_table_and_special_rows_use_the_study_rule():
    from gearhbm.numerics.continuation import ContinuationOptions, continuation
    model = GearTrainModel(PAPER.replace(mesh_ratio=2))
    hb = HarmonicBalance(model, 6, 256)
    br = continuation(hb, "Lambda", 0.7, 1.1, options=ContinuationOptions(ds=0.02, ds_max=0.05))
    assert br.rms_grid == ((1, 1), (2, 2)) and br.special_points
    t = br.table(3)
    np.testing.assert_allclose(t["p2_rms"], np.sqrt(t["p2_A2"] ** 2 + t["p2_A4"] ** 2 + t["p2_A6"] ** 2), rtol=1e-14)
    f = br.table(3, orders="fundamental")
    np.testing.assert_allclose(f["p2_rms"], np.sqrt(t["p2_A1"] ** 2 + t["p2_A2"] ** 2 + t["p2_A3"] ** 2), rtol=1e-14)
    np.testing.assert_array_equal(t["p1_rms"], f["p1_rms"])       # n_1 = 1: the same either way
    # special points: the study's N and rule, recomputed from the point itself
    rows = br.special_rows(2)
    for sp, row in zip(br.special_points, rows):
        A = np.abs(np.asarray(sp.x).reshape(2, 13)[:, 1::2] + 1j * np.asarray(sp.x).reshape(2, 13)[:, 2::2])
        assert row["p2_rms"] == pytest.approx(np.hypot(A[1, 1], A[1, 3]), rel=1e-12)


def test_the_option_is_checked():
    with pytest.raises(ArgumentError, match="rms_orders"):
        integrate.IntegrationOptions(rms_orders="modal")
    model = GearTrainModel(PAPER.replace(mesh_ratio=Fraction(9, 1)))
    with pytest.raises(ArgumentError, match="samples_per_period"):   # N = 3 harmonics of 9 Lambda need 55
        integrate.steady_state(model, 0.3, options={"samples_per_period": 32, "harmonics": 9})


BASE = """
[study]
name = "t"
[model]
preset = "al-shyyab-kahraman-2005"
[model.dimensionless]
mesh_ratio = 2
[continuation]
start = 0.5
stop = 0.6
[ni]
step = 0.05
"""


def test_study_file_key_reaches_the_ni_options_and_keeps_old_hashes():
    def load(extra):
        return loads_study(BASE.replace("[continuation]", extra + "\n[continuation]"))
    plain = load("")
    assert plain.hbm.rms_orders == "mesh" and plain.ni.options["rms_orders"] == "mesh"
    assert "rms_orders" not in plain.to_dict()["hbm"] and "rms_orders" not in plain.to_dict()["ni"]
    fund = load('[hbm]\nrms_orders = "fundamental"')
    assert fund.ni.options["rms_orders"] == "fundamental" and fund.config_hash() != plain.config_hash()
    with pytest.raises(ConfigError, match="hbm.rms_orders"):
        load('[hbm]\nrms_orders = "modal"')
