"""Branch switching: from a period doubling onto the doubled-period branch, and at branch points.

Period doubling. A period-m solution x1 is also a period-2m solution (``subharmonic.embed``);
around it the 2m-basis Jacobian is block diagonal, the odd orders (the new subharmonics) apart
from the even ones, because multiplying by a function of period T maps odd orders to odd
orders. The period doubling of the HB equations is where the odd block is singular; there the
period-2m branch leaves the embedded branch along the odd block's null vector (a pitchfork of
the 2m system: the two halves are the same motion shifted by T). The null vector is checked
against the critical Floquet eigenvector: z(t) = Phi(t) v for the multiplier -1 satisfies
z(t + T) = -z(t), so its Fourier series on the period 2T has odd orders only.

Branch point. At a simple branch point [J_x, J_lam] has a two-dimensional null space; one
direction is the tangent of the branch being followed, the other (orthogonal to it) starts the
crossing branch.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gearhbm import fourier
from gearhbm.numerics import subharmonic as sh
from gearhbm.errors import ArgumentError, ContinuationError, ConvergenceError
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.roots import bracketed_root
from gearhbm.results.records import Branch, SpecialPoint


# --- parameter paths --------------------------------------------------------------------------
def _path(model, parameter: str, P0=None, Lambda: float | None = None):
    """P(lam) for continuation in `parameter` (as continuation() builds it)."""
    if P0 is None:
        if parameter not in ("Lambda", "Omega") and Lambda is None:
            raise ArgumentError("Lambda", Lambda,
                                f"a fixed mesh frequency > 0 when switching in {parameter!r}")
        P0 = model.P(Lambda if Lambda is not None else 1.0)
    base, d = model.layout.path(parameter, P0)
    return lambda lam: base + lam * d


# --- period doubling: where and along what -----------------------------------------------------
@dataclass
class DoublingPoint:
    """A period doubling of the HB equations, ready for switching.

    param : parameter value where the odd block of the 2m Jacobian is singular.
    x : the period-m solution there, embedded in the 2m basis (R2 harmonics).
    direction : unit null vector of the odd block, as a vector in the 2m x-space.
    sigma : smallest singular value of the odd block at param (0 at an exact location).
    floquet_cosine : |cos| of the angle between direction and the Floquet eigenvector's odd
        orders (None when not checked).
    multiplier : the Floquet multiplier nearest -1 of the period-m orbit (None when not checked).
    """

    param: float
    x: np.ndarray
    direction: np.ndarray
    period_multiple: int
    harmonics: int
    sigma: float
    located: bool
    floquet_cosine: float | None = None
    multiplier: complex | None = None
    floquet_direction: np.ndarray | None = None


def odd_block(hb2: HarmonicBalance, x2, P):
    """(mask, J_odd) of the 2m Jacobian at x2: rows and columns of the odd orders."""
    mask = sh.subharmonic_mask(hb2.R, hb2.n_mesh, hb2.m, base=hb2.m // 2)
    _, J = hb2.jacobian(x2, P)
    return mask, J[np.ix_(mask, mask)]


def odd_null_vector(hb2: HarmonicBalance, x2, P):
    """(direction in x-space, smallest singular value, signed test) of the odd block.

    The signed test sign(det) * sigma_min changes sign where the odd block is singular.
    """
    mask, Jo = odd_block(hb2, x2, P)
    U, s, Vt = np.linalg.svd(Jo)
    v = np.zeros(hb2.n)
    v[mask] = Vt[-1]
    sign = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    return v, float(s[-1]), float(sign * s[-1])


def _doubling_hbs(model, m1: int, harmonics: int, time_points: int):
    """(hb1, hb2): period m1 with R2 // 2 harmonics and Q2 / 2 points, period 2 m1 with R2, Q2.

    With these sizes an embedded hb1 solution solves hb2 exactly (same samples, same orders).
    """
    if time_points % 2:
        raise ArgumentError("time_points", time_points, "an even number (the period-m solution is "
                            "sampled on half of the doubled period)")
    hb2 = HarmonicBalance(model, harmonics, time_points, period_multiple=2 * m1)
    hb1 = HarmonicBalance(model, harmonics // 2, time_points // 2, period_multiple=m1)
    return hb1, hb2


def locate_doubling(model, x1, param: float, m1: int = 1, *, harmonics: int, time_points: int,
                    parameter: str = "Lambda", P0=None, Lambda=None, search: float = 0.05,
                    xtol: float = 1e-10) -> DoublingPoint:
    """The period doubling of the 2 m1 HB equations near a located one (e.g. by Floquet).

    x1 : period-m1 coefficients near the doubling (any R: resized); param : its location.
    search : largest distance in the parameter scanned for a sign change of the odd-block test.
    The Floquet location (on the R1 orbit) and the HB one (on the R2 // 2 orbit) differ by the
    truncation error; switching needs the HB one, where the embedded solution is exactly on the
    bifurcation of the equations being continued.
    """
    hb1, hb2 = _doubling_hbs(model, m1, harmonics, time_points)
    P = _path(model, parameter, P0, Lambda if parameter != "Lambda" else param)
    cache = {}

    def solve(lam, x_start):
        sol = hb1.solve(P=P(lam), x0=x_start, on_failure="record")
        if not sol.success:
            raise ConvergenceError(f"period-{m1} solution at {parameter} = {lam:.6g}: {sol.message}")
        return sol.x

    def test(lam, x_start):
        x = solve(lam, x_start)
        x2 = sh.embed(x, hb2.n_mesh, 2, hb2.R)
        v, s, f = odd_null_vector(hb2, x2, P(lam))
        cache[lam] = (x, x2, v, s)
        return f, x

    x0 = sh.resize(x1, hb1.n_mesh, hb1.R)
    f0, xa = test(param, x0)
    lo = hi = None
    h = 1e-3
    xl = xr = xa
    while h <= search and lo is None:
        for sgn in (-1.0, 1.0):
            lam = param + sgn * h
            try:
                f, x = test(lam, xl if sgn < 0 else xr)
            except ConvergenceError:
                continue
            if sgn < 0:
                xl = x
            else:
                xr = x
            if f * f0 <= 0:
                lo, hi = sorted((param, lam))
                break
        h *= 2
    if lo is None:   # no sign change: keep the Floquet location (switching still usually works)
        x, x2, v, s = cache[param]
        return DoublingPoint(param, x2, v, 2 * m1, hb2.R, s, located=False)
    near = xl if lo < param else xr
    lam = bracketed_root(lambda l: test(l, near)[0], lo, hi, xtol=xtol)
    x, x2, v, s = cache[lam]
    return DoublingPoint(float(lam), x2, v, 2 * m1, hb2.R, s, located=True)


# --- the Floquet eigenvector ------------------------------------------------------------------
def _variational_flow(model, c: np.ndarray, T: float, P, v: np.ndarray, samples: int, rtol: float):
    """z(t_j) = Phi(t_j) v at t_j = j T / samples, j = 0..samples-1, along the HB orbit c.

    CVODES (Adams, functional iteration: the problem is not stiff and needs no Jacobian) on the
    variational equation z' = J(t, p(t)) z in scaled time s = t / T, with the orbit p(t) written
    out as its Fourier series, so the model's CasADi Jacobian is evaluated on the exact orbit.
    """
    import casadi as ca
    L = model.n_mesh
    nc = c.shape[1]
    R = (nc - 1) // 2
    s, z = ca.SX.sym("s"), ca.SX.sym("z", 2 * L)
    w0 = 2 * np.pi / T
    t = T * s
    basis = ca.vertcat(1, *[f(k * w0 * t) for k in range(1, R + 1) for f in (ca.cos, ca.sin)])
    dbasis = ca.vertcat(0, *[g for k in range(1, R + 1)
                             for g in (-k * w0 * ca.sin(k * w0 * t), k * w0 * ca.cos(k * w0 * t))])
    C = ca.DM(c)
    y = ca.vertcat(ca.mtimes(C, basis), ca.mtimes(C, dbasis))
    ts, ys = ca.SX.sym("t"), ca.SX.sym("y", 2 * L)
    A = ca.Function("A", [ts, ys], [ca.jacobian(model.rhs()(ts, ys, ca.DM(np.asarray(P, dtype=float))), ys)])
    ode = T * ca.mtimes(A(t, y), z)
    grid = (np.arange(1, samples) / samples).tolist()
    F = ca.integrator("variational_flow", "cvodes", {"t": s, "x": z, "ode": ode}, 0.0, grid,
                      {"reltol": rtol, "abstol": rtol * 1e-2, "linear_multistep_method": "adams",
                       "nonlinear_solver_iteration": "functional", "max_num_steps": 100000,
                       "disable_internal_warnings": True})
    try:
        Z = np.array(F(x0=v)["xf"], dtype=float).reshape(2 * L, -1)
    except RuntimeError as err:
        raise ConvergenceError(f"variational equation: {str(err).splitlines()[-1]}") from None
    if not np.all(np.isfinite(Z)):
        raise ConvergenceError("variational equation: the solution is not finite")
    return np.hstack([np.asarray(v, dtype=float)[:, None], Z])


def floquet_direction(model, x1, P, m1: int = 1, harmonics2: int | None = None, *,
                      samples: int = 512, rtol: float = 1e-9):
    """Odd-order direction of the critical Floquet eigenvector of a period-m1 orbit.

    The eigenvector v of the multiplier nearest -1 of the monodromy matrix (``Floquet``) is
    carried along one period, z(t) = Phi(t) v (CVODES on the variational equation with the
    model's CasADi Jacobian), extended by z(t + T) = -z(t), and its position components are
    projected on the 2 m1 basis with harmonics2 orders.

    Returns (direction (L (2 R2 + 1),) unit, multiplier).
    """
    from gearhbm.numerics.floquet import Floquet
    L = model.n_mesh
    c = np.asarray(x1, dtype=float).reshape(L, -1)
    R1 = (c.shape[1] - 1) // 2
    R2 = 2 * R1 if harmonics2 is None else int(harmonics2)
    fl = Floquet(model, R1, period_multiple=m1)
    M = fl.monodromy(c.ravel(), P)
    mu, V = np.linalg.eig(M)
    i = int(np.argmin(np.abs(mu + 1)))
    v = np.real(V[:, i])
    v /= np.linalg.norm(v)
    T = fl.period(P)
    z = _variational_flow(model, c, T, P, v, samples, rtol)[:L]
    z2 = np.hstack([z, -z])                                   # z(t + T) = -z(t)
    coef = fourier.coefficients_from_samples(z2, min(R2, samples - 1))
    d = sh.resize(coef.ravel(), L, R2)
    d[~sh.subharmonic_mask(R2, L, 2 * m1, base=m1)] = 0.0     # exactly odd (rounding aside)
    return d / np.linalg.norm(d), complex(mu[i])


# --- joining two halves -----------------------------------------------------------------------
def join_halves(minus: Branch, plus: Branch) -> Branch:
    """One branch: `minus` reversed, then `plus` (both start at the same point)."""
    nm = len(minus)
    rev = np.arange(nm - 1, -1, -1)

    def cat(a, b):
        if a is None or b is None:
            return None
        return np.concatenate([np.asarray(a)[rev], np.asarray(b)[1:]])

    sps = [replace(s, index=max(0, nm - 2 - s.index)) for s in minus.special_points]
    sps += [replace(s, index=s.index + nm - 1) for s in plus.special_points]
    meta = dict(plus.meta)
    meta["halves"] = {"minus": {"points": nm, "status": minus.status, "message": minus.message},
                      "plus": {"points": len(plus), "status": plus.status, "message": plus.message}}
    meta["start_index"] = nm - 1
    meta["points"] = nm + len(plus) - 1
    meta["wall_time"] = minus.meta.get("wall_time", 0.0) + plus.meta.get("wall_time", 0.0)
    ok = minus.status == plus.status == "completed"
    return Branch(parameter=plus.parameter, param=cat(minus.param, plus.param), x=cat(minus.x, plus.x),
                  n_mesh=plus.n_mesh, harmonics=plus.harmonics, period_multiple=plus.period_multiple,
                  ratio_den=plus.ratio_den, rms_grid=plus.rms_grid, stable=cat(minus.stable, plus.stable),
                  multipliers=cat(minus.multipliers, plus.multipliers),
                  liouville_error=cat(minus.liouville_error, plus.liouville_error),
                  contact=cat(minus.contact, plus.contact), n_newton=cat(minus.n_newton, plus.n_newton),
                  ds=cat(minus.ds, plus.ds), special_points=sorted(sps, key=lambda s: s.index),
                  status="completed" if ok else (plus.status if plus.status != "completed" else minus.status),
                  message=f"minus half: {minus.message}; plus half: {plus.message}", meta=meta)


# --- continuing from a point along a direction ------------------------------------------------
def _range(param: float, bounds) -> tuple[float, float]:
    """(start, stop) so that continuation covers bounds on both sides of param.

    With a given tangent, continuation may run behind its start by |stop - start|, so the
    farther bound is the stop and the nearer one lies within the allowed run-back.
    """
    lo, hi = (float(b) for b in bounds)
    if not lo < hi:
        raise ArgumentError("bounds", bounds, "(lo, hi) with lo < hi")
    if not lo <= param <= hi:
        raise ArgumentError("bounds", bounds, f"a range that contains the switching point {param:.6g}")
    return param, (hi if hi - param >= param - lo else lo)


def continue_along(hb, x0, param, direction, bounds, *, parameter="Lambda", both=True, options=None,
                   stability=None, P0=None, Lambda=None, progress=None) -> Branch:
    """Continue from (x0, param) along +direction (and -direction if both), joined into one branch.

    direction : (n + 1,) in (x, lam) space, or (n,) in x-space (then lam-component 0).
    """
    from gearhbm.numerics.continuation import continuation
    d = np.asarray(direction, dtype=float).ravel()
    if d.size == hb.n:
        d = np.concatenate([d, [0.0]])
    if d.size != hb.n + 1 or not np.linalg.norm(d) > 0:
        raise ArgumentError("direction", d.size, f"a nonzero vector of length {hb.n} or {hb.n + 1}")
    start, stop = _range(param, bounds)
    kw = dict(options=options, stability=stability, P0=P0, Lambda=Lambda, x0=x0, progress=progress)
    plus = continuation(hb, parameter, start, stop, tangent=d, **kw)
    if not both:
        return plus
    minus = continuation(hb, parameter, start, stop, tangent=-d, **kw)
    return join_halves(minus, plus)


def _drop_start_artifacts(branch: Branch, param: float, rel: float = 1e-6) -> Branch:
    """Remove the folds and branch points located at the switching point itself.

    Where the old solution does not touch the clearance the equations are linear in the new
    direction: the new branch leaves vertically (at constant parameter) until the motion loses
    contact, and the parameter component of the tangent flips sign by rounding along that
    segment. Those "folds" are the bifurcation being switched at, not new events.
    """
    tol = rel * max(1.0, abs(param))
    keep, drop = [], []
    for s in branch.special_points:
        (drop if s.kind in ("fold", "branch_point") and abs(s.param - param) <= tol else keep).append(s)
    branch.special_points = keep
    branch.meta["dropped_special_points"] = [{"kind": s.kind, "param": s.param} for s in drop]
    return branch


# --- the user-facing switches -----------------------------------------------------------------
def switch_at_period_doubling(model, point, *, harmonics: int, time_points: int, bounds,
                              period_multiple: int = 1, parameter: str = "Lambda", both: bool = True,
                              options=None, stability=None, check_floquet: bool = True,
                              min_cosine: float = 0.9, P0=None, Lambda=None,
                              progress=None) -> tuple[Branch, DoublingPoint]:
    """The period-2m branch born at a period doubling of a period-m branch.

    point : a SpecialPoint of kind period_doubling (its x on the period-m basis, any R), or a
        (param, x) pair.
    harmonics, time_points : R2, Q2 of the period-2m harmonic balance (Q2 even).
    bounds : (lo, hi) parameter range to cover.
    check_floquet : also compute the Floquet eigenvector of the period-m orbit and store the
        cosine between it and the HB null vector; below min_cosine the Floquet direction is used
        (and the branch's meta says so).
    Returns (branch, doubling point). branch.meta["switch"] records where and how it started.
    """
    if isinstance(point, SpecialPoint):
        if point.kind != "period_doubling":
            raise ArgumentError("point", point.kind, "a period_doubling special point")
        param, x1 = point.param, point.x
    else:
        param, x1 = point
    m1 = int(period_multiple)
    dp = locate_doubling(model, x1, float(param), m1, harmonics=harmonics, time_points=time_points,
                         parameter=parameter, P0=P0, Lambda=Lambda)
    d = dp.direction
    source = "hb_null_vector"
    if check_floquet:
        Pf = _path(model, parameter, P0, Lambda if parameter != "Lambda" else param)(param)
        try:
            fd, mu = floquet_direction(model, x1, Pf, m1, harmonics)
            dp.floquet_cosine, dp.multiplier, dp.floquet_direction = float(abs(fd @ d)), mu, fd
            if dp.floquet_cosine < min_cosine or not dp.located:
                d, source = fd * np.sign(fd @ d or 1.0), "floquet_eigenvector"
        except ConvergenceError:
            pass
    hb2 = HarmonicBalance(model, harmonics, time_points, period_multiple=2 * m1)
    br = continue_along(hb2, dp.x, dp.param, d, bounds, parameter=parameter, both=both,
                        options=options, stability=stability, P0=P0, Lambda=Lambda, progress=progress)
    _drop_start_artifacts(br, dp.param)
    br.meta["switch"] = {"kind": "period_doubling", "param": dp.param, "from_period": m1,
                         "located": dp.located, "sigma": dp.sigma, "direction": source,
                         "floquet_cosine": dp.floquet_cosine,
                         "multiplier": None if dp.multiplier is None else [dp.multiplier.real, dp.multiplier.imag]}
    return br, dp


def branch_point_direction(hb, x, param, tangent=None, *, parameter="Lambda", P0=None, Lambda=None):
    """Unit direction (n + 1,) of the crossing branch at a branch point (x, param).

    The two right singular vectors of [J_x, J_lam] with the smallest singular values span its
    (near-)null space; the component orthogonal to the current tangent starts the other branch.
    tangent : the followed branch's tangent (default: the null vector of [J_x, J_lam] that is
        closest to a pure parameter step, which is fine unless the branch is vertical there).
    Returns (direction, singular values (2,)).
    """
    P = _path(hb.model, parameter, P0, Lambda if parameter != "Lambda" else param)
    base, dirP = hb.model.layout.path(parameter, P(param))
    _, Jx, jl = hb.jacobian(x, P(param), dirP)
    J = np.hstack([Jx, jl[:, None]])
    _, s, Vt = np.linalg.svd(J)
    N = Vt[-2:].T                      # (n + 1, 2) basis of the (near-)null space of J (n x n+1)
    if tangent is None:
        tangent = np.zeros(hb.n + 1)
        tangent[-1] = 1.0
    a = N.T @ np.asarray(tangent, dtype=float)
    if not np.linalg.norm(a) > 0:
        raise ArgumentError("tangent", "orthogonal to the null space",
                          "the followed branch's tangent at the branch point")
    d = N @ np.array([-a[1], a[0]])    # the null direction orthogonal to the tangent's projection
    return d / np.linalg.norm(d), np.array([s[-1], s[-2]]) if len(s) >= 2 else s


def switch_at_branch_point(hb, branch: Branch, point: SpecialPoint, *, bounds, both: bool = True,
                           options=None, stability=None, P0=None, Lambda=None, progress=None) -> Branch:
    """The branch crossing `branch` at its branch point `point` (same HB basis)."""
    if point.kind != "branch_point":
        raise ArgumentError("point", point.kind, "a branch_point special point")
    i = min(max(point.index, 0), len(branch) - 2)
    y = np.column_stack([branch.x, branch.param])
    t = y[i + 1] - y[i]
    d, s = branch_point_direction(hb, point.x, point.param, t, parameter=branch.parameter, P0=P0, Lambda=Lambda)
    br = continue_along(hb, point.x, point.param, d, bounds, parameter=branch.parameter, both=both,
                        options=options, stability=stability, P0=P0, Lambda=Lambda, progress=progress)
    _drop_start_artifacts(br, float(point.param))
    br.meta["switch"] = {"kind": "branch_point", "param": float(point.param), "singular_values": s.tolist()}
    return br


# --- the whole cascade ------------------------------------------------------------------------
def reconnections(branch: Branch, rel: float = 0.05, skip: int = 3) -> list[float]:
    """Parameter values where a period-2m branch comes back to a period-m motion.

    Local minima of the largest subharmonic amplitude below rel times its maximum, away from
    the switching point (start_index +- skip rows): there the branch meets a period-m branch
    at another period doubling, whose own switch would only retrace it.
    """
    s = np.array([sh.subharmonic_norm(x, branch.n_mesh, 2) for x in np.asarray(branch.x)])
    k0 = int(branch.meta.get("start_index", 0))
    top = float(s.max(initial=0.0))
    out = []
    for i in range(1, len(s) - 1):
        if abs(i - k0) > skip and s[i] <= s[i - 1] and s[i] <= s[i + 1] and s[i] < rel * top:
            out.append(float(branch.param[i]))
    return out


def subharmonic_branches(model, period1_branch: Branch, *, harmonics: int = 18, time_points: int = 1024,
                         depth: int = 1, bounds=None, options=None, stability=None, both: bool = True,
                         check_floquet: bool = True, progress=None) -> list[Branch]:
    """Period-2, 4, ... branches born at the period doublings of a branch, to a given depth.

    Parameters
    ----------
    period1_branch : a continued branch with located period_doubling special points (any m).
    harmonics, time_points : R, Q of the first doubled level (period 2m); every further level
        doubles both, so that the highest frequency and the samples per excitation period stay.
    depth : 1 = only the period-2m branches; 2 = also the 4m branches born at their doublings...
    bounds : (lo, hi) parameter range (default: the range of period1_branch).
    stability : FloquetOptions (default FloquetOptions(): without Floquet no doubling is found
        on the new branches, so depth > 1 needs it).
    progress : callable(message) called before each switch.

    Returns the branches in the order computed; each carries meta["switch"] (where, how it
    started, the Floquet cross-check) and meta["level"]. A doubling where an already computed
    branch of the same period reconnects is skipped (it would retrace that branch).
    """
    from gearhbm.numerics.floquet import FloquetOptions
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or not 1 <= depth <= 6:
        raise ArgumentError("depth", depth, "an integer in [1, 6]")
    stability = FloquetOptions() if stability is None else stability
    if bounds is None:
        bounds = (float(np.min(period1_branch.param)), float(np.max(period1_branch.param)))
    out: list[Branch] = []
    failed: list[dict] = []                   # switches that could not be made, and why
    done: list[tuple[int, float]] = []        # (period, param) of the switches made
    frontier = [period1_branch]
    for level in range(1, depth + 1):
        R, Q = harmonics * 2 ** (level - 1), time_points * 2 ** (level - 1)
        new = []
        for parent in frontier:
            for sp in parent.special_points:
                if sp.kind != "period_doubling" or not sp.located:
                    continue
                m2 = 2 * parent.period_multiple
                # both halves of a joined period-2m branch carry the same doubling (T-shifts)
                if any(m == m2 and abs(p - sp.param) <= 1e-6 * max(1.0, abs(p)) for m, p in done):
                    continue
                if any(br.period_multiple == m2 and any(abs(r - sp.param) < 5e-3 for r in reconnections(br))
                       for br in out + new):
                    continue
                if progress is not None:
                    progress(f"period {m2} from the doubling at {parent.parameter} = {sp.param:.5g}")
                try:
                    br, _ = switch_at_period_doubling(model, sp, harmonics=R, time_points=Q, bounds=bounds,
                                                      period_multiple=parent.period_multiple,
                                                      parameter=parent.parameter, both=both, options=options,
                                                      stability=stability, check_floquet=check_floquet)
                except (ConvergenceError, ContinuationError, np.linalg.LinAlgError) as err:
                    # One doubling that cannot be switched (e.g. on top of a fold) must not cost
                    # the others: record it and go on.
                    failed.append({"period": m2, "param": float(sp.param), "error": f"{type(err).__name__}: {err}"})
                    if progress is not None:
                        progress(f"  switch failed: {err}")
                    done.append((m2, sp.param))
                    continue
                br.meta["level"] = level
                br.meta["failed_switches"] = failed
                done.append((m2, sp.param))
                new.append(br)
        out += new
        frontier = new
    return out
