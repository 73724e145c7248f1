"""Executors: what runs the tasks of a study (cases, chunks of a bifurcation diagram).

Tasks go through an :class:`Executor`: ``submit`` and ``as_completed`` as in
:mod:`concurrent.futures`. :class:`LocalExecutor` (worker processes) is the default for
``--jobs N``, :class:`SerialExecutor` runs in this process (``--jobs 1``). Another engine, e.g.
a Dask cluster, is an object with the same two methods (``dask.distributed.Client`` has them).

Each task is a stage of the manifest (``case:<name>``, ``chunk:<k>``) with the hash of its config:
:func:`run_tasks` skips the tasks that finished with an unchanged hash and unchanged files.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from gearhbm.errors import ConfigError
from gearhbm.io import atomic_write_bytes
from gearhbm.numerics.floquet import THREADS_ENV
from gearhbm.progress import clock, is_terminal, log, log_interval
from gearhbm.study.manifest import declared, inside, is_fresh, now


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

    def casualties(self, futures) -> set:
        """Of futures failed by a dead worker, those whose own worker died (here: all of them)."""
        return set(futures)

    def restart(self) -> None:
        """Make the engine usable again after a worker died."""


class LazyFuture(cf.Future):
    """Computes on first result(): a serial study records each case before starting the next."""

    def __init__(self, fn, args):
        super().__init__()
        self._call = (fn, args)

    @property
    def pending(self) -> bool:
        """Not computed yet."""
        return self._call is not None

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
        return LazyFuture(fn, args)

    def as_completed(self, futures):
        return iter(list(futures))


class LocalExecutor(Executor):
    """Long-lived worker processes on this machine.

    Spawned (no CasADi state inherited by fork) and never recycled (``max_tasks_per_child=None``),
    so each worker builds the compiled CasADi functions once and reuses them for all its cases.

    A worker that dies (SIGKILL by the out-of-memory killer, a segfault) breaks the pool: every
    pending future fails with BrokenProcessPool. :meth:`casualties` then tells which of them ran in
    the worker that died (each task reports its worker's pid when it starts), and :meth:`restart`
    makes a new pool for the others. Workers ignore SIGINT (the main process stops them: no solver
    error text from a Ctrl-C inside CVODES) and exit by themselves when the main process dies.
    """

    def __init__(self, jobs: int):
        self.jobs = jobs
        # The cores are shared out among the workers: a worker's batched Floquet calls get
        # cores / jobs threads (oversubscribed threads measured 6 % slower on a 400-case grid).
        self._threads = max(1, (os.cpu_count() or 1) // jobs)
        self._context = multiprocessing.get_context("spawn")
        self._started = self._context.SimpleQueue()     # (task id, worker pid) when a task starts
        self._ids: dict = {}                            # future -> task id
        self._where: dict = {}                          # task id -> pid of the worker it started in
        self._next = 0
        self._workers: dict = {}                        # pid -> Process, every worker of this pool
        self._pool = self._new_pool()

    def _new_pool(self):
        return cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=self._context, max_tasks_per_child=None,
                                      initializer=_init_worker, initargs=(self._threads, os.getpid(), self._started))

    def _remember_workers(self) -> None:
        # The pool's own table of its processes (a stdlib detail): their exit codes tell a worker
        # that died from one the pool terminated after the break. Missing, nothing is attributed.
        self._workers.update(getattr(self._pool, "_processes", None) or {})

    def submit(self, fn, *args):
        self._next += 1
        fut = self._pool.submit(_tracked, self._next, fn, *args)
        self._ids[fut] = self._next
        self._remember_workers()
        return fut

    def as_completed(self, futures):
        return cf.as_completed(list(futures))

    def casualties(self, futures) -> set:
        """Of the futures failed by a broken pool, those whose own worker died (not terminated after).

        None when the worker died idle. Without the pool's process table, every future that had
        started counts (a task that kills its worker each time must not be retried forever).
        """
        self._pool.shutdown(wait=True)                  # the broken pool joins its workers first
        while not self._started.empty():
            task, pid = self._started.get()
            self._where[task] = pid
        started = {f: self._where[self._ids[f]] for f in futures if self._ids.get(f) in self._where}
        if not self._workers:
            return set(started) or set(futures)
        # The pool terminates (SIGTERM) its other workers after a break; any other end is a death.
        dead = {pid for pid, proc in self._workers.items() if proc.exitcode not in (None, -signal.SIGTERM)}
        return {f for f, pid in started.items() if pid in dead}

    def restart(self) -> None:
        """A new pool after a worker died (the old one is unusable)."""
        self._pool.shutdown(wait=True)
        self._workers, self._ids = {}, {}
        self._pool = self._new_pool()

    def shutdown(self, cancel: bool = False) -> None:
        if cancel:
            # Interrupted: stop the running cases now instead of waiting for them to finish.
            self._remember_workers()
            for proc in list(self._workers.values()):
                if proc.is_alive():
                    proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def is_broken_pool(err: BaseException | None) -> bool:
    """The error a future gets when a worker of its local pool died."""
    return isinstance(err, BrokenProcessPool)


_STARTED: list = []         # in a worker: the queue its tasks report their start to


def _tracked(task: int, fn, *args):
    if _STARTED:
        _STARTED[0].put((task, os.getpid()))
    return fn(*args)


def _init_worker(threads: int, parent: int | None = None, started=None) -> None:
    os.environ[THREADS_ENV] = str(threads)
    if started is not None:
        _STARTED.append(started)
    if parent is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True, name="gearhbm-parent-watch").start()


def _exit_with_parent(parent: int, every: float = 1.0) -> None:
    """A worker's watchdog: exit when the main process is gone (killed, so it could not stop us)."""
    while os.getppid() == parent:
        time.sleep(every)
    os._exit(1)


def _run_single_threaded(fn, *args):
    """Run a task with one thread for its batched CasADi calls (a Dask worker per core)."""
    os.environ[THREADS_ENV] = "1"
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


def store_files(directory: Path, rec: dict) -> None:
    """Write the files a worker sent back, each atomically, checking them against their digests.

    The record keeps its files until its manifest entry is written (:func:`_record`): a Ctrl-C in
    the middle of the writes leaves the task running, and the harvest after it writes them all again.
    """
    for rel, data in (rec.get("files") or {}).items():
        if hashlib.sha256(data).hexdigest() != rec["outputs"].get(rel):
            raise RuntimeError(f"{rel}: the contents do not match the digest the worker recorded")
        target = inside(directory, rel)
        if target is None:
            raise RuntimeError(f"{rel}: a worker sent a file outside the study folder")
        atomic_write_bytes(target, data)


# --- running tasks as manifest stages --------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """A stage computed by a worker: fn(*args) returns a record as compute_case does."""

    stage: str
    config_hash: str
    fn: object
    args: tuple
    outputs: tuple | None = None      # fnmatch patterns of the files it may write (None: any)


def run_tasks(tasks, directory: Path, stages: dict, old: dict, save, executor: Executor,
              force: bool = False, progress: bool = True, on_record=None) -> list[str]:
    """Run the tasks that are not up to date; record each as a stage. Returns the failed stages.

    `on_record(stage)` is called after each task's files and manifest entry are written (the
    summary table is rewritten there). On Ctrl-C, tasks that had already finished are recorded
    before the rest are marked interrupted: no finished case is lost.
    """
    todo = []
    for t in tasks:
        prev = old.get(t.stage)
        if not force and is_fresh(directory, prev, t.config_hash, t.outputs, t.stage):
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
    counter = TaskCounter(len(todo))
    idle_breaks = 0
    try:
        while todo:
            broken = _run_round(todo, futures, seen, directory, stages, failed, counter, progress, save, executor,
                                on_record)
            if not broken:
                break
            # A worker died (killed, out of memory, crashed): its own case fails, the others rerun.
            dead = executor.casualties(broken)
            idle_breaks = 0 if dead or len(broken) < len(todo) else idle_breaks + 1
            if idle_breaks >= 3:            # breaks with no progress and nobody to blame: give up on them
                dead = set(broken)
            for fut in dead:
                t = futures[fut]
                stages[t.stage].update(status="failed", error="worker died (the process running this task "
                                       "was killed or crashed)")
                failed.append(t.stage)
                seen.add(fut)
                log(f"{t.stage}: FAILED: worker died {counter.tick()}", progress)
                if on_record is not None:
                    on_record(t.stage)
            save()
            todo = [futures[f] for f in broken if f not in dead]
            if todo:
                log(f"a worker died: restarting the workers for {len(todo)} task(s)", progress)
                executor.restart()
    except KeyboardInterrupt:
        _harvest(futures, seen, directory, stages, failed, counter, progress)
        executor.shutdown(cancel=True)
        save()
        raise
    return failed


def _run_round(todo, futures, seen, directory, stages, failed, counter, progress, save, executor, on_record):
    """Submit `todo` and record each as it finishes; returns the futures a dead worker took down."""
    current = {}
    for t in todo:
        fut = executor.submit(t.fn, *t.args)
        futures[fut] = current[fut] = t
    _mark_running(todo, stages)
    save()
    broken = []
    for fut in executor.as_completed(current):
        if _died_with_worker(fut):
            broken.append(fut)
            continue
        _record(fut, futures[fut], directory, stages, failed, counter, progress)
        seen.add(fut)
        if on_record is not None:
            on_record(futures[fut].stage)
        save()                  # one manifest write per case: it is large for big grids
    return broken


def _died_with_worker(fut) -> bool:
    if isinstance(fut, LazyFuture) and fut.pending:
        return False
    try:
        return is_broken_pool(fut.exception(timeout=0))
    except Exception:           # cancelled, or an engine whose futures say nothing of this
        return False


class TaskCounter:
    """Counts, rate and ETA of a task list, for the per-task status line.

    On a terminal every finished task gets its line. In a log (stderr not a terminal) a finished
    task is reported only when :func:`gearhbm.progress.log_interval` seconds have passed since the
    last line, and the last task always: a 400-case grid writes a line every ~10 s, not 400.
    Failures are always reported.
    """

    def __init__(self, total: int, every: float | None = None, clock_fn=None):
        self.clock = time.perf_counter if clock_fn is None else clock_fn
        self.total, self.done, self.t0 = total, 0, self.clock()
        self.every = (0.0 if is_terminal(sys.stderr) else log_interval()) if every is None else every
        self._last = self.t0

    def tick(self) -> str:
        """Count one finished task; the ``[done/total, rate, elapsed, ETA]`` text of its line."""
        self.done += 1
        elapsed = self.clock() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        return (f"[{self.done}/{self.total}, {rate:.3g} tasks/s, {clock(elapsed)} elapsed"
                + (f", ETA {clock(eta)}]" if self.done < self.total else "]"))

    def due(self) -> bool:
        """Report the task just counted (see the class notes)."""
        now = self.clock()
        if self.every <= 0 or self.done >= self.total or now - self._last >= self.every:
            self._last = now
            return True
        return False


def _mark_running(todo, stages) -> None:
    for t in todo:
        stages[t.stage] = {"status": "running", "config_hash": t.config_hash, "started": now(), "outputs": {}}


def _record(fut, t, directory, stages, failed, counter, progress) -> None:
    """One finished task into the study: its files, then its manifest entry."""
    entry = stages[t.stage]
    try:
        rec = fut.result()
        bad = [rel for rel in rec["outputs"] if not declared(rel, t.outputs)]
        if bad:
            raise RuntimeError(f"the task wrote files it does not declare: {bad}")
        store_files(directory, rec)
    except Exception as err:
        entry.update(status="failed", error=f"{type(err).__name__}: {err}",
                     traceback="".join(traceback.format_exception(err, limit=8)))
        failed.append(t.stage)
        log(f"{t.stage}: FAILED: {type(err).__name__}: {err} {counter.tick()}", progress)
        return
    entry.update(status=rec["status"], info=rec["info"], outputs=rec["outputs"],
                 wall_time_s=rec["wall_time_s"], computed_wall_time_s=rec["wall_time_s"])
    rec.pop("files", None)          # written and recorded: the bytes need not stay in memory
    if rec.get("worker"):
        entry["worker"] = rec["worker"]
    if rec["status"] not in ("completed", "ended_early"):      # ended_early: final files, range short
        entry["error"] = f"the solver ended with status {rec['status']}"
        failed.append(t.stage)
    line = f"{t.stage}: {rec['status']} in {rec['wall_time_s']:.1f} s {counter.tick()}"
    log(line, progress and (rec["status"] != "completed" or counter.due()))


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
    if isinstance(fut, LazyFuture) and fut.pending:
        return False
    try:
        return fut.done() and not fut.cancelled() and fut.exception(timeout=0) is None
    except BaseException:
        return False


