"""The computation sections of a study file: [study], [hbm], [stability], [ni], [figures],
[verification] and [subharmonics] ([continuation] is in ``gearhbm.study.continuation_section``).
Each declares its keys once (``gearhbm.study.schema``).

The option keys of [continuation], [stability] and [ni] are the fields of ContinuationOptions,
FloquetOptions and IntegrationOptions: the library class is the one source of names, defaults
and ranges; the declarations here add the doc text of the study-file reference.
"""
from __future__ import annotations

from dataclasses import field

import numpy as np

from gearhbm import validation as v
from gearhbm.errors import ConfigError
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.integrate import IntegrationOptions
from gearhbm.study import resources as res
from gearhbm.study.continuation_section import LAMBDA_NAMES, ContinuationSection
from gearhbm.study.hbm_section import HbmSection  # noqa: F401 (the [hbm] section, re-exported)
from gearhbm.study.schema import Key, build_options, keys_to_dict, option_keys, options_to_dict, parse_keys, section

STUDY_KINDS = ("single", "cases", "bifurcation")
FIGURE_KINDS = ("rms", "mean", "harmonics")
FIGURE_IDS = ("rms", "mean", "harmonics_p1", "harmonics_p2", "bifurcation")
FIGURE_FORMATS = ("png", "pdf", "svg")
SWEEPS = ("up", "down", "both")


@section("study", (
    Key("name", "string", "", "short name (the figure title)"),
    Key("description", "string", "", "one line shown by `gearhbm list`"),
    Key("reference", "string", "", "what the study reproduces (paper, figure)"),
    Key("kind", "string", "single", '`"single"` (one branch), `"cases"` (with `[[cases]]` or `[grid]`), '
        '`"bifurcation"` (with `[bifurcation]`). Left out, the sections decide; given, it must agree with them',
        choices=STUDY_KINDS, default_doc="implied")))
class StudySection:
    """[study]: free text describing the study (not part of any computation hash)."""

    @classmethod
    def from_dict(cls, d: dict) -> "StudySection":
        return cls(**parse_keys("study", cls.FIELDS, d))

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)


STABILITY_OPTIONS = option_keys(FloquetOptions, {
    "method": ('`"rk4"` (fixed-step RK4, fast) or `"cvodes"` (adaptive reference)', "`rk4`, `cvodes`"),
    "steps": ("RK4 steps per mesh cycle (the excitation period of period-1 motions)", ">= 4"),
    "jit": "compile the RK4 function with the C compiler (about 0.7 s once, then about 8 times faster)",
    "rtol": ("cvodes relative tolerance", "(0, 1e-2)"), "atol": ("cvodes absolute tolerance", "> 0"),
    "unstable_tol": ("unstable when max \\|mu\\| > 1 + `unstable_tol`", "> 0"),
    "liouville_tol": ("accuracy guard on \\|prod(mu) - exp(-tr(C) T)\\| / exp(-tr(C) T)", "> 0"),
    "cvodes_method": ("cvodes multistep method", "`adams`, `bdf`"),
    "max_num_steps": ("cvodes step limit per period", ">= 100"),
    "slope": ("how RK4 samples g'(p) at its stages (`auto`: average for the exact dead zone and small "
              "smoothing, sample otherwise)", "`auto`, `sample`, `average`"),
    "refine": "double the RK4 steps at low Lambda (the excitation period is long there), so that a step "
              "resolves the fastest linear mode",
    "threads": ("threads that compute the multipliers of a branch's points (one batched call; 0 = one per core, "
                "or cores / N in each worker of `--jobs N`, or the `GEARHBM_THREADS` environment variable); "
                "the numbers do not depend on it", f"0..{res.MAX_THREADS}")},
    limits={"threads": res.threads_key, "steps": res.rk4_steps_key, "max_num_steps": res.step_limit_key})


@section("stability", (
    Key("enabled", "boolean", True, "false: no stability (the `stable` column is -1, there are no multiplier "
        "columns)"),), extra=tuple(k.name for k in STABILITY_OPTIONS))
class StabilitySection:
    """[stability]: Floquet multipliers of every branch point. ``options``: FloquetOptions fields."""

    options: dict = field(default_factory=dict)
    OPTIONS = STABILITY_OPTIONS

    @classmethod
    def from_dict(cls, d: dict) -> "StabilitySection":
        v.check_keys("stability", d, cls.ALL_KEYS)
        values = parse_keys("stability", cls.FIELDS, {k: x for k, x in d.items() if k == "enabled"}, check=False)
        opts = build_options("stability", FloquetOptions, cls.OPTIONS, {k: x for k, x in d.items() if k != "enabled"})
        return cls(**values, options=opts)

    def to_dict(self) -> dict:
        return {**keys_to_dict(self.FIELDS, self), **self.options}

    def make_options(self) -> FloquetOptions | None:
        """The FloquetOptions, or None when stability is disabled."""
        return FloquetOptions(**self.options) if self.enabled else None


NI_OPTIONS = option_keys(IntegrationOptions, {
    "rtol": ("CVODES relative tolerance", "(0, 1e-3]"), "atol": ("CVODES absolute tolerance", "> 0"),
    "transient_periods": ("excitation periods integrated and discarded at each frequency (the most, with "
                          "`settle_tol` > 0)", ">= 0"),
    "max_period": ("largest period multiple detected on the Poincare map", "1..256"),
    "period_tol": ("tolerance of the period test, relative to the state scale", "(0, 1)"),
    "record_periods": ("recorded window when no period <= `max_period` is found", ">= 1"),
    "samples_per_period": ("time samples per period in the recorded window", ">= 2 max(harmonics, rms_harmonics) + 1"),
    "harmonics": ("harmonics of w0 whose amplitudes are written (`p1_A1`...)", ">= 1"),
    "rms_harmonics": ("harmonics in the rms (3 = the paper's)", ">= 1", "`hbm.rms_harmonics`"),
    "rms_orders": ("what the rms sums, as `hbm.rms_orders`", "`mesh`, `fundamental`", "`hbm.rms_orders`"),
    "method": ("CVODES multistep method (the problem is not stiff)", "`adams`, `bdf`"),
    "max_steps": ("CVODES step limit between two output points", ">= 100"),
    "settle_tol": ("adaptive transient: stop once the Poincare map has settled, the estimated distance of its "
                   "last sample from the limit (geometric tail of the period-m differences) <= `settle_tol` x the "
                   "state scale; `transient_periods` is then the maximum (a motion that never settles runs all "
                   "of it). 0 = the fixed transient; 5e-8 was measured on the Fig. 2 sweeps (1.4x faster per point, rms "
                   "within 1.6e-6)", "0 or (0, `period_tol`]")},
    limits={"harmonics": res.ni_harmonics_key, "rms_harmonics": res.ni_harmonics_key,
            "max_steps": res.step_limit_key},
    omit_default=("rms_orders", "settle_tol"))   # newer than the first study files: their hashes stay


def _ni_step(name, value, values):
    step = v.number(name, value, gt=0)
    start, stop = values["start"], values["stop"]
    if (stop - start) / step > 100000:
        raise ConfigError(name, step, f">= (stop - start) / 100000 = {(stop - start) / 1e5:g}")
    return step


@section("ni", (
    Key("sweep", "string", "both", "sweep directions (`results/sweep_up.csv`, `results/sweep_down.csv`)",
        choices=SWEEPS),
    Key("start", "number", None, "lowest Lambda. Required when the continuation parameter is not Lambda", gt=0,
        default_doc="the low end of the continuation range"),
    Key("stop", "number", None, "highest Lambda", gt=lambda d: d["start"], default_doc="its high end",
        valid_doc="> `start`"),
    Key("step", "number", 0.01, "grid spacing. The grid holds both ends, `round((stop - start) / step) + 1` "
        "points", parse=_ni_step, valid_doc="> 0"),
    Key("smoothing", "number", 0.0, "dead-zone smoothing of the integrated model (0 = exact, the reference)",
        ge=0)), extra=tuple(k.name for k in NI_OPTIONS), accepted=("start", "stop", "sweep", "step", "smoothing"))
class NiSection:
    """[ni]: numerical-integration frequency sweeps (the reference). Absent: no NI.

    ``options`` holds every IntegrationOptions field (defaults filled in; ``rms_harmonics``
    defaults to hbm.rms_harmonics so HBM and NI rms mean the same).
    """

    options: dict = field(default_factory=dict)
    OPTIONS = NI_OPTIONS

    @classmethod
    def from_dict(cls, d: dict, cont: ContinuationSection, hbm: HbmSection) -> "NiSection":
        v.check_keys("ni", d, cls.ALL_KEYS)
        if cont.parameter not in LAMBDA_NAMES and not ("start" in d and "stop" in d):
            raise ConfigError("ni.start", d.get("start"), "a Lambda range (ni.start and ni.stop): "
                              "the sweeps are in Lambda, the continuation is not")
        values = parse_keys("ni", cls.FIELDS, {k: x for k, x in d.items() if k in cls.KEYS},
                            {"start": min(cont.start, cont.stop), "stop": max(cont.start, cont.stop)},
                            check=False)
        opts = build_options("ni", IntegrationOptions, cls.OPTIONS,
                             {k: x for k, x in d.items() if k not in cls.KEYS},
                             overrides={"rms_harmonics": hbm.rms_harmonics, "rms_orders": hbm.rms_orders})
        return cls(**values, options=opts)

    def to_dict(self) -> dict:
        return {**keys_to_dict(self.FIELDS, self), **options_to_dict(self.OPTIONS, self.options)}

    @property
    def directions(self) -> tuple:
        return ("up", "down") if self.sweep == "both" else (self.sweep,)

    def grid(self) -> np.ndarray:
        """Lambda values of the sweep, ascending, start and stop included."""
        n = max(int(round((self.stop - self.start) / self.step)), 1)
        # Rounded to 12 digits so the grid (and the CSV) does not carry accumulated float error.
        return np.round(np.linspace(self.start, self.stop, n + 1), 12)

    def make_options(self) -> IntegrationOptions:
        """The IntegrationOptions of this section."""
        return IntegrationOptions(**self.options)


def _figure_kinds(name, kinds, values):
    if not isinstance(kinds, list):
        raise ConfigError(name, kinds, f"a list drawn from {list(FIGURE_KINDS)}")
    for k in kinds:
        v.string(name, k, FIGURE_KINDS)
    return tuple(dict.fromkeys(kinds))


def _figure_names(name, names, values):
    v.check_keys(name, v.table(name, names), FIGURE_IDS)
    for k, x in names.items():
        if not isinstance(x, str) or not x or any(c in x for c in "/\\:") or x.startswith("."):
            raise ConfigError(f"{name}.{k}", x, "a file name without folder or extension")
    files = {}
    for k in FIGURE_IDS:         # equal ignoring case is one file on case-insensitive filesystems
        stem = names.get(k, k)
        other = files.get(stem.lower())
        if other is not None:
            key = k if k in names else other
            raise ConfigError(f"{name}.{key}", names[key], f"a name no other figure has "
                              f"(figure {other if key == k else k} is written to {stem!r} too)")
        files[stem.lower()] = k
    return dict(names)


@section("figures", (
    Key("enabled", "boolean", True, "false: no figures stage"),
    Key("kinds", "list", FIGURE_KINDS, "`rms`: p_l^(rms) against the parameter (Fig. 2). `mean`: u_1^(l) "
        "(Fig. 3). `harmonics`: A_1..A_3 of each p_l (Figs. 4, 5)", parse=_figure_kinds,
        valid_doc="from these three", json={"type": "array", "items": {"enum": list(FIGURE_KINDS)}}),
    Key("format", "string", "png", "file format", choices=FIGURE_FORMATS),
    Key("dpi", "integer", 150, "resolution", ge=20, le=1200),
    Key("names", "table", {}, "file names without extension (default: the id, e.g. `figures/rms.png`)",
        parse=_figure_names, valid_doc="keys " + ", ".join(f"`{i}`" for i in FIGURE_IDS),
        json={"type": "object", "properties": {i: {"type": "string"} for i in FIGURE_IDS},
              "additionalProperties": False}),
    Key("ni_markers", "integer", 80, "at most this many NI markers per sweep and panel (every k-th point; "
        "0 = all). The CSV always has every point", ge=0)))
class FiguresSection:
    """[figures]: which figures to draw and how."""

    @classmethod
    def from_dict(cls, d: dict) -> "FiguresSection":
        return cls(**parse_keys("figures", cls.FIELDS, d))

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)

    def file_name(self, figure_id: str) -> str:
        return f"{self.names.get(figure_id, figure_id)}.{self.format}"


@section("verification", (
    Key("harmonics", "integer", 9, "R of the verifying HB (a converged one: 15 for the Fig. 2 case)", ge=1, le=200),
    Key("time_points", "integer", 1024, "Q of the verifying HB", ge=lambda d: 2 * d["harmonics"] + 1,
        valid_doc=">= 2R+1")))
class VerificationSection:
    """[verification]: HBM at a converged R against every stable period-1 NI point (same branch)."""

    @classmethod
    def from_dict(cls, d: dict) -> "VerificationSection":
        return cls(**parse_keys("verification", cls.FIELDS, v.table("verification", d)))

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)


@section("run", (
    Key("max_wall_time", "number", None, "seconds after which the run stops cleanly (finished points, cases and "
        "stages kept; status `time_limit`, exit code 4); a rerun resumes. Not part of any hash",
        gt=0, le=1e7, default_doc="no limit"),))
class RunSection:
    """[run]: how a run is carried out, not what it computes (no hash covers it)."""

    @classmethod
    def from_dict(cls, d: dict) -> "RunSection":
        return cls(**parse_keys("run", cls.FIELDS, v.table("run", d)))

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)


def even_time_points(name, value, values):
    q = v.integer(name, value, ge=2 * values["harmonics"] + 1)
    if q % 2:
        raise ConfigError(name, q, "an even integer (it is halved for period 1)")
    return q


def png_name(name, value, values):
    fig = v.string(name, value)
    if not fig.endswith(".png") or "/" in fig:
        raise ConfigError(name, fig, "a file name ending in .png (written to figures/)")
    return fig


@section("subharmonics", (
    Key("depth", "integer", 1, "1: period 2; 2: also period 4; ...", ge=1, le=4),
    Key("harmonics", "integer", 18, "R of the period-2 HB, in orders of Lambda/2 (doubled at each level)",
        ge=2, le=400),
    Key("time_points", "integer", 1024, "Q of the period-2 HB (doubled at each level)", parse=even_time_points,
        valid_doc="even, >= 2R+1"),
    Key("start", "number", None, "Lambda window of the subharmonic branches (low end)", gt=0,
        default_doc="the continuation range"),
    Key("stop", "number", None, "Lambda window of the subharmonic branches (high end)", gt=lambda d: d["start"],
        default_doc="the continuation range", valid_doc="> `start`"),
    Key("figure", "string", "fig02_period2.png", "the overlay figure in `figures/`", parse=png_name,
        valid_doc="a `.png` file name")))
class SubharmonicsSection:
    """[subharmonics]: period-2 (4, ...) branches switched from the period doublings of the branch."""

    @classmethod
    def from_dict(cls, d: dict, cont: ContinuationSection) -> "SubharmonicsSection":
        window = {"start": min(cont.start, cont.stop), "stop": max(cont.start, cont.stop)}
        return cls(**parse_keys("subharmonics", cls.FIELDS, v.table("subharmonics", d), window))

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)


def _grid_points(start, stop, step) -> int:
    return int(round((stop - start) / step)) + 1


def _bifurcation_step(name, value, values):
    step = v.number(name, value, gt=0)
    start, stop = values["start"], values["stop"]
    if _grid_points(start, stop, step) > 20000:
        raise ConfigError(name, step, f">= (stop - start) / 20000 = {(stop - start) / 2e4:g}")
    return step


def _bifurcation_rtol(name, value, values):
    rtol = v.number(name, value, gt=0)
    if rtol > 1e-3:
        raise ConfigError(name, rtol, "a number in (0, 1e-3]")
    return rtol


def _panels(name, value, values) -> tuple:
    start, stop = values["start"], values["stop"]
    if not isinstance(value, list) or not all(isinstance(x, list) and len(x) == 2 for x in value):
        raise ConfigError(name, value, "a list of [Lambda_min, Lambda_max] pairs")
    out = []
    for lo, hi in value:
        lo = v.number(name, lo, ge=start)
        hi = v.number(name, hi, gt=lo)
        if hi > stop:
            raise ConfigError(name, hi, f"<= bifurcation.stop = {stop:g}")
        out.append((lo, hi))
    return tuple(out)


def _overlay_time_points(name, value, values):
    q = v.integer(name, value, ge=8)
    r = values["overlay_harmonics"]
    if q < 2 * r + 1 or q % 2:
        raise ConfigError(name, q, f"an even integer >= 2 overlay_harmonics + 1 = {2 * r + 1}")
    return q


_RANGE = "a Lambda > 0 (the range is required)"


@section("bifurcation", (
    Key("start", "number", doc="Lambda range (low end)", required=_RANGE, gt=0),
    Key("stop", "number", doc="Lambda range (high end)", required=_RANGE, gt=lambda d: d["start"],
        valid_doc="> `start`"),
    Key("step", "number", 0.002, "grid spacing (at most 20000 points)", parse=_bifurcation_step, valid_doc="> 0"),
    Key("direction", "string", "down", "sweep direction. The upper branch of a softening resonance is followed "
        "downward", choices=("up", "down")),
    Key("start_from", "string", "hbm_upper", "`hbm_upper`: each chunk starts from the HBM period-1 solution of "
        "largest p1_rms at its first Lambda, from the branch of `[continuation]` (computed first, "
        "`results/branch.*`); `rest`: the static deflection", choices=("hbm_upper", "rest")),
    Key("chunks", "integer", 1, "contiguous pieces of the range, each started afresh as `start_from` says; they "
        "run in parallel with `--jobs`. Fixed here so that the results do not depend on the number of workers",
        ge=1, le=lambda d: max(1, _grid_points(d["start"], d["stop"], d["step"]) // 2),
        valid_doc=">= 1, <= half the grid points"),
    Key("transient_periods", "integer", 400, "periods integrated and discarded at each Lambda", ge=0,
        le=res.MAX_PERIODS),
    Key("points", "integer", 64, "Poincare points recorded at each Lambda", ge=2, le=4096),
    Key("max_period", "integer", 24, "largest period detected", ge=1, le=lambda d: d["points"] // 2,
        valid_doc="1..points/2"),
    Key("period_tol", "number", 1e-5, "tolerance of the period test, relative to the largest state component",
        gt=0, lt=1),
    Key("rtol", "number", 1e-9, "CVODES relative tolerance", parse=_bifurcation_rtol, valid_doc="(0, 1e-3]"),
    Key("atol", "number", 1e-11, "CVODES absolute tolerance", gt=0),
    Key("panels", "list", (), "one figure panel per Lambda range `[lo, hi]` (Fig. 12 (a), (b))", parse=_panels,
        default_doc="the whole range", valid_doc="within the range",
        json={"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 2,
                                         "maxItems": 2}}),
    Key("overlay_depth", "integer", 0, "1: overlay the period-2 HB branches switched from the period doublings "
        "of the start branch (and that branch) on the diagram, as Poincare values p1(t = kT); 2: also period 4; "
        'writes `results/overlay_branches.csv`. 0 unless `start_from = "hbm_upper"`', ge=0, le=3),
    Key("overlay_harmonics", "integer", 12, "R of the period-2 overlay HB, in orders of Lambda/2 (doubled per "
        "level)", ge=2, le=400),
    Key("overlay_time_points", "integer", 1024, "Q of the period-2 overlay HB", parse=_overlay_time_points,
        valid_doc="even, >= 2R+1")))
class BifurcationSection:
    """[bifurcation]: a Poincare-section sweep in Lambda by NI (the paper's Fig. 12)."""

    @classmethod
    def from_dict(cls, d: dict) -> "BifurcationSection":
        out = cls(**parse_keys("bifurcation", cls.FIELDS, v.table("bifurcation", d)))
        if out.overlay_depth and out.start_from != "hbm_upper":
            raise ConfigError("bifurcation.overlay_depth", out.overlay_depth,
                              '0 unless start_from = "hbm_upper" (the overlay switches from that branch)')
        if out.chunks > 1 and out.start_from != "hbm_upper":
            raise ConfigError("bifurcation.chunks", out.chunks,
                              '1 unless start_from = "hbm_upper" (each chunk needs its own start state)')
        return out

    def to_dict(self) -> dict:
        return keys_to_dict(self.FIELDS, self)

    def grid(self) -> np.ndarray:
        n = max(int(round((self.stop - self.start) / self.step)), 1)
        return np.round(np.linspace(self.start, self.stop, n + 1), 12)
