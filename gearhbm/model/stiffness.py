"""Mesh stiffness harmonics from gear geometry (the involute contact ratio).

Over one mesh cycle an involute pair with contact ratio 1 < eps < 2 has two tooth pairs in
contact for a fraction ``eps - 1`` of the cycle and one pair for the rest. With a double-pair
stiffness k_d and a single-pair stiffness k_s = r k_d the mesh stiffness is a rectangular wave.
Normalized by its mean (kappa(t) = k(t) / k_mean, the paper's convention: the mean is 1) and with
the double-pair zone centred on t = 0 (so the single-pair zone is centred on half a mesh cycle),
its harmonics are pure cosines:

    a_h = 2 (1 - r) sin(pi h (eps - 1)) / (pi h (eps - 1 + (2 - eps) r)),   b_h = 0.

With r = 1/2 (a single pair carries half the stiffness of two) this gives the paper's numbers:
eps = 1.5, 1.7, 1.8, 1.9 -> a_1 = 0.424, 0.303, 0.208, 0.104, and eps = 1.7 -> (0.303, -0.178,
0.039) for K = 3 (the paper's 0.3, -0.18, 0.04). The other centring (single-pair zone at t = 0)
flips the sign of the odd harmonics, and would give a_1 < 0.
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ConfigError

DEFAULT_SINGLE_PAIR_RATIO = 0.5


def contact_ratio_harmonics(contact_ratio: float, harmonics: int = 1,
                            single_pair_ratio: float = DEFAULT_SINGLE_PAIR_RATIO,
                            field: str = "mesh_stiffness") -> list[list[float]]:
    """[[a_h, 0.0] for h = 1..harmonics] of the mean-normalized rectangular stiffness wave.

    Parameters
    ----------
    contact_ratio : float
        Involute contact ratio eps, 1 < eps < 2.
    harmonics : int
        K, the number of harmonics returned (>= 1).
    single_pair_ratio : float
        r = k_single / k_double, 0 < r <= 1 (r = 1: constant stiffness, every a_h = 0).
    field : str
        Prefix of the field names in error messages (the study-file key).
    """
    eps = _check(f"{field}.contact_ratio", contact_ratio, 1.0, 2.0)
    r = _check(f"{field}.single_pair_ratio", single_pair_ratio, 0.0, 1.0, hi_ok=True)
    if not isinstance(harmonics, (int, np.integer)) or isinstance(harmonics, bool) or harmonics < 1:
        raise ConfigError(f"{field}.harmonics", harmonics, "an integer >= 1")
    d = eps - 1.0                                 # double-pair fraction of the cycle
    mean = d + (1.0 - d) * r
    h = np.arange(1, int(harmonics) + 1)
    a = 2.0 * (1.0 - r) * np.sin(np.pi * h * d) / (np.pi * h * mean)
    return [[float(x), 0.0] for x in a]


def _check(name, v, lo, hi, hi_ok=False) -> float:
    if not isinstance(v, (int, float, np.floating)) or isinstance(v, bool) or not np.isfinite(v) \
            or not (lo < v and (v <= hi if hi_ok else v < hi)):
        raise ConfigError(name, v, f"a number in ({lo:g}, {hi:g}{']' if hi_ok else ')'}")
    return float(v)
