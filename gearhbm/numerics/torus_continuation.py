"""Pseudo-arclength continuation of multi-frequency HB solutions in Lambda, at fixed mesh ratios.

The unknowns are y = (x, Lambda). From a point and its unit tangent the predictor steps ds along
the tangent; the corrector solves the bordered system [r(x, Lambda) = 0, t . (y - y_pred) = 0]
by Newton with the exact Jacobian of :class:`~gearhbm.numerics.multi_frequency.MultiFrequencyHB`,
so the branch passes folds (the jumps of a frequency sweep) and traces the unstable middle part.
The step halves when the corrector fails or lands more than 2 ds from its predictor (the same
acceptance rule as period-one continuation), and grows after easy steps.

Every point can carry its :class:`~gearhbm.numerics.torus_stability.TorusStability` (Lyapunov
exponents, or Floquet multipliers for commensurate bases, and the Liouville check).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.results.status import Status
from gearhbm.numerics.correctors import unit_tangent_of
from gearhbm.numerics.multi_frequency import MultiFrequencyHB, TorusSolution
from gearhbm.numerics.torus_stability import torus_point_stability

MAX_CORRECTION = 2.0       # a corrected point further than this many ds from its predictor is refused


@dataclass
class TorusBranch:
    """A traced branch of torus points (rows of `x`, one per value of the continued parameter:
    ``Lambda`` holds those values, Lambda itself unless ``hb.parameter`` says otherwise)."""

    Lambda: np.ndarray
    x: np.ndarray
    hb: MultiFrequencyHB
    status: Status
    message: str = ""
    stability: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.Lambda)

    def __repr__(self) -> str:
        lo, hi = (float(np.min(self.Lambda)), float(np.max(self.Lambda))) if len(self) else (np.nan, np.nan)
        return (f"TorusBranch({len(self)} points, Lambda {lo:.4g}..{hi:.4g}, bases {self.hb.excitation.rates}, "
                f"status={Status(self.status).value!r})")

    @property
    def parameter(self) -> str:
        return self.hb.parameter

    def point(self, i: int) -> TorusSolution:
        ex, v = self.hb.excitation, float(self.Lambda[i])
        meta = {} if self.parameter == "Lambda" else {"parameter": self.parameter, "value": v}
        return TorusSolution(self.hb.mesh_frequency(v), self.x[i], self.hb.basis, ex.rates, 0.0, 0, meta)

    def table(self, n_harmonics: int = 3) -> dict:
        """Columns: Lambda; per coordinate l, p{l}_rms at its own mesh orders (the first
        `n_harmonics` harmonics of its base frequency), p{l}_rms_true and p{l}_mean; with stability,
        stable (1, 0, or -1 undecided), lyapunov_max (the largest exponent; from the monodromy,
        log max|mu| / (q T)), mu_abs_max (monodromy only) and liouville_error."""
        ex = self.hb.excitation
        cols = {self.parameter: np.asarray(self.Lambda, float)}
        pts = [self.point(i) for i in range(len(self))]
        rms = np.array([p.own_order_rms(ex.base_of, n_harmonics) for p in pts]).reshape(len(pts), ex.n_coordinates)
        true = np.array([p.true_rms() for p in pts]).reshape(rms.shape)
        mean = np.array([p.mean() for p in pts]).reshape(rms.shape)
        for l in range(ex.n_coordinates):
            cols[f"p{l + 1}_rms"] = rms[:, l]
            cols[f"p{l + 1}_rms_true"] = true[:, l]
            cols[f"p{l + 1}_mean"] = mean[:, l]
        if self.stability:
            cols["stable"] = np.array([-1 if s.stable is None else int(s.stable) for s in self.stability])
            cols["lyapunov_max"] = np.array([s.largest for s in self.stability])
            if any(s.multipliers is not None for s in self.stability):
                cols["mu_abs_max"] = np.array([np.nan if s.multipliers is None else float(np.abs(s.multipliers[0]))
                                               for s in self.stability])
            cols["liouville_error"] = np.array([s.liouville_error for s in self.stability])
        return cols


def _bordered_newton(hb, x, lam, tangent, y_pred, tol, max_iter):
    n = hb.n
    for it in range(max_iter + 1):
        r, J, dl = hb.jacobian(x, lam)
        arc = float(tangent @ (np.append(x, lam) - y_pred))
        if np.linalg.norm(r) <= tol and abs(arc) <= tol:
            return x, lam, it, (J, dl)       # the Jacobian at the point: the tangent's system
        if it == max_iter:
            break
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n], M[n] = J, dl, tangent
        try:
            dy = np.linalg.solve(M, -np.append(r, arc))
        except np.linalg.LinAlgError:
            break
        x, lam = x + dy[:n], lam + dy[n]
    raise ConvergenceError("corrector did not converge")


def _tangent(hb, x, lam, previous, jacobian=None):
    """Unit tangent of the branch at (x, lam): the null vector of [dr/dx, dr/dLambda], oriented
    along `previous` (a secant would lag behind a sharply curving branch near a fold, and its
    predictor then lands too far for the corrector's acceptance rule). `jacobian`: (dr/dx,
    dr/dLambda) at that point when the caller has them."""
    J, dl = hb.jacobian(x, lam)[1:] if jacobian is None else jacobian
    try:
        return unit_tangent_of(np.hstack([J, dl[:, None]]), previous)
    except np.linalg.LinAlgError:
        return previous


def trace(hb: MultiFrequencyHB, start: float, stop: float, ds: float = 0.01, ds_min: float = 1e-5,
          ds_max: float = 0.05, max_steps: int = 5000, tol: float = 1e-9, x0=None, stability: bool = True,
          callback=None, stability_callback=None, **stability_options) -> TorusBranch:
    """Trace the torus branch from Lambda = `start` to `stop` (either direction), or in
    ``hb.parameter`` at hb's fixed Lambda (start and stop are then values of that parameter).

    Parameters
    ----------
    hb : the multi-frequency HB of the model.
    start, stop : Lambda range; the branch ends when it passes `stop`, or leaves the range by more
        than its length backwards (status left_range).
    ds, ds_min, ds_max : initial, smallest and largest arclength steps.
    x0 : initial guess at `start` (default: the static deflection).
    stability : decide the stability of every point after the trace
        (:func:`~gearhbm.numerics.torus_stability.torus_point_stability`: the monodromy over the
        common period for commensurate bases with a small denominator, else the Lyapunov
        exponents; ``stability_options`` go to it).
    callback : called as callback(points, Lambda) after each accepted point.
    stability_callback : called as stability_callback(done, total, Lambda) after each point of
        the stability pass (it runs after the trace).
    """
    in_lambda = hb.parameter == "Lambda"
    for name, v in (("start", start), ("stop", stop)):
        if not (np.isfinite(v) and (v > 0 or not in_lambda)):
            raise ArgumentError(name, v, "a mesh frequency Lambda > 0" if in_lambda else "a finite number")
    if start == stop:
        raise ArgumentError("stop", stop, "!= start")
    if not (0 < ds_min <= ds <= ds_max):
        raise ArgumentError("ds", ds, f"a step with ds_min <= ds <= ds_max ({ds_min:g} .. {ds_max:g})")
    direction = 1.0 if stop > start else -1.0
    first = hb.solve(start, x0=x0, tol=tol)
    xs, lams = [first.x], [float(start)]
    r, J, dl = hb.jacobian(first.x, start)
    dx = np.linalg.solve(J, -dl)
    tangent = np.append(dx, 1.0) * direction
    tangent /= np.linalg.norm(tangent)
    status, message = Status.MAX_STEPS, f"stopped after max_steps = {max_steps} points"
    span = abs(stop - start)
    # how far the branch may run back past start: its length, and for Lambda at most half of start
    # (a branch turning down towards Lambda = 0 has left the study's range, and its periods grow)
    back = min(span, 0.5 * abs(start)) if in_lambda else span
    for _ in range(max_steps):
        y = np.append(xs[-1], lams[-1])
        while True:
            y_pred = y + ds * tangent
            try:
                x_new, lam_new, nit, jac = _bordered_newton(hb, y_pred[:-1], y_pred[-1], tangent, y_pred, tol, 8)
                y_new = np.append(x_new, lam_new)
                if np.linalg.norm(y_new - y_pred) <= MAX_CORRECTION * ds and (lam_new > 0 or not in_lambda):
                    break
            except ConvergenceError:
                pass
            ds *= 0.5
            if ds < ds_min:
                break
        if ds < ds_min:
            status, message = Status.STEP_TOO_SMALL, f"step below ds_min = {ds_min:g} at {hb.parameter} = {lams[-1]:.6g}"
            break
        tangent = _tangent(hb, x_new, lam_new, tangent, jac)
        xs.append(x_new)
        lams.append(float(lam_new))
        if callback is not None:
            callback(len(lams), lams[-1])
        if nit <= 3:
            ds = min(ds * 1.5, ds_max)
        if direction * (lam_new - stop) >= 0:
            status, message = Status.COMPLETED, ""
            break
        if direction * (start - lam_new) > back:
            status, message = Status.LEFT_RANGE, f"the branch turned back past start to {hb.parameter} = {lam_new:.6g}"
            break
    branch = TorusBranch(np.array(lams), np.array(xs), hb, status, message)
    if stability:
        for i in range(len(branch)):
            ex = hb.excitation_at(float(branch.Lambda[i]))
            branch.stability.append(torus_point_stability(branch.point(i), ex, **stability_options))
            if stability_callback is not None:
                stability_callback(i + 1, len(branch), float(branch.Lambda[i]))
    return branch
