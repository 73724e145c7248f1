"""The CasADi functions (x, P) -> monodromy matrix M of Floquet analysis, built once per shape.

Two builders (see :mod:`gearhbm.numerics.floquet` for why and how fast): fixed-step RK4 on
constant stage tables (JIT-compiled), and a CVODES reference in scaled time. Both take the HB
coefficients x and the flat parameter vector P as inputs, so no parameter change rebuilds
anything. Built functions are kept in the "floquet" cache of :mod:`gearhbm.caches`, shared by
every model instance of the same shape.
"""
from __future__ import annotations

import atexit
import logging
import os
import sys
import time

import casadi as ca
import numpy as np

from gearhbm import caches, compiled, fourier
from gearhbm.model.equations import ParameterLayout, Shape, clearance, excitation
from gearhbm.numerics.floquet_options import FloquetOptions

_log = logging.getLogger(__name__)


# --- symbolic building blocks -----------------------------------------------------------------
def _slope_functions(layout: ParameterLayout):
    """dg_l/dp(p, P) for each mesh, by CasADi differentiation of the model's clearance."""
    ps = ca.SX.sym("p")
    P = ca.SX.sym("P", layout.size)
    return [ca.Function(f"dg{l + 1}", [ps, P], [ca.jacobian(clearance(layout, P, ps, l), ps)])
            for l in range(layout.shape.n_mesh)]


def _step_rhs(Z, S, W, C, L):
    """A Z for A = [[0, I], [-W diag(S), -C]] without forming A (S: L x 1 stage slopes)."""
    top, bot = Z[:L, :], Z[L:, :]
    return ca.vertcat(bot, -ca.mtimes(W, ca.repmat(S, 1, 2 * L) * top) - ca.mtimes(C, bot))


def _mats(layout: ParameterLayout, P):
    s = layout.split(P)
    L = layout.shape.n_mesh
    W = ca.vertcat(*[ca.horzcat(*s["W"][i]) for i in range(L)])
    C = ca.vertcat(*[ca.horzcat(*s["C"][i]) for i in range(L)])
    return W, C


def _kappa_coefficients(layout: ParameterLayout, P):
    """Stiffness harmonics of each mesh with the mesh phase folded in (L*K*2 column).

    kappa_l = 1 + sum_h a_h cos(h th_l) + b_h sin(h th_l) with th_l = n_l Lambda t + Gamma_l, as in
    ``model.excitation``; writing th_l = th0 + Gamma_l turns it into 1 + sum_h a'_h cos(h th0) +
    b'_h sin(h th0) with (a', b') rotated by h Gamma. Then the cos/sin at every RK4 stage are
    constants (th0 is a fixed fraction of the period) and no trigonometry runs per call.
    """
    s = layout.split(P)
    out = []
    for l in range(layout.shape.n_mesh):
        phase = s["phases"][l]
        for h in range(layout.shape.n_stiffness_harmonics):
            a, b = s["kh"][l][h]
            if phase is None:       # mesh 1 and shaft elements (whose stage ignores them)
                out += [a, b]
            else:
                c, sn = ca.cos((h + 1) * phase), ca.sin((h + 1) * phase)
                out += [a * c + b * sn, b * c - a * sn]
    return ca.vertcat(*out) if out else ca.SX(0, 1)


def _stage_table(shape: Shape, R: int, m: int, N: int, average: bool) -> np.ndarray:
    """Constant inputs of the stage function at the 2N half-step stage times s_j = j / (2N).

    Rows: Fourier basis (2R+1) at tau = w0 t = 2 pi s, its d/dtau (2R+1), cos/sin(h th0_l) of
    every mesh and stiffness harmonic, and the half-width in tau of the window averaged over.
    th0_l = n_l Lambda t = 2 pi (q n_l) m s, with q n_l an integer (exact); th0_1 = 2 pi q m s.
    """
    L, K = shape.n_mesh, shape.n_stiffness_harmonics
    j = np.arange(2 * N)
    s = j / (2 * N)
    tau = 2 * np.pi * s
    B = fourier.basis_rows(R, tau)
    dB = np.zeros_like(B)
    for k in range(1, R + 1):
        dB[:, 2 * k - 1] = -k * np.sin(k * tau)
        dB[:, 2 * k] = k * np.cos(k * tau)
    rows = [B.T, dB.T]
    for l in range(L):
        mult = shape.cycles(l) * m
        for h in range(1, K + 1):
            th = 2 * np.pi * ((h * mult * j) % (2 * N)) / (2 * N)   # reduce first: exact period
            rows += [np.cos(th)[None], np.sin(th)[None]]
    # Windows that tile the period with the Simpson weights of RK4: a step node carries h/3
    # (h/6 either side), a step midpoint 2h/3 (h/3 either side); in tau, h = 2 pi / N.
    half = np.where(j % 2 == 0, 1.0 / 6, 1.0 / 3) * 2 * np.pi / N
    rows.append((half if average else 0 * half)[None])
    return np.vstack(rows)


# Smallest averaging window (in units of p). Below it the divided difference would lose digits
# (rounding ~ 1e-16 |p| / d); at 1e-6 that is ~1e-10 of the slope, and a window this narrow
# only blurs a crossing by 1e-6 in p.
_MIN_WINDOW = 1e-6


def _stage_function(layout: ParameterLayout, R: int, average: bool) -> ca.Function:
    """kappa_l(t_j) * g_l'(p_l(t_j)) at one stage, from a column of the stage table (1 for a shaft).

    ``average=False``: g' is CasADi's derivative of the model's clearance at p(t_j).
    ``average=True``: g' is replaced by its mean over the stage's window under a linear model of
    p there, [g(p + d) - g(p - d)] / (2 d) with d = |dp/dtau| * half-width (the same clearance
    expression). For the exact dead zone this resolves the crossing time of +-b inside a step:
    fixed-step RK4 goes from O(h) (the jump of g') to O(h^2), measured.
    """
    sh = layout.shape
    L, K, nc = sh.n_mesh, sh.n_stiffness_harmonics, 2 * R + 1
    col = ca.SX.sym("c", 2 * nc + 2 * L * K + 1)
    x = ca.SX.sym("x", L * nc)
    kc = ca.SX.sym("kc", 2 * L * K)
    P = ca.SX.sym("P", layout.size)
    ps = ca.SX.sym("p")
    out = []
    for l in range(L):
        if sh.is_shaft(l):          # linear element: kappa g' = 1, structurally
            out.append(ca.SX(1))
            continue
        xl = x[l * nc:(l + 1) * nc]
        p = ca.dot(col[:nc], xl)
        g = clearance(layout, P, ps, l)
        if average:
            d = ca.fmax(ca.fabs(ca.dot(col[nc:2 * nc], xl)) * col[-1], _MIN_WINDOW)
            dg = (ca.substitute(g, ps, p + d) - ca.substitute(g, ps, p - d)) / (2 * d)
        else:
            dg = ca.substitute(ca.jacobian(g, ps), ps, p)
        kap = 1
        for h in range(K):
            r, c = 2 * nc + 2 * (l * K + h), 2 * (l * K + h)
            kap = kap + kc[c] * col[r] + kc[c + 1] * col[r + 1]
        out.append(kap * dg)
    return ca.Function("floquet_stage", [col, x, kc, P], [ca.vertcat(*out)])


def _block_size(N: int) -> int:
    """RK4 steps unrolled per mapaccum iteration (measured: 8 is ~10 % faster than 1, and its
    SX block of ~6000 instructions still JIT-compiles in under a second)."""
    for b in (8, 4, 2):
        if N % b == 0:
            return b
    return 1


def _build_rk4(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str) -> ca.Function:
    layout = ParameterLayout(shape)
    L, q = shape.n_mesh, shape.ratio_den
    nc = 2 * R + 1
    N = opts.steps * q * m          # steps per mesh-1 cycle 2 pi / Lambda
    B = _block_size(N)
    average = slope == "average"

    # Stage table columns of each block of B steps: stages 2Bj .. 2B(j+1) (the last one is the
    # first of the next block; stage 2N is stage 0 because A is T-periodic).
    table = _stage_table(shape, R, m, N, average)
    cols = (2 * B * np.arange(N // B)[:, None] + np.arange(2 * B + 1)[None, :]) % (2 * N)
    blocks = ca.DM(table[:, cols.ravel()])
    nr = table.shape[0]

    # One block: the 2B+1 stage slopes, then B classical RK4 steps of Z' = A(t) Z, all SX.
    # The steps are a mapaccum of this block rather than one expanded graph: fully expanded,
    # the 2N stages alone are ~10^5 SX instructions and take gcc minutes to compile.
    stage = _stage_function(layout, R, average)
    Zs = ca.SX.sym("Z", 2 * L, 2 * L)
    Ts = ca.SX.sym("T", nr, 2 * B + 1)
    xs = ca.SX.sym("x", L * nc)
    kc = ca.SX.sym("kc", 2 * L * shape.n_stiffness_harmonics)
    Ps = ca.SX.sym("P", layout.size)
    S = [stage(Ts[:, i], xs, kc, Ps) for i in range(2 * B + 1)]
    W, C = _mats(layout, Ps)
    h = 2 * np.pi * q * m / (N * Ps[0])       # from P: Lambda stays an input
    Z = Zs
    for k in range(B):
        s0, s1, s2 = S[2 * k], S[2 * k + 1], S[2 * k + 2]
        k1 = _step_rhs(Z, s0, W, C, L)
        k2 = _step_rhs(Z + h / 2 * k1, s1, W, C, L)
        k3 = _step_rhs(Z + h / 2 * k2, s1, W, C, L)
        k4 = _step_rhs(Z + h * k3, s2, W, C, L)
        Z = Z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    block = ca.Function("floquet_rk4_block", [Zs, Ts, xs, kc, Ps], [Z])
    acc = block.mapaccum("floquet_rk4_steps", N // B)

    Pk = ca.SX.sym("P", layout.size)
    kcoef = ca.Function("floquet_kappa", [Pk], [_kappa_coefficients(layout, Pk)])
    xm = ca.MX.sym("x", L * nc)
    Pm = ca.MX.sym("P", layout.size)
    Zall = acc(ca.MX.eye(2 * L), blocks, xm, kcoef(Pm), Pm)
    M = Zall[:, -2 * L:]
    # Always the interpreted function: whether to compile it is the Kernel's decision.
    return ca.Function(RK4_NAME, [xm, Pm], [M], ["x", "P"], ["M"])


def _build_cvodes(shape: Shape, R: int, m: int, opts: FloquetOptions) -> ca.Function:
    layout = ParameterLayout(shape)
    L, q = shape.n_mesh, shape.ratio_den
    nc = 2 * R + 1
    x = ca.SX.sym("x", L * nc)
    P = ca.SX.sym("P", layout.size)
    s = ca.SX.sym("s")                      # scaled time t / T in [0, 1]
    z = ca.SX.sym("z", 4 * L * L)
    T = 2 * np.pi * q * m / P[0]
    tau = 2 * np.pi * s
    basis = ca.vertcat(1, *[f(k * tau) for k in range(1, R + 1) for f in (ca.cos, ca.sin)])
    kap, _ = excitation(layout, P, 2 * np.pi * q * m * s)
    dg = _slope_functions(layout)
    S = ca.vertcat(*[kap[l] * dg[l](ca.dot(basis, x[l * nc:(l + 1) * nc]), P) for l in range(L)])
    W, C = _mats(layout, P)
    Z = ca.reshape(z, 2 * L, 2 * L)
    ode = T * ca.vec(_step_rhs(Z, S, W, C, L))
    iopts = {"abstol": opts.atol, "reltol": opts.rtol, "max_num_steps": opts.max_num_steps,
             "disable_internal_warnings": True}
    if opts.cvodes_method == "adams":
        iopts.update(linear_multistep_method="adams", nonlinear_solver_iteration="functional")
    F = ca.integrator("floquet_cvodes_int", "cvodes",
                      {"x": z, "p": ca.vertcat(x, P), "t": s, "ode": ode}, 0.0, 1.0, iopts)
    xm = ca.MX.sym("x", L * nc)
    Pm = ca.MX.sym("P", layout.size)
    zf = F(x0=ca.vec(ca.DM.eye(2 * L)), p=ca.vertcat(xm, Pm))["xf"]
    return ca.Function("floquet_cvodes", [xm, Pm], [ca.reshape(zf, 2 * L, 2 * L)], ["x", "P"], ["M"])


# --- compiled or interpreted: the Kernel ------------------------------------------------------
RK4_NAME = "floquet_rk4"
COMPILE_ENV = "GEARHBM_COMPILE"     # "auto" (default), "eager" (compile at once), "never"
# Expected seconds of one compile before any was measured in this process (gcc -O1 of the R = 3
# RK4 function: 0.65 s on a quiet 2-core machine, 1.5-2.6 s under load; the mean of this
# process's measured compiles replaces it).
DEFAULT_COMPILE_SECONDS = 1.0
_COMPILE_SECONDS: list = []
# The sources the RK4 function is built from: an edit of any of them invalidates cached entries.
_SOURCES = (fourier, sys.modules[__name__], sys.modules[ParameterLayout.__module__],
            sys.modules["gearhbm.model.clearance"])


def compile_policy() -> str:
    v = os.environ.get(COMPILE_ENV, "").strip().lower() or "auto"
    if v not in ("auto", "eager", "never"):
        _log.warning("ignoring %s=%r: expected auto, eager or never", COMPILE_ENV, v)
        return "auto"
    return v


def expected_compile_seconds() -> float:
    return sum(_COMPILE_SECONDS) / len(_COMPILE_SECONDS) if _COMPILE_SECONDS else DEFAULT_COMPILE_SECONDS


class Kernel:
    """The RK4 monodromy function of one structure, compiled only when it pays.

    With ``jit`` on, a compiled library already in the persistent cache (:mod:`gearhbm.compiled`)
    is loaded at once (a dlopen, ~0.1 ms). Otherwise the interpreted function runs, and the
    time its calls take is charged here (:meth:`charge`); once that time reaches the expected
    compile time (measured: the mean of this process's compiles, 1 s before the first), the
    function is compiled, stored in the cache and used from then on. This is the rent-or-buy
    rule: a short branch never compiles, a long one pays at most twice the best choice made
    knowing its length in advance. The interpreted time is summed over processes (recorded in
    the cache at exit), because a compile is kept for every later run: a study run again and
    again gets compiled after a few runs even if no single run pays for it. (Measured: a
    compile 0.65 s quiet, 1.5-3 s under load; interpreted 0.7-2.3 ms against 0.07-0.45 ms
    compiled per monodromy at R = 3, 512 steps, so one compile pays after ~1000-2000 calls;
    the 190-point Fig. 2 branch costs ~1 s more interpreted than compiled, split over three
    refinement levels.) The compiled and the interpreted function evaluate the
    same operations in the same order on IEEE doubles (no fast-math beyond finite-math, whose
    inputs are checked finite), so the numbers do not depend on which one ran: measured bit
    for bit on the Fig. 2 study (``gearhbm verify``) and in tests/test_compiled_cache.py.
    ``GEARHBM_COMPILE=eager`` compiles at once, ``never`` never.
    """

    def __init__(self, shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str):
        self.args = (shape, R, m, opts, slope)
        self.structure = {"function": RK4_NAME, "shape": shape.structure(),
                          "harmonics": R, "period_multiple": m, "steps": opts.steps, "slope": slope,
                          "source": compiled.source_digest(_SOURCES)}
        self.policy = compile_policy() if opts.jit else "never"
        self.spent = 0.0          # interpreted seconds, this process and earlier ones
        self.unsaved = 0.0        # of which not yet recorded in the persistent cache
        self.compiled = None
        self.interpreted = None
        self.loaded = False
        self.seconds = 0.0
        t0 = time.perf_counter()
        if self.policy != "never":
            self.compiled = compiled.load(RK4_NAME, self.structure)
            self.loaded = self.compiled is not None
        if self.compiled is None:
            self.interpreted = _build_rk4(*self.args)
            if self.policy == "auto":
                self.spent = compiled.interpreted_seconds(RK4_NAME, self.structure)
            if self.policy == "eager" or self.spent >= expected_compile_seconds():
                self.compile()
        self.seconds = time.perf_counter() - t0

    @property
    def function(self) -> ca.Function:
        return self.compiled if self.compiled is not None else self.interpreted

    def charge(self, seconds: float) -> None:
        """Account ``seconds`` of interpreted calls; compile once they reach a compile's cost."""
        if self.compiled is None and self.policy == "auto":
            self.spent += seconds
            self.unsaved += seconds
            if self.spent >= expected_compile_seconds():
                self.compile()

    def save_usage(self) -> None:
        """Record the interpreted time not yet recorded (at exit: see ``_save_usage``)."""
        if self.compiled is None and self.unsaved > 0:
            compiled.add_interpreted_seconds(RK4_NAME, self.structure, self.unsaved)
        self.unsaved = 0.0

    def compile(self) -> None:
        t0 = time.perf_counter()
        try:
            f, sec, loaded = compiled.load_or_compile(lambda: self.interpreted, RK4_NAME, self.structure)
        except compiled.CompileError as err:
            # No working C compiler: same numbers, interpreted (about 5x slower).
            _log.error("compiling the Floquet RK4 function failed (%s); staying interpreted",
                       str(err).splitlines()[0])
            self.policy = "never"
            return
        if not loaded:
            _COMPILE_SECONDS.append(sec)
        self.compiled = f
        self.seconds += time.perf_counter() - t0


# Shared across model instances: the functions depend only on the shape, R, m and the options
# that change the numbers (not unstable_tol / liouville_tol, which only judge them).
_CACHE: dict = {}
BUILD_SECONDS: dict = {}       # build (incl. JIT compile) time per cache key, for reports


def cache_key(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str):
    if opts.method == "rk4":
        return (shape, R, m, "rk4", opts.steps, bool(opts.jit), slope)
    return (shape, R, m, "cvodes", opts.rtol, opts.atol, opts.cvodes_method, opts.max_num_steps)


def kernel(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str) -> Kernel:
    """The shared RK4 :class:`Kernel` of these sizes and options."""
    key = cache_key(shape, R, m, opts, slope)
    k = _CACHE.get(key)
    if k is None:
        k = _CACHE[key] = Kernel(shape, R, m, opts, slope)
        BUILD_SECONDS[key] = k.seconds
    return k


def monodromy_function(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str | None) -> ca.Function:
    """The (x, P) -> M function of these sizes and options: for rk4 the kernel's current one
    (interpreted or compiled, see :class:`Kernel`), for cvodes the integrator (built once)."""
    if opts.method == "rk4":
        return kernel(shape, R, m, opts, slope).function
    key = cache_key(shape, R, m, opts, slope)
    f = _CACHE.get(key)
    if f is None:
        t0 = time.perf_counter()
        f = _CACHE[key] = _build_cvodes(shape, R, m, opts)
        BUILD_SECONDS[key] = time.perf_counter() - t0
    return f


@atexit.register
def _save_usage() -> None:
    for k in list(_CACHE.values()):
        if isinstance(k, Kernel):
            k.save_usage()


def _before_clear() -> None:
    """What goes with the built functions: record the kernels' interpreted time, drop build times."""
    _save_usage()
    BUILD_SECONDS.clear()


caches.register("floquet", _CACHE, on_clear=_before_clear)


def clear_cache() -> None:
    """Forget every built function in this process (the persistent cache stays)."""
    caches.clear("floquet")
