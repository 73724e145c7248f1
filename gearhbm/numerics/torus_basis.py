"""The truncated multi-frequency Fourier basis and its torus grid (pure NumPy).

A quasi-periodic motion with d base frequencies omega = Lambda * (r_1, ..., r_d) is written

    z(t) = c_0 + sum_k [a_k cos(k . theta) + b_k sin(k . theta)],   theta_j = r_j Lambda t,

over the integer vectors k of the *half set*: k != 0 whose first non-zero entry is positive (k and
-k give the same pair of functions). Two truncation rules are offered:

* ``"box"``:  |k_j| <= R_j for every base j (the rule of the issue, R per base);
* ``"diamond"``: sum_j |k_j| / R_j <= 1 (the |k|_1 <= R rule scaled per base; fewer terms for the
  same highest order, which is what most multi-HB papers use).

The torus grid has Q_j equally spaced angles per base. With Q_j >= 2 R_j + 1 the sampled basis is
orthogonal on the grid, so the analysis matrix is the scaled transpose of the synthesis matrix and
the projection is exact for every function of the basis (the nonlinear force, which is not in the
basis, aliases: convergence in Q_j shows how much).

Period-one harmonic balance is the case d = 1 (k = 1..R).
"""
from __future__ import annotations

import itertools

import numpy as np

from gearhbm.errors import ArgumentError

TRUNCATIONS = ("box", "diamond")


def _positive_ints(name, values, minimum) -> tuple:
    """One integer >= minimum per base: an int or a sequence of ints (no floats, no bools)."""
    seq = values if isinstance(values, (list, tuple, np.ndarray)) else [values]
    ok = len(seq) > 0 and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= minimum
                              for v in seq)
    if not ok:
        raise ArgumentError(name, values, f"integers >= {minimum}, one per base frequency")
    return tuple(int(v) for v in seq)


class TorusBasis:
    """The half set of frequency vectors, the coefficient layout and the torus-grid operators.

    Parameters
    ----------
    harmonics : R_j per base frequency (d = its length, 1 <= d <= 3).
    time_points : Q_j per base (each >= 2 R_j + 1).
    truncation : "box" or "diamond" (see the module docstring).

    Attributes
    ----------
    orders : (H, d) integer array, the vectors k of the half set in a fixed order (lowest total
        order first).
    n_coefficients : 1 + 2 H per coordinate, laid out [c_0, a_1, b_1, a_2, b_2, ...].
    """

    def __init__(self, harmonics, time_points, truncation: str = "box"):
        R = _positive_ints("harmonics", harmonics, 1)
        Q = _positive_ints("time_points", time_points, 3)
        if not 1 <= len(R) <= 3:
            raise ArgumentError("harmonics", harmonics, "1 to 3 integers (one per base frequency)")
        if len(Q) != len(R):
            raise ArgumentError("time_points", time_points, f"{len(R)} integers (one per base frequency, as harmonics)")
        for j, (r, q) in enumerate(zip(R, Q)):
            if q < 2 * r + 1:
                raise ArgumentError("time_points", time_points,
                                    f">= 2 R_j + 1 per base (base {j + 1}: >= {2 * r + 1} for R = {r})")
        if truncation not in TRUNCATIONS:
            raise ArgumentError("truncation", truncation, f"one of {TRUNCATIONS}")
        self.R, self.Q, self.truncation = R, Q, truncation
        self.d = len(R)
        self.orders = self._half_set()
        self.n_harmonics = len(self.orders)
        self.n_coefficients = 1 + 2 * self.n_harmonics
        self.n_points = int(np.prod(Q))

    def _half_set(self) -> np.ndarray:
        ranges = [range(-r, r + 1) for r in self.R]
        keep = []
        for k in itertools.product(*ranges):
            nz = [v for v in k if v != 0]
            if not nz or nz[0] < 0:
                continue
            if self.truncation == "diamond" and sum(abs(v) / r for v, r in zip(k, self.R)) > 1 + 1e-12:
                continue
            keep.append(k)
        keep.sort(key=lambda k: (sum(abs(v) for v in k), [-v for v in k]))
        return np.array(keep, dtype=int).reshape(-1, self.d)

    # --- grid and operators -----------------------------------------------------------------------
    def angles(self) -> np.ndarray:
        """(N, d) torus grid angles, base 1 varying slowest."""
        axes = [2 * np.pi * np.arange(q) / q for q in self.Q]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def synthesis_matrix(self, angles: np.ndarray | None = None) -> np.ndarray:
        """E (N x n_coefficients): samples = E @ coefficients, at `angles` (default: the grid)."""
        th = self.angles() if angles is None else np.atleast_2d(angles)
        # exp(i k.theta) as a product over bases of exp(i k_j theta_j): 2R_j + 1 exponentials per
        # base and sample instead of one cos and one sin per vector k (10x faster on long records).
        phase = np.ones((th.shape[0], self.n_harmonics), dtype=complex)
        for j, r in enumerate(self.R):
            powers = np.exp(1j * np.outer(th[:, j], np.arange(-r, r + 1)))    # N x (2R_j + 1)
            phase *= powers[:, self.orders[:, j] + r]
        E = np.empty((th.shape[0], self.n_coefficients))
        E[:, 0] = 1.0
        E[:, 1::2] = phase.real
        E[:, 2::2] = phase.imag
        return E

    def evaluate(self, coefficients: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """z (L x N) of coefficient rows (L x n_coefficients) at base angles (N x d).

        The same numbers as ``coefficients @ synthesis_matrix(angles).T`` (to round-off), several
        times faster on long records: a_k cos + b_k sin = Re((a_k - i b_k) exp(i k . theta)), and the
        sum over k factors base by base, so each base costs one product with its 2 R_j + 1 powers of
        exp(i theta_j) (from one exponential per sample) instead of a product per vector k.
        """
        c = np.atleast_2d(np.asarray(coefficients, dtype=float))
        th = np.atleast_2d(np.asarray(angles, dtype=float))
        sizes = tuple(2 * r + 1 for r in self.R)
        G = np.zeros((c.shape[0],) + sizes, dtype=complex)          # coefficient of each vector k
        G[(slice(None),) + tuple(self.orders[:, j] + r for j, r in enumerate(self.R))] = \
            c[:, 1::2] - 1j * c[:, 2::2]
        X = None
        for j in reversed(range(self.d)):        # contract the last base first: L x ... x N
            Pj = _powers(th[:, j], self.R[j])                         # N x (2 R_j + 1)
            X = np.tensordot(G, Pj, axes=([-1], [1])) if X is None else np.einsum("...an,na->...n", X, Pj)
        return c[:, :1] + X.real

    def analysis_matrix(self) -> np.ndarray:
        """A with A @ E = I on the grid: the exact projection onto the basis (orthogonal grid)."""
        E = self.synthesis_matrix()
        w = np.full(self.n_coefficients, 2.0 / self.n_points)
        w[0] = 1.0 / self.n_points
        return w[:, None] * E.T

    def frequencies(self, rates) -> np.ndarray:
        """omega_k / Lambda = k . r for each k of the half set (rates r_j of the bases)."""
        return self.orders @ np.asarray(rates, dtype=float)

    def coefficient_frequencies(self, rates) -> np.ndarray:
        """omega / Lambda per coefficient slot: 0 for c_0, then each k twice (cos, sin)."""
        w = self.frequencies(rates)
        return np.concatenate([[0.0], np.repeat(w, 2)])

    def derivative_matrix(self, rates) -> np.ndarray:
        """D with d/dt = Lambda * D on coefficients: (a, b) -> (w b, -w a) per pair."""
        w = self.frequencies(rates)
        D = np.zeros((self.n_coefficients, self.n_coefficients))
        for i, wk in enumerate(w):
            c, s = 1 + 2 * i, 2 + 2 * i
            D[c, s] = wk
            D[s, c] = -wk
        return D

    def index_of(self, k) -> int:
        """Position of vector k (or -k) in the half set; raises KeyError when truncated away."""
        k = tuple(int(v) for v in k)
        for sign in (1, -1):
            kk = np.array([sign * v for v in k])
            hit = np.flatnonzero(np.all(self.orders == kk, axis=1))
            if hit.size:
                return int(hit[0])
        raise KeyError(k)

    def amplitudes(self, coefficients: np.ndarray) -> np.ndarray:
        """|c_k| = sqrt(a_k^2 + b_k^2) per vector k (last axis: the coefficient slots)."""
        c = np.asarray(coefficients, dtype=float)
        return np.hypot(c[..., 1::2], c[..., 2::2])

    def smallest_frequency(self, rates) -> float:
        """min |k . r| over the half set: near 0 means the bases are (nearly) commensurate."""
        return float(np.min(np.abs(self.frequencies(rates))))

    # --- the Jacobian's product operator ----------------------------------------------------------
    def product_operator(self):
        """(Phi, T, shape) with  A diag(w) E = reshape(T @ (Phi @ w), nc, nc)  (column-major) exactly.

        A diag(w) E, the Jacobian block of a pointwise nonlinearity with slope w on the grid, is a
        matrix of grid sums of w times products of two basis functions; each product is half the
        sum or difference of the functions of k_a + k_b and k_a - k_b. So the whole matrix is a
        fixed sparse map T of the grid sums Phi @ w of w against [1, cos(m.theta), sin(m.theta)] for
        the vectors m = k_a +- k_b: 4 terms per entry instead of a dense N-point triple product.
        Returns Phi (n_m x N) and T as (rows, cols, values, n_rows, n_cols) triplets, merged and
        in compressed-column order.
        """
        d, nc, H = self.d, self.n_coefficients, self.n_harmonics
        ks = np.vstack([np.zeros((1, d), int), np.repeat(self.orders, 2, axis=0)])      # slot -> k
        kind = np.array([0] + [0, 1] * H)                                                 # 0 cos, 1 sin
        a, b = np.meshgrid(np.arange(nc), np.arange(nc), indexing="ij")
        a, b = a.ravel(), b.ravel()
        ka, kb, ta, tb = ks[a], ks[b], kind[a], kind[b]
        # (vector, kind, sign) of the two terms of each product, before canonicalisation.
        plus, minus = ka + kb, ka - kb
        ss, cs, sc = (ta == 1) & (tb == 1), (ta == 0) & (tb == 1), (ta == 1) & (tb == 0)
        # cc = (c- + c+)/2, ss = (c- - c+)/2, cs = (s+ - s-)/2, sc = (s+ + s-)/2 (- : k_a - k_b).
        terms = ((minus, cs | sc, np.where(cs, -0.5, 0.5)), (plus, cs | sc, np.where(ss, -0.5, 0.5)))
        # Canonical m: the first non-zero entry positive; sin(-m) = -sin(m), cos(-m) = cos(m).
        table: dict = {}
        rows, cols, vals = [], [], []
        weights = np.full(nc, 2.0 / self.n_points)
        weights[0] = 1.0 / self.n_points                         # the analysis weights of A
        for vec, is_sin, sign in terms:
            first = vec[np.arange(len(vec)), np.argmax(vec != 0, axis=1)]
            flip = first < 0
            canon = np.where(flip[:, None], -vec, vec)
            sgn = np.where(is_sin & flip, -sign, sign)
            keep = ~((first == 0) & is_sin)                       # sin(0) = 0 contributes nothing
            for i in np.flatnonzero(keep):
                col = table.setdefault((tuple(canon[i]), bool(is_sin[i])), len(table))
                rows.append(a[i] + nc * b[i])                     # column-major position of (a, b)
                cols.append(col)
                vals.append(sgn[i] * weights[a[i]])
        rows, cols, vals = np.array(rows), np.array(cols), np.array(vals)
        n_rows = nc * nc
        # Column-major keys: the triplets come out merged and in compressed-column order.
        key, inverse = np.unique(cols * n_rows + rows, return_inverse=True)
        vals = np.bincount(inverse, weights=vals)                 # merge repeated (entry, m) pairs
        rows, cols = key % n_rows, key // n_rows
        th = self.angles()
        Phi = np.empty((len(table), self.n_points))
        for key, col in table.items():
            m, is_sin = np.array(key[0]), key[1]
            Phi[col] = np.sin(th @ m) if is_sin else np.cos(th @ m)
        return Phi, (rows, cols, vals, n_rows, len(table))


def _powers(theta: np.ndarray, r: int) -> np.ndarray:
    """exp(i m theta) for m = -r..r (N x (2r + 1)): one exponential, then products and conjugates."""
    u = np.exp(1j * theta)
    P = np.empty((theta.size, 2 * r + 1), dtype=complex)
    P[:, r] = 1.0
    for m in range(1, r + 1):
        P[:, r + m] = P[:, r + m - 1] * u
    P[:, :r] = np.conj(P[:, :r:-1])
    return P
