"""Multi-term harmonic balance with alternating frequency/time, built symbolically in CasADi.

Unknowns: for each coordinate l, the 2R+1 coefficients [a0, a1, b1, ..., aR, bR] of p_l on the
common fundamental w0 = Lambda / (q m), where q is the common denominator of the mesh ratios
n_l (mesh l turns q n_l cycles per period) and m the period multiple (m = 1: period-one
motions). Every coordinate uses the same basis: for n_l != 1 the coupling terms put harmonics of
every mesh frequency into each p_l, which the paper's Eq. 9b would drop. A shaft element's
column is linear (g = z, kappa = 1): no AFT, no dead zone, no crossing correction.

Residual of mesh equation i, in the frequency domain (D the exact derivative operator, AFT for
the nonlinear term, E the Q-point synthesis matrix, A its analysis matrix):

    w0^2 D^2 x_i + w0 sum_j C_ij D x_j + sum_j W_ij A[kappa_j(t_q) g_j(E x_j)] - A f_i(t_q) = 0

Rows of harmonic k are divided by 1 + (k w0)^2 so that the Newton tolerance means the same at
every harmonic (the solution is unchanged). Every physical number enters through the flat
parameter vector P (see model.py), so one compiled Function serves a whole study.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gearhbm import caches, fourier
from gearhbm.errors import ArgumentError, ConvergenceError
from gearhbm.model.clearance import dead_zone
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics.aft_grid import sample_grid
from gearhbm.numerics.crossing import dead_zone_gaps
from gearhbm.numerics.hb_functions import (BufferedCall, EvaluationStats, HBFunctions, constant_matrix,
                                          triplet_matrix)
from gearhbm.results.records import contact_regime, mesh_order_rms
from gearhbm.results.status import Status, check_on_failure

# Built CasADi Functions, shared by every HarmonicBalance of the same shape in this process.
FUNCTION_CACHE = caches.register("hbm", {})
STEP_CACHE = caches.register("hbm_bordered_step", {})
AFT_RULES = ("sampled", "resolved")


def check_aft(aft, smoothing: float) -> None:
    """ArgumentError("aft", ...) unless `aft` is an AFT rule usable with this smoothing."""
    if aft not in AFT_RULES:
        raise ArgumentError("aft", aft, f"one of {', '.join(repr(a) for a in AFT_RULES)}")
    if aft == "resolved" and smoothing > 0:
        raise ArgumentError("aft", aft, "'sampled' when smoothing > 0 (the crossing correction "
                                        "is for the kinks of the exact dead zone)")


@dataclass
class PeriodicSolution:
    """One harmonic-balance solution."""

    x: np.ndarray
    P: np.ndarray
    n_mesh: int
    harmonics: int
    residual_norm: float
    nit: int
    status: Status = Status.COMPLETED     # COMPLETED (converged) or NOT_CONVERGED
    message: str = ""
    stats: dict = field(default_factory=dict)
    period_multiple: int = 1
    rms_grid: tuple | None = None         # ModelParams.rms_grid(): where rms() looks

    def __repr__(self) -> str:
        return (f"PeriodicSolution(Lambda={self.Lambda:.6g}, n_mesh={self.n_mesh}, harmonics={self.harmonics}, "
                f"residual_norm={self.residual_norm:.2e}, nit={self.nit}, status={self.status.value!r})")

    @property
    def success(self) -> bool:
        return Status(self.status).success

    @property
    def Lambda(self) -> float:
        return float(self.P[0])

    def coefficients(self) -> np.ndarray:
        return self.x.reshape(self.n_mesh, 2 * self.harmonics + 1)

    def amplitudes(self) -> np.ndarray:
        return fourier.amplitudes(self.coefficients())

    def mean(self) -> np.ndarray:
        return self.coefficients()[:, 0]

    def rms(self, n_harmonics: int = 3, orders: str = "mesh") -> np.ndarray:
        """p_rms as in ``Branch.rms``: the first n_harmonics harmonics of each mesh's frequency
        (``orders = "fundamental"``: of Lambda / q), with the 1/m subharmonics of period m."""
        grid = self.rms_grid if orders == "mesh" else None
        return mesh_order_rms(self.amplitudes(), grid, n_harmonics, self.period_multiple)


class HarmonicBalance:
    """Harmonic-balance residual of a gear-train model.

    Parameters
    ----------
    model : GearTrainModel
    harmonics : R, number of harmonics of the fundamental w0 = Lambda / (q m).
    time_points : Q, AFT samples per period; must be >= 2R+1. The sampled dead zone has harmonics
        of every order, so Q should be generous: on the Fig. 2 case Q = 512 for R = 3 with
        aft="sampled" (Q = 256 still gives a zig-zag of folds), Q = 128 with aft="resolved".
    period_multiple : m, 1 for period-one motions, 2 for period-two, ...
    aft : "sampled" (the trapezoid rule on the Q samples) or "resolved" (the same plus the
        crossing correction of ``gearhbm.crossing``: the samples' clearance is corrected on the
        intervals where the orbit crosses +-b, which makes the residual smooth; exact dead zone
        only).

    Attributes
    ----------
    functions : HBFunctions, the built CasADi Functions (shared by every instance of the same
        shape; cached in the "hbm" registry of ``gearhbm.caches``).
    stats : EvaluationStats, the residual and Jacobian evaluations made through this instance
        (``residual``, ``jacobian``, ``bordered_step``).
    """

    def __init__(self, model: GearTrainModel, harmonics: int = 3, time_points: int = 512,
                 period_multiple: int = 1, aft: str = "sampled"):
        fourier.check_sizes(harmonics, time_points)
        if not isinstance(period_multiple, (int, np.integer)) or period_multiple < 1:
            raise ArgumentError("period_multiple", period_multiple, "an integer >= 1")
        check_aft(aft, model.smoothing)
        self.aft = aft
        self.model = model
        self.R, self.Q, self.m = int(harmonics), int(time_points), int(period_multiple)
        sh = model.shape
        self.q = sh.ratio_den
        needed = sh.n_force_harmonics * self.q * self.m
        if needed > self.R:
            raise ArgumentError("harmonics", harmonics,
                              f">= {needed} to carry the force harmonics (order {sh.n_force_harmonics} of Lambda)")
        self.n_mesh = sh.n_mesh
        self.nc = 2 * self.R + 1
        self.n = self.n_mesh * self.nc
        self._key = (sh, self.R, self.Q, self.m, self.aft)
        if self._key not in FUNCTION_CACHE:
            FUNCTION_CACHE[self._key] = self.build_functions()
        self.functions: HBFunctions = FUNCTION_CACHE[self._key]
        self._E = fourier.synthesis_matrix(self.R, self.Q)
        m = model.layout.size
        f = self.functions
        self._res_call = BufferedCall(f.residual, [self.n, m], [self.n])
        self._jac_call = BufferedCall(f.jacobian, [self.n, m, m], [self.n, self.n * self.n, self.n])
        self._jac_lam_call = BufferedCall(f.jacobian_lambda, [self.n, m], [self.n, self.n * self.n, self.n])
        self._step_calls = {}
        self._e_lambda = np.zeros(m)
        self._e_lambda[0] = 1.0
        self.stats = EvaluationStats()

    # --- construction ---------------------------------------------------------------------------
    def fundamental(self, Lambda):
        return Lambda / (self.q * self.m)

    def build_functions(self, sparse_operators: bool = True, fold: bool | None = None) -> HBFunctions:
        """Residual and Jacobian as CasADi Functions of (x, P), built anew (not cached).

        Written with whole-matrix MX operations (one synthesis, one analysis product for both
        meshes) because a scalar SX graph of the same products has ~1e5 instructions at Q = 256 and
        evaluates several times slower.

        Parameters
        ----------
        sparse_operators : bool
            True (what ``functions`` holds): the constant operators with many exact zeros (the
            product operator T, D, D^2) keep only their nonzeros. False: every entry, as before
            issue 13; the same doubles at a higher cost, kept to measure and test against.
        fold : bool or None
            Fold the even-Q sample grid by its symmetry (``aft_grid.FoldedGrid``: half the
            multiply-adds of E x, A (kappa g) and A_2R w); None: as ``sparse_operators``. Odd Q
            always uses the plain grid.
        """
        sparse = bool(sparse_operators)
        grid = sample_grid(self.R, self.Q, sparse if fold is None else bool(fold))
        layout, L, R, Q, nc = self.model.layout, self.n_mesh, self.R, self.Q, self.nc
        sh = self.model.shape
        idx = layout.index
        x = ca.MX.sym("x", self.n)
        P = ca.MX.sym("P", layout.size)
        w0 = P[idx["Lambda"]] / (self.q * self.m)
        eps = P[idx["eps"]] if sh.smooth else None
        W = ca.reshape(P[idx["W11"]:idx["W11"] + L * L], L, L).T
        C = ca.reshape(P[idx["C11"]:idx["C11"] + L * L], L, L).T
        b = P[idx["b1"]:idx["b1"] + L]
        D = fourier.derivative_matrix(R)
        # Which columns carry a clearance is structural: shaft columns (g = z, kappa = 1) skip
        # the AFT, and with no shaft the expressions are those of the all-mesh train.
        meshes = list(sh.mesh_indices)
        Lm = len(meshes)
        linear = Lm < L
        Qs = grid.n_samples                 # sample rows: Q, or Q + 2 on the folded grid
        kap = ca.horzcat(*[self._mesh_stiffness(P, l, grid) for l in meshes])        # Qs x Lm
        F = ca.horzcat(*[self._force_coefficients(P, l) for l in range(L)])          # nc x L
        X = ca.reshape(x, nc, L)                                                     # column l: mesh l
        if linear:      # only the mesh columns are sampled (the same doubles per column)
            p = grid.synthesis(X[:, meshes]) if Lm else ca.MX(Qs, 0)
            b = ca.vertcat(*[b[l] for l in meshes]) if Lm else ca.MX(0, 1)
        else:
            p = grid.synthesis(X)                                                    # Qs x L samples
        B = self._backlash_samples(b, Lm, Qs) if sparse else ca.repmat(b.T, Qs, 1)
        g = dead_zone(p, B, eps)
        # AD of the pointwise clearance gives g'(p) (a subgradient at eps = 0).
        ps, Bs = ca.MX.sym("p", Qs, Lm), ca.MX.sym("B", *B.shape)
        es = ca.MX.sym("e") if sh.smooth else None
        gs = dead_zone(ps, Bs, es)
        slope_f = ca.Function("slope", [ps, Bs] + ([es] if sh.smooth else []),
                              [ca.reshape(ca.diag(ca.jacobian(ca.vec(gs), ca.vec(ps))), Qs, Lm)])
        slope = slope_f(p, B, *([eps] if sh.smooth else []))
        if self.aft == "resolved":
            # Chord gaps of each interval [q, q+1] (cyclic): alpha corrects sample q, beta q+1.
            nxt, prv = grid.nxt, grid.prv
            al, be, da0, da1, db0, db1 = dead_zone_gaps(p, p[nxt, :], B)
            g = g + al + be[prv, :]
        G = grid.analysis(kap * g)                                                   # nc x Lm
        if linear:      # shaft columns: A[1 * E x_l] = x_l exactly
            col = {l: k for k, l in enumerate(meshes)}
            G = ca.horzcat(*[G[:, col[l]] if l in col else X[:, l] for l in range(L)])
        k = fourier.harmonic_orders(R)
        scale = 1 / (1 + (ca.DM(k) * w0) ** 2)
        dscale = -2 * (ca.DM(k) ** 2) * w0 * scale**2

        def residual_terms(Dm, D2m):   # (res, d res / d Lambda) with these constants for D, D^2
            # Densified products keep the pattern, hence the association of the scalar products
            # below, of the dense D (row 0 of D is empty).
            DX, D2X = ca.densify(ca.mtimes(Dm, X)), ca.densify(ca.mtimes(D2m, X))
            U = w0**2 * D2X + w0 * ca.mtimes(DX, C.T) + ca.mtimes(G, W.T) - F   # unscaled
            # d res / d Lambda in closed form: in tau = w0 t the excitation does not depend on
            # Lambda, only the derivative terms and the row scaling do (cheaper than forward AD).
            dres_dw0 = (2 * w0 * D2X + ca.mtimes(DX, C.T)) * ca.repmat(scale, 1, L) + U * ca.repmat(dscale, 1, L)
            return ca.vec(U * ca.repmat(scale, 1, L)), ca.vec(dres_dw0) / (self.q * self.m)
        Dc, D2c = constant_matrix(D, sparse), constant_matrix(D @ D, sparse)
        # The symbolic residual keeps dense D and D^2: its AD Jacobian (design NLPs, CasADi
        # correctors) then has the same sparsity, hence the same linear-solver pivots, as before.
        res, _ = residual_terms(ca.DM(D), ca.DM(D @ D))
        res_fast, dres_dlam = residual_terms(Dc, D2c)        # the same doubles, for evaluation
        # Exact Jacobian by the chain rule through the constant maps E and A:
        # d(A[kappa g(E x_j)])/dx_j = A diag(kappa_j g'_j) E.
        # A diag(w) E is assembled from the 4R+1 discrete Fourier coefficients of w (exact, see
        # fourier.product_operator): ~4x cheaper than the Q-point triple product. T's rows follow
        # the column-major vec of the block, so a reshape of T wc is the block (no transpose).
        if sparse:      # T's columns follow the rows of grid.weights (cosines first if folded)
            rows, cols, vals, shape = fourier.product_operator_triplets(R, order="F")
            T = triplet_matrix(rows, np.argsort(grid.weight_slots)[cols], vals, shape)
        else:
            T = ca.DM(fourier.product_operator(R)[:, grid.weight_slots])

        def products(w):         # [A diag(w[:, c]) E for each column c of w] (Qs x C weights)
            TW = ca.mtimes(T, grid.weights(w))                                       # nc^2 x C
            if not sparse:      # the graph before issue 13: row-major T, then a transpose
                return [ca.reshape(TW[:, c], nc, nc).T for c in range(w.shape[1])]
            return [ca.reshape(TW[:, c], nc, nc) for c in range(w.shape[1])]
        if self.aft == "resolved":
            # g_hat_q depends on p_q-1, p_q and p_q+1; a neighbour's sample is E shifted by one
            # step, E S(+-h) with the exact shift matrix S, so each term is a product operator.
            h = 2 * np.pi / Q
            Sp = constant_matrix(fourier.shift_matrix(R, h), sparse)
            Sm = constant_matrix(fourier.shift_matrix(R, -h), sparse)
            ops = products(ca.horzcat(kap * (slope + da0 + db1[prv, :]), kap * da1, kap * db0[prv, :]))
            blocks = [ops[j] + ca.mtimes(ops[Lm + j], Sp) + ca.mtimes(ops[2 * Lm + j], Sm)
                      for j in range(Lm)]
        else:
            blocks = products(kap * slope)
        if linear:      # a shaft column's block of A diag(kappa g') E is the identity
            blocks = [blocks[col[l]] if l in col else ca.DM.eye(nc) for l in range(L)]
        # Block (i, j) of Jx: delta_ij w0^2 D^2 + C_ij w0 D + W_ij A diag(kappa_j g'_j) E, rows scaled.
        lin = ca.kron(ca.DM.eye(L), w0**2 * D2c) + ca.kron(C, w0 * Dc)
        if sparse:
            Jx = lin + ca.blockcat([[W[i, j] * blocks[j] for j in range(L)] for i in range(L)])
        else:
            Jx = lin + ca.kron(W, ca.DM.ones(nc, nc)) * ca.repmat(ca.horzcat(*blocks), L, 1)
        Jx = ca.densify(Jx * ca.repmat(ca.repmat(scale, L, 1), 1, self.n))
        dP = ca.MX.sym("dP", layout.size)
        f_res = ca.Function("hb_residual", [x, P], [res_fast], ["x", "P"], ["r"])
        f_jac = ca.Function("hb_jacobian", [x, P, dP], [res, Jx, ca.jtimes(res, P, dP)],
                            ["x", "P", "dP"], ["r", "J", "JP_dP"])
        f_jac_p = ca.Function("hb_jacobian_P", [x, P], [ca.jacobian(res, P)], ["x", "P"], ["JP"])
        f_jac_lam = ca.Function("hb_jacobian_Lambda", [x, P], [res_fast, Jx, dres_dlam],
                                ["x", "P"], ["r", "J", "dr_dLambda"])
        return HBFunctions(f_res, f_jac, f_jac_p, f_jac_lam, (x, P, res))

    def _backlash_samples(self, b, Lm, Qs):
        """The half backlashes b (Lm x 1) as the Qs x Lm matrix the dead zone compares p with.

        One mesh: b itself (CasADi broadcasts a scalar). More: ones(Q, 1) b^T, whose entries
        are exactly b (0 + 1 * b); repmat would concatenate Q rows, ~10x slower per call.
        """
        if Lm == 1:
            return b
        return ca.mtimes(ca.DM.ones(Qs, 1), b.T) if Lm else ca.MX(Qs, 0)

    def _mesh_stiffness(self, P, mesh, grid):
        """kappa_mesh at the sample rows of the grid (angles of the fundamental), Qs x 1.

        Mesh l turns q*n_l*m fundamental cycles per period (mesh 1: q*m), shifted by Gamma_l; the
        phase is folded into the coefficients so that only constant cos/sin matrices multiply
        symbols.
        """
        layout, sh = self.model.layout, self.model.shape
        K = sh.n_stiffness_harmonics
        if K == 0:
            return ca.DM.ones(grid.n_samples, 1)
        cyc = sh.cycles(mesh) * self.m
        h = np.arange(1, K + 1)
        Cm, Sm = (ca.DM(M) for M in grid.trig_rows(h * cyc))
        a = ca.vertcat(*[P[layout.index[f"k{mesh + 1}_c{j}"]] for j in h])
        bb = ca.vertcat(*[P[layout.index[f"k{mesh + 1}_s{j}"]] for j in h])
        iphase = layout.phase_index(mesh)
        if iphase is None:
            alpha, beta = a, bb
        else:
            hphi = ca.DM(h) * P[iphase]
            alpha = a * ca.cos(hphi) + bb * ca.sin(hphi)
            beta = bb * ca.cos(hphi) - a * ca.sin(hphi)
        return 1 + ca.mtimes(Cm, alpha) + ca.mtimes(Sm, beta)

    def _force_coefficients(self, P, mesh):
        """Fourier coefficients (nc x 1) of f_mesh: harmonic j of Lambda sits at order j q m."""
        layout, J = self.model.layout, self.model.shape.n_force_harmonics
        entries = [P[layout.index[f"f{mesh + 1}"]]]
        cols = [0]
        for j in range(1, J + 1):
            kk = j * self.q * self.m
            entries += [P[layout.index[f"f{mesh + 1}_c{j}"]], P[layout.index[f"f{mesh + 1}_s{j}"]]]
            cols += [2 * kk - 1, 2 * kk]
        S = np.zeros((self.nc, len(cols)))
        S[cols, np.arange(len(cols))] = 1.0
        return ca.mtimes(ca.DM(S), ca.vertcat(*entries))

    # --- evaluation -----------------------------------------------------------------------------
    def residual(self, x, P) -> np.ndarray:
        self.stats.residual += 1
        return self._res_call(x, P)[0]

    def along_lambda(self, dP) -> bool:
        """True when the parameter direction dP is Lambda itself (closed-form d r / d Lambda)."""
        # Same answer as np.array_equal(dP, e_Lambda), in a third of its time (called per iterate).
        dP = np.asarray(dP)
        return bool(dP.shape == self._e_lambda.shape and dP[0] == 1.0 and not dP[1:].any())

    def jacobian(self, x, P, dP=None):
        """Residual, d r/d x (exact) and, if dP is given, the directional derivative (d r/d P) dP."""
        self.stats.jacobian += 1
        if dP is not None and self.along_lambda(dP):
            r, J, jp = self._jac_lam_call(x, P)       # continuation in Lambda: closed form
        else:
            r, J, jp = self._jac_call(x, P, self._zero_dP if dP is None else dP)
        J = J.reshape(self.n, self.n, order="F")   # CasADi is column-major
        return (r, J) if dP is None else (r, J, jp)

    @property
    def _zero_dP(self):
        return np.zeros(self.model.layout.size)

    def jacobian_P(self, x, P) -> np.ndarray:
        return np.asarray(self.functions.jacobian_P(x, P))

    @property
    def symbolic(self):
        """(x, P, residual) MX expressions, for building extended systems (continuation, NLP)."""
        return self.functions.symbolic

    def bordered_step(self, y, t, y_pred, base, direction):
        """One Newton iterate of the pseudo-arclength system in a single CasADi call.

        y = [x, lam] with P = base + lam * direction. Returns (|r|_inf, t.(y - y_pred), sol, J_y):
        sol[:n+1] solves [J_y; t] dy = -[r; arc], sol[n+1:] solves [J_y; t] z = e_last, and J_y
        = [J_x, dr/dlam] is column-major (n * (n+1) values). Doing the bordered solve inside the
        Function saves the NumPy stacking and solver overhead, which was as large as the
        Jacobian evaluation itself on small systems. Counts as one Jacobian.
        """
        along = self.along_lambda(direction)
        call = self._step_calls.get(along)
        if call is None:
            n, m = self.n, self.model.layout.size
            call = BufferedCall(self.bordered_step_function(along), [n + 1, n + 1, n + 1, m, m],
                                [1, 1, 2 * (n + 1), n * (n + 1)])
            self._step_calls[along] = call
        self.stats.jacobian += 1
        return call(y, t, y_pred, base, direction)

    def bordered_step_function(self, along_lambda: bool) -> ca.Function:
        """The CasADi Function behind bordered_step (built once per shape and process)."""
        key = self._key + (bool(along_lambda),)
        f = STEP_CACHE.get(key)
        if f is not None:
            return f
        n, m = self.n, self.model.layout.size
        y, t, yp = (ca.MX.sym(nm, n + 1) for nm in ("y", "t", "yp"))
        base, d = ca.MX.sym("base", m), ca.MX.sym("dir", m)
        P = base + y[n] * d
        if along_lambda:      # d r / d Lambda in closed form
            r, Jx, jl = self.functions.jacobian_lambda(y[:n], P)
        else:
            r, Jx, jl = self.functions.jacobian(y[:n], P, d)
        Jy = ca.horzcat(Jx, jl)
        arc = ca.dot(t, y - yp)
        rhs = ca.horzcat(-ca.vertcat(r, arc), ca.vertcat(ca.DM.zeros(n), 1.0))
        # CasADi's own dense QR: always available (no plugin to load) and stable near folds.
        sol = ca.solve(ca.vertcat(Jy, t.T), rhs, "qr")
        f = ca.Function("hb_corrector_step", [y, t, yp, base, d],
                        [ca.norm_inf(r), arc, ca.vec(sol), Jy])
        STEP_CACHE[key] = f
        return f

    def samples(self, x) -> np.ndarray:
        """p_l at the Q AFT sample times, shape (L, Q)."""
        return (self._E @ np.asarray(x).reshape(self.n_mesh, self.nc).T).T

    def contact(self, x, P) -> np.ndarray:
        """Contact regime per mesh (see results.contact_regime)."""
        return self.contact_many([x], [P])[0]

    def contact_many(self, X, Ps) -> np.ndarray:
        """Contact regimes (N, L) of N solutions at once."""
        X = np.asarray(X, dtype=float).reshape(-1, self.n_mesh, self.nc)
        ib = [self.model.layout.index[f"b{i + 1}"] for i in range(self.n_mesh)]
        B = np.asarray(Ps, dtype=float)[:, ib]
        p = X @ self._E.T                                  # (N, L, Q)
        linear = self.model.shape.linear_mask
        if np.ptp(B, axis=0).max(initial=0.0) == 0:         # one backlash for all: one call
            return contact_regime(p, B[0], linear)
        return np.array([contact_regime(pi, bi, linear) for pi, bi in zip(p, B)])

    def initial_guess(self, P) -> np.ndarray:
        """Static equilibrium in contact (the linear limit at low frequency)."""
        params = self.model.layout.unpack(np.asarray(P), self.model.params)
        x = np.zeros(self.n)
        x[:: self.nc] = params.static_deflection()
        return x

    def time_residual(self, x, P, n_samples: int = 2048) -> float:
        """Max |p'' + C p' + W kappa g - f| of the ODE on the HB orbit (a check independent of Q)."""
        tau = 2 * np.pi * np.arange(n_samples) / n_samples
        c = np.asarray(x).reshape(self.n_mesh, self.nc)
        D = fourier.derivative_matrix(self.R)
        Lam = float(P[0])
        w0 = self.fundamental(Lam)
        p = fourier.evaluate(c, tau)
        v = w0 * fourier.evaluate(c @ D.T, tau)
        a = w0**2 * fourier.evaluate(c @ D.T @ D.T, tau)
        rhs = self.model.rhs()
        err = 0.0
        t = tau / w0
        for j in range(n_samples):
            y = np.concatenate([p[:, j], v[:, j]])
            dy = np.asarray(rhs(t[j], y, P)).ravel()
            err = max(err, float(np.max(np.abs(a[:, j] - dy[self.n_mesh:]))))
        return err

    # --- one solve ------------------------------------------------------------------------------
    def solve(self, Lambda: float | None = None, x0=None, P=None, *, tol: float = 1e-10,
              max_iter: int = 50, on_failure: str = "raise") -> PeriodicSolution:
        """Newton solve of the HB equations at fixed parameters (damped, exact AD Jacobian).

        on_failure: "raise" a ConvergenceError when Newton misses ``tol``, or "record" it in the
        returned solution's ``status`` (NOT_CONVERGED) and ``message``.
        """
        check_on_failure(on_failure)
        if P is None:
            if Lambda is None:
                raise ArgumentError("Lambda", Lambda, "a mesh frequency > 0 (or a parameter vector P)")
            P = self.model.P(Lambda)
        P = np.asarray(P, dtype=float)
        if not P[0] > 0:
            raise ArgumentError("Lambda", float(P[0]), "> 0")
        x = self.initial_guess(P) if x0 is None else np.array(x0, dtype=float)
        r, J = self.jacobian(x, P)
        nr = float(np.linalg.norm(r, np.inf))
        it = 0
        while nr > tol and it < max_iter:
            try:
                dx = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                dx = np.linalg.lstsq(J, -r, rcond=None)[0]
            lam = 1.0
            while True:  # backtracking keeps Newton from jumping between branches
                xt = x + lam * dx
                rt = self.residual(xt, P)
                nt = float(np.linalg.norm(rt, np.inf))
                if np.isfinite(nt) and (nt < (1 - 1e-4 * lam) * nr or lam < 1e-3):
                    break
                lam *= 0.5
            x = xt
            r, J = self.jacobian(x, P)
            nr = float(np.linalg.norm(r, np.inf))
            it += 1
        ok = bool(np.isfinite(nr) and nr <= tol and np.all(np.isfinite(x)))
        msg = "converged" if ok else f"Newton stopped after {it} iterations with residual {nr:.3e} > tol {tol:.1e}"
        sol = PeriodicSolution(x=x, P=P, n_mesh=self.n_mesh, harmonics=self.R, residual_norm=nr,
                               nit=it, status=Status.COMPLETED if ok else Status.NOT_CONVERGED, message=msg,
                               period_multiple=self.m, rms_grid=self.model.params.rms_grid())
        if not ok and on_failure == "raise":
            raise ConvergenceError(f"harmonic balance at Lambda = {P[0]:.6g}: {msg}")
        return sol
