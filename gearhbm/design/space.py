"""Design variables: how a few design numbers d set entries of the flat parameter vector P.

A design variable is either

* a model parameter (any name or alias of :class:`~gearhbm.model.ParameterLayout`: ``phase``,
  ``C11``, ``b``, ``kappa``, ``k2_c1``, ``damping_scale``, ...), entering P linearly through
  ``layout.path``; or
* the contact ratio ``contact_ratio1`` / ``contact_ratio2`` of a mesh, which sets every stiffness
  harmonic of that mesh through the rectangular-wave mesh stiffness
  (:func:`gearhbm.model.stiffness.contact_ratio_harmonics`, single-pair ratio 1/2).

``P(d, Lambda)`` is written with operations that work on NumPy floats and CasADi MX alike, so the
NLP differentiates through it exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gearhbm.errors import ConfigError
from gearhbm.model.stiffness import contact_ratio_harmonics

CONTACT_RATIO = ("contact_ratio1", "contact_ratio2")


def _wave(contact_ratio, harmonics: int) -> list:
    """a_1..a_K of the rectangular-wave stiffness (floats or CasADi expressions)."""
    return [a for a, _ in contact_ratio_harmonics(contact_ratio, harmonics)]


def stiffness_harmonics(contact_ratio: float, harmonics: int) -> np.ndarray:
    """(K, 2) [cos, sin] pairs of the rectangular wave (a ModelParams mesh_stiffness entry)."""
    _check_contact_ratio("contact_ratio", contact_ratio)
    return np.array(contact_ratio_harmonics(float(contact_ratio), harmonics), dtype=float)


def _check_contact_ratio(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 1.0 < float(v) < 2.0:
        raise ConfigError(name, v, "a contact ratio in (1, 2) (rectangular-wave stiffness, one or two pairs)")


@dataclass(frozen=True)
class DesignVariable:
    name: str
    lower: float
    upper: float
    initial: float

    @property
    def is_contact_ratio(self) -> bool:
        return self.name in CONTACT_RATIO


class DesignSpace:
    """Maps design vectors d to parameter vectors P(d, Lambda) of one model."""

    def __init__(self, layout, P0: np.ndarray, variables: list[DesignVariable]):
        self.layout, self.variables = layout, list(variables)
        self.n = len(self.variables)
        L, K = layout.shape.n_mesh, layout.shape.n_stiffness_harmonics
        base = np.array(P0, dtype=float)
        self._linear = []                 # (design index, direction vector)
        self._contact = []                # (design index, [(cos index, h), ...])
        for i, v in enumerate(self.variables):
            if v.is_contact_ratio:
                mesh = CONTACT_RATIO.index(v.name)
                if mesh >= L or K == 0:
                    raise ConfigError(f"design.{v.name}", v.name,
                                      f"a mesh of the model ({L} mesh(es)) with stiffness harmonics (K = {K})")
                entries = []
                for h in range(1, K + 1):
                    base[layout.index[f"k{mesh + 1}_c{h}"]] = 0.0
                    base[layout.index[f"k{mesh + 1}_s{h}"]] = 0.0
                    entries.append((layout.index[f"k{mesh + 1}_c{h}"], h))
                self._contact.append((i, entries))
            else:
                try:
                    b, d = layout.path(v.name, base)
                except ConfigError as err:
                    raise ConfigError(f"design.{v.name}", v.name, err.valid) from None
                base = b
                self._linear.append((i, d))
        base_l, self._dir_lambda = layout.path("Lambda", base)
        self.base = base_l

    def P(self, d, Lambda):
        """P(d, Lambda): NumPy array for numeric d, CasADi MX for symbolic d or Lambda."""
        sym = isinstance(d, (ca.MX, ca.SX)) or isinstance(Lambda, (ca.MX, ca.SX))
        P = ca.DM(self.base) if sym else self.base.copy()
        P = P + self._dir_lambda * Lambda if not sym else P + ca.DM(self._dir_lambda) * Lambda
        K = self.layout.shape.n_stiffness_harmonics
        for i, dvec in self._linear:
            P = P + (ca.DM(dvec) if sym else dvec) * d[i]
        for i, entries in self._contact:
            a = _wave(d[i], K)
            for (k, h) in entries:
                e = np.zeros(self.layout.size)
                e[k] = 1.0
                P = P + (ca.DM(e) if sym else e) * a[h - 1]
        return P

    def initial(self) -> np.ndarray:
        return np.array([v.initial for v in self.variables])

    def bounds(self):
        return np.array([v.lower for v in self.variables]), np.array([v.upper for v in self.variables])

    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    def params(self, d, template):
        """ModelParams of design d (for NI and reports); Lambda is not part of it."""
        return self.layout.unpack(self.P(np.asarray(d, dtype=float), 1.0), template)


def design_from_baseline(layout, P0, name: str) -> float:
    """Current value of design variable `name` in P0 (contact ratio from a_1 when possible)."""
    if name in CONTACT_RATIO:
        a1 = float(P0[layout.index[f"k{CONTACT_RATIO.index(name) + 1}_c1"]])
        # a_1(e) decreases monotonically on [1.5, 2): invert there.
        lo, hi = 1.5, 1.999999
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _wave(mid, 1)[0] > a1 else (lo, mid)
        return 0.5 * (lo + hi)
    return layout.value(name, P0)
