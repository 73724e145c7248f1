"""The AFT's sample grid and its three Q-point products, plain or folded by the grid's symmetry.

The harmonic balance samples its coefficients at tau_j = 2 pi j / Q (synthesis E x), takes the
coefficients of kappa g back (analysis A v) and the 4R+1 coefficients of the Jacobian weights
(A_2R w). CasADi's interpreter spends about 0.6 ns per multiply-add on those dense products, most
of an iterate at R = 15, Q = 256.

For even Q the grid is symmetric under tau -> -tau: cos(k tau) is even, sin(k tau) odd. Folding
once (the first step of a real FFT), the mean and cosine coefficients give e on j = 0..Q/2, the
sine ones o, and the samples are e + o at tau_j and e - o at -tau_j; in the analysis the cosine
rows act on v(tau_j) + v(-tau_j), the sine rows on the difference. For Q divisible by 4 a second
fold uses tau -> pi - tau, under which cos(k tau) and sin(k tau) are even or odd with the parity
of k: four classes (cosines of even and of odd k, sines of odd and of even k) on j = 0..Q/4, and
each real sample is one of the four images tau, pi - tau, -tau, pi + tau of a base angle, with
the sign of its class. Each fold halves the multiply-adds and adds a few small MX nodes (slices,
additions, a concatenation), so it pays only on large products: ``fold_levels`` chooses.

The constant factors are dense (CasADi runs a dense product with its dense kernel, about twice as
fast per multiply-add as its sparse loop, so a block-sparse or zero-padded fold matrix would lose
what the fold saves). The samples are kept in the folded order, the images one after the other,
2^levels (Q / 2^levels + 1) rows: the base angles at both ends of the range (0 and pi, or 0 and
pi/2) give two images of the same sample, with bit-identical values (the trigonometric constants
are exactly 0 where the true value is, so the mirror symmetry is exact), and the analysis weighs
each copy by one half. Every pointwise operation of the AFT (clearance, slope, crossing gaps)
runs on these rows unchanged; the neighbours of the crossing correction follow the cyclic order
of the real grid.

The sums run in another order than the plain products, so results differ in the last bits.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gearhbm import fourier

# Multiply-adds of the plain synthesis (2R+1) Q from which a second fold pays (measured per
# iterate: R = 15, Q = 256 and R = 3, Q = 512 faster; R = 3, Q = 128 no faster, R = 5, Q = 64 slower).
SECOND_FOLD_MIN_WORK = 2048


def fold_levels(R: int, Q: int) -> int:
    """How many times the grid of R harmonics on Q samples is folded.

    Parameters
    ----------
    R, Q : int
        Harmonics and AFT samples per period.

    Returns
    -------
    int
        0 for odd Q, 2 when Q is divisible by 4 and (2R+1) Q >= ``SECOND_FOLD_MIN_WORK``, else 1.
    """
    if Q % 2:
        return 0
    if Q % 4 == 0 and (2 * R + 1) * Q >= SECOND_FOLD_MIN_WORK:
        return 2
    return 1


def sample_grid(R: int, Q: int, fold: bool = True):
    """The sample grid of an HB with R harmonics on Q samples.

    Parameters
    ----------
    R, Q : int
        Harmonics and AFT samples per period.
    fold : bool
        False: the plain grid whatever Q.

    Returns
    -------
    PlainGrid or FoldedGrid
        Folded ``fold_levels(R, Q)`` times when that is at least one (and ``fold``).
    """
    levels = fold_levels(R, Q) if fold else 0
    return FoldedGrid(R, Q, levels) if levels else PlainGrid(R, Q)


class PlainGrid:
    """The Q samples in order, with the full dense products (odd Q; the reference for tests).

    Attributes
    ----------
    n_samples : int
        Rows of every sample matrix (Q).
    sample_index : numpy.ndarray
        The real sample j (tau_j = 2 pi j / Q) of each row.
    nxt, prv : list of int
        Row of the next and of the previous sample on the cyclic grid.
    weight_slots : numpy.ndarray
        The natural coefficient slot ([a0, a1, b1, ...] with 2R harmonics) of each row of
        :meth:`weights` (here the identity).
    """

    levels = 0

    def __init__(self, R: int, Q: int):
        self.R, self.Q = int(R), int(Q)
        self.n_samples = self.Q
        self.sample_index = np.arange(self.Q)
        self.nxt = list(range(1, self.Q)) + [0]
        self.prv = [self.Q - 1] + list(range(self.Q - 1))
        self.weight_slots = np.arange(4 * self.R + 1)
        self._E = ca.DM(fourier.synthesis_matrix(self.R, self.Q))
        self._A = ca.DM(fourier.analysis_matrix(self.R, self.Q))
        self._A2 = ca.DM(fourier.analysis_matrix(2 * self.R, self.Q))

    def trig_rows(self, orders):
        """(cos, sin) of orders * tau at every row, each n_samples x len(orders)."""
        arg = np.outer(fourier.sample_angles(self.Q), np.asarray(orders, dtype=float))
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


# Images of a base angle t, and the sign each class of harmonics takes there. One fold: t, -t;
# classes cos, sin. Two folds: t, pi - t, -t, pi + t; classes cos of even k, cos of odd k, sin
# of odd k, sin of even k.
IMAGE_SIGNS = {1: ((1, 1), (1, -1)),
               2: ((1, 1, 1, 1), (1, -1, 1, -1), (1, 1, -1, -1), (1, -1, -1, 1))}


def _classes(levels: int, R: int):
    """[(orders, is_sine)] of each class of harmonics 0..R (sines from 1), and their slots."""
    k = np.arange(R + 1)
    if levels == 1:
        parts = [(k, False), (k[1:], True)]
    else:
        parts = [(k[k % 2 == 0], False), (k[k % 2 == 1], False),
                 (k[(k % 2 == 1)], True), (k[(k % 2 == 0) & (k > 0)], True)]
    slots = [[int(2 * o) if sine else (0 if o == 0 else int(2 * o - 1)) for o in orders]
             for orders, sine in parts]
    return parts, slots


class FoldedGrid(PlainGrid):
    """The grid folded once (even Q: tau -> -tau) or twice (Q divisible by 4: also pi - tau)."""

    def __init__(self, R: int, Q: int, levels: int = 1):
        R, Q, levels = int(R), int(Q), int(levels)
        if levels not in IMAGE_SIGNS or Q % (2 ** levels):
            raise ValueError(f"cannot fold {Q} samples {levels} times")
        self.R, self.Q, self.levels = R, Q, levels
        self.nb = Q // 2 ** levels + 1                  # base angles t_j, j = 0..Q / 2^levels
        j = np.arange(self.nb)
        images = [j, (Q - j) % Q] if levels == 1 else [j, Q // 2 - j, (Q - j) % Q, Q // 2 + j]
        self.sample_index = np.concatenate(images)
        self.n_samples = len(self.sample_index)
        first = {}
        for r, s in enumerate(self.sample_index):
            first.setdefault(int(s), r)
        # A duplicate row takes its twin's neighbours, so everything on it stays its twin's.
        self.nxt = [first[(int(s) + 1) % Q] for s in self.sample_index]
        self.prv = [first[(int(s) - 1) % Q] for s in self.sample_index]
        parts, slots = _classes(levels, R)
        self._slots = slots
        self._E = [ca.DM(self._base(orders, sine)) for orders, sine in parts]
        self._A = self._base_analysis(R)
        self._A2 = self._base_analysis(2 * R)
        self.weight_slots = np.array(sum(_classes(levels, 2 * R)[1], []))
        self._order = np.argsort(np.array(sum(slots, [])), kind="stable").tolist()

    def _base(self, orders, sine: bool) -> np.ndarray:
        """cos or sin of orders * t_j at the base angles (nb x len(orders)), exactly 0 where the
        true value is, so that the images of a base angle hold exactly mirrored values."""
        orders = np.asarray(orders, dtype=np.int64)
        arg = np.outer(fourier.sample_angles(self.Q)[:self.nb], orders.astype(float))
        m = np.outer(np.arange(self.nb), orders) % self.Q          # k j mod Q
        if sine:
            out = np.sin(arg)
            out[(2 * m) % self.Q == 0] = 0.0
        else:
            out = np.cos(arg)
            out[(4 * m == self.Q) | (4 * m == 3 * self.Q)] = 0.0
        return out

    def _base_analysis(self, R):
        """The analysis rows of each class (R harmonics) on the base angles, acting on the folded
        sums of the images: both ends of the base range are two copies, weighed by one half."""
        mats = []
        for orders, sine in _classes(self.levels, R)[0]:
            M = self._base(orders, sine).T * (2.0 / self.Q)
            M[np.asarray(orders) == 0] = 1.0 / self.Q
            M[:, [0, self.nb - 1]] *= 0.5
            mats.append(ca.DM(M))
        return mats

    def trig_rows(self, orders):
        orders = np.asarray(orders, dtype=np.int64)
        c, s = self._base(orders, False), self._base(orders, True)
        signs = IMAGE_SIGNS[self.levels]
        if self.levels == 1:
            sc, ss = [signs[0]] * len(orders), [signs[1]] * len(orders)
        else:       # the class of each order by its parity
            sc = [signs[0] if o % 2 == 0 else signs[1] for o in orders]
            ss = [signs[2] if o % 2 == 1 else signs[3] for o in orders]
        cos = np.vstack([c * np.array([g[i] for g in sc]) for i in range(2 ** self.levels)])
        sin = np.vstack([s * np.array([g[i] for g in ss]) for i in range(2 ** self.levels)])
        return cos + 0.0, sin + 0.0         # + 0.0: no negative zeros

    def _images(self, V):
        n = self.nb
        return [V[i * n:(i + 1) * n, :] for i in range(2 ** self.levels)]

    def _fold(self, V):
        """The signed sums over the images of each class (nb rows each)."""
        if self.levels == 1:
            top, bottom = self._images(V)
            return [top + bottom, top - bottom]
        t, pt, nt, ppt = self._images(V)          # t, pi - t, -t, pi + t
        a1, a2, b1, b2 = t + nt, pt + ppt, t - nt, pt - ppt
        return [a1 + a2, a1 - a2, b1 + b2, b1 - b2]

    def synthesis(self, X):
        y = [ca.mtimes(M, X[sl, :]) for M, sl in zip(self._E, self._slots)]
        if self.levels == 1:
            return ca.vertcat(y[0] + y[1], y[0] - y[1])
        ce, co, so, se = y
        m1, m2, m3, m4 = ce + so, co + se, ce - so, co - se
        return ca.vertcat(m1 + m2, m1 - m2, m3 + m4, m3 - m4)

    def analysis(self, V):
        G = ca.vertcat(*[ca.mtimes(M, y) for M, y in zip(self._A, self._fold(V))])
        return G[self._order, :]

    def weights(self, V):
        return ca.vertcat(*[ca.mtimes(M, y) for M, y in zip(self._A2, self._fold(V))])
