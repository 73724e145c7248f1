"""When has an NI transient settled? The stopping test of the adaptive transient of ``steady_state``.

The Poincare sequence x_0, x_1, ... (the state once per excitation period) of a motion that is
settling onto a period-m orbit has lag-m differences d_k = |x_{k+m} - x_k|_inf / scale that
shrink geometrically, d_k ~ r^k, r the modulus of the slowest Floquet multiplier. The distance
of the last sample from its limit is then about the sum of the differences still to come, the
geometric tail d / (1 - r^m). :func:`settled_period` compares that estimate with ``settle_tol``.

Two things make the plain estimate unsafe, and the test handles both:

- The integrator's noise floor. With rtol = 1e-9 the map samples jitter by 1e-11..1e-7 of the
  scale (it depends on the frequency and the motion), so d stops shrinking at that level and a
  rate measured there is noise. When the newest block of differences is no smaller than the one
  before, the differences have reached the floor, no further decay is to be expected, and the
  estimate is their size itself (a block more than twice the one before is a motion that is
  leaving, not noise, and is never settled).
- Transients that hide in a lag. A multiplier near -1 (close to a period doubling) makes the
  lag-2 differences small while the motion is still far from its period-1 limit; a window whose
  samples are not all settled may pass the period test for the wrong m. The period must
  therefore pass with a margin (residual <= period_tol / 2, every smaller lag >= 2 period_tol),
  and the residuals of every smaller lag must have stopped shrinking (by less than 10 % from one
  block to the next); otherwise the integration goes on, up to the full transient.
"""
from __future__ import annotations

import numpy as np

from gearhbm.numerics.periods import period_residuals

__all__ = ["BLOCK", "settled_period"]

BLOCK = 8            # lag differences per block of the rate estimate (at least m are used)
_MARGIN = 2.0        # the period test must pass, and smaller lags fail, by this factor
_LAG_DRIFT = 0.1     # a smaller lag whose block maximum shrinks by more than this is still settling
_GROWTH = 2.0        # a block maximum this much above the one before: the motion is leaving


def _block_maxima(x: np.ndarray, lag: int, h: int, scale: float) -> tuple[float, float]:
    """Largest lag difference in the last h and in the h before (relative to scale)."""
    d = np.max(np.abs(x[lag:] - x[:-lag]), axis=1)[-2 * h:] / scale
    return float(np.max(d[:h])), float(np.max(d[h:]))


def settled_period(sequence, max_period: int, period_tol: float, settle_tol: float, scale: float) -> int:
    """The period m of a Poincare sequence that has settled to ``settle_tol``; 0 while it has not.

    Parameters
    ----------
    sequence : array_like (N, d)
        Successive map samples, oldest first. The period test looks at the last
        2 max_period + 1 of them (the window ``steady_state`` reports); the rate estimate at the
        last 2 max(BLOCK, m) lag-m differences.
    max_period : int
        Largest period multiple tested.
    period_tol : float
        Tolerance of the period test, relative to scale (as in ``detect_period``).
    settle_tol : float
        Largest accepted estimate of the distance of the last sample from its limit, relative
        to scale.
    scale : float
        The state scale of the period test.

    Returns
    -------
    int
        m >= 1, the smallest period of the window, once the window passes the period test with
        margin and the estimated remaining change of the sequence is <= settle_tol; else 0.
    """
    x = np.asarray(sequence, dtype=float)
    n_win = 2 * max_period + 1
    if x.shape[0] < n_win:
        return 0
    res = period_residuals(x[-n_win:], max_period, scale)
    passing = np.flatnonzero(res <= period_tol)
    if not passing.size:
        return 0
    m = int(passing[0]) + 1
    if res[m - 1] > period_tol / _MARGIN or np.any(res[:m - 1] < _MARGIN * period_tol):
        return 0
    h = max(BLOCK, m)
    if x.shape[0] < 2 * h + m:
        return 0
    older, newest = _block_maxima(x, m, h, scale)
    if newest > _GROWTH * older:
        return 0
    for lag in range(1, m):                     # the smaller lags must be stationary
        b1, b2 = _block_maxima(x, lag, h, scale)
        if b2 < (1.0 - _LAG_DRIFT) * b1:
            return 0
    if newest < older:                          # still shrinking: the geometric tail
        rate = (newest / older) ** (1.0 / h) if newest > 0 else 0.0
        remaining = newest / (1.0 - rate ** m)
    else:                                       # at the integrator's noise floor
        remaining = newest
    return m if remaining <= settle_tol else 0
