"""Engineering outputs (gearhbm.results.engineering) of models reduced from a topology."""
import numpy as np
import pytest

from gearhbm.errors import ArgumentError
from gearhbm.model import parameter_sets
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import trains
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results import engineering as eng


def test_speeds_and_frequencies_follow_the_tooth_counts():
    p = trains.paper_train().to_model()
    wc = p.meta["omega_c"]
    # Lambda = 1: mesh 1 at omega_c rad/s = Z1 * input speed
    assert eng.input_speed_rpm(1.0, p) == pytest.approx(wc / 80 * 60 / (2 * np.pi), rel=1e-14)
    assert np.allclose(eng.mesh_frequencies_hz(2.0, p), [2 * wc / (2 * np.pi)] * 2, rtol=1e-14)
    assert eng.scales(trains.single_pair().to_model())["static_force"] == [pytest.approx(100.0 / 0.10)]


def test_a_model_without_scales_is_refused():
    p = parameter_sets.load_parameter_set("al-shyyab-kahraman-2005")
    assert not eng.has_scales(p)
    with pytest.raises(ArgumentError, match="topology"):
        eng.input_speed_rpm(1.0, p)


def test_static_contact_gives_the_static_force_and_a_quasi_static_factor_of_one():
    p = trains.single_pair().to_model()
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    kappa = eng.stiffness_samples(p, 1.0, t)
    g_static = p.static_mesh_force()[0]
    # constant deflection: the force follows kappa(t), so the factor is max kappa = 1.3
    p_const = np.full((1, t.size), g_static + p.backlash[0])
    F = eng.dynamic_force(p_const, 0 * p_const, t, 1.0, p)
    assert np.mean(F) == pytest.approx(eng.scales(p)["static_force"][0], rel=1e-12)
    assert eng.dynamic_factor(F, p)[0] == pytest.approx(1.3, rel=1e-4)
    # the quasi-static response g = g_static / kappa(t) (Lambda -> 0): constant force, factor 1
    p_qs = p.backlash[0] + g_static / kappa
    F = eng.dynamic_force(p_qs, 0 * p_qs, t, 1.0, p)
    assert np.allclose(F, eng.scales(p)["static_force"][0], rtol=1e-12)
    assert eng.dte_amplitude_um(p_qs, p)[0] == pytest.approx(
        0.5 * (p_qs.max() - p_qs.min()) * 30.0, rel=1e-12)


def test_dynamic_factor_of_a_harmonic_balance_solution():
    """Far below resonance the factor is 1 + O(kappa) and >= 1; near resonance it grows."""
    p = trains.single_pair().to_model()
    hb = HarmonicBalance(GearTrainModel(p), harmonics=8, time_points=128)
    low = hb.solve(0.2)
    row = eng.engineering_row(low.coefficients(), 0.2, p)
    assert 1.0 <= row["dynamic_factor1"] < 1.3
    assert row["input_rpm"] == pytest.approx(0.2 * eng.scales(p)["input_rpm_per_lambda"])
    near = eng.engineering_row(hb.solve(0.8, x0=low.x).coefficients(), 0.8, p)
    assert near["dynamic_factor1"] > row["dynamic_factor1"] and near["dte1_um"] > row["dte1_um"]
    assert set(row) == {"input_rpm", "f_mesh1_Hz", "F1_peak_N", "dynamic_factor1", "dte1_um"}


def test_branch_columns_of_a_continuation():
    from gearhbm.numerics.continuation import ContinuationOptions, continuation
    p = trains.paper_train().to_model()
    hb = HarmonicBalance(GearTrainModel(p), harmonics=3, time_points=64)
    br = continuation(hb, "Lambda", 0.3, 0.5, options=ContinuationOptions(ds=0.05, ds_max=0.1))
    cols = eng.branch_columns(br, p)
    assert set(cols) >= {"input_rpm", "F1_peak_N", "F2_peak_N", "dynamic_factor2", "dte2_um", "f_mesh2_Hz"}
    assert len(cols["input_rpm"]) == len(br)
    assert np.all(cols["dynamic_factor1"] >= 1.0) and np.all(cols["dynamic_factor2"] >= 1.0)
    assert np.allclose(cols["f_mesh1_Hz"], br.param * p.meta["omega_c"] / (2 * np.pi), rtol=1e-14)


def test_the_dimensional_axis_of_a_model():
    """rpm for a topology (tooth counts), Hz for gear data without them, none for bare coefficients."""
    import math
    from gearhbm.model.parameter_sets import load_parameter_set, trains
    from gearhbm.model.params import ModelParams
    from gearhbm.results.engineering import dimensional_axis
    topo = trains.paper_train().to_model()
    assert dimensional_axis(topo) == ("input speed [rpm]", topo.meta["scales"]["input_rpm_per_lambda"])
    preset = load_parameter_set("al-shyyab-kahraman-2005")
    label, scale = dimensional_axis(preset)
    assert label == "mesh frequency [Hz]" and scale == preset.meta["omega_c"] / (2 * math.pi)
    assert dimensional_axis(ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0])) is None
