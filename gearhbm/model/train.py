"""A gear train as a topology: shafts, the gears on them and the meshes between gears (SI units).

The train is described by what an engineer reads off a drawing; :meth:`GearTrain.to_model`
reduces it to the dimensionless model (``gearhbm.model.reduction``), with the mesh frequencies
from the tooth counts (``gearhbm.model.kinematics``).

* A **gear** has a tooth count Z, an inertia and a base radius, given directly or as a module m
  and a pressure angle alpha (r_b = Z m cos(alpha) / 2).
* A **shaft** holds gears, listed in axial order. It is rigid unless it has a torsional
  ``stiffness`` [N m/rad] (and ``damping`` [N m s/rad]) between two consecutive gears of its
  list (``between``; by default its only two gears): the shaft is then two rigid bodies joined
  by that spring.
* A **mesh** joins two gears of different rigid bodies: mean stiffness [N/m], stiffness harmonics
  (``[[cos, sin], ...]`` of the mean-normalized kappa(t), or a ``contact_ratio``), damping
  (a ratio zeta, c = 2 zeta sqrt(k m_pair) with the isolated pair's mass m_pair = I_a I_b /
  (r_a^2 I_b + r_b^2 I_a) as in the paper, or a coefficient [N s/m]), half backlash [m], phase
  [rad of its own mesh cycle] and ``kind`` (``"external"`` or ``"internal"``).
* The **input** torque acts on ``input_gear``; the **output** torques on ``output_gears`` follow
  from the static balance of the rigid train, split by ``output_shares`` of the input power.

The train must be a tree (elements = bodies - 1, connected). Every refusal is an
:class:`~gearhbm.errors.ArgumentError` naming the field (``train.meshes[2].gears``).

A single pair, reduced to the dimensionless model::

    from gearhbm.model.train import Gear, GearTrain, Mesh, Shaft

    pair = GearTrain(
        gears=(Gear("pinion", 24, 6.2e-4, module=3e-3), Gear("wheel", 72, 0.05, module=3e-3)),
        shafts=(Shaft("input", ("pinion",)), Shaft("output", ("wheel",))),
        meshes=(Mesh(("pinion", "wheel"), 3e8, 30e-6, contact_ratio=1.65, damping_ratio=0.05),),
        input_gear="pinion", input_torque=100.0, output_gears=("wheel",), characteristic_length=30e-6)
    params = pair.to_model()          # ModelParams; params.meta["scales"] holds the SI scales
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.model import kinematics, reduction
from gearhbm.model.stiffness import contact_ratio_harmonics
from gearhbm.model.topology import Topology, build_topology

MESH_KINDS = ("external", "internal")
RADIUS_TOLERANCE = 1e-3          # relative mismatch allowed between r_a / r_b and Z_a / Z_b


@dataclass(frozen=True)
class Gear:
    """One gear: ``teeth`` Z, ``inertia`` [kg m^2], and ``base_radius`` [m] or ``module`` [m]
    with ``pressure_angle`` [deg]."""

    name: str
    teeth: int
    inertia: float
    base_radius: float | None = None
    module: float | None = None
    pressure_angle: float = 20.0

    @property
    def radius(self) -> float:
        """Base radius r_b [m] (from the module when no base radius is given)."""
        if self.base_radius is not None:
            return float(self.base_radius)
        return self.teeth * self.module * math.cos(math.radians(self.pressure_angle)) / 2.0


@dataclass(frozen=True)
class Shaft:
    """Gears on one shaft (axial order); optional torsional ``stiffness`` [N m/rad] and
    ``damping`` [N m s/rad] of the segment ``between`` two consecutive gears of the list."""

    name: str
    gears: tuple
    stiffness: float | None = None
    damping: float = 0.0
    between: tuple | None = None

    def __post_init__(self):
        _as_tuple(self, "gears", "between")

    def segment(self) -> tuple | None:
        """(gear a, gear b) of the flexible segment, or None for a rigid shaft."""
        if self.stiffness is None:
            return None
        return tuple(self.between) if self.between is not None else tuple(self.gears[:2])


@dataclass(frozen=True)
class Mesh:
    """A mesh between gears ``gears = (a, b)``; see the module docstring for the fields."""

    gears: tuple
    stiffness: float
    backlash: float
    stiffness_harmonics: tuple | list | None = None
    contact_ratio: float | None = None
    harmonics: int = 1
    single_pair_ratio: float = 0.5
    damping_ratio: float | None = None
    damping: float | None = None
    phase: float = 0.0
    kind: str = "external"

    def __post_init__(self):
        _as_tuple(self, "gears")
        h = self.stiffness_harmonics
        if isinstance(h, (list, tuple)) and all(isinstance(x, (list, tuple)) for x in h):
            object.__setattr__(self, "stiffness_harmonics", tuple(tuple(x) for x in h))

    def kappa_harmonics(self, field: str = "mesh") -> list:
        """[[cos, sin], ...] of kappa(t): the given harmonics, or those of the contact ratio."""
        if self.contact_ratio is not None:
            return contact_ratio_harmonics(self.contact_ratio, self.harmonics, self.single_pair_ratio, field=field)
        return [list(map(float, h)) for h in (self.stiffness_harmonics or [])]


@dataclass(frozen=True)
class GearTrain:
    """A gear train: gears, shafts, meshes, the input torque and the characteristic length.

    Parameters
    ----------
    gears, shafts, meshes : tuples of :class:`Gear`, :class:`Shaft`, :class:`Mesh`
        Mesh 1 (the first) sets the scales: omega_c and Lambda = mesh-1 frequency / omega_c.
    input_gear : str
        The gear the input torque acts on.
    input_torque : float
        T_in [N m], positive in the global sense of rotation.
    output_gears : tuple of str
        Gears the load torques act on (static balance).
    characteristic_length : float
        b_c [m]; deflections are in units of b_c.
    output_shares : tuple of float, optional
        Fraction of the input power taken off at each output gear (default: equal shares).
    label : str
        Free text shown in reports.
    """

    gears: tuple
    shafts: tuple
    meshes: tuple
    input_gear: str
    input_torque: float
    output_gears: tuple
    characteristic_length: float
    output_shares: tuple | None = None
    label: str = ""

    def __post_init__(self):
        for name in ("gears", "shafts", "meshes", "output_gears"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, (list, tuple)):
                raise ArgumentError(f"train.{name}", value, "a list")
            object.__setattr__(self, name, tuple(value))
        if self.output_shares is not None:
            if isinstance(self.output_shares, str) or not isinstance(self.output_shares, (list, tuple)):
                raise ArgumentError("train.output_shares", self.output_shares, "a list of fractions, one per output gear")
            object.__setattr__(self, "output_shares", tuple(self.output_shares))
        self._check_gears()
        self._check_shafts()
        self._check_meshes()
        self._check_loads()
        build_topology(self)            # a tree of rigid bodies, or the field that breaks it

    # --- checks -----------------------------------------------------------------------------
    def _check_gears(self):
        if not self.gears:
            raise ArgumentError("train.gears", [], "at least two gears")
        seen = set()
        for i, g in enumerate(self.gears):
            f = f"train.gears[{i}]"
            if not isinstance(g, Gear):
                raise ArgumentError(f, g, "a Gear")
            _name(f"{f}.name", g.name, seen)
            if not _is_int(g.teeth) or g.teeth <= 0:
                raise ArgumentError(f"{f}.teeth", g.teeth, "a whole number of teeth > 0")
            _positive(f"{f}.inertia", g.inertia)
            if (g.base_radius is None) == (g.module is None):
                raise ArgumentError(f"{f}.base_radius", g.base_radius,
                                    "exactly one of base_radius [m] or module [m] (with pressure_angle)")
            if g.base_radius is not None:
                _positive(f"{f}.base_radius", g.base_radius)
            else:
                _positive(f"{f}.module", g.module)
                if not (_finite(g.pressure_angle) and 0 <= g.pressure_angle < 90):
                    raise ArgumentError(f"{f}.pressure_angle", g.pressure_angle, "an angle in [0, 90) degrees")

    def _check_shafts(self):
        gear_names = {g.name for g in self.gears}
        seen, placed = set(), {}
        for i, s in enumerate(self.shafts):
            f = f"train.shafts[{i}]"
            if not isinstance(s, Shaft):
                raise ArgumentError(f, s, "a Shaft")
            _name(f"{f}.name", s.name, seen)
            if isinstance(s.gears, str) or not isinstance(s.gears, (list, tuple)) or not s.gears:
                raise ArgumentError(f"{f}.gears", s.gears, "a list of one or more gear names")
            for g in s.gears:
                if not isinstance(g, str) or g not in gear_names:
                    raise ArgumentError(f"{f}.gears", g, f"names of gears of train.gears ({', '.join(sorted(gear_names))})")
                if g in placed:
                    raise ArgumentError(f"{f}.gears", g, f"a gear on one shaft only (it is on {placed[g]!r} too)")
                placed[g] = s.name
            if s.stiffness is None:
                if s.between is not None or s.damping:
                    raise ArgumentError(f"{f}.stiffness", None, "a torsional stiffness [N m/rad] when between or "
                                        "damping is given")
                continue
            _positive(f"{f}.stiffness", s.stiffness)
            if s.between is not None and (not isinstance(s.between, (list, tuple))
                                          or not all(isinstance(g, str) for g in s.between)):
                raise ArgumentError(f"{f}.between", s.between, "two consecutive gears of the shaft's gear list")
            if not (_finite(s.damping) and s.damping >= 0):
                raise ArgumentError(f"{f}.damping", s.damping, "a torsional damping >= 0 [N m s/rad]")
            if s.between is None and len(s.gears) != 2:
                raise ArgumentError(f"{f}.between", None, "the two consecutive gears the flexible segment joins "
                                    "(needed when the shaft holds more than two gears)")
            seg = s.segment()
            pairs = list(zip(s.gears[:-1], s.gears[1:]))
            if not isinstance(seg, tuple) or len(seg) != 2 or (tuple(seg) not in pairs and tuple(seg[::-1]) not in pairs):
                raise ArgumentError(f"{f}.between", list(seg), "two consecutive gears of the shaft's gear list")
        for i, g in enumerate(self.gears):
            if g.name not in placed:
                raise ArgumentError(f"train.gears[{i}]", g.name, "a gear on a shaft (listed in a train.shafts gears list)")

    def _check_meshes(self):
        gears = {g.name: g for g in self.gears}
        if not self.meshes:
            raise ArgumentError("train.meshes", [], "at least one mesh")
        pairs = set()
        for i, m in enumerate(self.meshes):
            f = f"train.meshes[{i}]"
            if not isinstance(m, Mesh):
                raise ArgumentError(f, m, "a Mesh")
            if isinstance(m.gears, str) or not isinstance(m.gears, (list, tuple)) or len(m.gears) != 2 \
                    or any(not isinstance(g, str) or g not in gears for g in m.gears) or m.gears[0] == m.gears[1]:
                raise ArgumentError(f"{f}.gears", m.gears, f"two different gears of train.gears ({', '.join(gears)})")
            key = frozenset(m.gears)
            if key in pairs:
                raise ArgumentError(f"{f}.gears", list(m.gears), "a pair of gears meshed once")
            pairs.add(key)
            ga, gb = gears[m.gears[0]], gears[m.gears[1]]
            if abs((ga.radius / gb.radius) / (ga.teeth / gb.teeth) - 1.0) > RADIUS_TOLERANCE:
                raise ArgumentError(f"{f}.gears", list(m.gears), f"base radii in the ratio of the tooth counts "
                                    f"(r_a/r_b = {ga.radius / gb.radius:.6g}, Z_a/Z_b = {ga.teeth / gb.teeth:.6g})")
            _positive(f"{f}.stiffness", m.stiffness)
            _positive(f"{f}.backlash", m.backlash)
            if m.kind not in MESH_KINDS:
                raise ArgumentError(f"{f}.kind", m.kind, f"one of {', '.join(MESH_KINDS)}")
            if not _finite(m.phase):
                raise ArgumentError(f"{f}.phase", m.phase, "a finite number (radians of the mesh cycle)")
            if i == 0 and m.phase != 0:
                raise ArgumentError(f"{f}.phase", m.phase, "0 (mesh 1 sets the time origin; give the other "
                                    "meshes' phases relative to it)")
            if (m.damping is None) == (m.damping_ratio is None):
                raise ArgumentError(f"{f}.damping_ratio", m.damping_ratio,
                                    "exactly one of damping_ratio or damping [N s/m]")
            value, name = (m.damping, "damping") if m.damping is not None else (m.damping_ratio, "damping_ratio")
            if not (_finite(value) and value >= 0):
                raise ArgumentError(f"{f}.{name}", value, "a number >= 0")
            if m.stiffness_harmonics is not None and not isinstance(m.stiffness_harmonics, (list, tuple)):
                raise ArgumentError(f"{f}.stiffness_harmonics", m.stiffness_harmonics, "a list of [cos, sin] pairs")
            if m.contact_ratio is not None and m.stiffness_harmonics:
                raise ArgumentError(f"{f}.contact_ratio", m.contact_ratio,
                                    "absent when stiffness_harmonics are given (one or the other)")
            try:
                ks = np.array(m.kappa_harmonics(f), dtype=float).reshape(-1, 2)
            except ArgumentError:
                raise
            except (TypeError, ValueError):
                raise ArgumentError(f"{f}.stiffness_harmonics", m.stiffness_harmonics,
                                    "a list of [cos, sin] pairs") from None
            if not np.all(np.isfinite(ks)):
                raise ArgumentError(f"{f}.stiffness_harmonics", m.stiffness_harmonics, "finite numbers")

    def _check_loads(self):
        names = {g.name for g in self.gears}
        if not isinstance(self.input_gear, str) or self.input_gear not in names:
            raise ArgumentError("train.input_gear", self.input_gear, "the name of a gear of train.gears")
        if not (_finite(self.input_torque) and self.input_torque != 0):
            raise ArgumentError("train.input_torque", self.input_torque, "a nonzero torque [N m]")
        if not self.output_gears:
            raise ArgumentError("train.output_gears", [], "at least one gear the load acts on")
        for g in self.output_gears:
            if not isinstance(g, str) or g not in names or g == self.input_gear:
                raise ArgumentError("train.output_gears", g, "names of gears of train.gears other than the input gear")
        if len(set(self.output_gears)) != len(self.output_gears):
            raise ArgumentError("train.output_gears", list(self.output_gears), "different gears")
        if self.output_shares is not None:
            s = self.output_shares
            if len(s) != len(self.output_gears) or not all(_finite(x) and x > 0 for x in s) \
                    or abs(sum(s) - 1.0) > 1e-9:
                raise ArgumentError("train.output_shares", list(s), f"{len(self.output_gears)} fractions > 0 of the "
                                    "input power that sum to 1 (one per output gear)")
        _positive("train.characteristic_length", self.characteristic_length)
        if not isinstance(self.label, str):
            raise ArgumentError("train.label", self.label, "a string")

    # --- plain data (study files, presets) -------------------------------------------------------
    def to_dict(self) -> dict:
        """The train as plain data (the keys of a study file's ``[train]``; None values left out)."""
        def plain(obj):
            out = {}
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if value is None or (f.name == "label" and not value):
                    continue
                out[f.name] = _plain(value)
            return out
        d = plain(self)
        for name in ("gears", "shafts", "meshes"):
            d[name] = [plain(x) for x in getattr(self, name)]
        return d

    @classmethod
    def from_dict(cls, d: dict, prefix: str = "train") -> "GearTrain":
        """The train of plain data as :meth:`to_dict` gives it (ArgumentError names a bad key)."""
        if not isinstance(d, dict):
            raise ArgumentError(prefix, d, "a table")
        parts = {"gears": Gear, "shafts": Shaft, "meshes": Mesh}
        top = _known(prefix, d, [f.name for f in dataclasses.fields(cls)])
        for name, kind in parts.items():
            items = d.get(name)
            if not isinstance(items, list):
                raise ArgumentError(f"{prefix}.{name}", items, f"a list of tables ([[{prefix}.{name}]])")
            fields = [f.name for f in dataclasses.fields(kind)]
            built = []
            for i, item in enumerate(items):
                where = f"{prefix}.{name}[{i}]"
                if not isinstance(item, dict):
                    raise ArgumentError(where, item, "a table")
                values = _known(where, item, fields)
                required = [f.name for f in dataclasses.fields(kind) if f.default is dataclasses.MISSING]
                for r in required:
                    if r not in values:
                        raise ArgumentError(f"{where}.{r}", None, "a value")
                for key in ("gears", "between"):
                    if isinstance(values.get(key), list):
                        values[key] = tuple(values[key])
                built.append(kind(**values))
            top[name] = tuple(built)
        for r in ("input_gear", "input_torque", "output_gears", "characteristic_length"):
            if r not in top:
                raise ArgumentError(f"{prefix}.{r}", None, "a value")
        return cls(**top)

    # --- derived ------------------------------------------------------------------------------
    def gear(self, name: str) -> Gear:
        """The gear called `name`."""
        return next(g for g in self.gears if g.name == name)

    def topology(self) -> Topology:
        """Rigid bodies and elastic elements (meshes, then flexible shaft segments)."""
        return build_topology(self)

    def mesh_ratios(self) -> tuple:
        """n_l = mesh-l frequency / mesh-1 frequency, exact Fractions from the tooth counts.

        With gears 2 and 3 of the paper's train on one shaft this is n_2 = Z3/Z2 (mesh 2 turns
        Z3 teeth per revolution of that shaft, mesh 1 Z2), while the paper prints n = Z2/Z3.
        The topology derives Z3/Z2 (what the solver's kappa_2 at n Lambda t needs); the paper
        preset (``al-shyyab-kahraman-2005``) keeps its ``mesh_ratio`` field as the paper defines
        it, which is the same number for its Z2 = Z3.
        """
        return kinematics.mesh_ratios(self, self.topology())

    def pair_masses(self) -> np.ndarray:
        """Equivalent mass of each mesh as an isolated pair, I_a I_b / (r_a^2 I_b + r_b^2 I_a) [kg]."""
        out = []
        for m in self.meshes:
            a, b = self.gear(m.gears[0]), self.gear(m.gears[1])
            out.append(a.inertia * b.inertia / (a.radius**2 * b.inertia + b.radius**2 * a.inertia))
        return np.array(out)

    def mesh_damping(self) -> np.ndarray:
        """c_l [N s/m] of every mesh (from its damping ratio where that is given)."""
        m_pair = self.pair_masses()
        return np.array([m.damping if m.damping is not None else 2 * m.damping_ratio * math.sqrt(m.stiffness * mp)
                         for m, mp in zip(self.meshes, m_pair)], dtype=float)

    def reduce(self, omega_c: float | None = None) -> "reduction.Reduction":
        """The element matrices of the reduction (dimensional), see ``gearhbm.model.reduction``."""
        return reduction.reduce(self, omega_c)

    def to_model(self, convention: str = "physical", omega_c: float | None = None):
        """The dimensionless :class:`~gearhbm.model.params.ModelParams` of this train.

        Parameters
        ----------
        convention : str
            Only ``"physical"`` (every mesh coordinate signed so that its static force is > 0).
        omega_c : float, optional
            Characteristic frequency [rad/s]; default sqrt(k_1 (A M^-1 A^T)_11) of mesh 1.
        """
        if convention != "physical":
            raise ArgumentError("train.convention", convention, '"physical" (the only convention of a topology)')
        return reduction.model_params(self, self.reduce(omega_c))


# --- small checks -------------------------------------------------------------------------------
def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


def _positive(field: str, v) -> None:
    if not (_finite(v) and v > 0):
        raise ArgumentError(field, v, "a number > 0")


def _as_tuple(obj, *names) -> None:
    """Lists given for sequence fields stored as tuples (so equal parts compare equal)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, list):
            object.__setattr__(obj, name, tuple(value))


def _plain(value):
    if isinstance(value, (tuple, list)):
        return [_plain(x) for x in value]
    if isinstance(value, np.floating):
        return float(value)
    return value


def _known(where: str, d: dict, fields) -> dict:
    for key in d:
        if key not in fields:
            raise ArgumentError(f"{where}.{key}", d[key], f"a key of {where}: {', '.join(fields)}")
    return dict(d)


def _name(field: str, v, seen: set) -> None:
    if not isinstance(v, str) or not v:
        raise ArgumentError(field, v, "a non-empty name")
    if v in seen:
        raise ArgumentError(field, v, "a name used once")
    seen.add(v)
