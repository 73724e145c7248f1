"""The gear-train equations of motion as CasADi expressions, and the flat parameter vector.

Every physical number of a :class:`~gearhbm.params.ModelParams`, plus the mesh frequency
``Lambda`` and the smoothing ``eps``, lives in one flat vector ``P`` whose entries have names
(``Lambda``, ``eps``, ``W11``, ``C12``, ``b1``, ``f2``, ``f1_c1``, ``k2_s1``, ``phase``, ...).
Compiled functions take ``P`` as a symbolic input, so changing a parameter never recompiles;
continuation and optimisation move along ``P = base + lam * direction``.

Only the *shape* of the model (number of coordinates, stiffness and force harmonics, the mesh
ratios n_l, which coordinates are meshes and which linear shaft elements, and whether the
clearance is exact or smoothed) is fixed at build time. Beyond the paper's form the phases are
``phase2``, ``phase3``, ... (one per mesh after the first); the paper's two-mesh form keeps
``phase`` (``phase2`` is an alias of it).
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
    """What a compiled function depends on structurally (everything else is an input).

    The paper's form (one or two meshes) keeps its six fields; beyond it (three or more
    coordinates, or a shaft element) ``mesh_cycles`` holds q*n_l per coordinate and
    ``element_kinds`` the kind of each, with ``ratio_den`` = q, the common denominator. The
    old shapes therefore compare and hash as before (the in-process function caches).
    """

    n_mesh: int
    n_stiffness_harmonics: int
    n_force_harmonics: int
    ratio_num: int
    ratio_den: int
    smooth: bool
    mesh_cycles: tuple = None
    element_kinds: tuple = None

    @staticmethod
    def of(params: ModelParams, smooth: bool) -> "Shape":
        if params.is_general:
            q = params.common_denominator
            cyc = tuple(int(r * q) for r in params.mesh_ratios)
            return Shape(params.n_mesh, params.n_stiffness_harmonics, params.n_force_harmonics,
                         cyc[1] if len(cyc) > 1 else q, q, bool(smooth), cyc, tuple(params.elements))
        r: Fraction = params.mesh_ratio if params.n_mesh == 2 else Fraction(1)
        return Shape(params.n_mesh, params.n_stiffness_harmonics, params.n_force_harmonics,
                     r.numerator, r.denominator, bool(smooth))

    @property
    def mesh_ratio(self) -> float:
        return self.ratio_num / self.ratio_den

    @property
    def general(self) -> bool:
        """True for a shape beyond the paper's form (see the class docstring)."""
        return self.mesh_cycles is not None

    @property
    def kinds(self) -> tuple:
        """Element kind ("mesh" or "shaft") of every coordinate."""
        return self.element_kinds if self.general else ("mesh",) * self.n_mesh

    def is_shaft(self, l: int) -> bool:
        """Coordinate l is a linear shaft element (g = z, kappa = 1)."""
        return self.kinds[l] == "shaft"

    @property
    def mesh_indices(self) -> tuple:
        return tuple(l for l in range(self.n_mesh) if not self.is_shaft(l))

    @property
    def linear_mask(self):
        """Per coordinate True for a shaft element, or None when every coordinate is a mesh."""
        if len(self.mesh_indices) == self.n_mesh:
            return None
        return [self.is_shaft(l) for l in range(self.n_mesh)]

    def cycles(self, l: int) -> int:
        """Mesh cycles of coordinate l per common period 2 pi q / Lambda: q * n_l."""
        if self.general:
            return self.mesh_cycles[l]
        return self.ratio_den if l == 0 else self.ratio_num

    def ratio(self, l: int) -> float:
        """n_l as a float (the factor on Lambda t in the mesh angle)."""
        return self.cycles(l) / self.ratio_den

    def structure(self) -> list:
        """The shape as a JSON-able list (the persistent compiled cache's key)."""
        out = [self.n_mesh, self.n_stiffness_harmonics, self.n_force_harmonics, self.ratio_num,
               self.ratio_den, bool(self.smooth)]
        if self.general:
            out += [list(self.mesh_cycles), list(self.element_kinds)]
        return out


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
        if shape.general:   # one phase per mesh after the first (Gamma_1 = 0, shafts have none)
            self.phased = shape.mesh_indices[1:]
            names += [f"phase{l + 1}" for l in self.phased]
        else:
            self.phased = (1,) if L == 2 else ()
            names += ["phase"]
        self.names = names
        self.index = {n: i for i, n in enumerate(names)}
        self.size = len(names)

    def pack(self, params: ModelParams, Lambda: float = 1.0, eps: float = 0.0) -> np.ndarray:
        phases = [params.mesh_phases[l] for l in self.phased] if self.shape.general else [params.mesh_phase]
        v = [Lambda, eps, *params.stiffness.ravel(), *params.damping.ravel(), *params.backlash,
             *params.force, *params.force_harmonics.ravel(), *params.mesh_stiffness.ravel(), *phases]
        return np.array(v, dtype=float)

    def unpack(self, P: np.ndarray, template: ModelParams) -> ModelParams:
        """ModelParams carrying the values of P (template gives ratio and labels)."""
        s = self.split(P)
        if self.shape.general:
            phase = {"mesh_phases": [0.0 if g is None else float(g) for g in s["phases"]]}
        else:
            phase = {"mesh_phase": float(s["phase"])}
        return template.replace(stiffness=np.array(s["W"]), damping=np.array(s["C"]),
                                backlash=np.array(s["b"]), force=np.array(s["f"]),
                                force_harmonics=np.array(s["fh"]), mesh_stiffness=np.array(s["kh"]),
                                **phase)

    def phase_index(self, l: int):
        """Position in P of Gamma_l of coordinate l, or None (mesh 1, shafts: no phase)."""
        if l not in self.phased:
            return None
        return self.index[f"phase{l + 1}" if self.shape.general else "phase"]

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
        if not self.shape.general:
            out["phase"] = P[i]
        # Gamma_l per coordinate, None where there is none (mesh 1, shaft elements).
        out["phases"] = [None if self.phase_index(l) is None else P[self.phase_index(l)] for l in range(L)]
        return out

    # --- named parameters and paths ------------------------------------------------------------
    def aliases(self) -> dict:
        """Group names accepted wherever a scalar parameter is named."""
        meshes = self.shape.mesh_indices
        al = {"Omega": ["Lambda"]}
        if not self.shape.general:
            al.update({"gamma": ["phase"], "Gamma": ["phase"], "mesh_phase": ["phase"]})
            if self.phased:
                al["phase2"] = ["phase"]
        elif 1 in self.phased:      # the second coordinate's phase, as mesh_phase is
            al.update({k: ["phase2"] for k in ("phase", "gamma", "Gamma", "mesh_phase")})
        al.update({"b": [f"b{i + 1}" for i in meshes], "backlash": [f"b{i + 1}" for i in meshes]})
        if self.shape.n_stiffness_harmonics:
            al["kappa"] = [f"k{i + 1}_c1" for i in meshes]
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

    theta may be a CasADi row vector of sample angles; returns lists (one per coordinate) of
    expressions of the same shape. Mesh l turns at n_l theta + Gamma_l; a shaft element has
    kappa = 1.
    """
    s = layout.split(P)
    sh = layout.shape
    kap, frc = [], []
    for m in range(sh.n_mesh):
        k = 1
        if not sh.is_shaft(m):
            if not sh.general:
                th = theta if m == 0 else sh.mesh_ratio * theta + s["phase"]
            else:
                ph = s["phases"][m]
                th = theta if m == 0 else sh.ratio(m) * theta
                th = th if ph is None else th + ph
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
    """g_l(p): the dead zone of a mesh (exact or smoothed), p itself for a shaft element."""
    if layout.shape.is_shaft(mesh):
        return p
    s = layout.split(P)
    return dead_zone(p, s["b"][mesh], s["eps"] if layout.shape.smooth else None)


class GearTrainModel:
    """State-space form y' = F(t, y; P) with y = [z_1..z_L, z_1'..z_L'] (CasADi Functions)."""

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
        """Common period of every mesh and the forces: 2 pi q / Lambda, q the common denominator."""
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
