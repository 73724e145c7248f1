"""Study folders: run ``study.toml`` into results, figures and a manifest; verify a stored study.

A study folder holds ``study.toml`` (the input) and, after :func:`run_study`::

    results/branch.csv           a row per continuation point (Branch.table)
    results/special_points.csv   folds, period doublings, ... (SpecialPoint.as_row)
    results/branch.npz, .json    the whole Branch (coefficients, multipliers; Branch.save)
    results/sweep_up.csv         NI sweep up (SweepResult.table), likewise sweep_down.csv
    figures/*.png                the [figures] section
    manifest.json                versions, git commit, config hashes, per-stage status, wall
                                 time and the sha256 of every output

The work is split into stages: ``hbm``, ``ni_up``, ``ni_down`` and ``figures``. Each stage has a
hash of the normalized config sections it depends on (and of the resolved model numbers). A rerun
skips a stage whose recorded hash matches and whose output files are present and unchanged, so an
interrupted study resumes where it stopped. Every file is written atomically (temporary file, then
rename), and the manifest is rewritten after every stage, so an exception or Ctrl-C in one stage
keeps the files of the stages before it and the manifest says what failed.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shutil
import signal
import subprocess
import threading
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from gearhbm import __version__
from gearhbm.study.config import STUDY_FILE, StudyConfig, build_model, load_study, model_summary
from gearhbm.errors import ConfigError, GearHBMError
from gearhbm.io import atomic_write_bytes, read_csv, sha256_file, sha256_text, write_csv, write_json, write_rows_csv
from gearhbm.progress import Progress, log

RESULTS, FIGURES, MANIFEST = "results", "figures", "manifest.json"
STAGES = ("hbm", "ni_up", "ni_down", "verify_ni", "subharmonics", "figures")
ONLY = ("hbm", "ni", "figures")
OK = ("completed", "skipped")
MANIFEST_VERSION = 1


class StudyError(GearHBMError, RuntimeError):
    """A stage of a study failed; ``manifest`` holds the record."""

    def __init__(self, message: str, manifest: dict | None = None):
        super().__init__(message)
        self.manifest = manifest


# --- environment ---------------------------------------------------------------------------------
def _git(*args, cwd) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def environment() -> dict:
    """Versions and platform for the manifest (git commit of the gearhbm source tree if any)."""
    import casadi
    import matplotlib
    src = Path(__file__).resolve().parent
    commit = _git("rev-parse", "HEAD", cwd=src)
    dirty = None
    if commit is not None:
        status = _git("status", "--porcelain", "--untracked-files=no", cwd=src)
        dirty = bool(status) if status is not None else None
    return {
        "gearhbm": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "casadi": casadi.__version__,
        "matplotlib": matplotlib.__version__,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# --- Ctrl-C ------------------------------------------------------------------------------------------
class _Interrupts:
    """Remembers a Ctrl-C even when a C++ solver swallows the KeyboardInterrupt.

    CasADi runs Python callbacks inside CVODES; a KeyboardInterrupt raised there comes back as an
    integrator failure ("psetup failed: KeyboardInterrupt"), and the sweep would go on. The flag
    set by our SIGINT handler survives that, and the progress callbacks and the stage loop check it.
    """

    def __init__(self):
        self.flag = False
        self._old = None

    def __enter__(self):
        self.flag = False
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.flag = True
        raise KeyboardInterrupt

    def check(self):
        if self.flag:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
        return False


_INTERRUPTS = _Interrupts()


def _guarded(callback):
    """A progress callback that first re-raises a Ctrl-C the solver may have swallowed."""
    def cb(*args):
        _INTERRUPTS.check()
        callback(*args)
    return cb


# --- stage bookkeeping ------------------------------------------------------------------------------
def stage_hash(cfg: StudyConfig, stage: str, inputs: dict | None = None) -> str:
    """Hash of everything a stage's outputs depend on."""
    if stage == "hbm":
        return cfg.section_hash("model", "hbm", "continuation", "stability")
    if stage in ("ni_up", "ni_down"):
        # "files": 2 since the sweeps also save their arrays (.npz) for the verification stage.
        return sha256_text(json.dumps({"direction": stage[3:], "sections": cfg.section_hash("model", "ni"),
                                       "files": 2}))
    if stage == "verify_ni":
        return sha256_text(json.dumps({"sections": cfg.section_hash("model", "verification"),
                                       "inputs": dict(sorted((inputs or {}).items()))}))
    if stage == "subharmonics":
        return sha256_text(json.dumps({"sections": cfg.section_hash("model", "subharmonics"),
                                       "inputs": dict(sorted((inputs or {}).items()))}))
    payload = {"figures": cfg.figures.to_dict(), "parameter": cfg.continuation.parameter,
               "xlim": [cfg.continuation.start, cfg.continuation.stop],
               "rms_harmonics": cfg.hbm.rms_harmonics, "harmonics": cfg.hbm.harmonics,
               "inputs": dict(sorted((inputs or {}).items()))}
    return sha256_text(json.dumps(payload, sort_keys=True))


def _fresh(directory: Path, entry: dict | None, h: str) -> bool:
    """A stage is up to date when it finished with this hash and its files are unchanged."""
    if not entry or entry.get("status") not in OK or entry.get("config_hash") != h:
        return False
    outputs = entry.get("outputs") or {}
    for rel, digest in outputs.items():
        p = directory / rel
        if not p.is_file() or sha256_file(p) != digest:
            return False
    return True


def _read_manifest(directory: Path) -> dict:
    p = directory / MANIFEST
    if not p.is_file():
        return {}
    try:
        m = json.loads(p.read_text())
    except (OSError, ValueError):
        return {}            # an unreadable manifest only means nothing can be skipped
    return m if isinstance(m, dict) else {}


def _retire(directory: Path, entry: dict | None, keep=()) -> None:
    """Delete files a stage wrote before that it does not write now (only if unchanged since)."""
    for rel, digest in ((entry or {}).get("outputs") or {}).items():
        if rel in keep:
            continue
        p = directory / rel
        if p.is_file() and sha256_file(p) == digest:
            p.unlink()


def _digests(directory: Path, rels) -> dict:
    return {rel: sha256_file(directory / rel) for rel in rels}


# --- the stages ------------------------------------------------------------------------------------
def _special_header(parameter: str, n_mesh: int) -> list[str]:
    return ["kind", parameter] + [f"p{i + 1}_rms" for i in range(n_mesh)] + \
        ["multiplier_re", "multiplier_im", "index", "located"]


def _run_hbm(cfg: StudyConfig, directory: Path, show: bool, sub: str = RESULTS):
    """The HBM branch into directory/sub (results/ for a study, results/case_X/ for a case)."""
    from gearhbm.numerics.continuation import ContinuationInterrupted, continuation
    from gearhbm.numerics.hbm import HarmonicBalance
    c = cfg.continuation
    model = build_model(cfg)
    hb = HarmonicBalance(model, harmonics=cfg.hbm.harmonics, time_points=cfg.hbm.time_points,
                         period_multiple=cfg.hbm.period_multiple, aft=cfg.hbm.aft)
    bar = Progress("hbm", c.parameter, c.start, c.stop, enabled=None if show else False)
    kwargs = dict(parameter=c.parameter, start=c.start, stop=c.stop, options=c.make_options(),
                  stability=cfg.stability.make_options(), progress=_guarded(bar.continuation_callback))
    if c.Lambda is not None:
        kwargs["Lambda"] = c.Lambda
    outcome = "completed"
    try:
        branch = continuation(hb, **kwargs)
    except ContinuationInterrupted as stop:
        # Ctrl-C: keep the points computed so far (the stage is marked interrupted).
        branch, outcome = stop.branch, "interrupted"
    finally:
        bar.close()
    res = directory / sub
    branch.save(res / "branch")
    write_csv(res / "branch.csv", branch.table(cfg.hbm.rms_harmonics))
    rows = [sp.as_row(branch.parameter, branch.n_mesh) for sp in branch.special_points]
    write_rows_csv(res / "special_points.csv", rows, header=_special_header(branch.parameter, branch.n_mesh))
    kinds: dict = {}
    for sp in branch.special_points:
        kinds[sp.kind] = kinds.get(sp.kind, 0) + 1
    info = {"points": len(branch), "result_status": branch.status, "message": branch.message,
            "special_points": kinds}
    if branch.stable is not None and len(branch):
        info["unstable_points"] = int(np.sum(np.asarray(branch.stable) == 0))
    if branch.liouville_error is not None and len(branch):
        info["max_liouville_error"] = float(np.nanmax(branch.liouville_error))
    outputs = [f"{sub}/branch.csv", f"{sub}/special_points.csv", f"{sub}/branch.npz",
               f"{sub}/branch.json"]
    # A branch that ends early (step_too_small, max_steps, left_range) is a result of its config:
    # a rerun gives the same, so the stage is complete; info says how the branch ended.
    return info, outputs, outcome


def _run_ni(cfg: StudyConfig, directory: Path, direction: str, show: bool, sub: str = RESULTS):
    from gearhbm.numerics.integrate import sweep
    ni = cfg.ni
    model = build_model(cfg, smoothing=ni.smoothing)
    grid = ni.grid()
    lam = grid if direction == "up" else grid[::-1]
    bar = Progress(f"ni {direction}", "Lambda", total=len(lam), enabled=None if show else False)
    try:
        res = sweep(model, lam, direction=direction, options=ni.make_options(),
                    progress=_guarded(bar.sweep_callback))
    finally:
        bar.close()
    rel = f"{sub}/sweep_{direction}.csv"
    write_csv(directory / rel, res.table())
    res.save(directory / sub / f"sweep_{direction}")   # coefficients and states, for verification
    period = np.asarray(res.period, dtype=int)
    periods = {str(k): int(np.sum(period == k)) for k in sorted(set(period.tolist()))}
    meta = res.meta or {}
    info = {"points": int(len(res.Lambda)), "requested": int(len(lam)),
            "result_status": meta.get("status", "completed"), "message": meta.get("message", ""),
            "periods": periods}
    # A sweep that stopped at a failing point is not final: a Ctrl-C that arrives inside CVODES
    # surfaces as an integrator failure, so the stage must run again next time.
    status = meta.get("status", "completed")
    outcome = status if status in ("interrupted", "failed") else "completed"
    return info, [rel, f"{sub}/sweep_{direction}.npz", f"{sub}/sweep_{direction}.json"], outcome


# Which finished stages' files (by ending) a stage reads: their digests enter its hash.
STAGE_INPUTS = {"figures": (("hbm", "ni_up", "ni_down"), (".csv",)),
                "verify_ni": (("ni_up", "ni_down"), (".npz",)),
                "subharmonics": (("hbm", "ni_up", "ni_down"), (".csv", ".npz", ".json"))}


def _stage_inputs(directory: Path, stages: dict, names, suffixes) -> dict:
    """Digests of the finished outputs of `names` ending in `suffixes` (what a stage reads)."""
    inputs = {}
    for name in names:
        entry = stages.get(name) or {}
        if entry.get("status") in OK:
            inputs.update((rel, d) for rel, d in (entry.get("outputs") or {}).items() if rel.endswith(suffixes))
    return inputs


def _run_verify_ni(cfg: StudyConfig, directory: Path, inputs: dict):
    """HBM at a converged R against every period-1 NI point of the stored sweeps."""
    from gearhbm.results.records import SweepResult
    from gearhbm.numerics.verification import compare_with_ni, summarize
    model = build_model(cfg)
    tables, info = [], {}
    for rel in sorted(r for r in inputs if r.endswith(".npz")):
        sw = SweepResult.load(directory / rel)
        tab = compare_with_ni(model, sw, cfg.verification.harmonics, cfg.verification.time_points,
                              cfg.stability.make_options(), cfg.hbm.rms_harmonics)
        tables.append(tab)
        info[sw.direction] = summarize(tab, model.n_mesh)
    if not tables:
        return {"message": "no finished NI sweep to verify against"}, [], "completed"
    merged = {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
    rel = f"{RESULTS}/hbm_vs_ni.csv"
    write_csv(directory / rel, merged)
    return info, [rel], "completed"


def _run_subharmonics(cfg: StudyConfig, directory: Path, show: bool):
    from gearhbm.study.subharmonics import run_subharmonics
    s = cfg.subharmonics
    info, outs = run_subharmonics(build_model(cfg), directory, harmonics=s.harmonics,
                                  time_points=s.time_points, depth=s.depth, lo=s.start, hi=s.stop,
                                  figure=s.figure, dpi=cfg.figures.dpi,
                                  progress=(lambda msg: log(f"subharmonics: {msg}", show)))
    return info, outs, "completed"


def _run_figures(cfg: StudyConfig, directory: Path, inputs: dict, n_mesh: int):
    from gearhbm import plotting
    f = cfg.figures
    if not inputs:
        return {"figures": 0, "message": "no finished results to plot"}, [], "completed"
    branch = special = None
    if f"{RESULTS}/branch.csv" in inputs:
        branch = read_csv(directory / RESULTS / "branch.csv")
        special = read_csv(directory / RESULTS / "special_points.csv")
    sweeps = [(d, read_csv(directory / RESULTS / f"sweep_{d}.csv")) for d in ("up", "down")
              if f"{RESULTS}/sweep_{d}.csv" in inputs]
    c = cfg.continuation
    xlim = (c.start, c.stop)
    if c.parameter not in ("Lambda", "Omega") and branch is None:
        xlim = None
    title = cfg.study.name
    figs = plotting.study_figures(f.kinds, branch=branch, special=special, sweeps=sweeps, n_mesh=n_mesh,
                                  parameter=c.parameter if branch is not None else "Lambda",
                                  rms_harmonics=cfg.hbm.rms_harmonics, harmonics=cfg.hbm.harmonics,
                                  xlim=xlim, title=title, max_markers=f.ni_markers or None)
    outputs = []
    for fid, fig in figs.items():
        rel = f"{FIGURES}/{f.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, f.format, f.dpi))
        outputs.append(rel)
    return {"figures": len(outputs)}, outputs, "completed"


# --- the runner --------------------------------------------------------------------------------------
def _plan(cfg: StudyConfig, only: str | None) -> list[str]:
    ni = [f"ni_{d}" for d in cfg.ni.directions] if cfg.ni is not None else []
    if only is None:
        stages = ["hbm", *ni]
    elif only == "hbm":
        stages = ["hbm"]
    elif only == "ni":
        stages = ni
    else:
        stages = []
    if only is None:
        if cfg.verification is not None and cfg.ni is not None:
            stages.append("verify_ni")
        if cfg.subharmonics is not None:
            stages.append("subharmonics")
    if cfg.figures.enabled:
        stages.append("figures")
    return stages


def _configured(cfg: StudyConfig) -> set:
    out = {"hbm"}
    if cfg.ni is not None:
        out |= {f"ni_{d}" for d in cfg.ni.directions}
    if cfg.figures.enabled:
        out.add("figures")
    if cfg.verification is not None and cfg.ni is not None:
        out.add("verify_ni")
    if cfg.subharmonics is not None:
        out.add("subharmonics")
    return out


def _check_options(cfg: StudyConfig) -> None:
    """Build every options object now, so a bad value stops the run before anything is written."""
    for c in [cfg, *(case.config for case in cfg.cases)]:
        c.continuation.make_options()
        c.stability.make_options()
        if c.ni is not None:
            c.ni.make_options()


def run_study(directory, only: str | None = None, force: bool = False, progress: bool = True,
              throw: bool = False, figures: bool = True, jobs: int = 1, executor=None) -> dict:
    """Run the study in `directory` (which holds study.toml) and return its manifest.

    Parameters
    ----------
    directory : path
        The study folder.
    only : {"hbm", "ni", "figures"}, optional
        Run only that part (figures are redrawn after "hbm" or "ni" too); the results of the
        other parts stay as they are.
    force : bool
        Recompute stages even when they are up to date.
    progress : bool
        Progress line (on a terminal) and one status line per stage on stderr.
    throw : bool
        Raise StudyError at the end if a stage failed (default: the manifest says so).
    figures : bool
        Draw the figures (when [figures] enables them); False skips the stage this time.
    jobs : int
        Worker processes for the cases of a multi-case or bifurcation study (1: in this process).
    executor : gearhbm.cases.Executor, optional
        Runs the cases instead of local processes (see gearhbm.cases); `jobs` is then ignored.

    Returns
    -------
    dict
        The manifest, as written to ``manifest.json``.

    Raises
    ------
    ConfigError
        The study file is invalid; nothing is written.
    KeyboardInterrupt
        After recording the interrupted stage in the manifest.
    """
    directory = Path(directory)
    cfg = load_study(directory)
    if cfg.kind != "single":
        from gearhbm.study.cases import run_parallel_study
        return run_parallel_study(cfg, only=only, force=force, progress=progress, throw=throw,
                                  figures=figures, jobs=jobs, executor=executor)
    if only is not None and only not in ONLY:
        raise ConfigError("only", only, f"one of {', '.join(ONLY)} (or none: run everything)")
    if only == "ni" and cfg.ni is None:
        raise ConfigError("ni", None, "an [ni] section in study.toml (--only ni needs NI sweeps)")
    _check_options(cfg)
    params = cfg.params()
    directory = cfg.path.parent

    old = _read_manifest(directory)
    old_stages = old.get("stages") if isinstance(old.get("stages"), dict) else {}
    configured = _configured(cfg)
    # Stages no longer in the study file: their files would be stale, so they go.
    for name, entry in list(old_stages.items()):
        if name not in configured:
            _retire(directory, entry)
    stages = {k: v for k, v in old_stages.items() if k in configured}
    plan = _plan(cfg, only)
    if not figures:
        plan = [s for s in plan if s != "figures"]
    t_run = time.perf_counter()
    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "study": cfg.study.to_dict(),
        "status": "running",
        "started": _now(),
        "finished": None,
        "wall_time_s": None,
        "command": {"only": only, "force": force},
        "environment": environment(),
        "config": {
            "study_toml_sha256": sha256_file(cfg.path),
            "normalized_sha256": cfg.config_hash(),
            "normalized": cfg.to_dict(),
        },
        "model": model_summary(params),
        "stages": stages,
        "outputs": {},
    }

    def save():
        manifest["outputs"] = {}
        for name in STAGES:
            manifest["outputs"].update((stages.get(name) or {}).get("outputs") or {})
        write_json(directory / MANIFEST, manifest)

    failed = []
    try:
        with _INTERRUPTS:
            _run_stages(cfg, directory, plan, stages, old_stages, force, progress, params, save, failed)
    except KeyboardInterrupt:
        manifest["status"] = "interrupted"
        manifest["finished"] = _now()
        manifest["wall_time_s"] = round(time.perf_counter() - t_run, 3)
        save()
        raise
    manifest["status"] = "failed" if failed else "completed"
    manifest["finished"] = _now()
    manifest["wall_time_s"] = round(time.perf_counter() - t_run, 3)
    save()
    if failed and throw:
        raise StudyError(f"stage(s) {', '.join(failed)} failed (see {directory / MANIFEST})", manifest)
    return manifest


def _run_stages(cfg, directory, plan, stages, old_stages, force, progress, params, save, failed):
    """Run the planned stages in order, recording each in `stages` and saving the manifest."""
    for name in plan:
        reads = STAGE_INPUTS.get(name)
        inputs = _stage_inputs(directory, stages, *reads) if reads else None
        h = stage_hash(cfg, name, inputs)
        prev = old_stages.get(name)
        if not force and _fresh(directory, prev, h):
            stages[name] = {**prev, "status": "skipped", "wall_time_s": 0.0,
                            "computed_wall_time_s": prev.get("computed_wall_time_s", prev.get("wall_time_s"))}
            log(f"{name}: up to date, skipped", progress)
            save()
            continue
        log(f"{name}: running", progress)
        entry = {"status": "running", "config_hash": h, "started": _now(), "outputs": {}}
        stages[name] = entry
        save()              # a hard kill (no Ctrl-C handler) then leaves "running", never "completed"
        t0 = time.perf_counter()
        try:
            if name == "hbm":
                info, outs, outcome = _run_hbm(cfg, directory, progress)
            elif name == "figures":
                info, outs, outcome = _run_figures(cfg, directory, inputs, params.n_mesh)
            elif name == "verify_ni":
                info, outs, outcome = _run_verify_ni(cfg, directory, inputs)
            elif name == "subharmonics":
                info, outs, outcome = _run_subharmonics(cfg, directory, progress)
            else:
                info, outs, outcome = _run_ni(cfg, directory, name[3:], progress)
        except KeyboardInterrupt:
            entry.update(status="interrupted", error="KeyboardInterrupt")
            raise
        except Exception as err:           # recorded, and the other stages still run
            if _INTERRUPTS.flag:           # the error is how a solver reported a Ctrl-C
                entry.update(status="interrupted", error=f"KeyboardInterrupt ({type(err).__name__}: {err})")
                raise KeyboardInterrupt from err
            entry.update(status="failed", error=f"{type(err).__name__}: {err}",
                         traceback=traceback.format_exc(limit=8))
            failed.append(name)
            log(f"{name}: FAILED: {type(err).__name__}: {err}", progress)
            continue
        finally:
            entry["wall_time_s"] = round(time.perf_counter() - t0, 3)
            entry["computed_wall_time_s"] = entry["wall_time_s"]
            save()
        if _INTERRUPTS.flag:
            outcome = "interrupted"        # a Ctrl-C the solver swallowed (e.g. as a CVODES failure)
        entry.update(info=info, outputs=_digests(directory, outs))
        _retire(directory, prev, keep=outs)
        if outcome == "interrupted":
            # The solver caught Ctrl-C and returned what it had: keep it, never skip it.
            entry["status"] = "interrupted"
            save()
            raise KeyboardInterrupt
        if outcome == "failed":
            # Partial results are kept and hashed, but the stage reruns next time.
            entry.update(status="failed", error=info.get("message", "the solver failed"))
            failed.append(name)
            save()
            log(f"{name}: FAILED after {entry['wall_time_s']:.1f} s: {_describe(info)}", progress)
            continue
        entry["status"] = "completed"
        save()
        log(f"{name}: done in {entry['wall_time_s']:.1f} s: {_describe(info)}", progress)


def _describe(info: dict) -> str:
    parts = []
    if "points" in info:
        parts.append(f"{info['points']} points")
    if info.get("special_points"):
        parts.append(", ".join(f"{n} {k}" for k, n in info["special_points"].items()))
    if "periods" in info:
        parts.append("periods " + ", ".join(f"{k}: {n}" for k, n in info["periods"].items()))
    if "figures" in info:
        parts.append(f"{info['figures']} figures")
    if "branches" in info:
        parts.append(f"{info['branches']} branches of period {info.get('period_multiples')}; "
                     f"{info.get('ni_points_matched', 0)} NI points matched")
    for d in ("up", "down"):
        if isinstance(info.get(d), dict):
            v = info[d]
            diffs = ", ".join(f"{k[:2]} {v[k]:.1e}" for k in v if k.endswith("rel_diff_max"))
            parts.append(f"{d}: {v['stable_points']} stable period-1 points, max rms difference {diffs}")
    if info.get("result_status") not in (None, "completed"):
        parts.append(f"status {info['result_status']}: {info.get('message', '')}")
    return "; ".join(parts)


# --- verification -------------------------------------------------------------------------------------
def compare_tables(stored: dict, new: dict, rtol: float = 1e-6) -> dict:
    """Compare two CSV tables column by column.

    Numbers agree when |new - stored| <= rtol * max(|stored| over the column, 1e-12 ... ) i.e. a
    relative tolerance on the column's scale (values near zero, such as imaginary parts of
    real multipliers, are judged against the column, not against themselves); NaN equals NaN.
    """
    out = {"ok": True, "rows": None, "max_rel_diff": 0.0, "worst_column": None, "message": ""}
    if list(stored) != list(new):
        missing = [c for c in stored if c not in new]
        extra = [c for c in new if c not in stored]
        out.update(ok=False, message=f"columns differ (missing {missing}, extra {extra})")
        return out
    n_old = len(next(iter(stored.values()))) if stored else 0
    n_new = len(next(iter(new.values()))) if new else 0
    out["rows"] = n_old
    if n_old != n_new:
        out.update(ok=False, message=f"{n_new} rows instead of {n_old}")
        return out
    for col in stored:
        a, b = stored[col], new[col]
        if a.dtype == object or b.dtype == object:
            if not np.array_equal(a.astype(str), b.astype(str)):
                bad = int(np.argmax(a.astype(str) != b.astype(str)))
                out.update(ok=False, worst_column=col, message=f"column {col} differs at row {bad}")
                return out
            continue
        scale = max(float(np.nanmax(np.abs(a))) if np.any(np.isfinite(a)) else 0.0, 1e-300)
        nan_mismatch = np.isnan(a) != np.isnan(b)
        diff = np.where(np.isnan(a) | np.isnan(b), 0.0, np.abs(a - b)) / scale
        if nan_mismatch.any():
            out.update(ok=False, worst_column=col, message=f"column {col}: NaN at different rows")
            return out
        d = float(np.max(diff)) if diff.size else 0.0
        if d > out["max_rel_diff"]:
            out.update(max_rel_diff=d, worst_column=col)
    if out["max_rel_diff"] > rtol:
        out.update(ok=False, message=f"column {out['worst_column']} differs by {out['max_rel_diff']:.3g} "
                                     f"of its scale (rtol {rtol:g})")
    return out


def verify_study(directory, rtol: float = 1e-6, progress: bool = False, jobs: int = 1) -> dict:
    """Rerun a stored study in a temporary folder and compare every stored CSV with the new one.

    Single-case studies rerun only the parts with stored results; multi-case and bifurcation
    studies rerun everything (``jobs`` worker processes) and compare every stored CSV of every
    case (a case folder that is not on disk, e.g. not committed, is not compared). Figures are
    not compared: they depend on the fonts and the renderer. Returns a report
    ``{"ok", "rtol", "files": {name: {...}}, ...}``.
    """
    directory = Path(directory)
    cfg = load_study(directory)
    directory = cfg.path.parent
    res = directory / RESULTS
    stored = sorted(p.relative_to(res).as_posix() for p in res.rglob("*.csv")) if res.is_dir() else []
    # Only what the study's stages wrote (the manifest says which): a CSV a side script put in
    # results/ (e.g. a convergence table) is not the study's to reproduce.
    stored_manifest = _read_manifest(directory)
    outputs = stored_manifest.get("outputs") or {}
    if outputs:
        stored = [n for n in stored if f"{RESULTS}/{n}" in outputs]
    # The wall times and workers of a multi-case run are a record of the run, not a result.
    from gearhbm.study.cases import TIMING
    stored = [n for n in stored if f"{RESULTS}/{n}" != TIMING]
    if not stored:
        raise StudyError(f"{directory} has no stored results/*.csv to verify (run it first)")
    # CSVs the figures stage computes (e.g. the HB overlay of a bifurcation diagram) need it rerun.
    fig_outputs = ((stored_manifest.get("stages") or {}).get("figures") or {}).get("outputs") or {}
    draw = any(f"{RESULTS}/{n}" in fig_outputs for n in stored)
    has_hbm = "branch.csv" in stored
    has_ni = any(n.startswith("sweep_") for n in stored)
    only = None if (cfg.kind != "single" or (has_hbm and has_ni)) else ("hbm" if has_hbm else "ni")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gearhbm-verify-") as tmp:
        tmp = Path(tmp)
        shutil.copy2(cfg.path, tmp / STUDY_FILE)
        # Figures are not compared, so they are not drawn unless that stage also writes a CSV.
        manifest = run_study(tmp, only=only, force=True, progress=progress, figures=draw, jobs=jobs)
        files = {}
        for name in stored:
            new_path = tmp / RESULTS / name
            if not new_path.is_file():
                files[name] = {"ok": False, "message": "not produced by the rerun"}
                continue
            files[name] = compare_tables(read_csv(directory / RESULTS / name), read_csv(new_path), rtol)
    ok = all(f["ok"] for f in files.values()) and manifest["status"] == "completed"
    return {"ok": ok, "rtol": rtol, "directory": str(directory), "files": files,
            "rerun_status": manifest["status"], "wall_time_s": round(time.perf_counter() - t0, 3),
            "stages": {k: v.get("status") for k, v in manifest["stages"].items()}}


def find_studies(root="studies") -> list[Path]:
    """Study folders (holding study.toml) directly under `root`."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p.parent for p in root.glob(f"*/{STUDY_FILE}"))


def stage_summary(manifest: dict) -> list[str]:
    """One line per stage for the CLI."""
    lines = []
    stages = manifest.get("stages") or {}
    for name in [s for s in STAGES if s in stages] + [s for s in stages if s not in STAGES]:
        e = stages.get(name)
        if not e:
            continue
        line = f"  {name:8s} {e.get('status', '?'):11s} {e.get('wall_time_s', 0.0):8.1f} s"
        info = e.get("info") or {}
        desc = _describe(info)
        if e.get("error"):
            desc = e["error"]
        lines.append(line + ("  " + desc if desc else ""))
    return lines


def check_study(directory) -> StudyConfig:
    """Validate a study (everything run_study checks before computing)."""
    cfg = load_study(directory)
    _check_options(cfg)
    return cfg
