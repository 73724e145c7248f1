"""Quasi-periodic motions in an NI record: the torus test and the response on the torus basis.

A steady NI record at mesh frequency Lambda, with base frequencies r_j Lambda, is

* **periodic** when the mesh-1 Poincare section (the state every 2 pi / Lambda) repeats, which
  :func:`gearhbm.numerics.poincare.detect_period` finds;
* **on a torus** when it does not repeat but the section points lie on a closed curve. The base
  frequencies are known (the mesh frequencies), so the test is direct: on a torus with bases
  (1, r_2), the section point taken at time t_n is a smooth function of the phase
  phi_n = r_2 Lambda t_n mod 2 pi of base 2. Sorted by phi, consecutive section points must then
  be close: the largest jump between neighbours is small against the spread of the points
  (a closed curve), while a chaotic record scatters them (jumps of the order of the spread).

The response quantities of a record on the torus come from a least-squares fit of the record on
the :class:`~gearhbm.numerics.torus_basis.TorusBasis` (its coefficients are what multi-frequency
HB computes, so HB and NI compare point by point); over a long record this is the windowed
Fourier transform at the combination frequencies k . omega without its leakage.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.numerics.multi_frequency import TorusSolution
from gearhbm.numerics.torus_basis import TorusBasis

# A closed curve: neighbours (sorted by the phase of base 2) closer than this fraction of the spread.
CURVE_JUMP = 0.15


@dataclass(frozen=True)
class TorusTest:
    """Outcome of :func:`torus_test` on a Poincare section."""

    on_torus: bool
    largest_jump: float     # the largest gap between phase-neighbours, over the spread of the points
    points: int


def torus_test(section: np.ndarray, times: np.ndarray, Lambda: float, rate: float,
               threshold: float = CURVE_JUMP) -> TorusTest:
    """Do the section points lie on a closed curve parametrized by the phase of base 2?

    Parameters
    ----------
    section : (n, s) states at the mesh-1 section times (n >= 16 points).
    times : (n,) those times.
    Lambda, rate : mesh frequency and the frequency ratio r_2 of the second base.
    """
    pts = np.asarray(section, float)
    if pts.ndim != 2 or pts.shape[0] < 16:
        raise ArgumentError("section", pts.shape, "(n, s) states with n >= 16 section points")
    phi = np.mod(rate * Lambda * np.asarray(times, float), 2 * np.pi)
    order = np.argsort(phi)
    p = pts[order]
    spread = float(np.max(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    if spread == 0.0:
        return TorusTest(True, 0.0, len(p))
    jumps = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)   # closed: last to first
    jump = float(np.max(jumps) / spread)
    return TorusTest(jump < threshold, jump, len(p))


def fit_torus(t: np.ndarray, z: np.ndarray, basis: TorusBasis, rates, Lambda: float) -> TorusSolution:
    """Least-squares coefficients of the record z(t) (L x len(t)) on `basis` at bases `rates`.

    The record should be long (hundreds of mesh cycles) and steady (after the transient); the
    returned solution's ``residual_norm`` is the rms misfit of the record.
    """
    t = np.asarray(t, float)
    z = np.atleast_2d(np.asarray(z, float))
    if z.shape[1] != t.size:
        raise ArgumentError("z", z.shape, f"(L, {t.size}) samples, one column per time")
    if t.size < 4 * basis.n_coefficients:
        raise ArgumentError("t", t.size, f">= {4 * basis.n_coefficients} samples (4 per coefficient) for the fit")
    E = basis.synthesis_matrix(np.outer(t * Lambda, rates))
    coef, *_ = np.linalg.lstsq(E, z.T, rcond=None)
    misfit = float(np.sqrt(np.mean((E @ coef - z.T) ** 2)))
    return TorusSolution(float(Lambda), coef.T.ravel(), basis, tuple(float(r) for r in rates), misfit, 0)
