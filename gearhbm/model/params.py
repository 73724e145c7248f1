"""Dimensionless model parameters (Eq. 6 of Al-shyyab & Kahraman 2005, generalised) and their validation.

The model, for L element coordinates z (in units of b_c): one per mesh (its relative mesh
displacement) or per torsionally flexible shaft segment (its twist)::

    z'' + C z' + W diag(kappa(t)) g(z) = f(t)

    mesh l:   g_l = dead zone of half-width b_l,
              kappa_l(t) = 1 + sum_h [a_lh cos(h (n_l Lambda t + Gamma_l)) + b_lh sin(h (...))]
    shaft l:  g_l = z_l (linear, no clearance), kappa_l = 1
    f_l(t)  = f_l + sum_j [c_j cos(j Lambda t) + s_j sin(j Lambda t)]

W holds omega_ij^2, C holds 2 zeta_ij omega_ij. n_l is the rational frequency of mesh l relative
to mesh 1 (n_1 = 1) and Gamma_l shifts mesh l by Gamma_l radians of its own mesh cycle, so
harmonic h sees h*Gamma_l. The paper's train is L = 2 meshes with n_2 = n (``mesh_ratio``) and
Gamma_2 = Gamma (``mesh_phase``); a single pair is L = 1.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from gearhbm.errors import ConfigError


def _matrix(name, value, n=None):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "a square matrix of numbers") from None
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise ConfigError(name, value, "a square matrix, one row per coordinate (mesh or shaft)")
    if n is not None and a.shape[0] != n:
        raise ConfigError(name, value, f"a {n}x{n} matrix (the model has {n} mesh(es))")
    if not np.all(np.isfinite(a)):
        raise ConfigError(name, value, "finite numbers")
    return a


def checked_vector(name, value, n, positive=False, nonnegative=False):
    try:
        a = np.atleast_1d(np.array(value, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(name, value, f"a list of {n} numbers") from None
    if a.ndim != 1 or a.shape[0] != n:
        raise ConfigError(name, value, f"a list of {n} numbers (one per mesh)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(name, value, "finite numbers")
    if positive and np.any(a <= 0):
        raise ConfigError(name, value, "numbers > 0")
    if nonnegative and np.any(a < 0):
        raise ConfigError(name, value, "numbers >= 0")
    return a


def _harmonics(name, value):
    """[[cos, sin], ...] for harmonic 1..K; [] means none."""
    if value is None:
        return np.zeros((0, 2))
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "a list of [cos, sin] pairs") from None
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim == 1 and a.shape[0] == 2:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 2:
        raise ConfigError(name, value, "a list of [cos, sin] pairs, one per harmonic h = 1..K")
    if not np.all(np.isfinite(a)):
        raise ConfigError(name, value, "finite numbers")
    return a


def _pad(blocks):
    k = max((b.shape[0] for b in blocks), default=0)
    out = np.zeros((len(blocks), k, 2))
    for i, b in enumerate(blocks):
        out[i, : b.shape[0]] = b
    return out


def _harmonic_blocks(name, per_mesh, value, n):
    """(n, K, 2) array from None, an array of that shape, or one [cos, sin] list per mesh."""
    if value is None:
        return np.zeros((n, 0, 2))
    if isinstance(value, np.ndarray) and value.ndim == 3:
        return value
    if len(value) != n:
        raise ConfigError(f"model.{name}", value, f"one harmonic list per mesh ({n})")
    return _pad([_harmonics("model." + per_mesh.format(i + 1), k) for i, k in enumerate(value)])


def as_fraction(name, value, max_denominator=64) -> Fraction:
    """Mesh ratio n = Z2/Z3 as a reduced fraction ("3/2", 1.5, 2, [3, 2])."""
    try:
        if isinstance(value, (list, tuple)) and len(value) == 2:
            fr = Fraction(int(value[0]), int(value[1]))
        elif isinstance(value, str):
            fr = Fraction(value.strip())
        elif isinstance(value, bool):
            raise TypeError
        else:
            fr = Fraction(value).limit_denominator(max_denominator)
            if abs(float(fr) - float(value)) > 1e-12:
                raise ValueError
    except (TypeError, ValueError, ZeroDivisionError):
        raise ConfigError(name, value, "a positive rational number such as 2, 1.5, \"3/2\" or [Z2, Z3]") from None
    if fr <= 0 or fr.denominator > max_denominator or fr.numerator > 4 * max_denominator:
        raise ConfigError(name, value, f"a positive ratio Z2/Z3 with denominator <= {max_denominator}")
    return fr


MESH, SHAFT = "mesh", "shaft"
ELEMENT_KINDS = (MESH, SHAFT)


def checked_elements(value, n) -> tuple:
    """The element kind of each of the n coordinates ("mesh" or "shaft"); None: all meshes."""
    if value is None:
        return (MESH,) * n
    if isinstance(value, str) or not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
        raise ConfigError("model.elements", value, f"a list of {n} entries (one per coordinate), "
                          "each 'mesh' or 'shaft'")
    bad = [v for v in value if v not in ELEMENT_KINDS]
    if bad:
        raise ConfigError("model.elements", bad[0], "'mesh' or 'shaft' for every coordinate")
    if MESH not in value:
        raise ConfigError("model.elements", list(value), "at least one 'mesh' (mesh 1 sets Lambda)")
    return tuple(str(v) for v in value)


def _checked_ratios(value, n, elements, ratio) -> tuple:
    """mesh_ratios as Fractions: n_1 = 1, shafts 1; default (1, mesh_ratio) for two coordinates."""
    if value is None:
        if n == 1:
            return (Fraction(1),)
        if n == 2:
            if elements[1] == SHAFT and ratio != 1:
                raise ConfigError("model.mesh_ratio", str(ratio), "1 when coordinate 2 is a shaft element")
            return (Fraction(1), ratio)
        if ratio != 1:
            raise ConfigError("model.mesh_ratio", str(ratio), f"1, or mesh_ratios (one per coordinate) "
                              f"for a train of {n} coordinates")
        return (Fraction(1),) * n
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != n:
        raise ConfigError("model.mesh_ratios", value, f"a list of {n} positive ratios (one per coordinate)")
    out = tuple(as_fraction("model.mesh_ratios", v) for v in value)
    if out[0] != 1 or out[elements.index(MESH)] != 1:
        raise ConfigError("model.mesh_ratios", [str(r) for r in out], "n_1 = 1 (ratios relative to mesh 1)")
    for i, (r, kind) in enumerate(zip(out, elements)):
        if kind == SHAFT and r != 1:
            raise ConfigError("model.mesh_ratios", [str(r) for r in out],
                              f"1 for the shaft element {i + 1} (it has no mesh frequency)")
    return out


def _checked_phases(value, n, elements, phase) -> tuple:
    """mesh_phases as floats: Gamma_1 = 0, shafts 0; default (0, mesh_phase) for two coordinates."""
    if value is None:
        if n == 2:
            if elements[1] == SHAFT and phase != 0:
                raise ConfigError("model.mesh_phase", phase, "0 when coordinate 2 is a shaft element")
            return (0.0, phase)
        if n >= 3 and phase != 0:
            raise ConfigError("model.mesh_phase", phase, f"0, or mesh_phases (one per coordinate) "
                              f"for a train of {n} coordinates")
        return (0.0,) * n
    a = checked_vector("model.mesh_phases", value, n)
    if a[0] != 0 or a[elements.index(MESH)] != 0:
        raise ConfigError("model.mesh_phases", a.tolist(), "Gamma_1 = 0 (phases relative to mesh 1)")
    for i, kind in enumerate(elements):
        if kind == SHAFT and a[i] != 0:
            raise ConfigError("model.mesh_phases", a.tolist(), f"0 for the shaft element {i + 1}")
    return tuple(float(v) for v in a)


def _checked_backlash(value, n, elements) -> np.ndarray:
    """Half backlash: > 0 for a mesh, exactly 0 for a shaft (no clearance)."""
    if all(k == MESH for k in elements):
        return checked_vector("model.backlash", value, n, positive=True)
    b = checked_vector("model.backlash", value, n, nonnegative=True)
    for i, kind in enumerate(elements):
        if kind == MESH and not b[i] > 0:
            raise ConfigError("model.backlash", b.tolist(), f"a half backlash > 0 for the mesh element {i + 1}")
        if kind == SHAFT and b[i] != 0:
            raise ConfigError("model.backlash", b.tolist(), f"0 for the shaft element {i + 1} (no clearance)")
    return b


@dataclass(frozen=True)
class ModelParams:
    """Dimensionless gear-train model (Eq. 6, generalised), every coefficient explicit.

    Attributes
    ----------
    stiffness : (L, L) W_ij = omega_ij^2 (row i: equation of coordinate i, column j: force of element j).
    damping : (L, L) C_ij = 2 zeta_ij omega_ij.
    force : (L,) mean force f_l (the static-torque term of Eq. 6c).
    backlash : (L,) half backlash b_l (> 0 for a mesh, 0 for a shaft; in units of b_c).
    mesh_stiffness : (L, K, 2) [cos, sin] amplitude of harmonic h of kappa_l (rows of shafts 0).
    force_harmonics : (L, J, 2) [cos, sin] amplitude of harmonic j (of Lambda) of f_l.
    mesh_ratio : n = Z2/Z3 as a Fraction (with 2 or more coordinates, ``mesh_ratios[1]``).
    mesh_phase : Gamma, radians of mesh-2 cycle (with 2 or more coordinates, ``mesh_phases[1]``).
    label : free text shown in reports.
    mesh_ratios : (L,) Fractions n_l = mesh-l frequency / mesh-1 frequency, n_1 = 1 (1 for
        shafts). Default (1,) for L = 1, (1, mesh_ratio) for L = 2, all 1 for L >= 3.
    mesh_phases : (L,) floats Gamma_l (radians of mesh l's own cycle), Gamma_1 = 0 (0 for
        shafts). Default (0, mesh_phase) for L = 2, else all 0.
    elements : (L,) "mesh" (dead zone, varying stiffness) or "shaft" (linear twist) per
        coordinate; default all "mesh".
    """

    stiffness: np.ndarray
    damping: np.ndarray
    force: np.ndarray
    backlash: np.ndarray
    mesh_stiffness: np.ndarray = None
    force_harmonics: np.ndarray = None
    mesh_ratio: Fraction = Fraction(1)
    mesh_phase: float = 0.0
    label: str = ""
    meta: dict = field(default_factory=dict, compare=False)
    mesh_ratios: tuple = None
    mesh_phases: tuple = None
    elements: tuple = None

    def __post_init__(self):
        W = _matrix("model.stiffness", self.stiffness)
        n = W.shape[0]
        C = _matrix("model.damping", self.damping, n)
        f = checked_vector("model.force", self.force, n)
        elements = checked_elements(self.elements, n)
        b = _checked_backlash(self.backlash, n, elements)
        ks = _harmonic_blocks("mesh_stiffness", "mesh{}_stiffness", self.mesh_stiffness, n)
        fh = _harmonic_blocks("force_harmonics", "force{}_harmonics", self.force_harmonics, n)
        if ks.shape[0] != n or fh.shape[0] != n:
            raise ConfigError("model.mesh_stiffness", ks.tolist(), f"one harmonic list per mesh ({n})")
        for i, kind in enumerate(elements):
            if kind == SHAFT and np.any(ks[i] != 0):
                raise ConfigError(f"model.mesh{i + 1}_stiffness", ks[i].tolist(),
                                  f"no harmonics for the shaft element {i + 1} (kappa = 1)")
        if np.any(np.diag(W) <= 0):
            raise ConfigError("model.stiffness", W.tolist(), "diagonal entries omega_ii^2 > 0")
        if np.any(np.linalg.eigvals(W).real <= 0):
            raise ConfigError("model.stiffness", W.tolist(), "a matrix with positive eigenvalues (a stable linear train)")
        ratio = as_fraction("model.mesh_ratio", self.mesh_ratio)
        try:
            phase = float(self.mesh_phase)
        except (TypeError, ValueError):
            raise ConfigError("model.mesh_phase", self.mesh_phase, "a number (radians)") from None
        if not np.isfinite(phase):
            raise ConfigError("model.mesh_phase", phase, "a finite number (radians)")
        ratios = _checked_ratios(self.mesh_ratios, n, elements, ratio)
        phases = _checked_phases(self.mesh_phases, n, elements, phase)
        if n >= 2:
            # mesh_ratio / mesh_phase are the second coordinate's (the paper's n and Gamma).
            if self.mesh_ratios is not None and ratio not in (1, ratios[1]):
                raise ConfigError("model.mesh_ratio", str(ratio), f"mesh_ratios[1] = {ratios[1]} (or left out)")
            if self.mesh_phases is not None and phase not in (0.0, phases[1]):
                raise ConfigError("model.mesh_phase", phase, f"mesh_phases[1] = {phases[1]!r} (or left out)")
            ratio, phase = ratios[1], phases[1]
        for name, val in (("stiffness", W), ("damping", C), ("force", f), ("backlash", b),
                          ("mesh_stiffness", ks), ("force_harmonics", fh), ("mesh_ratio", ratio),
                          ("mesh_phase", phase), ("mesh_ratios", ratios), ("mesh_phases", phases),
                          ("elements", elements)):
            val = val.copy() if isinstance(val, np.ndarray) else val
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, name, val)
        for i in range(n):
            kmin = self.min_mesh_stiffness(i)
            if kmin <= 0:
                raise ConfigError(f"model.mesh{i + 1}_stiffness", ks[i].tolist(),
                                  f"harmonics that keep kappa_{i + 1}(t) > 0 (its minimum is {kmin:.4g})")

    # --- derived quantities -------------------------------------------------------------------
    @property
    def n_mesh(self) -> int:
        """Number of coordinates L (meshes and shaft elements)."""
        return self.stiffness.shape[0]

    @property
    def meshes(self) -> tuple:
        """Indices (0-based) of the mesh elements."""
        return tuple(i for i, k in enumerate(self.elements) if k == MESH)

    @property
    def n_meshes(self) -> int:
        """Number of mesh elements (coordinates with a clearance)."""
        return len(self.meshes)

    @property
    def common_denominator(self) -> int:
        """q = lcm of the denominators of mesh_ratios: Lambda / q is the common fundamental."""
        return math.lcm(*(r.denominator for r in self.mesh_ratios))

    def mesh_orders(self, period_multiple: int = 1) -> dict:
        """{coordinate: order} of each mesh's first harmonic on the HB basis Lambda / (q m).

        Mesh l runs at n_l Lambda, i.e. harmonic q m n_l of the common fundamental; R must reach it
        to carry that mesh's excitation at all, and three times it for the paper's rms at mesh orders.
        """
        q = self.common_denominator * int(period_multiple)
        return {l: int(self.mesh_ratios[l] * q) for l in self.meshes}

    def rms_grid(self) -> tuple | None:
        """Where p{l}_rms looks, per coordinate, as (spacing, unit) in orders of Lambda / q.

        p_l sums the bins spacing, 2 spacing, ... up to n_harmonics * unit * m of the period-m
        basis Lambda / (q m): a mesh has spacing = unit = n_l q (its own harmonics and, on a
        period-m motion, their 1/m subharmonics); a shaft twist, which every mesh excites, has
        spacing 1 and unit q (every bin up to n_harmonics harmonics of mesh 1). None when that
        is the paper's rule for every coordinate (q = 1 and every n_l = 1).
        """
        q = self.common_denominator
        grid = tuple((int(r * q),) * 2 if kind == MESH else (1, q)
                     for r, kind in zip(self.mesh_ratios, self.elements))
        return None if all(g == (1, 1) for g in grid) else grid

    @property
    def is_general(self) -> bool:
        """True beyond the paper's form (more than two coordinates, or a shaft element)."""
        return self.n_mesh > 2 or SHAFT in self.elements

    @property
    def n_stiffness_harmonics(self) -> int:
        return self.mesh_stiffness.shape[1]

    @property
    def n_force_harmonics(self) -> int:
        return self.force_harmonics.shape[1]

    def min_mesh_stiffness(self, mesh: int, samples: int = 4096) -> float:
        th = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
        h = np.arange(1, self.n_stiffness_harmonics + 1)[:, None]
        k = 1 + self.mesh_stiffness[mesh, :, 0] @ np.cos(h * th) + self.mesh_stiffness[mesh, :, 1] @ np.sin(h * th)
        return float(np.min(k))

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the linear time-invariant train (kappa = 1, contact)."""
        return np.sort(np.sqrt(np.linalg.eigvals(self.stiffness).real))

    def static_mesh_force(self) -> np.ndarray:
        """Mean elastic deflection g at rest: W g = f (teeth in contact)."""
        return np.linalg.solve(self.stiffness, self.force)

    def static_deflection(self) -> np.ndarray:
        """Static relative mesh displacement p = g + sign(g) b (loaded flank in contact)."""
        g = self.static_mesh_force()
        return g + np.sign(g) * self.backlash

    def general_form(self) -> dict:
        """The matrices of ``y'' + C y' + K y + B (kappa(t) * g(S y; b)) = f(t)`` as solved.

        y are the L coordinates; S (L_m x L) picks the mesh deflections, B = W[:, meshes] and
        K holds W's shaft columns in the shaft coordinates (zero for a rigid-shaft train, where
        S = I and B = W: the paper's Eq. 6). Plain lists, for ``gearhbm info --json``.
        """
        m = list(self.meshes)
        shafts = [i for i in range(self.n_mesh) if i not in m]
        K = np.zeros_like(self.stiffness)
        K[:, shafts] = self.stiffness[:, shafts]
        S = np.eye(self.n_mesh)[m]
        return {"C": self.damping.tolist(), "K": K.tolist(), "B": self.stiffness[:, m].tolist(),
                "S": S.tolist(), "b": self.backlash[m].tolist(), "f": self.force.tolist(),
                "force_harmonics": self.force_harmonics.tolist(),
                "mesh_ratios": [str(self.mesh_ratios[i]) for i in m],
                "mesh_phases": [self.mesh_phases[i] for i in m],
                "mesh_stiffness": self.mesh_stiffness[m].tolist(),
                "elements": list(self.elements), "common_denominator": self.common_denominator}

    def replace(self, **changes) -> "ModelParams":
        """A copy with some fields changed.

        ``mesh_ratio`` / ``mesh_phase`` are entry 2 of ``mesh_ratios`` / ``mesh_phases``:
        changing the scalar changes that entry (for two coordinates the lists are re-derived),
        changing the list re-derives the scalar. A change in the number of coordinates
        re-derives the per-coordinate fields not given.
        """
        resized = "stiffness" in changes and np.shape(changes["stiffness"])[:1] != (self.n_mesh,)
        for one, per in (("mesh_ratio", "mesh_ratios"), ("mesh_phase", "mesh_phases")):
            if one in changes and per not in changes:
                if self.n_mesh >= 3 and not resized:     # the second coordinate's entry
                    changes[per] = list(getattr(self, per))
                    changes[per][1] = changes[one]
                else:
                    changes[per] = None
            elif per in changes and one not in changes:
                changes[one] = Fraction(1) if one == "mesh_ratio" else 0.0
        if resized:
            for per in ("mesh_ratios", "mesh_phases", "elements"):
                changes.setdefault(per, None)
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict:
        """Plain-dict description used by `gearhbm info` and the manifest.

        The per-coordinate ratios, phases and element kinds appear only for models beyond the
        paper's form (``is_general``), so older models describe themselves as before.
        """
        general = {}
        if self.is_general:
            general = {"mesh_ratios": [str(r) for r in self.mesh_ratios],
                       "mesh_phases": list(self.mesh_phases), "elements": list(self.elements),
                       "n_meshes": self.n_meshes, "common_denominator": self.common_denominator}
        return {
            "n_mesh": self.n_mesh,
            "stiffness_W": self.stiffness.tolist(),
            "damping_C": self.damping.tolist(),
            "force": self.force.tolist(),
            "backlash": self.backlash.tolist(),
            "mesh_stiffness": self.mesh_stiffness.tolist(),
            "force_harmonics": self.force_harmonics.tolist(),
            "mesh_ratio": str(self.mesh_ratio),
            "mesh_phase": self.mesh_phase,
            **general,
            "natural_frequencies": self.natural_frequencies().tolist(),
            "static_mesh_force_g": self.static_mesh_force().tolist(),
            "static_deflection_p": self.static_deflection().tolist(),
            "label": self.label,
            **({"meta": self.meta} if self.meta else {}),
        }
