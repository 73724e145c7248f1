"""Real Fourier basis on one period, the building blocks of alternating frequency/time.

A signal with R harmonics of the fundamental w0 is stored as 2R+1 coefficients
    [a0, a1, b1, a2, b2, ..., aR, bR],   x(tau) = a0 + sum_k a_k cos(k tau) + b_k sin(k tau),
with tau = w0 t in [0, 2 pi). Samples are taken at tau_j = 2 pi j / Q, j = 0..Q-1.
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ConfigError


def n_coefficients(R: int) -> int:
    return 2 * R + 1


def check_sizes(R: int, Q: int, field_R="hbm.harmonics", field_Q="hbm.time_points"):
    if not isinstance(R, (int, np.integer)) or isinstance(R, bool) or R < 1:
        raise ConfigError(field_R, R, "an integer >= 1")
    if not isinstance(Q, (int, np.integer)) or isinstance(Q, bool) or Q < 2 * R + 1:
        raise ConfigError(field_Q, Q, f"an integer >= 2R+1 = {2 * R + 1}")


def sample_angles(Q: int) -> np.ndarray:
    return 2 * np.pi * np.arange(Q) / Q


def basis_rows(R: int, tau) -> np.ndarray:
    """E (len(tau) x 2R+1) with x(tau) = E @ coefficients, at any angles tau."""
    tau = np.asarray(tau, dtype=float)
    cols = [np.ones_like(tau)]
    for k in range(1, R + 1):
        cols += [np.cos(k * tau), np.sin(k * tau)]
    return np.stack(cols, axis=1)


def synthesis_matrix(R: int, Q: int) -> np.ndarray:
    """E (Q x 2R+1): samples = E @ coefficients (the inverse DFT)."""
    return basis_rows(R, sample_angles(Q))


def analysis_matrix(R: int, Q: int) -> np.ndarray:
    """A (2R+1 x Q): coefficients = A @ samples; exact for trigonometric polynomials of degree < Q/2."""
    E = synthesis_matrix(R, Q)
    A = E.T * (2.0 / Q)
    A[0] = 1.0 / Q
    return A


def derivative_matrix(R: int) -> np.ndarray:
    """D (2R+1 x 2R+1): coefficients of d/dtau; exact."""
    D = np.zeros((2 * R + 1, 2 * R + 1))
    for k in range(1, R + 1):
        c, s = 2 * k - 1, 2 * k
        D[c, s] = k      # d/dtau (b_k sin) = k b_k cos
        D[s, c] = -k     # d/dtau (a_k cos) = -k a_k sin
    return D


def harmonic_orders(R: int) -> np.ndarray:
    """k of each coefficient slot (0 for the mean)."""
    return np.concatenate([[0], np.repeat(np.arange(1, R + 1), 2)])


def amplitudes(coeffs: np.ndarray) -> np.ndarray:
    """A_k = sqrt(a_k^2 + b_k^2), k = 1..R, for coefficient vectors along the last axis."""
    c = np.asarray(coeffs, dtype=float)
    return np.hypot(c[..., 1::2], c[..., 2::2])


def coefficients_from_samples(samples: np.ndarray, R: int) -> np.ndarray:
    """Least-squares-exact real Fourier coefficients (2R+1) of equally spaced samples over one period."""
    x = np.asarray(samples, dtype=float)
    Q = x.shape[-1]
    if Q < 2 * R + 1:
        raise ValueError(f"{Q} samples cannot resolve {R} harmonics")
    F = np.fft.rfft(x, axis=-1) / Q
    out = np.zeros(x.shape[:-1] + (2 * R + 1,))
    out[..., 0] = F[..., 0].real
    out[..., 1::2] = 2 * F[..., 1:R + 1].real
    out[..., 2::2] = -2 * F[..., 1:R + 1].imag
    return out


def evaluate(coeffs: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """x(tau) for coefficient vectors along the last axis (any tau, not only the sample grid)."""
    c = np.asarray(coeffs, dtype=float)
    R = (c.shape[-1] - 1) // 2
    tau = np.asarray(tau, dtype=float)
    k = np.arange(1, R + 1)[:, None]
    return c[..., :1] + c[..., 1::2] @ np.cos(k * tau) + c[..., 2::2] @ np.sin(k * tau)


def product_operator(R: int) -> np.ndarray:
    """T (nc*nc x 4R+1) with vec(A diag(w) E) = T @ (coefficients of w up to order 2R).

    A diag(w) E is the matrix of "multiply by w, then truncate to R harmonics". Because
    cos(a t) cos(b t) = [cos((a-b) t) + cos((a+b) t)] / 2 (and likewise for the other products) holds
    sample by sample, the identity is exact for the discrete transforms: the AFT Jacobian needs only
    the 4R+1 discrete Fourier coefficients of w instead of a Q-point triple product.
    Coefficients of w use the layout of :func:`analysis_matrix` with 2R harmonics; vec is row-major.
    """
    nc, nw = 2 * R + 1, 4 * R + 1

    def slot(k, kind):  # coefficient index of cos(k t) (kind 0) or sin(k t) (kind 1) in w
        return 0 if k == 0 else 2 * k - 1 + kind

    T = np.zeros((nc, nc, nw))

    def basis(i):  # (order, kind) of basis slot i: kind 0 = 1 or cos, 1 = sin
        return (0, 0) if i == 0 else ((i + 1) // 2, 0 if i % 2 == 1 else 1)

    for a in range(nc):
        ka, sa = basis(a)
        for b in range(nc):
            kb, sb = basis(b)
            # row a of A extracts: mean (a = 0) or 2*<., cos/sin(ka t)>; column b of E is cos/sin(kb t).
            # Entry = mean over samples of w(t) * phi_b(t) * psi_a(t) * (1 if a == 0 else 2).
            fac = 1.0 if a == 0 else 2.0
            # phi_b * psi_a as a sum of single harmonics c * cos/sin(k t):
            terms = []
            if ka == 0 and kb == 0:
                terms = [(0, 0, 1.0)]
            elif ka == 0:
                terms = [(kb, sb, 1.0)]
            elif kb == 0:
                terms = [(ka, sa, 1.0)]
            else:
                d, s_ = ka - kb, ka + kb
                if sa == 0 and sb == 0:      # cos a cos b
                    terms = [(abs(d), 0, 0.5), (s_, 0, 0.5)]
                elif sa == 1 and sb == 1:    # sin a sin b
                    terms = [(abs(d), 0, 0.5), (s_, 0, -0.5)]
                elif sa == 1 and sb == 0:    # sin a cos b
                    terms = [(abs(d), 1, 0.5 * np.sign(d)), (s_, 1, 0.5)]
                else:                        # cos a sin b = sin b cos a
                    terms = [(abs(d), 1, -0.5 * np.sign(d)), (s_, 1, 0.5)]
            for k, kind, c in terms:
                if c == 0 or (k == 0 and kind == 1):
                    continue
                # mean of w(t) * cos(k t) = w_cos_k / 2 (k > 0) or w_0 (k = 0); same for sin.
                weight = 1.0 if k == 0 else 0.5
                T[a, b, slot(k, kind)] += fac * c * weight
    return T.reshape(nc * nc, nw)


def product_operator_triplets(R: int, order: str = "C"):
    """The nonzeros of :func:`product_operator`, for a sparse constant.

    T is ~97 % zeros at R = 15 (1,831 of 58,621 entries): a sparse product sums the same
    nonzero terms in the same order as the dense one, so it gives the same doubles.

    Parameters
    ----------
    R : int
        Number of harmonics.
    order : {"C", "F"}
        "C" numbers the rows by the row-major vec of A diag(w) E (as :func:`product_operator`
        does); "F" by its column-major vec, so that a column-major reshape of T w is the block.

    Returns
    -------
    rows, cols, values : numpy.ndarray
        The nonzero entries, listed row by row of the chosen numbering.
    shape : tuple
        (nc * nc, 4R + 1), nc = 2R + 1.
    """
    if order not in ("C", "F"):
        raise ValueError(f"order must be 'C' or 'F', not {order!r}")
    nc = 2 * R + 1
    T = product_operator(R)
    if order == "F":      # row a*nc + b of T holds block entry (a, b); put it at b*nc + a
        T = T.reshape(nc, nc, -1).transpose(1, 0, 2).reshape(nc * nc, -1)
    rows, cols = np.nonzero(T)
    return rows, cols, T[rows, cols], T.shape


def shift_matrix(R: int, h: float) -> np.ndarray:
    """S (2R+1 x 2R+1) with S @ coefficients of x(tau) = coefficients of x(tau + h); exact."""
    S = np.zeros((2 * R + 1, 2 * R + 1))
    S[0, 0] = 1.0
    for k in range(1, R + 1):
        c, s = np.cos(k * h), np.sin(k * h)
        i, j = 2 * k - 1, 2 * k
        S[i, i], S[i, j], S[j, i], S[j, j] = c, s, -s, c
    return S
