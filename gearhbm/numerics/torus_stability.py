"""Stability of a quasi-periodic (torus) HB solution: Lyapunov exponents of its variational
equation, or its monodromy when the base frequencies are commensurate.

When every base ratio is p_j / q with a small q (37/23: q = 23), the motion repeats after q mesh-1
cycles and the monodromy matrix over that common period gives the Floquet multipliers
(:func:`monodromy_stability`; :func:`torus_point_stability` picks it for q <=
MAX_MONODROMY_CYCLES). Otherwise a torus has no period, so there is no monodromy matrix. Its stability is decided by the Lyapunov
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

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.model.clearance import dead_zone_slope_np

DEFAULT_CYCLES = 150
DEFAULT_STEPS = 96
DEFAULT_DISCARD = 20
# A largest exponent within this of 0 (per unit dimensionless time) is not decided either way.
DEFAULT_MARGIN = 1e-3
MAX_PHASE_STEP = 0.05
# Commensurate bases with a common period of at most this many mesh-1 cycles get the monodromy.
MAX_MONODROMY_CYCLES = 64
MAX_BLOCK_STEPS = 200000         # RK4 steps whose propagators are built at once (~1 KB each per 4x4)
# RK4 steps per cycle of the monodromy: with the exact dead zone its multipliers converge to first
# order in the step (g' jumps), about 2 % at 96 steps and 0.4 % at 384 near impacts (tested).
MONODROMY_STEPS = 384


@dataclass(frozen=True)
class TorusStability:
    """Lyapunov spectrum of one torus point and what it decides."""

    exponents: np.ndarray        # all 2L, largest first (per unit dimensionless time)
    liouville_error: float       # |sum(exponents) + trace(C)|
    margin: float
    multipliers: np.ndarray | None = None    # Floquet multipliers (monodromy), largest first
    cycles: int | None = None                # mesh-1 cycles of the common period (monodromy)

    @property
    def method(self) -> str:
        return "lyapunov" if self.multipliers is None else "monodromy"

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
    per_cycle = cycle_propagators(solution, excitation, cycles + discard, steps)
    n2 = per_cycle.shape[1]
    Y = np.eye(n2)
    logs = np.zeros(n2)
    for c, M in enumerate(per_cycle):
        Y, R = np.linalg.qr(M @ Y)
        Y = Y * np.sign(np.diag(R))
        if c >= discard:
            logs += np.log(np.abs(np.diag(R)))
    period = 2 * np.pi / solution.Lambda
    exps = np.sort(logs / (cycles * period))[::-1]
    return TorusStability(exps, float(abs(exps.sum() + np.trace(excitation.C))), float(margin))


def common_cycles(rates, max_cycles: int = MAX_MONODROMY_CYCLES) -> int | None:
    """q when every base ratio r_j is p_j / q with q <= max_cycles (to 1e-12): the motion then
    repeats after q mesh-1 cycles. None for an irrational (or large-denominator) ratio."""
    q = 1
    for r in rates:
        f = Fraction(float(r)).limit_denominator(max_cycles)
        if abs(float(f) - float(r)) > 1e-12 * max(1.0, abs(float(r))):
            return None
        q = math.lcm(q, f.denominator)
    return q if q <= max_cycles else None


def monodromy_stability(solution, excitation, cycles: int, steps: int = MONODROMY_STEPS) -> TorusStability:
    """Floquet multipliers of a torus point whose bases are commensurate: the motion repeats after
    `cycles` = q mesh-1 cycles (:func:`common_cycles`), and the monodromy matrix over that common
    period decides stability exactly (to the RK4 error), with no margin. ``exponents`` are the
    Floquet exponents log|mu| / (q T), largest first (the smallest lose accuracy below eps
    |mu_max|); the Liouville check is on log|det M| / (q T) = -trace(C), with |det M| from the
    QR of the running product, which keeps every decayed direction.
    """
    if not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise ArgumentError("cycles", cycles, "an integer >= 1 (mesh-1 cycles of the common period)")
    per_cycle = cycle_propagators(solution, excitation, int(cycles), steps)
    n2 = per_cycle.shape[1]
    M = np.eye(n2)
    Y, log_det = np.eye(n2), 0.0
    for P in per_cycle:
        M = P @ M
        # |det M| from the QR of the running product: the eigenvalues of M hold the dominant
        # multipliers, but the decayed ones (|mu| ~ exp(-zeta q T)) sink below eps |mu_max|
        Y, R = np.linalg.qr(P @ Y)
        log_det += float(np.sum(np.log(np.abs(np.diag(R)))))
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    period = cycles * 2 * np.pi / solution.Lambda
    with np.errstate(divide="ignore"):
        exps = np.log(np.abs(mu)) / period
    return TorusStability(exps, float(abs(log_det / period + np.trace(excitation.C))), 0.0,
                          multipliers=mu, cycles=int(cycles))


def torus_point_stability(solution, excitation, **lyapunov_options) -> TorusStability:
    """The monodromy over the common period when the bases are commensurate with q <=
    MAX_MONODROMY_CYCLES (:func:`common_cycles`), else the Lyapunov exponents."""
    q = common_cycles(solution.rates)
    if q is not None:
        return monodromy_stability(solution, excitation, q, lyapunov_options.get("steps", MONODROMY_STEPS))
    return lyapunov_exponents(solution, excitation, **lyapunov_options)


def cycle_propagators(solution, excitation, n_cycles: int, steps: int = DEFAULT_STEPS) -> np.ndarray:
    """(n_cycles, 2L, 2L): the RK4 propagator of the variational equation over each mesh-1 cycle
    from t = 0, at least `steps` steps per cycle (more when h * omega_max > MAX_PHASE_STEP)."""
    ex = excitation
    period = 2 * np.pi / solution.Lambda
    # At least `steps` per cycle, and h * omega_max <= MAX_PHASE_STEP for the stiffest mode (the
    # Liouville sum then holds to ~1e-7 at every Lambda; a fixed count per cycle fails at low Lambda).
    kap_max = 1.0 + np.abs(ex.stiffness_harmonics).sum(axis=(1, 2)).max(initial=0.0)
    omega_max = float(np.sqrt(np.max(np.abs(np.linalg.eigvals(ex.W))) * kap_max))
    steps = max(int(steps), int(np.ceil(period * omega_max / MAX_PHASE_STEP)))
    h = period / steps
    # Blocks of whole cycles, so memory stays bounded however many steps a cycle needs (low Lambda).
    block = max(1, MAX_BLOCK_STEPS // steps)
    return np.concatenate([_block_propagators(solution, ex, c0, min(block, n_cycles - c0), steps, h)
                           for c0 in range(0, n_cycles, block)])


def _block_propagators(solution, ex, first: int, n_cycles: int, steps: int, h: float) -> np.ndarray:
    """The per-cycle propagators of cycles first .. first + n_cycles - 1."""
    L = ex.n_coordinates
    n_total = n_cycles * steps
    # z and the stiffness at every half step, in one synthesis product (RK4 needs the midpoints).
    t = np.arange(2 * first * steps, 2 * (first * steps + n_total) + 1) * (h / 2)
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
    per_cycle = steps_prop.reshape(n_cycles, steps, n2, n2)
    while per_cycle.shape[1] > 1:
        if per_cycle.shape[1] % 2:
            per_cycle = np.concatenate([per_cycle, np.broadcast_to(np.eye(n2), (per_cycle.shape[0], 1, n2, n2))],
                                       axis=1)
        per_cycle = per_cycle[:, 1::2] @ per_cycle[:, 0::2]
    return per_cycle[:, 0]
