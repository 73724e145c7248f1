"""The design NLP: IPOPT on the harmonic-balance equations of one model (:class:`DesignProblem`).

The problem (:class:`DesignProblem`): choose design variables d (see :mod:`gearhbm.design`) within
bounds to minimize a response objective over an operating band [Lambda_min, Lambda_max]:

* ``measure = "peak"``: max over the band of the response y (epigraph: min s s.t. y <= s);
* ``measure = "average"``: the mean of y over a uniform grid of the band.

The response y is ``p1_rms``, ``p2_rms``, ``max`` (both meshes: every p_l rms <= s) or
``weighted`` (w . p_rms), the paper's rms over ``rms_harmonics`` harmonics.

The NLP (:meth:`DesignProblem.build_nlp`), solved with ``casadi.nlpsol("ipopt")``, has as unknowns
d, s, the HB coefficients x_k at grid frequencies Lambda_k and, for every resonance peak, a
peak-tracking block (x_p, Lambda_p, mu_p): the maximum of y along the branch, by its KKT
conditions (an adjoint-bordered extended system, regular at folds, unlike the implicit-function
form grad y . (-J_x^-1 J_Lambda) = 0):

    r(x_p, P(d, Lambda_p)) = 0,   grad_x y(x_p) + J_x^T mu_p = 0,   mu_p . dr/dLambda = 0.

A fixed grid misses a sharp peak between two frequencies; the tracked peak does not. Every
residual and derivative comes from the same CasADi Function of the HB residual (x, P) with
P = P(d, Lambda), so IPOPT gets exact derivatives by AD.

The NLP only knows the solutions it is warm-started on: the max-response stable solution per
frequency from a continuation at the start design (the jump-up branch near resonances). Its
optimum is therefore verified (:func:`verify_design`): a full continuation with Floquet
stability and NI sweeps up and down. The verified objective is the max over the band of every
stable HB solution and of the NI responses; that, not the NLP's value, is what is reported.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from gearhbm.design.objective import NlpOptions, Objective
from gearhbm.design.records import EvalCounter, NlpResult, WarmStart
from gearhbm.design.space import DesignSpace
from gearhbm.errors import ConfigError, ConvergenceError
from gearhbm.results.records import rms_bins

_TINY = 1e-12          # inside sqrt(rms^2 + tiny): y stays differentiable at rest


class DesignProblem:
    """An optimization problem on one HB discretization of one model."""

    def __init__(self, hb, space: DesignSpace, objective: Objective, nlp: NlpOptions | None = None,
                 continuation_range: tuple | None = None, continuation_options=None, stability=None):
        self.hb, self.space, self.objective = hb, space, objective
        self.nlp_options = nlp or NlpOptions()
        lo, hi = objective.band
        self.cont_range = tuple(continuation_range or (lo, hi))
        if not (self.cont_range[0] <= lo and self.cont_range[1] >= hi):
            raise ConfigError("continuation.start", list(self.cont_range),
                              f"a range containing the band [{lo:g}, {hi:g}]")
        self.cont_options = continuation_options
        if stability is None:
            from gearhbm.numerics.floquet import FloquetOptions
            stability = FloquetOptions()
        self.stability = stability
        L = hb.n_mesh
        self.W = objective.weight_rows(L)
        self.counter = EvalCounter(hb)
        self._build_functions()

    # --- symbolic pieces ----------------------------------------------------------------------
    def _rms_sq(self, x):
        """rms^2 of every mesh (list of expressions) from HB coefficients, over the orders that
        Branch.rms sums (the paper's for n_l = 1; mesh orders otherwise)."""
        nc, hb = self.hb.nc, self.hb
        bins = rms_bins(hb.model.params.rms_grid(), hb.n_mesh, self.objective.rms_harmonics, hb.m, hb.R)
        out = []
        for i, orders in enumerate(bins):
            idx = [i * nc + 2 * r - 1 for r in orders]
            idx += [j + 1 for j in idx]
            out.append(ca.sumsqr(x[idx]))
        return out

    def _responses(self, x):
        rms = ca.vertcat(*[ca.sqrt(s + _TINY) for s in self._rms_sq(x)])
        return ca.mtimes(ca.DM(self.W), rms), rms

    def _build_functions(self):
        xs, Ps, res = self.hb.symbolic
        n = self.hb.n
        self.rfun = ca.Function("hb_r", [xs, Ps], [res])
        x = ca.MX.sym("x", n)
        d = ca.MX.sym("d", self.space.n)
        lam = ca.MX.sym("Lambda")
        P = self.space.P(d, lam)
        r = self.rfun(x, P)
        y, rms = self._responses(x)
        self.yfun = ca.Function("y", [x], [y, rms])
        self.gyfun = ca.Function("gy", [x], [ca.jacobian(y, x)])
        Jx, Jd, Jl = ca.jacobian(r, x), ca.jacobian(r, d), ca.jacobian(r, lam)
        # dy/dd on the solution manifold at fixed Lambda (implicit function theorem).
        dxdd = -ca.solve(Jx, Jd)
        self.grad_point = ca.Function("grad_point", [x, d, lam], [y, ca.mtimes(ca.jacobian(y, x), dxdd)])
        self.Pfun = ca.Function("P", [d, lam], [P])
        self.peak_parts = ca.Function("peak_parts", [x, d, lam], [r, Jx, Jl, Jd])

    def peak_equations(self, z, d, row: int):
        """Residual of the peak system in z = (x, Lambda, mu) (MX or numeric)."""
        n = self.hb.n
        x, lam, mu = z[:n], z[n], z[n + 1:]
        r, Jx, Jl, _ = self.peak_parts(x, d, lam)
        gy = self.gyfun(x)[row, :].T
        return ca.vertcat(r, gy + ca.mtimes(Jx.T, mu), ca.dot(mu, Jl))

    def _peak_function(self, row):
        n = self.hb.n
        z = ca.MX.sym("z", 2 * n + 1)
        d = ca.MX.sym("d", self.space.n)
        F = self.peak_equations(z, d, row)
        return ca.Function("peak", [z, d], [F, ca.jacobian(F, z), ca.jacobian(F, d)])

    # --- numeric helpers ----------------------------------------------------------------------
    def P(self, d, Lambda) -> np.ndarray:
        return np.asarray(self.Pfun(d, Lambda)).ravel()

    def response(self, x) -> np.ndarray:
        """y per response row and rms per mesh of one solution."""
        y, rms = self.yfun(x)
        return np.asarray(y).ravel(), np.asarray(rms).ravel()

    def solve_point(self, d, Lambda, x0):
        sol = self.hb.solve(P=self.P(d, Lambda), x0=x0, on_failure="record")
        return sol.x if sol.success else None

    def solve_peak(self, d, row, x0, lam0, mu0=None, tol=1e-10, max_iter=30):
        """Newton on the peak system; returns (x, Lambda, mu) or raises ConvergenceError."""
        if not hasattr(self, "_peakf"):
            self._peakf = {}
        if row not in self._peakf:
            self._peakf[row] = self._peak_function(row)
        f = self._peakf[row]
        n = self.hb.n
        if mu0 is None:
            mu0 = self.initial_mu(d, row, x0, lam0)
        z = np.concatenate([x0, [lam0], mu0])
        for _ in range(max_iter):
            F, J, _ = f(z, d)
            F, J = np.asarray(F).ravel(), np.asarray(J)
            self.counter.extra_residual += 1
            self.counter.extra_jacobian += 1
            if np.max(np.abs(F)) < tol:
                return z[:n], float(z[n]), z[n + 1:]
            dz = np.linalg.lstsq(J, -F, rcond=None)[0]
            z = z + dz
        raise ConvergenceError(f"peak system: residual {np.max(np.abs(F)):.2e} after {max_iter} iterations")

    def initial_mu(self, d, row, x, lam):
        """Least-squares adjoint: J_x^T mu = -grad y (exact at a peak)."""
        _, Jx, Jl, _ = self.peak_parts(x, d, lam)
        g = self._grad_y(x)[row]
        A = np.vstack([np.asarray(Jx).T, np.asarray(Jl).T])
        rhs = np.concatenate([-g, [0.0]])
        return np.linalg.lstsq(A, rhs, rcond=None)[0]

    def _grad_y(self, x):
        return np.asarray(self.gyfun(x))

    def peak_gradient(self, d, x, lam, mu) -> np.ndarray:
        """d y_peak / d d by the envelope theorem: mu . dr/dd at the peak."""
        _, _, _, Jd = self.peak_parts(x, d, lam)
        return np.asarray(Jd).T @ mu

    # --- warm start -----------------------------------------------------------------------------
    def continuation_at(self, d, progress=None, coarse=False):
        """Branch over the continuation range at design d, with Floquet stability.

        coarse: the warm start of the "peaks" formulation, over the band only (plus 0.02 on
        each side) with large steps; it only has to find the peaks and their stability.
        """
        from gearhbm.numerics.continuation import ContinuationOptions, continuation
        lo, hi = self.cont_range
        opts = self.cont_options
        if coarse:
            o = self.nlp_options
            blo, bhi = self.objective.band
            lo, hi = max(lo, blo - 0.05), min(hi, bhi + 0.02)
            opts = ContinuationOptions(ds=0.05, ds_max=o.warm_ds_max, tol=o.warm_tol, locate=False, max_angle=30)
        return continuation(self.hb, "Lambda", lo, hi, options=opts, stability=self.stability,
                            P0=self.P(d, lo), progress=progress)

    def grid(self) -> np.ndarray:
        lo, hi = self.objective.band
        return np.linspace(lo, hi, self.nlp_options.grid_points)

    def branch_solutions(self, branch, d, Lambda, stable_only=True):
        """Every solution of the branch at one frequency (interpolated, then Newton-polished)."""
        lam, X = np.asarray(branch.param), np.asarray(branch.x)
        st = np.ones(len(lam), bool) if branch.stable is None else np.asarray(branch.stable, bool)
        out = []
        for i in range(len(lam) - 1):
            if (lam[i] - Lambda) * (lam[i + 1] - Lambda) > 0 or lam[i] == lam[i + 1]:
                continue
            if stable_only and not (st[i] and st[i + 1]):
                continue
            w = (Lambda - lam[i]) / (lam[i + 1] - lam[i])
            x = self.solve_point(d, Lambda, X[i] + w * (X[i + 1] - X[i]))
            if x is not None and not any(np.max(np.abs(x - o)) < 1e-6 for o in out):
                out.append(x)
        return out

    def branch_peaks(self, branch, row: int):
        """Start rows of the resonance peaks of response `row` inside the band.

        Local maxima of y along the whole branch (the maximum along the curve can sit a little
        past where stability is lost, near a fold) with a stable point within 0.02 in Lambda.
        """
        lo, hi = self.objective.band
        lam = np.asarray(branch.param)
        y = np.array([self.response(x)[0][row] for x in branch.x])
        st = np.ones(len(lam), bool) if branch.stable is None else np.asarray(branch.stable, bool)
        near = lambda i: any(st[j] and abs(lam[j] - lam[i]) < 0.02 for j in range(max(i - 30, 0), i + 31)
                             if j < len(lam))
        peaks_only = self.nlp_options.formulation == "peaks"   # coarse branch: keep unstable peaks
        cand = [i for i in range(1, len(lam) - 1) if y[i] >= y[i - 1] and y[i] >= y[i + 1]
                and lo < lam[i] < hi and (peaks_only or near(i))]
        cand.sort(key=lambda i: -y[i])
        keep = []
        for i in cand:
            if all(abs(lam[i] - lam[j]) > 0.5 * self.nlp_options.peak_window for j in keep):
                keep.append(i)
        return keep[: self.nlp_options.max_peaks]

    def warm_start(self, d, branch=None, progress=None) -> WarmStart:
        """Grid solutions on the max-response stable branch and the peaks, from a continuation."""
        d = np.asarray(d, dtype=float)
        peaks_only = self.nlp_options.formulation == "peaks"
        if branch is None:
            branch = self.continuation_at(d, progress=progress, coarse=peaks_only)
        lams, X, dropped = [], [], []
        for lam in (self.objective.band if peaks_only else self.grid()):
            sols = self.branch_solutions(branch, d, lam)
            if not sols:
                dropped.append(float(lam))     # no stable period-1 motion here: NI covers it
                continue
            X.append(max(sols, key=lambda x: float(np.max(self.response(x)[0]))))
            lams.append(lam)
        peaks = []
        if self.nlp_options.track_peaks:
            for row in range(len(self.W)):
                for i in self.branch_peaks(branch, row):
                    lam0 = float(branch.param[i])
                    try:
                        x, lam, mu = self.solve_peak(d, row, np.asarray(branch.x[i]), lam0)
                    except (ConvergenceError, np.linalg.LinAlgError):
                        continue
                    lo, hi = self.objective.band
                    if abs(lam - lam0) < self.nlp_options.peak_window and lo <= lam <= hi:
                        peaks.append((row, x, lam, mu, lam0))
        bias = self.peak_bias(branch, peaks) if peaks_only else [0.0] * len(peaks)
        if peaks_only and peaks:
            # Only the peaks that can set the max: the small ones stay far below it.
            vals = [self.response(p[1])[0][p[0]] + b for p, b in zip(peaks, bias)]
            keep = [k for k, v in enumerate(vals) if v >= self.nlp_options.peak_fraction * max(vals)]
            peaks, bias = [peaks[k] for k in keep], [bias[k] for k in keep]
        return WarmStart(d=d, Lambdas=np.array(lams), X=np.array(X), peaks=peaks, branch=branch,
                         dropped=dropped, bias=bias)

    def peak_bias(self, branch, peaks, window: float | None = None) -> list:
        """Per tracked peak: (largest stable y_row within +-window of it on the branch) - y_row(peak).

        The peak system finds the maximum of y along the solution curve. Near a jump that maximum
        lies past the point where the upper branch loses stability (a fold or, on this train, a
        secondary bifurcation just before it), so it overestimates what a run-up meets. The
        stable maximum nearby, measured on a continuation, corrects it: the NLP bounds
        y_row(peak) + bias by s, and every verification refreshes the bias (an output-corrected
        model in a trust region). 0 when the peak itself is stable or nothing stable is near.
        """
        if branch is None or branch.stable is None:
            return [0.0] * len(peaks)
        w = self.nlp_options.peak_window if window is None else window
        lam = np.asarray(branch.param)
        st = np.asarray(branch.stable, bool)
        Y = np.array([self.response(x)[0] for x in branch.x])
        out = []
        for (row, x, lp, mu, *_ ) in peaks:
            yp = float(self.response(x)[0][row])
            near = int(np.argmin(np.abs(lam - lp) + np.max(np.abs(np.asarray(branch.x) - x), axis=1)))
            if st[near]:                  # the peak is on a stable segment: exact, no correction
                out.append(0.0)
                continue
            m = st & (np.abs(lam - lp) <= w)
            out.append(min(float(np.max(Y[m, row])) - yp, 0.0) if m.any() else 0.0)
        return out

    # --- the NLP --------------------------------------------------------------------------------
    def build_nlp(self, ws: WarmStart, radius: float | None = None):
        """(nlp dict, x0, lbx, ubx, lbg, ubg, unpack) for casadi.nlpsol.

        radius: trust region, the design may move by radius * (upper - lower) from ws.d and
        every HB coefficient by radius * x_radius; None = the full bounds.
        """
        n, nd, N = self.hb.n, self.space.n, len(ws.Lambdas)
        obj = self.objective
        d, s = ca.MX.sym("d", nd), ca.MX.sym("s")
        X = ca.MX.sym("X", n, N)
        Pk = ca.horzcat(*[self.Pfun(d, lam) for lam in ws.Lambdas])
        R = self.rfun.map(N)(X, Pk)
        Y, RMS = self.yfun.map(N)(X)
        g, lbg, ubg = [ca.vec(R)], [np.zeros(n * N)], [np.zeros(n * N)]
        if obj.measure == "peak":
            f = s
            g.append(ca.vec(Y - s))
            lbg.append(np.full(Y.numel(), -np.inf))
            ubg.append(np.zeros(Y.numel()))
        else:
            w = np.full(N, 1.0 / max(N - 1, 1))
            w[0] = w[-1] = 0.5 / max(N - 1, 1)
            f = ca.dot(ca.DM(w), Y[0, :].T)
        Z, z0, zlb, zub = [], [], [], []
        bias = list(ws.bias) + [0.0] * (len(ws.peaks) - len(ws.bias))
        for (row, x, lam, mu, lam0) in ws.peaks:
            c = float(bias[len(Z)])
            z = ca.MX.sym(f"peak{len(Z)}", 2 * n + 1)
            Z.append(z)
            F = self.peak_equations(z, d, row)
            g.append(F)
            lbg.append(np.zeros(F.numel()))
            ubg.append(np.zeros(F.numel()))
            yp, rp = self._responses(z[:n])
            if obj.measure == "peak":
                g.append(yp[row] + c - s)
                lbg.append([-np.inf])
                ubg.append([0.0])
            z0.append(np.concatenate([x, [lam], mu]))
            lo, hi = self.objective.band
            b_lo = np.full(2 * n + 1, -np.inf)
            b_hi = np.full(2 * n + 1, np.inf)
            b_lo[n] = max(lo, lam0 - self.nlp_options.peak_window)
            b_hi[n] = min(hi, lam0 + self.nlp_options.peak_window)
            zlb.append(b_lo)
            zub.append(b_hi)
        for name, limit in obj.limits.items():
            i = int(name[1]) - 1
            g.append(RMS[i, :].T - limit)
            lbg.append(np.full(N, -np.inf))
            ubg.append(np.zeros(N))
        dlo, dhi = self.space.bounds()
        xlo, xhi = np.full(n * N, -np.inf), np.full(n * N, np.inf)
        if radius is not None:
            dlo = np.maximum(dlo, ws.d - radius * (dhi - dlo))
            dhi = np.minimum(self.space.bounds()[1], ws.d + radius * (dhi - self.space.bounds()[0]))
            step = radius * self.nlp_options.x_radius
            xlo, xhi = ws.X.ravel() - step, ws.X.ravel() + step
            for k, (row, x, lam, mu, lam0) in enumerate(ws.peaks):
                zlb[k][:n] = x - step
                zub[k][:n] = x + step
        y0 = max([float(np.max(self.response(x)[0])) for x in ws.X] +
                 [float(self.response(p[1])[0][p[0]]) + c for p, c in zip(ws.peaks, bias)])
        w = ca.vertcat(d, s, ca.vec(X), *Z)
        x0 = np.concatenate([ws.d, [y0], ws.X.ravel()] + z0)     # vec(X) stacks the x_k
        lbx = np.concatenate([dlo, [0.0], xlo] + zlb)
        ubx = np.concatenate([dhi, [np.inf], xhi] + zub)
        nlp = {"x": w, "f": f, "g": ca.vertcat(*g)}

        def unpack(v):
            v = np.asarray(v).ravel()
            dd, ss = v[:nd], v[nd]
            XX = v[nd + 1: nd + 1 + n * N].reshape(N, n)
            zs = v[nd + 1 + n * N:].reshape(len(Z), 2 * n + 1) if Z else np.zeros((0, 2 * n + 1))
            return dd, ss, XX, zs
        return nlp, x0, lbx, ubx, np.concatenate(lbg), np.concatenate(ubg), unpack

    def solve_nlp(self, ws: WarmStart, radius: float | None = None) -> NlpResult:
        """IPOPT from the warm start; the residuals are re-checked afterwards."""
        o = self.nlp_options
        nlp, x0, lbx, ubx, lbg, ubg, unpack = self.build_nlp(ws, radius)
        x0 = np.clip(x0, lbx, ubx)
        opts = {"ipopt.print_level": o.print_level, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": o.max_iter, "ipopt.tol": o.tol,
                "ipopt.hessian_approximation": o.hessian}
        t0 = time.perf_counter()
        solver = ca.nlpsol("design", "ipopt", nlp, opts)
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        st = solver.stats()
        wall = time.perf_counter() - t0
        d, s, X, Z = unpack(sol["x"])
        n_pts = len(ws.Lambdas) + len(ws.peaks)
        ng, nj = int(st.get("n_call_nlp_g", 0)), int(st.get("n_call_nlp_jac_g", 0))
        nh = int(st.get("n_call_nlp_hess_l", 0))
        self.counter.nlp_residual += ng * n_pts
        self.counter.nlp_jacobian += (nj + nh) * n_pts
        # Never trust the success flag alone: re-evaluate every HB residual at the optimum.
        worst = max([float(np.max(np.abs(self.hb.residual(x, self.P(d, lam)))))
                     for x, lam in zip(X, ws.Lambdas)] + [0.0])
        status = str(st.get("return_status", "unknown"))
        ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and worst < 1e-6
        if self.objective.measure == "average":
            s = float(sol["f"])
        peaks = [(p[0], z[: self.hb.n], float(z[self.hb.n]), z[self.hb.n + 1:]) for p, z in zip(ws.peaks, Z)]
        return NlpResult(d=d, objective=float(s), status=status, success=ok,
                         iterations=int(st.get("iter_count", 0)), wall_time=wall, grid=ws.Lambdas, X=X,
                         peaks=peaks, stats={"n_call_g": ng, "n_call_jac_g": nj, "n_call_hess_l": nh,
                                             "points": n_pts, "max_residual": worst})


    # --- one start: trust-region sequence of NLPs ------------------------------------------------
    def optimize_from(self, ws: WarmStart, log=None) -> NlpResult:
        """Trust-region NLPs from a warm start: each accepted solution warm-starts the next.

        The exact Hessian of the HB residual misses most of the curvature of the clearance
        (piecewise linear up to the smoothing), so a free IPOPT step can leave the branch; a box
        on d and x keeps every NLP local and the branch followed continuously.
        """
        o = self.nlp_options
        radius = o.trust_radius
        best, total_iter, t0 = None, 0, time.perf_counter()
        for outer in range(o.max_outer):
            res = self.solve_nlp(ws, radius)
            total_iter += res.iterations
            if log:
                log(f"  trust region {outer + 1}: radius {radius:.3g}, {res.status}, objective "
                    f"{res.objective:.6g}, d = {np.round(res.d, 5).tolist()}")
            if not res.success or (best is not None and res.objective > best.objective + 1e-9):
                radius *= 0.5
                if radius < o.min_radius:
                    break
                continue
            lo, hi = self.space.bounds()
            moved = np.max(np.abs(res.d - ws.d) / (hi - lo)) if self.space.n else 0.0
            best = res
            ws = WarmStart(d=res.d, Lambdas=res.grid, X=res.X,
                           peaks=[(p[0], p[1], p[2], p[3], p[2]) for p in res.peaks], bias=ws.bias)
            if moved < 0.5 * radius:      # the optimum is inside the box: converged
                break
            radius = min(2 * radius, o.max_radius)
        if best is None:
            best = res
        best.iterations, best.wall_time = total_iter, time.perf_counter() - t0
        return best
