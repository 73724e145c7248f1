"""Study files: ``study.toml`` read into a validated :class:`StudyConfig`.

A study file is read with :mod:`tomllib` into frozen dataclasses, one per section, whose keys
are declared once (``gearhbm.study.sections``, ``model_section``, ``grid``, ``maps``; the engine
is ``gearhbm.study.schema``). Every problem (an unknown key, a value of the wrong type or out of
range, a model that is not physical) raises a :class:`~gearhbm.errors.ConfigError` naming the
dotted field (``hbm.time_points``) and the valid range, before anything is computed or written.
The key reference is ``docs/study_file.md``, generated from the declarations.

Defaults are filled in at load time, so :meth:`StudyConfig.to_dict` is the *normalized* study:
two files that describe the same computation give the same dict (and the same hash in the
manifest), and ``StudyConfig.from_dict(cfg.to_dict()) == cfg``.
"""
from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from gearhbm import validation as v
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.io import sha256_text
from gearhbm.model.equations import ParameterLayout, Shape
from gearhbm.model.params import ModelParams
from gearhbm.results.engineering import has_scales
from gearhbm.results.summary import numeric_columns
from gearhbm.study import resources as res
from gearhbm.study.build import build_model, build_params, check_damping, check_parameter_range, model_summary
from gearhbm.study.grid import CASE_SECTIONS, build_cases, case_axes
from gearhbm.study.maps import MapsSection
from gearhbm.study.model_section import (DIMENSIONLESS_KEYS, GEAR_KEYS, STIFFNESS_TABLE_KEYS,
                                         ModelSection)
from gearhbm.study.schema import in_section
from gearhbm.study.sections import (FIGURE_FORMATS, FIGURE_IDS, FIGURE_KINDS, LAMBDA_NAMES,
                                    STUDY_KINDS, SWEEPS, BifurcationSection, ContinuationSection,
                                    FiguresSection, HbmSection, NiSection, RunSection, StabilitySection,
                                    StudySection, SubharmonicsSection, VerificationSection)

# The public names of the study-file schema (the sections live in their own modules).
__all__ = ["STUDY_FILE", "SECTIONS", "CASE_SECTIONS", "StudyConfig", "load_study", "loads_study", "read_toml",
           "study_path", "build_model", "build_params", "model_summary", "ModelSection", "StudySection",
           "HbmSection", "ContinuationSection", "StabilitySection", "NiSection", "FiguresSection",
           "VerificationSection", "SubharmonicsSection", "BifurcationSection", "MapsSection", "RunSection", "DIMENSIONLESS_KEYS",
           "GEAR_KEYS", "STIFFNESS_TABLE_KEYS", "FIGURE_FORMATS", "FIGURE_IDS", "FIGURE_KINDS", "STUDY_KINDS",
           "SWEEPS", "LAMBDA_NAMES"]

STUDY_FILE = "study.toml"
SECTIONS = ("study", "model", "gears", "train", "hbm", "continuation", "stability", "ni", "figures", "cases", "grid",
            "bifurcation", "verification", "subharmonics", "maps", "run")
# Sections about how a run is carried out, not what it computes: outside every hash.
UNHASHED = ("run",)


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
    bifurcation: BifurcationSection | None = None
    verification: VerificationSection | None = None
    subharmonics: SubharmonicsSection | None = None
    maps: MapsSection | None = None         # kind "cases"
    run: RunSection | None = None           # [run]: the wall-time limit (no hash covers it)

    @property
    def kind(self) -> str:
        return self.study.kind

    @classmethod
    def from_dict(cls, d: dict, path: Path | None = None, memo: dict | None = None) -> "StudyConfig":
        """Validate a parsed study file (a dict as tomllib gives it).

        `memo` (the cases of one grid share it) keeps the parsed sections and models by their
        input tables, so that a case re-parses only what its patch changes.
        """
        if memo is None:
            memo = {}
        v.table("study.toml", d)
        v.check_keys("", d, SECTIONS)
        for s in SECTIONS:
            if s in d and s != "cases":
                v.table(s, d[s])
        if "model" not in d and "gears" not in d and "train" not in d:
            raise ConfigError("model", None, "a [model] section (explicit coefficients or a preset), "
                              "a [gears] table or a [train] topology")
        if "continuation" not in d:
            raise ConfigError("continuation", None, "a [continuation] section with start and stop")
        once = _Memo(memo).once
        hbm = once("hbm", (d.get("hbm"),), lambda: HbmSection.from_dict(d.get("hbm", {})))
        cont = once("continuation", (d["continuation"],), lambda: ContinuationSection.from_dict(d["continuation"]))
        study = StudySection.from_dict(d.get("study", {}))
        study = dataclasses.replace(study, kind=_study_kind(d, study))
        model_in = (d.get("model", {}), d.get("gears"), d.get("train"))
        model = once("model", model_in, lambda: ModelSection.from_dict(d.get("model", {}), d.get("gears"),
                                                                        d.get("train")))
        cfg = cls(study=study, model=model, hbm=hbm, continuation=cont,
                  stability=once("stability", (d.get("stability"),),
                                 lambda: StabilitySection.from_dict(d.get("stability", {}))),
                  ni=once("ni", (d.get("ni"), d.get("hbm"), d["continuation"]),
                          lambda: NiSection.from_dict(d["ni"], cont, hbm)) if "ni" in d else None,
                  figures=once("figures", (d.get("figures"),), lambda: FiguresSection.from_dict(d.get("figures", {}))),
                  path=path)
        params = once("params", model_in, model.params)
        window = once("model checks", model_in, lambda: _model_checks(params, model))
        dof = once("validate", model_in + tuple(d.get(s) for s in ("hbm", "continuation", "stability", "ni")),
                   lambda: cfg.validate(params, window)).n_mesh
        if "verification" in d:
            if cfg.ni is None:
                raise ConfigError("verification", d["verification"], "an [ni] section too (it checks HBM against NI)")
            cfg = dataclasses.replace(cfg, verification=VerificationSection.from_dict(d["verification"]))
            res.check_hbm("verification", cfg.verification.harmonics, cfg.verification.time_points, dof)
        if "subharmonics" in d:
            cfg = dataclasses.replace(cfg, subharmonics=SubharmonicsSection.from_dict(d["subharmonics"], cont))
            sub = cfg.subharmonics          # R and Q double at each level
            res.check_lambda("subharmonics.start", sub.start, window)
            res.check_lambda("subharmonics.stop", sub.stop, window)
            res.check_hbm("subharmonics", sub.harmonics * 2 ** (sub.depth - 1), sub.time_points * 2 ** (sub.depth - 1),
                          dof)
        if study.kind == "bifurcation":
            cfg = dataclasses.replace(cfg, bifurcation=BifurcationSection.from_dict(d["bifurcation"]))
            bif = cfg.bifurcation
            res.check_lambda("bifurcation.start", bif.start, window)
            res.check_lambda("bifurcation.stop", bif.stop, window)
            if bif.overlay_depth:
                scale = 2 ** (bif.overlay_depth - 1)
                res.check_hbm("bifurcation", bif.overlay_harmonics * scale, bif.overlay_time_points * scale, dof,
                              field="overlay_time_points")
        if study.kind == "cases":
            specs = tuple(d.get("cases", []))
            grid = v.table("grid", d.get("grid", {}))
            cfg = dataclasses.replace(cfg, case_specs=specs, grid=grid,
                                      cases=build_cases(_base_dict(d), specs, grid,
                                                        lambda case: cls.from_dict(case, memo=memo)))
        if "maps" in d:
            cfg = dataclasses.replace(cfg, maps=_maps_section(d["maps"], cfg))
        if "run" in d:
            cfg = dataclasses.replace(cfg, run=RunSection.from_dict(d["run"]))
        return cfg

    def validate(self, p: ModelParams | None = None, window: tuple | None = None) -> ModelParams:
        """Checks that need the model: it is physical (over the continuation range too), the HBM
        can represent it, and the resources the study needs are within the rule of
        ``gearhbm.study.resources``.

        `p` and `window` (its Lambda window): the model when the caller has built and checked it
        (the cases of a grid share it).
        """
        p = self.model.params() if p is None else p
        if window is None:
            window = _model_checks(p, self.model)
        if self.hbm.multi_frequency:
            self._check_multi_frequency(p)
            cont = self.continuation
            if cont.parameter in LAMBDA_NAMES:
                for key in ("start", "stop"):
                    res.check_lambda(f"continuation.{key}", getattr(cont, key), window)
            else:
                res.check_lambda("continuation.Lambda", cont.Lambda, window)
                check_parameter_range(p, cont.parameter, cont.start, cont.stop, self.hbm.smoothing > 0)
            return p
        q = p.common_denominator
        needed = p.n_force_harmonics * q * self.hbm.period_multiple
        if needed > self.hbm.harmonics:
            raise ConfigError("hbm.harmonics", self.hbm.harmonics,
                              f">= {needed} to carry the force harmonics (order {p.n_force_harmonics} of Lambda)")
        self._check_mesh_harmonics(p)
        par = self.continuation.parameter
        if par not in LAMBDA_NAMES:
            layout = ParameterLayout(Shape.of(p, smooth=self.hbm.smoothing > 0))
            try:
                layout.path(par, layout.pack(p))
            except ArgumentError as err:
                raise ConfigError("continuation.parameter", par, err.valid) from None
        self._check_resources(p, q, window)
        return p

    def _check_multi_frequency(self, p: ModelParams) -> None:
        """The torus basis of multi-frequency HB, checked without building it (NumPy only)."""
        from gearhbm.numerics.torus_basis import TorusBasis
        from gearhbm.numerics.multi_frequency import COMMENSURATE, torus_excitation
        from gearhbm.numerics.torus_parameters import ALIASES as TORUS_ALIASES, TORUS_PARAMETERS
        from gearhbm.numerics.torus_stability import common_cycles
        if self.kind != "single":
            raise ConfigError("hbm.method", self.hbm.method, 'period_one in a multi-case or bifurcation study '
                              '(multi_frequency runs single studies)')
        par = self.continuation.parameter
        if par not in LAMBDA_NAMES:
            names = TORUS_PARAMETERS + tuple(TORUS_ALIASES)
            if par not in names:
                raise ConfigError("continuation.parameter", par,
                                  f'one of {", ".join(names)} with method = "multi_frequency"')
            if self.ni is not None:
                raise ConfigError("ni", self.ni.to_dict(), 'absent when a multi-frequency branch is continued in '
                                  f"{par} (the NI sweeps and their HB comparison are in Lambda)")
        if self.subharmonics is not None:
            raise ConfigError("subharmonics", self.subharmonics.to_dict(), 'absent with method = "multi_frequency" '
                              "(period-m branches are period-one HB)")
        try:
            ex = torus_excitation(p, self.hbm.mesh_ratios)
        except ArgumentError as err:
            raise ConfigError("hbm.mesh_ratios", self.hbm.mesh_ratios, err.valid) from None
        d = len(ex.rates)
        R, Q = self.hbm.base_harmonics(d), self.hbm.base_time_points(d)
        if len(R) != d:
            raise ConfigError("hbm.harmonics", list(R), f"{d} integers: the train has {d} distinct mesh "
                              f"frequencies (ratios {', '.join(f'{r:g}' for r in ex.rates)})")
        try:
            basis = TorusBasis(list(R), list(Q), self.hbm.truncation)
        except ArgumentError as err:
            raise in_section(err, "hbm", ("harmonics", "time_points")) from None
        if self.hbm.locked_harmonics and common_cycles(ex.rates) is None:
            raise ConfigError("hbm.locked_harmonics", self.hbm.locked_harmonics, "0 (off) for these mesh "
                              f"frequencies {list(ex.rates)}: period-one HB at phase-locked points needs a common "
                              "period of at most 64 mesh-1 cycles")
        small = basis.smallest_frequency(ex.rates)
        if small < COMMENSURATE:
            raise ConfigError("hbm.mesh_ratios", list(ex.rates), "incommensurate mesh frequencies: these are "
                              f"commensurate within the basis (min |k . r| = {small:.2g}); use "
                              'method = "period_one" on their common fundamental')

    def _check_mesh_harmonics(self, p: ModelParams) -> None:
        """Refuse a basis that misses the first harmonic of a mesh frequency (it would "solve" a
        train whose mesh does not vibrate: p_rms ~ 1e-18 and spurious bifurcations)."""
        orders = p.mesh_orders(self.hbm.period_multiple)
        mesh, order = max(orders.items(), key=lambda kv: kv[1])
        if self.hbm.harmonics < order:
            base = p.common_denominator * self.hbm.period_multiple
            hint = (" For a large common denominator, multi-frequency HB (gearhbm.numerics.multi_frequency) "
                    "expands on the mesh frequencies themselves." if p.common_denominator >= 8 else "")
            raise ConfigError("hbm.harmonics", self.hbm.harmonics,
                              f">= {order}: on the basis Lambda/{base} the first harmonic of mesh {mesh + 1} "
                              f"(n = {p.mesh_ratios[mesh]}) is order {order}, and three harmonics of every mesh "
                              f"need R >= {3 * order}.{hint}")

    def basis_warnings(self, p: ModelParams | None = None) -> list[str]:
        """Warnings about the HB basis: meshes above the fundamental whose third harmonic it does
        not hold."""
        if self.hbm.multi_frequency:
            return []                  # its basis is on the mesh frequencies themselves
        p = self.params() if p is None else p
        # Meshes whose own frequency is not the fundamental (a mesh ratio or a common denominator:
        # real tooth counts); a fundamental mesh with R < 3 is the user's plain choice of R.
        short = {l: o for l, o in p.mesh_orders(self.hbm.period_multiple).items()
                 if o > 1 and 3 * o > self.hbm.harmonics}
        if not short:
            return []
        need = 3 * max(short.values())
        meshes = ", ".join(str(l + 1) for l in short)
        return [f"hbm.harmonics = {self.hbm.harmonics} holds fewer than three harmonics of mesh(es) {meshes}: "
                f"their rms at mesh orders is incomplete (R >= {need} holds three)"]

    def _check_resources(self, p: ModelParams, q: int, window: tuple) -> None:
        hbm, cont = self.hbm, self.continuation
        res.check_hbm("hbm", hbm.harmonics, hbm.time_points, p.n_mesh)
        res.check_continuation(cont.options, p.n_mesh * (2 * hbm.harmonics + 1))
        res.check_ds(cont.options, abs(cont.stop - cont.start))
        res.check_stability(self.stability.options, q * hbm.period_multiple)
        if cont.parameter in LAMBDA_NAMES:
            res.check_lambda("continuation.start", cont.start, window)
            res.check_lambda("continuation.stop", cont.stop, window)
        else:
            res.check_lambda("continuation.Lambda", cont.Lambda, window)
            check_parameter_range(p, cont.parameter, cont.start, cont.stop, hbm.smoothing > 0)
        if self.ni is not None:
            res.check_lambda("ni.start", self.ni.start, window)
            res.check_lambda("ni.stop", self.ni.stop, window)
            res.check_ni(self.ni.options, p.n_mesh)

    def to_dict(self) -> dict:
        """The normalized study (defaults filled in), valid TOML content; from_dict inverts it."""
        d = {"study": self.study.to_dict(), "model": self.model.to_dict()}
        if self.model.source == "gears":
            d["gears"] = dict(self.model.gears)
        if self.model.source == "train":
            d["train"] = dict(self.model.train)
        d.update(hbm=self.hbm.to_dict(), continuation=self.continuation.to_dict(),
                 stability=self.stability.to_dict())
        if self.ni is not None:
            d["ni"] = self.ni.to_dict()
        d["figures"] = self.figures.to_dict()
        if self.case_specs:
            d["cases"] = [dict(c) for c in self.case_specs]
        if self.grid:
            d["grid"] = dict(self.grid)
        for name in ("bifurcation", "verification", "subharmonics", "maps", "run"):
            sec = getattr(self, name)
            if sec is not None:
                d[name] = sec.to_dict()
        return d

    def section_hash(self, *names) -> str:
        """sha256 of the normalized sections `names` (and the resolved model numbers)."""
        full = self.to_dict()
        payload = {n: full.get(n) for n in names if n not in UNHASHED}
        if "model" in names:
            payload["model_params"] = model_summary(self.params())
        return sha256_text(json.dumps(payload, sort_keys=True, default=str))

    def config_hash(self) -> str:
        """sha256 of the whole normalized study ([run] left out: a time limit changes no result)."""
        d = {k: x for k, x in self.to_dict().items() if k not in UNHASHED}
        return sha256_text(json.dumps(d, sort_keys=True, default=str))

    def params(self) -> ModelParams:
        return self.model.params()

    @property
    def directory(self) -> Path | None:
        return None if self.path is None else self.path.parent


class _Memo:
    """Parsed sections and models by their input tables (shared by the cases of one grid).

    A case's patch replaces only the tables it changes; the others are the base's own objects,
    found by identity, so only changed tables are compared by their JSON text.
    """

    def __init__(self, store: dict):
        self.store = store

    def once(self, name: str, parts: tuple, make):
        fast = (name,) + tuple(id(x) for x in parts)
        hit = self.store.get(fast)
        if hit is not None and all(a is b for a, b in zip(hit[0], parts)):
            return hit[1]
        ids = ("json",) + fast[1:]
        text = self.store.get(ids)
        if text is None or not all(a is b for a, b in zip(text[0], parts)):
            text = self.store[ids] = (parts, json.dumps(parts, sort_keys=True, default=repr))
        key = (name, text[1])
        if key not in self.store:
            self.store[key] = make()
        self.store[fast] = (parts, self.store[key])       # parts kept, so their ids stay theirs
        return self.store[key]


def _model_checks(p: ModelParams, sec: ModelSection) -> tuple:
    """Checks of the model alone (its damping); returns its Lambda window."""
    check_damping(p, sec)
    return res.lambda_window(p.natural_frequencies())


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


def _maps_section(d: dict, cfg: StudyConfig) -> MapsSection:
    """[maps] of a multi-case study: its axes must be axes of the cases."""
    if cfg.kind != "cases":
        raise ConfigError("maps", d, 'absent unless study.kind = "cases" (maps are drawn over case axes)')
    p = cfg.params()
    maps = MapsSection.from_dict(d, case_axes(cfg.cases), numeric_columns(cfg.continuation.parameter, p.n_mesh,
                                                                          has_scales(p)))
    span = max(abs(c.config.continuation.stop - c.config.continuation.start) for c in cfg.cases)
    if span / maps.chart_step > res.MAX_CHART_CELLS:
        raise ConfigError("maps.chart_step", maps.chart_step, f"a number >= {span / res.MAX_CHART_CELLS:.3g} "
                          f"(at most {res.MAX_CHART_CELLS} Lambda cells over the range)")
    return maps


def _base_dict(d: dict) -> dict:
    """The study without its case list: what every case patches."""
    out = {k: x for k, x in d.items() if k not in ("cases", "grid", "bifurcation", "maps", "run")}
    if "study" in out:          # each case is a single study
        out["study"] = {k: x for k, x in out["study"].items() if k != "kind"}
    return out


def read_toml(path: Path) -> dict:
    """The parsed study file at `path` (a file), or a ConfigError naming what is wrong with it."""
    if not path.is_file():
        raise ConfigError("study file", str(path), f"an existing {STUDY_FILE} (or a folder holding one)")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "unparsable", f"valid TOML ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "unreadable", f"a readable UTF-8 text file ({err})") from None
    except RecursionError:
        raise ConfigError(str(path), "unparsable", "valid TOML nested at most a few hundred levels deep") from None


def study_path(path) -> Path:
    """The study file of a folder (or the file itself)."""
    path = Path(path)
    return path / STUDY_FILE if path.is_dir() else path


def load_study(path) -> StudyConfig:
    """Read and validate ``study.toml`` (give the file or its folder).

    Raises
    ------
    ConfigError
        For a missing or unreadable file, invalid TOML, or any invalid entry; the error names
        the dotted field and the valid range.
    """
    path = study_path(path)
    return StudyConfig.from_dict(read_toml(path), path=path.resolve())


def loads_study(text: str) -> StudyConfig:
    """Validate study-file text (no file on disk)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("study.toml", "unparsable", f"valid TOML ({err})") from None
    except RecursionError:
        raise ConfigError("study.toml", "unparsable", "valid TOML nested at most a few hundred levels deep") from None
    return StudyConfig.from_dict(data)
