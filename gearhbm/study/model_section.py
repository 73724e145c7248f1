"""[model], [gears] and [train]: where the dimensionless coefficients of a study come from.

Four forms: every coefficient explicit, a named preset with dimensional ``overrides``, a
[gears] table of dimensional data, or a [train] topology (shafts, gears, meshes); the last three
are reduced with ``convention`` and ``omega_c`` and then take the ``[model.dimensionless]``
values (a [train] only with ``convention = "physical"``). Their keys are declared here once (docs and
JSON Schema come from the declarations); the model itself is built by ``gearhbm.study.build``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from gearhbm import validation as v
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model import parameter_sets
from gearhbm.model.gears import CONVENTIONS, GearData
from gearhbm.model.params import ModelParams, as_fraction
from gearhbm.model.train import MESH_KINDS
from gearhbm.model.stiffness import DEFAULT_SINGLE_PAIR_RATIO, contact_ratio_harmonics
from gearhbm.study.build import STIFFNESS_KEYS, build_train, model_params
from gearhbm.study.resources import MAX_HARMONICS
from gearhbm.study.schema import Key, parse_keys, renamed

HARMONIC_KEYS = ("mesh1_stiffness", "mesh2_stiffness", "force1_harmonics", "force2_harmonics")

_EXPLICIT_NEEDS = "a value: an explicit model needs stiffness, damping, force and backlash (or use preset = ...)"
_HARMONIC_PAIRS = {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}
_MESH_STIFFNESS_JSON = {"anyOf": [_HARMONIC_PAIRS, {"$ref": "#/definitions/contact_ratio_table"}]}
_MESH_RATIO_JSON = {"anyOf": [{"type": "number", "exclusiveMinimum": 0}, {"type": "string"},
                              {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2}]}
_MATRIX = {"anyOf": [{"type": "number"}, {"type": "array"}]}

# Keys of an explicit dimensionless model ([model] or [model.dimensionless]).
DIMENSIONLESS = (
    Key("stiffness", "list", doc="W_ij = omega_ij^2. The diagonal must be > 0 and the eigenvalues > 0",
        required=_EXPLICIT_NEEDS, type_doc="L x L numbers", json=_MATRIX),
    Key("damping", "list", doc="C_ij = 2 zeta_ij omega_ij", required=_EXPLICIT_NEEDS, type_doc="L x L numbers",
        json=_MATRIX),
    Key("force", "list", doc="mean force f_l (the static-torque term of Eq. 6c)", required=_EXPLICIT_NEEDS,
        type_doc="L numbers", json=_MATRIX),
    Key("backlash", "list", doc="half backlash b_l, in units of b_c", required=_EXPLICIT_NEEDS,
        type_doc="L numbers", valid_doc="> 0", json=_MATRIX),
    Key("mesh1_stiffness", "list", [], "harmonics h = 1..K of kappa_1(t) = 1 + sum_h a_h cos(h Lambda t) + b_h "
        "sin(h Lambda t), or a contact-ratio table (below). kappa_1 must stay > 0",
        type_doc="list of `[cos, sin]`", json=_MESH_STIFFNESS_JSON),
    Key("mesh2_stiffness", "list", [], "harmonics of kappa_2(t), at h (n Lambda t + Gamma). Two meshes only",
        type_doc="list of `[cos, sin]`", json=_MESH_STIFFNESS_JSON),
    Key("mesh_ratio", "any", 1, "n = Z2/Z3, a positive rational (denominator <= 64)",
        type_doc='integer, number, `"p/q"` or `[Z2, Z3]`', json=_MESH_RATIO_JSON),
    Key("mesh_phase", "number", 0.0, "Gamma, mesh phase of mesh 2 in radians of its own cycle"),
    Key("force1_harmonics", "list", [], "harmonics j = 1..J of f_1(t), at j Lambda t (transmission-error "
        "excitation)", type_doc="list of `[cos, sin]`", json=_HARMONIC_PAIRS),
    Key("force2_harmonics", "list", [], "the same for f_2(t). Two meshes only", type_doc="list of `[cos, sin]`",
        json=_HARMONIC_PAIRS))
DIMENSIONLESS_KEYS = tuple(k.name for k in DIMENSIONLESS)

LABEL = Key("label", "string", "", "free text shown by `gearhbm info`", default_doc="the preset's, or none")
SET = Key("set", "table", {}, "named parameters assigned last, after every other key: `set = { kappa = 0.1 }`, "
          "`mesh_phase`, `b1`, `f2`, `W12`, `C11`, `k2_c3`, `damping_scale`, `load_scale`, ... (the names of "
          "`continuation.parameter`, except Lambda). Allowed in every form of `[model]`",
          json={"type": "object", "additionalProperties": {"type": "number"}})
EXPLICIT = DIMENSIONLESS + (LABEL, SET)

CONVERTED = (
    Key("preset", "string", None, "a parameter set (`gearhbm list` shows them). `al-shyyab-kahraman-2005` is "
        "Table 1 of the paper", default_doc="none (or a `[gears]` table)"),
    Key("convention", "string", "paper", "sign convention of the reduction. `paper` is Eq. 6 exactly as printed "
        "(positive couplings, f2 > 0), which reproduces the paper's figures. `physical` is the consistent "
        "derivation with p2 flipped (negative W12, W21, C12, C21)", choices=CONVENTIONS),
    Key("omega_c", "number", None, "characteristic frequency [rad/s]. The paper quotes 9874", gt=0,
        default_doc="the formula, omega_bar_11 = sqrt(k1m / m1) (about 9862 for Table 1)"),
    Key("overrides", "table", {}, "any key of [`[gears]`](#gears), replacing the preset's value before the "
        "reduction (preset only)", json={"$ref": "#/definitions/gears_partial"}),
    Key("dimensionless", "table", {}, "any key of the explicit form (except `label` and `set`), replacing the "
        "reduced value", json={"$ref": "#/definitions/dimensionless"}),
    LABEL, SET)
PRESET_KEYS = tuple(k.name for k in CONVERTED)
GEARS_KEYS = tuple(k for k in PRESET_KEYS if k not in ("preset", "overrides"))

GEARS = (
    Key("base_radius", "list", doc="r1..r4 [m]", required="a value", type_doc="4 numbers > 0"),
    Key("inertia", "list", doc="I1..I4 [kg m^2]", required="a value", type_doc="4 numbers > 0"),
    Key("mesh_stiffness", "list", doc="mean mesh stiffnesses k1m, k2m [N/m]", required="a value",
        type_doc="2 numbers > 0"),
    Key("torque", "number", doc="input torque T1 [N m]", required="a value", json={"type": "number"}),
    Key("characteristic_length", "number", doc="b_c [m]", required="a value", valid_doc="> 0"),
    Key("backlash", "list", doc="half backlash of each mesh [m]", required="a value", type_doc="2 numbers > 0"),
    Key("mesh_damping", "list", None, "c1, c2 [N s/m] (give this or `damping_ratio`)", type_doc="2 numbers >= 0"),
    Key("damping_ratio", "any", None, "zeta = c / (2 sqrt(k m_pair)), the paper's definition",
        type_doc="number or 2 numbers >= 0", json={"anyOf": [{"type": "number"}, {"type": "array"}]}),
    Key("mesh1_stiffness", "list", [], "dimensionless stiffness harmonics of mesh 1, as in `[model]`",
        type_doc="list of `[cos, sin]`", json=_MESH_STIFFNESS_JSON),
    Key("mesh2_stiffness", "list", [], "dimensionless stiffness harmonics of mesh 2, as in `[model]`",
        type_doc="list of `[cos, sin]`", json=_MESH_STIFFNESS_JSON),
    Key("mesh_ratio", "any", 1, "n = Z2/Z3, as in `[model]`", type_doc="as in `[model]`", json=_MESH_RATIO_JSON),
    Key("mesh_phase", "number", 0.0, "Gamma [rad]"))
GEAR_KEYS = tuple(f.name for f in dataclasses.fields(GearData))

STIFFNESS_TABLE = (
    Key("contact_ratio", "number", doc="involute contact ratio eps: two tooth pairs carry the load for a fraction "
        "eps - 1 of the mesh cycle", required="a number in (1, 2) (the involute contact ratio)", gt=1, lt=2),
    Key("harmonics", "integer", 1, "K, harmonics of the rectangular wave kept", ge=1, le=64),
    Key("single_pair_ratio", "number", DEFAULT_SINGLE_PAIR_RATIO, "r = k_single / k_double", gt=0,
        valid_doc="(0, 1]"))
STIFFNESS_TABLE_KEYS = tuple(k.name for k in STIFFNESS_TABLE)

# [train]: a topology of shafts, gears and meshes (gearhbm.model.train), SI units.
_NAMES = {"type": "array", "items": {"type": "string"}}


def _tables(name):
    return {"type": "array", "items": {"$ref": f"#/definitions/train_{name}"}}


_NEEDED = "a value (or preset = \"...\")"
TRAIN = (
    Key("preset", "string", None, "a preset topology (" + ", ".join(f"`{n}`" for n in parameter_sets.available_trains())
        + "); the other keys given replace the preset's (a list such as `meshes` as a whole)", default_doc="none"),
    Key("characteristic_length", "number", doc="b_c [m]: deflections are in units of b_c", required=_NEEDED,
        valid_doc="> 0"),
    Key("input_gear", "string", doc="the gear the input torque acts on", required=_NEEDED),
    Key("input_torque", "number", doc="input torque [N m], in the global sense of rotation", required=_NEEDED,
        valid_doc="!= 0"),
    Key("output_gears", "list", doc="gears the load torques act on; their torques follow from the static balance",
        required=_NEEDED, type_doc="list of gear names", json=_NAMES),
    Key("output_shares", "list", None, "fraction of the input power taken off at each output gear",
        type_doc="numbers > 0 summing to 1", default_doc="equal shares"),
    Key("label", "string", "", "free text shown by `gearhbm info`", default_doc="none"),
    Key("gears", "list", doc="`[[train.gears]]` tables, keys below", required=_NEEDED, type_doc="list of tables",
        json=_tables("gear")),
    Key("shafts", "list", doc="`[[train.shafts]]` tables, keys below; every gear is on one shaft",
        required=_NEEDED, type_doc="list of tables", json=_tables("shaft")),
    Key("meshes", "list", doc="`[[train.meshes]]` tables, keys below; mesh 1 sets omega_c and Lambda. The "
        "train must be a tree: meshes + flexible shafts = rigid bodies - 1, all connected", required=_NEEDED,
        type_doc="list of tables", json=_tables("mesh")))
TRAIN_GEAR = (
    Key("name", "string", doc="name of the gear (used by shafts and meshes)", required="a value"),
    Key("teeth", "integer", doc="tooth count Z", required="a value", ge=1),
    Key("inertia", "number", doc="polar inertia [kg m^2]", required="a value", gt=0),
    Key("base_radius", "number", None, "base radius r_b [m] (give this or `module`)", gt=0, default_doc="none"),
    Key("module", "number", None, "module m [m]: r_b = Z m cos(alpha) / 2", gt=0, default_doc="none"),
    Key("pressure_angle", "number", 20.0, "pressure angle alpha [deg] (with `module`)", ge=0, lt=90))
TRAIN_SHAFT = (
    Key("name", "string", doc="name of the shaft", required="a value"),
    Key("gears", "list", doc="the gears on it, in axial order", required="a value", type_doc="list of gear names",
        json=_NAMES),
    Key("stiffness", "number", None, "torsional stiffness [N m/rad] of the segment `between` two of its gears, "
        "which makes them two rigid bodies joined by a spring (its twist is a coordinate of the model)",
        gt=0, default_doc="none (a rigid shaft)"),
    Key("damping", "number", 0.0, "torsional damping [N m s/rad] of that segment", ge=0),
    Key("between", "list", None, "two consecutive gears of `gears` the flexible segment joins",
        type_doc="2 gear names", default_doc="the shaft's two gears", json=_NAMES))
TRAIN_MESH = (
    Key("gears", "list", doc="[a, b], two gears of different rigid bodies; the base radii must be in the ratio "
        "of the tooth counts (1e-3 relative)", required="a value", type_doc="2 gear names", json=_NAMES),
    Key("stiffness", "number", doc="mean mesh stiffness [N/m]", required="a value", gt=0),
    Key("backlash", "number", doc="half backlash [m]", required="a value", gt=0),
    Key("stiffness_harmonics", "list", None, "harmonics h = 1..K of kappa(t) = k(t) / k_mean, at h (n Lambda t "
        "+ phase)", type_doc="list of `[cos, sin]`", default_doc="none (constant stiffness)",
        json=_HARMONIC_PAIRS),
    Key("contact_ratio", "number", None, "involute contact ratio eps instead of `stiffness_harmonics` (the "
        "rectangular wave of `[model]` contact-ratio tables)", gt=1, lt=2, default_doc="none"),
    Key("harmonics", "integer", 1, "K, harmonics of the contact-ratio wave kept", ge=1, le=64),
    Key("single_pair_ratio", "number", DEFAULT_SINGLE_PAIR_RATIO, "r = k_single / k_double of that wave", gt=0,
        le=1),
    Key("damping_ratio", "number", None, "zeta = c / (2 sqrt(k m_pair)), m_pair of the isolated pair (the "
        "paper's definition); give this or `damping`", ge=0, default_doc="none"),
    Key("damping", "number", None, "mesh damping c [N s/m]", ge=0, default_doc="none"),
    Key("phase", "number", 0.0, "mesh phase [rad of its own mesh cycle]; 0 for mesh 1"),
    Key("kind", "string", "external", "`external` or `internal` (a ring gear)", choices=MESH_KINDS))
TRAIN_PARTS = {"gears": TRAIN_GEAR, "shafts": TRAIN_SHAFT, "meshes": TRAIN_MESH}
TRAIN_PART_NAMES = {"gears": "gear", "shafts": "shaft", "meshes": "mesh"}     # [[train.gears]] -> train_gear
TRAIN_CONVENTION = "physical"

# Named parameters a [model] ``set`` table may not assign (the continuation names, not Lambda).
SET_EXCLUDED = ("Lambda", "Omega", "eps")


@dataclass(frozen=True)
class ModelSection:
    """[model] (and [gears]): where the dimensionless coefficients come from.

    ``source`` is ``"explicit"`` (every coefficient given), ``"preset"`` (a named parameter set,
    with dimensional ``overrides``), ``"gears"`` (a [gears] table of dimensional data) or
    ``"train"`` (a [train] topology). The last three convert with ``convention`` and
    ``omega_c`` and then apply ``dimensionless``.
    """

    source: str
    coefficients: dict = field(default_factory=dict)
    preset: str | None = None
    convention: str = "paper"
    omega_c: float | None = None
    overrides: dict = field(default_factory=dict)
    dimensionless: dict = field(default_factory=dict)
    gears: dict = field(default_factory=dict)
    train: dict = field(default_factory=dict)    # a [train] topology, normalized
    label: str = ""
    set: dict = field(default_factory=dict)      # named parameters assigned last (kappa = 0.1)

    PRESET_KEYS = PRESET_KEYS
    GEARS_KEYS = GEARS_KEYS

    @classmethod
    def from_dict(cls, model: dict, gears: dict | None, train: dict | None = None) -> "ModelSection":
        model = dict(model)
        label = v.string("model.label", model.pop("label")) if "label" in model else ""
        assigned = set_values("model.set", model.pop("set")) if "set" in model else {}
        if train is not None:
            sec = cls._parse_train(model, gears, train, label)
        else:
            sec = cls._parse(model, gears, label)
        return dataclasses.replace(sec, set=assigned) if assigned else sec

    @classmethod
    def _parse_train(cls, model: dict, gears: dict | None, train: dict, label: str) -> "ModelSection":
        if gears is not None:
            raise ConfigError("gears", gears, "absent when the study has a [train] topology (one or the other)")
        _no_coefficients(model)
        if "preset" in model:
            raise ConfigError("model.preset", model["preset"], "absent with a [train] section (use train.preset)")
        v.check_keys("model", model, tuple(k for k in GEARS_KEYS if k not in ("label", "set")))
        convention = model.get("convention", TRAIN_CONVENTION)
        if convention != TRAIN_CONVENTION:
            raise ConfigError("model.convention", convention, f'"{TRAIN_CONVENTION}" (the only convention of a '
                              '[train] topology: every mesh coordinate signed so that its static force is > 0)')
        values = train_values("train", train)
        return cls(source="train", train=values, label=label, **_conversion({**model, "convention": convention},
                                                                           (TRAIN_CONVENTION,)))

    @classmethod
    def _parse(cls, model: dict, gears: dict | None, label: str) -> "ModelSection":
        if gears is not None:
            v.table("gears", gears)
            _no_coefficients(model)
            v.check_keys("model", model, tuple(k for k in GEARS_KEYS if k not in ("label", "set")))
            return cls(source="gears", gears=gear_values("gears", gears), label=label, **_conversion(model))
        if "preset" in model:
            _no_coefficients(model)
            v.check_keys("model", model, tuple(k for k in PRESET_KEYS if k not in ("label", "set")))
            preset = v.string("model.preset", model["preset"])
            try:
                parameter_sets.gear_data(preset)        # unknown names fail here, with a suggestion
            except ArgumentError as err:
                raise renamed(err, {"preset": "model.preset"}) from None
            overrides = gear_values("model.overrides", v.table("model.overrides", model.get("overrides", {})))
            return cls(source="preset", preset=parameter_sets.canonical_name(preset), overrides=overrides,
                       label=label, **_conversion(model))
        for key in ("convention", "omega_c", "overrides", "dimensionless"):
            if key in model:
                raise ConfigError(f"model.{key}", model[key],
                                  'absent in an explicit model (it belongs with preset = "..." or [gears])')
        v.check_keys("model", model, DIMENSIONLESS_KEYS)
        if not model:
            raise ConfigError("model", {}, 'the dimensionless coefficients (stiffness, damping, force, '
                              'backlash, ...), preset = "al-shyyab-kahraman-2005", or a [gears] table')
        for key in DIMENSIONLESS:
            if key.required is not None and key.name not in model:
                raise ConfigError(f"model.{key.name}", None, key.required)
        return cls(source="explicit", coefficients=dimensionless_values("model", model), label=label)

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

    def params(self) -> ModelParams:
        """The dimensionless ModelParams this section describes (ConfigError if not physical)."""
        return model_params(self)


def _no_coefficients(model: dict) -> None:
    for key in model:
        if key in DIMENSIONLESS_KEYS:
            raise ConfigError(f"model.{key}", model[key], "a key of [model.dimensionless] when the model "
                              "comes from a preset or [gears] (dimensionless values replace the converted ones)")


def _conversion(model: dict, conventions=CONVENTIONS) -> dict:
    out = {"convention": v.string("model.convention", model.get("convention", "paper"), conventions)}
    if "omega_c" in model:
        out["omega_c"] = v.number("model.omega_c", model["omega_c"], gt=0)
    dim = v.table("model.dimensionless", model.get("dimensionless", {}))
    v.check_keys("model.dimensionless", dim, DIMENSIONLESS_KEYS)
    out["dimensionless"] = dimensionless_values("model.dimensionless", dim)
    return out


# --- model values --------------------------------------------------------------------------------
def mesh_ratio(name, value):
    """n = Z2/Z3 as it may appear in TOML: an integer, a float, "3/2" or [Z2, Z3]."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str, list)):
        raise ConfigError(name, value, 'a positive rational number such as 2, 1.5, "3/2" or [Z2, Z3]')
    if isinstance(value, list) and not (len(value) == 2 and all(v.is_int(x) for x in value)):
        raise ConfigError(name, value, "[Z2, Z3], two integer tooth numbers")
    try:
        fr = as_fraction(name, value)
    except ArgumentError as err:
        raise renamed(err, {}, prefix=name.rsplit(".", 1)[0]) from None
    # Normalize to the plain form the fraction reads back from, so equal ratios hash equally.
    return int(fr) if fr.denominator == 1 else f"{fr.numerator}/{fr.denominator}"


def train_values(prefix: str, d: dict) -> dict:
    """A [train] table type-checked and validated as a topology; normalized (defaults filled in).

    With ``preset`` the table is kept as written (the preset and the keys replacing its own);
    without, it is the train's plain data (:meth:`GearTrain.to_dict`), so equal trains hash equally.
    """
    v.table(prefix, d)
    keys = TRAIN if "preset" not in d else tuple(dataclasses.replace(k, required=None) for k in TRAIN)
    out = {k: x for k, x in parse_keys(prefix, keys, d).items() if k in d}
    for name, keys in TRAIN_PARTS.items():
        if name in out:
            items = out[name]
            if not all(isinstance(x, dict) for x in items):
                raise ConfigError(f"{prefix}.{name}", items, f"a list of tables ([[{prefix}.{name}]])")
            out[name] = [{k: x for k, x in parse_keys(f"{prefix}.{name}[{i}]", keys, item).items() if x is not None}
                         for i, item in enumerate(items)]
    if isinstance(out.get("output_gears"), list):
        out["output_gears"] = [v.string(f"{prefix}.output_gears", g) for g in out["output_gears"]]
    if isinstance(out.get("output_shares"), list):
        out["output_shares"] = v.numbers(f"{prefix}.output_shares", out["output_shares"])
    for i, mesh in enumerate(out.get("meshes", [])):
        if isinstance(mesh.get("stiffness_harmonics"), list):
            mesh["stiffness_harmonics"] = v.numbers(f"{prefix}.meshes[{i}].stiffness_harmonics",
                                                    mesh["stiffness_harmonics"])
    train = build_train(prefix, out)
    return out if "preset" in out else train.to_dict()


def gear_values(prefix: str, d: dict) -> dict:
    v.check_keys(prefix, d, GEAR_KEYS)
    return _values(prefix, d)


def dimensionless_values(prefix: str, d: dict) -> dict:
    return _values(prefix, d, scalars=("mesh_phase",))


def _values(prefix: str, d: dict, scalars=()) -> dict:
    """Parse a table of model values: mesh ratio, stiffness tables, scalars, numbers or lists."""
    out = {}
    for k, x in d.items():
        if k == "mesh_ratio":
            out[k] = mesh_ratio(f"{prefix}.{k}", x)
        elif k in scalars:
            out[k] = v.number(f"{prefix}.{k}", x)
        elif k in STIFFNESS_KEYS and isinstance(x, dict):
            out[k] = stiffness_table(f"{prefix}.{k}", x)
        elif k in HARMONIC_KEYS and isinstance(x, list) and len(x) > MAX_HARMONICS:
            # hbm.harmonics must be >= the number of harmonics, and it is at most MAX_HARMONICS
            raise ConfigError(f"{prefix}.{k}", f"{len(x)} harmonics", f"at most {MAX_HARMONICS} harmonics "
                              f"(hbm.harmonics must carry them and is at most {MAX_HARMONICS})")
        else:
            out[k] = v.numbers(f"{prefix}.{k}", x)
    return out


def stiffness_table(name: str, t: dict) -> dict:
    """{contact_ratio, harmonics, single_pair_ratio} with defaults filled (checked now)."""
    out = parse_keys(name, STIFFNESS_TABLE, t)
    try:
        contact_ratio_harmonics(out["contact_ratio"], out["harmonics"], out["single_pair_ratio"], field=name)
    except ArgumentError as err:
        raise renamed(err, {}, prefix=name) from None
    return out


def set_values(name: str, d: dict) -> dict:
    v.table(name, d)
    out = {}
    for k, x in d.items():
        if k in SET_EXCLUDED:
            raise ConfigError(f"{name}.{k}", x, "a model parameter (Lambda is the continuation "
                              "variable and eps is hbm.smoothing)")
        out[k] = v.number(f"{name}.{k}", x)
    return out
