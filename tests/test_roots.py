"""The package's own bracketing root finder (Brent's method, no SciPy at run time)."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.numerics.roots import bracketed_root

CASES = [(lambda x: x ** 3 - 2 * x - 5, 2.0, 3.0), (math.cos, 0.0, 3.0), (lambda x: math.exp(x) - 3, 0.0, 4.0),
         (lambda x: math.tanh(50 * (x - 0.3)), 0.0, 1.0), (lambda x: math.sin(x) - 0.5 * x, 1.0, 3.0),
         (lambda x: np.sign(x - 0.7) * abs(x - 0.7) ** 0.3, 0.0, 1.0)]


@pytest.mark.parametrize("f, a, b", CASES)
@pytest.mark.parametrize("xtol", [1e-10, 2e-12, 1e-3])
def test_same_iterates_as_scipy_brentq(f, a, b, xtol):
    # Bit for bit the points SciPy's brentq evaluates: a study located with it is unchanged.
    mine, theirs = [], []
    r = bracketed_root(lambda x: mine.append(x) or f(x), a, b, xtol=xtol)
    s = brentq(lambda x: theirs.append(x) or f(x), a, b, xtol=xtol)
    assert r == s and mine == theirs
    assert abs(r - brentq(f, a, b, xtol=1e-15)) <= 2 * xtol + 1e-15


def test_exact_root_at_an_end_and_errors():
    assert bracketed_root(lambda x: x - 1.0, 1.0, 2.0) == 1.0
    assert bracketed_root(lambda x: x - 2.0, 1.0, 2.0) == 2.0
    with pytest.raises(ArgumentError, match="a, b"):
        bracketed_root(lambda x: x * x + 1, -1.0, 1.0)
    with pytest.raises(ArgumentError, match="xtol"):
        bracketed_root(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(ArgumentError, match="rtol"):
        bracketed_root(lambda x: x, -1.0, 1.0, rtol=1e-17)
    with pytest.raises(ConvergenceError):
        bracketed_root(lambda x: math.tanh(50 * (x - 0.3)), 0.0, 1.0, max_iter=2)
