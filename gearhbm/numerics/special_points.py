"""The points of a branch as it is traced, and its special points: detection and location.

Folds (the lam-component of the tangent changes sign) and branch points (det([J_y; t^T])
changes sign; it does not at a fold) are watched step by step; the Floquet multipliers of all
points are computed after the branch is traced, in one batched call over the cores, and the
stability changes between neighbours are then located the same way. Each detected point is
located by regula falsi (Illinois, with a bisection safeguard) on the arclength of its step.
"""
from __future__ import annotations

import time

import numpy as np

from gearhbm import fourier
from gearhbm.errors import ConvergenceError
from gearhbm.numerics.correctors import unit_tangent_of
from gearhbm.results.records import Branch, SpecialPoint, mesh_order_rms, paper_rms
from gearhbm.results.status import Status


class BranchRecorder:
    """Accumulates branch points and evaluates test functions (stability, folds, branch points).

    Folds and branch points are detected step by step; stability is decided after the branch
    is traced (``finish``): the Floquet multipliers of all points come from one batched CasADi
    call spread over the cores, then every step whose number of unstable multipliers changes is
    located exactly as it would have been inline (same bracket, same corrector).
    """

    def __init__(self, hb, system, floq):
        self.hb, self.system, self.floq = hb, system, floq
        self.y, self.mu, self.lio, self.stable, self.nit, self.ds = [], [], [], [], [], []
        self.steps = []          # (index of a, ya, ta, ds, fold point of the step or None)
        self.n = 0
        self._bp_last = None

    def stability(self, y):
        if self.floq is None:
            return None
        return self.floq.analyse_trusted(y[:-1], self.system.P(y[-1]))

    def add(self, y, J, nit, ds):
        self.y.append(y.copy())
        self.nit.append(nit)
        self.ds.append(ds)
        self.n += 1

    def _bp_sign(self, y, J, t):
        """sign det([J; t]) at y, remembered for the next step (each point is 'b', then 'a')."""
        if self._bp_last is not None and np.array_equal(self._bp_last[0], y):
            return self._bp_last[1]
        sg = float(np.sign(np.linalg.det(np.vstack([J, t[None, :]]))))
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
        frs = self.floq.analyse_batch(Y[:, :-1], [self.system.P(l) for l in Y[:, -1]])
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
                            rms=self._rms(y), located=located)

    def _rms(self, y):
        """The point's stored rms (N = 3; the tables recompute it with the study's N). The paper's
        models keep what older files hold, orders 1..3 of the basis, also on a period-m branch."""
        amps = fourier.amplitudes(y[:-1].reshape(self.hb.n_mesh, self.hb.nc))
        grid = self.hb.model.params.rms_grid()
        return paper_rms(amps) if grid is None else mesh_order_rms(amps, grid, 3, self.hb.m)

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
        _, J0 = self.system.eval(ya)
        t_lo = unit_tangent_of(J0, ta)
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
            rms_grid=self.hb.model.params.rms_grid(),
            stable=np.array(self.stable) if has_f else None,
            multipliers=np.array(self.mu) if has_f else None,
            liouville_error=np.array(self.lio) if has_f else None,
            contact=self.hb.contact_many(Y[:, :-1], [self.system.P(l) for l in Y[:, -1]]),
            n_newton=np.array(self.nit), ds=np.array(self.ds),
            special_points=merge_near_folds(sorted(special, key=lambda s: s.index)),
            status=Status(status), message=message or "reached the end of the range",
            meta={"time_points": self.hb.Q, "smoothing": self.hb.model.smoothing,
                  "wall_time": time.perf_counter() - t0, "points": len(self.y)},
        )


def merge_near_folds(points, rows: int = 3, dparam: float = 0.01):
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
