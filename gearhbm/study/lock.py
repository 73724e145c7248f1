"""``.gearhbm.lock``: one run at a time per study folder.

The lock file holds the owner's pid and host. It is created atomically (``O_CREAT | O_EXCL``), so
of two runs started together exactly one gets it; the other stops with one line before writing
anything. A lock left by a run that was killed (its pid is no longer alive on this host) is stale
and is taken over. The owner removes it when the run ends, however it ends.
"""
from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from gearhbm.errors import GearHBMError

LOCK = ".gearhbm.lock"
_UNREADABLE_GRACE_S = 10.0      # a lock with no owner yet may be one just being written


class StudyFolderError(GearHBMError, RuntimeError):
    """The study folder cannot be used as it is (not writable, a file where a folder belongs...)."""


class StudyLockedError(StudyFolderError):
    """Another run holds the study folder's lock (or the folder cannot be written)."""


def check_folder(directory, manifest: str, folders=()) -> None:
    """Refuse, before computing, a folder the run could not write its files into."""
    directory = Path(directory)
    m = directory / manifest
    if (m.exists() or m.is_symlink()) and not m.is_file():
        raise StudyFolderError(f"{m}: is not a file (remove or rename it)")
    for name in folders:
        sub = directory / name
        if (sub.exists() or sub.is_symlink()) and not sub.is_dir():
            raise StudyFolderError(f"{sub}: is not a folder (the study writes its files there; remove or rename it)")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise StudyFolderError(f"{directory}: the study folder is not writable")


def _owner(path: Path) -> dict | None:
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return owner if isinstance(owner, dict) else None


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:         # alive, someone else's
        return True
    return True


def _stale(path: Path, owner: dict | None) -> bool:
    if owner is None:
        try:
            return time.time() - path.stat().st_mtime > _UNREADABLE_GRACE_S
        except OSError:
            return True             # gone meanwhile
    return owner.get("host") == socket.gethostname() and not _pid_alive(owner.get("pid"))


class StudyLock:
    """``with StudyLock(directory):`` holds the folder's lock for the duration of a run."""

    def __init__(self, directory):
        self.path = Path(directory) / LOCK
        self._held = False

    def __enter__(self):
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = _owner(self.path)
                if not _stale(self.path, owner):
                    who = f"pid {owner.get('pid')} on {owner.get('host')}" if owner else "another run"
                    raise StudyLockedError(f"{self.path.parent}: another gearhbm run ({who}) is using this "
                                           f"study folder (remove {LOCK} if no run is going on)") from None
                if _owner(self.path) == owner:  # still the dead owner's (not one just taken over)
                    try:
                        self.path.unlink()      # the owner died: take the lock over
                    except FileNotFoundError:
                        pass
                continue
            except OSError as err:
                raise StudyLockedError(f"{self.path.parent}: cannot write to the study folder "
                                       f"({err.strerror or type(err).__name__})") from None
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(me, fh)
            self._held = True
            return self
        raise StudyLockedError(f"{self.path.parent}: could not take the lock {LOCK} (other runs keep taking it)")

    def __exit__(self, *exc):
        if self._held:
            self._held = False
            if (_owner(self.path) or {}).get("pid") == os.getpid():
                try:
                    self.path.unlink()
                except OSError:
                    pass
        return False
