"""The study runner: run ``study.toml`` into results, figures and a manifest.

A study folder holds ``study.toml`` (the input) and, after :func:`run_study`, ``results/``,
``figures/`` and ``manifest.json``. The work is split into stages, each declared once in
:mod:`gearhbm.study.stages` (which kinds of study it belongs to, what it reads, which config
sections its hash covers, how it runs). Each stage has a hash of what its outputs depend on; a
rerun skips a stage whose recorded hash matches and whose files are present and unchanged, so an
interrupted study resumes where it stopped. Every file is written atomically, and the manifest
is rewritten after every stage, so an error or Ctrl-C in one stage keeps the files of the stages
before it and the manifest says what failed.
"""
from __future__ import annotations

import sys
import time
import traceback
from pathlib import Path

from gearhbm.errors import ConfigError
from gearhbm.io import sha256_file
from gearhbm.progress import log
from gearhbm.results.status import Status, check_on_failure
from gearhbm.study.config import STUDY_FILE, load_study, model_summary
from gearhbm.study.executors import make_executor, run_tasks
from gearhbm.study.interrupts import INTERRUPTS
from gearhbm.study.lock import StudyLock, check_folder
from gearhbm.study.manifest import (MANIFEST, OK, ManifestWriter, StudyError, digests, environment, finished_inputs,
                                    is_fresh, literal, now, read_manifest, read_record, retire, stored_stages)
from gearhbm.study.optimization_schema import is_optimization_study
from gearhbm.study.schema import check_value
from gearhbm.study.sections import RunSection
from gearhbm.study.optimizer import load_optimization_config
from gearhbm.study.stages.base import Context, collection_paused, describe_info
from gearhbm.study.stages.optimize import legacy_stages
from gearhbm.study.stages.registry import REGISTRY, configured, plan, stages_of

__all__ = ["run_study", "check_study", "load_config", "planned_stages", "stage_summary", "find_studies",
           "MANIFEST", "StudyError"]


def load_config(directory):
    """The validated config of a study folder (a StudyConfig, or an optimization's config)."""
    if is_optimization_study(directory):
        return load_optimization_config(directory)
    return load_study(directory)


def check_options(cfg) -> None:
    """Build every options object now, so a bad value stops the run before anything is written."""
    if cfg.kind == "optimization":
        return
    for c in [cfg, *(case.config for case in cfg.cases)]:
        c.continuation.make_options()
        c.stability.make_options()
        if c.ni is not None:
            c.ni.make_options()


def check_study(directory):
    """Validate a study (everything run_study checks before computing)."""
    cfg = load_config(directory)
    check_options(cfg)
    return cfg


def planned_stages(cfg, only: str | None = None) -> list[str]:
    """The names of the stages `gearhbm run` would take (task stages as ``case:*``, ``chunk:*``)."""
    return [s.name + (":*" if s.tasks is not None else "") for s in plan(cfg, only)]


def run_study(directory, only: str | None = None, force: bool = False, progress: bool = True,
              on_failure: str = "record", figures: bool = True, jobs: int = 1, executor=None,
              values: dict | None = None, max_wall_time: float | None = None) -> dict:
    """Run the study in `directory` (which holds study.toml) and return its manifest.

    Parameters
    ----------
    directory : path
        The study folder.
    only : str, optional
        Run only that stage group (``gearhbm run --only``); the results of the other stages stay
        as they are. The figures follow: they are redrawn when what they draw changed.
    force : bool
        Recompute stages even when they are up to date: every stage, or with `only` that group
        (``only="figures"`` redraws every figure; with another group the figures are redrawn
        only when its results changed).
    progress : bool
        Progress line (on a terminal) and one status line per stage on stderr.
    on_failure : {"record", "raise"}
        "record": a failed stage is recorded in the manifest and the other stages still run;
        "raise": StudyError at the end if a stage failed.
    figures : bool
        Draw the figures (when [figures] enables them); False skips the drawing stages this time.
    jobs : int
        Worker processes for the tasks of a multi-case or bifurcation study (1: in this process).
    executor : gearhbm.study.executors.Executor, optional
        Runs the tasks instead of local processes; `jobs` is then ignored.
    values : dict, optional
        Filled with each computed stage's result in memory (Branch, SweepResult, tables).
    max_wall_time : float, optional
        Seconds after which the run stops cleanly, as after Ctrl-C but recorded as ``time_limit``
        (run and stopped stage) and returned, not raised; overrides ``[run] max_wall_time``.
        Finished stages, cases and points are kept, and a rerun resumes.

    Raises
    ------
    ConfigError
        The study file is invalid; nothing is written.
    StudyLockedError
        Another run holds the folder's lock (``.gearhbm.lock``), or the folder cannot be written.
    KeyboardInterrupt
        After recording the interrupted stage in the manifest.
    """
    check_on_failure(on_failure)
    cfg = load_config(directory)
    if max_wall_time is not None:
        max_wall_time = check_value("run", RunSection.FIELDS[0], max_wall_time, {})
    elif getattr(cfg, "run", None) is not None:
        max_wall_time = cfg.run.max_wall_time
    if only == "ni" and getattr(cfg, "ni", "") is None:
        raise ConfigError("ni", None, "an [ni] section in study.toml (--only ni needs NI sweeps)")
    stages_planned = plan(cfg, only, draw=figures)
    check_options(cfg)
    directory = cfg.path.parent
    check_folder(directory, MANIFEST, folders={pat.split("/")[0] for st in configured(cfg)
                                               for pat in (st.outputs(cfg) or ()) if "/" in pat})
    with StudyLock(directory):          # one run at a time per folder
        return _run_locked(cfg, directory, stages_planned, only, force, progress, on_failure, jobs, executor, values,
                           max_wall_time)


def _run_locked(cfg, directory, stages_planned, only, force, progress, on_failure, jobs, executor, values,
                max_wall_time) -> dict:
    old = read_manifest(directory)
    # timing.json only adds the previous wall times of skipped stages; without it all runs the same
    old_stages = stored_stages(read_record(directory)) or legacy_stages(old, cfg)
    known = configured(cfg)
    current = {s.name for s in known if s.tasks is None}
    current |= {t.stage for s in known if s.tasks is not None for t in s.tasks(cfg, directory, progress)}
    for name, entry in list(old_stages.items()):
        if name not in current:        # a stage (or case) no longer in the study file: its files go
            owner = next((s for s in stages_of(cfg.kind) if s.owns(name)), None)
            retire(directory, entry, patterns=owner.outputs(cfg) if owner else (), stage=name)
    stages = {k: v for k, v in old_stages.items() if k in current}
    command = {"only": only, "force": force}
    if cfg.kind in ("cases", "bifurcation"):
        command["jobs"] = jobs
    data = {"study": cfg.study.to_dict(), "status": "running", "started": now(), "finished": None,
            "wall_time_s": None, "command": command, "environment": environment(),
            "config": {"study_toml_sha256": sha256_file(cfg.path), "normalized_sha256": cfg.config_hash(),
                       "normalized": cfg.to_dict()},
            "model": model_summary(cfg.params())}
    warnings = cfg.basis_warnings() if hasattr(cfg, "basis_warnings") and cfg.kind != "bifurcation" else []
    if warnings:                       # e.g. a mesh short of three harmonics: stderr and the manifest
        data["warnings"] = warnings
        for w in warnings:
            print(f"gearhbm: warning: {w}", file=sys.stderr)
    writer = ManifestWriter(directory, data, stages, order=[s.name for s in known], previous=old)
    ctx = Context(cfg, directory, progress=progress, stages=stages,
                  values=values if values is not None else {}, memo={"force": force, "collect": values is not None})
    t_run = time.perf_counter()
    failed: list = []
    own = executor is None and any(s.tasks is not None for s in stages_planned)
    ex = (make_executor(jobs) if own else executor)
    try:
        with INTERRUPTS:
            INTERRUPTS.arm(max_wall_time)
            for stage in stages_planned:
                if any(not _finished(stages, n) for n in stage.needs if _declared(n, known)):
                    log(f"{stage.name}: not run (needs {', '.join(stage.needs)} finished)", progress)
                    continue
                if stage.tasks is not None:
                    failed += _run_task_stage(stage, ctx, old_stages, writer, ex, force, stages_planned)
                elif stage.run is None:
                    stage.on_task(ctx, None)
                    writer.save()
                else:
                    failed += _run_stage(stage, ctx, old_stages, writer, forced(stage, only, force))
            INTERRUPTS.disarm()
    except KeyboardInterrupt:
        INTERRUPTS.disarm()
        INTERRUPTS.restore_stderr()
        for stage in stages_planned:
            if stage.on_task is not None and stage.run is None:
                try:
                    stage.on_task(ctx, None)    # tasks recorded after Ctrl-C are in the table too
                except Exception as err:        # the interrupt stays what the run reports
                    log(f"{stage.name}: not rewritten after the interrupt ({type(err).__name__}: {err})", progress)
        if not INTERRUPTS.timed_out:
            writer.finish(Status.INTERRUPTED, time.perf_counter() - t_run)
            raise
        return _finish_time_limit(writer, stages, old_stages, max_wall_time, time.perf_counter() - t_run, progress)
    finally:
        if own and ex is not None:
            ex.shutdown()
    if hasattr(cfg, "manifest_extras"):
        writer.data.update(cfg.manifest_extras(directory))
    manifest = writer.finish(Status.FAILED if failed else Status.COMPLETED, time.perf_counter() - t_run)
    if failed and on_failure == "raise":
        raise StudyError(f"stage(s) {', '.join(failed)} failed (see {directory / MANIFEST})", manifest)
    return manifest


def forced(stage, only: str | None, force: bool) -> bool:
    """Whether `force` applies to `stage`: to every stage of a full run and to the group `only`
    names; a stage that only draws and follows an ``--only`` of another group is redrawn when
    what it draws changed (its inputs' digests are in its hash), like any up-to-date stage."""
    return force and (only is None or not stage.draws or stage.only == only)


def _finish_time_limit(writer, stages, old_stages, limit, wall_time_s, progress) -> dict:
    """The stages this run stopped (marked interrupted on the way out) become ``time_limit``."""
    message = f"stopped at the time limit of {limit:g} s (max_wall_time); finished work kept, a rerun resumes"
    for name, entry in stages.items():
        if entry is not old_stages.get(name) and entry.get("status") in ("interrupted", "running"):
            entry.update(status=Status.TIME_LIMIT, error=message)
    writer.data["message"] = message
    log(message, progress)
    return writer.finish(Status.TIME_LIMIT, wall_time_s)


def _declared(name: str, known) -> bool:
    """A needed stage counts only when the study has it (a bifurcation from rest has no hbm)."""
    base = name.split(":")[0]
    return any(s.name == base for s in known)


def _finished(stages: dict, name: str) -> bool:
    if name.endswith(":*"):
        prefix = name[:-1]
        tasks = [v for k, v in stages.items() if k.startswith(prefix)]
        return bool(tasks) and all(v.get("status") in OK for v in tasks)
    return (stages.get(name) or {}).get("status") in OK


def _run_task_stage(stage, ctx, old_stages, writer, executor, force, planned) -> list[str]:
    tasks = stage.tasks(ctx.cfg, ctx.directory, ctx.progress)
    hooks = [s.on_task for s in planned if s.on_task is not None]

    def on_record(name):
        for hook in hooks:
            hook(ctx, name)
    return run_tasks(tasks, ctx.directory, ctx.stages, old_stages, writer.save, executor, force, ctx.progress,
                     on_record if hooks else None)


def _run_stage(stage, ctx, old_stages, writer, force) -> list[str]:
    """One in-process stage: skip it when fresh, else run it and record it. Returns [name] if it failed."""
    name, cfg, directory, stages, progress = stage.name, ctx.cfg, ctx.directory, ctx.stages, ctx.progress
    patterns = stage.outputs(cfg)
    inputs = finished_inputs(stages, *stage.reads) if stage.reads[0] else {}
    h = stage.config_hash(cfg, inputs)
    prev = old_stages.get(name)
    required = literal(patterns) if stage.writes_all else ()
    if not force and is_fresh(directory, prev, h, patterns, name, required):
        stages[name] = {**prev, "status": Status.SKIPPED, "wall_time_s": 0.0,
                        "computed_wall_time_s": prev.get("computed_wall_time_s", prev.get("wall_time_s"))}
        log(f"{name}: up to date, skipped", progress)
        writer.save()
        if ctx.memo.get("collect") and stage.load is not None:
            ctx.values[name] = stage.load(directory)
        return []
    log(f"{name}: running", progress)
    entry = {"status": "running", "config_hash": h, "started": now(), "outputs": {}}
    stages[name] = entry
    writer.save()          # a hard kill (no Ctrl-C handler) then leaves "running", never "completed"
    t0 = time.perf_counter()
    ctx.inputs = inputs
    try:
        with collection_paused(stage.draws):
            out = stage.run(ctx)
    except KeyboardInterrupt:
        entry.update(status=Status.INTERRUPTED, error="KeyboardInterrupt")
        raise
    except Exception as err:           # recorded, and the other stages still run
        if INTERRUPTS.flag:            # the error is how a solver reported a Ctrl-C
            entry.update(status=Status.INTERRUPTED, error=f"KeyboardInterrupt ({type(err).__name__}: {err})")
            raise KeyboardInterrupt from err
        entry.update(status=Status.FAILED, error=f"{type(err).__name__}: {err}",
                     traceback=traceback.format_exc(limit=8))
        log(f"{name}: FAILED: {type(err).__name__}: {err}", progress)
        return [name]
    finally:
        entry["wall_time_s"] = round(time.perf_counter() - t0, 3)
        entry["computed_wall_time_s"] = entry["wall_time_s"]
        writer.save()
    status = Status.INTERRUPTED if INTERRUPTS.flag else Status(out.status)
    entry.update(info=out.info, outputs=digests(directory, out.outputs))
    if out.timing:
        entry["timing"] = out.timing       # the stage's own wall times: to timing.json
    retire(directory, prev, keep=out.outputs, patterns=patterns, stage=name)
    if out.value is not None:
        ctx.values[name] = out.value
    if status == Status.INTERRUPTED:
        # The solver caught Ctrl-C and returned what it had: keep it, never skip it.
        entry["status"] = Status.INTERRUPTED
        writer.save()
        raise KeyboardInterrupt
    if status == Status.FAILED:
        # Partial results are kept and hashed, but the stage reruns next time.
        entry.update(status=Status.FAILED, error=out.info.get("message", "the solver failed"))
        writer.save()
        log(f"{name}: FAILED after {entry['wall_time_s']:.1f} s: {stage.describe(out.info)}", progress)
        return [name]
    # ended_early: a branch short of its range (final files, not rerun; the stage says so).
    entry["status"] = Status.ENDED_EARLY if status == Status.ENDED_EARLY else Status.COMPLETED
    writer.save()
    log(f"{name}: {'ended early' if status == Status.ENDED_EARLY else 'done'} in {entry['wall_time_s']:.1f} s: {stage.describe(out.info)}", progress)
    return []


def find_studies(root="studies") -> list[Path]:
    """Study folders (holding study.toml) directly under `root`."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p.parent for p in root.glob(f"*/{STUDY_FILE}"))


def stage_summary(manifest: dict) -> list[str]:
    """One line per stage for the CLI."""
    lines = []
    for name, e in (manifest.get("stages") or {}).items():
        if not isinstance(e, dict):
            continue
        line = f"  {name:8s} {e.get('status', '?'):11s} {e.get('wall_time_s', 0.0) or 0.0:8.1f} s"
        describe = next((s.describe for s in REGISTRY if s.owns(name)), describe_info)
        desc = e["error"] if e.get("error") else describe(e.get("info") or {})
        lines.append(line + ("  " + desc if desc else ""))
    return lines
