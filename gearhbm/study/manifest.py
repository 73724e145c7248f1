"""``manifest.json``: the one record of a study run, and the only code that writes it.

The manifest says what was computed: the config and its hashes, and per stage its status
(a :class:`gearhbm.results.status.Status`), its config hash, its info and the sha256 of each
file it wrote. A rerun trusts a stage only when its hash matches and its files are unchanged.

What differs from one run to the next (dates, wall times, whether a stage was skipped this time,
the command line, versions and machine, worker pids, tracebacks) goes to ``timing.json`` beside
it, written by the same writer and ignored by git, so rerunning a committed study leaves the
manifest and every hashed output byte for byte as they were. Nothing reads ``timing.json`` to
decide what to run: a folder without it resumes the same.

A manifest is input too (a downloaded study ships one), so nothing in it is trusted blindly:
every path it names is resolved and must lie inside the study folder and be one its stage
declares; any other path is ignored with a warning, never read and never deleted.
"""
from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import warnings
from fnmatch import fnmatchcase
from pathlib import Path, PurePosixPath

import numpy as np

from gearhbm.errors import GearHBMError
from gearhbm.io import sha256_file, write_json
from gearhbm.results.status import Status
from gearhbm.version import __version__

MANIFEST = "manifest.json"
TIMING_FILE = "timing.json"                    # the record of the last run (git-ignored)
MANIFEST_VERSION = 2                           # 2: run records moved to timing.json
# A stage whose files can be used (ended_early: a branch short of its range, final all the same).
OK = (Status.COMPLETED, Status.SKIPPED, Status.ENDED_EARLY)


class StudyError(GearHBMError, RuntimeError):
    """A stage of a study failed (with ``on_failure="raise"``); ``manifest`` holds the record."""

    def __init__(self, message: str, manifest: dict | None = None):
        super().__init__(message)
        self.manifest = manifest


class UnsafePathWarning(UserWarning):
    """A manifest names a path outside the study folder or not declared by its stage."""


def now() -> str:
    """UTC time stamp, to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _git(*args, cwd) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def package_version(name: str) -> str | None:
    """Version of an installed package without importing it (matplotlib alone takes ~0.15 s to
    import, and a run that draws nothing has no other use for it)."""
    module = sys.modules.get(name)
    if module is not None and hasattr(module, "__version__"):
        return module.__version__
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def environment() -> dict:
    """Versions and platform for the manifest (git commit of the gearhbm source tree if any)."""
    import casadi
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
        "matplotlib": package_version("matplotlib"),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }


def read_manifest(directory: Path, name: str = MANIFEST) -> dict:
    """The stored manifest, or {} when there is none or it is unreadable (nothing is skipped)."""
    p = Path(directory) / name
    if not p.is_file():
        return {}
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return m if isinstance(m, dict) else {}


def stored_stages(manifest: dict) -> dict:
    """The manifest's stage records that are well formed (a dict per stage name)."""
    stages = manifest.get("stages")
    if not isinstance(stages, dict):
        return {}
    return {k: v for k, v in stages.items() if isinstance(k, str) and isinstance(v, dict)}


# --- the manifest and the run record --------------------------------------------------------------
# Keys that describe a run rather than its results: they go to timing.json.
RUN_KEYS = ("started", "finished", "wall_time_s", "command", "environment")
STAGE_RUN_KEYS = ("started", "wall_time_s", "computed_wall_time_s", "worker", "traceback", "timing")


def split_record(data: dict) -> tuple[dict, dict]:
    """A run's full record as (manifest, timing): what was computed, and how this run went.

    A stage skipped this run is ``completed`` in the manifest (its files are) and ``skipped`` in
    the timing record; every key of :data:`RUN_KEYS` and :data:`STAGE_RUN_KEYS` moves to timing.
    """
    manifest = {k: v for k, v in data.items() if k not in RUN_KEYS}
    timing = {"manifest_version": data.get("manifest_version", MANIFEST_VERSION),
              **{k: data.get(k) for k in RUN_KEYS}, "stages": {}}
    stages = {}
    for name, entry in stored_stages(data).items():
        kept = {k: v for k, v in entry.items() if k not in STAGE_RUN_KEYS}
        if kept.get("status") == Status.SKIPPED:
            kept["status"] = Status.COMPLETED.value
        stages[name] = kept
        run = {k: entry[k] for k in STAGE_RUN_KEYS if k in entry}
        timing["stages"][name] = {"run": str(entry.get("status")), **run}
    if "stages" in data:
        manifest["stages"] = stages
    return manifest, timing


def read_timing(directory: Path) -> dict:
    """The stored run record (timing.json), or {} when there is none or it is unreadable."""
    return read_manifest(directory, TIMING_FILE)


def read_record(directory: Path) -> dict:
    """The manifest with the run record of timing.json merged in (when there is one).

    The runner reads it so that a skipped stage keeps the wall time of the run that computed
    it; the timing keys never overwrite the manifest's own (status, hashes, outputs), so what
    runs is decided by manifest.json alone.
    """
    manifest = read_manifest(directory)
    timing = read_timing(directory)
    if not manifest or not timing:
        return manifest
    merged = {**{k: timing.get(k) for k in RUN_KEYS if k in timing}, **manifest}
    times = timing.get("stages") if isinstance(timing.get("stages"), dict) else {}
    for name, entry in stored_stages(manifest).items():
        run = times.get(name) if isinstance(times.get(name), dict) else {}
        merged["stages"][name] = {**{k: run[k] for k in STAGE_RUN_KEYS if k in run}, **entry}
    return merged


# --- paths named by a manifest ----------------------------------------------------------------------
def inside(directory: Path, rel) -> Path | None:
    """directory/rel resolved, or None when rel is not a relative path that stays inside."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\x00" in rel:
        return None
    pure = PurePosixPath(rel)
    if pure.is_absolute() or ".." in pure.parts:
        return None
    root = Path(directory).resolve()
    p = (root / rel).resolve()
    try:
        p.relative_to(root)
    except ValueError:          # e.g. through a symbolic link that points out of the folder
        return None
    return p


def declared(rel: str, patterns) -> bool:
    """rel matches one of the stage's declared output patterns (fnmatch; None: any path)."""
    return patterns is None or any(fnmatchcase(rel, pat) for pat in patterns)


def checked_outputs(directory: Path, entry: dict | None, patterns=None, stage: str = "") -> dict:
    """The {path: sha256} of a stage record that are safe: inside the folder and declared."""
    outputs = (entry or {}).get("outputs")
    if not isinstance(outputs, dict):
        return {}
    good = {}
    for rel, digest in outputs.items():
        if inside(directory, rel) is None or not declared(rel, patterns) or not isinstance(digest, str):
            warnings.warn(f"{MANIFEST}: stage {stage or '?'} names output {rel!r}, which is not a "
                          "file this stage writes inside the study folder; ignored", UnsafePathWarning,
                          stacklevel=2)
            continue
        good[rel] = digest
    return good


def is_fresh(directory: Path, entry: dict | None, config_hash: str, patterns=None, stage: str = "",
             required=()) -> bool:
    """A stage is up to date when it finished with this hash and its declared files are unchanged.

    A record with no files, with a file it may not name, or without one of the `required` files
    (those the stage writes on every run) is never up to date: a missing output is recomputed.
    """
    if not entry or entry.get("status") not in OK or entry.get("config_hash") != config_hash:
        return False
    raw = entry.get("outputs")
    outputs = checked_outputs(directory, entry, patterns, stage)
    if not outputs or not isinstance(raw, dict) or len(outputs) != len(raw):
        return False
    if any(rel not in outputs for rel in required):
        return False
    for rel, digest in outputs.items():
        p = inside(directory, rel)
        if not p.is_file() or sha256_file(p) != digest:
            return False
    return True


def retire(directory: Path, entry: dict | None, keep=(), patterns=None, stage: str = "") -> None:
    """Delete files a stage wrote before that it does not write now (only if unchanged since).

    Only paths inside the folder that the stage declares are considered; nothing else is touched.
    """
    for rel, digest in checked_outputs(directory, entry, patterns, stage).items():
        if rel in keep:
            continue
        p = inside(directory, rel)
        if p is not None and p.is_file() and sha256_file(p) == digest:
            p.unlink()


def literal(patterns) -> tuple:
    """The patterns that name one file (no wildcard)."""
    return tuple(p for p in (patterns or ()) if not any(c in p for c in "*?["))


def digests(directory: Path, rels) -> dict:
    """{path: sha256} of files a stage just wrote."""
    return {rel: sha256_file(Path(directory) / rel) for rel in rels}


def finished_inputs(stages: dict, names, suffixes) -> dict:
    """Digests of the finished outputs of stages `names` ending in `suffixes` (what a stage reads).

    A name ending in ``*`` stands for every stage with that prefix (``chunk:*``).
    """
    out = {}
    for name in names:
        matched = [k for k in stages if fnmatchcase(k, name)] if name.endswith("*") else [name]
        for key in matched:
            entry = stages.get(key) or {}
            if entry.get("status") in OK:
                out.update((rel, d) for rel, d in (entry.get("outputs") or {}).items()
                           if isinstance(rel, str) and rel.endswith(tuple(suffixes)))
    return out


# --- the writer ----------------------------------------------------------------------------------------
class ManifestWriter:
    """Holds a run's record and rewrites ``manifest.json`` and ``timing.json`` after every change.

    ``data`` is the full record without its ``stages`` and ``outputs`` (run keys included: the
    writer splits them off with :func:`split_record`); ``order`` lists the stage names in their
    declared order, so the combined ``outputs`` table comes out the same way on every run.
    """

    def __init__(self, directory: Path, data: dict, stages: dict, order=(), previous: dict | None = None):
        self.directory = Path(directory)
        self.stages = stages
        self.order = tuple(order)
        self.data = {"manifest_version": MANIFEST_VERSION, **data, "stages": stages, "outputs": {}}
        self._previous = previous or {}
        self._written = False

    def unchanged(self) -> bool:
        """Nothing to record yet: a completed run of the same study file whose stages all skip.

        Such a run leaves manifest.json as it is (a rerun of an up-to-date study writes nothing).
        """
        prev = self._previous
        if self._written or prev.get("status") != Status.COMPLETED:
            return False
        if prev.get("manifest_version") != MANIFEST_VERSION:
            return False            # an older format: rewritten once
        if any(k in prev for k in RUN_KEYS):
            return False
        before = stored_stages(prev)
        if set(self.stages) != set(before):
            return False
        # each stage skipped, or not reached yet (still its previous record)
        if any(e.get("status") != Status.SKIPPED and split_record({"stages": {name: e}})[0]["stages"][name]
               != before[name] for name, e in self.stages.items()):
            return False
        key = ("study_toml_sha256", "normalized_sha256")
        return all((prev.get("config") or {}).get(k) == self.data["config"].get(k) for k in key)

    def save(self) -> None:
        if self.unchanged():
            return
        self._written = True
        outputs = {}
        names = [n for n in self.order if n in self.stages] + [n for n in self.stages if n not in self.order]
        for name in names:
            outputs.update((self.stages.get(name) or {}).get("outputs") or {})
        self.data["outputs"] = outputs
        manifest, timing = split_record(self.data)
        # timing first: a manifest on disk always has a run record at least as new beside it
        write_json(self.directory / TIMING_FILE, timing)
        write_json(self.directory / MANIFEST, manifest)

    def finish(self, status, wall_time_s: float) -> dict:
        self.data.update(status=str(status.value if isinstance(status, Status) else status),
                         finished=now(), wall_time_s=round(wall_time_s, 3))
        self.save()
        return self.data
