"""Period-m harmonic balance: basis changes, response quantities, and starting from a simulation.

A period-m solution (``HarmonicBalance(..., period_multiple=m)``) is stored on the fundamental
w0 = Lambda / (q m): coefficient k sits at frequency k Lambda / (q m). The harmonics of the
excitation period T = 2 pi q / Lambda are the orders k = m, 2m, ...; the others are the
subharmonics (for m = 2: the odd orders, the half-harmonics of Lambda / q).

A period-m1 solution is also a period-m2 solution for m2 = c m1: its coefficient k becomes
coefficient c k (:func:`embed`); :func:`restrict` is the inverse. The response quantities
follow the NI reference (``integrate.steady_state``): the rms sums every order with
0 < k Lambda / (q m) <= rms_harmonics Lambda / q, i.e. orders 1 .. rms_harmonics * m
(the issue's "rms over the harmonics of Lambda / 2" for m = 2), without the factor 1/2.
"""
from __future__ import annotations

import numpy as np

from gearhbm import fourier
from gearhbm.errors import ConfigError, ConvergenceError


def _check_factor(factor) -> int:
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ConfigError("subharmonic.factor", factor, "an integer >= 1 (ratio of period multiples)")
    return int(factor)


def _blocks(x, n_mesh: int) -> np.ndarray:
    c = np.asarray(x, dtype=float)
    if c.ndim == 1:
        if c.size % n_mesh or (c.size // n_mesh) % 2 == 0:
            raise ConfigError("subharmonic.x", c.size, f"n_mesh ({n_mesh}) blocks of 2R+1 coefficients")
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
        raise ConfigError("subharmonic.base", base, f"a divisor of the period multiple {m}")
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


def period_rms(x, n_mesh: int, m: int, rms_harmonics: int = 3) -> np.ndarray:
    """(L,) sqrt(sum A_k^2) over the orders 1 .. rms_harmonics * m (the NI reference's rms)."""
    a = amplitudes(x, n_mesh)[:, : rms_harmonics * m]
    return np.sqrt(np.sum(a**2, axis=-1))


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
    rms = np.sqrt(np.sum(A[:, :, : rms_harmonics * m] ** 2, axis=2))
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


# --- checks ----------------------------------------------------------------------------------
def embedded_residual(hb_m, x1, P, factor: int | None = None) -> float:
    """inf-norm of the period-m residual on an embedded period-(m / factor) solution x1."""
    f = hb_m.m if factor is None else factor
    return float(np.max(np.abs(hb_m.residual(embed(x1, hb_m.n_mesh, f, hb_m.R), P))))


# --- starting from a simulation --------------------------------------------------------------
def coefficients_from_steady_state(ss: dict, n_mesh: int, harmonics: int, period_multiple: int) -> np.ndarray:
    """Period-m HB coefficients from an NI steady state (``integrate.steady_state``).

    The recorded window spans window_periods = m_NI excitation periods; its DFT is on the
    fundamental Lambda / (q m_NI), which is the period-m basis when m = m_NI, and is embedded
    when m is a multiple of m_NI.
    """
    m_ni = int(ss["period"])
    if m_ni < 1:
        raise ConfigError("ni.period", m_ni, "a periodic steady state (period >= 1); NI found none "
                          f"<= max_period at Lambda = {ss['Lambda']:.6g}")
    if period_multiple % m_ni:
        raise ConfigError("hbm.period_multiple", period_multiple,
                          f"a multiple of the NI period {m_ni} at Lambda = {ss['Lambda']:.6g}")
    M = int(ss["window_periods"])
    samples = np.asarray(ss["samples"])[:, :n_mesh].T              # (L, M Q), exactly M periods
    R_ni = harmonics * M // period_multiple
    R_ni = min(R_ni, (samples.shape[1] - 1) // 2)
    c = fourier.coefficients_from_samples(samples, R_ni)            # orders of Lambda / (q M)
    return embed(c.ravel(), n_mesh, period_multiple // M, harmonics)


def solve_from_steady_state(hb, ss: dict, P=None, tol: float = 1e-10, max_iter: int = 50):
    """Newton-converged period-m HB solution started from an NI steady state."""
    x0 = coefficients_from_steady_state(ss, hb.n_mesh, hb.R, hb.m)
    P = hb.model.P(ss["Lambda"]) if P is None else P
    return hb.solve(P=P, x0=x0, tol=tol, max_iter=max_iter)


def from_simulation(model, Lambda: float, *, harmonics: int, time_points: int,
                    period_multiple: int | None = None, y0=None, ni_options=None):
    """NI steady state at Lambda, then the HB solution of its period.

    Returns (hb, solution, steady_state). period_multiple defaults to the period NI found.
    """
    from gearhbm.numerics.hbm import HarmonicBalance
    from gearhbm.numerics.integrate import steady_state
    ss = steady_state(model, Lambda, y0=y0, options=ni_options)
    m = int(ss["period"]) if period_multiple is None else int(period_multiple)
    if m < 1:
        raise ConvergenceError(f"NI at Lambda = {Lambda:.6g} found no period <= max_period: "
                               "nothing periodic to start harmonic balance from")
    hb = HarmonicBalance(model, harmonics=harmonics, time_points=time_points, period_multiple=m)
    return hb, solve_from_steady_state(hb, ss), ss
