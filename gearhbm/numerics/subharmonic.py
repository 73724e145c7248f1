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
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.results.period_m import (  # noqa: F401  (the period-m API: basis changes, response quantities)
    embed, restrict, resize, order_slots, subharmonic_mask, subharmonic_norm,
    amplitudes, excitation_amplitudes, subharmonic_amplitudes, period_rms, mean, branch_table)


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
        raise ArgumentError("ss", m_ni, "a periodic steady state (period >= 1); NI found none "
                            f"<= max_period at Lambda = {ss['Lambda']:.6g}")
    if period_multiple % m_ni:
        raise ArgumentError("period_multiple", period_multiple,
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
