"""Floquet multipliers of one periodic solution, and how a change of stability is typed.

Pure NumPy: the monodromy matrices come from :mod:`gearhbm.numerics.floquet`; this module only
holds the result and the judgment of multipliers (continuation types its special points here).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gearhbm.results.status import Status

CROSSINGS = ("fold", "period_doubling", "neimark_sacker")


@dataclass
class FloquetResult:
    """Floquet multipliers of one periodic solution.

    Attributes
    ----------
    multipliers : (2L,) complex, sorted by decreasing modulus.
    monodromy : (2L, 2L) M = Z(T).
    period : T = 2 pi q m / Lambda.
    liouville_error : |prod(mu) - exp(-tr(C) T)| / exp(-tr(C) T).
    stable : max |mu| <= 1 + unstable_tol.
    mu_abs_max : max |mu|.
    accurate : liouville_error <= liouville_tol.
    status, message : how the computation ended (``Status.COMPLETED``; an integration that fails
        raises ConvergenceError instead of returning a result).
    """

    multipliers: np.ndarray
    monodromy: np.ndarray
    period: float
    liouville_error: float
    stable: bool
    mu_abs_max: float
    accurate: bool = True
    status: Status = Status.COMPLETED
    message: str = ""

    @property
    def success(self) -> bool:
        """True when the multipliers were computed (a failed integration raises instead)."""
        return self.status.success

    @property
    def critical(self) -> complex:
        """The multiplier of largest modulus (the one that decides stability)."""
        return complex(self.multipliers[0])


def classify_crossing(mu: complex, angle_tol: float = 1e-3) -> str:
    """Type of the bifurcation when multiplier `mu` sits on the unit circle.

    Parameters
    ----------
    mu : a multiplier at (or near) |mu| = 1.
    angle_tol : |arg mu| below this is a fold (mu near +1), pi - |arg mu| below it a period
        doubling (mu near -1); anything else is half of a complex pair (Neimark-Sacker).

    Returns
    -------
    "fold", "period_doubling" or "neimark_sacker".
    """
    mu = complex(mu)
    if not (math.isfinite(mu.real) and math.isfinite(mu.imag)) or mu == 0:
        raise ValueError(f"cannot classify the multiplier {mu!r}")
    ang = abs(math.atan2(mu.imag, mu.real))
    if ang <= angle_tol:
        return "fold"
    if math.pi - ang <= angle_tol:
        return "period_doubling"
    return "neimark_sacker"


def crossing_between(mu_a, mu_b, unstable_tol: float = 1e-6, angle_tol: float = 1e-3):
    """Type of the stability change between two neighbouring points, or None if there is none.

    Parameters
    ----------
    mu_a, mu_b : multipliers at the two points.
    unstable_tol, angle_tol : as in FloquetOptions and :func:`classify_crossing`.

    The multiplier that crossed is taken as the one outside the unit circle nearest to it at
    the unstable end (closest to the crossing when the points are close); its type is read there.
    """
    a, b = np.abs(mu_a).max() > 1 + unstable_tol, np.abs(mu_b).max() > 1 + unstable_tol
    if a == b:
        return None
    mu = np.asarray(mu_a if a else mu_b)
    out = mu[np.abs(mu) > 1 + unstable_tol]
    return classify_crossing(out[np.argmin(np.abs(out))], angle_tol)
