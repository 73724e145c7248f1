"""The model a study describes: ModelParams from a [model] section, and the GearTrainModel.

Errors of the model layer (a negative backlash, a mesh stiffness that goes negative) are
re-issued under the study-file key the user wrote (``model.overrides.backlash``).
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model import parameter_sets
from gearhbm.model.equations import GearTrainModel, ParameterLayout, Shape
from gearhbm.model.gears import GearData
from gearhbm.model.params import ModelParams
from gearhbm.model.stiffness import contact_ratio_harmonics
from gearhbm.model.train import GearTrain
from gearhbm.study.schema import renamed

STIFFNESS_KEYS = ("mesh1_stiffness", "mesh2_stiffness")
REQUIRED_GEAR_DATA = ("base_radius", "inertia", "mesh_stiffness", "torque", "characteristic_length", "backlash")
_MODEL_NAMES = ("stiffness", "damping", "force", "backlash", "mesh1_stiffness", "mesh2_stiffness",
                "mesh_ratio", "mesh_phase", "force1_harmonics", "force2_harmonics")


def model_params(sec) -> ModelParams:
    """The dimensionless ModelParams of a ModelSection (ConfigError if not physical)."""
    if sec.source == "explicit":
        p = explicit_params(sec.coefficients, "model")
    elif sec.source == "train":
        try:
            p = build_train("train", sec.train).to_model(convention=sec.convention, omega_c=sec.omega_c)
        except ArgumentError as err:
            raise train_error(err, "train") from None
        if sec.dimensionless:
            p = apply_dimensionless(p, sec.dimensionless)
    else:
        if sec.source == "preset":
            prefix = "model.overrides"
            try:
                data = parameter_sets.gear_data(sec.preset, **resolve_stiffness(sec.overrides))
            except ArgumentError as err:
                raise renamed(err, {k: f"{prefix}.{k}" for k in sec.overrides}, "gears") from None
        else:
            prefix = "gears"
            try:
                data = GearData(**resolve_stiffness(sec.gears))
            except TypeError as err:            # a required field is missing
                missing = [k for k in REQUIRED_GEAR_DATA if k not in sec.gears]
                raise ConfigError(f"gears.{missing[0] if missing else '?'}", None,
                                  f"a value (required gear data: {', '.join(missing)})") from err
            except ArgumentError as err:
                raise renamed(err, {k: f"{prefix}.{k}" for k in sec.gears}, "gears") from None
        try:
            p = data.to_model(convention=sec.convention, omega_c=sec.omega_c)
        except ArgumentError as err:
            keys = sec.overrides if sec.source == "preset" else sec.gears
            raise renamed(err, {k: f"{prefix}.{k}" for k in keys}, "model") from None
        if sec.dimensionless:
            p = apply_dimensionless(p, sec.dimensionless)
    p = apply_set(p, sec.set)
    if sec.label:
        p = p.replace(label=sec.label)
    return p


def build_train(prefix: str, values: dict) -> GearTrain:
    """The GearTrain of a type-checked [train] table (a preset with its replaced keys, or the
    whole topology); a ConfigError names the field (``train.meshes[2].gears``)."""
    values = dict(values)
    try:
        if "preset" in values:
            base = parameter_sets.gear_train(values.pop("preset")).to_dict()
            if "output_gears" in values:            # the preset's shares belong to its own outputs
                base.pop("output_shares", None)
            values = {**base, **values}
        return GearTrain.from_dict(values, prefix=prefix)
    except ArgumentError as err:
        raise train_error(err, prefix) from None


def train_error(err: ArgumentError, prefix: str) -> ConfigError:
    """A GearTrain error under its study-file field (its fields already read ``train.meshes[2].gears``)."""
    root = err.field.split(".")[0].split("[")[0]
    return ConfigError(err.field if root in (prefix, "model") else f"{prefix}.{err.field}", err.value, err.valid)


def resolve_stiffness(d: dict) -> dict:
    """A copy of `d` with contact-ratio tables replaced by their [cos, sin] harmonics."""
    out = dict(d)
    for k in STIFFNESS_KEYS:
        if isinstance(out.get(k), dict):
            t = out[k]
            out[k] = contact_ratio_harmonics(t["contact_ratio"], t["harmonics"], t["single_pair_ratio"])
    return out


def apply_set(p: ModelParams, values: dict, prefix: str = "model.set") -> ModelParams:
    """Assign named parameters (kappa, b1, phase, W12, damping_scale, ...) of the flat vector."""
    if not values:
        return p
    layout = ParameterLayout(Shape.of(p, smooth=False))
    P = layout.pack(p)
    for k, v in values.items():
        try:
            base, d = layout.path(k, P)
        except ArgumentError as err:
            raise ConfigError(f"{prefix}.{k}", v, err.valid) from None
        P = base + v * d
    try:
        return layout.unpack(P, p)
    except ArgumentError as err:
        raise ConfigError(prefix, values, f"a physical model ({err})") from None


def explicit_params(c: dict, prefix: str) -> ModelParams:
    """ModelParams of explicit dimensionless coefficients (the keys of [model])."""
    W = c["stiffness"]
    n = len(W) if isinstance(W, list) else 0
    for key in ("mesh2_stiffness", "force2_harmonics"):
        if n == 1 and key in c:
            raise ConfigError(f"{prefix}.{key}", c[key], "no such key: the model has one mesh (1x1 stiffness)")
    c = resolve_stiffness(c)
    ks = [c.get("mesh1_stiffness", []), c.get("mesh2_stiffness", [])][: max(n, 1)]
    fh = [c.get("force1_harmonics", []), c.get("force2_harmonics", [])][: max(n, 1)]
    mapping = {k: f"{prefix}.{k}" for k in _MODEL_NAMES}
    mapping.update({"mesh_stiffness": f"{prefix}.mesh1_stiffness", "force_harmonics": f"{prefix}.force1_harmonics"})
    try:
        return ModelParams(stiffness=W, damping=c["damping"], force=c["force"], backlash=c["backlash"],
                           mesh_stiffness=ks, force_harmonics=fh, mesh_ratio=c.get("mesh_ratio", 1),
                           mesh_phase=c.get("mesh_phase", 0.0), label="explicit dimensionless model")
    except ArgumentError as err:
        raise renamed(err, mapping) from None


def apply_dimensionless(p: ModelParams, d: dict) -> ModelParams:
    """Replace coefficients of a converted model by the [model.dimensionless] values."""
    d = resolve_stiffness(d)
    changes = {}
    for key in ("stiffness", "damping", "force", "backlash", "mesh_ratio", "mesh_phase"):
        if key in d:
            changes[key] = d[key]
    for group, names, current in (("mesh_stiffness", STIFFNESS_KEYS, p.mesh_stiffness),
                                  ("force_harmonics", ("force1_harmonics", "force2_harmonics"), p.force_harmonics)):
        if any(k in d for k in names):
            changes[group] = [d.get(names[i], current[i]) for i in range(p.n_mesh)]
    try:
        return p.replace(**changes)
    except ArgumentError as err:
        raise renamed(err, {k: f"model.dimensionless.{k}" for k in d}, "model") from None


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


def build_params(cfg) -> ModelParams:
    """The ModelParams of a StudyConfig."""
    return cfg.params()


def build_model(cfg, smoothing: float | None = None):
    """The GearTrainModel of a study (smoothing defaults to hbm.smoothing)."""
    return GearTrainModel(cfg.params(), smoothing=cfg.hbm.smoothing if smoothing is None else smoothing)


def check_parameter_range(p: ModelParams, parameter: str, start: float, stop: float, smooth: bool,
                          samples: int = 9) -> None:
    """The model stays physical over a continuation range of a model parameter.

    Every parameter enters the model linearly, so the smallest mesh stiffness and backlash over
    the range are at its ends; the ends and a few points between them (for the eigenvalues of
    W) are built as ModelParams, whose checks are the model's own. ConfigError names the end
    (``continuation.start`` or ``.stop``) and the range where the model is valid.
    """
    layout = ParameterLayout(Shape.of(p, smooth=smooth))
    base, d = layout.path(parameter, layout.pack(p))
    points = [start + (stop - start) * i / (samples - 1) for i in range(samples)]
    for value in [start, stop] + points[1:-1]:
        problem = _problem(layout, base + value * d, p)
        if problem is not None:
            field = "continuation.start" if abs(value - start) <= abs(value - stop) else "continuation.stop"
            good = _valid_part(layout, base, d, p, start, stop)
            raise ConfigError(field, value, f"a {parameter} where the model is physical ({problem}){good}")


def _problem(layout, P, template) -> str | None:
    try:
        q = layout.unpack(P, template)
    except ArgumentError as err:
        return f"{err.field}: {err.valid}"
    bad = damping_problem(q)
    return None if bad is None else f"model.damping: {bad}"


def _valid_part(layout, base, d, p, start, stop, samples: int = 65) -> str:
    """``; within this range it holds on [a, b]``: the longest valid run of the sampled range."""
    best, run = None, None
    for i in range(samples):
        x = start + (stop - start) * i / (samples - 1)
        if _problem(layout, base + x * d, p) is None:
            run = (run[0], x) if run else (x, x)
            if best is None or run[1] - run[0] > best[1] - best[0]:
                best = run
        else:
            run = None
    return f"; within this range it holds on [{best[0]:.4g}, {best[1]:.4g}]" if best else ""


def damping_problem(p: ModelParams) -> str | None:
    """Why the damping of `p` is not physical (a negative diagonal C_ii), or None."""
    diag = np.diag(p.damping)
    if np.any(diag < 0):
        return f"diagonal entries C_ii = 2 zeta_ii omega_ii >= 0 (C_ii = {', '.join(f'{c:g}' for c in diag)})"
    return None


def check_damping(p: ModelParams, sec) -> None:
    """A negative damping is refused like a negative damping ratio (under the key that set it)."""
    problem = damping_problem(p)
    if problem is None:
        return
    if sec.source == "explicit" and not any(k.startswith("C") or k == "damping_scale" for k in sec.set):
        raise ConfigError("model.damping", p.damping.tolist(), problem)
    if "damping" in sec.dimensionless:
        raise ConfigError("model.dimensionless.damping", p.damping.tolist(), problem)
    raise ConfigError("model.set", dict(sec.set), problem)
