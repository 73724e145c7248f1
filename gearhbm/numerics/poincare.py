"""Poincare maps by numerical integration: period detection, states from HB coefficients, sweeps.

``detect_period`` classifies a sequence of Poincare-map samples by the smallest period m <=
max_period with |x_{k+m} - x_k| <= tol * scale (0: not periodic, chaotic or quasi-periodic, or
periodic above max_period); it lives in :mod:`gearhbm.numerics.periods`, shared with the NI
steady states. ``poincare_sweep`` follows one attractor along Lambda, each value
starting from the last state of the previous one (the paper's Fig. 12).
"""
from __future__ import annotations

import numpy as np

from gearhbm.numerics.integrate import IntegrationOptions, simulate
from gearhbm.numerics.periods import detect_period

__all__ = ["detect_period", "poincare_sweep", "state_from_coefficients", "upper_state"]


def state_from_coefficients(coeffs: np.ndarray, w0: float) -> np.ndarray:
    """[p(0), p'(0)] of p(t) = a0 + sum_k a_k cos(k w0 t) + b_k sin(k w0 t); coeffs (L, 2R+1)."""
    c = np.asarray(coeffs, dtype=float)
    a, b = c[:, 1::2], c[:, 2::2]
    k = np.arange(1, a.shape[1] + 1)
    return np.concatenate([c[:, 0] + a.sum(axis=1), w0 * (b * k).sum(axis=1)])


def upper_state(branch, Lambda: float, ratio_den: int = 1) -> np.ndarray | None:
    """Initial state on the HBM solution of largest p1_rms at Lambda (None: the branch misses it).

    Every branch segment that crosses Lambda gives a solution (coefficients interpolated linearly
    between the two rows); the one of largest p1 rms is the upper branch.
    """
    lam = np.asarray(branch.param, dtype=float)
    C = branch.coefficients()
    best, best_rms = None, -1.0
    for i in range(len(lam) - 1):
        lo, hi = sorted((lam[i], lam[i + 1]))
        if not lo <= Lambda <= hi:
            continue
        w = 0.0 if hi == lo else (Lambda - lam[i]) / (lam[i + 1] - lam[i])
        c = (1 - w) * C[i] + w * C[i + 1]
        rms = float(np.sqrt(np.sum(c[0, 1:] ** 2)))
        if rms > best_rms:
            best, best_rms = c, rms
    if best is None:
        return None
    w0 = Lambda / (ratio_den * branch.period_multiple)
    return state_from_coefficients(best, w0)


def poincare_sweep(model, Lambdas, y0=None, transient_periods: int = 400, points: int = 64,
                   max_period: int = 24, period_tol: float = 1e-5, rtol: float = 1e-9, atol: float = 1e-11,
                   progress=None) -> dict:
    """Poincare points and periods along Lambdas (in the given order, each from the last state).

    Returns {"Lambda" (n,), "period" (n,), "poincare" (n, points, 2L)}.
    """
    opts = IntegrationOptions(rtol=rtol, atol=atol)
    lam = np.asarray(Lambdas, dtype=float)
    y = y0
    scale0 = float(np.max(model.params.backlash))
    periods, maps = [], []
    for i, L in enumerate(lam):
        _, Y = simulate(model, float(L), y0=y, periods=transient_periods + points, samples_per_period=1,
                        options=opts)
        pmap = Y[-points:]
        scale = max(float(np.max(np.abs(pmap))), scale0)
        periods.append(detect_period(pmap, max_period, period_tol, scale))
        maps.append(pmap)
        y = Y[-1]
        if progress is not None:
            progress(i + 1, lam.size, float(L))
    return {"Lambda": lam, "period": np.array(periods, dtype=int), "poincare": np.array(maps)}
