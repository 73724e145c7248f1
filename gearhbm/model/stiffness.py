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

import math

import numpy as np

from gearhbm.errors import ConfigError

DEFAULT_SINGLE_PAIR_RATIO = 0.5


def contact_ratio_harmonics(contact_ratio, harmonics: int = 1,
                            single_pair_ratio: float = DEFAULT_SINGLE_PAIR_RATIO,
                            field: str = "mesh_stiffness") -> list[list]:
    """[[a_h, 0.0] for h = 1..harmonics] of the mean-normalized rectangular stiffness wave.

    The one implementation of the rectangular-wave stiffness: study files (``contact_ratio``
    keys) and design variables (``contact_ratio1``, differentiated by the NLP) both use it.

    Parameters
    ----------
    contact_ratio : float, or a CasADi MX/SX symbol (then a_h are expressions, not range-checked)
        Involute contact ratio eps, 1 < eps < 2.
    harmonics : int
        K, the number of harmonics returned (>= 1).
    single_pair_ratio : float
        r = k_single / k_double, 0 < r <= 1 (r = 1: constant stiffness, every a_h = 0).
    field : str
        Prefix of the field names in error messages (the study-file key).
    """
    # A CasADi symbol (the design NLP differentiates this formula): casadi is imported only then,
    # so reading a study file or a preset never loads it.
    symbolic = type(contact_ratio).__module__.startswith("casadi")
    eps = contact_ratio if symbolic else _check(f"{field}.contact_ratio", contact_ratio, 1.0, 2.0)
    r = _check(f"{field}.single_pair_ratio", single_pair_ratio, 0.0, 1.0, hi_ok=True)
    if not isinstance(harmonics, (int, np.integer)) or isinstance(harmonics, bool) or harmonics < 1:
        raise ConfigError(f"{field}.harmonics", harmonics, "an integer >= 1")
    if symbolic:
        import casadi
        sin = casadi.sin
    else:
        sin = math.sin
    if r == 0.5:
        # The general formula at r = 1/2, simplified (mean = eps / 2): the same doubles, and the
        # expression graph the design NLP has always differentiated.
        a = [2 * sin(h * math.pi * (eps - 1)) / (h * math.pi * eps) for h in range(1, int(harmonics) + 1)]
    else:
        d = eps - 1.0                                 # double-pair fraction of the cycle
        mean = d + (1.0 - d) * r
        a = [2.0 * (1.0 - r) * sin(math.pi * h * d) / (math.pi * h * mean) for h in range(1, int(harmonics) + 1)]
    return [[x if symbolic else float(x), 0.0] for x in a]


def _check(name, v, lo, hi, hi_ok=False) -> float:
    if not isinstance(v, (int, float, np.floating)) or isinstance(v, bool) or not np.isfinite(v) \
            or not (lo < v and (v <= hi if hi_ok else v < hi)):
        raise ConfigError(name, v, f"a number in ({lo:g}, {hi:g}{']' if hi_ok else ')'}")
    return float(v)
