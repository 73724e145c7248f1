"""Multi-case studies: many independent computations, run through one executor interface.

A study with ``[[cases]]`` (or a ``[grid]``) is a base study plus, per case, a *patch*: nested
tables that replace values of the base (``model.overrides.torque = 50.0``,
``model.set = {kappa = 0.1}``, ``ni = false``). Every case is validated as a full study before
anything runs. A case is a pure function of its normalized config: it writes
``results/case_<name>/`` (branch.csv, special_points.csv, branch.npz/.json, sweep_*.csv,
case.json) and nothing else, so where and in what order it ran cannot change its files.

Tasks (cases, or chunks of a bifurcation diagram) go through an :class:`Executor`: ``submit`` and
``as_completed`` as in :mod:`concurrent.futures`. :class:`LocalExecutor` (worker processes) is the
default, :class:`SerialExecutor` runs in this process (``--jobs 1``). Another engine, e.g. a Dask
cluster, is an object with the same two methods (``dask.distributed.Client`` has them).

Each task is a stage of the manifest (``case:<name>``, ``chunk:<k>``) with the hash of its config:
a rerun skips the tasks that finished with an unchanged hash and unchanged files.
"""
from __future__ import annotations

import concurrent.futures as cf
import itertools
import multiprocessing
import re
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError
from .io import sha256_file, write_json
from .progress import log

CASE_KEYS = ("name", "label")
_NAME = re.compile(r"^[A-Za-z0-9_.+=-]{1,64}$")


# --- the case list ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One case: its name (folder results/case_<name>), legend label, patch and full config."""

    name: str
    label: str
    patch: dict
    config: object                   # StudyConfig of the case (no cases of its own)

    @property
    def folder(self) -> str:
        return f"results/case_{self.name}"

    @property
    def stage(self) -> str:
        return f"case:{self.name}"

    def config_hash(self) -> str:
        """Hash of everything the case's results depend on (not its name, label or figures)."""
        return self.config.section_hash("model", "hbm", "continuation", "stability", "ni")


def _merge(base: dict, patch: dict) -> dict:
    """Deep merge: tables merge key by key, any other value replaces; ``false`` drops a section."""
    out = dict(base)
    for k, v in patch.items():
        if v is False and k == "ni":
            out.pop(k, None)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _check_patch(where: str, patch: dict) -> None:
    from .config import CASE_SECTIONS, _check_keys
    _check_keys(where, patch, CASE_KEYS + CASE_SECTIONS)
    for k, v in patch.items():
        if k in CASE_SECTIONS and not isinstance(v, dict) and not (k == "ni" and v is False):
            raise ConfigError(f"{where}.{k}", v, "a table of keys to change" +
                              (" (or false: no NI for this case)" if k == "ni" else ""))


def _grid_axes(grid: dict, prefix: str = "") -> list[tuple[str, list]]:
    """[(dotted path, values)]: every non-table leaf of [grid] is a list of values."""
    axes = []
    for k, v in grid.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            axes += _grid_axes(v, path)
        elif isinstance(v, list) and v:
            axes.append((path, v))
        else:
            raise ConfigError(f"grid.{path}", v, "a non-empty list of values (one case per value)")
    return axes


def _nested(path: str, value) -> dict:
    d = value
    for part in reversed(path.split(".")):
        d = {part: d}
    return d


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v).replace(" ", "")


def grid_patches(grid: dict) -> list[dict]:
    """One patch per point of the cartesian product of the [grid] axes, named by its values."""
    axes = _grid_axes(grid)
    out = []
    for values in itertools.product(*(vals for _, vals in axes)):
        patch: dict = {}
        parts = []
        for (path, _), v in zip(axes, values):
            patch = _merge(patch, _nested(path, v))
            parts.append(f"{path.split('.')[-1]}={_value_text(v)}")
        name = re.sub(r"[^A-Za-z0-9_.+=-]", "_", "_".join(parts))[:64]
        out.append({"name": name, "label": ", ".join(parts), **patch})
    return out


def build_cases(base: dict, specs, grid: dict) -> tuple:
    """Validated Case records of [[cases]] then [grid] (ConfigError names the case and field)."""
    from .config import StudyConfig
    if not isinstance(specs, (list, tuple)) or not all(isinstance(c, dict) for c in specs):
        raise ConfigError("cases", specs, "a list of tables ([[cases]])")
    patches = [dict(c) for c in specs] + (grid_patches(grid) if grid else [])
    if not patches:
        raise ConfigError("cases", [], "at least one case")
    cases, seen = [], set()
    for i, patch in enumerate(patches):
        where = f"cases[{i}]"
        _check_patch(where, patch)
        name = patch.get("name", f"case{i + 1}")
        if not isinstance(name, str) or not _NAME.match(name):
            raise ConfigError(f"{where}.name", name, "1-64 characters from A-Z a-z 0-9 _ . + = -")
        if name in seen:
            raise ConfigError(f"{where}.name", name, "a name no other case has")
        seen.add(name)
        label = patch.get("label", name)
        if not isinstance(label, str):
            raise ConfigError(f"{where}.label", label, "a string (the legend text)")
        body = {k: v for k, v in patch.items() if k not in CASE_KEYS}
        merged = _merge(base, body)
        if "gears" in body and "preset" in merged.get("model", {}):
            raise ConfigError(f"{where}.gears", body["gears"], "absent when the base model is a preset "
                              "(change model.overrides instead)")
        try:
            cfg = StudyConfig.from_dict(merged)
        except ConfigError as err:
            raise ConfigError(f"cases[{name}].{err.field}", err.value, err.valid) from None
        cases.append(Case(name=name, label=label, patch=body, config=cfg))
    return tuple(cases)


# --- executors -------------------------------------------------------------------------------------
class Executor:
    """What runs tasks: ``submit(fn, *args) -> future`` and ``as_completed(futures)``.

    Futures follow concurrent.futures (``result()``, ``cancel()``). Tasks are module-level
    functions of picklable arguments, so any engine that can ship them can run them.
    """

    def submit(self, fn, *args):  # pragma: no cover - interface
        raise NotImplementedError

    def as_completed(self, futures):  # pragma: no cover - interface
        raise NotImplementedError

    def shutdown(self, cancel: bool = False) -> None:
        pass


class SerialExecutor(Executor):
    """Runs each task in this process when submitted (``--jobs 1``, and for debugging)."""

    def submit(self, fn, *args):
        fut = cf.Future()
        try:
            fut.set_result(fn(*args))
        except KeyboardInterrupt:
            raise
        except BaseException as err:    # the record says what failed; others still run
            fut.set_exception(err)
        return fut

    def as_completed(self, futures):
        return iter(list(futures))


class LocalExecutor(Executor):
    """Worker processes on this machine (spawned: no CasADi state is inherited by fork)."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self._pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def as_completed(self, futures):
        return cf.as_completed(list(futures))

    def shutdown(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def make_executor(jobs: int = 1, scheduler: str | None = None) -> Executor:
    """The executor for ``--jobs N`` (and, in a later version, ``--scheduler ADDRESS``)."""
    if scheduler is not None:
        raise ConfigError("--scheduler", scheduler, "not available yet (local processes only: use --jobs N)")
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ConfigError("--jobs", jobs, "an integer >= 1")
    return SerialExecutor() if jobs == 1 else LocalExecutor(jobs)


# --- one case (runs in a worker) ---------------------------------------------------------------------
def compute_case(config: dict, directory: str, folder: str, name: str, label: str, config_hash: str) -> dict:
    """Compute one case into directory/folder; return its stage record (outputs with digests)."""
    from .config import StudyConfig
    from .study import _run_hbm, _run_ni
    cfg = StudyConfig.from_dict(config)
    d = Path(directory)
    t0 = time.perf_counter()
    info, outputs, status = {}, [], "completed"
    info["hbm"], outs, outcome = _run_hbm(cfg, d, False, sub=folder)
    outputs += outs
    if outcome != "completed":
        status = outcome
    for direction in (cfg.ni.directions if cfg.ni is not None else ()):
        info[f"ni_{direction}"], outs, outcome = _run_ni(cfg, d, direction, False, sub=folder)
        outputs += outs
        if outcome != "completed":
            status = outcome
    rel = f"{folder}/case.json"
    write_json(d / rel, {"name": name, "label": label, "config_hash": config_hash, "config": config})
    outputs.append(rel)
    return {"status": status, "info": info, "outputs": {r: sha256_file(d / r) for r in outputs},
            "wall_time_s": round(time.perf_counter() - t0, 3)}


# --- running tasks as manifest stages --------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """A stage computed by a worker: fn(*args) returns a record as compute_case does."""

    stage: str
    config_hash: str
    fn: object
    args: tuple


def run_tasks(tasks, directory: Path, stages: dict, old: dict, save, executor: Executor,
              force: bool = False, progress: bool = True) -> list[str]:
    """Run the tasks that are not up to date; record each as a stage. Returns the failed stages."""
    from .study import _fresh, _now
    todo = []
    for t in tasks:
        prev = old.get(t.stage)
        if not force and _fresh(directory, prev, t.config_hash):
            stages[t.stage] = {**prev, "status": "skipped", "wall_time_s": 0.0}
            log(f"{t.stage}: up to date, skipped", progress)
        else:
            todo.append(t)
    save()
    if not todo:
        return []
    log(f"{len(todo)} task(s) to run", progress)
    futures = {}
    failed = []
    t_run = time.perf_counter()
    try:
        for t in todo:
            stages[t.stage] = {"status": "running", "config_hash": t.config_hash, "started": _now(), "outputs": {}}
            futures[executor.submit(t.fn, *t.args)] = t
        save()
        for k, fut in enumerate(executor.as_completed(futures), 1):
            t = futures[fut]
            entry = stages[t.stage]
            try:
                rec = fut.result()
            except Exception as err:
                entry.update(status="failed", error=f"{type(err).__name__}: {err}",
                             traceback="".join(traceback.format_exception(err, limit=8)))
                failed.append(t.stage)
                log(f"{t.stage}: FAILED: {type(err).__name__}: {err} ({k}/{len(todo)})", progress)
                save()
                continue
            entry.update(status=rec["status"], info=rec["info"], outputs=rec["outputs"],
                         wall_time_s=rec["wall_time_s"], computed_wall_time_s=rec["wall_time_s"])
            if rec["status"] != "completed":
                entry["error"] = f"the solver ended with status {rec['status']}"
                failed.append(t.stage)
            log(f"{t.stage}: {rec['status']} in {rec['wall_time_s']:.1f} s ({k}/{len(todo)} done, "
                f"{time.perf_counter() - t_run:.0f} s elapsed)", progress)
            save()
    except KeyboardInterrupt:
        for fut, t in futures.items():
            if stages[t.stage].get("status") == "running":
                fut.cancel()
                stages[t.stage]["status"] = "interrupted"
        executor.shutdown(cancel=True)
        save()
        raise
    return failed


# --- the study runner ------------------------------------------------------------------------------------
def case_tasks(cfg, directory: Path) -> list[Task]:
    return [Task(c.stage, c.config_hash(), compute_case,
                 (c.config.to_dict(), str(directory), c.folder, c.name, c.label, c.config_hash()))
            for c in cfg.cases]


def run_parallel_study(cfg, only=None, force=False, progress=True, throw=False, figures=True, jobs=1,
                       executor=None) -> dict:
    """run_study for kinds "cases" and "bifurcation": tasks through the executor, then figures."""
    from . import study as S
    if only is not None and only not in ("figures",):
        raise ConfigError("only", only, f"'figures' or none for a study of kind {cfg.kind!r}")
    S._check_options(cfg)
    directory = cfg.path.parent
    old = S._read_manifest(directory)
    old_stages = old.get("stages") if isinstance(old.get("stages"), dict) else {}
    if cfg.kind == "cases":
        phases = [case_tasks(cfg, directory)]
    else:
        from .bifurcation import bifurcation_phases
        phases = bifurcation_phases(cfg, directory)     # the start branch, then the chunks
    tasks = [t for phase in phases for t in phase]
    names = {t.stage for t in tasks} | {"figures"}
    for name, entry in old_stages.items():
        if name not in names:
            S._retire(directory, entry)          # a case removed from the study file
    stages = {k: v for k, v in old_stages.items() if k in names}
    t0 = time.perf_counter()
    manifest = {"manifest_version": S.MANIFEST_VERSION, "study": cfg.study.to_dict(), "status": "running",
                "started": S._now(), "finished": None, "wall_time_s": None,
                "command": {"only": only, "force": force, "jobs": jobs},
                "environment": S.environment(),
                "config": {"study_toml_sha256": sha256_file(cfg.path), "normalized_sha256": cfg.config_hash(),
                           "normalized": cfg.to_dict()},
                "model": S.model_summary(cfg.params()), "stages": stages, "outputs": {}}

    def save():
        manifest["outputs"] = {}
        for entry in stages.values():
            manifest["outputs"].update(entry.get("outputs") or {})
        write_json(directory / S.MANIFEST, manifest)

    failed = []
    own = executor is None
    ex = make_executor(jobs) if own else executor
    try:
        for phase in (phases if only != "figures" else []):
            if failed and cfg.kind == "bifurcation":
                break                          # the chunks need the start branch
            failed += run_tasks(phase, directory, stages, old_stages, save, ex, force, progress)
        if figures and cfg.figures.enabled:
            failed += _figures_stage(cfg, directory, tasks, stages, old_stages, save, force, progress)
    except KeyboardInterrupt:
        manifest.update(status="interrupted", finished=S._now(), wall_time_s=round(time.perf_counter() - t0, 3))
        save()
        raise
    finally:
        if own:
            ex.shutdown()
    manifest.update(status="failed" if failed else "completed", finished=S._now(),
                    wall_time_s=round(time.perf_counter() - t0, 3))
    save()
    if failed and throw:
        raise S.StudyError(f"stage(s) {', '.join(failed)} failed (see {directory / S.MANIFEST})", manifest)
    return manifest


def _figures_stage(cfg, directory, tasks, stages, old_stages, save, force, progress) -> list[str]:
    from . import study as S
    from .io import sha256_text
    import json
    inputs = {}
    for t in tasks:
        e = stages.get(t.stage) or {}
        if e.get("status") in S.OK:
            inputs.update({r: h for r, h in (e.get("outputs") or {}).items() if r.endswith(".csv")})
    h = sha256_text(json.dumps({"figures": cfg.figures.to_dict(), "inputs": dict(sorted(inputs.items())),
                                "labels": [getattr(c, "label", "") for c in cfg.cases],
                                "bifurcation": cfg.bifurcation.to_dict() if cfg.bifurcation else None,
                                "continuation": cfg.continuation.to_dict()}, sort_keys=True))
    prev = old_stages.get("figures")
    if not force and S._fresh(directory, prev, h):
        stages["figures"] = {**prev, "status": "skipped", "wall_time_s": 0.0}
        log("figures: up to date, skipped", progress)
        save()
        return []
    t0 = time.perf_counter()
    entry = {"status": "running", "config_hash": h, "started": S._now(), "outputs": {}}
    stages["figures"] = entry
    try:
        if cfg.kind == "cases":
            outs = draw_case_figures(cfg, directory, stages)
        else:
            from .bifurcation import draw_bifurcation_figures
            outs = draw_bifurcation_figures(cfg, directory)
    except Exception as err:
        entry.update(status="failed", error=f"{type(err).__name__}: {err}",
                     traceback=traceback.format_exc(limit=8), wall_time_s=round(time.perf_counter() - t0, 3))
        log(f"figures: FAILED: {type(err).__name__}: {err}", progress)
        save()
        return ["figures"]
    S._retire(directory, prev, keep=outs)
    entry.update(status="completed", info={"figures": len(outs)}, outputs=S._digests(directory, outs),
                 wall_time_s=round(time.perf_counter() - t0, 3))
    log(f"figures: done in {entry['wall_time_s']:.1f} s: {len(outs)} figures", progress)
    save()
    return []


def draw_case_figures(cfg, directory: Path, stages: dict) -> list[str]:
    """One overlaid figure per [figures] kind, a curve family per finished case."""
    from . import plotting
    from .io import atomic_write_bytes, read_csv
    families = []
    for c in cfg.cases:
        if (stages.get(c.stage) or {}).get("status") not in ("completed", "skipped"):
            continue
        res = directory / c.folder
        sweeps = [(d, read_csv(res / f"sweep_{d}.csv")) for d in ("up", "down") if (res / f"sweep_{d}.csv").is_file()]
        families.append({"label": c.label, "branch": read_csv(res / "branch.csv"),
                         "special": read_csv(res / "special_points.csv"), "sweeps": sweeps})
    if not families:
        return []
    cont = cfg.continuation
    xlim = (cont.start, cont.stop)
    figs = plotting.case_figures(cfg.figures.kinds, families, n_mesh=cfg.params().n_mesh,
                                 parameter=cont.parameter, rms_harmonics=cfg.hbm.rms_harmonics,
                                 harmonics=cfg.hbm.harmonics, xlim=xlim, title=cfg.study.name,
                                 max_markers=cfg.figures.ni_markers or None)
    outs = []
    for fid, fig in figs.items():
        rel = f"figures/{cfg.figures.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, cfg.figures.format, cfg.figures.dpi))
        outs.append(rel)
    return outs
