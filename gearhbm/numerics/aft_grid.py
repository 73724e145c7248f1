"""The AFT's sample grid and its three Q-point products, plain or folded by the grid's symmetry.

The harmonic balance samples its coefficients at tau_j = 2 pi j / Q (synthesis E x), takes the
coefficients of kappa g back (analysis A v) and the 4R+1 coefficients of the Jacobian weights
(A_2R w). CasADi's interpreter spends about 0.6 ns per multiply-add on those dense products, most
of an iterate at R = 15, Q = 256.

For even Q the grid is symmetric, tau_{Q-j} = -tau_j: cos(k tau_{Q-j}) = cos(k tau_j) and
sin(k tau_{Q-j}) = -sin(k tau_j). The folded grid uses it as the first step of a real FFT:

* synthesis: e = E_cos a (the mean and cosine coefficients), o = E_sin b (the sine ones) on
  j = 0..Q/2, and the samples are e + o at tau_j and e - o at tau_{Q-j};
* analysis: the cosine rows act on v_j + v_{Q-j}, the sine rows on v_j - v_{Q-j}.

Each product then takes half the multiply-adds, with dense half-size constants (CasADi runs a
dense product with its dense kernel, about twice as fast per multiply-add as its sparse loop, so
a block-sparse or zero-padded fold matrix would lose what the fold saves). The samples are kept
in the folded order, Q + 2 rows: j = 0..Q/2, then the mirror images tau_{Q-j} of the same j, so
j = 0 and j = Q/2 appear twice with bit-identical values (sin is exactly 0 there), and the
analysis weighs each copy by one half. Every pointwise operation of the AFT (clearance, slope,
crossing gaps) runs on these rows unchanged; the neighbours of the crossing correction follow
the cyclic order of the real grid.

The sums run in another order than the plain products, so results differ in the last bits.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gearhbm import fourier


def sample_grid(R: int, Q: int, fold: bool = True):
    """The grid of an HB with R harmonics on Q samples: folded when Q is even (and ``fold``)."""
    if fold and Q % 2 == 0:
        return FoldedGrid(R, Q)
    return PlainGrid(R, Q)


def _cos_sin_slots(nc: int):
    """Coefficient slots of the mean and cosines [0, 1, 3, ...] and of the sines [2, 4, ...]."""
    return [0] + list(range(1, nc, 2)), list(range(2, nc, 2))


class PlainGrid:
    """The Q samples in order, with the full dense products (odd Q; the reference for tests).

    Attributes
    ----------
    n_samples : int
        Rows of every sample matrix (Q).
    angles : numpy.ndarray
        tau of each row.
    nxt, prv : list of int
        Row of the next and of the previous sample on the cyclic grid.
    weight_slots : numpy.ndarray
        The natural coefficient slot ([a0, a1, b1, ...] with 2R harmonics) of each row of
        :meth:`weights` (here the identity).
    """

    def __init__(self, R: int, Q: int):
        self.R, self.Q = int(R), int(Q)
        self.n_samples = self.Q
        self.angles = fourier.sample_angles(self.Q)
        self.nxt = list(range(1, self.Q)) + [0]
        self.prv = [self.Q - 1] + list(range(self.Q - 1))
        self.weight_slots = np.arange(4 * self.R + 1)
        self._E = ca.DM(fourier.synthesis_matrix(self.R, self.Q))
        self._A = ca.DM(fourier.analysis_matrix(self.R, self.Q))
        self._A2 = ca.DM(fourier.analysis_matrix(2 * self.R, self.Q))

    def trig_rows(self, orders):
        """(cos, sin) of orders * tau at every row, each n_samples x len(orders)."""
        arg = np.outer(self.angles, np.asarray(orders, dtype=float))
        return np.cos(arg), np.sin(arg)

    def synthesis(self, X):
        """Samples (n_samples x C) of the coefficient columns X (2R+1 x C)."""
        return ca.mtimes(self._E, X)

    def analysis(self, V):
        """Coefficients (2R+1 x C, natural order) of the sample columns V."""
        return ca.mtimes(self._A, V)

    def weights(self, V):
        """The 4R+1 coefficients (rows in the order of ``weight_slots``) of the sample columns V."""
        return ca.mtimes(self._A2, V)


class FoldedGrid(PlainGrid):
    """The even-Q grid folded once by tau -> -tau: half the multiply-adds of each product."""

    def __init__(self, R: int, Q: int):
        R, Q = int(R), int(Q)
        if Q % 2:
            raise ValueError(f"a folded grid needs an even number of samples, not {Q}")
        self.R, self.Q = R, Q
        H = Q // 2
        self.H = H
        half = fourier.sample_angles(Q)[:H + 1]
        self.n_samples = 2 * (H + 1)
        self.angles = np.concatenate([half, -half])
        # Cyclic neighbours: row j < H is tau_j, row H+1+j the mirror tau_{Q-j}. A duplicate row
        # (j = 0 or H mirrored) takes its twin's neighbours, so everything on it stays its twin's.
        def row(j):
            j %= Q
            return j if j <= H else H + 1 + (Q - j)
        self.nxt = [row(j + 1) for j in range(H + 1)] + [row(Q - j + 1) if 0 < j < H else row(j + 1)
                                                          for j in range(H + 1)]
        self.prv = [row(j - 1) for j in range(H + 1)] + [row(Q - j - 1) if 0 < j < H else row(j - 1)
                                                          for j in range(H + 1)]
        self._slots = _cos_sin_slots(2 * R + 1)
        cos_e, sin_e = self._half_rows(np.arange(R + 1)), self._half_rows(np.arange(1, R + 1))[1]
        self._Ec, self._Es = ca.DM(cos_e[0]), ca.DM(sin_e)
        self._Ac, self._As = self._half_analysis(R)
        self._A2c, self._A2s = self._half_analysis(2 * R)
        c2, s2 = _cos_sin_slots(4 * R + 1)
        self.weight_slots = np.array(c2 + s2)
        c1, s1 = self._slots
        self._order = np.argsort(np.array(c1 + s1), kind="stable")   # [cos; sin] rows -> natural

    def _half_rows(self, orders):
        """(cos, sin) of orders * tau_j for j = 0..Q/2, sin exactly 0 at j = 0 and Q/2."""
        arg = np.outer(fourier.sample_angles(self.Q)[:self.H + 1], np.asarray(orders, dtype=float))
        c, s = np.cos(arg), np.sin(arg)
        s[[0, self.H]] = 0.0
        return c, s

    def _half_analysis(self, R):
        """The cosine and sine rows of the analysis matrix with R harmonics on j = 0..Q/2, acting
        on v_j + v_{Q-j} and v_j - v_{Q-j}: the duplicated j = 0, Q/2 weighed by one half."""
        c, s = self._half_rows(np.arange(R + 1))[0], self._half_rows(np.arange(1, R + 1))[1]
        Ac = c.T * (2.0 / self.Q)
        Ac[0] = 1.0 / self.Q
        Ac[:, [0, self.H]] *= 0.5
        return ca.DM(Ac), ca.DM(s.T * (2.0 / self.Q))

    def trig_rows(self, orders):
        c, s = self._half_rows(orders)
        return np.vstack([c, c]), np.vstack([s, -s])

    def _fold(self, V):
        """(v_j + v_{Q-j}, v_j - v_{Q-j}) for j = 0..Q/2 of the rows of V (the j = 0, Q/2 copies
        give 2 v and exactly 0)."""
        top, bottom = V[:self.H + 1, :], V[self.H + 1:, :]
        return top + bottom, top - bottom

    def synthesis(self, X):
        cos, sin = self._slots
        e, o = ca.mtimes(self._Ec, X[cos, :]), ca.mtimes(self._Es, X[sin, :])
        return ca.vertcat(e + o, e - o)

    def analysis(self, V):
        u, d = self._fold(V)
        G = ca.vertcat(ca.mtimes(self._Ac, u), ca.mtimes(self._As, d))
        return G[self._order.tolist(), :]

    def weights(self, V):
        u, d = self._fold(V)
        return ca.vertcat(ca.mtimes(self._A2c, u), ca.mtimes(self._A2s, d))
