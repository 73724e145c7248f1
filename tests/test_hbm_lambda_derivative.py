"""The closed-form d r / d Lambda (used when continuing in Lambda) equals forward AD of the residual."""
import numpy as np
import pytest

import gearhbm
from gearhbm.numerics.hbm import HarmonicBalance


@pytest.mark.parametrize("ratio, m, eps", [(1, 1, 0.0), (2, 1, 0.0), ("3/2", 1, 1e-2), (1, 2, 0.0)])
def test_closed_form_lambda_derivative(ratio, m, eps):
    params = gearhbm.load_parameter_set("al-shyyab-kahraman-2005").replace(
        mesh_ratio=ratio, force_harmonics=[[[0.01, 0.02]], [[0.0, 0.03]]])
    model = gearhbm.GearTrainModel(params, smoothing=eps)
    hb = HarmonicBalance(model, 8, 256, period_multiple=m)
    P = model.P(0.83)
    rng = np.random.default_rng(1)
    x = hb.initial_guess(P) + 0.3 * rng.standard_normal(hb.n)      # crosses both clearances
    e = np.zeros(len(P))
    e[0] = 1.0
    _, _, closed = hb.jacobian(x, P, e)                 # takes the closed-form path
    _, _, ad = hb.functions.jacobian(x, P, e)           # forward AD of the same residual
    ad = np.asarray(ad).ravel()
    np.testing.assert_allclose(closed, ad, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(ad))))
    # and both equal central differences in Lambda
    h = 1e-6
    fd = (hb.residual(x, model.P(0.83 + h)) - hb.residual(x, model.P(0.83 - h))) / (2 * h)
    np.testing.assert_allclose(closed, fd, atol=1e-7)
