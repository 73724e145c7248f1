"""Pseudo-arclength (Keller) continuation of harmonic-balance solutions in any scalar parameter.

y = [x, lam]. Predictor: y + ds t along the unit tangent t of the branch. Corrector: Newton on
    r(x, P(lam)) = 0,   t . (y - y_pred) = 0,
which stays regular at folds, so turning points are passed without switching the control
parameter (the paper's Eq. 14o). The step adapts to the Newton iteration count and to the angle
between successive tangents; a corrected point farther than 2 ds from its predictor is refused
(whatever the corrector: it has jumped to another intersection of the arclength plane), and a
finished branch is checked for gaps (check_spacing). Along the branch three test functions are
watched:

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

This module holds the options and the driver (step control, acceptance, range and loop ends);
the correctors are in ``numerics.correctors``, detection and location of special points in
``numerics.special_points``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from gearhbm.errors import ArgumentError, ContinuationError, ConvergenceError
from gearhbm.numerics.correctors import BorderedSystem, land, make_corrector, unit_tangent_of
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.special_points import BranchRecorder
from gearhbm.numerics.start_guess import ni_guess
from gearhbm.results.records import Branch
from gearhbm.results.status import Status

CORRECTORS = ("newton", "rootfinder", "ipopt")
START_FROM = ("static", "ni")
# Acceptance of a corrected point: within MAX_CORRECTION * ds of its predictor (a corrector that
# lands farther has left the branch for another intersection of the arclength plane; Newton
# stays below 1.0 on the Fig. 2 branch). Consecutive points are then at most sqrt(1 + 2^2) ds
# apart; check_spacing fails a branch whose points are farther apart than MAX_SPACING * ds.
MAX_CORRECTION = 2.0
MAX_SPACING = 2.5


@dataclass(frozen=True)
class ContinuationOptions:
    """Step control and corrector settings.

    ds : initial arclength step (in the scaled (x, lam) space); ds_min, ds_max its bounds.
    max_steps : hard limit on accepted steps.
    tol : Newton tolerance on the scaled HB residual (inf-norm).
    max_newton : iterations per corrector call; newton_fast / newton_slow: iteration counts
        below/above which the step grows/shrinks.
    max_angle : largest angle (degrees) between consecutive tangents before a step is rejected.
    corrector : "newton" (Newton on the fused CasADi step: the default and the fastest),
        "rootfinder" (casadi.rootfinder, Newton plugin) or "ipopt" (casadi.nlpsol, the square
        system as a feasibility problem): cross-checks that solve the same bordered system with
        the same budget, step control and acceptance, 5-20x slower on the Fig. 2 branch
        (benchmarks/README.md).
    locate : refine special points (regula falsi) instead of only bracketing them.
    locate_tol : width of the final bracket on the arclength (so x is located too, not only lam).
    reversal : how far the branch may run back past its start before it ends with status
        ``left_range``, as a fraction of the range |stop - start| (as NLvib's reversal
        allowance). 0 (the default): the branch ends at its first step behind the start. With
        a positive allowance a branch that starts on an overhang (its start lies between two
        folds) can turn back below the start and come forward again past the fold.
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
    reversal: float = 0.0

    def __post_init__(self):
        def num(name, v, lo, hi=math.inf, incl=False):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not (lo <= v if incl else lo < v) or v > hi:
                raise ArgumentError(name, v, f"a number in {'[' if incl else '('}{lo}, {hi}]")
        num("ds_min", self.ds_min, 0.0)
        num("ds_max", self.ds_max, self.ds_min)
        num("ds", self.ds, self.ds_min, self.ds_max, incl=True)
        num("tol", self.tol, 0.0, 1e-3)
        num("max_angle", self.max_angle, 0.0, 90.0)
        num("locate_tol", self.locate_tol, 0.0, 1.0)
        num("reversal", self.reversal, 0.0, 1.0, incl=True)
        for name in ("max_steps", "max_newton", "newton_fast", "newton_slow"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ArgumentError(name, v, "an integer >= 1")
        if self.corrector not in CORRECTORS:
            raise ArgumentError("corrector", self.corrector, f"one of {CORRECTORS}")


class ContinuationInterrupted(KeyboardInterrupt):
    """Ctrl-C during continuation; ``.branch`` holds every point computed so far."""

    def __init__(self, branch):
        super().__init__("continuation interrupted")
        self.branch = branch


def continuation(hb: HarmonicBalance, parameter: str = "Lambda", start: float = 0.2,
                 stop: float = 2.6, *, options: ContinuationOptions | None = None,
                 stability=None, P0=None, x0=None, Lambda: float | None = None,
                 tangent=None, progress=None, start_from: str = "static", ni_options=None) -> Branch:
    """Follow a branch of periodic solutions from ``start`` to ``stop`` in ``parameter``.

    Parameters
    ----------
    hb : HarmonicBalance
    parameter : "Lambda" or any name of the model's parameter vector or its aliases
        (kappa, phase, b, damping_scale, load_scale, W12, f1, ...).
    start, stop : parameter range; the branch starts at ``start`` and ends when it crosses ``stop``
        (or leaves the range backwards, or a limit is hit: see ``Branch.status``). ``start > stop``
        runs downward from ``start``.
    stability : FloquetOptions or None (no stability).
    P0 : parameter vector for the other parameters (default: the model's, at ``Lambda``).
    x0 : starting coefficients (default: as ``start_from`` says).
    Lambda : the fixed mesh frequency when ``parameter`` is not Lambda.
    tangent : initial direction in (x, lam) space (length n + 1) instead of "increasing lam";
        branch switching starts on the old branch's solution with the new branch's direction.
    progress : callable(value, npoints) called after every accepted step.
    start_from : "static" (the static equilibrium, the default) or "ni": the Fourier coefficients
        of the steady state that numerical integration from rest reaches at ``start``
        (:func:`gearhbm.numerics.start_guess.ni_guess`), so the branch is the one a test rig
        meets there. Only for the mesh frequency as parameter, and not with ``x0``.
    ni_options : IntegrationOptions of that integration (default: IntegrationOptions()).

    Returns
    -------
    Branch
        ``meta["start"]`` says how the branch was started: ``from`` ("static", "ni" or "x0"),
        ``guess_residual`` (|r|_inf of the initial guess) and ``residual`` (of the converged
        first point); for "ni" also ``ni_period``, ``ni_rms`` and ``ni_transient_periods``.
    """
    opts = options or ContinuationOptions()
    for name, v in (("start", start), ("stop", stop)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ArgumentError(name, v, "a finite number")
    if start == stop:
        raise ArgumentError("stop", stop, f"a value different from start = {start}")
    model, layout = hb.model, hb.model.layout
    if P0 is None:
        if parameter not in ("Lambda", "Omega") and Lambda is None:
            raise ArgumentError("Lambda", Lambda, f"a fixed mesh frequency > 0 when continuing in {parameter!r}")
        P0 = model.P(Lambda if Lambda is not None else start)
    base, direction = layout.path(parameter, P0)
    system = BorderedSystem(hb, base, direction)
    if parameter in ("Lambda", "Omega") and not (start > 0 and stop > 0):
        raise ArgumentError("start", start, "Lambda > 0 at both ends of the range")
    if start_from not in START_FROM:
        raise ArgumentError("start_from", start_from, f"one of {START_FROM}")
    if start_from == "ni" and x0 is not None:
        raise ArgumentError("start_from", start_from, '"static" when x0 is given (x0 is the start)')

    floq = None
    if stability is not None:
        from gearhbm.numerics.floquet import Floquet
        floq = Floquet(model, hb.R, period_multiple=hb.m, options=stability)

    t0 = time.perf_counter()
    origin = {"from": "x0" if x0 is not None else start_from}
    if start_from == "ni":
        x0, found = ni_guess(hb, system.P(start), ni_options)
        origin.update(found)
    P_start = system.P(start)
    guess = hb.initial_guess(P_start) if x0 is None else np.asarray(x0, dtype=float)
    origin["guess_residual"] = float(np.max(np.abs(hb.residual(guess, P_start))))
    sol = hb.solve(P=P_start, x0=x0, tol=opts.tol, on_failure="record")
    if not sol.success:
        raise ContinuationError(f"no starting solution at {parameter} = {start}: {sol.message}")
    origin["residual"] = float(sol.residual_norm)
    y = np.concatenate([sol.x, [start]])
    sgn = 1.0 if stop > start else -1.0
    r, J = system.eval(y)
    if tangent is None:
        e = np.zeros(len(y))
        e[-1] = sgn
        t = unit_tangent_of(J, e)
    else:
        t = np.asarray(tangent, dtype=float).ravel()
        if t.shape != y.shape or not np.all(np.isfinite(t)) or not np.linalg.norm(t) > 0:
            raise ArgumentError("tangent", t.shape, f"a finite nonzero vector of length {len(y)}")
        t = t / np.linalg.norm(t)
    correct = make_corrector(system, opts)
    rows = BranchRecorder(hb, system, floq)
    rows.add(y, J, 0, 0.0)
    y_first, t_first, travelled = y.copy(), t.copy(), 0.0
    special = []
    ds = opts.ds
    status, message = Status.COMPLETED, ""
    margin = 1e-9 * max(1.0, abs(stop))
    try:
        steps = 0
        while True:
            if steps >= opts.max_steps:
                status, message = Status.MAX_STEPS, f"stopped after {opts.max_steps} steps (continuation.max_steps)"
                break
            y_pred = y + ds * t
            try:
                y_new, J_new, t_new, nit = correct(y_pred, t, y_pred)
                # The exact dead zone makes the branch only piecewise smooth: at a genuine corner
                # the angle does not shrink with ds, so below 16 ds_min the step is accepted.
                angle = math.degrees(math.acos(min(1.0, abs(float(t_new @ t)))))
                if angle > opts.max_angle and ds > 16 * opts.ds_min:
                    raise ConvergenceError(f"tangent turned by {angle:.0f} degrees")
                # A given start tangent (branch switching) is a direction guess, not the branch's
                # tangent: its first corrector may travel (up to 2.7 ds measured on Fig. 12).
                jump = float(np.linalg.norm(y_new - y_pred))
                if jump > MAX_CORRECTION * ds and (tangent is None or rows.n > 1):
                    raise ConvergenceError(f"corrected point {jump / ds:.1f} steps from its predictor")
            except (ConvergenceError, np.linalg.LinAlgError) as err:
                ds *= 0.5
                if ds < opts.ds_min:
                    status = Status.STEP_TOO_SMALL
                    message = (f"step below ds_min = {opts.ds_min:g} at {parameter} = {y[-1]:.6g}: {err}")
                    break
                continue
            steps += 1
            # Crossing the end of the range: land exactly on it and stop.
            lam_new = y_new[-1]
            if (lam_new - stop) * sgn > margin:
                frac = (stop - y[-1]) / (lam_new - y[-1]) if lam_new != y[-1] else 1.0
                try:
                    y_end = land(system, y, y_new, stop, opts)
                    _, J_end = system.eval(y_end)
                    new_special = rows.detect(y, t, J, y_end, unit_tangent_of(J_end, t), J_end, correct, opts, ds * frac)
                    rows.add(y_end, J_end, nit, ds * frac)
                    special += new_special
                except (ConvergenceError, np.linalg.LinAlgError):
                    pass
                break
            special += rows.detect(y, t, J, y_new, t_new, J_new, correct, opts, ds)
            rows.add(y_new, J_new, nit, ds)
            travelled += float(np.linalg.norm(y_new - y))
            closed = passes_start(y, y_new, y_first, t_first, t_new, travelled)
            y, t, J = y_new, t_new, J_new
            if closed:
                status = Status.CLOSED_LOOP
                message = f"the branch closed on itself after {rows.n} points (a loop or an isola)"
                break
            # Behind the start: with the default tangent the branch turned back; with a given
            # tangent (branch switching) it may go either way, so allow one range length; the
            # reversal allowance lets it dip back by that fraction of the range.
            behind = 1e-6 * max(1.0, abs(start)) if tangent is None else abs(stop - start)
            behind = max(behind, opts.reversal * abs(stop - start))
            if (y[-1] - start) * sgn < -behind or (parameter in ("Lambda", "Omega") and not y[-1] > 0):
                status, message = Status.LEFT_RANGE, f"branch turned back past start at {parameter} = {y[-1]:.6g}"
                if opts.reversal > 0:
                    message += f" (beyond the reversal allowance of {opts.reversal:g} of the range)"
                break
            if nit <= opts.newton_fast:
                ds = min(ds * 1.5, opts.ds_max)
            elif nit >= opts.newton_slow:
                ds = max(ds * 0.6, opts.ds_min)
            if progress is not None:
                progress(float(y[-1]), rows.n)
    except KeyboardInterrupt:
        special += rows.finish(correct, replace(opts, locate=False))   # stop soon: bracket only
        br = rows.branch(parameter, special, Status.INTERRUPTED, "interrupted by the user", t0)
        raise ContinuationInterrupted(br) from None
    try:
        special += rows.finish(correct, opts)
    except KeyboardInterrupt:      # stopped in the stability pass: the traced points are finished work
        br = rows.branch(parameter, special, Status.INTERRUPTED, "interrupted while computing stability", t0)
        raise ContinuationInterrupted(br) from None
    branch = rows.branch(parameter, special, status, message, t0)
    branch.meta["start"] = origin
    check_spacing(branch, first=0 if tangent is None else 1)
    return branch


def check_spacing(branch: Branch, factor: float = MAX_SPACING, first: int = 0) -> None:
    """Raise ContinuationError if two consecutive points are farther apart than the step allows.

    Row k was reached with the arclength step ``branch.ds[k]``; the acceptance test keeps every
    corrected point within MAX_CORRECTION steps of its predictor, so a larger gap (in the scaled
    (x, lam) space of the continuation) means a corrector jumped to another branch: the branch
    must not be reported as traced. The error carries the branch as ``.branch``. ``first``: the
    gaps before row ``first`` are not checked (the first step of a branch started along a given
    direction, which is a guess, not the tangent).
    """
    if branch.ds is None or len(branch) < first + 2:
        return
    Y = np.column_stack([branch.x, branch.param])[first:]
    gap = np.linalg.norm(np.diff(Y, axis=0), axis=1)
    ds = np.asarray(branch.ds, dtype=float)[first + 1:]
    bad = np.flatnonzero(gap > factor * ds)
    if len(bad):
        k = int(bad[np.argmax(gap[bad] / ds[bad])])
        a = first + k                                   # row index in the branch
        raise ContinuationError(
            f"points {a} and {a + 1} ({branch.parameter} = {branch.param[a]:.6g}, {branch.param[a + 1]:.6g}) "
            f"are {gap[k]:.3g} apart, {gap[k] / ds[k]:.1f} times their step ds = {ds[k]:.3g} "
            f"(at most {factor:g}): the corrector left the branch ({len(bad)} such gaps)", branch)


def passes_start(y_a, y_b, y_first, t_first, t_b, travelled) -> bool:
    """True when the step a -> b runs through the first point again in the first direction.

    y_a, y_b: the step's end points; y_first, t_first: the branch's first point and tangent;
    t_b: the tangent at y_b; travelled: arclength covered so far (a loop needs a few steps).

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
