"""Period-m coefficient vectors: basis changes (embed, restrict) and response quantities.

A period-m solution is stored on the fundamental w0 = Lambda / (q m): coefficient k sits at
frequency k Lambda / (q m). The harmonics of the excitation period T = 2 pi q / Lambda are the
orders k = m, 2m, ...; the others are the subharmonics. The rms sums every order with
0 < k Lambda / (q m) <= rms_harmonics Lambda / q (orders 1 .. rms_harmonics * m), as the NI
reference does (for a train with n_l != 1 or q > 1: at each mesh's orders, ``mesh_order_rms``). Pure NumPy: figures and tables use these without the solvers.
"""
from __future__ import annotations

import numpy as np

from gearhbm import fourier
from gearhbm.errors import ArgumentError
from gearhbm.results.records import mesh_order_rms


def _check_factor(factor) -> int:
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ArgumentError("factor", factor, "an integer >= 1 (ratio of period multiples)")
    return int(factor)


def _blocks(x, n_mesh: int) -> np.ndarray:
    c = np.asarray(x, dtype=float)
    if c.ndim == 1:
        if c.size % n_mesh or (c.size // n_mesh) % 2 == 0:
            raise ArgumentError("x", c.size, f"n_mesh ({n_mesh}) blocks of 2R+1 coefficients")
        c = c.reshape(n_mesh, -1)
    return c


def order_slots(R: int, k: int) -> tuple[int, int]:
    """Indices (cos, sin) of order k >= 1 in a block of 2R+1 coefficients."""
    return 2 * k - 1, 2 * k


def resize(x, n_mesh: int, harmonics: int) -> np.ndarray:
    """The same signal with R = harmonics: truncated, or padded with zeros."""
    c = _blocks(x, n_mesh)
    out = np.zeros((n_mesh, 2 * harmonics + 1))
    n = min(c.shape[1], out.shape[1])
    out[:, :n] = c[:, :n]
    return out.ravel()


def embed(x, n_mesh: int, factor: int, harmonics: int | None = None) -> np.ndarray:
    """Coefficients of a period-m solution on the period-(factor m) basis (order k -> factor k).

    harmonics : R of the result (default factor * R); orders beyond it are dropped.
    """
    f = _check_factor(factor)
    c = _blocks(x, n_mesh)
    R1 = (c.shape[1] - 1) // 2
    R2 = f * R1 if harmonics is None else int(harmonics)
    out = np.zeros((n_mesh, 2 * R2 + 1))
    out[:, 0] = c[:, 0]
    for k in range(1, min(R1, R2 // f) + 1):
        out[:, 2 * f * k - 1: 2 * f * k + 1] = c[:, 2 * k - 1: 2 * k + 1]
    return out.ravel()


def restrict(x, n_mesh: int, factor: int, harmonics: int | None = None) -> np.ndarray:
    """Inverse of :func:`embed`: keep the orders that are multiples of factor (k f -> k).

    The other orders (the subharmonics) are dropped; see :func:`subharmonic_norm` for how
    large they were.
    """
    f = _check_factor(factor)
    c = _blocks(x, n_mesh)
    R2 = (c.shape[1] - 1) // 2
    R1 = R2 // f if harmonics is None else int(harmonics)
    out = np.zeros((n_mesh, 2 * R1 + 1))
    out[:, 0] = c[:, 0]
    for k in range(1, min(R1, R2 // f) + 1):
        out[:, 2 * k - 1: 2 * k + 1] = c[:, 2 * f * k - 1: 2 * f * k + 1]
    return out.ravel()


def subharmonic_mask(R: int, n_mesh: int, m: int, base: int = 1) -> np.ndarray:
    """Boolean mask of the coefficients whose order is not a multiple of m / base.

    base = 1: every subharmonic of the excitation; base = m / 2: only the orders a period
    doubling from period m / 2 adds (the odd orders for m = 2).
    """
    if m % base:
        raise ArgumentError("base", base, f"a divisor of the period multiple {m}")
    step = m // base
    k = fourier.harmonic_orders(R)
    return np.tile(k % step != 0, n_mesh)


def subharmonic_norm(x, n_mesh: int, m: int) -> float:
    """Largest amplitude of an order that is not a harmonic of the excitation period."""
    c = _blocks(x, n_mesh)
    R = (c.shape[1] - 1) // 2
    a = fourier.amplitudes(c)                      # (L, R), order k at column k - 1
    sub = (np.arange(1, R + 1) % m) != 0
    return float(a[:, sub].max()) if sub.any() else 0.0


# --- response quantities --------------------------------------------------------------------
def amplitudes(x, n_mesh: int) -> np.ndarray:
    """(L, R) amplitude of every order k Lambda / (q m), k = 1..R."""
    return fourier.amplitudes(_blocks(x, n_mesh))


def excitation_amplitudes(x, n_mesh: int, m: int) -> np.ndarray:
    """(L, R // m) amplitudes at the harmonics j Lambda / q of the excitation period."""
    return amplitudes(x, n_mesh)[:, m - 1::m]


def subharmonic_amplitudes(x, n_mesh: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(orders k / m, (L, n) amplitudes) of the orders that are not multiples of m."""
    a = amplitudes(x, n_mesh)
    k = np.arange(1, a.shape[1] + 1)
    sub = k % m != 0
    return k[sub] / m, a[:, sub]


def period_rms(x, n_mesh: int, m: int, rms_harmonics: int = 3, grid=None) -> np.ndarray:
    """(L,) the NI reference's rms: with ``grid`` None (the paper's models), sqrt(sum A_k^2) over
    the orders 1 .. rms_harmonics * m; else at each mesh's orders (:func:`mesh_order_rms`)."""
    return mesh_order_rms(amplitudes(x, n_mesh), grid, rms_harmonics, m)


def mean(x, n_mesh: int) -> np.ndarray:
    return _blocks(x, n_mesh)[:, 0].copy()


def branch_table(branch, rms_harmonics: int = 3, branch_id: int = 0, orders: int | None = None) -> dict:
    """Columns of a period-m branch for a CSV file.

    p{i}_rms is :func:`period_rms` (every order up to rms_harmonics Lambda / q, so it is
    comparable with NI of any period); p{i}_A{k/m} are the amplitudes at k Lambda / (q m)
    (``p1_A0.5`` is the half-harmonic of a period-2 branch); sub_max the largest subharmonic
    amplitude (0 on an embedded period-1 solution).
    """
    m, L, N = branch.period_multiple, branch.n_mesh, len(branch)
    X = np.asarray(branch.x)
    A = fourier.amplitudes(branch.coefficients())                       # (N, L, R)
    nk = A.shape[2] if orders is None else min(orders, A.shape[2])
    cols = {"branch": np.full(N, branch_id), "period": np.full(N, m),
            branch.parameter: np.asarray(branch.param)}
    rms = mesh_order_rms(A, branch.rms_grid, rms_harmonics, m)
    for i in range(L):
        cols[f"p{i + 1}_rms"] = rms[:, i]
    for i in range(L):
        cols[f"p{i + 1}_mean"] = branch.mean()[:, i]
    for i in range(L):
        for k in range(1, nk + 1):
            cols[f"p{i + 1}_A{k / m:g}"] = A[:, i, k - 1]
    cols["sub_max"] = np.array([subharmonic_norm(x, L, m) for x in X])
    cols["stable"] = (np.asarray(branch.stable, dtype=int) if branch.stable is not None
                      else np.full(N, -1))
    cols["mu_abs_max"] = branch.mu_abs_max()
    return cols
