"""Pseudo-arclength (Keller) continuation of harmonic-balance solutions in any scalar parameter.

y = [x, lam]. Predictor: y + ds t along the unit tangent t of the branch. Corrector: Newton on
    r(x, P(lam)) = 0,   t . (y - y_pred) = 0,
which stays regular at folds, so turning points are passed without switching the control
parameter (the paper's Eq. 14o). The step adapts to the Newton iteration count and to the angle
between successive tangents. Along the branch three test functions are watched:

* fold: the lam-component of the tangent changes sign;
* branch point: det([J_y; t^T]) changes sign (it does not at a fold);
* stability: the number of Floquet multipliers outside the unit circle changes; the crossing
  multiplier types it (+1 fold or branch point, -1 period doubling, complex Neimark-Sacker).

Folds and branch points are watched step by step; the Floquet multipliers of all points are
computed after the branch is traced, in one batched call over the cores, and the stability
changes between neighbours are then located the same way. Each detected point is located by
regula falsi (Illinois, with a bisection safeguard) on the arclength of its step, stored with the
branch, and the branch keeps every computed point if it ends early (status and message say why).
Each Newton iterate is one CasADi call: residual, Jacobian and the solution of the bordered
system for both the Newton step and the tangent.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from gearhbm.errors import ConfigError, ContinuationError, ConvergenceError
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import Branch, SpecialPoint, paper_rms

CORRECTORS = ("newton", "rootfinder", "ipopt")


@dataclass(frozen=True)
class ContinuationOptions:
    """Step control and corrector settings.

    ds : initial arclength step (in the scaled (x, lam) space); ds_min, ds_max its bounds.
    max_steps : hard limit on accepted steps.
    tol : Newton tolerance on the scaled HB residual (inf-norm).
    max_newton : iterations per corrector call; newton_fast / newton_slow: iteration counts
        below/above which the step grows/shrinks.
    max_angle : largest angle (degrees) between consecutive tangents before a step is rejected.
    corrector : "newton" (damped Newton on the CasADi residual and Jacobian), "rootfinder"
        (casadi.rootfinder, Newton plugin) or "ipopt" (casadi.nlpsol).
    locate : refine special points (regula falsi) instead of only bracketing them.
    locate_tol : width of the final bracket on the arclength (so x is located too, not only lam).
    """

    ds: float = 0.01
    ds_min: float = 1e-6
    ds_max: float = 0.05
    max_steps: int = 20000
    tol: float = 1e-10
    max_newton: int = 12
    newton_fast: int = 3
    newton_slow: int = 7
    max_angle: float = 20.0
    corrector: str = "newton"
    locate: bool = True
    locate_tol: float = 1e-7

    def __post_init__(self):
        def num(name, v, lo, hi=math.inf, incl=False):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not (lo <= v if incl else lo < v) or v > hi:
                raise ConfigError(f"continuation.{name}", v, f"a number in {'[' if incl else '('}{lo}, {hi}]")
        num("ds_min", self.ds_min, 0.0)
        num("ds_max", self.ds_max, self.ds_min)
        num("ds", self.ds, self.ds_min, self.ds_max, incl=True)
        num("tol", self.tol, 0.0, 1e-3)
        num("max_angle", self.max_angle, 0.0, 90.0)
        num("locate_tol", self.locate_tol, 0.0, 1.0)
        for name in ("max_steps", "max_newton", "newton_fast", "newton_slow"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"continuation.{name}", v, "an integer >= 1")
        if self.corrector not in CORRECTORS:
            raise ConfigError("continuation.corrector", self.corrector, f"one of {CORRECTORS}")


class ContinuationInterrupted(KeyboardInterrupt):
    """Ctrl-C during continuation; ``.branch`` holds every point computed so far."""

    def __init__(self, branch):
        super().__init__("continuation interrupted")
        self.branch = branch


class _Problem:
    """The extended system r(x, base + lam * direction) = 0 and its Jacobian [J_x, J_lam]."""

    def __init__(self, hb: HarmonicBalance, base, direction):
        self.hb, self.base, self.dir = hb, np.asarray(base, float), np.asarray(direction, float)
        self.n = hb.n
        self._along_lambda = bool(self.dir[0] == 1.0 and not np.any(self.dir[1:]))
        self._step = None

    def P(self, lam):
        return self.base + lam * self.dir

    def eval(self, y):
        r, Jx, jl = self.hb.jacobian(y[:-1], self.P(y[-1]), self.dir)
        return r, np.hstack([Jx, jl[:, None]])

    def step(self, y, t, y_pred):
        """One Newton iterate of the bordered system, in a single CasADi call.

        Returns (|r|_inf, t.(y - y_pred), dy, z, J_y): dy solves [J_y; t] dy = -[r; arc], z
        solves [J_y; t] z = e_last (the tangent at y, oriented by t . z = 1). Doing the bordered
        solve inside the Function saves the NumPy stacking and solver overhead, which was as
        large as the Jacobian evaluation itself on small systems.
        """
        if self._step is None:
            self._step = _step_evaluator(self.hb, self._along_lambda)
        self.hb.n_jacobian += 1
        nr, arc, sol, J = self._step(y, t, y_pred, self.base, self.dir)
        n1 = self.n + 1
        return float(nr[0]), float(arc[0]), sol[:n1], sol[n1:], J.reshape(self.n, n1, order="F")


_STEP_CACHE: dict = {}


def _step_evaluator(hb: HarmonicBalance, along_lambda: bool):
    """Evaluator of the fused corrector step for this HB shape (built once per process)."""
    import casadi as ca
    from gearhbm.numerics.hbm import _Evaluator
    key = (hb.model.shape, hb.R, hb.Q, hb.m, hb.aft, along_lambda)
    f = _STEP_CACHE.get(key)
    n, m = hb.n, hb.model.layout.size
    if f is None:
        y, t, yp = (ca.MX.sym(nm, n + 1) for nm in ("y", "t", "yp"))
        base, d = ca.MX.sym("base", m), ca.MX.sym("dir", m)
        P = base + y[n] * d
        if along_lambda:      # d r / d Lambda in closed form
            r, Jx, jl = hb._f_jac_lam(y[:n], P)
        else:
            r, Jx, jl = hb._f_jac(y[:n], P, d)
        Jy = ca.horzcat(Jx, jl)
        arc = ca.dot(t, y - yp)
        rhs = ca.horzcat(-ca.vertcat(r, arc), ca.vertcat(ca.DM.zeros(n), 1.0))
        # CasADi's own dense QR: always available (no plugin to load) and stable near folds.
        sol = ca.solve(ca.vertcat(Jy, t.T), rhs, "qr")
        f = ca.Function("hb_corrector_step", [y, t, yp, base, d],
                        [ca.norm_inf(r), arc, ca.vec(sol), Jy])
        _STEP_CACHE[key] = f
    return _Evaluator(f, [n + 1, n + 1, n + 1, m, m], [1, 1, 2 * (n + 1), n * (n + 1)])


def _newton(prob: _Problem, y0, t, y_pred, opts: ContinuationOptions):
    """Newton on [r; t.(y - y_pred)] = 0.

    Returns (y, J_y, tangent, iterations) or raises ConvergenceError; the unit tangent belongs
    to the returned J_y and is oriented like t.
    """
    y = y0.copy()
    history = []
    tiny = 0.1 * opts.tol ** 0.5
    nr = math.inf
    for it in range(opts.max_newton + 1):
        nr, arc, dy, z, J = prob.step(y, t, y_pred)
        if not math.isfinite(nr):
            break
        history.append(nr)
        if it >= 3 and nr > 0.5 * history[-3]:
            break  # not converging: a smaller step is cheaper than more iterations
        if nr <= opts.tol and abs(arc) <= max(opts.tol, 1e-12):
            return y, J, _unit(z), it
        if it == opts.max_newton or not math.isfinite(float(dy.sum())):
            break   # iteration limit, or a singular bordered matrix
        y = y + dy
        if np.max(np.abs(dy)) <= tiny:
            # Quadratic convergence: the step was tiny, so the Jacobian at the previous iterate
            # serves the tangent; the residual itself is still re-checked (cheaper than r and J).
            nr = float(np.max(np.abs(prob.hb.residual(y[:-1], prob.P(y[-1])))))
            if nr <= opts.tol:
                return y, J, _unit(z), it + 1
    raise ConvergenceError(f"corrector: residual {nr:.2e} after {it} iterations")


def _unit(z):
    return z / math.sqrt(float(z @ z))


class _CasadiCorrector:
    """casadi.rootfinder or nlpsol(ipopt) on the same extended system (built once per problem)."""

    def __init__(self, prob: _Problem, kind: str, opts: ContinuationOptions):
        import casadi as ca
        x, P, res = prob.hb.symbolic
        n = prob.n
        y = ca.MX.sym("y", n + 1)
        par = ca.MX.sym("par", 2 * len(prob.base) + 2 * (n + 1))
        m = len(prob.base)
        base, d = par[:m], par[m:2 * m]
        yp, t = par[2 * m:2 * m + n + 1], par[2 * m + n + 1:]
        rfun = ca.Function("r", [x, P], [res])
        eqs = ca.vertcat(rfun(y[:n], base + y[n] * d), ca.dot(t, y - yp))
        self.kind, self.prob, self.opts = kind, prob, opts
        if kind == "rootfinder":
            g = ca.Function("aug", [y, par], [eqs])
            self.solver = ca.rootfinder("corrector", "newton", g,
                                        {"abstol": opts.tol * 1e-2, "max_iter": opts.max_newton,
                                         "error_on_fail": False})
        else:
            nlp = {"x": y, "p": par, "f": 0.5 * ca.sumsqr(y - yp), "g": eqs}
            self.solver = ca.nlpsol("corrector", "ipopt", nlp,
                                    {"ipopt.print_level": 0, "print_time": False,
                                     "ipopt.tol": opts.tol * 1e-2, "ipopt.max_iter": 50 * opts.max_newton,
                                     "ipopt.sb": "yes"})

    def __call__(self, y0, t, y_pred):
        par = np.concatenate([self.prob.base, self.prob.dir, y_pred, t])
        if self.kind == "rootfinder":
            y = np.asarray(self.solver(y0, par)).ravel()
        else:
            sol = self.solver(x0=y0, p=par, lbg=0, ubg=0)
            y = np.asarray(sol["x"]).ravel()
        it = int(self.solver.stats().get("iter_count", 0))
        # Never trust the success flag alone (casadi issue 3737): re-check the residual.
        r, J = self.prob.eval(y)
        if not (np.all(np.isfinite(y)) and np.max(np.abs(r)) <= 10 * self.opts.tol
                and abs(t @ (y - y_pred)) <= 1e-8):
            raise ConvergenceError(f"{self.kind} corrector: residual {np.max(np.abs(r)):.2e}")
        return y, J, _tangent(J, t), it


def _tangent(J, t_prev):
    """Unit null vector of J (n x n+1), oriented like t_prev."""
    Ja = np.vstack([J, t_prev[None, :]])
    t = np.linalg.solve(Ja, np.concatenate([np.zeros(J.shape[0]), [1.0]]))
    t /= np.linalg.norm(t)
    return t if t @ t_prev >= 0 else -t


def _bp_test(J, t):
    return float(np.sign(np.linalg.det(np.vstack([J, t[None, :]]))))


def continuation(hb: HarmonicBalance, parameter: str = "Lambda", start: float = 0.2,
                 stop: float = 2.6, *, options: ContinuationOptions | None = None,
                 stability=None, P0=None, x0=None, Lambda: float | None = None,
                 tangent=None, progress=None) -> Branch:
    """Follow a branch of periodic solutions from ``start`` to ``stop`` in ``parameter``.

    Parameters
    ----------
    hb : HarmonicBalance
    parameter : "Lambda" or any name of the model's parameter vector or its aliases
        (kappa, phase, b, damping_scale, load_scale, W12, f1, ...).
    start, stop : parameter range; the branch starts at ``start`` and ends when it crosses ``stop``
        (or leaves the range backwards, or a limit is hit: see ``Branch.status``).
    stability : FloquetOptions or None (no stability).
    P0 : parameter vector for the other parameters (default: the model's, at ``Lambda``).
    x0 : starting coefficients (default: static equilibrium).
    Lambda : the fixed mesh frequency when ``parameter`` is not Lambda.
    tangent : initial direction in (x, lam) space (length n + 1) instead of "increasing lam";
        branch switching starts on the old branch's solution with the new branch's direction.
    progress : callable(value, npoints) called after every accepted step.
    """
    opts = options or ContinuationOptions()
    for name, v in (("continuation.start", start), ("continuation.stop", stop)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(name, v, "a finite number")
    if start == stop:
        raise ConfigError("continuation.stop", stop, f"a value different from start = {start}")
    model, layout = hb.model, hb.model.layout
    if P0 is None:
        if parameter not in ("Lambda", "Omega") and Lambda is None:
            raise ConfigError("continuation.Lambda", Lambda, f"a fixed mesh frequency > 0 when continuing in {parameter!r}")
        P0 = model.P(Lambda if Lambda is not None else start)
    base, direction = layout.path(parameter, P0)
    prob = _Problem(hb, base, direction)
    if parameter in ("Lambda", "Omega") and not (start > 0 and stop > 0):
        raise ConfigError("continuation.start", start, "Lambda > 0 at both ends of the range")

    floq = None
    if stability is not None:
        from gearhbm.numerics.floquet import Floquet
        floq = Floquet(model, hb.R, period_multiple=hb.m, options=stability)

    t0 = time.perf_counter()
    sol = hb.solve(P=prob.P(start), x0=x0, tol=opts.tol, raise_on_failure=False)
    if not sol.success:
        raise ContinuationError(f"no starting solution at {parameter} = {start}: {sol.message}")
    y = np.concatenate([sol.x, [start]])
    sgn = 1.0 if stop > start else -1.0
    r, J = prob.eval(y)
    if tangent is None:
        e = np.zeros(len(y))
        e[-1] = sgn
        t = _tangent(J, e)
    else:
        t = np.asarray(tangent, dtype=float).ravel()
        if t.shape != y.shape or not np.all(np.isfinite(t)) or not np.linalg.norm(t) > 0:
            raise ConfigError("continuation.tangent", t.shape, f"a finite nonzero vector of length {len(y)}")
        t = t / np.linalg.norm(t)
    corrector = _newton if opts.corrector == "newton" else _CasadiCorrector(prob, opts.corrector, opts)

    def correct(y_start, t_ref, y_pred):
        if opts.corrector == "newton":
            return _newton(prob, y_start, t_ref, y_pred, opts)
        return corrector(y_start, t_ref, y_pred)

    rows = _Rows(hb, prob, floq)
    rows.add(y, J, 0, 0.0)
    y_first, t_first, travelled = y.copy(), t.copy(), 0.0
    special = []
    ds = opts.ds
    status, message = "completed", ""
    margin = 1e-9 * max(1.0, abs(stop))
    try:
        steps = 0
        while True:
            if steps >= opts.max_steps:
                status, message = "max_steps", f"stopped after {opts.max_steps} steps (continuation.max_steps)"
                break
            y_pred = y + ds * t
            try:
                y_new, J_new, t_new, nit = correct(y_pred, t, y_pred)
                # The exact dead zone makes the branch only piecewise smooth: at a genuine corner
                # the angle does not shrink with ds, so below 16 ds_min the step is accepted.
                angle = math.degrees(math.acos(min(1.0, abs(float(t_new @ t)))))
                if angle > opts.max_angle and ds > 16 * opts.ds_min:
                    raise ConvergenceError(f"tangent turned by {angle:.0f} degrees")
            except (ConvergenceError, np.linalg.LinAlgError) as err:
                ds *= 0.5
                if ds < opts.ds_min:
                    status = "step_too_small"
                    message = (f"step below ds_min = {opts.ds_min:g} at {parameter} = {y[-1]:.6g}: {err}")
                    break
                continue
            steps += 1
            # Crossing the end of the range: land exactly on it and stop.
            lam_new = y_new[-1]
            if (lam_new - stop) * sgn > margin:
                frac = (stop - y[-1]) / (lam_new - y[-1]) if lam_new != y[-1] else 1.0
                try:
                    y_end = _land(prob, y, t, y_new, stop, opts)
                    _, J_end = prob.eval(y_end)
                    new_special = rows.detect(y, t, J, y_end, _tangent(J_end, t), J_end, correct, opts, ds * frac)
                    rows.add(y_end, J_end, nit, ds * frac)
                    special += new_special
                except (ConvergenceError, np.linalg.LinAlgError):
                    pass
                break
            special += rows.detect(y, t, J, y_new, t_new, J_new, correct, opts, ds)
            rows.add(y_new, J_new, nit, ds)
            travelled += float(np.linalg.norm(y_new - y))
            closed = _passes_start(y, y_new, y_first, t_first, t_new, travelled)
            y, t, J = y_new, t_new, J_new
            if closed:
                status = "closed_loop"
                message = f"the branch closed on itself after {rows.n} points (a loop or an isola)"
                break
            # Behind the start: with the default tangent the branch turned back; with a given
            # tangent (branch switching) it may go either way, so allow one range length.
            behind = 1e-6 * max(1.0, abs(start)) if tangent is None else abs(stop - start)
            if (y[-1] - start) * sgn < -behind:
                status, message = "left_range", f"branch turned back past start at {parameter} = {y[-1]:.6g}"
                break
            if nit <= opts.newton_fast:
                ds = min(ds * 1.5, opts.ds_max)
            elif nit >= opts.newton_slow:
                ds = max(ds * 0.6, opts.ds_min)
            if progress is not None:
                progress(float(y[-1]), rows.n)
    except KeyboardInterrupt:
        special += rows.finish(correct, replace(opts, locate=False))   # stop soon: bracket only
        br = rows.branch(parameter, special, "interrupted", "interrupted by the user", t0)
        raise ContinuationInterrupted(br) from None
    special += rows.finish(correct, opts)
    return rows.branch(parameter, special, status, message, t0)


def _passes_start(y_a, y_b, y_first, t_first, t_b, travelled) -> bool:
    """True when the step a -> b runs through the first point again in the first direction.

    A closed branch (a period-2 loop between two period doublings, an isola) would otherwise be
    traced again and again until max_steps.
    """
    seg = y_b - y_a
    L2 = float(seg @ seg)
    if L2 == 0 or travelled < 8 * L2 ** 0.5:
        return False
    s = min(1.0, max(0.0, float((y_first - y_a) @ seg) / L2))
    dist = float(np.linalg.norm(y_a + s * seg - y_first))
    return dist < 0.25 * L2 ** 0.5 and float(t_b @ t_first) > 0.5


def _land(prob, y, t, y_over, target, opts):
    """Solve at lam = target exactly, starting from the interpolation between y and y_over."""
    frac = (target - y[-1]) / (y_over[-1] - y[-1])
    yg = y + frac * (y_over - y)
    e = np.zeros(len(y))
    e[-1] = 1.0
    yp = yg.copy()
    yp[-1] = target
    return _newton(prob, yp, e, yp, opts)[0]


class _Rows:
    """Accumulates branch points and evaluates test functions (stability, folds, branch points).

    Folds and branch points are detected step by step; stability is decided after the branch
    is traced (``finish``): the Floquet multipliers of all points come from one batched CasADi
    call spread over the cores, then every step whose number of unstable multipliers changes is
    located exactly as it would have been inline (same bracket, same corrector).
    """

    def __init__(self, hb, prob, floq):
        self.hb, self.prob, self.floq = hb, prob, floq
        self.y, self.mu, self.lio, self.stable, self.nit, self.ds = [], [], [], [], [], []
        self.steps = []          # (index of a, ya, ta, ds, fold point of the step or None)
        self.n = 0
        self._bp_last = None

    def stability(self, y):
        if self.floq is None:
            return None
        return self.floq.analyse_trusted(y[:-1], self.prob.P(y[-1]))

    def add(self, y, J, nit, ds):
        self.y.append(y.copy())
        self.nit.append(nit)
        self.ds.append(ds)
        self.n += 1

    def _bp_sign(self, y, J, t):
        """sign det([J; t]) at y, remembered for the next step (each point is 'b', then 'a')."""
        if self._bp_last is not None and np.array_equal(self._bp_last[0], y):
            return self._bp_last[1]
        sg = _bp_test(J, t)
        self._bp_last = (y.copy(), sg)
        return sg

    def _n_unstable(self, fr):
        return int(np.sum(np.abs(fr.multipliers) > 1 + self.floq.options.unstable_tol))

    def detect(self, ya, ta, Ja, yb, tb, Jb, correct, opts, ds):
        """Folds and branch points between the accepted points a (the last row) and b."""
        out = []
        index = self.n - 1
        # A tangent with (numerically) no lam component, e.g. the vertical start of a switched
        # branch, flips sign by rounding: that is not a fold.
        fold = ta[-1] * tb[-1] < 0 and min(abs(ta[-1]), abs(tb[-1])) > 1e-12
        if fold:
            out.append(self._locate("fold", ya, ta, ds, correct, opts, lambda y, J, t: t[-1], index))
        if not fold and self._bp_sign(ya, Ja, ta) != self._bp_sign(yb, Jb, tb):
            out.append(self._locate("branch_point", ya, ta, ds, correct, opts,
                                    lambda y, J, t: np.linalg.det(np.vstack([J, t[None, :]])), index))
        if self.floq is not None:     # what finish() needs to locate a stability change here
            self.steps.append((index, ya.copy(), ta.copy(), ds, out[0] if fold else None))
        return out

    def finish(self, correct, opts):
        """Floquet multipliers of every row, then the stability changes between rows (list).

        With ``opts.locate`` false (also an interrupted run) the changes are bracketed only.
        """
        if self.floq is None or not self.y:
            return []
        from gearhbm.numerics.floquet import classify_crossing, crossing_between
        Y = np.array(self.y)
        frs = self.floq.analyse_batch(Y[:, :-1], [self.prob.P(l) for l in Y[:, -1]])
        self.mu = [f.multipliers for f in frs]
        self.lio = [f.liouville_error for f in frs]
        self.stable = [f.stable for f in frs]
        out = []
        tol = self.floq.options.unstable_tol
        for index, ya, ta, ds, fold_point in self.steps:
            fa, fb = frs[index], frs[index + 1]
            na, nb = self._n_unstable(fa), self._n_unstable(fb)
            if na == nb:
                continue
            if fold_point is not None and crossing_between(fa.multipliers, fb.multipliers, tol) == "fold":
                fold_point.multiplier = complex(1.0)   # a real multiplier through +1 at the fold
                continue
            k = min(na, nb)  # index (descending modulus) of the multiplier that crosses

            def psi(y, J, t, k=k):
                mu = self.stability(y).multipliers
                return float(np.sort(np.abs(mu))[::-1][k] - 1 - tol)
            sp = self._locate("stability", ya, ta, ds, correct, opts, psi, index)
            if sp.located:
                fr = self.stability(np.concatenate([sp.x, [sp.param]]))
                mu = fr.multipliers[np.argmin(np.abs(np.abs(fr.multipliers) - 1))]
            else:
                # Only bracketed: the crossing multiplier is the one outside the unit circle
                # nearest to it at the unstable end (as in crossing_between).
                mus = (fb if nb > na else fa).multipliers
                outside = mus[np.abs(mus) > 1 + tol]
                mu = outside[np.argmin(np.abs(outside))]
            kind = classify_crossing(mu)
            sp.multiplier = complex(mu)
            if kind == "fold":
                if fold_point is not None:
                    fold_point.multiplier = complex(mu)
                    continue  # the same event as the located fold
                kind = "branch_point"
            sp.kind = kind
            out.append(sp)
        return out

    def _locate(self, kind, ya, ta, ds, correct, opts, test, index):
        """The special point where `test` changes sign in the step (ya, ta, ds): refined when
        ``opts.locate`` (and the refinement converges), else the step's first point."""
        def at(s, near):
            yn, sn, tn = near
            yp = ya + s * ta
            y, J, t, _ = correct(yn + (s - sn) * tn, ta, yp)
            return y, t, float(test(y, J, t))
        y, located = ya, False
        if opts.locate:
            try:
                y, located = self._refine(ya, ta, ds, opts, test, at)
            except (ConvergenceError, np.linalg.LinAlgError):
                y, located = ya, False
        return SpecialPoint(kind=kind, index=index, param=float(y[-1]), x=y[:-1].copy(),
                            rms=paper_rms(_amps(self.hb, y[:-1])), located=located)

    def _refine(self, ya, ta, ds, opts, test, at):
        """Root of `test` on the arclength s in (0, ds): Illinois with a bisection safeguard.

        Every solve stays on the plane ta . (y - ya) = s of the step being refined, and starts
        from the nearer bracket end moved along its own tangent: one Newton step instead of
        two or three from ya + s ta. The exact dead zone makes the HB Jacobian (so the fold and
        branch-point tests) piecewise constant in x, so the secant can creep; secant steps that
        do not halve within two iterations are replaced by bisection (at most ~2 log2
        (ds / locate_tol) solves). Returns (y at the root, located).
        """
        s_lo, s_hi = 0.0, ds
        _, J0 = self.prob.eval(ya)
        t_lo = _tangent(J0, ta)
        f_lo = float(test(ya, J0, t_lo))
        lo = (ya, 0.0, t_lo)
        y_hi, t_hi, f_hi = at(s_hi, (ya, 0.0, ta))
        hi = (y_hi, s_hi, t_hi)
        steps = [abs(s_hi - s_lo)]
        staircase = False
        for _ in range(80):
            if f_lo * f_hi > 0:
                return ya, False
            # On the arclength, not on lam: at a fold lam is stationary while x still moves.
            if abs(s_hi - s_lo) < opts.locate_tol or f_hi == 0:
                return y_hi, True
            s = s_hi - f_hi * (s_hi - s_lo) / (f_hi - f_lo) if f_hi != f_lo else None
            if s is not None and abs(s - s_hi) < 0.5 * opts.locate_tol:
                return y_hi, True     # the secant has converged onto s_hi from one side
            # Superlinear convergence shrinks the steps fast; steps that do not halve within
            # two iterations mean the secant creeps (a jump of the test): bisect instead.
            stalled = staircase or (len(steps) >= 3 and steps[-1] > 0.5 * steps[-3])
            if stalled or s is None or not (min(s_lo, s_hi) < s < max(s_lo, s_hi)):
                s = 0.5 * (s_lo + s_hi)
                steps.clear()
            steps.append(abs(s - s_hi))
            near = lo if abs(s - s_lo) < abs(s - s_hi) else hi
            y_m, t_m, f_m = at(s, near)
            if f_m * f_hi < 0:
                s_lo, f_lo, lo = s_hi, f_hi, hi
            else:
                # Two values on one side equal to 1 %: the test is a staircase (a fold of
                # the exact dead zone sits where a sample crosses the clearance), so the
                # secant carries no information and bisection is the fastest rule.
                staircase = staircase or abs(f_m - f_hi) <= 0.01 * abs(f_m)
                f_lo *= 0.5   # Illinois: the same end kept, so the secant moves off it
            s_hi, y_hi, f_hi, hi = s, y_m, f_m, (y_m, s, t_m)
        return y_hi, True

    def branch(self, parameter, special, status, message, t0) -> Branch:
        Y = np.array(self.y)
        has_f = self.floq is not None and len(self.mu) == len(self.y)
        return Branch(
            parameter=parameter, param=Y[:, -1], x=Y[:, :-1], n_mesh=self.hb.n_mesh,
            harmonics=self.hb.R, period_multiple=self.hb.m, ratio_den=self.hb.q,
            stable=np.array(self.stable) if has_f else None,
            multipliers=np.array(self.mu) if has_f else None,
            liouville_error=np.array(self.lio) if has_f else None,
            contact=self.hb.contact_many(Y[:, :-1], [self.prob.P(l) for l in Y[:, -1]]),
            n_newton=np.array(self.nit), ds=np.array(self.ds),
            special_points=_merge_near_folds(sorted(special, key=lambda s: s.index)),
            status=status, message=message or "reached the end of the range",
            meta={"time_points": self.hb.Q, "smoothing": self.hb.model.smoothing,
                  "wall_time": time.perf_counter() - t0, "points": len(self.y)},
        )


def _amps(hb, x):
    from gearhbm import fourier
    return fourier.amplitudes(np.asarray(x).reshape(hb.n_mesh, hb.nc))


def _merge_near_folds(points, rows: int = 3, dparam: float = 0.01):
    """Fold the +1 events that belong to a nearby fold into it.

    At a fold a real multiplier passes +1 and det([J; t]) may flip; with the exact dead zone and
    a truncated basis, the Floquet crossing of the HB orbit and the HB fold do not coincide
    exactly (measured 0.005 apart at R = 3 on the Fig. 2 case), so a "branch_point" a few rows
    from a fold is the same event, not a symmetry-breaking bifurcation.
    """
    folds = [p for p in points if p.kind == "fold"]
    out = []
    for p in points:
        if p.kind == "branch_point":
            near = [f for f in folds if abs(f.index - p.index) <= rows or abs(f.param - p.param) <= dparam]
            if near:
                f = min(near, key=lambda f: abs(f.param - p.param))
                if f.multiplier is None and p.multiplier is not None:
                    f.multiplier = p.multiplier
                continue
        out.append(p)
    return out
