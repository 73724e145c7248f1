"""Stability of a quasi-periodic (torus) HB solution: Lyapunov exponents of its variational equation.

A torus has no period, so there is no monodromy matrix. Its stability is decided by the Lyapunov
exponents of the variational equation along the HB solution z(t),

    d/dt [dz, dz'] = A(t) [dz, dz'],   A(t) = [[0, I], [-W diag(kappa(t) g'(z(t))), -C]],

computed by the standard QR method: a full orthonormal frame is carried by fixed-step RK4 over
`cycles` mesh-1 cycles, re-orthonormalized each cycle, and the exponents are the mean logarithmic
growth of the diagonal of R (after `discard` cycles of alignment). The largest exponent decides:
stable when it is below ``-margin``. The sum of all exponents equals trace(A) = -trace(C) for any
solution (Liouville); its error measures the integration, and is reported with every point.

Accuracy (documented, tested): the exponents converge like 1/(cycles T); with the exact dead zone
g' jumps, so RK4 is first order at the contact changes, and `steps` per cycle sets that error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.model.clearance import dead_zone_slope_np

DEFAULT_CYCLES = 150
DEFAULT_STEPS = 96
DEFAULT_DISCARD = 20
# A largest exponent within this of 0 (per unit dimensionless time) is not decided either way.
DEFAULT_MARGIN = 1e-3
MAX_PHASE_STEP = 0.05


@dataclass(frozen=True)
class TorusStability:
    """Lyapunov spectrum of one torus point and what it decides."""

    exponents: np.ndarray        # all 2L, largest first (per unit dimensionless time)
    liouville_error: float       # |sum(exponents) + trace(C)|
    margin: float

    @property
    def largest(self) -> float:
        return float(self.exponents[0])

    @property
    def stable(self) -> bool | None:
        """True / False, or None when the largest exponent is within the margin of 0."""
        if self.largest < -self.margin:
            return True
        if self.largest > self.margin:
            return False
        return None


def lyapunov_exponents(solution, excitation, cycles: int = DEFAULT_CYCLES, steps: int = DEFAULT_STEPS,
                       discard: int = DEFAULT_DISCARD, margin: float = DEFAULT_MARGIN) -> TorusStability:
    """Lyapunov exponents along a :class:`~gearhbm.numerics.multi_frequency.TorusSolution`.

    Parameters
    ----------
    solution : the torus point (its coefficients give z(t) at any t).
    excitation : the ``MultiFrequencyHB.excitation`` it was solved with (W, C, b, kappa harmonics).
    cycles : mesh-1 cycles 2 pi / Lambda integrated (after `discard` more for alignment).
    steps : RK4 steps per cycle, at least (more when h * omega_max would exceed MAX_PHASE_STEP).
    """
    for name, v, lo in (("cycles", cycles, 1), ("steps", steps, 8), ("discard", discard, 0)):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise ArgumentError(name, v, f"an integer >= {lo}")
    ex = excitation
    L = ex.n_coordinates
    period = 2 * np.pi / solution.Lambda
    # At least `steps` per cycle, and h * omega_max <= MAX_PHASE_STEP for the stiffest mode (the
    # Liouville sum then holds to ~1e-7 at every Lambda; a fixed count per cycle fails at low Lambda).
    kap_max = 1.0 + np.abs(ex.stiffness_harmonics).sum(axis=(1, 2)).max(initial=0.0)
    omega_max = float(np.sqrt(np.max(np.abs(np.linalg.eigvals(ex.W))) * kap_max))
    steps = max(int(steps), int(np.ceil(period * omega_max / MAX_PHASE_STEP)))
    h = period / steps
    n_total = (cycles + discard) * steps
    # z and the stiffness at every half step, in one synthesis product (RK4 needs the midpoints).
    t = np.arange(2 * n_total + 1) * (h / 2)
    z = solution.samples(t)                                                # L x len(t)
    kg = ex.stiffness_samples(np.outer(t, np.asarray(solution.rates) * solution.Lambda)).T
    for l, j in enumerate(ex.base_of):
        if j is not None:
            kg[l] *= dead_zone_slope_np(z[l], ex.b[l])
    W, C = ex.W, ex.C
    # A(t) at every half step (n x 2L x 2L), then every RK4 one-step propagator at once: for a
    # linear system one RK4 step is a fixed matrix polynomial in A(t), A(t + h/2), A(t + h).
    n2 = 2 * L
    As = np.zeros((t.size, n2, n2))
    As[:, :L, L:] = np.eye(L)
    As[:, L:, :L] = -W[None, :, :] * kg.T[:, None, :]
    As[:, L:, L:] = -C
    A0, A1, A2 = As[0:-1:2], As[1::2], As[2::2]
    eye = np.broadcast_to(np.eye(n2), A0.shape)
    k1 = A0
    k2 = A1 @ (eye + 0.5 * h * k1)
    k3 = A1 @ (eye + 0.5 * h * k2)
    k4 = A2 @ (eye + h * k3)
    steps_prop = eye + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)           # n_total x 2L x 2L
    # Propagator of each cycle by pairwise products (later steps on the left).
    per_cycle = steps_prop.reshape(cycles + discard, steps, n2, n2)
    while per_cycle.shape[1] > 1:
        if per_cycle.shape[1] % 2:
            per_cycle = np.concatenate([per_cycle, np.broadcast_to(np.eye(n2), (per_cycle.shape[0], 1, n2, n2))],
                                       axis=1)
        per_cycle = per_cycle[:, 1::2] @ per_cycle[:, 0::2]
    Y = np.eye(n2)
    logs = np.zeros(n2)
    for c, M in enumerate(per_cycle[:, 0]):
        Y, R = np.linalg.qr(M @ Y)
        Y = Y * np.sign(np.diag(R))
        if c >= discard:
            logs += np.log(np.abs(np.diag(R)))
    exps = np.sort(logs / (cycles * period))[::-1]
    return TorusStability(exps, float(abs(exps.sum() + np.trace(C))), float(margin))
