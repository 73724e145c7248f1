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
import multiprocessing
import os
import re
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearhbm.errors import ConfigError
from gearhbm.io import atomic_write_bytes, sha256_file, write_json
from gearhbm.progress import clock, log

from gearhbm.study.grid import axis_values, case_axes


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


class _LazyFuture(cf.Future):
    """Computes on first result(): a serial study records each case before starting the next."""

    def __init__(self, fn, args):
        super().__init__()
        self._call = (fn, args)

    def result(self, timeout=None):
        if self._call is not None:
            fn, args = self._call
            self._call = None
            try:
                self.set_result(fn(*args))
            except Exception as err:    # the record says what failed; the others still run
                self.set_exception(err)
        return super().result(timeout)


class SerialExecutor(Executor):
    """Runs each task in this process, one at a time, as its result is asked for (``--jobs 1``)."""

    def submit(self, fn, *args):
        return _LazyFuture(fn, args)

    def as_completed(self, futures):
        return iter(list(futures))


class LocalExecutor(Executor):
    """Long-lived worker processes on this machine.

    Spawned (no CasADi state inherited by fork) and never recycled (``max_tasks_per_child=None``),
    so each worker builds the compiled CasADi functions once and reuses them for all its cases.
    """

    def __init__(self, jobs: int):
        self.jobs = jobs
        # The cores are shared out among the workers: a worker's batched Floquet calls get
        # cores / jobs threads (oversubscribed threads measured 6 % slower on a 400-case grid).
        threads = max(1, (os.cpu_count() or 1) // jobs)
        self._pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                            max_tasks_per_child=None, initializer=_init_worker,
                                            initargs=(threads,))

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def as_completed(self, futures):
        return cf.as_completed(list(futures))

    def shutdown(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def _init_worker(threads: int) -> None:
    from gearhbm.numerics.floquet import THREADS_ENV
    os.environ[THREADS_ENV] = str(threads)


def _run_single_threaded(fn, *args):
    """Run a task with one thread for its batched CasADi calls (a Dask worker per core)."""
    _init_worker(1)
    return fn(*args)


_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+:\d{1,5}$")


class DaskExecutor(Executor):
    """Tasks on a Dask distributed cluster (``--scheduler tcp://HOST:PORT``).

    Workers need gearhbm installed (tasks are shipped as references to module functions).
    Results come back as file contents and are written here, so workers need no shared disk.
    Run workers with one thread each (``dask worker ADDRESS --nthreads 1 --nworkers N``):
    a case is single-threaded CPU work and the CasADi caches are per process.
    """

    def __init__(self, address: str | None = None, client=None, timeout: float = 10.0):
        self._own = client is None
        if client is None:
            client = _dask_client(address, timeout)
        self._client = client
        self._futures = []

    def submit(self, fn, *args):
        # One worker per core is the layout asked for above: one Floquet thread per task too.
        fut = self._client.submit(_run_single_threaded, fn, *args, pure=False)
        self._futures.append(fut)
        return fut

    def as_completed(self, futures):
        from distributed import as_completed
        return as_completed(list(futures))

    def shutdown(self, cancel: bool = False) -> None:
        if cancel and self._futures:
            self._client.cancel(self._futures)
        self._futures = []
        if self._own:
            self._client.close()


def _dask_client(address: str | None, timeout: float):
    if not isinstance(address, str) or not _ADDRESS.match(address):
        raise ConfigError("--scheduler", address, "a Dask scheduler address tcp://HOST:PORT")
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler", address, "an installed 'distributed' package "
                          "(pip install 'gearhbm[dask]')") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as err:
        raise ConfigError("--scheduler", address, f"a reachable Dask scheduler ({type(err).__name__}: {err})") from None


def make_executor(jobs: int = 1, scheduler: str | None = None) -> Executor:
    """The executor for ``--jobs N`` (local processes) or ``--scheduler tcp://HOST:PORT`` (Dask)."""
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ConfigError("--jobs", jobs, "an integer >= 1")
    if scheduler is not None:
        return DaskExecutor(scheduler)
    return SerialExecutor() if jobs == 1 else LocalExecutor(jobs)


# --- one case (runs in a worker) ---------------------------------------------------------------------
def compute_case(config: dict, folder: str, name: str, label: str, config_hash: str) -> dict:
    """Compute one case; return its stage record with the files' contents (``files``).

    The case is computed in a private temporary folder and its files travel back in the record:
    the caller writes them (atomically) into the study folder, so a worker on another machine
    needs no shared disk and nothing half-written ever lands in the study.
    """
    with tempfile.TemporaryDirectory(prefix="gearhbm-case-") as tmp:
        rec = _compute_into(Path(tmp), config, folder, name, label, config_hash)
        rec["files"] = {rel: (Path(tmp) / rel).read_bytes() for rel in rec["outputs"]}
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


def _compute_into(d: Path, config: dict, folder: str, name: str, label: str, config_hash: str) -> dict:
    from gearhbm.study.config import StudyConfig
    from gearhbm.study.runner import _run_hbm, _run_ni
    cfg = StudyConfig.from_dict(config)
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


def store_files(directory: Path, rec: dict) -> None:
    """Write the files a worker sent back, each atomically, checking them against their digests."""
    import hashlib
    for rel, data in (rec.pop("files", None) or {}).items():
        if hashlib.sha256(data).hexdigest() != rec["outputs"].get(rel):
            raise RuntimeError(f"{rel}: the contents do not match the digest the worker recorded")
        atomic_write_bytes(directory / rel, data)


# --- running tasks as manifest stages --------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """A stage computed by a worker: fn(*args) returns a record as compute_case does."""

    stage: str
    config_hash: str
    fn: object
    args: tuple


def run_tasks(tasks, directory: Path, stages: dict, old: dict, save, executor: Executor,
              force: bool = False, progress: bool = True, on_record=None) -> list[str]:
    """Run the tasks that are not up to date; record each as a stage. Returns the failed stages.

    `on_record(stage)` is called after each task's files and manifest entry are written (the
    summary table is rewritten there). On Ctrl-C, tasks that had already finished are recorded
    before the rest are marked interrupted: no finished case is lost.
    """
    from gearhbm.study.runner import _fresh
    todo = []
    for t in tasks:
        prev = old.get(t.stage)
        if not force and _fresh(directory, prev, t.config_hash):
            stages[t.stage] = {**prev, "status": "skipped", "wall_time_s": 0.0}
        else:
            todo.append(t)
    save()
    if len(todo) < len(tasks):
        log(f"{len(tasks) - len(todo)} task(s) up to date, skipped", progress)
    if not todo:
        return []
    log(f"{len(todo)} task(s) to run", progress)
    futures, failed, seen = {}, [], set()
    counter = _Counter(len(todo))
    try:
        for t in todo:
            futures[executor.submit(t.fn, *t.args)] = t
        _mark_running(todo, stages)
        save()
        for fut in executor.as_completed(futures):
            _record(fut, futures[fut], directory, stages, failed, counter, progress)
            seen.add(fut)
            if on_record is not None:
                on_record(futures[fut].stage)
            save()                  # one manifest write per case: it is large for big grids
    except KeyboardInterrupt:
        _harvest(futures, seen, directory, stages, failed, counter, progress)
        executor.shutdown(cancel=True)
        save()
        raise
    return failed


class _Counter:
    """Counts, rate and ETA of a task list, for the per-task status line."""

    def __init__(self, total: int):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()

    def tick(self) -> str:
        self.done += 1
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        return (f"[{self.done}/{self.total}, {rate:.3g} tasks/s, {clock(elapsed)} elapsed"
                + (f", ETA {clock(eta)}]" if self.done < self.total else "]"))


def _mark_running(todo, stages) -> None:
    from gearhbm.study.runner import _now
    for t in todo:
        stages[t.stage] = {"status": "running", "config_hash": t.config_hash, "started": _now(), "outputs": {}}


def _record(fut, t, directory, stages, failed, counter, progress) -> None:
    """One finished task into the study: its files, then its manifest entry."""
    entry = stages[t.stage]
    try:
        rec = fut.result()
        store_files(directory, rec)
    except Exception as err:
        entry.update(status="failed", error=f"{type(err).__name__}: {err}",
                     traceback="".join(traceback.format_exception(err, limit=8)))
        failed.append(t.stage)
        log(f"{t.stage}: FAILED: {type(err).__name__}: {err} {counter.tick()}", progress)
        return
    entry.update(status=rec["status"], info=rec["info"], outputs=rec["outputs"],
                 wall_time_s=rec["wall_time_s"], computed_wall_time_s=rec["wall_time_s"])
    if rec.get("worker"):
        entry["worker"] = rec["worker"]
    if rec["status"] != "completed":
        entry["error"] = f"the solver ended with status {rec['status']}"
        failed.append(t.stage)
    log(f"{t.stage}: {rec['status']} in {rec['wall_time_s']:.1f} s {counter.tick()}", progress)


def _harvest(futures, seen, directory, stages, failed, counter, progress) -> None:
    """After Ctrl-C: record the tasks that finished but were not yet recorded; mark the rest."""
    for fut, t in futures.items():
        if fut in seen or stages[t.stage].get("status") != "running":
            continue
        if _finished(fut):
            _record(fut, t, directory, stages, failed, counter, progress)
        else:
            fut.cancel()
            stages[t.stage]["status"] = "interrupted"


def _finished(fut) -> bool:
    """Done with a result (not lazy, not cancelled, no exception)."""
    if isinstance(fut, _LazyFuture) and fut._call is not None:
        return False
    try:
        return fut.done() and not fut.cancelled() and fut.exception(timeout=0) is None
    except BaseException:
        return False


# --- the summary table ------------------------------------------------------------------------------
SUMMARY, TIMING = "results/summary.csv", "results/timing.csv"


class SummaryTable:
    """``results/summary.csv``: one row per case in study order, rewritten as cases finish.

    Every column is a pure function of the case's config (its files), so two runs of a study,
    wherever they ran, give the same bytes. Wall times and workers, which do differ from run to
    run, go to ``results/timing.csv``.
    """

    def __init__(self, cfg, directory: Path, stages: dict):
        self.cases = {c.stage: c for c in cfg.cases}
        self.directory, self.stages = directory, stages
        self.axes = case_axes(cfg.cases)
        self.parameter, self.n_mesh = cfg.continuation.parameter, cfg.params().n_mesh
        self.rows: dict = {}

    def update(self, stage: str) -> None:
        if stage in self.cases:
            self.rows[stage] = self._row(self.cases[stage])

    def _row(self, case) -> dict:
        from gearhbm.study.runner import OK
        from gearhbm.results.summary import branch_summary, read_case
        e = self.stages.get(case.stage) or {}
        st = e.get("status") or "pending"
        hbm = (e.get("info") or {}).get("hbm") or {}
        row = {"name": case.name, **axis_values(case), "status": "completed" if st in OK else st,
               "solver_status": hbm.get("result_status", ""),
               "message": hbm.get("message", "") if st in OK else e.get("error", "")}
        if st in OK:
            row.update(branch_summary(*read_case(self.directory / case.folder), self.parameter, self.n_mesh))
        return row

    def ordered(self) -> list[dict]:
        for stage in self.cases:
            if stage not in self.rows:
                self.update(stage)
        return [self.rows[stage] for stage in self.cases]

    def write(self) -> list[str]:
        from gearhbm.io import write_rows_csv
        from gearhbm.results.summary import summary_columns
        header = summary_columns(self.axes, self.parameter, self.n_mesh)
        write_rows_csv(self.directory / SUMMARY, self.ordered(), header=header)
        timing = [{"name": c.name, "status": (self.stages.get(s) or {}).get("status", "pending"),
                   "wall_time_s": (self.stages.get(s) or {}).get("computed_wall_time_s", ""),
                   "worker": (self.stages.get(s) or {}).get("worker", "")} for s, c in self.cases.items()]
        write_rows_csv(self.directory / TIMING, timing, header=["name", "status", "wall_time_s", "worker"])
        return [SUMMARY, TIMING]


# --- the study runner ------------------------------------------------------------------------------------
def case_tasks(cfg, directory: Path) -> list[Task]:
    return [Task(c.stage, c.config_hash(), compute_case,
                 (c.config.to_dict(), c.folder, c.name, c.label, c.config_hash()))
            for c in cfg.cases]


def run_parallel_study(cfg, only=None, force=False, progress=True, throw=False, figures=True, jobs=1,
                       executor=None) -> dict:
    """run_study for kinds "cases" and "bifurcation": tasks through the executor, then figures."""
    from gearhbm.study import runner as S
    if only is not None and only not in ("figures",):
        raise ConfigError("only", only, f"'figures' or none for a study of kind {cfg.kind!r}")
    S._check_options(cfg)
    directory = cfg.path.parent
    old = S._read_manifest(directory)
    old_stages = old.get("stages") if isinstance(old.get("stages"), dict) else {}
    if cfg.kind == "cases":
        phases = [case_tasks(cfg, directory)]
    else:
        from gearhbm.study.bifurcation import bifurcation_phases
        phases = bifurcation_phases(cfg, directory, show=bool(progress))   # start branch, then chunks
    tasks = [t for phase in phases for t in phase]
    names = {t.stage for t in tasks} | {"figures", "summary"}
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
    table = SummaryTable(cfg, directory, stages) if cfg.kind == "cases" else None
    on_record = None
    if table is not None:
        def on_record(stage):
            table.update(stage)
            stages["summary"] = {"status": "completed", "outputs": S._digests(directory, table.write())}
    own = executor is None
    ex = make_executor(jobs) if own else executor
    try:
        for phase in (phases if only != "figures" else []):
            if failed and cfg.kind == "bifurcation":
                break                          # the chunks need the start branch
            failed += run_tasks(phase, directory, stages, old_stages, save, ex, force, progress, on_record)
        if table is not None:
            on_record(None)                     # every row, also when nothing ran
            save()
        if figures and cfg.figures.enabled:
            failed += _figures_stage(cfg, directory, tasks, stages, old_stages, save, force, progress, table)
    except KeyboardInterrupt:
        if table is not None:
            table.rows.clear()                  # cases recorded after Ctrl-C are in the table too
            on_record(None)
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


def _figures_stage(cfg, directory, tasks, stages, old_stages, save, force, progress, table=None) -> list[str]:
    from gearhbm.study import runner as S
    from gearhbm.io import sha256_text
    import json
    inputs = {}
    for t in tasks:
        e = stages.get(t.stage) or {}
        if e.get("status") in S.OK:
            inputs.update({r: h for r, h in (e.get("outputs") or {}).items() if r.endswith(".csv")})
    h = sha256_text(json.dumps({"figures": cfg.figures.to_dict(), "inputs": dict(sorted(inputs.items())),
                                "labels": [getattr(c, "label", "") for c in cfg.cases],
                                "bifurcation": cfg.bifurcation.to_dict() if cfg.bifurcation else None,
                                "maps": cfg.maps.to_dict() if cfg.maps else None,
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
            outs = draw_case_figures(cfg, directory, stages) if cfg.figures.kinds else []
            if cfg.maps is not None:
                outs += draw_maps(cfg, directory, table.ordered())
        else:
            from gearhbm.study.bifurcation import draw_bifurcation_figures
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
    from gearhbm import plotting
    from gearhbm.io import atomic_write_bytes, read_csv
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


def draw_maps(cfg, directory: Path, rows: list[dict]) -> list[str]:
    """Heat maps of the [maps] quantities over (x, y), and the stability chart over (Lambda, chart)."""
    from gearhbm import plotting
    from gearhbm.io import atomic_write_bytes
    from gearhbm.results.summary import chart_cases, grid_of
    from gearhbm.results.summary import read_case, stable_count
    mp, fmt, dpi = cfg.maps, cfg.figures.format, cfg.figures.dpi
    done = [r for r in rows if r["status"] == "completed"]
    figs = {}
    if mp.x is not None and done:
        design = (mp.design[mp.x], mp.design[mp.y]) if mp.x in mp.design and mp.y in mp.design else None
        # A branch that ended early (max_steps, step_too_small) only bounds its numbers: grey.
        whole = [r for r in done if r["solver_status"] == "completed"]
        for q in mp.quantities:
            xs, ys, Z = grid_of(whole, mp.x, mp.y, q)
            figs[f"map_{q}"] = plotting.figure_heat_map(
                xs, ys, Z, plotting.parameter_label(mp.x, mp.labels), plotting.parameter_label(mp.y, mp.labels),
                plotting.quantity_label(q), design=design, title=cfg.study.name)
    if mp.chart is not None and done:
        picked = chart_cases(done, mp.chart, case_axes(cfg.cases), mp.design)
        c = cfg.continuation
        lam = np.round(np.arange(c.start, c.stop + mp.chart_step / 2, mp.chart_step), 12)
        by_name = {case.name: case for case in cfg.cases}
        counts = np.array([stable_count(*read_case(directory / by_name[r["name"]].folder), lam, c.parameter)
                           for r in picked])
        figs["stability_chart"] = plotting.figure_stability_chart(
            lam, [r[mp.chart] for r in picked], counts, plotting.parameter_label(mp.chart, mp.labels),
            design_y=mp.design.get(mp.chart), title=cfg.study.name, parameter=c.parameter)
    outs = []
    for fid, fig in figs.items():
        rel = f"figures/{cfg.figures.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, fmt, dpi))
        outs.append(rel)
    return outs
