"""The one rectangular-wave stiffness (model.stiffness.contact_ratio_harmonics) of study files and designs."""
import casadi as ca
import numpy as np

from gearhbm.design.space import DesignSpace, DesignVariable
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.params import ModelParams
from gearhbm.model.stiffness import contact_ratio_harmonics


def general(eps, K, r):
    d = eps - 1.0
    h = np.arange(1, K + 1)
    return 2.0 * (1.0 - r) * np.sin(np.pi * h * d) / (np.pi * h * (d + (1.0 - d) * r))


def test_half_ratio_closed_form_is_the_general_formula_bit_for_bit():
    for eps in np.random.default_rng(3).uniform(1.0, 2.0, 2000):
        if 1.0 < eps < 2.0:
            a = [x for x, _ in contact_ratio_harmonics(float(eps), 6)]
            assert a == general(float(eps), 6, 0.5).tolist()
    assert [x for x, _ in contact_ratio_harmonics(1.7, 3, 0.8)] == general(1.7, 3, 0.8).tolist()


def test_symbolic_contact_ratio_is_the_same_function():
    e = ca.MX.sym("e")
    f = ca.Function("a", [e], [ca.vertcat(*[x for x, _ in contact_ratio_harmonics(e, 4)])])
    assert np.asarray(f(1.73)).ravel().tolist() == [x for x, _ in contact_ratio_harmonics(1.73, 4)]
    # the design space sets a mesh's harmonics from its contact ratio through the same function
    p = ModelParams(stiffness=[[1.0]], damping=[[0.05]], force=[0.1], backlash=[1.0],
                    mesh_stiffness=[[[0.3, 0.0], [0.0, 0.0]]])
    model = GearTrainModel(p)
    space = DesignSpace(model.layout, model.P(1.0), [DesignVariable("contact_ratio1", 1.4, 1.9, 1.7)])
    P = space.P(np.array([1.73]), 1.0)
    got = [P[model.layout.index[f"k1_c{h}"]] for h in (1, 2)]
    assert got == [x for x, _ in contact_ratio_harmonics(1.73, 2)]
