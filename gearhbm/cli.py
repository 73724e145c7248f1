"""The ``gearhbm`` command.

    gearhbm run DIR [--only STAGE] [--force] [--quiet] [--jobs N | --scheduler tcp://HOST:PORT]
                    [--max-wall-time SECONDS]
    gearhbm info DIR | STUDY_TOML | PRESET [--convention paper|physical] [--json]
    gearhbm check DIR [DIR ...]
    gearhbm verify DIR [--rtol 1e-6]
    gearhbm list [--studies DIR]
    gearhbm optimize DIR [--force] [--quiet]         (an alias of gearhbm run)
    gearhbm cache info|clear [--json]
    gearhbm schema > study.schema.json

Exit codes: 0 success, 1 a stage failed or verification found differences, 2 invalid input
(a bad study file: one line on stderr naming the field, nothing written; or a study folder that
another run holds, see ``.gearhbm.lock``, or that cannot be written into), 130 interrupted by
Ctrl-C (SIGINT), 143 stopped by SIGTERM (the same clean stop: finished work kept, the manifest
says "interrupted", workers stopped), 3 a single-case run whose branch ended early (max_steps,
step_too_small, left_range, closed_loop: the files are written and final, the manifest's hbm
stage has status "ended_early" with the reason and the last parameter value, but the branch
does not reach the end of the continuation range), 4 stopped at the time limit (``--max-wall-time``
or ``[run] max_wall_time``: the same clean stop as Ctrl-C, the manifest says "time_limit"; a
rerun resumes).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from gearhbm.errors import ConfigError, GearHBMError
from gearhbm.study.lock import StudyFolderError
from gearhbm.version import __version__

# Every command imports what it needs when it runs: `gearhbm --help`, `list`, `check`, `info`
# answer without loading matplotlib or the solvers (tests/test_cli_start.py checks it).

EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
EXIT_ENDED_EARLY = 3
EXIT_TIME_LIMIT = 4
ENDED_EARLY = ("max_steps", "step_too_small", "left_range", "closed_loop")   # branch statuses short of the range


def _err(msg: str) -> None:
    sys.stderr.write(f"gearhbm: error: {msg}\n")


def _fmt(v, digits: int = 6) -> str:
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x, digits) for x in v) + "]"
    return str(v)


# --- info ------------------------------------------------------------------------------------------
def _params_for(target: str, convention: str | None):
    """ModelParams and a description of where they came from (study folder/file or preset)."""
    from gearhbm.model import parameter_sets
    from gearhbm.study.config import load_study
    p = Path(target)
    if p.exists():
        cfg = load_study(p)
        if convention is not None:
            raise ConfigError("--convention", convention, "only with a preset name (a study file sets its own)")
        src = f"study {cfg.path}"
        return cfg.params(), src, cfg
    if parameter_sets.canonical_name(target) in parameter_sets.available():
        return parameter_sets.load_parameter_set(target, convention=convention or "paper"), \
            f"preset {parameter_sets.canonical_name(target)}", None
    raise ConfigError("info target", target, "a study folder, a study.toml or a preset name "
                      f"({', '.join(parameter_sets.available())})")


def info_text(params, source: str = "") -> str:
    """Readable report of the dimensionless model (what a user checks first)."""
    s = params.summary()
    L = s["n_mesh"]
    lines = []
    if source:
        lines.append(f"source:  {source}")
    if s.get("label"):
        lines.append(f"model:   {s['label']}")
    meta = s.get("meta") or {}
    if "omega_c" in meta:
        lines.append(f"omega_c = {meta['omega_c']:.6g} rad/s (characteristic frequency; Lambda = Omega_mesh / omega_c)")
    if "b_c" in meta:
        lines.append(f"b_c     = {meta['b_c'] * 1e6:.6g} um (characteristic length; p in units of b_c)")
    if "convention" in meta:
        lines.append(f"sign convention: {meta['convention']}")
    lines.append(f"meshes:  {L}" + (f"   mesh ratio n = {s['mesh_ratio']}   mesh phase Gamma = {s['mesh_phase']:.6g} rad"
                                     if L == 2 else ""))
    lines.append("")
    lines.append("stiffness W (omega_ij^2):")
    lines += [f"    {_fmt(r)}" for r in s["stiffness_W"]]
    lines.append("damping C (2 zeta_ij omega_ij):")
    lines += [f"    {_fmt(r)}" for r in s["damping_C"]]
    lines.append(f"mean force f:          {_fmt(s['force'])}")
    lines.append(f"half backlash b:       {_fmt(s['backlash'])}")
    for i in range(L):
        ks = s["mesh_stiffness"][i]
        terms = [f"h={h + 1}: cos {_fmt(c)}, sin {_fmt(d)}" for h, (c, d) in enumerate(ks) if c or d]
        lines.append(f"stiffness kappa_{i + 1}(t) = 1 + harmonics:  {'; '.join(terms) if terms else 'none'}"
                     + f"   (min kappa_{i + 1} = {params.min_mesh_stiffness(i):.4g})")
    for i in range(L):
        fh = s["force_harmonics"][i]
        terms = [f"j={j + 1}: cos {_fmt(c)}, sin {_fmt(d)}" for j, (c, d) in enumerate(fh) if c or d]
        if terms:
            lines.append(f"force f_{i + 1}(t) harmonics:  {'; '.join(terms)}")
    lines.append("")
    lines.append(f"linear natural frequencies (kappa = 1, teeth in contact): {_fmt(s['natural_frequencies'], 5)}")
    lines.append(f"static mesh force g = W^-1 f:                            {_fmt(s['static_mesh_force_g'], 5)}")
    lines.append(f"static mesh deflection p = g + b sign(g):                 {_fmt(s['static_deflection_p'], 5)}")
    return "\n".join(lines)


def _cmd_info(args) -> int:
    params, source, _ = _params_for(args.target, args.convention)
    if args.json:
        # general_form: y'' + C y' + K y + B (kappa * g(S y; b)) = f exactly as the solver uses it
        print(json.dumps({**params.summary(), "general_form": params.general_form()}, indent=2, default=str))
    else:
        print(info_text(params, source))
    return EXIT_OK


# --- run / check / verify ---------------------------------------------------------------------------
def _cmd_run(args) -> int:
    from gearhbm.study.executors import make_executor
    from gearhbm.study.runner import MANIFEST, run_study, stage_summary
    if args.jobs < 1:
        raise ConfigError("--jobs", args.jobs, "an integer >= 1")
    executor = make_executor(args.jobs, args.scheduler) if args.scheduler else None
    manifest = run_study(args.directory, only=args.only, force=args.force, progress=not args.quiet,
                         jobs=args.jobs, executor=executor, max_wall_time=getattr(args, "max_wall_time", None))
    if not args.quiet:
        print(f"{manifest['study'].get('name') or args.directory}: {manifest['status']} "
              f"in {manifest['wall_time_s']:.1f} s")
        print("\n".join(stage_summary(manifest)))
        if "summary" in manifest and isinstance(manifest["summary"], dict):
            print(json.dumps(manifest["summary"], indent=1, default=str))
    if manifest["status"] == "time_limit":
        _err(manifest.get("message") or "stopped at the time limit")
        return EXIT_TIME_LIMIT
    failed = [k for k, v in manifest["stages"].items() if v.get("status") == "failed"]
    if failed:
        _err(f"stage(s) {', '.join(failed)} failed; details in {Path(args.directory) / MANIFEST}")
        return EXIT_FAILED
    hbm = manifest["stages"].get("hbm") or {}
    info = hbm.get("info") or {}
    ended = info.get("result_status")
    if (hbm.get("status") == "ended_early" or ended in ENDED_EARLY) \
            and not any(k.startswith("case:") for k in manifest["stages"]):
        early = info.get("ended_early")
        if isinstance(early, dict) and {"reached", "covered", "stop"} <= set(early):
            where = (f", last point at {early['reached']:.6g}, {100 * early['covered']:.0f} % of the range "
                     f"to {early['stop']:g} covered")
        else:
            where = ""
        _err(f"the branch ended early ({ended}{where}: {info.get('message') or 'see the manifest'}); "
             "results written")
        return EXIT_ENDED_EARLY
    short = [k.split(":", 1)[1] for k, v in manifest["stages"].items() if k.startswith("case:")
             and ((v.get("info") or {}).get("hbm") or {}).get("ended_early")]
    if short:
        sys.stderr.write(f"gearhbm: warning: the branch of case(s) {', '.join(short)} ended early "
                         "(hbm info ended_early in the manifest says where and why)\n")
    return EXIT_OK


def _cmd_check(args) -> int:
    from gearhbm.study.runner import check_study
    for d in args.directories:
        print(check_line(check_study(d)))
    return EXIT_OK


def check_line(cfg) -> str:
    """The one line ``gearhbm check`` prints for a valid study: what it is and what a run takes."""
    from gearhbm.study.runner import planned_stages
    if cfg.kind == "optimization":
        st = cfg.optimization
        names = ", ".join(v.name for v in st.variables)
        return (f"{st.path}: ok (optimization of {names} over Lambda {st.objective.band[0]:g}.."
                f"{st.objective.band[1]:g}, {len(st.starts)} start(s))")
    p = cfg.params()
    stages = planned_stages(cfg)          # the same list `gearhbm run` would run
    c = cfg.continuation
    what = ""
    if cfg.kind == "cases":
        what = f"{len(cfg.cases)} case(s), "
        stages = [f"case:* ({len(cfg.cases)})" if s == "case:*" else s for s in stages]
    elif cfg.kind == "bifurcation":
        stages = [f"{s} ({cfg.bifurcation.chunks} chunk(s), {cfg.bifurcation.start:g}.."
                  f"{cfg.bifurcation.stop:g})" if s == "chunk:*" else s for s in stages]
    return (f"{cfg.path}: ok ({what}{p.n_mesh} mesh(es), R = {cfg.hbm.harmonics}, Q = {cfg.hbm.time_points}"
            f"{' (resolved AFT)' if cfg.hbm.aft == 'resolved' else ''}, "
            f"{c.parameter} {c.start:g}..{c.stop:g}; stages {', '.join(stages)})")


def _cmd_verify(args) -> int:
    from gearhbm.study.verify import verify_study
    if args.jobs < 1:
        raise ConfigError("--jobs", args.jobs, "an integer >= 1")
    report = verify_study(args.directory, rtol=args.rtol, progress=not args.quiet, jobs=args.jobs)
    for name, r in report["files"].items():
        state = "ok  " if r["ok"] else "DIFF"
        detail = r.get("message") or f"max diff {r.get('max_rel_diff', 0.0):.2g} of column scale"
        print(f"  {state} {name:28s} {detail}")
    print(f"{'verified' if report['ok'] else 'NOT verified'}: {report['directory']} "
          f"(rtol {report['rtol']:g}, rerun {report['rerun_status']} in {report['wall_time_s']:.1f} s)")
    return EXIT_OK if report["ok"] else EXIT_FAILED


def _cmd_list(args) -> int:
    from gearhbm.model import parameter_sets
    print("presets:")
    for name in parameter_sets.available():
        print(f"  {name:28s} {parameter_sets.describe(name)}")
    root = Path(args.studies)
    studies = sorted(p.parent for p in root.glob("*/study.toml")) if root.is_dir() else []
    print(f"studies under {root}/:" + ("" if studies else " none"))
    for d in studies:
        print(f"  {d.name:32s} [{_last_status(d)}] {_description(d)}")
    return EXIT_OK


def _last_status(d: Path) -> str:
    m = d / "manifest.json"
    if not m.is_file():
        return "not run"
    try:
        return str(json.loads(m.read_text(encoding="utf-8")).get("status", "?"))
    except (OSError, ValueError, AttributeError):
        return "unreadable manifest"


def _description(d: Path) -> str:
    """[study] description, from the file alone: fast, so only the file's outline is checked
    (a readable TOML with the sections every study needs); `gearhbm check` validates the rest."""
    import tomllib
    try:
        data = tomllib.loads((d / "study.toml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        return f"INVALID: study.toml: {err}"
    if "design" not in data:        # an optimization study has [design]; the others these two
        missing = [name for name, keys in (("[model] or [gears]", ("model", "gears")),
                                           ("[continuation]", ("continuation",))) if not set(keys) & set(data)]
        if missing:
            return f"INVALID: no {' and no '.join(missing)} section (gearhbm check {d} says more)"
    study = data.get("study", {})
    desc = study.get("description", "") if isinstance(study, dict) else ""
    return desc if isinstance(desc, str) else f"INVALID: study.description = {desc!r} (expected a string)"


def _cmd_optimize(args) -> int:
    """``gearhbm optimize DIR``: kept as an alias of ``gearhbm run DIR``."""
    args.only, args.jobs, args.scheduler = None, 1, None
    return _cmd_run(args)


def _cmd_schema(args) -> int:
    from gearhbm.study.reference import json_schema
    print(json.dumps(json_schema(), indent=2))
    return EXIT_OK


def _cmd_cache(args) -> int:
    """``gearhbm cache info`` / ``gearhbm cache clear``: the persistent compiled-function cache."""
    from gearhbm import compiled
    if args.action == "clear":
        n = compiled.clear()
        print(f"removed {n} files from {compiled.cache_dir()}")
        return EXIT_OK
    d = compiled.info()
    if args.json:
        print(json.dumps(d, indent=1))
        return EXIT_OK
    print(f"directory  {d['directory']}{'' if d['enabled'] else '  (disabled: GEARHBM_CACHE=off)'}")
    print(f"entries    {d['entries']} ({d['bytes'] / 1e6:.1f} MB)")
    for name, n in sorted(d["functions"].items()):
        print(f"  {name:20s} {n}")
    print(f"compiler   {d['compiler'] or 'none found'}")
    print(f"casadi     {d['casadi']}, gearhbm {d['gearhbm']}")
    return EXIT_OK


class StageChoices:
    """The ``--only`` choices, taken from the stage registry when a value is checked or listed.

    The registry imports every stage and its solvers: a parser that only shows ``--help`` or runs
    ``list`` never loads it.
    """

    def names(self) -> tuple:
        """The stage groups ``--only`` accepts (from the registry, loaded on this first call)."""
        from gearhbm.study.stages.registry import only_choices
        return only_choices()

    def __contains__(self, value) -> bool:
        return value in self.names()

    def __iter__(self):
        return iter(self.names())


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gearhbm", description="Nonlinear dynamics of two-mesh gear trains: "
                                "harmonic balance, continuation, Floquet stability and NI studies.")
    p.add_argument("--version", action="version", version=f"gearhbm {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="run a study folder (study.toml -> results/, figures/, manifest.json)")
    r.add_argument("directory", help="study folder holding study.toml")
    # a metavar, so that building the parser does not list the choices (help and errors still do)
    r.add_argument("--only", choices=StageChoices(), metavar="STAGE",
                   help="run only this stage group, one of %(choices)s (the figures are redrawn "
                        "when what they draw changed)")
    r.add_argument("--force", action="store_true",
                   help="recompute even up-to-date stages (with --only: that group; --only figures "
                        "--force redraws every figure)")
    r.add_argument("--quiet", action="store_true", help="no progress or summary output")
    r.add_argument("--jobs", "-j", type=int, default=1,
                   help="worker processes for the cases of a multi-case or bifurcation study (default 1)")
    r.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the cases on this Dask scheduler instead of local processes (pip install 'gearhbm[dask]')")
    r.add_argument("--max-wall-time", type=float, default=None, metavar="SECONDS",
                   help="stop cleanly after this many seconds (finished work kept, exit 4; overrides [run] max_wall_time)")
    r.set_defaults(func=_cmd_run)

    i = sub.add_parser("info", help="dimensionless coefficients, natural frequencies, static deflections")
    i.add_argument("target", help="study folder, study.toml or preset name")
    i.add_argument("--convention", choices=("paper", "physical"), help="sign convention (presets only)")
    i.add_argument("--json", action="store_true", help="print the summary as JSON")
    i.set_defaults(func=_cmd_info)

    c = sub.add_parser("check", help="validate study files without computing anything")
    c.add_argument("directories", nargs="+", help="study folders or study.toml files")
    c.set_defaults(func=_cmd_check)

    v = sub.add_parser("verify", help="rerun a study in a temporary folder and compare with its stored results")
    v.add_argument("directory")
    v.add_argument("--rtol", type=float, default=1e-6, help="tolerance relative to each column's scale")
    v.add_argument("--jobs", "-j", type=int, default=1,
                   help="worker processes for the cases of a multi-case or bifurcation study (default 1)")
    v.add_argument("--quiet", action="store_true")
    v.set_defaults(func=_cmd_verify)

    o = sub.add_parser("optimize", help="run an optimization study (study.toml with [design], [objective])")
    o.add_argument("directory")
    o.add_argument("--force", action="store_true", help="rerun starts already recorded with this config")
    o.add_argument("--quiet", action="store_true")
    o.set_defaults(func=_cmd_optimize)

    ch = sub.add_parser("cache", help="the persistent cache of compiled functions (info, clear)")
    ch.add_argument("action", choices=("info", "clear"))
    ch.add_argument("--json", action="store_true", help="print info as JSON")
    ch.set_defaults(func=_cmd_cache)

    ls = sub.add_parser("list", help="presets and the studies under ./studies")
    ls.add_argument("--studies", default="studies", help="folder holding study folders (default ./studies)")
    ls.set_defaults(func=_cmd_list)

    sc = sub.add_parser("schema", help="print the JSON Schema of study.toml (gearhbm schema > study.schema.json)")
    sc.set_defaults(func=_cmd_schema)
    return p


# BLAS libraries that read their thread count from the environment when they load.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """One BLAS thread per process unless the user set a count: the solves are small (a
    multi-threaded OpenBLAS spends 10-50x longer in them on a busy machine), and a threaded BLAS
    sums in an order that depends on the thread count, so a committed study would not rerun
    bit for bit. Only before NumPy loads (later the library has read its setting), and
    inherited by the worker processes."""
    if "numpy" in sys.modules:
        return
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def main(argv=None) -> int:
    """Entry point of the ``gearhbm`` console script; returns the exit code."""
    single_threaded_blas()
    from gearhbm.study.interrupts import INTERRUPTS
    args = build_parser().parse_args(argv)
    try:
        with INTERRUPTS:            # SIGTERM too becomes a KeyboardInterrupt, from the start
            return args.func(args)
    except (ConfigError, StudyFolderError) as err:
        _err(str(err).replace("\n", " "))
        return EXIT_CONFIG
    except KeyboardInterrupt:
        terminated, INTERRUPTS.signum = INTERRUPTS.signum == signal.SIGTERM, None
        _err(f"{'terminated (SIGTERM)' if terminated else 'interrupted'} (finished stages are kept; "
             "the manifest records the interrupted one)")
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except GearHBMError as err:
        _err(str(err).replace("\n", " "))
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
