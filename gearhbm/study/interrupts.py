"""Ctrl-C and SIGTERM during a study: remembered even when a C++ solver swallows the interrupt."""
from __future__ import annotations

import signal
import threading


class Interrupts:
    """Turns SIGINT and SIGTERM into KeyboardInterrupt, and remembers them.

    SIGTERM (what a batch scheduler or ``kill`` sends) is handled like Ctrl-C: finished work is
    kept and the manifest says "interrupted"; ``signum`` tells which one came (exit 130 or 143).
    CasADi runs Python callbacks inside CVODES; a KeyboardInterrupt raised there comes back as an
    integrator failure ("psetup failed: KeyboardInterrupt"), and the sweep would go on. The flag
    set by our handler survives that, and the progress callbacks and the stage loop check it.
    """

    def __init__(self):
        self.flag = False
        self.signum: int | None = None
        self._saved: list = []         # per nested `with`: the handlers it replaced

    def __enter__(self):
        self.flag, self.signum = False, None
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
        raise KeyboardInterrupt

    def check(self):
        if self.flag:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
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
