"""Ctrl-C during a study: remembered even when a C++ solver swallows the KeyboardInterrupt."""
from __future__ import annotations

import signal
import threading


class Interrupts:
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


INTERRUPTS = Interrupts()


def guarded(callback):
    """A progress callback that first re-raises a Ctrl-C the solver may have swallowed."""
    def cb(*args):
        INTERRUPTS.check()
        callback(*args)
    return cb
