"""A persistent, process-safe cache of compiled CasADi functions (shared libraries).

Why shared libraries (``CodeGenerator`` -> gcc -> ``casadi.external``) rather than JIT functions
serialised with ``jit_serialize="embed"`` and ``Function.load``: both give the same machine code
and bit-identical numbers (measured on the Floquet RK4 monodromy, R = 3: max |diff| 0), but

- loading: ``casadi.external`` is a ``dlopen``, 0.1 ms; ``Function.load`` of the embedded form
  deserialises the whole symbolic graph and the stage table again, 40-60 ms and 1.9 MB per
  function at R = 3 (more at R = 15), which is what the cache is meant to save;
- trust: an entry is one plain file whose SHA-256 is checked against its header before it is
  loaded, with the compiler and flags chosen here and recorded in its key, not CasADi's
  defaults of the day.

Layout of the cache folder (:func:`cache_dir`, ``compiled/`` inside it): per entry
``<key digest>.json`` (the header: the full key and the digest of the library) and
``<key digest>-<library digest>.so``, and ``<key digest>.<name>.usage`` (seconds processes
spent interpreting the function, for a caller's rent-or-buy rule). A library file is named by its own content digest, so it
never changes once written; every file is written to a temporary name in the same folder and
moved into place with ``os.replace``, so processes or Dask workers filling the cache at the
same time only ever see complete files. A header that does not parse, names another key, or
a library whose digest differs is ignored and the entry rebuilt (never trusted).

Environment: ``GEARHBM_CACHE_DIR`` (the folder; default ``$XDG_CACHE_HOME/gearhbm`` or
``~/.cache/gearhbm``), ``GEARHBM_CACHE=off`` (compile in a private temporary folder, store
nothing).
"""
from __future__ import annotations

import atexit
import hashlib
import json
import logging
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

from gearhbm import __version__

_log = logging.getLogger(__name__)

CACHE_DIR_ENV = "GEARHBM_CACHE_DIR"
CACHE_SWITCH_ENV = "GEARHBM_CACHE"          # "off": no persistent cache
COMPILER = "gcc"
# -O1: as fast as -O3 here (within 10 %) and compiles in 0.65 s instead of 1.1 s.
# -ffinite-math-only lets gcc inline fmax/fmin (the dead zone) as maxsd/minsd instead of calling
# libm; callers check inputs finite before a call and outputs after it.
FLAGS = ("-O1", "-ffinite-math-only", "-w", "-fPIC", "-shared")
FORMAT = 1                                  # of the header; a different one is a foreign entry

__all__ = ["CACHE_DIR_ENV", "CACHE_SWITCH_ENV", "COMPILER", "FLAGS", "cache_dir", "enabled",
           "compiler_identity", "source_digest", "load", "load_or_compile", "load_or_build_library", "info", "clear", "CompileError",
           "interpreted_seconds", "add_interpreted_seconds"]


class CompileError(RuntimeError):
    """No working C compiler, or it failed on the generated code."""


def cache_dir() -> Path:
    """The folder of the persistent cache (not created here)."""
    env = os.environ.get(CACHE_DIR_ENV, "").strip()
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg) if xdg else Path.home() / ".cache") / "gearhbm"


def enabled() -> bool:
    return os.environ.get(CACHE_SWITCH_ENV, "").strip().lower() not in ("off", "0", "no", "false")


def _entries_dir() -> Path:
    return cache_dir() / "compiled"


_COMPILER_ID: dict = {}


def compiler_identity() -> str:
    """Path and first line of ``gcc --version`` (part of every key; asked once per process)."""
    if COMPILER not in _COMPILER_ID:
        path = shutil.which(COMPILER)
        ident = ""
        if path:
            try:
                out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
                ident = f"{path} {out.stdout.splitlines()[0] if out.stdout else ''}"
            except (OSError, subprocess.SubprocessError):
                ident = ""
        _COMPILER_ID[COMPILER] = ident
    return _COMPILER_ID[COMPILER]


_SOURCE_DIGESTS: dict = {}


def source_digest(modules) -> str:
    """SHA-256 of the source files of ``modules`` (the code a function is built from), so an
    edit of the builder invalidates its entries even without a version bump."""
    names = tuple(m.__name__ for m in modules)
    if names not in _SOURCE_DIGESTS:
        h = hashlib.sha256()
        for m in modules:
            h.update(m.__name__.encode())
            h.update(Path(m.__file__).read_bytes())
        _SOURCE_DIGESTS[names] = h.hexdigest()
    return _SOURCE_DIGESTS[names]


def _full_key(structure: dict) -> dict:
    return {"format": FORMAT, "structure": structure, "gearhbm": __version__,
            "casadi": ca.__version__, "compiler": compiler_identity(), "flags": list(FLAGS),
            "machine": platform.machine(), "platform": sys.platform}


def _digest(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _load_entry(name: str, key: dict, kd: str, opener=None):
    """The cached function of this key, or None when absent, foreign or corrupt.

    ``opener(path)`` turns the checked library into the object returned; default
    ``casadi.external(name, path)``."""
    folder = _entries_dir()
    header = folder / f"{kd}.json"
    try:
        meta = json.loads(header.read_text(encoding="utf-8"))
        if meta.get("key") != key or meta.get("name") != name:
            _log.info("compiled cache: foreign entry %s, rebuilding", header.name)
            return None
        lib = folder / meta["library"]
        if lib.name != f"{kd}-{meta['sha256'][:16]}.so" or _file_digest(lib) != meta["sha256"]:
            _log.warning("compiled cache: corrupt entry %s, rebuilding", header.name)
            return None
        return ca.external(name, str(lib)) if opener is None else opener(lib)
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RuntimeError) as err:
        _log.warning("compiled cache: unreadable entry %s (%s), rebuilding", header.name,
                     str(err).splitlines()[0] if str(err) else type(err).__name__)
        return None


def _compile(function: ca.Function, folder: Path) -> Path:
    """Generate C for ``function`` and compile it into a shared library inside ``folder``."""
    base = f"{function.name()}_gen"
    src = folder / f"{base}.c"
    gen = ca.CodeGenerator(src.name, {"with_header": False})
    gen.add(function)
    gen.generate(str(folder) + os.sep)
    return _gcc(src, folder / f"{base}.so", ())


def _gcc(src: Path, lib: Path, link_args) -> Path:
    """Compile ``src`` with :data:`FLAGS` into the shared library ``lib``."""
    path = shutil.which(COMPILER)
    if not path:
        raise CompileError(f"no C compiler '{COMPILER}' on PATH")
    run = subprocess.run([path, *FLAGS, str(src), "-o", str(lib), *link_args], capture_output=True, text=True)
    if run.returncode in (-signal.SIGINT, -signal.SIGTERM):
        # The compiler was stopped by a Ctrl-C (or SIGTERM) meant for us: an interrupt, not a
        # compile failure to fall back from.
        raise KeyboardInterrupt
    if run.returncode != 0 or not lib.exists():
        raise CompileError(f"{COMPILER} failed: {(run.stderr or run.stdout).strip()[:300]}")
    return lib


_PRIVATE: list = []


def _private_dir() -> Path:
    """Per-process temporary folder for libraries when the cache is off or not writable."""
    if not _PRIVATE:
        _PRIVATE.append(Path(tempfile.mkdtemp(prefix="gearhbm_jit_")))
        atexit.register(_remove_private_dir)
    return _PRIVATE[0]


def _remove_private_dir() -> None:
    """At exit: the private libraries are no longer loaded; leave nothing in the temp folder."""
    while _PRIVATE:
        shutil.rmtree(_PRIVATE.pop(), ignore_errors=True)


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load(name: str, structure: dict, opener=None):
    """The cached compiled function of ``structure``, or None (absent, foreign, corrupt, or the
    cache is off). Never compiles. ``opener(path)``: as in :func:`load_or_build_library`
    (whose ``link_args`` must then be in ``structure``)."""
    if not enabled():
        return None
    key = _full_key(structure)
    return _load_entry(name, key, _digest(key), opener)


def load_or_build_library(sources: dict, name: str, structure: dict, link_args=(), opener=None):
    """A shared library of hand-written and generated C: loaded from the cache, or compiled.

    The same entries, checks and atomic writes as :func:`load_or_compile`, for a library that
    is loaded with ``ctypes`` rather than ``casadi.external``.

    Parameters
    ----------
    sources : dict
        File name -> C source text, written side by side; the first one is compiled (it may
        ``#include`` the others).
    name : the entry's name (recorded in its header).
    structure : JSON-serialisable description of everything the library depends on besides
        the versions, compiler and flags (include a digest of ``sources``).
    link_args : extra compiler arguments after the output (libraries, rpath); part of the key.
    opener : callable, optional
        ``opener(path)`` -> the object returned (default: the path itself).

    Returns
    -------
    (object, seconds, loaded) as :func:`load_or_compile`. Raises :class:`CompileError`.
    """
    structure = dict(structure, link_args=list(link_args))

    def make(work: Path) -> Path:
        for file_name, text in sources.items():
            (work / file_name).write_text(text, encoding="utf-8")
        return _gcc(work / next(iter(sources)), work / f"{name}.so", link_args)
    return _cached_build(name, structure, make, opener or (lambda path: path))


def _cached_build(name: str, structure: dict, make, opener):
    """(object, seconds, loaded): the cache entry of ``structure`` opened by ``opener(path)``,
    or ``make(work_folder)`` -> a fresh library, stored in the cache (written to a temporary
    name, then renamed) and opened; compiled privately when the cache is off or not writable."""
    t0 = time.perf_counter()
    key = _full_key(structure)
    kd = _digest(key)
    if enabled():
        f = _load_entry(name, key, kd, opener)
        if f is not None:
            return f, time.perf_counter() - t0, True
    folder = _entries_dir()
    persistent = enabled()
    if persistent:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            work = Path(tempfile.mkdtemp(dir=folder, prefix=".build-"))
        except OSError as err:
            _log.warning("compiled cache %s not writable (%s): compiling privately", folder, err)
            persistent = False
    if not persistent:
        work = Path(tempfile.mkdtemp(dir=_private_dir(), prefix="build-"))
    try:
        lib = make(work)
        if not persistent:
            return opener(lib), time.perf_counter() - t0, False
        return opener(_store(lib, folder, kd, key, name)), time.perf_counter() - t0, False
    finally:
        if persistent:
            shutil.rmtree(work, ignore_errors=True)


def _store(lib: Path, folder: Path, kd: str, key: dict, name: str) -> Path:
    """Move a fresh library into the cache under its content digest and write its header."""
    sha = _file_digest(lib)
    final = folder / f"{kd}-{sha[:16]}.so"
    if not final.exists() or _file_digest(final) != sha:
        _write_atomic(final, lib.read_bytes())
    header = {"key": key, "name": name, "library": final.name, "sha256": sha,
              "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    _write_atomic(folder / f"{kd}.json", json.dumps(header, indent=1, sort_keys=True).encode())
    return final


def load_or_compile(build, name: str, structure: dict):
    """The compiled function of ``structure``: loaded from the cache, or built and compiled.

    Parameters
    ----------
    build : callable returning the (interpreted) ``casadi.Function`` to compile, called only
        on a cache miss; its name must be ``name``.
    name : the function's name (the symbol in the library).
    structure : JSON-serialisable description of everything the function depends on besides
        the versions, compiler and flags (shape, sizes, options, builder source digest).

    Returns
    -------
    (function, seconds, loaded): the external function, the time spent, and whether it came
    from the cache. Raises :class:`CompileError` when compiling fails.
    """
    return _cached_build(name, structure, lambda work: _compile(build(), work),
                         lambda path: ca.external(name, str(path)))


def _usage_path(name: str, structure: dict) -> Path:
    return _entries_dir() / f"{_digest(_full_key(structure))}.{name}.usage"


def interpreted_seconds(name: str, structure: dict) -> float:
    """Seconds earlier processes spent interpreting this function (0 if unknown or cache off):
    lets the rent-or-buy rule of a caller count every process, since a compile is kept."""
    if not enabled():
        return 0.0
    try:
        v = float(_usage_path(name, structure).read_text(encoding="ascii"))
        return v if v >= 0 and v == v else 0.0
    except (OSError, ValueError):
        return 0.0


def add_interpreted_seconds(name: str, structure: dict, seconds: float) -> None:
    """Add to :func:`interpreted_seconds` (read, add, atomic replace: a concurrent update may be
    lost, which only delays a compile)."""
    if not enabled() or seconds <= 0:
        return
    try:
        path = _usage_path(name, structure)
        path.parent.mkdir(parents=True, exist_ok=True)
        total = interpreted_seconds(name, structure) + seconds
        _write_atomic(path, repr(total).encode("ascii"))
    except OSError:
        pass


def info() -> dict:
    """Folder, number of entries and bytes used (for ``gearhbm cache info``)."""
    folder = _entries_dir()
    files = [p for p in folder.iterdir() if p.is_file()] if folder.is_dir() else []
    headers = [p for p in files if p.suffix == ".json" and not p.name.startswith(".")]
    names: dict = {}
    for h in headers:
        try:
            n = json.loads(h.read_text(encoding="utf-8")).get("name", "?")
        except (OSError, ValueError):
            n = "unreadable"
        names[n] = names.get(n, 0) + 1
    return {"directory": str(cache_dir()), "enabled": enabled(), "entries": len(headers),
            "bytes": sum(p.stat().st_size for p in files), "functions": names,
            "compiler": compiler_identity(), "casadi": ca.__version__, "gearhbm": __version__}


def clear() -> int:
    """Delete every entry (and leftover temporary files); returns the number of files removed.
    Functions already loaded by running processes keep working (their libraries stay mapped)."""
    folder = _entries_dir()
    if not folder.is_dir():
        return 0
    n = 0
    for p in folder.iterdir():
        if p.is_dir() and p.name.startswith(".build-"):
            shutil.rmtree(p, ignore_errors=True)
        elif p.is_file() and (p.suffix in (".json", ".so", ".tmp", ".usage")):
            try:
                p.unlink()
                n += 1
            except OSError:
                pass
    return n
