"""The period of a motion from its Poincare map: the one detector of NI sweeps and bifurcation maps.

A sequence of map samples x_0, x_1, ... (the state once per excitation period) has period m when
max_k |x_{k+m} - x_k|_inf <= tol * scale; the smallest such m <= max_period is the period, 0 when
there is none (chaotic or quasi-periodic motion, or a period above max_period). A module of its
own so that both ``integrate`` (steady states) and ``poincare`` (which integrates) import it.
"""
from __future__ import annotations

import numpy as np


def period_residuals(poincare: np.ndarray, max_period: int, scale: float) -> np.ndarray:
    """max_k |x_{k+m} - x_k|_inf / scale for m = 1..max_period (inf where the map is too short)."""
    x = np.asarray(poincare, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    res = np.full(max_period, np.inf)
    n = x.shape[0]
    for m in range(1, max_period + 1):
        if n - m >= 1:
            res[m - 1] = np.max(np.abs(x[m:] - x[:-m])) / scale
    return res


def detect_period(poincare: np.ndarray, max_period: int, tol: float, scale: float | None = None,
                  residuals: bool = False):
    """Smallest m <= max_period with max_k |x_{k+m} - x_k|_inf <= tol * scale; 0 if none.

    poincare : (N, d) successive map samples (N >= 2 max_period for a fair test of every m).
    scale : default the largest |x| on the map.
    residuals : also return :func:`period_residuals` (diagnostics): (m, residuals).
    """
    if scale is None:
        scale = max(float(np.max(np.abs(np.asarray(poincare, dtype=float)))), 1e-300)
    res = period_residuals(poincare, max_period, scale)
    ok = np.flatnonzero(res <= tol)
    m = int(ok[0]) + 1 if ok.size else 0
    return (m, res) if residuals else m
