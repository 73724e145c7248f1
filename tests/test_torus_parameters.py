"""Multi-frequency HB continued in parameters other than Lambda (issue 12 item 1: "any other
parameter works too"), checked against the Lambda solver of the model with that value set."""
import numpy as np
import pytest

from gearhbm.errors import ArgumentError
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.torus_continuation import trace

PAPER = load_parameter_set("al-shyyab-kahraman-2005")
RATIOS = [1, 2 ** 0.5]
KW = dict(harmonics=[4, 4], time_points=[24, 24], ratios=RATIOS, smoothing=1e-3)


def lam_hb(params):
    return MultiFrequencyHB(params, **KW)


@pytest.mark.parametrize("name,value,changed", [
    ("damping_scale", 0.8, lambda p, v: p.replace(damping=(v * np.asarray(p.damping)).tolist())),
    ("load_scale", 1.3, lambda p, v: p.replace(force=(v * np.asarray(p.force)).tolist())),
    ("kappa", 0.2, None),
    ("backlash", 0.8, lambda p, v: p.replace(backlash=[v, v])),
    ("phase", 0.9, lambda p, v: p.replace(mesh_phase=v)),
])
def test_a_point_in_any_parameter_is_the_lambda_solution_of_the_changed_model(name, value, changed):
    hb = MultiFrequencyHB(PAPER, parameter=name, Lambda=0.5, **KW)
    sol = hb.solve(value)
    assert sol.Lambda == 0.5 and sol.meta == {"parameter": name, "value": value}
    if changed is None:                       # kappa: the first stiffness harmonic of both meshes
        k = np.asarray(PAPER.mesh_stiffness, float).copy()
        k[:, 0, 0] = value
        other = PAPER.replace(mesh_stiffness=k.tolist())
    else:
        other = changed(PAPER, value)
    ref = lam_hb(other).solve(0.5)
    np.testing.assert_allclose(sol.x, ref.x, rtol=0, atol=1e-9)
    # the exact parameter derivative against central differences of the residual
    _, _, dp = hb.jacobian(sol.x, value)
    h = 1e-6
    fd = (hb.residual(sol.x, value + h) - hb.residual(sol.x, value - h)) / (2 * h)
    np.testing.assert_allclose(dp, fd, rtol=1e-5, atol=1e-8)


def test_a_branch_in_kappa_ends_on_the_model_and_keeps_liouville():
    hb = MultiFrequencyHB(PAPER, parameter="kappa", Lambda=0.5, **KW)
    br = trace(hb, 0.1, 0.3, ds=0.05, ds_max=0.1)
    assert br.status == "completed" and br.Lambda[-1] >= 0.3 and "kappa" in br.table()
    at_model = hb.solve(0.3, x0=br.x[-1])
    np.testing.assert_allclose(at_model.x, lam_hb(PAPER).solve(0.5).x, atol=1e-9)
    assert all(s.liouville_error < 1e-6 for s in br.stability)


def test_damping_scale_enters_the_stability_of_the_point():
    hb = MultiFrequencyHB(PAPER, parameter="damping_scale", Lambda=0.5, **KW)
    br = trace(hb, 1.0, 0.7, ds=0.1, ds_max=0.15)
    for v, st in zip(br.Lambda, br.stability):        # exponents sum to -trace(p C) at each point
        assert abs(st.exponents.sum() + v * np.trace(np.asarray(PAPER.damping))) < 1e-6


def test_bad_parameters_are_refused():
    with pytest.raises(ArgumentError, match="parameter"):
        MultiFrequencyHB(PAPER, parameter="W12", Lambda=0.5, **KW)
    with pytest.raises(ArgumentError, match="Lambda"):
        MultiFrequencyHB(PAPER, parameter="kappa", **KW)
