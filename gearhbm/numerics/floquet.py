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
Lambda or of any other parameter never rebuilds anything), cached at module level:

``rk4`` (default)
    fixed-step classical RK4 on the 2L x 2L matrix ODE. All stage times are fixed fractions of
    T, so the orbit and its derivative at the stages are constant matrices times x, and the
    stiffness at the stages is a constant table times coefficients from P: no trigonometry runs
    per call. Blocks of 8 steps (their stage slopes, then the steps) are one SX function, stepped
    with ``mapaccum`` and JIT-compiled. g' comes from the model's clearance expression: its CasADi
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
(~0.09 ms for analyse, eigenvalues included; 0.6-1 s compile once per shape and process),
interpreted ~0.7 ms; relative error of M 4e-6 against a tight cvodes reference.
"""
from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from gearhbm.validation import is_int as _is_int
from gearhbm.errors import ConfigError, ConvergenceError
from gearhbm.model.equations import GearTrainModel, Shape, ParameterLayout, clearance, excitation

_log = logging.getLogger(__name__)

METHODS = ("rk4", "cvodes")
AUTO_SAMPLE_EPS = 0.01   # smoothing from which slope="auto" samples g' (see FloquetOptions)
THREADS_ENV = "GEARHBM_THREADS"   # threads = 0 means this many (set in case workers), else one per core
CROSSINGS = ("fold", "period_doubling", "neimark_sacker")


def _env_threads() -> int:
    """GEARHBM_THREADS as a positive integer, or 0 (unset or not a positive integer: logged)."""
    v = os.environ.get(THREADS_ENV, "").strip()
    if not v:
        return 0
    if v.isdigit() and int(v) > 0:
        return int(v)
    _log.warning("ignoring %s=%r: expected a positive integer", THREADS_ENV, v)
    return 0


def _is_pos_float(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) \
        and math.isfinite(float(v)) and float(v) > 0


@dataclass(frozen=True)
class FloquetOptions:
    """How the monodromy matrix is computed and judged.

    Attributes
    ----------
    method : "rk4" (fixed-step RK4, the fast default) or "cvodes" (adaptive reference).
    steps : RK4 steps per mesh cycle 2 pi / Lambda; the period T = 2 pi q m / Lambda is
        integrated in steps * q * m steps (q: denominator of the mesh ratio n = p/q, m: period
        multiple), so the resolution of the excitation is the same for every n and m.
    jit : compile the RK4 function to machine code with CasADi's shell compiler (gcc, -O1):
        0.6-1 s once per (shape, R, m, steps) and process, then ~10x faster calls (0.065 vs
        0.7 ms at 512 steps). Break-even near 1000 points, and only the compiled path meets a
        1 ms per continuation point budget. Falls back to the interpreted function (logged) if
        compilation fails.
    rtol, atol : cvodes tolerances.
    unstable_tol : a solution is unstable when max |mu| > 1 + unstable_tol. A threshold, not
        an accuracy: the default 1e-6 is below the RK4 error in |mu| (~1e-5), so only points
        within that distance of a bifurcation can be misjudged, and a larger value would bias
        where stability changes are located.
    liouville_tol : accuracy guard: ``FloquetResult.accurate`` is False when the relative
        Liouville error exceeds it.
    cvodes_method : "adams" (functional iteration, no Jacobian) or "bdf" (Newton).
    max_num_steps : cvodes step limit per period.
    slope : how RK4 samples g'(p) at its stages: "sample" (the derivative at the stage time),
        "average" (its mean over the stage's share of the step, which resolves where p crosses
        +-b inside a step) or "auto": average for the exact dead zone and for smoothing
        eps < AUTO_SAMPLE_EPS (0.01), sample otherwise. Measured (preset, R = 3, 512 steps,
        relative error of M): exact 5e-3 sample / 8e-6 average; eps = 1e-3: 1e-3 / 7e-6;
        eps = 0.01: 6e-6 / 1e-5; eps = 0.05: 1e-8 / 8e-6. Sampling is 4th order once the
        smoothing is resolved by the step, averaging is 2nd order but immune to the kinks.
    refine : double the RK4 steps (once per factor 2) while Lambda < 0.3 omega_max, so that the
        step resolves the fastest linear mode at low mesh frequency (see ``Floquet.level``).
    threads : threads of the batched evaluation (``Floquet.analyse_batch``, used for the points
        of a continuation branch); 0 = one per core, or the GEARHBM_THREADS environment variable
        (the workers of ``--jobs N`` get cores / N). The numbers do not depend on it.
    """

    method: str = "rk4"
    steps: int = 512
    jit: bool = True
    rtol: float = 1e-10
    atol: float = 1e-12
    unstable_tol: float = 1e-6
    liouville_tol: float = 1e-6
    cvodes_method: str = "adams"
    max_num_steps: int = 100000
    slope: str = "auto"
    refine: bool = True
    threads: int = 0

    def __post_init__(self):
        if self.method not in METHODS:
            raise ConfigError("stability.method", self.method, f"one of {list(METHODS)}")
        if not _is_int(self.steps) or self.steps < 4:
            raise ConfigError("stability.steps", self.steps, "an integer >= 4 (RK4 steps per mesh cycle)")
        if not isinstance(self.jit, (bool, np.bool_)):
            raise ConfigError("stability.jit", self.jit, "true or false")
        for name in ("rtol", "atol", "unstable_tol", "liouville_tol"):
            v = getattr(self, name)
            if not _is_pos_float(v):
                raise ConfigError(f"stability.{name}", v, "a finite number > 0")
        if self.rtol >= 1e-2:
            raise ConfigError("stability.rtol", self.rtol, "a number in (0, 1e-2)")
        if self.cvodes_method not in ("adams", "bdf"):
            raise ConfigError("stability.cvodes_method", self.cvodes_method, "'adams' or 'bdf'")
        if not _is_int(self.max_num_steps) or self.max_num_steps < 100:
            raise ConfigError("stability.max_num_steps", self.max_num_steps, "an integer >= 100")
        if not isinstance(self.refine, (bool, np.bool_)):
            raise ConfigError("stability.refine", self.refine, "true or false")
        if not _is_int(self.threads) or self.threads < 0:
            raise ConfigError("stability.threads", self.threads, "an integer >= 0 (0: one per core)")
        if self.slope not in ("auto", "sample", "average"):
            raise ConfigError("stability.slope", self.slope, "'auto', 'sample' or 'average'")

    def resolved_slope(self, smoothing: float) -> str:
        """The RK4 slope rule used for a model with this smoothing ("sample" or "average")."""
        if self.slope != "auto":
            return self.slope
        return "sample" if smoothing >= AUTO_SAMPLE_EPS else "average"


@dataclass
class FloquetResult:
    """Floquet multipliers of one periodic solution.

    Attributes
    ----------
    multipliers : (2L,) complex, sorted by decreasing modulus.
    monodromy : (2L, 2L) M = Z(T).
    period : T = 2 pi q m / Lambda.
    liouville_error : |prod(mu) - exp(-tr(C) T)| / exp(-tr(C) T).
    stable : max |mu| <= 1 + unstable_tol.
    mu_abs_max : max |mu|.
    accurate : liouville_error <= liouville_tol.
    """

    multipliers: np.ndarray
    monodromy: np.ndarray
    period: float
    liouville_error: float
    stable: bool
    mu_abs_max: float
    accurate: bool = True

    @property
    def critical(self) -> complex:
        """The multiplier of largest modulus (the one that decides stability)."""
        return complex(self.multipliers[0])


def classify_crossing(mu: complex, angle_tol: float = 1e-3) -> str:
    """Type of the bifurcation when multiplier `mu` sits on the unit circle.

    Parameters
    ----------
    mu : a multiplier at (or near) |mu| = 1.
    angle_tol : |arg mu| below this is a fold (mu near +1), pi - |arg mu| below it a period
        doubling (mu near -1); anything else is half of a complex pair (Neimark-Sacker).

    Returns
    -------
    "fold", "period_doubling" or "neimark_sacker".
    """
    mu = complex(mu)
    if not (math.isfinite(mu.real) and math.isfinite(mu.imag)) or mu == 0:
        raise ValueError(f"cannot classify the multiplier {mu!r}")
    ang = abs(math.atan2(mu.imag, mu.real))
    if ang <= angle_tol:
        return "fold"
    if math.pi - ang <= angle_tol:
        return "period_doubling"
    return "neimark_sacker"


def crossing_between(mu_a, mu_b, unstable_tol: float = 1e-6, angle_tol: float = 1e-3):
    """Type of the stability change between two neighbouring points, or None if there is none.

    Parameters
    ----------
    mu_a, mu_b : multipliers at the two points.
    unstable_tol, angle_tol : as in FloquetOptions and :func:`classify_crossing`.

    The multiplier that crossed is taken as the one outside the unit circle nearest to it at
    the unstable end (closest to the crossing when the points are close); its type is read there.
    """
    a, b = np.abs(mu_a).max() > 1 + unstable_tol, np.abs(mu_b).max() > 1 + unstable_tol
    if a == b:
        return None
    mu = np.asarray(mu_a if a else mu_b)
    out = mu[np.abs(mu) > 1 + unstable_tol]
    return classify_crossing(out[np.argmin(np.abs(out))], angle_tol)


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


def _fourier_rows(R: int, tau: np.ndarray) -> np.ndarray:
    """(len(tau), 2R+1) matrix E with p(tau) = E @ coefficients."""
    cols = [np.ones_like(tau)]
    for k in range(1, R + 1):
        cols += [np.cos(k * tau), np.sin(k * tau)]
    return np.stack(cols, axis=1)


def _kappa_coefficients(layout: ParameterLayout, P):
    """Stiffness harmonics of each mesh with the mesh phase folded in (L*K*2 column).

    kappa_l = 1 + sum_h a_h cos(h th_l) + b_h sin(h th_l) with th_2 = n Lambda t + Gamma, as in
    ``model.excitation``; writing th_2 = th0 + Gamma turns it into 1 + sum_h a'_h cos(h th0) +
    b'_h sin(h th0) with (a', b') rotated by h Gamma. Then the cos/sin at every RK4 stage are
    constants (th0 is a fixed fraction of the period) and no trigonometry runs per call.
    """
    s = layout.split(P)
    out = []
    for l in range(layout.shape.n_mesh):
        for h in range(layout.shape.n_stiffness_harmonics):
            a, b = s["kh"][l][h]
            if l == 0:
                out += [a, b]
            else:
                c, sn = ca.cos((h + 1) * s["phase"]), ca.sin((h + 1) * s["phase"])
                out += [a * c + b * sn, b * c - a * sn]
    return ca.vertcat(*out) if out else ca.SX(0, 1)


def _stage_table(shape: Shape, R: int, m: int, N: int, average: bool) -> np.ndarray:
    """Constant inputs of the stage function at the 2N half-step stage times s_j = j / (2N).

    Rows: Fourier basis (2R+1) at tau = w0 t = 2 pi s, its d/dtau (2R+1), cos/sin(h th0_l) of
    every mesh and stiffness harmonic, and the half-width in tau of the window averaged over.
    th0_1 = Lambda t = 2 pi q m s and th0_2 = n Lambda t - Gamma = 2 pi num m s (integers: exact).
    """
    L, K, q = shape.n_mesh, shape.n_stiffness_harmonics, shape.ratio_den
    j = np.arange(2 * N)
    s = j / (2 * N)
    tau = 2 * np.pi * s
    B = _fourier_rows(R, tau)
    dB = np.zeros_like(B)
    for k in range(1, R + 1):
        dB[:, 2 * k - 1] = -k * np.sin(k * tau)
        dB[:, 2 * k] = k * np.cos(k * tau)
    rows = [B.T, dB.T]
    for l in range(L):
        mult = q * m if l == 0 else shape.ratio_num * m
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
    """kappa_l(t_j) * g_l'(p_l(t_j)) at one stage, from a column of the stage table.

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
    fopts = {}
    if opts.jit:
        # -O1: as fast as -O3 here (within 10 %) and compiles in 0.65 s instead of 1.1 s.
        # -ffinite-math-only lets gcc inline fmax/fmin (the dead zone) as maxsd/minsd instead of
        # calling libm: 100 -> 63 us per call. Safe here: inputs are checked finite before the
        # call, the output after it, and C fmax already swallows NaN.
        fopts = {"jit": True, "compiler": "shell", "jit_temp_suffix": True,
                 "jit_options": {"flags": ["-O1", "-ffinite-math-only", "-w"], "verbose": False,
                                 "directory": _jit_directory()}}
    return ca.Function("floquet_rk4", [xm, Pm], [M], ["x", "P"], ["M"], fopts)


_JIT_DIR: list = []


def _jit_directory() -> str:
    """A private temporary folder for the generated C and shared objects, so that JIT compiles
    never litter the user's working directory (CasADi deletes its files when the functions are
    freed; a hard-killed run leaves them in the system temp folder, not in the study)."""
    if not _JIT_DIR:
        import tempfile
        _JIT_DIR.append(tempfile.mkdtemp(prefix="gearhbm_jit_") + os.sep)
    return _JIT_DIR[0]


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


# Shared across model instances: the functions depend only on the shape, R, m and the options
# that change the numbers (not unstable_tol / liouville_tol, which only judge them).
_CACHE: dict = {}
BUILD_SECONDS: dict = {}       # build (incl. JIT compile) time per cache key, for reports


def _cache_key(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str):
    if opts.method == "rk4":
        return (shape, R, m, "rk4", opts.steps, bool(opts.jit), slope)
    return (shape, R, m, "cvodes", opts.rtol, opts.atol, opts.cvodes_method, opts.max_num_steps)


def _function(shape: Shape, R: int, m: int, opts: FloquetOptions, slope: str) -> ca.Function:
    key = _cache_key(shape, R, m, opts, slope)
    f = _CACHE.get(key)
    if f is None:
        t0 = time.perf_counter()
        if opts.method == "cvodes":
            f = _build_cvodes(shape, R, m, opts)
        else:
            try:
                f = _build_rk4(shape, R, m, opts, slope)
            except RuntimeError as err:
                if not opts.jit:
                    raise
                # No working C compiler: same numbers, interpreted (about 6x slower).
                _log.error("JIT compilation of the Floquet RK4 function failed (%s); using the "
                           "interpreted function", str(err).splitlines()[0])
                f = _build_rk4(shape, R, m, replace(opts, jit=False), slope)
        BUILD_SECONDS[key] = time.perf_counter() - t0
        _CACHE[key] = f
    return f


def clear_cache() -> None:
    """Forget every built function (the next Floquet rebuilds and recompiles)."""
    _CACHE.clear()
    BUILD_SECONDS.clear()


class Floquet:
    """Floquet multipliers of harmonic-balance solutions of one model shape.

    The CasADi function is built once per (shape, R, m, numerical options) and shared by every
    instance (module cache); x and P are its inputs, so Lambda and all other parameters can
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
        if not _is_int(harmonics) or harmonics < 1:
            raise ConfigError("hbm.harmonics", harmonics, "an integer >= 1")
        if not _is_int(period_multiple) or period_multiple < 1:
            raise ConfigError("stability.period_multiple", period_multiple, "an integer >= 1")
        if not isinstance(options, FloquetOptions):
            raise ConfigError("stability", options, "a FloquetOptions")
        self.model = model
        self.shape = model.shape
        self.layout = model.layout
        self.R, self.m, self.options = int(harmonics), int(period_multiple), options
        self.n_mesh = self.shape.n_mesh
        self.n_x = self.n_mesh * (2 * self.R + 1)
        self.slope = options.resolved_slope(model.smoothing) if options.method == "rk4" else None
        key = _cache_key(self.shape, self.R, self.m, options, self.slope)
        self.function = _function(self.shape, self.R, self.m, options, self.slope)
        self.build_seconds = BUILD_SECONDS.get(key, 0.0)
        # Calls go through a FunctionBuffer on preallocated arrays: ~30 us less per call than
        # converting NumPy arguments, which is a sizeable part of a 0.1 ms evaluation.
        n2 = 2 * self.n_mesh
        self._xb = np.zeros(self.n_x)
        self._Pb = np.zeros(self.layout.size)
        self._Mb = np.zeros(n2 * n2)
        self._buffers: dict = {}
        self._wmax: dict = {}
        self._eval = self._buffer(0)
        self._maps: dict = {}
        s = self.layout.split(np.arange(self.layout.size))
        self._c_diag = np.array([int(s["C"][i][i]) for i in range(self.n_mesh)])

    def _level_function(self, level: int) -> ca.Function:
        """The RK4 function with steps * 2**level steps per mesh cycle (module cache)."""
        if level == 0:
            return self.function
        opts = replace(self.options, steps=self.options.steps * 2**level)
        return _function(self.shape, self.R, self.m, opts, self.slope)

    def _buffer(self, level: int):
        """Evaluator of the level's RK4 function on this instance's arrays (built lazily)."""
        ev = self._buffers.get(level)
        if ev is None:
            buf, ev = self._level_function(level).buffer()
            buf.set_arg(0, memoryview(self._xb))
            buf.set_arg(1, memoryview(self._Pb))
            buf.set_res(0, memoryview(self._Mb))
            self._buffers[level] = (buf, ev)   # the buffer object must stay alive with its evaluator
            ev = (buf, ev)
        return ev[1]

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
            raise ConfigError("floquet.x", x.size, f"{self.n_x} coefficients (L (2R+1))")
        if P.size != self.layout.size:
            raise ConfigError("floquet.P", P.size, f"{self.layout.size} parameters")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ConfigError("floquet.x" if not np.all(np.isfinite(x)) else "floquet.P",
                              "non-finite entries", "finite numbers")
        if not P[0] > 0:
            raise ConfigError("Lambda", float(P[0]), "a mesh frequency > 0")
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
            (self._eval if self.options.method != "rk4" else self._buffer(self.level(P)))()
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
            raise ConfigError("floquet.Ps", Ps.shape, f"one parameter row or {n} rows")
        for x, P in zip(X, Ps):
            self._load(x, P)
        if parallelization not in ("serial", "thread"):
            raise ConfigError("floquet.parallelization", parallelization, "'serial' or 'thread'")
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
            threads = _env_threads() or (os.cpu_count() or 1)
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
                    ev()      # through a FunctionBuffer: the GIL is released while it runs
                except RuntimeError as err:
                    raise ConvergenceError(f"Floquet rk4 integration failed: {str(err).splitlines()[-1]}") from None
                Ms = mb.reshape(n2, len(chunk) * n2, order="F")     # horzcat of the matrices
                for j, i in enumerate(chunk):
                    out[i] = self.result(Ms[:, j * n2:(j + 1) * n2].copy(), Ps[i])
        return out

    def _batch_function(self, level: int, size: int, threads: int):
        key = (level, size, threads)
        f = self._maps.get(key)
        if f is None:
            base = self._level_function(level)
            f = base.map(size, "serial") if threads == 1 or size == 1 else \
                base.map(size, "thread", min(threads, size))
            n2 = 2 * self.n_mesh
            xb, pb, mb = np.zeros(self.n_x * size), np.zeros(self.layout.size * size), np.zeros(n2 * n2 * size)
            buf, ev = f.buffer()
            buf.set_arg(0, memoryview(xb))
            buf.set_arg(1, memoryview(pb))
            buf.set_res(0, memoryview(mb))
            f = self._maps[key] = (xb, pb, mb, ev, buf, f)    # buf and f must outlive ev
        return f[:4]
