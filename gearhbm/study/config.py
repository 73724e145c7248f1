"""Study files: the ``study.toml`` schema, its validation and the model it describes.

A study file is read with :mod:`tomllib` into frozen dataclasses, one per section. Every problem
(an unknown key, a value of the wrong type, a value out of range, a model that is not physical)
raises a :class:`~gearhbm.errors.ConfigError` naming the dotted field (``hbm.time_points``) and
the valid range, before anything is computed or written. The schema is documented key by key in
``docs/study_file.md``.

Defaults are filled in at load time, so :meth:`StudyConfig.to_dict` is the *normalized* study:
two files that describe the same computation give the same dict (and the same hash in the
manifest), and ``StudyConfig.from_dict(cfg.to_dict()) == cfg``.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearhbm.model import parameter_sets
from gearhbm.validation import is_number as _is_number
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model.gears import CONVENTIONS, GearData
from gearhbm.model.params import ModelParams, as_fraction

STUDY_FILE = "study.toml"

SECTIONS = ("study", "model", "gears", "hbm", "continuation", "stability", "ni", "figures", "cases", "grid",
            "bifurcation", "verification", "subharmonics", "maps")
STUDY_KINDS = ("single", "cases", "bifurcation")
# Sections a case may change (a deep patch of the base study); figures and [study] are shared.
CASE_SECTIONS = ("model", "gears", "hbm", "continuation", "stability", "ni")

# Keys of an explicit dimensionless model ([model] or [model.dimensionless]).
DIMENSIONLESS_KEYS = ("stiffness", "damping", "force", "backlash", "mesh1_stiffness",
                      "mesh2_stiffness", "mesh_ratio", "mesh_phase", "force1_harmonics",
                      "force2_harmonics")
GEAR_KEYS = tuple(f.name for f in dataclasses.fields(GearData))
FIGURE_KINDS = ("rms", "mean", "harmonics")
FIGURE_IDS = ("rms", "mean", "harmonics_p1", "harmonics_p2", "bifurcation")
FIGURE_FORMATS = ("png", "pdf", "svg")
SWEEPS = ("up", "down", "both")


# --- small validators: each names the field and the valid range ----------------------------------
def _suggest(key, known) -> str:
    best = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
    return f" (did you mean {best[0]!r}?)" if best else ""


def _check_keys(section: str, table: dict, known) -> None:
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{section}.{key}" if section else key, value,
                              f"a key of [{section}]: {', '.join(known)}{_suggest(key, known)}"
                              if section else f"a section {', '.join(known)}{_suggest(key, known)}")


def _number(name, v, *, gt=None, ge=None, lt=None, finite=True) -> float:
    if not _is_number(v):
        raise ConfigError(name, v, "a number" + _range_text(gt, ge, lt))
    v = float(v)
    if (finite and not math.isfinite(v)) or (gt is not None and not v > gt) or \
            (ge is not None and not v >= ge) or (lt is not None and not v < lt):
        raise ConfigError(name, v, "a finite number" + _range_text(gt, ge, lt))
    return v


def _range_text(gt, ge, lt) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    return (" " + " and ".join(parts)) if parts else ""


def _integer(name, v, *, ge=None, le=None) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or (ge is not None and v < ge) or \
            (le is not None and v > le):
        rng = " and ".join(x for x in (f">= {ge}" if ge is not None else "",
                                       f"<= {le}" if le is not None else "") if x)
        raise ConfigError(name, v, "an integer" + (f" {rng}" if rng else ""))
    return int(v)


def _string(name, v, choices=None) -> str:
    if not isinstance(v, str) or (choices is not None and v not in choices):
        valid = f"one of {', '.join(repr(c) for c in choices)}" if choices else "a string"
        extra = _suggest(v, choices) if choices and isinstance(v, str) else ""
        raise ConfigError(name, v, valid + extra)
    return v


def _boolean(name, v) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(name, v, "true or false")
    return v


def _table(name, v) -> dict:
    if not isinstance(v, dict):
        raise ConfigError(name, v, "a table ([section] or {key = value})")
    return v


def _numbers(name, v):
    """A number or a (nested) list of numbers, returned with every number as float.

    NumPy would quietly turn the string "1.0" into a number, so leaves are checked here.
    """
    if isinstance(v, list):
        return [_numbers(name, x) for x in v]
    if not _is_number(v):
        raise ConfigError(name, v, "numbers (or lists of numbers), not strings or booleans")
    if not math.isfinite(float(v)):
        raise ConfigError(name, v, "finite numbers")
    return float(v)


def _mesh_ratio(name, v):
    """n = Z2/Z3 as it may appear in TOML: an integer, a float, "3/2" or [Z2, Z3]."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str, list)):
        raise ConfigError(name, v, 'a positive rational number such as 2, 1.5, "3/2" or [Z2, Z3]')
    if isinstance(v, list) and not (len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                        for x in v)):
        raise ConfigError(name, v, "[Z2, Z3], two integer tooth numbers")
    fr = as_fraction(name, v)
    # Normalize to the plain form the fraction reads back from, so equal ratios hash equally.
    return int(fr) if fr.denominator == 1 else f"{fr.numerator}/{fr.denominator}"


def _rename(err: ConfigError, mapping: dict) -> ConfigError:
    """Re-issue an error from a lower layer under the study-file field the user wrote."""
    key = err.field.split(".")[-1]
    new = mapping.get(err.field) or mapping.get(key)
    if new is None:
        return err
    return ConfigError(new, err.value, err.valid)


def _clean(d: dict) -> dict:
    """Drop None entries (TOML has no null) so to_dict() output is valid TOML."""
    return {k: v for k, v in d.items() if v is not None}


# --- sections ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StudySection:
    """[study]: free text describing the study (not part of any computation hash)."""

    name: str = ""
    description: str = ""
    reference: str = ""
    kind: str = "single"      # "cases" with [[cases]] / [grid], "bifurcation" with [bifurcation]

    KEYS = ("name", "description", "reference", "kind")

    @classmethod
    def from_dict(cls, d: dict) -> "StudySection":
        _check_keys("study", d, cls.KEYS)
        out = {k: _string(f"study.{k}", d[k]) for k in cls.KEYS if k in d and k != "kind"}
        if "kind" in d:
            out["kind"] = _string("study.kind", d["kind"], STUDY_KINDS)
        return cls(**out)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ModelSection:
    """[model] (and [gears]): where the dimensionless coefficients come from.

    ``source`` is ``"explicit"`` (every coefficient given), ``"preset"`` (a named parameter set,
    with dimensional ``overrides``) or ``"gears"`` (a [gears] table of dimensional data). The
    last two convert with ``convention`` and ``omega_c`` and then apply ``dimensionless``.
    """

    source: str
    coefficients: dict = field(default_factory=dict)
    preset: str | None = None
    convention: str = "paper"
    omega_c: float | None = None
    overrides: dict = field(default_factory=dict)
    dimensionless: dict = field(default_factory=dict)
    gears: dict = field(default_factory=dict)
    label: str = ""
    set: dict = field(default_factory=dict)      # named parameters assigned last (kappa = 0.1)

    PRESET_KEYS = ("preset", "convention", "omega_c", "overrides", "dimensionless", "label", "set")
    GEARS_KEYS = ("convention", "omega_c", "dimensionless", "label", "set")

    @classmethod
    def from_dict(cls, model: dict, gears: dict | None) -> "ModelSection":
        model = dict(model)
        label = _string("model.label", model.pop("label")) if "label" in model else ""
        assigned = _set_values("model.set", model.pop("set")) if "set" in model else {}
        sec = cls._from_dict(model, gears, label)
        return dataclasses.replace(sec, set=assigned) if assigned else sec

    @classmethod
    def _from_dict(cls, model: dict, gears: dict | None, label: str) -> "ModelSection":
        if gears is not None:
            _table("gears", gears)
            cls._no_coefficients(model)
            _check_keys("model", model, tuple(k for k in cls.GEARS_KEYS if k not in ("label", "set")))
            return cls(source="gears", gears=_gear_values("gears", gears), label=label,
                       **cls._conversion(model))
        if "preset" in model:
            cls._no_coefficients(model)
            _check_keys("model", model, tuple(k for k in cls.PRESET_KEYS if k not in ("label", "set")))
            preset = _string("model.preset", model["preset"])
            try:
                parameter_sets.gear_data(preset)        # unknown names fail here, with a suggestion
            except ConfigError as err:
                raise _rename(err, {"preset": "model.preset"}) from None
            overrides = _gear_values("model.overrides",
                                     _table("model.overrides", model.get("overrides", {})))
            return cls(source="preset", preset=parameter_sets.canonical_name(preset), overrides=overrides,
                       label=label, **cls._conversion(model))
        for key in ("convention", "omega_c", "overrides", "dimensionless"):
            if key in model:
                raise ConfigError(f"model.{key}", model[key],
                                  'absent in an explicit model (it belongs with preset = "..." or [gears])')
        _check_keys("model", model, DIMENSIONLESS_KEYS)
        if not model:
            raise ConfigError("model", {}, 'the dimensionless coefficients (stiffness, damping, force, '
                              'backlash, ...), preset = "al-shyyab-kahraman-2005", or a [gears] table')
        for key in ("stiffness", "damping", "force", "backlash"):
            if key not in model:
                raise ConfigError(f"model.{key}", None, "a value: an explicit model needs stiffness, "
                                  "damping, force and backlash (or use preset = ...)")
        return cls(source="explicit", coefficients=_dimensionless_values("model", model), label=label)

    @staticmethod
    def _no_coefficients(model: dict) -> None:
        for key in model:
            if key in DIMENSIONLESS_KEYS:
                raise ConfigError(f"model.{key}", model[key], "a key of [model.dimensionless] when the model "
                                  "comes from a preset or [gears] (dimensionless values replace the converted ones)")

    @staticmethod
    def _conversion(model: dict) -> dict:
        out = {"convention": _string("model.convention", model.get("convention", "paper"), CONVENTIONS)}
        if "omega_c" in model:
            out["omega_c"] = _number("model.omega_c", model["omega_c"], gt=0)
        dim = _table("model.dimensionless", model.get("dimensionless", {}))
        _check_keys("model.dimensionless", dim, DIMENSIONLESS_KEYS)
        out["dimensionless"] = _dimensionless_values("model.dimensionless", dim)
        return out

    def to_dict(self) -> dict:
        if self.source == "explicit":
            return {**self.coefficients, **({"label": self.label} if self.label else {}),
                    **({"set": dict(self.set)} if self.set else {})}
        d = {"preset": self.preset} if self.source == "preset" else {}
        d["convention"] = self.convention
        if self.omega_c is not None:
            d["omega_c"] = self.omega_c
        if self.label:
            d["label"] = self.label
        if self.source == "preset" and self.overrides:
            d["overrides"] = dict(self.overrides)
        if self.dimensionless:
            d["dimensionless"] = dict(self.dimensionless)
        if self.set:
            d["set"] = dict(self.set)
        return d

    # --- the model itself -----------------------------------------------------------------------
    def params(self) -> ModelParams:
        """The dimensionless ModelParams this section describes (ConfigError if not physical)."""
        if self.source == "explicit":
            p = _explicit_params(self.coefficients, "model")
        else:
            if self.source == "preset":
                prefix = "model.overrides"
                try:
                    data = parameter_sets.gear_data(self.preset, **_resolve_stiffness(self.overrides))
                except ConfigError as err:
                    raise _rename(err, {k: f"{prefix}.{k}" for k in self.overrides}) from None
            else:
                prefix = "gears"
                try:
                    data = GearData(**_resolve_stiffness(self.gears))
                except TypeError as err:            # a required field is missing
                    missing = [k for k in ("base_radius", "inertia", "mesh_stiffness", "torque",
                                           "characteristic_length", "backlash") if k not in self.gears]
                    raise ConfigError(f"gears.{missing[0] if missing else '?'}", None,
                                      f"a value (required gear data: {', '.join(missing)})") from err
            try:
                p = data.to_model(convention=self.convention, omega_c=self.omega_c)
            except ConfigError as err:
                keys = self.overrides if self.source == "preset" else self.gears
                raise _rename(err, {k: f"{prefix}.{k}" for k in keys}) from None
            if self.dimensionless:
                p = _apply_dimensionless(p, self.dimensionless)
        p = _apply_set(p, self.set)
        if self.label:
            p = p.replace(label=self.label)
        return p


def _gear_values(prefix: str, d: dict) -> dict:
    _check_keys(prefix, d, GEAR_KEYS)
    return _values(prefix, d)


def _dimensionless_values(prefix: str, d: dict) -> dict:
    return _values(prefix, d, scalars=("mesh_phase",))


def _values(prefix: str, d: dict, scalars=()) -> dict:
    """Parse a table of model values: mesh ratio, stiffness tables, scalars, numbers or lists."""
    out = {}
    for k, v in d.items():
        if k == "mesh_ratio":
            out[k] = _mesh_ratio(f"{prefix}.{k}", v)
        elif k in scalars:
            out[k] = _number(f"{prefix}.{k}", v)
        elif k in STIFFNESS_KEYS and isinstance(v, dict):
            out[k] = _stiffness_table(f"{prefix}.{k}", v)
        else:
            out[k] = _numbers(f"{prefix}.{k}", v)
    return out


STIFFNESS_KEYS = ("mesh1_stiffness", "mesh2_stiffness")
STIFFNESS_TABLE_KEYS = ("contact_ratio", "harmonics", "single_pair_ratio")


def _stiffness_table(name: str, t: dict) -> dict:
    """{contact_ratio, harmonics, single_pair_ratio} with defaults filled (checked now)."""
    from gearhbm.model.stiffness import DEFAULT_SINGLE_PAIR_RATIO, contact_ratio_harmonics
    _check_keys(name, t, STIFFNESS_TABLE_KEYS)
    if "contact_ratio" not in t:
        raise ConfigError(f"{name}.contact_ratio", None, "a number in (1, 2) (the involute contact ratio)")
    out = {"contact_ratio": _number(f"{name}.contact_ratio", t["contact_ratio"], gt=1, lt=2),
           "harmonics": _integer(f"{name}.harmonics", t.get("harmonics", 1), ge=1, le=64),
           "single_pair_ratio": _number(f"{name}.single_pair_ratio",
                                        t.get("single_pair_ratio", DEFAULT_SINGLE_PAIR_RATIO), gt=0)}
    contact_ratio_harmonics(out["contact_ratio"], out["harmonics"], out["single_pair_ratio"], field=name)
    return out


def _resolve_stiffness(d: dict) -> dict:
    """A copy of `d` with contact-ratio tables replaced by their [cos, sin] harmonics."""
    from gearhbm.model.stiffness import contact_ratio_harmonics
    out = dict(d)
    for k in STIFFNESS_KEYS:
        if isinstance(out.get(k), dict):
            t = out[k]
            out[k] = contact_ratio_harmonics(t["contact_ratio"], t["harmonics"], t["single_pair_ratio"])
    return out


# Named parameters a [model] ``set`` table may assign (the continuation names, not Lambda).
_SET_EXCLUDED = ("Lambda", "Omega", "eps")


def _set_values(name: str, d: dict) -> dict:
    _table(name, d)
    out = {}
    for k, v in d.items():
        if k in _SET_EXCLUDED:
            raise ConfigError(f"{name}.{k}", v, "a model parameter (Lambda is the continuation "
                              "variable and eps is hbm.smoothing)")
        out[k] = _number(f"{name}.{k}", v)
    return out


def _apply_set(p: ModelParams, values: dict, prefix: str = "model.set") -> ModelParams:
    """Assign named parameters (kappa, b1, phase, W12, damping_scale, ...) of the flat vector."""
    if not values:
        return p
    from gearhbm.model.equations import ParameterLayout, Shape
    layout = ParameterLayout(Shape.of(p, smooth=False))
    P = layout.pack(p)
    for k, v in values.items():
        try:
            base, d = layout.path(k, P)
        except ConfigError as err:
            raise ConfigError(f"{prefix}.{k}", v, err.valid) from None
        P = base + v * d
    try:
        return layout.unpack(P, p)
    except ConfigError as err:
        raise ConfigError(prefix, values, f"a physical model ({err})") from None


def _explicit_params(c: dict, prefix: str) -> ModelParams:
    W = c["stiffness"]
    n = len(W) if isinstance(W, list) else 0
    for key in ("mesh2_stiffness", "force2_harmonics"):
        if n == 1 and key in c:
            raise ConfigError(f"{prefix}.{key}", c[key], "no such key: the model has one mesh (1x1 stiffness)")
    c = _resolve_stiffness(c)
    ks = [c.get("mesh1_stiffness", []), c.get("mesh2_stiffness", [])][: max(n, 1)]
    fh = [c.get("force1_harmonics", []), c.get("force2_harmonics", [])][: max(n, 1)]
    mapping = {k: f"{prefix}.{k}" for k in DIMENSIONLESS_KEYS}
    mapping.update({"mesh_stiffness": f"{prefix}.mesh1_stiffness", "force_harmonics": f"{prefix}.force1_harmonics"})
    try:
        return ModelParams(stiffness=W, damping=c["damping"], force=c["force"], backlash=c["backlash"],
                           mesh_stiffness=ks, force_harmonics=fh, mesh_ratio=c.get("mesh_ratio", 1),
                           mesh_phase=c.get("mesh_phase", 0.0), label="explicit dimensionless model")
    except ConfigError as err:
        raise _rename(err, mapping) from None


def _apply_dimensionless(p: ModelParams, d: dict) -> ModelParams:
    """Replace coefficients of a converted model by the [model.dimensionless] values."""
    d = _resolve_stiffness(d)
    changes = {}
    for key in ("stiffness", "damping", "force", "backlash", "mesh_ratio", "mesh_phase"):
        if key in d:
            changes[key] = d[key]
    for group, names, current in (("mesh_stiffness", ("mesh1_stiffness", "mesh2_stiffness"), p.mesh_stiffness),
                                  ("force_harmonics", ("force1_harmonics", "force2_harmonics"), p.force_harmonics)):
        if any(k in d for k in names):
            changes[group] = [d.get(names[i], current[i]) for i in range(p.n_mesh)]
    mapping = {k: f"model.dimensionless.{k}" for k in d}
    try:
        return p.replace(**changes)
    except ConfigError as err:
        raise _rename(err, mapping) from None


@dataclass(frozen=True)
class HbmSection:
    """[hbm]: the harmonic-balance discretization."""

    harmonics: int = 3
    time_points: int = 512
    smoothing: float = 0.0
    rms_harmonics: int = 3
    period_multiple: int = 1
    aft: str = "sampled"

    @classmethod
    def from_dict(cls, d: dict) -> "HbmSection":
        from gearhbm.numerics.hbm import AFT_RULES, check_aft
        _check_keys("hbm", d, tuple(f.name for f in dataclasses.fields(cls)))
        R = _integer("hbm.harmonics", d.get("harmonics", cls.harmonics), ge=1)
        Q = _integer("hbm.time_points", d.get("time_points", cls.time_points), ge=2 * R + 1)
        smoothing = _number("hbm.smoothing", d.get("smoothing", cls.smoothing), ge=0)
        aft = _string("hbm.aft", d.get("aft", cls.aft), AFT_RULES)   # with a did-you-mean hint
        try:
            check_aft(aft, smoothing)
        except ArgumentError as err:           # the library names its argument: add the section
            raise err.prefixed("hbm") from None
        return cls(harmonics=R, time_points=Q, smoothing=smoothing,
                   rms_harmonics=_integer("hbm.rms_harmonics", d.get("rms_harmonics", cls.rms_harmonics), ge=1),
                   period_multiple=_integer("hbm.period_multiple", d.get("period_multiple", 1), ge=1),
                   aft=aft)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["aft"] == "sampled":
            del d["aft"]          # the default: config hashes of existing studies stay the same
        return d


_LAMBDA_NAMES = ("Lambda", "Omega")


# --- sections whose numerical options belong to a library class ------------------------------------
# The option keys of [continuation], [stability] and [ni] are the fields of ContinuationOptions,
# FloquetOptions and IntegrationOptions: the library class is the one source of names, defaults
# and ranges, and the study file accepts whatever it accepts.
def _option_class(section: str):
    if section == "continuation":
        from gearhbm.numerics.continuation import ContinuationOptions
        return ContinuationOptions
    if section == "stability":
        from gearhbm.numerics.floquet import FloquetOptions
        return FloquetOptions
    from gearhbm.numerics.integrate import IntegrationOptions
    return IntegrationOptions


def _option_fields(section: str) -> dict:
    """{name: default} of the library options class of `section` (TOML-representable fields)."""
    cls = _option_class(section)
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            continue
        if isinstance(default, (bool, int, float, str)) or default is None:
            out[f.name] = default
    return out


def _typed(name: str, value, default):
    """Type check against the default's type, before the library checks the range."""
    if isinstance(default, bool):
        return _boolean(name, value)
    if isinstance(default, int):
        return _integer(name, value)
    if isinstance(default, float):
        return _number(name, value)
    if isinstance(default, str):
        return _string(name, value)
    if not (isinstance(value, (str, bool)) or _is_number(value)):
        raise ConfigError(name, value, "a number, a string or true/false")
    return float(value) if _is_number(value) and not isinstance(value, int) else value


def _options(section: str, d: dict, overrides: dict | None = None) -> dict:
    """Validated, complete option values of `section` (library defaults filled in)."""
    fields = _option_fields(section)
    values = dict(fields)
    values.update(overrides or {})
    for k, v in d.items():
        values[k] = _typed(f"{section}.{k}", v, fields[k])
    cls = _option_class(section)
    try:
        obj = cls(**values)
    except ArgumentError as err:
        # Library classes name fields "stability.x" or plain "x": report the study-file name.
        raise _rename(err, {k: f"{section}.{k}" for k in fields}) from None
    except (TypeError, ValueError) as err:
        raise ConfigError(section, d, f"valid options ({err})") from None
    return {k: getattr(obj, k) for k in fields}


@dataclass(frozen=True)
class ContinuationSection:
    """[continuation]: the branch to follow and the pseudo-arclength step control.

    ``options`` holds every ContinuationOptions field (defaults filled in).
    """

    start: float
    stop: float
    parameter: str = "Lambda"
    Lambda: float | None = None       # fixed mesh frequency when another parameter is continued
    options: dict = field(default_factory=dict)

    OWN_KEYS = ("start", "stop", "parameter", "Lambda")

    @classmethod
    def from_dict(cls, d: dict) -> "ContinuationSection":
        _check_keys("continuation", d, cls.OWN_KEYS + tuple(_option_fields("continuation")))
        for k in ("start", "stop"):
            if k not in d:
                raise ConfigError(f"continuation.{k}", None, "a number (the parameter range is required)")
        par = _string("continuation.parameter", d.get("parameter", "Lambda"))
        is_lambda = par in _LAMBDA_NAMES
        start = _number("continuation.start", d["start"], gt=0 if is_lambda else None)
        stop = _number("continuation.stop", d["stop"], gt=start)
        lam = None
        if is_lambda:
            if "Lambda" in d:
                raise ConfigError("continuation.Lambda", d["Lambda"],
                                  "absent when the continuation parameter is Lambda itself")
        else:
            if "Lambda" not in d:
                raise ConfigError("continuation.Lambda", None,
                                  f"a mesh frequency > 0 (fixed while {par} is continued)")
            lam = _number("continuation.Lambda", d["Lambda"], gt=0)
        opts = _options("continuation", {k: v for k, v in d.items() if k not in cls.OWN_KEYS})
        return cls(start=start, stop=stop, parameter=par, Lambda=lam, options=opts)

    def to_dict(self) -> dict:
        return _clean({"parameter": self.parameter, "start": self.start, "stop": self.stop,
                       "Lambda": self.Lambda, **self.options})

    def make_options(self):
        """The gearhbm.continuation.ContinuationOptions of this section."""
        from gearhbm.numerics.continuation import ContinuationOptions
        return ContinuationOptions(**self.options)


@dataclass(frozen=True)
class StabilitySection:
    """[stability]: Floquet multipliers of every branch point. ``options``: FloquetOptions fields."""

    enabled: bool = True
    options: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict) -> "StabilitySection":
        _check_keys("stability", d, ("enabled",) + tuple(_option_fields("stability")))
        return cls(enabled=_boolean("stability.enabled", d.get("enabled", True)),
                   options=_options("stability", {k: v for k, v in d.items() if k != "enabled"}))

    def to_dict(self) -> dict:
        return _clean({"enabled": self.enabled, **self.options})

    def make_options(self):
        """gearhbm.numerics.floquet.FloquetOptions, or None when stability is disabled."""
        if not self.enabled:
            return None
        from gearhbm.numerics.floquet import FloquetOptions
        return FloquetOptions(**self.options)


@dataclass(frozen=True)
class NiSection:
    """[ni]: numerical-integration frequency sweeps (the reference). Absent: no NI.

    ``options`` holds every IntegrationOptions field (defaults filled in; ``rms_harmonics``
    defaults to hbm.rms_harmonics so HBM and NI rms mean the same).
    """

    start: float
    stop: float
    sweep: str = "both"
    step: float = 0.01
    smoothing: float = 0.0
    options: dict = field(default_factory=dict)

    OWN_KEYS = ("start", "stop", "sweep", "step", "smoothing")

    @classmethod
    def from_dict(cls, d: dict, cont: ContinuationSection, hbm: HbmSection) -> "NiSection":
        _check_keys("ni", d, cls.OWN_KEYS + tuple(_option_fields("ni")))
        if cont.parameter not in _LAMBDA_NAMES and not ("start" in d and "stop" in d):
            raise ConfigError("ni.start", d.get("start"), "a Lambda range (ni.start and ni.stop): "
                              "the sweeps are in Lambda, the continuation is not")
        start = _number("ni.start", d.get("start", cont.start), gt=0)
        stop = _number("ni.stop", d.get("stop", cont.stop), gt=start)
        step = _number("ni.step", d.get("step", cls.step), gt=0)
        if (stop - start) / step > 100000:
            raise ConfigError("ni.step", step, f">= (stop - start) / 100000 = {(stop - start) / 1e5:g}")
        opts = _options("ni", {k: v for k, v in d.items() if k not in cls.OWN_KEYS},
                        overrides={"rms_harmonics": hbm.rms_harmonics})
        return cls(start=start, stop=stop, sweep=_string("ni.sweep", d.get("sweep", cls.sweep), SWEEPS),
                   step=step, smoothing=_number("ni.smoothing", d.get("smoothing", cls.smoothing), ge=0),
                   options=opts)

    def to_dict(self) -> dict:
        return _clean({"sweep": self.sweep, "start": self.start, "stop": self.stop, "step": self.step,
                       "smoothing": self.smoothing, **self.options})

    @property
    def directions(self) -> tuple:
        return ("up", "down") if self.sweep == "both" else (self.sweep,)

    def grid(self) -> np.ndarray:
        """Lambda values of the sweep, ascending, start and stop included."""
        n = max(int(round((self.stop - self.start) / self.step)), 1)
        # Rounded to 12 digits so the grid (and the CSV) does not carry accumulated float error.
        return np.round(np.linspace(self.start, self.stop, n + 1), 12)

    def make_options(self):
        """gearhbm.integrate.IntegrationOptions of this section."""
        from gearhbm.numerics.integrate import IntegrationOptions
        return IntegrationOptions(**self.options)


@dataclass(frozen=True)
class FiguresSection:
    """[figures]: which figures to draw and how."""

    enabled: bool = True
    kinds: tuple = FIGURE_KINDS
    format: str = "png"
    dpi: int = 150
    names: dict = field(default_factory=dict)   # figure id -> file stem
    ni_markers: int = 80                        # at most this many NI markers per sweep (0: all)

    @classmethod
    def from_dict(cls, d: dict) -> "FiguresSection":
        _check_keys("figures", d, ("enabled", "kinds", "format", "dpi", "names", "ni_markers"))
        kinds = d.get("kinds", list(FIGURE_KINDS))
        if not isinstance(kinds, list):
            raise ConfigError("figures.kinds", kinds, f"a list drawn from {list(FIGURE_KINDS)}")
        for k in kinds:
            _string("figures.kinds", k, FIGURE_KINDS)
        names = _table("figures.names", d.get("names", {}))
        _check_keys("figures.names", names, FIGURE_IDS)
        for k, v in names.items():
            if not isinstance(v, str) or not v or any(c in v for c in "/\\:") or v.startswith("."):
                raise ConfigError(f"figures.names.{k}", v, "a file name without folder or extension")
        return cls(enabled=_boolean("figures.enabled", d.get("enabled", True)),
                   kinds=tuple(dict.fromkeys(kinds)),
                   format=_string("figures.format", d.get("format", "png"), FIGURE_FORMATS),
                   dpi=_integer("figures.dpi", d.get("dpi", 150), ge=20, le=1200), names=dict(names),
                   ni_markers=_integer("figures.ni_markers", d.get("ni_markers", 80), ge=0))

    def to_dict(self) -> dict:
        return {"enabled": self.enabled, "kinds": list(self.kinds), "format": self.format,
                "dpi": self.dpi, "names": dict(self.names), "ni_markers": self.ni_markers}

    def file_name(self, figure_id: str) -> str:
        return f"{self.names.get(figure_id, figure_id)}.{self.format}"


# --- the whole study ------------------------------------------------------------------------------
@dataclass(frozen=True)
class StudyConfig:
    """A validated study file. ``path`` is where it was read from (not part of equality)."""

    study: StudySection
    model: ModelSection
    hbm: HbmSection
    continuation: ContinuationSection
    stability: StabilitySection
    ni: NiSection | None
    figures: FiguresSection
    path: Path | None = field(default=None, compare=False)
    cases: tuple = ()                       # Case records (kind "cases")
    case_specs: tuple = ()                  # the [[cases]] tables as written (for to_dict)
    grid: dict = field(default_factory=dict)
    bifurcation: "BifurcationSection | None" = None
    verification: "VerificationSection | None" = None
    subharmonics: "SubharmonicsSection | None" = None
    maps: "object | None" = None            # gearhbm.maps.MapsSection (kind "cases")

    @property
    def kind(self) -> str:
        return self.study.kind

    @classmethod
    def from_dict(cls, d: dict, path: Path | None = None) -> "StudyConfig":
        """Validate a parsed study file (a dict as tomllib gives it)."""
        _table("study.toml", d)
        _check_keys("", d, SECTIONS)
        for s in SECTIONS:
            if s in d and s != "cases":
                _table(s, d[s])
        if "model" not in d and "gears" not in d:
            raise ConfigError("model", None, "a [model] section (explicit coefficients or a preset) "
                              "or a [gears] table")
        if "continuation" not in d:
            raise ConfigError("continuation", None, "a [continuation] section with start and stop")
        hbm = HbmSection.from_dict(d.get("hbm", {}))
        cont = ContinuationSection.from_dict(d["continuation"])
        study = StudySection.from_dict(d.get("study", {}))
        study = dataclasses.replace(study, kind=_study_kind(d, study))
        cfg = cls(study=study,
                  model=ModelSection.from_dict(d.get("model", {}), d.get("gears")),
                  hbm=hbm, continuation=cont,
                  stability=StabilitySection.from_dict(d.get("stability", {})),
                  ni=NiSection.from_dict(d["ni"], cont, hbm) if "ni" in d else None,
                  figures=FiguresSection.from_dict(d.get("figures", {})), path=path)
        cfg.validate()
        if "verification" in d:
            if cfg.ni is None:
                raise ConfigError("verification", d["verification"], "an [ni] section too (it checks HBM against NI)")
            cfg = dataclasses.replace(cfg, verification=VerificationSection.from_dict(d["verification"]))
        if "subharmonics" in d:
            cfg = dataclasses.replace(cfg, subharmonics=SubharmonicsSection.from_dict(d["subharmonics"], cont))
        if study.kind == "bifurcation":
            cfg = dataclasses.replace(cfg, bifurcation=BifurcationSection.from_dict(d["bifurcation"]))
        if study.kind == "cases":
            from gearhbm.study.grid import build_cases
            specs = tuple(d.get("cases", []))
            grid = _table("grid", d.get("grid", {}))
            cfg = dataclasses.replace(cfg, case_specs=specs, grid=grid,
                                      cases=build_cases(_base_dict(d), specs, grid))
        if "maps" in d:
            cfg = dataclasses.replace(cfg, maps=_maps_section(d["maps"], cfg))
        return cfg

    def validate(self) -> ModelParams:
        """Checks that need the model: it is physical, and the HBM can represent it."""
        p = self.model.params()
        q = p.mesh_ratio.denominator if p.n_mesh == 2 else 1
        needed = p.n_force_harmonics * q * self.hbm.period_multiple
        if needed > self.hbm.harmonics:
            raise ConfigError("hbm.harmonics", self.hbm.harmonics,
                              f">= {needed} to carry the force harmonics (order {p.n_force_harmonics} of Lambda)")
        par = self.continuation.parameter
        if par not in _LAMBDA_NAMES:
            from gearhbm.model.equations import ParameterLayout, Shape
            layout = ParameterLayout(Shape.of(p, smooth=self.hbm.smoothing > 0))
            try:
                layout.path(par, layout.pack(p))
            except ConfigError as err:
                raise ConfigError("continuation.parameter", par, err.valid) from None
        return p

    def to_dict(self) -> dict:
        """The normalized study (defaults filled in), valid TOML content; from_dict inverts it."""
        d = {"study": self.study.to_dict(), "model": self.model.to_dict()}
        if self.model.source == "gears":
            d["gears"] = dict(self.model.gears)
        d.update(hbm=self.hbm.to_dict(), continuation=self.continuation.to_dict(),
                 stability=self.stability.to_dict())
        if self.ni is not None:
            d["ni"] = self.ni.to_dict()
        d["figures"] = self.figures.to_dict()
        if self.case_specs:
            d["cases"] = [dict(c) for c in self.case_specs]
        if self.grid:
            d["grid"] = dict(self.grid)
        if self.bifurcation is not None:
            d["bifurcation"] = self.bifurcation.to_dict()
        if self.verification is not None:
            d["verification"] = self.verification.to_dict()
        if self.subharmonics is not None:
            d["subharmonics"] = self.subharmonics.to_dict()
        if self.maps is not None:
            d["maps"] = self.maps.to_dict()
        return d

    def section_hash(self, *names) -> str:
        """sha256 of the normalized sections `names` (and the resolved model numbers)."""
        from gearhbm.io import sha256_text
        full = self.to_dict()
        payload = {n: full.get(n) for n in names}
        if "model" in names:
            payload["model_params"] = model_summary(self.params())
        return sha256_text(json.dumps(payload, sort_keys=True, default=str))

    def config_hash(self) -> str:
        from gearhbm.io import sha256_text
        return sha256_text(json.dumps(self.to_dict(), sort_keys=True, default=str))

    def params(self) -> ModelParams:
        return self.model.params()

    @property
    def directory(self) -> Path | None:
        return None if self.path is None else self.path.parent


def _study_kind(d: dict, study: StudySection) -> str:
    """The kind written in [study], or the one the sections imply; they must agree."""
    implied = "cases" if ("cases" in d or "grid" in d) else ("bifurcation" if "bifurcation" in d else "single")
    kind = study.kind if "kind" in d.get("study", {}) else implied
    if kind == "cases" and not ("cases" in d or "grid" in d):
        raise ConfigError("cases", None, 'a [[cases]] list or a [grid] table (study.kind = "cases")')
    if kind == "bifurcation" and "bifurcation" not in d:
        raise ConfigError("bifurcation", None, 'a [bifurcation] section (study.kind = "bifurcation")')
    if kind != "cases" and ("cases" in d or "grid" in d):
        raise ConfigError("study.kind", kind, '"cases" when the study has [[cases]] or [grid]')
    if kind != "bifurcation" and "bifurcation" in d:
        raise ConfigError("study.kind", kind, '"bifurcation" when the study has a [bifurcation] section')
    return kind


def _maps_section(d: dict, cfg: "StudyConfig"):
    """[maps] of a multi-case study: its axes must be axes of the cases."""
    from gearhbm.study.grid import case_axes
    from gearhbm.study.maps import MapsSection
    from gearhbm.results.summary import numeric_columns
    if cfg.kind != "cases":
        raise ConfigError("maps", d, 'absent unless study.kind = "cases" (maps are drawn over case axes)')
    n_mesh = cfg.params().n_mesh
    return MapsSection.from_dict(d, case_axes(cfg.cases), numeric_columns(cfg.continuation.parameter, n_mesh))


def _base_dict(d: dict) -> dict:
    """The study without its case list: what every case patches."""
    out = {k: v for k, v in d.items() if k not in ("cases", "grid", "bifurcation", "maps")}
    if "study" in out:          # each case is a single study
        out["study"] = {k: v for k, v in out["study"].items() if k != "kind"}
    return out


@dataclass(frozen=True)
class BifurcationSection:
    """[bifurcation]: a Poincare-section sweep in Lambda by NI (the paper's Fig. 12)."""

    start: float
    stop: float
    step: float = 0.002
    direction: str = "down"
    start_from: str = "hbm_upper"     # "hbm_upper": the largest-p1 HBM solution; "rest": static state
    chunks: int = 1
    transient_periods: int = 400
    points: int = 64
    max_period: int = 24
    period_tol: float = 1e-5
    rtol: float = 1e-9
    atol: float = 1e-11
    panels: tuple = ()
    overlay_depth: int = 0            # 1: overlay the period-2 HB branches; 2: also period 4; ...
    overlay_harmonics: int = 12       # R of the period-2 overlay HB (orders of Lambda/2)
    overlay_time_points: int = 1024

    KEYS = ("start", "stop", "step", "direction", "start_from", "chunks", "transient_periods", "points",
            "max_period", "period_tol", "rtol", "atol", "panels", "overlay_depth", "overlay_harmonics",
            "overlay_time_points")

    @classmethod
    def from_dict(cls, d: dict) -> "BifurcationSection":
        _table("bifurcation", d)
        _check_keys("bifurcation", d, cls.KEYS)
        for k in ("start", "stop"):
            if k not in d:
                raise ConfigError(f"bifurcation.{k}", None, "a Lambda > 0 (the range is required)")
        start = _number("bifurcation.start", d["start"], gt=0)
        stop = _number("bifurcation.stop", d["stop"], gt=start)
        step = _number("bifurcation.step", d.get("step", cls.step), gt=0)
        n = int(round((stop - start) / step)) + 1
        if n > 20000:
            raise ConfigError("bifurcation.step", step, f">= (stop - start) / 20000 = {(stop - start) / 2e4:g}")
        points = _integer("bifurcation.points", d.get("points", cls.points), ge=2, le=4096)
        out = cls(start=start, stop=stop, step=step,
                  direction=_string("bifurcation.direction", d.get("direction", cls.direction), ("up", "down")),
                  start_from=_string("bifurcation.start_from", d.get("start_from", cls.start_from),
                                     ("hbm_upper", "rest")),
                  chunks=_integer("bifurcation.chunks", d.get("chunks", 1), ge=1, le=max(1, n // 2)),
                  transient_periods=_integer("bifurcation.transient_periods",
                                             d.get("transient_periods", cls.transient_periods), ge=0),
                  points=points,
                  max_period=_integer("bifurcation.max_period", d.get("max_period", cls.max_period),
                                      ge=1, le=points // 2),
                  period_tol=_number("bifurcation.period_tol", d.get("period_tol", cls.period_tol), gt=0, lt=1),
                  rtol=_number("bifurcation.rtol", d.get("rtol", cls.rtol), gt=0),
                  atol=_number("bifurcation.atol", d.get("atol", cls.atol), gt=0),
                  panels=_panels(d.get("panels", []), start, stop),
                  overlay_depth=_integer("bifurcation.overlay_depth", d.get("overlay_depth", 0), ge=0, le=3),
                  overlay_harmonics=_integer("bifurcation.overlay_harmonics",
                                             d.get("overlay_harmonics", cls.overlay_harmonics), ge=2, le=400),
                  overlay_time_points=_integer("bifurcation.overlay_time_points",
                                               d.get("overlay_time_points", cls.overlay_time_points), ge=8))
        if out.rtol > 1e-3:
            raise ConfigError("bifurcation.rtol", out.rtol, "a number in (0, 1e-3]")
        if out.overlay_time_points < 2 * out.overlay_harmonics + 1 or out.overlay_time_points % 2:
            raise ConfigError("bifurcation.overlay_time_points", out.overlay_time_points,
                              f"an even integer >= 2 overlay_harmonics + 1 = {2 * out.overlay_harmonics + 1}")
        if out.overlay_depth and out.start_from != "hbm_upper":
            raise ConfigError("bifurcation.overlay_depth", out.overlay_depth,
                              '0 unless start_from = "hbm_upper" (the overlay switches from that branch)')
        if out.chunks > 1 and out.start_from != "hbm_upper":
            raise ConfigError("bifurcation.chunks", out.chunks,
                              '1 unless start_from = "hbm_upper" (each chunk needs its own start state)')
        return out

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["panels"] = [list(p) for p in self.panels]
        return d

    def grid(self) -> np.ndarray:
        n = max(int(round((self.stop - self.start) / self.step)), 1)
        return np.round(np.linspace(self.start, self.stop, n + 1), 12)


@dataclass(frozen=True)
class VerificationSection:
    """[verification]: HBM at a converged R against every stable period-1 NI point (same branch)."""

    harmonics: int = 9
    time_points: int = 1024

    KEYS = ("harmonics", "time_points")

    @classmethod
    def from_dict(cls, d: dict) -> "VerificationSection":
        _table("verification", d)
        _check_keys("verification", d, cls.KEYS)
        R = _integer("verification.harmonics", d.get("harmonics", cls.harmonics), ge=1, le=200)
        Q = _integer("verification.time_points", d.get("time_points", cls.time_points), ge=2 * R + 1)
        return cls(harmonics=R, time_points=Q)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SubharmonicsSection:
    """[subharmonics]: period-2 (4, ...) branches switched from the period doublings of the branch."""

    depth: int = 1
    harmonics: int = 18
    time_points: int = 1024
    start: float | None = None
    stop: float | None = None
    figure: str = "fig02_period2.png"

    KEYS = ("depth", "harmonics", "time_points", "start", "stop", "figure")

    @classmethod
    def from_dict(cls, d: dict, cont: "ContinuationSection") -> "SubharmonicsSection":
        _table("subharmonics", d)
        _check_keys("subharmonics", d, cls.KEYS)
        R = _integer("subharmonics.harmonics", d.get("harmonics", cls.harmonics), ge=2, le=400)
        Q = _integer("subharmonics.time_points", d.get("time_points", cls.time_points), ge=2 * R + 1)
        if Q % 2:
            raise ConfigError("subharmonics.time_points", Q, "an even integer (it is halved for period 1)")
        start = _number("subharmonics.start", d.get("start", min(cont.start, cont.stop)), gt=0)
        stop = _number("subharmonics.stop", d.get("stop", max(cont.start, cont.stop)), gt=start)
        fig = _string("subharmonics.figure", d.get("figure", cls.figure))
        if not fig.endswith(".png") or "/" in fig:
            raise ConfigError("subharmonics.figure", fig, "a file name ending in .png (written to figures/)")
        return cls(depth=_integer("subharmonics.depth", d.get("depth", cls.depth), ge=1, le=4),
                   harmonics=R, time_points=Q, start=start, stop=stop, figure=fig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _panels(v, start, stop) -> tuple:
    if not isinstance(v, list) or not all(isinstance(x, list) and len(x) == 2 for x in v):
        raise ConfigError("bifurcation.panels", v, "a list of [Lambda_min, Lambda_max] pairs")
    out = []
    for lo, hi in v:
        lo = _number("bifurcation.panels", lo, ge=start)
        hi = _number("bifurcation.panels", hi, gt=lo)
        if hi > stop:
            raise ConfigError("bifurcation.panels", hi, f"<= bifurcation.stop = {stop:g}")
        out.append((lo, hi))
    return tuple(out)


def model_summary(p: ModelParams) -> dict:
    """ModelParams.summary() rounded to 12 digits (a stable input for hashes)."""
    def rnd(v):
        if isinstance(v, float):
            return float(f"{v:.12g}")
        if isinstance(v, list):
            return [rnd(x) for x in v]
        if isinstance(v, dict):
            return {k: rnd(x) for k, x in v.items()}
        return v
    return rnd(p.summary())


def load_study(path) -> StudyConfig:
    """Read and validate ``study.toml`` (give the file or its folder).

    Raises
    ------
    ConfigError
        For a missing or unreadable file, invalid TOML, or any invalid entry; the error names
        the dotted field and the valid range.
    """
    path = Path(path)
    if path.is_dir():
        path = path / STUDY_FILE
    if not path.is_file():
        raise ConfigError("study file", str(path), f"an existing {STUDY_FILE} (or a folder holding one)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "unparsable", f"valid TOML ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "unreadable", f"a readable UTF-8 text file ({err})") from None
    return StudyConfig.from_dict(data, path=path.resolve())


def loads_study(text: str) -> StudyConfig:
    """Validate study-file text (no file on disk)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("study.toml", "unparsable", f"valid TOML ({err})") from None
    return StudyConfig.from_dict(data)


def build_params(cfg: StudyConfig) -> ModelParams:
    return cfg.params()


def build_model(cfg: StudyConfig, smoothing: float | None = None):
    """The GearTrainModel of a study (smoothing defaults to hbm.smoothing)."""
    from gearhbm.model.equations import GearTrainModel
    return GearTrainModel(cfg.params(), smoothing=cfg.hbm.smoothing if smoothing is None else smoothing)
