"""Period-one HB at the NI points of a torus sweep where the motion is phase-locked.

Near a resonance of commensurate bases (37/23) the response can lock onto one periodic orbit of
the common period, q mesh-1 cycles, with no invariant torus around it. Multi-frequency HB balances
the equations on the whole torus (every relative phase of the bases at once), so it has no
solution there. Period-one HB on the common fundamental Lambda / q balances them along the orbit
only, which is the motion. It needs the harmonics of both meshes (R = 9 * 37 holds nine of mesh
2 at 37/23), so it is used only where the torus solve fails and NI is periodic.

The NI rms at such a point is taken from the Fourier series of one NI period (exact for a
periodic record), not from the torus fit, whose basis cannot hold the motion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearhbm import fourier
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.torus_stability import common_cycles, monodromy_stability
from gearhbm.results.records import mesh_order_rms


@dataclass(frozen=True)
class LockedPoint:
    """Period-one HB of a phase-locked NI record, beside NI's own Fourier series."""

    hb_rms: np.ndarray           # (L,) rms at each mesh's own orders, period-one HB
    ni_rms: np.ndarray           # (L,) the same from one period of the NI record
    stable: bool | None          # the monodromy of the period-one orbit over its period
    harmonics: int


class PeriodicOrbit:
    """A period-one HB solution seen as the torus stability code sees a torus point: z(t) at
    any t, the base rates and Lambda (so :func:`monodromy_stability` applies as is)."""

    def __init__(self, solution, rates, q: int):
        self.coefficients = solution.coefficients()
        self.Lambda = solution.Lambda
        self.rates = tuple(rates)
        self.w0 = solution.Lambda / (q * solution.period_multiple)

    def samples(self, t) -> np.ndarray:
        return fourier.evaluate(self.coefficients, self.w0 * np.atleast_1d(np.asarray(t, float)))


class LockedHB:
    """Builds the period-one HB of a torus model once (on first use) and solves locked points.

    Parameters
    ----------
    hb : the sweep's MultiFrequencyHB (its model, smoothing and bases).
    harmonics : R of the period-one HB on Lambda / q.
    time_points : its AFT samples Q (default 4 R, >= 2 R + 1).
    """

    def __init__(self, hb, harmonics: int, time_points: int | None = None):
        q = common_cycles(hb.excitation.rates)
        if q is None:
            raise ArgumentError("harmonics", harmonics, "only for commensurate bases (a common period "
                                f"of at most 64 mesh-1 cycles; these are {hb.excitation.rates})")
        if not isinstance(harmonics, (int, np.integer)) or isinstance(harmonics, bool) or harmonics < 1:
            raise ArgumentError("harmonics", harmonics, "an integer >= 1")
        self.q, self.R = int(q), int(harmonics)
        self.Q = int(time_points) if time_points is not None else 4 * self.R
        fourier.check_sizes(self.R, self.Q, "harmonics", "time_points")
        self._hb, self._mf = None, hb

    def _period_one(self, m: int) -> HarmonicBalance:
        if self._hb is None or self._hb.m != m:
            model = GearTrainModel(self._mf.params, smoothing=self._mf.smoothing)
            if model.shape.ratio_den != self.q:
                raise ArgumentError("hb", self._mf.excitation.rates, "the model's own mesh ratios (the period-one "
                                    f"fundamental is Lambda / {model.shape.ratio_den}, the bases repeat after {self.q})")
            self._hb = HarmonicBalance(model, self.R, self.Q, period_multiple=m)
        return self._hb

    def solve(self, Lambda: float, t: np.ndarray, z: np.ndarray, period: int, samples_per_cycle: int,
              stability: bool = True) -> LockedPoint:
        """Period-one HB at Lambda from the last `period` mesh-1 cycles of the NI record z(t)
        (L x len(t), `samples_per_cycle` equally spaced samples per cycle, t in model time), with
        the monodromy of its orbit when `stability` (else ``stable`` is None). Raises
        ConvergenceError when it does not converge."""
        if period % self.q:
            raise ArgumentError("period", period, f"a multiple of the common period {self.q}")
        hb = self._period_one(period // self.q)
        c = period_coefficients(t, z, period * samples_per_cycle, self.R, hb.fundamental(Lambda))
        ni_rms = _rms(hb, c)
        sol = hb.solve(Lambda, x0=c.ravel(), on_failure="record")
        if not sol.success:
            raise ConvergenceError(f"period-one HB (R = {self.R}) at a phase-locked point, Lambda = {Lambda:g}: "
                                   f"{sol.message}")
        st = None
        if stability:
            orbit = PeriodicOrbit(sol, self._mf.excitation.rates, self.q)
            st = monodromy_stability(orbit, self._mf.excitation, period).stable
        return LockedPoint(sol.rms(), ni_rms, st, self.R)


def period_coefficients(t: np.ndarray, z: np.ndarray, n: int, R: int, w0: float) -> np.ndarray:
    """Fourier coefficients (L x 2R+1) of z(tau), tau = w0 t, from the last `n` samples of a
    record z(t) (L x len(t), equally spaced) that span exactly one period 2 pi / w0. Harmonics the
    n samples cannot resolve are 0."""
    window, t0 = np.atleast_2d(z)[:, -n:], float(np.asarray(t)[-n])
    R_rec = min(R, (n - 1) // 2)
    c = np.zeros((window.shape[0], 2 * R + 1))
    c[:, :2 * R_rec + 1] = fourier.coefficients_from_samples(window, R_rec)
    # the window's series is of z(tau0 + sigma); the HB's of z(tau): shift back by tau0
    return c @ fourier.shift_matrix(R, -w0 * t0).T


def _rms(hb: HarmonicBalance, coefficients: np.ndarray) -> np.ndarray:
    """rms at mesh orders of coefficient rows, by the rule of the period-one solutions."""
    return mesh_order_rms(fourier.amplitudes(coefficients), hb.model.params.rms_grid(), 3, hb.m)
