"""Dead-zone clearance function g(p; b) of Eq. 6b, exact and smoothed.

Smoothed form (eps > 0):
    g_eps(p) = 0.5[(p - b) + sqrt((p - b)^2 + eps^2)] + 0.5[(p + b) - sqrt((p + b)^2 + eps^2)]
It equals the exact dead zone at eps = 0 and differs from it by at most eps/2 (at p = +-b).
The exact form is written with fmax/fmin so that CasADi differentiates it to a subgradient
instead of a 0/0 at the kinks.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def dead_zone(p, b, eps=None):
    """Symbolic (CasADi) or numeric dead zone; eps=None or 0 selects the exact form."""
    if eps is None or (isinstance(eps, (int, float)) and eps == 0):
        return ca.fmax(p - b, 0) + ca.fmin(p + b, 0)
    lo, hi = p - b, p + b
    return 0.5 * (lo + ca.sqrt(lo**2 + eps**2)) + 0.5 * (hi - ca.sqrt(hi**2 + eps**2))


def dead_zone_np(p, b, eps: float = 0.0):
    """NumPy version of :func:`dead_zone` (for post-processing and tests)."""
    p = np.asarray(p, dtype=float)
    if eps == 0:
        return np.maximum(p - b, 0.0) + np.minimum(p + b, 0.0)
    lo, hi = p - b, p + b
    return 0.5 * (lo + np.sqrt(lo**2 + eps**2)) + 0.5 * (hi - np.sqrt(hi**2 + eps**2))


def dead_zone_slope_np(p, b, eps: float = 0.0):
    """dg/dp: 1 in contact, 0 inside the clearance (smoothed if eps > 0)."""
    p = np.asarray(p, dtype=float)
    if eps == 0:
        return ((p > b) | (p < -b)).astype(float)
    lo, hi = p - b, p + b
    return 0.5 * (1 + lo / np.sqrt(lo**2 + eps**2)) + 0.5 * (1 - hi / np.sqrt(hi**2 + eps**2))
