"""Optimization study folders: ``study.toml`` with [design], [objective], [nlp] (and [grid]).

The [model], [hbm], [continuation], [stability] and [ni] sections mean what they mean in any
study; [continuation] is the range of the warm-start and verification branches and must contain
the band. The keys of the optimization sections are declared here (the reference in
docs/study_file.md is generated from them); outputs are written by ``gearhbm.study.optimization``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gearhbm.design.optimize import FORMULATIONS, HESSIANS, MEASURES, RESPONSES, DesignProblem, NlpOptions, Objective
from gearhbm.design.space import CONTACT_RATIO, DesignSpace, DesignVariable, design_from_baseline
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.io import sha256_text
from gearhbm.study import resources as res
from gearhbm.study.build import build_model
from gearhbm.study.config import StudyConfig, read_toml, study_path
from gearhbm.study.schema import Key, check_value, in_section, option_keys, parse_keys
from gearhbm.validation import check_keys, integer, number, string, table

OPT_SECTIONS = ("design", "objective", "nlp", "grid")
TRIED = "results/designs_tried.csv"


def _band(name, value, values):
    if not (isinstance(value, list) and len(value) == 2):
        raise ConfigError(name, value, "[Lambda_min, Lambda_max]")
    return number(name, value[0], gt=0), number(name, value[1], gt=0)


def _response(name, value, values):
    response = string(name, value, RESPONSES)
    if values["measure"] == "average" and response == "max":
        raise ConfigError(name, response, "p1_rms, p2_rms or weighted with measure = 'average'")
    return response


def _weights(name, value, values):
    if not isinstance(value, list):
        raise ConfigError(name, value, "a list of weights >= 0, one per mesh")
    return tuple(number(name, x, ge=0) for x in value)


OBJECTIVE = (
    Key("band", "list", doc="the Lambda band [Lambda_min, Lambda_max] the objective covers (inside the "
        "`[continuation]` range)", required="[Lambda_min, Lambda_max]", parse=_band, valid_doc="0 < min < max",
        json={"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}),
    Key("measure", "string", "peak", "`peak`: the largest response in the band; `average`: its mean",
        choices=MEASURES),
    Key("response", "string", "max", "`p1_rms`, `p2_rms`, `max` (the larger of the two, not with `average`) "
        "or `weighted` (by `weights`)", parse=_response, choices=RESPONSES),
    Key("weights", "list", (1.0, 1.0), "weights >= 0 of the mesh responses, one per mesh", parse=_weights,
        json={"type": "array", "items": {"type": "number", "minimum": 0}}),
    Key("rms_harmonics", "integer", 3, "harmonics in the rms (3 = the paper's)", ge=1, le=res.MAX_HARMONICS),
    Key("limits", "table", {}, '`{ p2_rms = 0.2 }`: peak limits (> 0) on another response',
        json={"type": "object", "additionalProperties": {"type": "number", "exclusiveMinimum": 0}}))

VARIABLE = (
    Key("name", "string", doc="a model parameter name or alias (as `continuation.parameter`), or "
        "`contact_ratio1` / `contact_ratio2`", required="a string"),
    Key("lower", "number", doc="lower bound (contact ratios: inside (1, 2))", required="a number"),
    Key("upper", "number", doc="upper bound", required="a number", valid_doc="> `lower`"),
    Key("initial", "number", None, "the first design", default_doc="the baseline model's value",
        valid_doc="in [lower, upper]"))

DESIGN = (
    Key("variables", "list", doc="the design variables, a list of tables "
        "`{ name, lower, upper[, initial] }`", required="a non-empty list of {name, lower, upper[, initial]}",
        json={"type": "array", "minItems": 1, "items": {"$ref": "#/definitions/design_variable"}}),
    Key("starts", "list", None, "multistart designs, one list of values per start (each is an NLP run)",
        default_doc="the initials", json={"type": "array", "items": {"type": "array", "items": {"type": "number"}}}))

GRID = (
    Key("variable", "string", None, "the design variable the reference grid runs over",
        default_doc="the first variable"),
    Key("points", "integer", 72, "grid points over [lower, upper] (`results/grid.csv`, "
        "`figures/grid_objective.png`)", ge=2, le=2000))

NLP = option_keys(NlpOptions, {
    "grid_points": ("fixed frequencies in the band (guards between the peaks)", ">= 2"),
    "track_peaks": "track the response peaks as NLP variables",
    "max_peaks": "tracked peaks per response",
    "peak_window": ("a tracked peak stays within this distance of its start", "> 0"),
    "max_iter": "IPOPT iterations per NLP", "tol": "IPOPT tolerance",
    "hessian": ("IPOPT Hessian (`exact` or a limited-memory approximation)", ", ".join(f"`{h}`" for h in HESSIANS)),
    "print_level": "IPOPT output level",
    "smoothing": ("clearance smoothing eps of the NLP model (peak tracking needs a continuous J_x); the "
                  "verification uses the exact model", ">= 0"),
    "trust_radius": ("first trust region, fraction of each design range", "(0, 1]"),
    "x_radius": "HB coefficients move at most `trust_radius * x_radius`",
    "max_outer": "trust-region NLPs per start",
    "min_radius": "smallest trust region", "max_radius": "the trust region grows (x2 per accepted step) up to this",
    "formulation": ("`grid`: HB at `grid_points` frequencies plus tracked peaks; `peaks`: tracked peaks only "
                    "(plus the two band ends)", ", ".join(f"`{f}`" for f in FORMULATIONS)),
    "peak_fraction": "`peaks`: track the peaks above this fraction of the largest",
    "warm_ds_max": "`peaks`: largest step of the coarse warm-start continuation",
    "warm_tol": "`peaks`: Newton tolerance of the warm-start continuation",
    "verify_rounds": "`peaks`: verifications (with model corrections between them)",
    "verify_tol": "`peaks`: accept when \\|verified - NLP\\| <= this * verified"},
    limits=res.NLP_LIMITS)


class OptimizationStudy:
    """A validated optimization study file."""

    def __init__(self, path: Path, data: dict):
        self.path = path
        data = dict(data)
        own = {k: table(k, data.pop(k)) for k in OPT_SECTIONS if k in data}
        self.base = StudyConfig.from_dict(data, path=path)
        for k in ("design", "objective"):
            if k not in own:
                raise ConfigError(k, None, f"a [{k}] section (optimization study)")
        self.objective = _objective(own["objective"])
        self.nlp = _nlp(own.get("nlp", {}))
        model = build_model(self.base)
        self.variables, self.starts = _design(own["design"], model)
        self.grid = _grid(own.get("grid"), self.variables)
        c = self.base.continuation
        lo, hi = self.objective.band
        if not (c.start <= lo and c.stop >= hi):
            raise ConfigError("continuation.start", [c.start, c.stop], f"a range containing objective.band [{lo}, {hi}]")
        self.raw = own
        self.config_hash = sha256_text(json.dumps({"base": self.base.to_dict(), "own": own}, sort_keys=True, default=str))

    def problem(self, smoothing: float | None = None) -> DesignProblem:
        from gearhbm.numerics.continuation import ContinuationOptions
        from gearhbm.numerics.hbm import HarmonicBalance
        h = self.base.hbm
        model = build_model(self.base, smoothing=smoothing)
        # The crossing correction is for the exact dead zone; a smoothed NLP model samples.
        hb = HarmonicBalance(model, harmonics=h.harmonics, time_points=h.time_points,
                             aft="sampled" if model.shape.smooth else h.aft)
        space = DesignSpace(model.layout, model.P(1.0), self.variables)
        c = self.base.continuation
        opts = c.make_options() if smoothing is None else ContinuationOptions(
            **{**c.options, "locate": False, "ds_max": max(c.options["ds_max"], 0.1)})
        return DesignProblem(hb, space, self.objective, self.nlp, continuation_range=(c.start, c.stop),
                             continuation_options=opts, stability=self.base.stability.make_options())


def _objective(d: dict) -> Objective:
    values = parse_keys("objective", OBJECTIVE, d)
    try:
        return Objective(**values)
    except ArgumentError as err:
        raise in_section(err, "objective", values) from None


def _nlp(d: dict) -> NlpOptions:
    check_keys("nlp", d, [k.name for k in NLP])
    defaults = {k.name: k.default for k in NLP}
    for key in NLP:             # types and counts checked; the values go to NlpOptions as written
        if key.name in d:
            check_value("nlp", key, d[key.name], {**defaults, **d})
    try:
        return NlpOptions(**d)
    except ArgumentError as err:
        raise in_section(err, "nlp", d) from None
    except TypeError as err:
        raise ConfigError("nlp", d, f"NlpOptions fields ({err})") from None


def _design(d: dict, model):
    check_keys("design", d, [k.name for k in DESIGN])
    vs = d.get("variables")
    if not (isinstance(vs, list) and vs):
        raise ConfigError("design.variables", vs, "a non-empty list of {name, lower, upper[, initial]}")
    P0 = model.P(1.0)
    out = []
    for i, v in enumerate(vs):
        f = f"design.variables[{i}]"
        table(f, v)
        check_keys(f, v, [k.name for k in VARIABLE])
        name = string(f"{f}.name", v.get("name"))
        lo = number(f"{f}.lower", v.get("lower"))
        hi = number(f"{f}.upper", v.get("upper"), gt=lo)
        if name in CONTACT_RATIO and not (1 < lo and hi < 2):
            raise ConfigError(f"{f}.lower", [lo, hi], "contact-ratio bounds inside (1, 2)")
        if name not in CONTACT_RATIO:
            try:
                model.layout.path(name, P0)
            except ArgumentError as err:
                raise ConfigError(f"{f}.name", name, err.valid) from None
        init = v.get("initial", design_from_baseline(model.layout, P0, name))
        init = number(f"{f}.initial", init)
        if not lo <= init <= hi:
            raise ConfigError(f"{f}.initial", init, f"a value in [{lo:g}, {hi:g}]")
        out.append(DesignVariable(name, lo, hi, init))
    starts = d.get("starts", [[v.initial for v in out]])
    if not (isinstance(starts, list) and starts):
        raise ConfigError("design.starts", starts, "a list of designs (lists of numbers)")
    for j, s in enumerate(starts):
        if not (isinstance(s, list) and len(s) == len(out)):
            raise ConfigError(f"design.starts[{j}]", s, f"a list of {len(out)} numbers")
        for k, (x, v) in enumerate(zip(s, out)):
            x = number(f"design.starts[{j}][{k}]", x)
            if not v.lower <= x <= v.upper:
                raise ConfigError(f"design.starts[{j}][{k}]", x, f"a value in [{v.lower:g}, {v.upper:g}]")
    return out, [np.array(s, dtype=float) for s in starts]


def _grid(d, variables):
    if d is None:
        return None
    check_keys("grid", d, [k.name for k in GRID])
    names = [v.name for v in variables]
    name = string("grid.variable", d.get("variable", names[0]), names)
    return name, integer("grid.points", d.get("points", 72), ge=2, le=2000)


def load_optimization(directory) -> OptimizationStudy:
    path = study_path(directory)
    return OptimizationStudy(path.resolve(), read_toml(path))


def is_optimization_study(directory) -> bool:
    try:
        return "design" in read_toml(study_path(directory))
    except ConfigError:
        return False
