"""Ctrl-C and SIGTERM during a study: remembered even when a C++ solver swallows the interrupt."""
from __future__ import annotations

import os
import signal
import sys
import threading
import time


class Interrupts:
    """Turns SIGINT and SIGTERM into KeyboardInterrupt, and remembers them.

    SIGTERM (what a batch scheduler or ``kill`` sends) is handled like Ctrl-C: finished work is
    kept and the manifest says "interrupted"; ``signum`` tells which one came (exit 130 or 143).
    CasADi runs Python callbacks inside CVODES; a KeyboardInterrupt raised there comes back as an
    integrator failure ("psetup failed: KeyboardInterrupt"), and the sweep would go on. The flag
    set by our handler survives that, and the progress callbacks and the stage loop check it.

    From the signal until the runner has caught the interrupt, file descriptor 2 goes to the null
    device: what a C++ solver prints about the aborted step ("rhs failed: KeyboardInterrupt",
    "the right-hand side routine failed") is noise, not an error of the study.

    A wall-time limit (:meth:`arm`) takes the same path: when it runs out, SIGALRM (main thread)
    or the next :meth:`check` (any thread) raises the KeyboardInterrupt, and ``timed_out`` tells
    the runner to record ``time_limit`` instead of ``interrupted``.
    """

    def __init__(self):
        self.flag = False
        self.signum: int | None = None
        self.timed_out = False
        self.limit: float | None = None     # seconds of the armed limit (for the messages)
        self._deadline: float | None = None  # time.monotonic() when it runs out
        self._alarm = False                 # our SIGALRM handler and timer are installed
        self._alarm_old = None
        self._saved: list = []         # per nested `with`: the handlers it replaced
        self._stderr: int | None = None  # the real fd 2 while it is muted

    def __enter__(self):
        self.flag, self.signum, self.timed_out = False, None, False
        old = {}
        if threading.current_thread() is threading.main_thread():
            # Only where nobody else installed a handler (a host program keeps its own; an
            # outer `with INTERRUPTS`, e.g. the CLI's, already has ours).
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                old[signal.SIGINT] = signal.signal(signal.SIGINT, self._handler)
            if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
                old[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._handler)
        self._saved.append(old)
        return self

    def _handler(self, signum, frame):
        self.flag = True
        self.signum = signum
        self._mute_stderr()
        raise KeyboardInterrupt

    def _mute_stderr(self) -> None:
        if self._stderr is not None:
            return
        try:
            sys.stderr.flush()
        except Exception:          # e.g. interrupted in the middle of a write to stderr
            pass
        try:
            saved = os.dup(2)
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 2)
            os.close(null)
            self._stderr = saved
        except OSError:
            pass

    def restore_stderr(self) -> None:
        """Give fd 2 back (after the interrupt was caught); a no-op when it is not muted."""
        if self._stderr is None:
            return
        try:
            sys.stderr.flush()
        except Exception:
            pass
        os.dup2(self._stderr, 2)
        os.close(self._stderr)
        self._stderr = None

    def arm(self, seconds: float | None) -> None:
        """Stop the run like an interrupt once `seconds` have passed (None: no limit)."""
        self.disarm()
        if seconds is None:
            return
        self.limit, self._deadline = float(seconds), time.monotonic() + float(seconds)
        if threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer"):
            if signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None):
                self._alarm_old = signal.signal(signal.SIGALRM, self._alarm_handler)
                self._alarm = True
                signal.setitimer(signal.ITIMER_REAL, float(seconds))

    def disarm(self) -> None:
        """Cancel the limit (its timer and handler); `timed_out` stays as it is."""
        self._deadline = None
        if self._alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._alarm_old)
            self._alarm = False

    def _alarm_handler(self, signum, frame):
        self.timed_out = True
        self._handler(signum, frame)

    def check(self):
        if self._deadline is not None and not self.flag and time.monotonic() >= self._deadline:
            self.flag = self.timed_out = True      # a thread without SIGALRM: the deadline is checked here
        if self.flag:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        self.disarm()
        self.restore_stderr()
        for signum, old in (self._saved.pop() if self._saved else {}).items():
            signal.signal(signum, old)
        return False


INTERRUPTS = Interrupts()


def guarded(callback):
    """A progress callback that first re-raises an interrupt the solver may have swallowed."""
    def cb(*args):
        INTERRUPTS.check()
        callback(*args)
    return cb
