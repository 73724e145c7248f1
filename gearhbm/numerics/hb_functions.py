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
            a[:] = v if type(v) is np.ndarray and v.ndim == 1 else np.ravel(v)
        self._eval()
        return [r.copy() for r in self._res]


def triplet_matrix(rows, cols, values, shape) -> ca.DM:
    """A CasADi constant holding only the listed entries (no duplicates).

    ``ca.DM(sparsity, values)`` takes the values in compressed-column order, so they are sorted
    by column, then row, whatever order the triplets come in.
    """
    rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
    sp = ca.Sparsity.triplet(int(shape[0]), int(shape[1]), rows.tolist(), cols.tolist())
    if sp.nnz() != len(rows):
        raise ValueError("triplet_matrix: duplicate entries")
    order = np.lexsort((rows, cols))
    return ca.DM(sp, np.asarray(values, dtype=float)[order].tolist())


def constant_matrix(M, sparse: bool = True) -> ca.DM:
    """M as a CasADi constant: only its nonzeros (sparse) or every entry (dense).

    CasADi's interpreter multiplies by every stored entry, so a constant with many exact zeros
    is cheaper sparse; the sums are the same nonzero terms in the same order (same doubles).
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if not sparse:
        return ca.DM(M)
    rows, cols = np.nonzero(M)
    return triplet_matrix(rows, cols, M[rows, cols], M.shape)
