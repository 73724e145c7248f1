"""Stroboscopic (Poincare) values of harmonic-balance branches, as one long table."""
from __future__ import annotations

import numpy as np

from gearhbm import fourier


def poincare_table(branches) -> dict:
    """Long table of the stroboscopic values p_l(t = k T), k = 0..m-1, of HB branches of any period m.

    T = 2 pi q / Lambda is the excitation period, so on the period-m fundamental tau = w0 t these
    are tau = 2 pi k / m: the same section the NI bifurcation diagram samples (t = k T from t = 0).
    Columns: branch (index in `branches`), period, k, Lambda, stable (1, 0, -1 unknown), p1, p2
    (NaN for a single mesh), and p3..pL when a branch has more coordinates.
    """
    L = max([2] + [int(b.n_mesh) for b in branches])
    rows = {k: [] for k in ("branch", "period", "k", "Lambda", "stable", *(f"p{l + 1}" for l in range(L)))}
    for i, b in enumerate(branches):
        m = int(b.period_multiple)
        c = b.coefficients()                                     # (N, L, 2R+1)
        stable = np.asarray(b.stable, dtype=int) if b.stable is not None else np.full(len(b), -1)
        for k in range(m):
            p = fourier.evaluate(c, np.array([2 * np.pi * k / m]))[..., 0]    # (N, L)
            rows["branch"] += [i] * len(b)
            rows["period"] += [m] * len(b)
            rows["k"] += [k] * len(b)
            rows["Lambda"] += list(np.asarray(b.param, dtype=float))
            rows["stable"] += list(stable)
            for l in range(L):
                rows[f"p{l + 1}"] += list(p[:, l] if p.shape[1] > l else np.full(len(b), np.nan))
    return {k: np.asarray(v) for k, v in rows.items()}
