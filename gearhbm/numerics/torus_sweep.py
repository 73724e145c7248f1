"""Numerical integration of a train whose meshes run at any (float) frequency ratios, swept in
Lambda, for comparison with multi-frequency HB point by point.

The equations are those of :class:`~gearhbm.numerics.multi_frequency.MultiFrequencyHB` (the same
``TorusExcitation``), integrated by CasADi CVODES in the time s = Lambda t / (2 pi) counted in
mesh-1 cycles. A sweep steps Lambda up or down, each point starting from the last state of the
previous one (as a run-up on a test rig), settles for `transient` cycles, then records `record`
cycles. From the record:

* ``period``: m when the mesh-1 Poincare section repeats after m cycles (m <= max_period), else 0;
* ``on_torus``: the section is a closed curve in the phase of base 2
  (:func:`~gearhbm.numerics.torus_record.torus_test`);
* the response on the torus basis, by a least-squares fit
  (:func:`~gearhbm.numerics.torus_record.fit_torus`): rms at each mesh's orders, true rms, mean;
* the HB solution at the same Lambda, started from that fit, so both describe the same motion;
  its rms beside NI's, and their largest relative difference. Where NI is off the torus and HB
  from its record does not converge, HB starts from the previous point's solution instead
  (``hb_seed``): is there a torus here that NI did not take?
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.clearance import dead_zone
from gearhbm.numerics.multi_frequency import MultiFrequencyHB
from gearhbm.numerics.phase_locked import LockedHB
from gearhbm.numerics.torus_record import fit_torus, torus_test
from gearhbm.numerics.torus_stability import torus_point_stability


@dataclass(frozen=True)
class TorusSweepOptions:
    """Integration of one sweep point (counts in mesh-1 cycles 2 pi / Lambda)."""

    transient: int = 300
    record: int = 200
    samples_per_cycle: int = 32
    max_period: int = 16
    period_tol: float = 1e-6
    rtol: float = 1e-9
    atol: float = 1e-11

    def __post_init__(self):
        for name in ("transient", "record", "samples_per_cycle", "max_period"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ArgumentError(name, getattr(self, name), "an integer >= 1")
        if self.record < 2 * self.max_period:
            raise ArgumentError("record", self.record, f">= 2 max_period = {2 * self.max_period} cycles")


def _integrators(ex, opts: TorusSweepOptions, smoothing: float = 0.0):
    """CVODES in s (mesh-1 cycles) with parameters (Lambda, s0): the settle run and the record."""
    L = ex.n_coordinates
    s = ca.SX.sym("s")
    y = ca.SX.sym("y", 2 * L)
    par = ca.SX.sym("p", 2)
    lam, s0 = par[0], par[1]
    t = 2 * np.pi * (s + s0) / lam
    z, v = y[:L], y[L:]
    force = []
    for l, j in enumerate(ex.base_of):
        if j is None:
            force.append(z[l])
            continue
        th = ex.rates[j] * lam * t + ex.phases[l]
        kap = 1
        for h, (a, b) in enumerate(ex.stiffness_harmonics[l], start=1):
            kap = kap + a * ca.cos(h * th) + b * ca.sin(h * th)
        force.append(kap * dead_zone(z[l], float(ex.b[l]), smoothing or None))
    f = [float(ex.f[i]) + sum(c * ca.cos(h * lam * t) + d * ca.sin(h * lam * t)
                              for h, (c, d) in enumerate(ex.force_harmonics[i], start=1)) for i in range(L)]
    acc = [f[i] - sum(float(ex.C[i, k]) * v[k] + float(ex.W[i, k]) * force[k] for k in range(L)) for i in range(L)]
    rhs = ca.vertcat(v, *acc) * (2 * np.pi / lam)
    dae = {"x": y, "t": s, "p": par, "ode": rhs}
    o = {"abstol": opts.atol, "reltol": opts.rtol, "max_num_steps": 200000}
    # The settle run is one output interval: its step limit grows with its length (a mesh cycle
    # takes up to ~1000 steps near impacts), so a long transient is not refused by CVODES.
    settle = ca.integrator("torus_settle", "cvodes", dae, 0.0, [float(opts.transient)],
                           {**o, "max_num_steps": max(200000, 2000 * opts.transient)})
    grid = np.arange(1, opts.record * opts.samples_per_cycle + 1) / opts.samples_per_cycle
    record = ca.integrator("torus_record", "cvodes", dae, 0.0, grid.tolist(), o)
    return settle, record, grid


def ni_from_torus(hb: MultiFrequencyHB, solution, options: TorusSweepOptions | None = None) -> tuple:
    """NI started on an HB torus point: does it stay there?

    Integrates the equations of `hb` from the state of `solution` (a TorusSolution of `hb`) at
    t = 0 for ``options.transient`` mesh-1 cycles, records ``options.record`` more and returns
    (on_torus, max_rel_diff): 1 if that record passes the torus test (or repeats, for
    commensurate bases), else 0, and its largest
    relative rms difference from the HB point at the mesh orders. A stable HB torus that NI
    started on it keeps is a motion NI can reach (it may coexist with another one).
    """
    opts = options or TorusSweepOptions()
    ex = hb.excitation
    if len(ex.rates) < 2:
        raise ArgumentError("hb", ex.rates, "two or more base frequencies (a torus)")
    settle, record, grid = _integrators(ex, opts, hb.smoothing)
    return _ni_from_torus(solution, solution.Lambda, 0.0, hb, ex, opts, settle, record, grid,
                          solution.own_order_rms(ex.base_of))


def _settle_and_record(y, lam, s0, opts, settle, record, grid) -> tuple:
    """From state y at mesh-1 cycle s0: settle ``opts.transient`` cycles, then record
    ``opts.record`` more. Returns (X (2L x n) the record, t its times, the mesh-1 section (one
    row per cycle), the cycle count at the end of the record)."""
    y = np.asarray(settle(x0=y, p=[lam, s0])["xf"]).ravel()
    s1 = s0 + opts.transient
    X = np.asarray(record(x0=y, p=[lam, s1])["xf"])
    t = 2 * np.pi * (s1 + grid) / lam
    spc = opts.samples_per_cycle
    return X, t, X[:, spc - 1::spc].T, s1 + opts.record


def _ni_from_torus(sol, lam, s0, hb, ex, opts, settle, record, grid, hb_rms) -> tuple:
    """Integrate from the HB torus state at cycle s0 (a side run: the sweep's own state is kept):
    (1 if the record after `transient` cycles is on a torus or periodic, else 0; its largest rms
    difference from HB at the mesh orders)."""
    L = ex.n_coordinates
    t0 = np.array([2 * np.pi * s0 / lam])
    y = np.concatenate([sol.samples(t0)[:, 0], sol.velocities(t0)[:, 0]])
    X, t, section, _ = _settle_and_record(y, lam, s0, opts, settle, record, grid)
    spc = opts.samples_per_cycle
    # on the torus: a closed section curve or, for commensurate bases, a repeating section (its
    # q points are too few for the curve test)
    stays = (_period(section, opts.max_period, opts.period_tol) > 0
             or torus_test(section, t[spc - 1::spc], lam, ex.rates[1]).on_torus)
    fit = fit_torus(t, X[:L], hb.basis, ex.rates, lam)
    return int(stays), float(_max_rel_diff(hb_rms, fit.own_order_rms(ex.base_of)))


def _max_rel_diff(hb_rms, ni_rms) -> float:
    """The largest |HB / NI - 1| over the coordinates whose NI rms is nonzero."""
    return max(abs(a / b - 1) for a, b in zip(hb_rms, ni_rms) if b > 0)


def _period(section: np.ndarray, max_period: int, tol: float) -> int:
    """Smallest m <= max_period such that each of the last max_period section points equals the
    one m cycles before it (to tol of the largest state), else 0 (not periodic)."""
    scale = max(float(np.max(np.abs(section))), 1e-12)
    last = section[-max_period:]
    for m in range(1, max_period + 1):
        before = section[-max_period - m:len(section) - m]
        if np.max(np.abs(last - before)) <= tol * scale:
            return m
    return 0


def _hb_from_seeds(hb, lam, seeds, ex, stability: bool) -> tuple:
    """(solution, index of the seed it converged from, its stability verdict) for the first seed
    from which HB converges, or (None, -1, None)."""
    for k, x0 in enumerate(seeds):
        if x0 is None:
            continue
        try:
            sol = hb.solve(lam, x0=x0)
        except ConvergenceError:
            continue
        return sol, k, (torus_point_stability(sol, ex, cycles=100).stable if stability else None)
    return None, -1, None


def sweep_torus(hb: MultiFrequencyHB, lams, options: TorusSweepOptions | None = None, y0=None,
                callback=None, stability: bool = True, locked: LockedHB | None = None) -> dict:
    """NI at each Lambda of `lams` (in that order), with the HB point started from its record.

    Returns columns: Lambda, period, on_torus, curve_jump, fit_misfit; per coordinate l,
    p{l}_rms (its mesh orders), p{l}_rms_true, p{l}_mean from the NI record; hb_p{l}_rms from the
    HB solution and hb_max_rel_diff (NaN where HB did not converge); hb_seed, where that HB solve
    started (0: the fit of NI's record; 1: NI is off the torus and HB from its record did not
    converge, so from the previous sweep point's HB solution, which asks whether a torus exists
    there at all; -1: no HB); hb_stable, that HB point's
    stability verdict (1, 0, -1: undecided or not computed), so stability and NI compare too;
    where NI is off the torus but that HB point is stable, NI is run again from the HB torus:
    coexist_on_torus (1: it stays on a torus, the two motions coexist; 0: it leaves; -1: not run)
    and coexist_max_rel_diff (its rms against HB's).

    `locked` (a :class:`~gearhbm.numerics.phase_locked.LockedHB`): where the torus solve fails and
    NI is periodic, the motion is phase-locked; period-one HB on the common fundamental is solved
    from the record instead, its rms and stability go in the hb columns, NI's rms is taken from
    one record period, and the column hb_locked (only with `locked`) is 1 (0 elsewhere).
    """
    opts = options or TorusSweepOptions()
    ex = hb.excitation
    L = ex.n_coordinates
    settle, record, grid = _integrators(ex, opts, hb.smoothing)   # the HB's dead zone (exact or smoothed)
    y = np.concatenate([hb.static_guess().reshape(L, -1)[:, 0], np.zeros(L)]) if y0 is None else np.asarray(y0, float)
    cols: dict = {k: [] for k in ("Lambda", "period", "on_torus", "curve_jump", "fit_misfit", "hb_max_rel_diff",
                                  "hb_stable", "hb_seed", "hb_locked", "coexist_on_torus", "coexist_max_rel_diff")}
    for l in range(L):
        for k in ("rms", "rms_true", "mean"):
            cols[f"p{l + 1}_{k}"] = []
        cols[f"hb_p{l + 1}_rms"] = []
    s0, previous = 0.0, None
    spc = opts.samples_per_cycle
    for i, lam in enumerate(np.asarray(lams, float)):
        X, t, section, s0 = _settle_and_record(y, lam, s0, opts, settle, record, grid)   # X: 2L x n
        y = X[:, -1].copy()
        period = _period(section, opts.max_period, opts.period_tol)
        curve = torus_test(section, t[spc - 1::spc], lam, ex.rates[1]) if len(ex.rates) > 1 else None
        fit = fit_torus(t, X[:L], hb.basis, ex.rates, lam)
        cols["Lambda"].append(float(lam))
        cols["period"].append(period)
        cols["on_torus"].append(int(curve.on_torus) if curve is not None else 0)
        cols["curve_jump"].append(curve.largest_jump if curve is not None else np.nan)
        cols["fit_misfit"].append(fit.residual_norm)
        ni_rms, ni_true, ni_mean = fit.own_order_rms(ex.base_of), fit.true_rms(), fit.mean()
        is_locked = 0
        # NI off the torus: where HB from its record finds no torus, the previous point's HB
        # solution asks whether a torus exists here at all (one NI did not take: coexistence)
        off_torus = period == 0 and curve is not None and not curve.on_torus
        sol, seed, st = _hb_from_seeds(hb, lam, [fit.x] + ([previous] if off_torus else []), ex, stability)
        if sol is not None:
            hb_rms = sol.own_order_rms(ex.base_of)
            diff = _max_rel_diff(hb_rms, ni_rms)
            previous = sol.x
        else:
            hb_rms, diff = [np.nan] * L, np.nan
            if locked is not None and period > 0:
                try:
                    lp = locked.solve(lam, t, X[:L], period, spc, stability)
                    hb_rms, ni_rms, is_locked = lp.hb_rms, lp.ni_rms, 1
                    diff, st = _max_rel_diff(hb_rms, ni_rms), lp.stable
                except ConvergenceError:
                    pass
        cols["hb_seed"].append(seed)
        for l in range(L):
            cols[f"p{l + 1}_rms"].append(ni_rms[l])
            cols[f"p{l + 1}_rms_true"].append(ni_true[l])
            cols[f"p{l + 1}_mean"].append(ni_mean[l])
        cols["hb_locked"].append(is_locked)
        cols["hb_stable"].append(-1 if st is None else int(st))
        # NI off the torus while HB finds a stable one: two motions coexist, or HB is wrong. NI
        # started on the HB torus tells which (1: it stays on a torus, 0: it leaves; -1 not run).
        on, cdiff = -1, np.nan
        if st and off_torus:
            on, cdiff = _ni_from_torus(sol, lam, s0, hb, ex, opts, settle, record, grid, hb_rms)
        cols["coexist_on_torus"].append(on)
        cols["coexist_max_rel_diff"].append(cdiff)
        for l in range(L):
            cols[f"hb_p{l + 1}_rms"].append(hb_rms[l])
        cols["hb_max_rel_diff"].append(diff)
        if callback is not None:
            callback(i + 1, float(lam))
    if locked is None:
        del cols["hb_locked"]
    return {k: np.asarray(v) for k, v in cols.items()}
