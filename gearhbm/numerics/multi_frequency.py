"""Multi-frequency harmonic balance: quasi-periodic responses of a train whose meshes run at
incommensurate (or large-denominator) frequency ratios.

The model is the one of :mod:`gearhbm.model.params`, ``z'' + C z' + W diag(kappa(t)) g(z) = f(t)``,
with mesh l stiffness on its own frequency n_l Lambda. Every distinct mesh frequency is a base
frequency: theta_j = r_j Lambda t (r_1 = 1, the frequency of mesh 1). The response is expanded on
the :class:`~gearhbm.numerics.torus_basis.TorusBasis` of those bases and balanced by AFT on the torus
grid: samples z = E X, force kappa g(z) on the grid (exact dead zone, each mesh's kappa a function
of its own base angle), projection G = A (kappa g). Per coordinate i and vector k, with
omega_k = Lambda k . r,

    -omega_k^2 X_k + omega_k C D X_k + (W G)_k - F_k = 0,

each row scaled by 1 / (1 + omega_k^2) as in period-one HB. No phase condition: the system is
forced, so the phase of every base is fixed by the excitation. The Jacobian is exact: through the
constant maps E and A, d(A[kappa g(E x_j)])/dx_j = A diag(kappa_j g'_j) E.

With d = 1 (all meshes at the same frequency) this is period-one HB with R harmonics.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.clearance import dead_zone
from gearhbm.numerics import torus_parameters
from gearhbm.numerics.hb_functions import BufferedCall
from gearhbm.numerics.torus_basis import TorusBasis

# Two base frequencies closer than this (in units of Lambda) are one base.
SAME_RATE = 1e-12
# A vector k of the basis whose frequency k . r is below this is a zero frequency: the bases are
# commensurate within the truncation and period-one HB on their common fundamental is the method.
COMMENSURATE = 1e-6
SAMPLE_BLOCK = 4096


@dataclass(frozen=True)
class TorusExcitation:
    """Which base each mesh runs on, and the numbers of the model as the residual uses them."""

    rates: tuple               # r_j, base j frequency / Lambda (r_1 = 1)
    base_of: tuple             # per coordinate: its base index, or None for a linear element
    phases: tuple              # Gamma_l per coordinate (radians of its own cycle)
    W: np.ndarray
    C: np.ndarray
    f: np.ndarray
    b: np.ndarray
    stiffness_harmonics: np.ndarray    # (L, K, 2)
    force_harmonics: np.ndarray        # (L, J, 2) harmonics of Lambda (base 1)

    @property
    def n_coordinates(self) -> int:
        return len(self.base_of)

    def stiffness_samples(self, angles) -> np.ndarray:
        """kappa_l at base angles (N x d) as an N x L array: each mesh on its own base angle,
        shifted by Gamma_l; 1 for a linear (shaft) element."""
        K = np.ones((angles.shape[0], self.n_coordinates))
        for l, j in enumerate(self.base_of):
            if j is None:
                continue
            th = angles[:, j] + self.phases[l]
            for h, (a, b) in enumerate(self.stiffness_harmonics[l], start=1):
                K[:, l] += a * np.cos(h * th) + b * np.sin(h * th)
        return K


def torus_excitation(params, ratios=None) -> TorusExcitation:
    """The bases of `params` (a ModelParams): one per distinct mesh frequency.

    ratios : optional mesh frequency ratios n_l (floats, n_1 = 1) replacing the model's rational
        ones, e.g. ``[1, 2 ** 0.5]`` for an irrational ratio.
    """
    L = params.n_mesh
    rates_l = tuple(float(r) for r in (params.mesh_ratios if ratios is None else ratios))
    if len(rates_l) != L or not all(np.isfinite(r) and r > 0 for r in rates_l):
        raise ArgumentError("ratios", ratios, f"{L} positive numbers (one per coordinate)")
    if abs(rates_l[0] - 1.0) > SAME_RATE:
        raise ArgumentError("ratios", ratios, "n_1 = 1 (mesh 1 defines Lambda)")
    linear = tuple(kind == "shaft" for kind in params.elements)
    rates, base_of = [1.0], []
    for r, lin in zip(rates_l, linear):
        if lin:
            base_of.append(None)
            continue
        hit = [j for j, s in enumerate(rates) if abs(s - r) <= SAME_RATE * max(1.0, r)]
        if not hit:
            rates.append(r)
            hit = [len(rates) - 1]
        base_of.append(hit[0])
    return TorusExcitation(tuple(rates), tuple(base_of), tuple(float(g) for g in params.mesh_phases),
                           np.asarray(params.stiffness, float), np.asarray(params.damping, float),
                           np.asarray(params.force, float), np.asarray(params.backlash, float),
                           np.asarray(params.mesh_stiffness, float), np.asarray(params.force_harmonics, float))


@dataclass
class TorusSolution:
    """One multi-frequency HB point: coefficients (L, n_coefficients) on `basis`."""

    Lambda: float
    x: np.ndarray
    basis: TorusBasis
    rates: tuple
    residual_norm: float
    nit: int
    meta: dict = field(default_factory=dict)

    def coefficients(self) -> np.ndarray:
        return self.x.reshape(-1, self.basis.n_coefficients)

    def mean(self) -> np.ndarray:
        return self.coefficients()[:, 0]

    def spectrum(self) -> tuple:
        """(frequencies omega_k / Lambda, amplitudes (L, H)) at the combination frequencies k . r."""
        return self.basis.frequencies(self.rates), self.basis.amplitudes(self.coefficients())

    def mesh_order_rms(self, base: int, n_harmonics: int = 3) -> np.ndarray:
        """The paper's rms at the orders of base `base`: sqrt(sum_{h<=N} A(h e_base)^2) per coordinate."""
        amps = self.basis.amplitudes(self.coefficients())
        e = np.zeros(self.basis.d, dtype=int)
        total = np.zeros(amps.shape[0])
        for h in range(1, n_harmonics + 1):
            e[:] = 0
            e[base] = h
            try:
                total += amps[:, self.basis.index_of(e)] ** 2
            except KeyError:
                break
        return np.sqrt(total)

    def own_order_rms(self, base_of, n_harmonics: int = 3) -> np.ndarray:
        """(L,) each coordinate's :meth:`mesh_order_rms` at the orders of its own base
        (``TorusExcitation.base_of``; a shaft element, with no base, at those of base 1)."""
        return np.array([self.mesh_order_rms(0 if base is None else base, n_harmonics)[l]
                         for l, base in enumerate(base_of)])

    def true_rms(self) -> np.ndarray:
        """sqrt(sum_k A_k^2 / 2) over every vector k: the rms of the fluctuation."""
        amps = self.basis.amplitudes(self.coefficients())
        return np.sqrt(0.5 * np.sum(amps**2, axis=1))

    def samples(self, t: np.ndarray) -> np.ndarray:
        """z(t) (L x len(t)) at times t (in units of 1 / omega_c)."""
        return self._synthesize(self.coefficients(), t)

    def velocities(self, t: np.ndarray) -> np.ndarray:
        """z'(t) (L x len(t)): d/dt = Lambda D on the coefficients."""
        D = self.basis.derivative_matrix(self.rates)
        return self._synthesize(self.Lambda * self.coefficients() @ D.T, t)

    def _synthesize(self, c: np.ndarray, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((c.shape[0], t.size))
        for i in range(0, t.size, SAMPLE_BLOCK):       # blocks: a long record never needs a huge E
            th = np.outer(t[i:i + SAMPLE_BLOCK] * self.Lambda, self.rates)
            out[:, i:i + SAMPLE_BLOCK] = self.basis.evaluate(c, th)
        return out


class MultiFrequencyHB:
    """Residual, exact Jacobian and Newton solve of multi-frequency HB for one model.

    Parameters
    ----------
    params : ModelParams (any number of coordinates; see :func:`torus_excitation`).
    harmonics : R_j per base frequency (one int per distinct mesh frequency).
    time_points : Q_j per base (>= 2 R_j + 1; generous, 4-8 R_j, against aliasing).
    truncation : "box" or "diamond".
    ratios : optional float mesh frequency ratios (irrational allowed).
    smoothing : eps of the smoothed dead zone (0: exact). The exact dead zone's kinks can stall the
        corrector at a fold when R_j is small; a small eps (1e-3 b) removes that at an error <= eps/2.
    parameter : what :meth:`solve`, :meth:`jacobian` and the torus continuation vary: "Lambda"
        (default), or one of :data:`gearhbm.numerics.torus_parameters.TORUS_PARAMETERS` at the
        fixed mesh frequency `Lambda`; their "value" argument is then that parameter's value.
    Lambda : the fixed mesh frequency when `parameter` is not Lambda.
    """

    def __init__(self, params, harmonics, time_points, truncation: str = "box", ratios=None,
                 smoothing: float = 0.0, parameter: str = "Lambda", Lambda: float | None = None):
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ArgumentError("smoothing", smoothing, "a number >= 0 (0 = exact dead zone)")
        self.smoothing = float(smoothing)
        self.params = params
        self.excitation = ex = torus_excitation(params, ratios)
        self.parameter = torus_parameters.canonical(parameter, ex)
        if self.parameter != "Lambda" and not (Lambda is not None and np.isfinite(Lambda) and Lambda > 0):
            raise ArgumentError("Lambda", Lambda, f"a mesh frequency > 0 (fixed while {parameter} is continued)")
        self.Lambda = None if self.parameter == "Lambda" else float(Lambda)
        d = len(ex.rates)
        R = [harmonics] * d if isinstance(harmonics, (int, np.integer)) else list(harmonics)
        Q = [time_points] * d if isinstance(time_points, (int, np.integer)) else list(time_points)
        if len(R) != d:
            raise ArgumentError("harmonics", harmonics, f"{d} integers: the train has {d} distinct mesh "
                                f"frequencies (ratios {', '.join(f'{r:g}' for r in ex.rates)})")
        self.basis = TorusBasis(R, Q, truncation)
        small = self.basis.smallest_frequency(ex.rates)
        if small < COMMENSURATE:
            raise ArgumentError("harmonics", harmonics, "a basis with no zero frequency: the mesh frequencies "
                                f"{ex.rates} are commensurate within it (min |k . r| = {small:.2g}); use "
                                "period-one HB on their common fundamental")
        for j in range(ex.force_harmonics.shape[1]):
            if j + 1 > self.basis.R[0]:
                raise ArgumentError("harmonics", harmonics, f"R_1 >= {ex.force_harmonics.shape[1]} to carry the "
                                    "force harmonics (orders of Lambda)")
        self.L = ex.n_coordinates
        self.nc = self.basis.n_coefficients
        self.n = self.L * self.nc
        self._functions = self._build()
        # Preallocated NumPy buffers: converting a 162 x 162 DM costs more than evaluating it.
        n_in = [self.n, 1] + ([] if self.parameter == "Lambda" else [1])
        self._res_call = BufferedCall(self._functions[0], n_in, [self.n])
        self._jac_call = BufferedCall(self._functions[1], n_in, [self.n, self.n * self.n, self.n])

    # --- construction ---------------------------------------------------------------------------
    def force_coefficients(self) -> np.ndarray:
        """F (nc x L): mean force and its harmonics of Lambda (orders h e_1)."""
        ex, basis = self.excitation, self.basis
        F = np.zeros((self.nc, self.L))
        F[0] = ex.f
        e = np.zeros(basis.d, dtype=int)
        for l in range(self.L):
            for h, (c, s) in enumerate(ex.force_harmonics[l], start=1):
                e[:] = 0
                e[0] = h
                i = basis.index_of(e)
                F[1 + 2 * i, l] += c
                F[2 + 2 * i, l] += s
        return F

    def _build(self):
        ex, basis, L, nc = self.excitation, self.basis, self.L, self.nc
        E_np, A_np = basis.synthesis_matrix(), basis.analysis_matrix()
        E, A = ca.DM(E_np), ca.DM(A_np)
        D_np = basis.derivative_matrix(ex.rates)
        D2_np = D_np @ D_np                       # diagonal: -omega_k^2 on each pair
        D, D2 = ca.DM(D_np), ca.DM(D2_np)
        w = basis.coefficient_frequencies(ex.rates)
        W = ca.DM(ex.W)
        p = ca.MX.sym("p")
        if self.parameter == "Lambda":
            kap = ca.DM(ex.stiffness_samples(basis.angles()))
            C, F = ca.DM(ex.C), ca.DM(self.force_coefficients())
            backlash = [float(v) for v in ex.b]
        else:       # the same residual with the continued parameter as a symbol
            C, F, kap, backlash = torus_parameters.symbolic(ex, self.parameter, p, basis.angles(),
                                                            self.force_coefficients())
        linear = [j is None for j in ex.base_of]
        x = ca.MX.sym("x", self.n)
        lam = ca.MX.sym("Lambda")
        X = ca.reshape(x, nc, L)
        Z = ca.mtimes(E, X)                                                  # N x L samples
        cols, slopes = [], []
        for l in range(L):
            z = Z[:, l]
            if linear[l]:
                cols.append(z)
                slopes.append(ca.DM.ones(basis.n_points, 1))
            else:
                bl = backlash[l]
                if self.smoothing > 0:
                    e2, lo, hi = self.smoothing**2, z - bl, z + bl
                    cols.append(dead_zone(z, bl, self.smoothing))
                    slopes.append(0.5 * (1 + lo / ca.sqrt(lo**2 + e2)) + 0.5 * (1 - hi / ca.sqrt(hi**2 + e2)))
                else:
                    cols.append(dead_zone(z, bl))
                    slopes.append((z > bl) + (z < -bl))
        g, slope = ca.horzcat(*cols), ca.horzcat(*slopes)
        G = ca.mtimes(A, kap * g)                                            # nc x L
        DX, D2X = ca.mtimes(D, X), ca.mtimes(D2, X)
        U = lam**2 * D2X + lam * ca.mtimes(DX, C.T) + ca.mtimes(G, W.T) - F
        s = 1.0 / (1.0 + (ca.DM(w) * lam) ** 2)
        res = ca.vec(U * ca.repmat(s, 1, L))
        ds = -2 * ca.DM(w**2) * lam * s**2
        dres_dlam = ca.vec((2 * lam * D2X + ca.mtimes(DX, C.T)) * ca.repmat(s, 1, L) + U * ca.repmat(ds, 1, L))
        # Exact Jacobian blocks A diag(kappa_l g'_l) E from the grid sums of the slope against the
        # sum/difference frequencies (TorusBasis.product_operator): sparse, no N-point triple product.
        Phi, (t_rows, t_cols, t_vals, t_nr, t_nc) = basis.product_operator()
        T = ca.DM(ca.Sparsity.triplet(t_nr, t_nc, t_rows.tolist(), t_cols.tolist()), t_vals)
        wc = ca.mtimes(ca.DM(Phi), kap * slope)                               # n_m x L
        # Block (i, j) of the row-scaled Jacobian: s * (delta_ij lam^2 D^2 + C_ij lam D + W_ij B_j).
        # The row scale goes on each B_j once and on the sparse D, D^2; the blocks are joined once
        # (a kron with ones and a repmat of all L^2 blocks cost as much as the products above).
        rows = ca.repmat(s, 1, nc)
        scaled = [ca.reshape(ca.mtimes(T, wc[:, l]), nc, nc) * rows for l in range(L)]
        sD = ca.mtimes(ca.diag(s * lam), ca.DM(ca.sparsify(D)))
        sD2 = ca.diag(s * lam**2 * ca.DM(np.diag(D2_np)))
        blocks = [[None] * L for _ in range(L)]
        for i in range(L):
            for j in range(L):
                blk = ca.MX(nc, nc)
                if float(ex.W[i, j]) != 0.0:
                    blk = float(ex.W[i, j]) * scaled[j]
                if i == j:
                    blk = blk + sD2
                if not (C[i, j].is_zero() if isinstance(C, ca.DM) else False):
                    blk = blk + C[i, j] * sD
                blocks[i][j] = blk
        Jx = ca.densify(ca.blockcat(blocks))
        if self.parameter != "Lambda":
            return (ca.Function("mf_residual", [x, lam, p], [res]),
                    ca.Function("mf_jacobian", [x, lam, p], [res, Jx, ca.densify(ca.jacobian(res, p))]))
        return (ca.Function("mf_residual", [x, lam], [res]),
                ca.Function("mf_jacobian", [x, lam], [res, Jx, dres_dlam]))

    # --- evaluation -----------------------------------------------------------------------------
    def _args(self, value) -> tuple:
        return (value,) if self.parameter == "Lambda" else (self.Lambda, value)

    def residual(self, x, Lambda: float) -> np.ndarray:
        """r(x) at Lambda (or, for another `parameter`, at that parameter's value)."""
        return self._res_call(x, *self._args(Lambda))[0]

    def jacobian(self, x, Lambda: float):
        """(residual, d r/d x, d r/d Lambda), exact; d r/d parameter for another `parameter`."""
        r, J, dl = self._jac_call(x, *self._args(Lambda))
        return r, J.reshape(self.n, self.n, order="F"), dl     # CasADi is column-major

    def mesh_frequency(self, value: float) -> float:
        """Lambda of a point whose continuation value is `value`."""
        return float(value) if self.parameter == "Lambda" else self.Lambda

    def excitation_at(self, value: float) -> TorusExcitation:
        """The model's numbers at a continuation value (the Lambda case: the excitation itself)."""
        if self.parameter == "Lambda":
            return self.excitation
        return torus_parameters.excitation_at(self.excitation, self.parameter, value)

    def static_guess(self, value: float | None = None) -> np.ndarray:
        """The loaded static deflection as the mean, no fluctuation (all flanks in contact), at a
        continuation value (default: the model's)."""
        ex = self.excitation if value is None else self.excitation_at(value)
        g = np.linalg.solve(ex.W, ex.f)
        z = g + np.array([0.0 if j is None else np.sign(gi) * bi for gi, bi, j in zip(g, ex.b, ex.base_of)])
        x = np.zeros((self.L, self.nc))
        x[:, 0] = z
        return x.ravel()

    def solve(self, Lambda: float, x0=None, tol: float = 1e-10, max_iter: int = 50) -> TorusSolution:
        """Newton with step halving on the residual norm; raises ConvergenceError when it fails.
        `Lambda` is the value of the continued parameter (Lambda itself by default)."""
        x = self.static_guess(Lambda if self.parameter != "Lambda" else None) if x0 is None else np.array(x0, dtype=float)
        r, J, _ = self.jacobian(x, Lambda)
        nr = float(np.linalg.norm(r))
        for it in range(1, max_iter + 1):
            if nr <= tol:
                return self._solution(Lambda, x, nr, it - 1)
            dx = np.linalg.solve(J, -r)
            t = 1.0
            while t > 1e-4:       # the line search needs residuals only: a Jacobian is n x n
                x_new = x + t * dx
                r_new = self.residual(x_new, Lambda)
                if np.linalg.norm(r_new) < (1 - 0.25 * t) * nr or np.linalg.norm(r_new) <= tol:
                    break
                t *= 0.5
            r, J, _ = self.jacobian(x_new, Lambda)
            x, nr = x_new, float(np.linalg.norm(r))
        if nr <= tol:
            return self._solution(Lambda, x, nr, max_iter)
        raise ConvergenceError(f"multi-frequency HB did not converge at {self.parameter} = {Lambda:g} "
                               f"(residual {nr:.2e} after {max_iter} iterations)")

    def _solution(self, value, x, nr, nit) -> TorusSolution:
        meta = {} if self.parameter == "Lambda" else {"parameter": self.parameter, "value": float(value)}
        return TorusSolution(self.mesh_frequency(value), x, self.basis, self.excitation.rates, nr, nit, meta)
