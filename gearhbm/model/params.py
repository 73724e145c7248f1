"""Dimensionless model parameters (Eq. 6 of Al-shyyab & Kahraman 2005) and their validation.

The model, for L meshes (L = 1 or 2) and relative mesh displacements p (in units of b_c):

    p'' + C p' + W diag(kappa(t)) g(p; b) = f(t)

    kappa_1(t) = 1 + sum_h [a_h cos(h Lambda t) + b_h sin(h Lambda t)]
    kappa_2(t) = 1 + sum_h [a_h cos(h (n Lambda t + Gamma)) + b_h sin(h (n Lambda t + Gamma))]
    f_l(t)     = f_l + sum_j [c_j cos(j Lambda t) + s_j sin(j Lambda t)]

W holds omega_ij^2, C holds 2 zeta_ij omega_ij, g is the dead zone of half-width b. The mesh phase
Gamma shifts mesh 2 by Gamma radians of its own mesh cycle, so harmonic h sees h*Gamma.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from gearhbm.errors import ConfigError


def _matrix(name, value, n=None):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "a square matrix of numbers") from None
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] not in (1, 2):
        raise ConfigError(name, value, "a 1x1 or 2x2 matrix (one row per mesh)")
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


@dataclass(frozen=True)
class ModelParams:
    """Dimensionless gear-train model (Eq. 6), every coefficient explicit.

    Attributes
    ----------
    stiffness : (L, L) W_ij = omega_ij^2 (row i: equation of mesh i, column j: force of mesh j).
    damping : (L, L) C_ij = 2 zeta_ij omega_ij.
    force : (L,) mean force f_l (the static-torque term of Eq. 6c).
    backlash : (L,) half backlash b_l (> 0, in units of b_c).
    mesh_stiffness : (L, K, 2) [cos, sin] amplitude of harmonic h of kappa_l.
    force_harmonics : (L, J, 2) [cos, sin] amplitude of harmonic j (of Lambda) of f_l.
    mesh_ratio : n = Z2/Z3 as a Fraction (only meaningful with 2 meshes).
    mesh_phase : Gamma, radians of mesh-2 cycle.
    label : free text shown in reports.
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

    def __post_init__(self):
        W = _matrix("model.stiffness", self.stiffness)
        n = W.shape[0]
        C = _matrix("model.damping", self.damping, n)
        f = checked_vector("model.force", self.force, n)
        b = checked_vector("model.backlash", self.backlash, n, positive=True)
        ks = _harmonic_blocks("mesh_stiffness", "mesh{}_stiffness", self.mesh_stiffness, n)
        fh = _harmonic_blocks("force_harmonics", "force{}_harmonics", self.force_harmonics, n)
        if ks.shape[0] != n or fh.shape[0] != n:
            raise ConfigError("model.mesh_stiffness", ks.tolist(), f"one harmonic list per mesh ({n})")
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
        for name, val in (("stiffness", W), ("damping", C), ("force", f), ("backlash", b),
                          ("mesh_stiffness", ks), ("force_harmonics", fh), ("mesh_ratio", ratio),
                          ("mesh_phase", phase)):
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
        return self.stiffness.shape[0]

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

    def replace(self, **changes) -> "ModelParams":
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict:
        """Plain-dict description used by `gearhbm info` and the manifest."""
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
            "natural_frequencies": self.natural_frequencies().tolist(),
            "static_mesh_force_g": self.static_mesh_force().tolist(),
            "static_deflection_p": self.static_deflection().tolist(),
            "label": self.label,
            **({"meta": self.meta} if self.meta else {}),
        }
