"""The [continuation] section of a study file: the branch to follow, how it starts, and the
pseudo-arclength step control.

Its option keys are the fields of ContinuationOptions (the library class is the one source of
names, defaults and ranges). Keys added after studies were committed (``start_from``,
``reversal``) are left out of the normalized table at their defaults, so the config hashes of
those studies stay the same.
"""
from __future__ import annotations

import re
from dataclasses import field

from gearhbm import validation as v
from gearhbm.errors import ConfigError
from gearhbm.numerics.continuation import START_FROM, ContinuationOptions
from gearhbm.study import resources as res
from gearhbm.study.schema import (Key, build_options, keys_to_dict, option_keys, options_to_dict, parse_keys,
                                  section)

LAMBDA_NAMES = ("Lambda", "Omega")


# The forms of a continuation parameter's name (which of them the model has is checked with it).
PARAMETER_NAME = re.compile(r"^(Lambda|Omega|eps|phase|gamma|Gamma|mesh_phase|b|backlash|kappa|damping_scale|"
                            r"load_scale|[WC][1-9][1-9]|[bf][1-9]|f[1-9]_[cs][1-9][0-9]*|k[1-9]_[cs][1-9][0-9]*)$")
PARAMETER_EXAMPLES = ("Lambda", "Omega", "phase", "mesh_phase", "backlash", "kappa", "damping_scale",
                      "load_scale", "W11", "W12", "W21", "W22", "C11", "C12", "C21", "C22", "b1", "b2", "f1", "f2")


def _stop(name, value, values):
    stop = v.number(name, value, gt=0 if values["parameter"] in LAMBDA_NAMES else None)
    if stop == values["start"]:
        raise ConfigError(name, stop, f"a value different from start = {values['start']:g} (below it the "
                          "branch runs downward)")
    return stop


def _continuation_lambda(name, value, values):
    if values["parameter"] in LAMBDA_NAMES:
        raise ConfigError(name, value, "absent when the continuation parameter is Lambda itself")
    return v.number(name, value, gt=0)


CONTINUATION_OPTIONS = option_keys(ContinuationOptions, {
    "ds": ("initial arclength step", "[`ds_min`, `ds_max`]"),
    "ds_min": ("smallest step. Below it the branch ends with status `step_too_small` and keeps its points", "> 0"),
    "ds_max": ("largest step", "> `ds_min`"),
    "max_steps": ("limit on accepted steps", ">= 1"),
    "tol": ("Newton tolerance on the scaled HB residual", "(0, 1e-3]"),
    "max_newton": ("iterations per corrector call", ">= 1"),
    "newton_fast": ("the step grows below this many iterations", ">= 1"),
    "newton_slow": ("the step shrinks above this many iterations", ">= 1"),
    "max_angle": ("largest angle (degrees) between successive tangents", "(0, 90]"),
    "corrector": ('`"newton"` (damped Newton), `"rootfinder"` (casadi.rootfinder) or `"ipopt"` (casadi.nlpsol)',
                  "`newton`, `rootfinder`, `ipopt`"),
    "locate": "refine special points; false only brackets them (the point before the change, `located = 0`)",
    "locate_tol": ("width of the final bracket, on the arclength, of a located special point", "(0, 1]"),
    "reversal": ("how far the branch may run back past `start` before it ends (`left_range`), as a fraction of "
                 "the range \\|stop - start\\| (NLvib's reversal allowance). 0: it ends at its first step behind "
                 "the start. A branch that starts on an overhang may need it to turn back and come forward "
                 "past the fold", "[0, 1]")},
    limits={"max_newton": res.max_newton_key},
    omit_default=("reversal",))         # newer than the first study files: their hashes stay


@section("continuation", (
    Key("parameter", "string", "Lambda", "the continuation parameter: `Lambda`, `kappa`, `phase`, `b1`, `f1`, "
        "`W12`, `C11`, `damping_scale`, `load_scale`, ...", valid_doc="`Lambda` or any model parameter"),
    Key("start", "number", doc="start of the range", required="a number (the parameter range is required)",
        gt=lambda d: 0 if d["parameter"] in LAMBDA_NAMES else None, valid_doc="> 0 for Lambda"),
    Key("stop", "number", doc="end of the range. Below `start`, the branch runs downward from `start`",
        required="a number (the parameter range is required)", parse=_stop, valid_doc="!= `start` (> 0 for Lambda)"),
    Key("Lambda", "number", None, "the fixed mesh frequency. Required when `parameter` is not Lambda, and not "
        "allowed when it is", parse=_continuation_lambda, valid_doc="> 0"),
    Key("start_from", "string", "static", 'the initial guess at `start`: `"static"`, the static equilibrium '
        '(Newton then finds the solution nearest the linear limit); `"ni"`, the steady state that numerical '
        "integration from rest reaches at `start` (the default integration settings: 300 transient "
        "periods from rest), so that the branch is the one a test rig meets there. `\"ni\"` only when `parameter` is "
        "Lambda; the manifest's hbm info `start` records the start used and its residual",
        choices=START_FROM, omit_default=True)),
    extra=tuple(k.name for k in CONTINUATION_OPTIONS),
    accepted=("start", "stop", "parameter", "Lambda", "start_from"))
class ContinuationSection:
    """[continuation]: the branch to follow and the pseudo-arclength step control.

    ``options`` holds every ContinuationOptions field (defaults filled in).
    """

    options: dict = field(default_factory=dict)
    OPTIONS = CONTINUATION_OPTIONS

    @classmethod
    def from_dict(cls, d: dict) -> "ContinuationSection":
        v.check_keys("continuation", d, cls.ALL_KEYS)
        for key in cls.FIELDS:              # the range first, before the parameter's name
            if key.required is not None and key.name not in d:
                raise ConfigError(f"continuation.{key.name}", None, key.required)
        own = {k: x for k, x in d.items() if k in cls.KEYS}
        values = parse_keys("continuation", cls.FIELDS, own, check=False)
        if not PARAMETER_NAME.match(values["parameter"]):
            raise ConfigError("continuation.parameter", values["parameter"], "a model parameter name such as "
                              "Lambda, kappa, phase, b1, f1, W12, C11, damping_scale, load_scale"
                              + v.suggest(values["parameter"], PARAMETER_EXAMPLES))
        if values["parameter"] not in LAMBDA_NAMES and values["Lambda"] is None:
            raise ConfigError("continuation.Lambda", None,
                              f"a mesh frequency > 0 (fixed while {values['parameter']} is continued)")
        opts = build_options("continuation", ContinuationOptions, cls.OPTIONS,
                             {k: x for k, x in d.items() if k not in cls.KEYS})
        return cls(**values, options=opts)

    def to_dict(self) -> dict:
        return {**keys_to_dict(self.FIELDS, self), **options_to_dict(self.OPTIONS, self.options)}

    def make_options(self) -> ContinuationOptions:
        """The ContinuationOptions of this section."""
        return ContinuationOptions(**self.options)


