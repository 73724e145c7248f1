"""Floquet stability of harmonic-balance periodic solutions.

Along a periodic orbit p(t) given by its Fourier coefficients x (``gearhbm.fourier`` layout, one
block of 2R+1 per mesh, fundamental w0 = Lambda / (q m)), the variational equation

    z' = A(t) z,   A(t) = [[0, I], [-W diag(kappa(t) g'(p(t))), -C]]

is integrated over one period T = 2 pi q m / Lambda from Z(0) = I; the monodromy M = Z(T) has the
Floquet multipliers as eigenvalues. trace A = -trace C is constant, so det M = exp(-trace(C) T)
exactly (Liouville); every result carries that check. It is necessary, not sufficient: the error
fixed-step RK4 makes where g' jumps leaves det M almost untouched (measured: 1e-9 Liouville
error with a 2e-3 error in M), which is why the tests also compare with cvodes and with finite
differences of the flow map.

Two integrators, both built once per model shape with x and P as symbolic inputs (a change of
Lambda or of any other parameter never rebuilds anything), kept in the "floquet" cache of
``gearhbm.caches`` (built by :mod:`gearhbm.numerics.monodromy`):

``rk4`` (default)
    fixed-step classical RK4 on the 2L x 2L matrix ODE. All stage times are fixed fractions of
    T, so the orbit and its derivative at the stages are constant matrices times x, and the
    stiffness at the stages is a constant table times coefficients from P: no trigonometry runs
    per call. Blocks of 8 steps (their stage slopes, then the steps) are one SX function, stepped
    with ``mapaccum``; one function per refinement level, compiled to a shared library when that
    pays and kept in the persistent cache of :mod:`gearhbm.compiled` (see
    :class:`gearhbm.numerics.monodromy.Kernel`: interpreted until its calls have cost one
    compile, loaded at once when cached; every batch size is a ``map`` of the same function). g' comes from the model's clearance expression: its CasADi
    derivative at the stage ("sample"), or its mean over the stage's share of the step
    ("average", the default for the exact dead zone). Averaging resolves where p crosses +-b
    inside a step: the error falls as O(h^2) instead of O(h), and M becomes a continuous
    function of x and P (with sampling it is piecewise constant in x, with jumps of up to 7e-3
    in |mu| at 512 steps, which defeat any secant location of a bifurcation).
``cvodes``
    a CasADi cvodes integrator on the same matrix ODE in scaled time s = t / T, with x and P as
    its parameters. Adams with functional iteration by default: the problem is not stiff, it is
    twice as fast as BDF here, and it needs no Jacobian at all (casadi issue 4383 reported a
    wrong cvodes Jacobian). No ``if_else`` in the RHS (casadi issue 2669): the fmax/fmin
    derivatives are plain comparisons.

Measured on the paper preset, R = 3, two meshes, an orbit crossing both clearances (see
``benchmarks/bench_floquet.py``): cvodes ~1.2 ms per monodromy; rk4 512 steps JIT ~0.065 ms
(~0.09 ms for analyse, eigenvalues included; 0.6-1 s compile once per shape, then a 0.1 ms
load from the persistent cache in every later process), interpreted ~0.7 ms; relative error of M 4e-6 against a tight cvodes reference.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics import monodromy
from gearhbm.numerics.floquet_options import AUTO_SAMPLE_EPS, METHODS, THREADS_ENV, FloquetOptions, env_threads
from gearhbm.results.floquet import CROSSINGS, FloquetResult, classify_crossing, crossing_between
from gearhbm.validation import is_int

__all__ = ["Floquet", "FloquetOptions", "FloquetResult", "classify_crossing", "crossing_between",
           "clear_cache", "THREADS_ENV", "METHODS", "AUTO_SAMPLE_EPS", "CROSSINGS"]


def clear_cache() -> None:
    """Forget every built Floquet function (the next Floquet rebuilds and recompiles)."""
    monodromy.clear_cache()        # the "floquet" cache of gearhbm.caches


class Floquet:
    """Floquet multipliers of harmonic-balance solutions of one model shape.

    The CasADi function is built once per (shape, R, m, numerical options) and shared by every
    instance (the "floquet" cache); x and P are its inputs, so Lambda and all other parameters can
    change from call to call. An instance keeps preallocated call buffers, so it is not
    thread-safe; use one instance per thread.

    Parameters
    ----------
    model : GearTrainModel
        Only its shape is used; P carries every number.
    harmonics : int
        R, harmonics per mesh in the coefficient vector x.
    period_multiple : int
        m (1 for period-1 motion, 2 for period-2, ...); the fundamental is Lambda / (q m).
    options : FloquetOptions
    """

    def __init__(self, model: GearTrainModel, harmonics: int, period_multiple: int = 1,
                 options: FloquetOptions = FloquetOptions()):
        if not is_int(harmonics) or harmonics < 1:
            raise ArgumentError("harmonics", harmonics, "an integer >= 1")
        if not is_int(period_multiple) or period_multiple < 1:
            raise ArgumentError("period_multiple", period_multiple, "an integer >= 1")
        if not isinstance(options, FloquetOptions):
            raise ArgumentError("options", options, "a FloquetOptions")
        self.model = model
        self.shape = model.shape
        self.layout = model.layout
        self.R, self.m, self.options = int(harmonics), int(period_multiple), options
        self.n_mesh = self.shape.n_mesh
        self.n_x = self.n_mesh * (2 * self.R + 1)
        self.slope = options.resolved_slope(model.smoothing) if options.method == "rk4" else None
        key = monodromy.cache_key(self.shape, self.R, self.m, options, self.slope)
        self._cvodes = None if options.method == "rk4" else \
            monodromy.monodromy_function(self.shape, self.R, self.m, options, self.slope)
        self._kernels: dict = {}
        if options.method == "rk4":
            self._kernel(0)
        self.build_seconds = monodromy.BUILD_SECONDS.get(key, 0.0)
        # Calls go through a FunctionBuffer on preallocated arrays: ~30 us less per call than
        # converting NumPy arguments, which is a sizeable part of a 0.1 ms evaluation.
        n2 = 2 * self.n_mesh
        self._xb = np.zeros(self.n_x)
        self._Pb = np.zeros(self.layout.size)
        self._Mb = np.zeros(n2 * n2)
        self._buffers: dict = {}
        self._wmax: dict = {}
        self._maps: dict = {}
        s = self.layout.split(np.arange(self.layout.size))
        self._c_diag = np.array([int(s["C"][i][i]) for i in range(self.n_mesh)])

    @property
    def function(self) -> ca.Function:
        """The (x, P) -> M function now used at refinement level 0 (rk4: interpreted until
        compiling pays, see :class:`gearhbm.numerics.monodromy.Kernel`)."""
        return self._cvodes if self._cvodes is not None else self._kernel(0).function

    def _kernel(self, level: int):
        """The shared RK4 kernel with steps * 2**level steps per mesh cycle."""
        k = self._kernels.get(level)
        if k is None:
            opts = replace(self.options, steps=self.options.steps * 2**level)
            k = self._kernels[level] = monodromy.kernel(self.shape, self.R, self.m, opts, self.slope)
        return k

    def _level_function(self, level: int) -> ca.Function:
        return self._cvodes if self._cvodes is not None else self._kernel(level).function

    def _buffer(self, level: int):
        """Evaluator of the level's function on this instance's arrays (rebound when the kernel
        switches from interpreted to compiled)."""
        f = self._level_function(level)
        entry = self._buffers.get(level)
        if entry is None or entry[0] is not f:
            buf, ev = f.buffer()
            buf.set_arg(0, memoryview(self._xb))
            buf.set_arg(1, memoryview(self._Pb))
            buf.set_res(0, memoryview(self._Mb))
            entry = self._buffers[level] = (f, buf, ev)   # f and buf must stay alive with ev
        return entry[2]

    def _run(self, level: int, ev) -> None:
        """Call an evaluator of the level; interpreted calls are charged to the kernel."""
        k = self._kernels.get(level) if self._cvodes is None else None
        if k is None or k.compiled is not None:
            ev()
            return
        t0 = time.perf_counter()
        ev()
        k.charge(time.perf_counter() - t0)

    def level(self, P) -> int:
        """Step refinement for this Lambda: the RK4 step must resolve the fastest linear mode.

        ``steps`` is per mesh cycle, so at low Lambda a step spans more of the fastest natural
        period and the error grows like Lambda**-4.5 (measured: Liouville error 2.6e-5 at
        Lambda = 0.2 with 512 steps on the paper preset). Doubling the steps while
        Lambda < 0.3 omega_max (omega_max from W and the peak stiffness) keeps it below ~3e-7.
        """
        if self.options.method != "rk4" or not self.options.refine:
            return 0
        P = np.asarray(P, dtype=float)
        key = P[1:].tobytes()          # everything but Lambda: continuation in Lambda hits the cache
        wmax = self._wmax.get(key)
        if wmax is None:
            s = self.layout.split(P)
            W = np.array(s["W"], dtype=float)
            kh = np.abs(np.array(s["kh"], dtype=float)).reshape(self.n_mesh, -1)
            kmax = 1 + float(np.max(np.sum(kh, axis=1), initial=0.0))   # peak of the stiffest mesh
            wmax = math.sqrt(max(np.max(np.abs(np.linalg.eigvals(W))) * kmax, 1e-12))
            if len(self._wmax) > 64:
                self._wmax.clear()
            self._wmax[key] = wmax
        ratio = 0.3 * wmax / float(P[0])
        return 0 if ratio <= 1 else min(6, math.ceil(math.log2(ratio)))

    def period(self, P) -> float:
        """T = 2 pi q m / Lambda."""
        return 2 * np.pi * self.shape.ratio_den * self.m / float(P[0])

    def _load(self, x, P):
        x = np.asarray(x, dtype=float).ravel()
        P = np.asarray(P, dtype=float).ravel()
        if x.size != self.n_x:
            raise ArgumentError("x", x.size, f"{self.n_x} coefficients (L (2R+1))")
        if P.size != self.layout.size:
            raise ArgumentError("P", P.size, f"{self.layout.size} parameters")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ArgumentError("x" if not np.all(np.isfinite(x)) else "P",
                                "non-finite entries", "finite numbers")
        if not P[0] > 0:
            raise ArgumentError("Lambda", float(P[0]), "a mesh frequency > 0")
        return x, P

    def monodromy(self, x, P) -> np.ndarray:
        """Monodromy matrix M = Z(T) (2L x 2L) along the orbit with coefficients x.

        Raises
        ------
        ConvergenceError
            if the integrator fails (cvodes: step limit) or M is not finite.
        """
        x, P = self._load(x, P)
        return self._monodromy(x, P)

    def _monodromy(self, x, P) -> np.ndarray:
        """monodromy() on inputs already checked (continuation calls it at every point)."""
        self._xb[:] = x
        self._Pb[:] = P
        try:
            lev = self.level(P)
            self._run(lev, self._buffer(lev))
        except RuntimeError as err:
            raise ConvergenceError(f"Floquet {self.options.method} integration failed: "
                                   f"{str(err).splitlines()[-1]}") from None
        n2 = 2 * self.n_mesh
        M = self._Mb.reshape(n2, n2, order="F").copy()     # CasADi is column-major
        if not math.isfinite(M.sum()):
            raise ConvergenceError("Floquet monodromy matrix is not finite")
        return M

    def result(self, M: np.ndarray, P) -> FloquetResult:
        """FloquetResult of a monodromy matrix M computed for parameters P."""
        M = np.asarray(M, dtype=float)
        if not math.isfinite(M.sum()):
            raise ConvergenceError("Floquet monodromy matrix is not finite")
        return self._result(M, P)

    def _result(self, M, P) -> FloquetResult:
        mu = np.linalg.eigvals(M).astype(complex)
        mu = mu[np.argsort(-np.abs(mu), kind="stable")]
        T = self.period(P)
        ref = math.exp(-T * float(P[self._c_diag].sum()))
        lerr = abs(complex(np.prod(mu)) - ref) / ref
        amax = abs(complex(mu[0]))
        return FloquetResult(multipliers=mu, monodromy=M, period=T, liouville_error=lerr,
                             stable=amax <= 1 + self.options.unstable_tol, mu_abs_max=amax,
                             accurate=lerr <= self.options.liouville_tol)

    def analyse(self, x, P) -> FloquetResult:
        """Multipliers, stability and the Liouville accuracy check of one orbit."""
        return self.analyse_trusted(*self._load(x, P))

    def analyse_trusted(self, x, P) -> FloquetResult:
        """analyse() without the input checks, for callers whose x and P are finite arrays of
        the right sizes by construction (a converged continuation point)."""
        return self._result(self._monodromy(x, P), P)

    def analyse_many(self, X, Ps, parallelization: str = "serial") -> list[FloquetResult]:
        """:meth:`analyse` for many orbits in batched CasADi calls.

        Parameters
        ----------
        X : (n, L (2R+1)) coefficient vectors, one per row.
        Ps : (n, len(P)) parameter vectors, or one row used for all.
        parallelization : "serial" or "thread" (CasADi map; threads share the compiled code).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        Ps = np.atleast_2d(np.asarray(Ps, dtype=float))
        n = X.shape[0]
        if Ps.shape[0] == 1:
            Ps = np.repeat(Ps, n, axis=0)
        if Ps.shape[0] != n:
            raise ArgumentError("Ps", Ps.shape, f"one parameter row or {n} rows")
        for x, P in zip(X, Ps):
            self._load(x, P)
        if parallelization not in ("serial", "thread"):
            raise ArgumentError("parallelization", parallelization, "'serial' or 'thread'")
        return self.analyse_batch(X, Ps, threads=1 if parallelization == "serial" else 0)

    BATCH = 32   # orbits per batched call: enough to keep two threads busy, few map sizes

    def analyse_batch(self, X, Ps, threads: int | None = None) -> list[FloquetResult]:
        """analyse_trusted() of many orbits (rows of X, Ps): one CasADi map per refinement level
        and batch, its orbits spread over threads. The same compiled function runs per orbit, so
        the results are bit for bit those of analyse()."""
        X = np.asarray(X, dtype=float)
        Ps = np.asarray(Ps, dtype=float)
        n = X.shape[0]
        if threads is None:
            threads = self.options.threads
        if not threads:
            threads = env_threads() or (os.cpu_count() or 1)
        threads = max(1, min(self.BATCH, threads))
        if self.options.method != "rk4" or n == 1:
            return [self.analyse_trusted(x, P) for x, P in zip(X, Ps)]
        levels = np.array([self.level(P) for P in Ps])
        out: list = [None] * n
        n2 = 2 * self.n_mesh
        for lev in np.unique(levels):
            idx = np.flatnonzero(levels == lev)
            for c0 in range(0, len(idx), self.BATCH):
                chunk = idx[c0:c0 + self.BATCH]
                xb, pb, mb, ev = self._batch_function(int(lev), len(chunk), threads)
                xb[:] = X[chunk].ravel()          # column-major (n_x, size): orbit after orbit
                pb[:] = Ps[chunk].ravel()
                try:
                    self._run(int(lev), ev)      # a FunctionBuffer: the GIL is released while it runs
                except RuntimeError as err:
                    raise ConvergenceError(f"Floquet rk4 integration failed: {str(err).splitlines()[-1]}") from None
                Ms = mb.reshape(n2, len(chunk) * n2, order="F")     # horzcat of the matrices
                for j, i in enumerate(chunk):
                    out[i] = self.result(Ms[:, j * n2:(j + 1) * n2].copy(), Ps[i])
        return out

    def _batch_function(self, level: int, size: int, threads: int):
        key = (level, size, threads)
        base = self._level_function(level)
        f = self._maps.get(key)
        if f is None or f[5] is not base:
            f = base.map(size, "serial") if threads == 1 or size == 1 else \
                base.map(size, "thread", min(threads, size))
            n2 = 2 * self.n_mesh
            xb, pb, mb = np.zeros(self.n_x * size), np.zeros(self.layout.size * size), np.zeros(n2 * n2 * size)
            buf, ev = f.buffer()
            buf.set_arg(0, memoryview(xb))
            buf.set_arg(1, memoryview(pb))
            buf.set_res(0, memoryview(mb))
            f = self._maps[key] = (xb, pb, mb, ev, buf, base, f)    # buf, base, f must outlive ev
        return f[:4]
