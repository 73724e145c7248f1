"""Correctors of pseudo-arclength continuation: the bordered system and the ways to solve it.

y = [x, lam] with the parameter vector P(lam) = base + lam * direction. Every corrector solves
the same square system from the predictor y_pred on the tangent t:

    r(x, P(lam)) = 0,    t . (y - y_pred) = 0,

and returns (y, J_y, unit tangent at y oriented like t, iterations) or raises ConvergenceError.
Every corrector gets the same iteration budget (max_newton) and the same convergence test
(|r|_inf <= tol and |t . (y - y_pred)| <= tol); the continuation driver applies the same
acceptance tests (tangent angle, distance to the predictor) and step control to all of them.

* "newton": plain (undamped) Newton on the fused CasADi step (residual, Jacobian and the
  bordered QR solve in one call). The default: the fastest.
* "rootfinder": casadi.rootfinder (its Newton plugin) on the same system; a cross-check that
  uses CasADi's own Newton and linear solver.
* "ipopt": casadi.nlpsol("ipopt") on the same square system as a feasibility problem (zero
  objective, no NLP scaling); a cross-check through the solver the design NLPs use.
"""
from __future__ import annotations

import math

import numpy as np

from gearhbm.errors import ConvergenceError
from gearhbm.numerics.hbm import HarmonicBalance


class BorderedSystem:
    """The extended system r(x, base + lam * direction) = 0 of one continuation and its Jacobian."""

    def __init__(self, hb: HarmonicBalance, base, direction):
        self.hb, self.base, self.dir = hb, np.asarray(base, float), np.asarray(direction, float)
        self.n = hb.n

    def P(self, lam):
        return self.base + lam * self.dir

    def eval(self, y):
        """(r, J_y) at y, J_y = [J_x, dr/dlam] of shape (n, n + 1)."""
        r, Jx, jl = self.hb.jacobian(y[:-1], self.P(y[-1]), self.dir)
        return r, np.hstack([Jx, jl[:, None]])

    def residual_norm(self, y) -> float:
        """|r(y)|_inf (a residual evaluation only)."""
        return float(np.max(np.abs(self.hb.residual(y[:-1], self.P(y[-1])))))

    def step(self, y, t, y_pred):
        """One Newton iterate of the bordered system (HarmonicBalance.bordered_step).

        Returns (|r|_inf, t.(y - y_pred), dy, z, J_y): dy solves [J_y; t] dy = -[r; arc], z
        solves [J_y; t] z = e_last (the tangent at y, oriented by t . z = 1).
        """
        nr, arc, sol, J = self.hb.bordered_step(y, t, y_pred, self.base, self.dir)
        n1 = self.n + 1
        return float(nr[0]), float(arc[0]), sol[:n1], sol[n1:], J.reshape(self.n, n1, order="F")


def unit(z):
    return z / math.sqrt(float(z @ z))


def unit_tangent_of(J, t_prev):
    """Unit null vector of J (n x n+1), oriented like t_prev."""
    Ja = np.vstack([J, t_prev[None, :]])
    t = np.linalg.solve(Ja, np.concatenate([np.zeros(J.shape[0]), [1.0]]))
    t /= np.linalg.norm(t)
    return t if t @ t_prev >= 0 else -t


def newton(system: BorderedSystem, y0, t, y_pred, opts):
    """Newton on [r; t.(y - y_pred)] = 0 from y0.

    Returns (y, J_y, tangent, iterations) or raises ConvergenceError; the unit tangent belongs
    to the returned J_y and is oriented like t.
    """
    y = y0.copy()
    history = []
    tiny = 0.1 * opts.tol ** 0.5
    nr = math.inf
    for it in range(opts.max_newton + 1):
        nr, arc, dy, z, J = system.step(y, t, y_pred)
        if not math.isfinite(nr):
            break
        history.append(nr)
        if it >= 3 and nr > 0.5 * history[-3]:
            break  # not converging: a smaller step is cheaper than more iterations
        if converged(nr, arc, opts):
            return y, J, unit(z), it
        if it == opts.max_newton or not math.isfinite(float(dy.sum())):
            break   # iteration limit, or a singular bordered matrix
        y = y + dy
        if np.max(np.abs(dy)) <= tiny:
            # Quadratic convergence: the step was tiny, so the Jacobian at the previous iterate
            # serves the tangent; the residual itself is still re-checked (cheaper than r and J).
            nr = system.residual_norm(y)
            if nr <= opts.tol:
                return y, J, unit(z), it + 1
    raise ConvergenceError(f"corrector: residual {nr:.2e} after {it} iterations")


def land(system: BorderedSystem, y, y_over, target, opts):
    """Solve at lam = target exactly, starting from the interpolation between y and y_over."""
    frac = (target - y[-1]) / (y_over[-1] - y[-1])
    yg = y + frac * (y_over - y)
    e = np.zeros(len(y))
    e[-1] = 1.0
    yp = yg.copy()
    yp[-1] = target
    return newton(system, yp, e, yp, opts)[0]


def converged(nr: float, arc: float, opts) -> bool:
    """The convergence test of every corrector: HB residual and arclength condition met."""
    return nr <= opts.tol and abs(arc) <= max(opts.tol, 1e-12)


class CasadiCorrector:
    """casadi.rootfinder or nlpsol(ipopt) on the same bordered system (built once per branch).

    IPOPT gets the square system [r; t.(y - y_pred)] = 0 as equality constraints with a zero
    objective: every point of the constraint set is then a KKT point and IPOPT's primal step is
    the Newton step of the bordered system. An objective such as the distance to the predictor
    does not select the nearest solution (all feasible points are KKT points); it only steers
    the filter line search, which then refused full Newton steps, and with a budget of hundreds
    of iterations IPOPT wandered across the mode-1 fold of Fig. 2 onto the other branch (issue 16).
    So: zero objective, the Newton iteration budget, and the residual tolerance as IPOPT's
    constraint-violation tolerance on the unscaled system. The primal step of a square system
    (-A^-1 c from the KKT rows A dy = -c) does not depend on the Lagrangian's Hessian, so a
    limited-memory one replaces the exact one (same points, about 1.5x cheaper).
    """

    def __init__(self, system: BorderedSystem, kind: str, opts):
        import casadi as ca
        x, P, res = system.hb.symbolic
        n = system.n
        y = ca.MX.sym("y", n + 1)
        par = ca.MX.sym("par", 2 * len(system.base) + 2 * (n + 1))
        m = len(system.base)
        base, d = par[:m], par[m:2 * m]
        yp, t = par[2 * m:2 * m + n + 1], par[2 * m + n + 1:]
        rfun = ca.Function("r", [x, P], [res])
        eqs = ca.vertcat(rfun(y[:n], base + y[n] * d), ca.dot(t, y - yp))
        self.kind, self.system, self.opts = kind, system, opts
        if kind == "rootfinder":
            g = ca.Function("aug", [y, par], [eqs])
            self.solver = ca.rootfinder("corrector", "newton", g,
                                        {"abstol": opts.tol, "max_iter": opts.max_newton,
                                         "error_on_fail": False})
        else:
            nlp = {"x": y, "p": par, "f": 0, "g": eqs}
            self.solver = ca.nlpsol("corrector", "ipopt", nlp,
                                    {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                     "ipopt.max_iter": opts.max_newton,
                                     "ipopt.hessian_approximation": "limited-memory",
                                     "ipopt.nlp_scaling_method": "none",
                                     "ipopt.constr_viol_tol": opts.tol, "ipopt.tol": 1e-8})

    def __call__(self, y0, t, y_pred):
        par = np.concatenate([self.system.base, self.system.dir, y_pred, t])
        if self.kind == "rootfinder":
            y = np.asarray(self.solver(y0, par)).ravel()
        else:
            sol = self.solver(x0=y0, p=par, lbg=0, ubg=0)
            y = np.asarray(sol["x"]).ravel()
        it = int(self.solver.stats().get("iter_count", 0))
        # Never trust the success flag alone (casadi issue 3737): re-check with Newton's test.
        r, J = self.system.eval(y)
        nr = float(np.max(np.abs(r))) if np.all(np.isfinite(y)) else math.inf
        if not (math.isfinite(nr) and converged(nr, float(t @ (y - y_pred)), self.opts)):
            raise ConvergenceError(f"{self.kind} corrector: residual {nr:.2e} after {it} iterations")
        return y, J, unit_tangent_of(J, t), it


def make_corrector(system: BorderedSystem, opts):
    """correct(y_start, t, y_pred) -> (y, J_y, tangent, iterations) for ``opts.corrector``."""
    if opts.corrector == "newton":
        return lambda y0, t, y_pred: newton(system, y0, t, y_pred, opts)
    return CasadiCorrector(system, opts.corrector, opts)
