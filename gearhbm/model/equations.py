"""The gear-train equations of motion as CasADi expressions, and the flat parameter vector.

Every physical number of a :class:`~gearhbm.params.ModelParams`, plus the mesh frequency
``Lambda`` and the smoothing ``eps``, lives in one flat vector ``P`` whose entries have names
(``Lambda``, ``eps``, ``W11``, ``C12``, ``b1``, ``f2``, ``f1_c1``, ``k2_s1``, ``phase``, ...).
Compiled functions take ``P`` as a symbolic input, so changing a parameter never recompiles;
continuation and optimisation move along ``P = base + lam * direction``.

Only the *shape* of the model (number of meshes, stiffness and force harmonics, the mesh ratio
n = num/den and whether the clearance is exact or smoothed) is fixed at build time.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from fractions import Fraction

import casadi as ca
import numpy as np

from gearhbm.model.clearance import dead_zone
from gearhbm.errors import ConfigError
from gearhbm.model.params import ModelParams


@dataclass(frozen=True)
class Shape:
    """What a compiled function depends on structurally (everything else is an input)."""

    n_mesh: int
    n_stiffness_harmonics: int
    n_force_harmonics: int
    ratio_num: int
    ratio_den: int
    smooth: bool

    @staticmethod
    def of(params: ModelParams, smooth: bool) -> "Shape":
        r: Fraction = params.mesh_ratio if params.n_mesh == 2 else Fraction(1)
        return Shape(params.n_mesh, params.n_stiffness_harmonics, params.n_force_harmonics,
                     r.numerator, r.denominator, bool(smooth))

    @property
    def mesh_ratio(self) -> float:
        return self.ratio_num / self.ratio_den


class ParameterLayout:
    """Names and positions of the entries of the flat parameter vector P."""

    def __init__(self, shape: Shape):
        self.shape = shape
        L, K, J = shape.n_mesh, shape.n_stiffness_harmonics, shape.n_force_harmonics
        names = ["Lambda", "eps"]
        names += [f"W{i + 1}{j + 1}" for i in range(L) for j in range(L)]
        names += [f"C{i + 1}{j + 1}" for i in range(L) for j in range(L)]
        names += [f"b{i + 1}" for i in range(L)]
        names += [f"f{i + 1}" for i in range(L)]
        names += [f"f{i + 1}_{cs}{j + 1}" for i in range(L) for j in range(J) for cs in "cs"]
        names += [f"k{i + 1}_{cs}{h + 1}" for i in range(L) for h in range(K) for cs in "cs"]
        names += ["phase"]
        self.names = names
        self.index = {n: i for i, n in enumerate(names)}
        self.size = len(names)

    def pack(self, params: ModelParams, Lambda: float = 1.0, eps: float = 0.0) -> np.ndarray:
        v = [Lambda, eps, *params.stiffness.ravel(), *params.damping.ravel(), *params.backlash,
             *params.force, *params.force_harmonics.ravel(), *params.mesh_stiffness.ravel(),
             params.mesh_phase]
        return np.array(v, dtype=float)

    def unpack(self, P: np.ndarray, template: ModelParams) -> ModelParams:
        """ModelParams carrying the values of P (template gives ratio and labels)."""
        s = self.split(P)
        return template.replace(stiffness=np.array(s["W"]), damping=np.array(s["C"]),
                                backlash=np.array(s["b"]), force=np.array(s["f"]),
                                force_harmonics=np.array(s["fh"]), mesh_stiffness=np.array(s["kh"]),
                                mesh_phase=float(s["phase"]))

    def split(self, P):
        """Views of P (NumPy or CasADi) as the model's matrices and vectors."""
        L, K, J = self.shape.n_mesh, self.shape.n_stiffness_harmonics, self.shape.n_force_harmonics
        i = 2
        out = {"Lambda": P[0], "eps": P[1]}

        def take(n):
            nonlocal i
            seg = [P[i + k] for k in range(n)]
            i += n
            return seg

        W, C = take(L * L), take(L * L)
        out["W"] = [[W[r * L + c] for c in range(L)] for r in range(L)]
        out["C"] = [[C[r * L + c] for c in range(L)] for r in range(L)]
        out["b"], out["f"] = take(L), take(L)
        fh, kh = take(L * J * 2), take(L * K * 2)
        out["fh"] = [[[fh[(m * J + j) * 2 + c] for c in range(2)] for j in range(J)] for m in range(L)]
        out["kh"] = [[[kh[(m * K + h) * 2 + c] for c in range(2)] for h in range(K)] for m in range(L)]
        out["phase"] = P[i]
        return out

    # --- named parameters and paths ------------------------------------------------------------
    def aliases(self) -> dict:
        """Group names accepted wherever a scalar parameter is named."""
        L = self.shape.n_mesh
        al = {"Omega": ["Lambda"], "gamma": ["phase"], "Gamma": ["phase"], "mesh_phase": ["phase"],
              "b": [f"b{i + 1}" for i in range(L)], "backlash": [f"b{i + 1}" for i in range(L)]}
        if self.shape.n_stiffness_harmonics:
            al["kappa"] = [f"k{i + 1}_c1" for i in range(L)]
        return al

    def path(self, name: str, P0: np.ndarray):
        """(base, direction) such that P(lam) = base + lam * direction sets parameter `name` to lam.

        Plain names set one entry; aliases set several entries to the same value; the scale
        parameters ``damping_scale`` and ``load_scale`` multiply C or f of P0 by lam.
        """
        base = np.array(P0, dtype=float)
        d = np.zeros(self.size)
        L = self.shape.n_mesh
        if name in ("damping_scale", "load_scale"):
            keys = [f"C{i + 1}{j + 1}" for i in range(L) for j in range(L)] if name == "damping_scale" \
                else [f"f{i + 1}" for i in range(L)]
            for k in keys:
                d[self.index[k]] = base[self.index[k]]
                base[self.index[k]] = 0.0
            return base, d
        keys = self.aliases().get(name, [name])
        for k in keys:
            if k not in self.index:
                valid = self.names + sorted(self.aliases()) + ["damping_scale", "load_scale"]
                best = difflib.get_close_matches(name, valid, n=3)
                raise ConfigError("parameter", name, "a model parameter name such as Lambda, kappa, phase, "
                                  "b1, f1, W12, C11, damping_scale, load_scale"
                                  + (f" (closest: {', '.join(best)})" if best else ""))
            base[self.index[k]] = 0.0
            d[self.index[k]] = 1.0
        return base, d

    def value(self, name: str, P: np.ndarray) -> float:
        """Current value of a named (possibly aliased) parameter in P."""
        base, d = self.path(name, P)
        if name in ("damping_scale", "load_scale"):
            return 1.0
        k = int(np.flatnonzero(d)[0])
        return float(P[k])


def excitation(layout: ParameterLayout, P, theta):
    """Mesh stiffness kappa_l and force f_l at mesh-1 phase angles theta = Lambda t.

    theta may be a CasADi row vector of sample angles; returns lists (one per mesh) of
    expressions of the same shape.
    """
    s = layout.split(P)
    sh = layout.shape
    kap, frc = [], []
    for m in range(sh.n_mesh):
        th = theta if m == 0 else sh.mesh_ratio * theta + s["phase"]
        k = 1
        for h in range(sh.n_stiffness_harmonics):
            a, b = s["kh"][m][h]
            k = k + a * ca.cos((h + 1) * th) + b * ca.sin((h + 1) * th)
        f = s["f"][m]
        for j in range(sh.n_force_harmonics):
            c, d = s["fh"][m][j]
            f = f + c * ca.cos((j + 1) * theta) + d * ca.sin((j + 1) * theta)
        kap.append(k)
        frc.append(f)
    return kap, frc


def clearance(layout: ParameterLayout, P, p, mesh: int):
    s = layout.split(P)
    return dead_zone(p, s["b"][mesh], s["eps"] if layout.shape.smooth else None)


class GearTrainModel:
    """State-space form y' = F(t, y; P) with y = [p_1..p_L, p_1'..p_L'] (CasADi Functions)."""

    def __init__(self, params: ModelParams, smoothing: float = 0.0):
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ConfigError("hbm.smoothing", smoothing, "a number >= 0 (0 = exact dead zone)")
        self.params = params
        self.smoothing = float(smoothing)
        self.shape = Shape.of(params, smooth=smoothing > 0)
        self.layout = ParameterLayout(self.shape)
        self._rhs = None

    @property
    def n_mesh(self):
        return self.shape.n_mesh

    def P(self, Lambda: float) -> np.ndarray:
        return self.layout.pack(self.params, Lambda=Lambda, eps=self.smoothing)

    def excitation_period(self, Lambda: float) -> float:
        """Common period of both meshes and the forces: 2 pi q / Lambda with n = p/q."""
        return 2 * np.pi * self.shape.ratio_den / Lambda

    def symbolic_rhs(self, t, y, P):
        L = self.n_mesh
        s = self.layout.split(P)
        p, v = y[:L], y[L:]
        kap, frc = excitation(self.layout, P, s["Lambda"] * t)
        force = [kap[j] * clearance(self.layout, P, p[j], j) for j in range(L)]
        acc = []
        for i in range(L):
            a = frc[i]
            for j in range(L):
                a = a - s["C"][i][j] * v[j] - s["W"][i][j] * force[j]
            acc.append(a)
        return ca.vertcat(v, *acc)

    def rhs(self) -> ca.Function:
        """F(t, y, P) -> y'."""
        if self._rhs is None:
            t = ca.SX.sym("t")
            y = ca.SX.sym("y", 2 * self.n_mesh)
            P = ca.SX.sym("P", self.layout.size)
            self._rhs = ca.Function("gear_rhs", [t, y, P], [self.symbolic_rhs(t, y, P)],
                                    ["t", "y", "P"], ["dy"])
        return self._rhs
