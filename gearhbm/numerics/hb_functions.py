"""Small containers of the harmonic balance: its built CasADi Functions, its evaluation counts,
and the buffered caller that evaluates a Function on preallocated NumPy arrays."""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class HBFunctions:
    """The built CasADi Functions of one harmonic-balance shape (see HarmonicBalance.functions).

    residual(x, P) -> r; jacobian(x, P, dP) -> (r, J, (dr/dP) dP) by forward AD;
    jacobian_P(x, P) -> dr/dP; jacobian_lambda(x, P) -> (r, J, dr/dLambda) in closed form;
    symbolic: the (x, P, r) MX expressions, for building extended systems (NLP, rootfinder).
    """

    residual: ca.Function
    jacobian: ca.Function
    jacobian_P: ca.Function
    jacobian_lambda: ca.Function
    symbolic: tuple


@dataclass
class EvaluationStats:
    """Evaluations made through one HarmonicBalance: what the optimizer reports as its cost.

    A fused corrector step (bordered_step) counts as one Jacobian.
    """

    residual: int = 0
    jacobian: int = 0


class BufferedCall:
    """Calls a CasADi Function on preallocated arrays (a FunctionBuffer).

    Converting NumPy arguments to DM costs tens of microseconds per call, as much as evaluating
    the whole residual; continuation makes thousands of calls. Not thread-safe (one per solver).
    """

    def __init__(self, f, n_in, n_out):
        self._buf, self._eval = f.buffer()
        self._args = [np.zeros(n) for n in n_in]
        self._res = [np.zeros(n) for n in n_out]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self, *args):
        for a, v in zip(self._args, args):
            a[:] = np.ravel(v)
        self._eval()
        return [r.copy() for r in self._res]
