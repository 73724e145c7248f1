"""Numerical-integration reference: time histories, steady states and frequency sweeps (CVODES).

The equations of motion y' = F(t, y; P) of :class:`~gearhbm.model.GearTrainModel` are integrated
with CasADi's CVODES interface. Time is rescaled to excitation periods, s = t / T with
T = 2 pi q / Lambda, so that

    dy/ds = T F(T s, y; P)

has period 1 in s for every Lambda. The output grid (fractions of a period) is then the same for
every frequency and the integrator Function, built once per model shape and grid, takes the flat
parameter vector P as its parameter: sweeping Lambda never rebuilds anything. Because the
right-hand side is 1-periodic in s, every integration restarts at s = 0 from the state reached
after a whole number of periods.

The steady state at one frequency (:func:`steady_state`) is found by brute force, as in the
paper's NI reference: integrate a long transient, sample the Poincare map (the state once per
excitation period), detect the period multiple m, record m periods and take a DFT. With
``settle_tol > 0`` (opt-in; ``ADAPTIVE_SETTLE_TOL`` is the value measured on the Fig. 2 sweeps) the
transient stops early once the map has settled (:mod:`gearhbm.numerics.settling`), tested
after chunks of ``SETTLE_EVERY`` periods at first and of a quarter of the periods integrated so
far later (every chunk restarts CVODES, which adds noise of its own to a long transient);
``transient_periods`` is its length when it never settles. The rms
follows the paper (section 4.1, no factor 1/2): for a period-1 motion it is
sqrt(A_1^2 + A_2^2 + A_3^2) with A_r the amplitude of harmonic r of w0 = Lambda / q; for a
period-m motion the subharmonics up to the same frequency are included.

Once compiled (rent-or-buy, :mod:`gearhbm.numerics.cvodes_direct`) the same CVODES runs through
a direct C driver: the same numbers to the last bit, ~3x less time per point.

The exact dead zone (fmax/fmin) is integrated as it is: the right-hand side is continuous with
kinks in its derivative, which the error control of CVODES handles by shortening steps near
contact changes (no event location is needed for the accuracy asked here).
"""
from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gearhbm import caches, fourier
from gearhbm.validation import is_int as _is_int
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.numerics import cvodes_direct
from gearhbm.numerics.periods import detect_period
from gearhbm.numerics.settling import settled_period
from gearhbm.results.records import RMS_ORDERS, SweepResult, contact_regime, mesh_order_rms, rms_unit
from gearhbm.results.status import Status, check_on_failure

__all__ = ["IntegrationOptions", "SETTLE_EVERY", "ADAPTIVE_SETTLE_TOL", "simulate", "steady_state", "sweep",
           "clear_cache"]

_METHODS = ("adams", "bdf")
SETTLE_EVERY = 8     # periods between the first settling tests of the adaptive transient (then K / 4)
ADAPTIVE_SETTLE_TOL = 5e-8   # the settle_tol measured on the Fig. 2 sweeps (benchmarks/README.md)


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
        and np.isfinite(v)


@dataclass(frozen=True)
class IntegrationOptions:
    """Settings of the numerical-integration reference (study-file section ``ni``).

    Attributes
    ----------
    rtol, atol : float
        CVODES relative and absolute tolerances. The defaults give rms values good to a few
        1e-7 relative on the paper preset (measured against rtol = 1e-12), far below the 0.1 %
        HBM/NI agreement, and a Poincare-map noise floor (~1e-7) well under period_tol.
    transient_periods : int
        Excitation periods integrated and discarded before the Poincare map is sampled: the
        length of the transient, or with ``settle_tol > 0`` its maximum (a motion that never
        settles, chaotic or quasi-periodic, runs all of it).
    max_period : int
        Largest period multiple m that is detected; the map is sampled for 2 * max_period periods.
    period_tol : float
        Tolerance of the period test |x_{k+m} - x_k|_inf <= period_tol * scale, with scale the
        largest state component seen on the map (at least the largest backlash).
    record_periods : int
        Length of the recorded window, in periods, when no period <= max_period is found.
    samples_per_period : int
        Time samples per excitation period in the recorded window (DFT resolution).
    harmonics : int
        Harmonics of w0 = Lambda / q whose amplitudes are reported.
    rms_harmonics : int
        N of p_rms (3 = the paper's): the rms sums the DFT bins of the first N harmonics of each
        mesh's own frequency and, on a period-m motion, their 1/m subharmonics
        (:func:`gearhbm.results.records.mesh_order_rms`); for n_l = 1 every bin with 0 < w <= N w0.
    rms_orders : str
        "mesh" (default) as above, or "fundamental": every bin 0 < w <= N w0 for every mesh.
    method : str
        CVODES multistep method, "adams" (default; the problem is not stiff) or "bdf".
    max_steps : int
        CVODES step limit between two output points (a period needs a few hundred steps at
        Lambda ~ 0.1; the limit only bounds the time lost on a diverging motion).
    settle_tol : float
        Adaptive transient: stop as soon as the last 2 * max_period + 1 map samples pass the
        period test with margin and the estimated distance of the last one from its limit (the
        geometric tail of the lag-m differences, see
        :func:`~gearhbm.numerics.settling.settled_period`) is <= settle_tol * scale; tested every
        max(``SETTLE_EVERY``, K / 4) periods, K the periods integrated so far. 0 = the fixed
        transient of ``transient_periods`` periods, in one CVODES call (the default: the
        adaptive transient is 1.4-2x faster per point, not the 3x that would pay for a changed
        reference). With ``ADAPTIVE_SETTLE_TOL`` = 5e-8 the rms of the Fig. 2 sweeps' periodic
        points moves by at most 1.6e-6 relative, point by point 1.25e-6: the integrator's own
        noise there (a 1e-12 change of the start state moves the fixed answer by up to 8e-7),
        and a down sweep leaving a chaotic band may land on another coexisting attractor; see
        ``benchmarks/README.md``.
    """

    rtol: float = 1e-9
    atol: float = 1e-11
    transient_periods: int = 300
    max_period: int = 16
    period_tol: float = 1e-6
    record_periods: int = 8
    samples_per_period: int = 256
    harmonics: int = 9
    rms_harmonics: int = 3
    rms_orders: str = "mesh"
    method: str = "adams"
    max_steps: int = 50000
    settle_tol: float = 0.0

    def __post_init__(self):
        if not (_is_num(self.rtol) and 0 < self.rtol <= 1e-3):
            raise ArgumentError("rtol", self.rtol, "a number in (0, 1e-3]")
        if not (_is_num(self.atol) and self.atol > 0):
            raise ArgumentError("atol", self.atol, "a number > 0")
        if not (_is_int(self.transient_periods) and self.transient_periods >= 0):
            raise ArgumentError("transient_periods", self.transient_periods, "an integer >= 0")
        if not (_is_int(self.max_period) and 1 <= self.max_period <= 256):
            raise ArgumentError("max_period", self.max_period, "an integer in [1, 256]")
        if not (_is_num(self.period_tol) and 0 < self.period_tol < 1):
            raise ArgumentError("period_tol", self.period_tol, "a number in (0, 1)")
        if not (_is_int(self.record_periods) and self.record_periods >= 1):
            raise ArgumentError("record_periods", self.record_periods, "an integer >= 1")
        if not (_is_int(self.harmonics) and self.harmonics >= 1):
            raise ArgumentError("harmonics", self.harmonics, "an integer >= 1")
        if not (_is_int(self.rms_harmonics) and self.rms_harmonics >= 1):
            raise ArgumentError("rms_harmonics", self.rms_harmonics, "an integer >= 1")
        # The DFT of an M-period window must resolve bin M * max(harmonics, rms_harmonics).
        q_min = 2 * max(self.harmonics, self.rms_harmonics) + 1
        if not (_is_int(self.samples_per_period) and self.samples_per_period >= q_min):
            raise ArgumentError("samples_per_period", self.samples_per_period,
                              f"an integer >= 2 * max(harmonics, rms_harmonics) + 1 = {q_min}")
        if self.rms_orders not in RMS_ORDERS:
            raise ArgumentError("rms_orders", self.rms_orders, f"one of {list(RMS_ORDERS)}")
        if self.method not in _METHODS:
            raise ArgumentError("method", self.method, f"one of {list(_METHODS)}")
        if not (_is_int(self.max_steps) and self.max_steps >= 100):
            raise ArgumentError("max_steps", self.max_steps, "an integer >= 100")
        if not (_is_num(self.settle_tol) and 0 <= self.settle_tol <= self.period_tol):
            raise ArgumentError("settle_tol", self.settle_tol,
                                f"0 (fixed transient) or a number in (0, period_tol = {self.period_tol:g}]")

    @classmethod
    def from_dict(cls, d: dict | None) -> "IntegrationOptions":
        """Options from a plain dict (e.g. the ``ni`` section of a study file)."""
        d = dict(d or {})
        names = [f.name for f in dataclasses.fields(cls)]
        for k in d:
            if k not in names:
                raise ArgumentError(k, d[k], f"a known option: {', '.join(names)}")
        return cls(**d)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "IntegrationOptions":
        return dataclasses.replace(self, **changes)


def _options(options) -> IntegrationOptions:
    if options is None:
        return IntegrationOptions()
    if isinstance(options, IntegrationOptions):
        return options
    if isinstance(options, dict):
        return IntegrationOptions.from_dict(options)
    raise ArgumentError("options", options, "an IntegrationOptions, a dict of options or None")


# --- the cached CVODES integrators ----------------------------------------------------------------
# Keyed by model class and shape (the only structural inputs of the right-hand side), the output
# grid and the solver settings. Building one takes ~1 ms, so a small LRU bound is enough to keep
# simulate() calls with many different lengths from growing memory without limit.
_CACHE: "OrderedDict[tuple, ca.Function]" = caches.register("integrate", OrderedDict())
_CACHE_SIZE = 64


def clear_cache() -> None:
    """Forget every cached integrator (they are rebuilt on demand)."""
    caches.clear("integrate")


def _integrator(model, n_periods: int, per_period: int, opts: IntegrationOptions) -> ca.Function:
    """CVODES Function (x0, p=P) -> xf of shape (2L, n_periods * per_period).

    Output column j is the state at s = (j + 1) / per_period periods after the start.
    """
    key = (type(model), model.shape, int(n_periods), int(per_period), opts.rtol, opts.atol,
           opts.method, opts.max_steps)
    F = _CACHE.get(key)
    if F is not None:
        _CACHE.move_to_end(key)
        return F
    L = model.n_mesh
    s = ca.SX.sym("s")
    y = ca.SX.sym("y", 2 * L)
    P = ca.SX.sym("P", model.layout.size)
    T = 2 * np.pi * model.shape.ratio_den / P[0]
    ode = T * model.rhs()(T * s, y, P)
    grid = (np.arange(1, n_periods * per_period + 1) / per_period).tolist()
    cv = {"reltol": float(opts.rtol), "abstol": float(opts.atol),
          "linear_multistep_method": opts.method, "max_num_steps": int(opts.max_steps)}
    F = ca.integrator(f"gear_ni_{n_periods}x{per_period}", "cvodes",
                      {"t": s, "x": y, "p": P, "ode": ode}, 0.0, grid, cv)
    _CACHE[key] = F
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return F


def _run(model, Pv, y0, n_periods, per_period, opts, Lambda) -> np.ndarray:
    """Integrate n_periods from y0; returns the states on the grid, shape (n*per, 2L)."""
    F = _integrator(model, n_periods, per_period, opts)
    grid = np.arange(1, n_periods * per_period + 1) / per_period     # F's output times
    check = lambda: (_integrator(model, 1, 8, opts), np.arange(1, 9) / 8)   # noqa: E731
    try:
        # The direct CVODES driver when compiled (same numbers, 3-4x faster), else F itself.
        X = cvodes_direct.run((type(model), model.shape), F, check, y0, Pv, grid, opts)
    except RuntimeError as e:
        if "KeyboardInterrupt" in str(e):  # CasADi turns Ctrl-C inside CVODES into a RuntimeError
            raise KeyboardInterrupt from None
        lines = str(e).strip().splitlines()
        why = (lines[-1] if lines else repr(e)).rstrip(". ")
        raise ConvergenceError(
            f"CVODES failed at Lambda = {Lambda:.6g} within {n_periods} period(s) "
            f"(rtol={opts.rtol:g}): {why}. The motion may diverge; otherwise try "
            f"method='bdf' or a larger max_steps.") from None
    if not np.all(np.isfinite(X)):
        bad = int(np.argmax(~np.all(np.isfinite(X), axis=1)))
        raise ConvergenceError(
            f"integration at Lambda = {Lambda:.6g} produced a non-finite state after "
            f"{(bad + 1) / per_period:.4g} period(s): the motion diverges (parametric instability "
            f"without tooth separation?) or the tolerances are too loose")
    return X


def _map_sequence(model, Pv, y, opts, Lambda) -> np.ndarray:
    """Map samples x_0 = y, x_1, ..., x_K: the transient and, last, the period-test window.

    K = transient_periods + 2 max_period for a fixed transient (one integrator call). Adaptive
    (settle_tol > 0): chunks of max(SETTLE_EVERY, K / 4) periods until the sequence has settled
    or K reaches that maximum; a settled period-m sequence is extended to K = transient_periods
    + 2 max_period (mod m), so that the window starts on the same orbit point as the fixed one.
    """
    n_map = 2 * opts.max_period
    total = opts.transient_periods + n_map
    if opts.settle_tol == 0:
        return np.vstack([y[None, :], _run(model, Pv, y, total, 1, opts, Lambda)])
    backlash = float(np.max(model.params.backlash))
    X = np.vstack([y[None, :], _run(model, Pv, y, n_map, 1, opts, Lambda)])
    while X.shape[0] - 1 < total:
        left = total - (X.shape[0] - 1)
        scale = max(float(np.max(np.abs(X[-n_map - 1:]))), backlash)
        m = settled_period(X, opts.max_period, opts.period_tol, opts.settle_tol, scale)
        n_more = left % m if m else min(max(SETTLE_EVERY, X.shape[0] // 4), left)
        if n_more:
            X = np.vstack([X, _run(model, Pv, X[-1], n_more, 1, opts, Lambda)])
        if m:
            break
    return X


def _check_inputs(model, Lambda, y0):
    if not (_is_num(Lambda) and Lambda > 0):
        raise ArgumentError("Lambda", Lambda, "a finite mesh frequency > 0")
    n = 2 * model.n_mesh
    if y0 is None:
        return np.concatenate([model.params.static_deflection(), np.zeros(model.n_mesh)])
    y = np.asarray(y0, dtype=float).ravel()
    if y.shape != (n,) or not np.all(np.isfinite(y)):
        raise ArgumentError("y0", y0, f"{n} finite numbers [p_1..p_L, p_1'..p_L']")
    return y


def simulate(model, Lambda: float, y0=None, periods: int = 10, samples_per_period: int = 256,
             options: IntegrationOptions | None = None):
    """Time history from t = 0.

    Parameters
    ----------
    model : GearTrainModel
    Lambda : float
        Mesh frequency of mesh 1.
    y0 : array_like (2L,), optional
        Initial state [p, p']; default the static deflection at rest.
    periods : int
        Number of excitation periods T = 2 pi q / Lambda to integrate.
    samples_per_period : int
        Output samples per period.
    options : IntegrationOptions, optional
        Only the solver settings (rtol, atol, method, max_steps) are used.

    Returns
    -------
    t : ndarray (periods * samples_per_period + 1,)
        Times, t[0] = 0 and t[-1] = periods * T.
    Y : ndarray (len(t), 2L)
        States; Y[0] = y0.
    """
    opts = _options(options)
    y = _check_inputs(model, Lambda, y0)
    if not (_is_int(periods) and periods >= 1):
        raise ArgumentError("periods", periods, "an integer >= 1")
    if not (_is_int(samples_per_period) and samples_per_period >= 1):
        raise ArgumentError("samples_per_period", samples_per_period, "an integer >= 1")
    T = model.excitation_period(Lambda)
    X = _run(model, model.P(Lambda), y, periods, samples_per_period, opts, Lambda)
    t = T * np.arange(periods * samples_per_period + 1) / samples_per_period
    return t, np.vstack([y[None, :], X])


def steady_state(model, Lambda: float, y0=None, options: IntegrationOptions | None = None) -> dict:
    """Steady-state response at one mesh frequency by long-time integration.

    Integrates ``transient_periods`` periods from y0 (fewer once the map has settled, with
    ``settle_tol > 0``), samples the Poincare map (the state at t = kT) for 2 * max_period
    further periods, detects the period multiple m, records m periods (``record_periods`` if not
    periodic) at ``samples_per_period`` samples per period and takes the DFT of the recorded p.

    Parameters
    ----------
    model : GearTrainModel
    Lambda : float
    y0 : array_like (2L,), optional
        Initial state; default the static deflection at rest.
    options : IntegrationOptions or dict, optional

    Returns
    -------
    dict with
        ``Lambda``; ``period`` (m, 0 = no period <= max_period found);
        ``period_residuals`` (max_period,) max |x_{k+m} - x_k| / scale on the map for each m;
        ``mean`` (L,); ``rms`` (L,) sqrt of the summed squared DFT amplitudes of every bin with
        0 < w <= rms_harmonics * w0, w0 = Lambda / q; ``amplitudes`` (L, harmonics) amplitudes
        of harmonics 1..harmonics of w0; ``coefficients`` (L, 2R+1) the window's real Fourier
        coefficients in bins of w0 / window_periods; ``contact`` (L,) regime codes of
        :func:`gearhbm.results.contact_regime`; ``poincare`` (2 max_period + 1, 2L) the map
        samples after the transient; ``window_periods``; ``t`` (window_periods * Q,) and
        ``samples`` (window_periods * Q, 2L) the recorded window (t from its start);
        ``final_state`` (2L,) the state at the end of the window, one whole number of periods
        after the last map sample (use it to start the next frequency); ``transient_periods``
        the periods integrated before the map samples (``transient_periods`` of the options
        unless the adaptive transient stopped early); ``status``
        (``Status.COMPLETED``), ``success`` and ``message`` as on every result (an integrator
        failure raises ConvergenceError).
    """
    opts = _options(options)
    y = _check_inputs(model, Lambda, y0)
    grid = model.params.rms_grid() if opts.rms_orders == "mesh" else None
    q_min = 2 * max(opts.harmonics, opts.rms_harmonics * rms_unit(grid)) + 1
    if opts.samples_per_period < q_min:
        raise ArgumentError("samples_per_period", opts.samples_per_period, f"an integer >= {q_min} (2 N max(n_l q) + 1: "
                            "the DFT must resolve N harmonics of the fastest mesh)")
    L = model.n_mesh
    Pv = model.P(Lambda)
    n_map = 2 * opts.max_period
    # Transient and map sampling together: the per-period outputs are the map for free.
    X = _map_sequence(model, Pv, y, opts, Lambda)
    poincare = X[-n_map - 1:]
    scale = max(float(np.max(np.abs(poincare))), float(np.max(model.params.backlash)))
    m, residuals = detect_period(poincare, opts.max_period, opts.period_tol, scale, residuals=True)

    M = m if m else opts.record_periods
    Q = opts.samples_per_period
    W = _run(model, Pv, poincare[-1], M, Q, opts, Lambda)
    samples = np.vstack([poincare[-1][None, :], W[:-1]])     # M*Q equally spaced, no end point
    final = W[-1].copy()

    R = max(opts.harmonics, opts.rms_harmonics * rms_unit(grid)) * M
    coeffs = fourier.coefficients_from_samples(samples[:, :L].T, R)     # (L, 2R+1)
    amps = fourier.amplitudes(coeffs)                                  # bins k w0 / M, k = 1..R
    rms = mesh_order_rms(amps, grid, opts.rms_harmonics, M)
    harm = amps[:, M - 1::M][:, :opts.harmonics]
    T = model.excitation_period(Lambda)
    return {
        "Lambda": float(Lambda),
        "period": m,
        "period_residuals": residuals,
        "mean": coeffs[:, 0].copy(),
        "rms": rms,
        "amplitudes": harm,
        "coefficients": coeffs,
        "contact": contact_regime(samples[:, :L].T, model.params.backlash, model.shape.linear_mask),
        "poincare": poincare,
        "window_periods": M,
        "t": T * np.arange(M * Q) / Q,
        "samples": samples,
        "final_state": final,
        "transient_periods": int(X.shape[0] - 1 - n_map),
        "status": Status.COMPLETED,      # a failed integration raises ConvergenceError instead
        "success": True,
        "message": "",
    }


def sweep(model, Lambdas, direction: str = "up", y0=None, options: IntegrationOptions | None = None,
          progress=None, on_failure: str = "record") -> SweepResult:
    """Frequency sweep by numerical integration, each frequency started from the last state.

    Parameters
    ----------
    model : GearTrainModel
    Lambdas : array_like
        Mesh frequencies; sorted ascending for ``direction="up"``, descending for ``"down"``.
    direction : {"up", "down"}
    y0 : array_like (2L,), optional
        State at the first frequency; default the static deflection with zero velocity.
    options : IntegrationOptions or dict, optional
    progress : callable, optional
        ``progress(i, n, Lambda)`` after every finished point, i = 1..n the number done.
    on_failure : {"record", "raise"}
        When the integrator fails at a point: "record" (default) returns the points before it
        with status FAILED; "raise" raises the ConvergenceError.

    Returns
    -------
    SweepResult
        Rows in sweep order. ``meta["status"]`` is a :class:`~gearhbm.results.status.Status`
        (written as its plain string): COMPLETED; INTERRUPTED when a KeyboardInterrupt arrived
        (the finished points are returned, not lost); or FAILED when the integrator failed at
        a point (``meta["message"]`` says why; the points before it are returned);
        ``Status(meta["status"]).success`` tells a complete sweep. ``meta["options"]`` holds the
        options used.
    """
    opts = _options(options)
    check_on_failure(on_failure)
    if direction not in ("up", "down"):
        raise ArgumentError("direction", direction, "'up' or 'down'")
    lam = np.atleast_1d(np.asarray(Lambdas, dtype=float)).ravel()
    if lam.size == 0 or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise ArgumentError("Lambdas", Lambdas, "a non-empty list of finite frequencies > 0")
    lam = np.sort(lam) if direction == "up" else np.sort(lam)[::-1]
    state = _check_inputs(model, float(lam[0]), y0)
    if progress is not None and not callable(progress):
        raise ArgumentError("progress", progress, "a callable progress(i, n, Lambda) or None")

    L, n = model.n_mesh, lam.size
    rows = []
    status, message = Status.COMPLETED, ""
    t_start = time.perf_counter()
    try:
        for i, Lam in enumerate(lam):
            r = steady_state(model, float(Lam), state, opts)
            rows.append(r)
            state = r["final_state"]
            if progress is not None:
                progress(i + 1, n, float(Lam))
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, f"interrupted by the user after {len(rows)} of {n} points"
    except ConvergenceError as e:
        if on_failure == "raise":
            raise
        status, message = Status.FAILED, str(e)

    k = len(rows)
    H = opts.harmonics

    def stack(key, shape, dtype=float):
        return np.array([r[key] for r in rows], dtype=dtype).reshape((k,) + shape)

    return SweepResult(
        direction=direction,
        Lambda=lam[:k].copy(),
        rms=stack("rms", (L,)),
        mean=stack("mean", (L,)),
        period=stack("period", (), dtype=int),
        amplitudes=stack("amplitudes", (L, H)),
        contact=stack("contact", (L,), dtype=int),
        poincare=[r["poincare"] for r in rows],
        final_state=stack("final_state", (2 * L,)),
        transient=stack("transient_periods", (), dtype=int) if opts.settle_tol > 0 else None,
        coefficients=np.array([r["coefficients"][:, :2 * H + 1] if r["period"] == 1
                               else np.full((L, 2 * H + 1), np.nan) for r in rows]).reshape(k, L, 2 * H + 1),
        meta={"status": status, "message": message, "n_requested": int(n), "n_done": k,
              "options": opts.as_dict(), "integrator": "cvodes", "smoothing": model.smoothing,
              "elapsed_s": time.perf_counter() - t_start},
    )
