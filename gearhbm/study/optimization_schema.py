"""Optimization study folders: ``study.toml`` with [design], [objective], [nlp] (and [grid]).

    gearhbm optimize DIR [--force] [--quiet]

The [model], [hbm], [continuation], [stability] and [ni] sections mean what they mean in a
study (docs/study_file.md; config.py validates them); [continuation] is the range of the
warm-start and verification branches and must contain the band. The optimization sections:

    [design]
    variables = [{ name = "phase", lower = 0.0, upper = 6.2832, initial = 0.0 }]  # any P name/alias,
                                                 # or contact_ratio1 / contact_ratio2
    starts = [[0.0], [3.1416]]                   # multistart designs (default: the initials)
    [objective]
    band = [0.5, 1.7]; measure = "peak"; response = "max"; weights = [1, 1]; limits = {}
    [nlp]                                        # NlpOptions fields
    [grid]                                       # optional reference: a grid over one variable
    variable = "phase"; points = 72

Outputs: results/designs_tried.csv (one row per start, written as it goes; a rerun skips starts
recorded with the same config hash), results/response_before_after.csv, results/grid.csv,
figures/before_after.png, figures/grid_objective.png, manifest.json.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

from gearhbm.study.config import StudyConfig, _check_keys, _number, _integer, _string, _table, build_model
from gearhbm.design.space import CONTACT_RATIO, DesignSpace, DesignVariable, design_from_baseline
from gearhbm.errors import ConfigError
from gearhbm.io import sha256_text
from gearhbm.design.optimize import DesignProblem, MEASURES, NlpOptions, Objective, RESPONSES

OPT_SECTIONS = ("design", "objective", "nlp", "grid")
TRIED = "results/designs_tried.csv"


class OptimizationStudy:
    """A validated optimization study file."""

    def __init__(self, path: Path, data: dict):
        self.path = path
        data = dict(data)
        own = {k: _table(k, data.pop(k)) for k in OPT_SECTIONS if k in data}
        self.base = StudyConfig.from_dict(data, path=path)
        params = self.base.params()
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
        del params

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
    _check_keys("objective", d, ("band", "measure", "response", "weights", "rms_harmonics", "limits"))
    band = d.get("band")
    if not (isinstance(band, list) and len(band) == 2):
        raise ConfigError("objective.band", band, "[Lambda_min, Lambda_max]")
    band = (_number("objective.band", band[0], gt=0), _number("objective.band", band[1], gt=0))
    measure = _string("objective.measure", d.get("measure", "peak"), MEASURES)
    response = _string("objective.response", d.get("response", "max"), RESPONSES)
    if measure == "average" and response == "max":
        raise ConfigError("objective.response", response, "p1_rms, p2_rms or weighted with measure = 'average'")
    w = d.get("weights", [1.0, 1.0])
    if not isinstance(w, list):
        raise ConfigError("objective.weights", w, "a list of weights >= 0, one per mesh")
    limits = _table("objective.limits", d.get("limits", {}))
    return Objective(band=band, measure=measure, response=response,
                     weights=tuple(_number("objective.weights", x, ge=0) for x in w),
                     rms_harmonics=_integer("objective.rms_harmonics", d.get("rms_harmonics", 3), ge=1),
                     limits={k: v for k, v in limits.items()})


def _nlp(d: dict) -> NlpOptions:
    import dataclasses
    names = [f.name for f in dataclasses.fields(NlpOptions)]
    _check_keys("nlp", d, names)
    try:
        return NlpOptions(**d)
    except TypeError as err:
        raise ConfigError("nlp", d, f"NlpOptions fields ({err})") from None


def _design(d: dict, model):
    _check_keys("design", d, ("variables", "starts"))
    vs = d.get("variables")
    if not (isinstance(vs, list) and vs):
        raise ConfigError("design.variables", vs, "a non-empty list of {name, lower, upper[, initial]}")
    P0 = model.P(1.0)
    out = []
    for i, v in enumerate(vs):
        f = f"design.variables[{i}]"
        _table(f, v)
        _check_keys(f, v, ("name", "lower", "upper", "initial"))
        name = _string(f"{f}.name", v.get("name"))
        lo = _number(f"{f}.lower", v.get("lower"))
        hi = _number(f"{f}.upper", v.get("upper"), gt=lo)
        if name in CONTACT_RATIO and not (1 < lo and hi < 2):
            raise ConfigError(f"{f}.lower", [lo, hi], "contact-ratio bounds inside (1, 2)")
        if name not in CONTACT_RATIO:
            try:
                model.layout.path(name, P0)
            except ConfigError as err:
                raise ConfigError(f"{f}.name", name, err.valid) from None
        init = v.get("initial", design_from_baseline(model.layout, P0, name))
        init = _number(f"{f}.initial", init)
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
            x = _number(f"design.starts[{j}][{k}]", x)
            if not v.lower <= x <= v.upper:
                raise ConfigError(f"design.starts[{j}][{k}]", x, f"a value in [{v.lower:g}, {v.upper:g}]")
    return out, [np.array(s, dtype=float) for s in starts]


def _grid(d, variables):
    if d is None:
        return None
    _check_keys("grid", d, ("variable", "points"))
    names = [v.name for v in variables]
    name = _string("grid.variable", d.get("variable", names[0]), names)
    return name, _integer("grid.points", d.get("points", 72), ge=2, le=2000)


def load_optimization(directory) -> OptimizationStudy:
    path = Path(directory)
    path = path / "study.toml" if path.is_dir() else path
    if not path.is_file():
        raise ConfigError("study file", str(path), "an existing study.toml (or a folder holding one)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "unparsable", f"valid TOML ({err})") from None
    return OptimizationStudy(path.resolve(), data)


def is_optimization_study(directory) -> bool:
    path = Path(directory)
    path = path / "study.toml" if path.is_dir() else path
    try:
        return "design" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return False
