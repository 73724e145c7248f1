"""Root of a scalar function on a sign-changing bracket (Brent's method), without SciPy.

Used to locate a bifurcation of the harmonic-balance equations between two parameter values
where a test function changes sign (``branch_switching.locate_doubling``). The steps are those
of Brent (1973) in the form SciPy's ``brentq`` uses (inverse quadratic extrapolation, secant,
bisection as the safeguard), operation for operation, so a study located with ``brentq`` finds
bit for bit the same point, and hence the same continuation start, here.
"""
from __future__ import annotations

import math

from gearhbm.errors import ArgumentError, ConvergenceError

# The smallest relative tolerance that still makes progress in double precision (4 eps).
RTOL_MIN = 4 * 2.220446049250313e-16


def _negative(v: float) -> bool:
    return math.copysign(1.0, v) < 0


def bracketed_root(f, a: float, b: float, *, xtol: float = 2e-12, rtol: float = RTOL_MIN,
                   max_iter: int = 100) -> float:
    """x in [a, b] with f(x) = 0, to |error| <= xtol + rtol |x|, for f(a) and f(b) of opposite sign.

    f is evaluated at a, at b, then once per iteration (f may cache what it computes at x).
    Raises ArgumentError for a bad bracket or tolerance, ConvergenceError after max_iter steps.
    """
    if not xtol > 0:
        raise ArgumentError("xtol", xtol, "a number > 0")
    if not rtol >= RTOL_MIN:
        raise ArgumentError("rtol", rtol, f"a number >= {RTOL_MIN:.3g} (4 eps)")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ArgumentError("max_iter", max_iter, "an integer >= 1")
    x_prev, x_cur = float(a), float(b)
    f_prev, f_cur = float(f(x_prev)), float(f(x_cur))
    if f_prev == 0:
        return x_prev
    if f_cur == 0:
        return x_cur
    if _negative(f_prev) == _negative(f_cur):
        raise ArgumentError("a, b", (a, b), "a bracket where f changes sign")
    # x_blk is the other end of the bracket [x_cur, x_blk]; s_cur, s_prev the last two steps.
    x_blk = f_blk = s_prev = s_cur = 0.0
    for _ in range(max_iter):
        if f_prev != 0 and f_cur != 0 and _negative(f_prev) != _negative(f_cur):
            x_blk, f_blk = x_prev, f_prev
            s_prev = s_cur = x_cur - x_prev
        if abs(f_blk) < abs(f_cur):      # keep the best point in x_cur
            x_prev, x_cur, x_blk = x_cur, x_blk, x_cur
            f_prev, f_cur, f_blk = f_cur, f_blk, f_cur
        delta = (xtol + rtol * abs(x_cur)) / 2
        s_bis = (x_blk - x_cur) / 2
        if f_cur == 0 or abs(s_bis) < delta:
            return x_cur
        bisect = True
        if abs(s_prev) > delta and abs(f_cur) < abs(f_prev):
            if x_prev == x_blk:          # two points: secant
                s_try = -f_cur * (x_cur - x_prev) / (f_cur - f_prev)
            else:                        # three points: inverse quadratic
                d_prev = (f_prev - f_cur) / (x_prev - x_cur)
                d_blk = (f_blk - f_cur) / (x_blk - x_cur)
                s_try = -f_cur * (f_blk * d_blk - f_prev * d_prev) / (d_blk * d_prev * (f_blk - f_prev))
            if 2 * abs(s_try) < min(abs(s_prev), 3 * abs(s_bis) - delta):
                s_prev, s_cur = s_cur, s_try     # a short interpolated step: accept it
                bisect = False
        if bisect:
            s_prev = s_cur = s_bis
        x_prev, f_prev = x_cur, f_cur
        x_cur += s_cur if abs(s_cur) > delta else (delta if s_bis > 0 else -delta)
        f_cur = float(f(x_cur))
    raise ConvergenceError(f"no root to xtol = {xtol:g} in [{a:.6g}, {b:.6g}] after {max_iter} iterations")
