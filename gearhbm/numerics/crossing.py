"""Crossing correction of the AFT quadrature for the exact dead zone (``hbm.aft = "resolved"``).

The AFT takes the Fourier coefficients of f = kappa g(p) with the trapezoid rule on Q samples:
spectrally accurate where f is smooth, but g has kinks where p crosses +-b. There the rule is
O(h^2), and the discrete residual is not differentiable: its Jacobian jumps whenever a sample
crosses a clearance, which makes short staircases of folds near grazing and needs a large Q.

The correction treats p as linear between neighbouring samples and adds, on every interval
(h = 2 pi / Q, s in [0, 1] along it), the gap between the clearance of the interpolated orbit and
the interpolated clearance, weighted by the interpolated weight w = kappa cos(k tau) or
kappa sin(k tau):

    h int_0^1 [g(p0 + s (p1 - p0)) - ((1 - s) g(p0) + s g(p1))] ((1 - s) w0 + s w1) ds.

The gap is zero on an interval without a crossing, so the smooth parts keep the trapezoid rule.
In nodal form the correction adds alpha(p_q, p_q+1) + beta(p_q-1, p_q) to the sample g(p_q), and
the coefficients are still A (kappa * g_hat). The corrected residual is continuous with a
derivative whose jumps are O(h^3) instead of O(1).

With g = r(p - b) - r(-p - b), r(u) = max(u, 0), the gap is that of two ramps. A ramp whose
chord crosses zero (u0 u1 < 0) has the gap -min(|u1| s, |u0| (1 - s)), a tent of height
H = |u0| |u1| / (|u0| + |u1|) peaking at c = |u0| / (|u0| + |u1|), so

    int gap (1 - s) ds = -H (2 - c) / 6,      int gap s ds = -H (1 + c) / 6.
"""
from __future__ import annotations

import casadi as ca


def ramp_gaps(u0, u1):
    """Weighted chord gaps of r(u) = max(u, 0) on intervals with end values u0, u1 (elementwise).

    Returns (ga, gb, ga_0, ga_1, gb_0, gb_1): ga = int gap (1 - s) ds, gb = int gap s ds and their
    derivatives with respect to u0 and u1 (CasADi expressions of the shape of u0).
    """
    a0, a1 = ca.fabs(u0), ca.fabs(u1)
    cross = u0 * u1 < 0
    inv = cross / ca.if_else(cross, a0 + a1, 1)           # 1/(a0 + a1) on crossings, else 0
    H, c = a0 * a1 * inv, a0 * inv
    H0, H1 = (a1 * inv) ** 2, (a0 * inv) ** 2             # dH/da0, dH/da1
    c0, c1 = a1 * inv * inv, -a0 * inv * inv              # dc/da0, dc/da1
    s0, s1 = ca.sign(u0), ca.sign(u1)                     # da/du
    ga, gb = -H * (2 - c) / 6, -H * (1 + c) / 6
    ga_0 = -(H0 * (2 - c) - H * c0) / 6 * s0
    ga_1 = -(H1 * (2 - c) - H * c1) / 6 * s1
    gb_0 = -(H0 * (1 + c) + H * c0) / 6 * s0
    gb_1 = -(H1 * (1 + c) + H * c1) / 6 * s1
    return ga, gb, ga_0, ga_1, gb_0, gb_1


def dead_zone_gaps(p0, p1, b):
    """(alpha, beta, dalpha/dp0, dalpha/dp1, dbeta/dp0, dbeta/dp1) of the dead zone with
    half-backlash b on intervals with end samples p0, p1: alpha corrects the left sample,
    beta the right one."""
    up = ramp_gaps(p0 - b, p1 - b)             # r(p - b): du/dp = +1
    lo = ramp_gaps(-p0 - b, -p1 - b)           # r(-p - b): dv/dp = -1, and g = r(u) - r(v)
    return (up[0] - lo[0], up[1] - lo[1],
            up[2] + lo[2], up[3] + lo[3], up[4] + lo[4], up[5] + lo[5])
