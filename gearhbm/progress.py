"""Progress on stderr for continuation, sweeps and the tasks of a grid.

On a terminal it rewrites a single line (carriage return) with the parameter value reached, the
number of points, the rate, the elapsed time and, where the range is known, an estimate of the
time left. When the stream is not a terminal (a log file, CI, ``nohup``) it writes the same text
as a plain line every :data:`LOG_INTERVAL` seconds instead (``GEARHBM_PROGRESS_INTERVAL``
overrides it; 0 turns those lines off), so a long run shows where it is without filling the log.
"""
from __future__ import annotations

import os
import sys
import time

LOG_INTERVAL = 10.0                     # seconds between progress lines in a log
INTERVAL_ENV = "GEARHBM_PROGRESS_INTERVAL"


def log_interval() -> float:
    """Seconds between progress lines when stderr is not a terminal (0: none)."""
    raw = os.environ.get(INTERVAL_ENV, "")
    try:
        value = float(raw) if raw.strip() else LOG_INTERVAL
    except ValueError:
        return LOG_INTERVAL
    return value if value >= 0 and value == value else LOG_INTERVAL


def is_terminal(stream) -> bool:
    """The stream is an interactive terminal (a live line can be redrawn there)."""
    try:
        return bool(getattr(stream, "isatty", lambda: False)())
    except (OSError, ValueError):
        return False


def clock(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    if m < 60:
        return f"{m}:{s:02d}"
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """Progress line for one stage.

    Parameters
    ----------
    label : str
        Stage name shown first ("hbm", "ni up", ...).
    parameter : str
        Name of the swept parameter ("Lambda").
    start, stop : float, optional
        Parameter range, for the fraction done and the ETA.
    total : int, optional
        Number of points when known in advance (sweeps); the fraction then counts points.
    enabled : bool, optional
        True: the live line; False: nothing; default (None): the live line on a terminal, and
        elsewhere a plain line every `log_every` seconds.
    stream : file, optional
        Default ``sys.stderr``.
    min_interval : float
        Seconds between redraws of the live line (a fast continuation must not spend its time printing).
    log_every : float, optional
        Seconds between plain lines when not on a terminal; default :func:`log_interval` (10 s).
    clock : callable, optional
        The time source (``time.perf_counter``); tests pass a fake one.
    """

    def __init__(self, label: str, parameter: str = "Lambda", start: float | None = None,
                 stop: float | None = None, total: int | None = None, enabled: bool | None = None,
                 stream=None, min_interval: float = 0.1, log_every: float | None = None, clock=None):
        self.stream = sys.stderr if stream is None else stream
        self.clock = time.perf_counter if clock is None else clock
        # as_log: not a terminal, so plain lines now and then instead of a redrawn one
        self.as_log = enabled is None and not is_terminal(self.stream)
        if self.as_log:
            log_every = log_interval() if log_every is None else log_every
            enabled = log_every > 0
            min_interval = log_every
        self.enabled = True if enabled is None else bool(enabled)
        self.label, self.parameter = label, parameter
        self.start, self.stop, self.total = start, stop, total
        self.min_interval = min_interval
        self.t0 = self.clock()
        self._last = self.t0 if self.as_log else -1e9     # a log's first line after one interval
        self._lines = 0
        self._width = 0
        self._fraction = 0.0
        self.value, self.points = None, 0

    def fraction(self) -> float | None:
        """Fraction done: points / total, or the furthest parameter value reached in [start, stop]."""
        if self.total:
            return min(1.0, self.points / self.total)
        if self.start is None or self.stop is None or self.value is None or self.stop == self.start:
            return None
        # A branch turns back at folds: progress is the furthest point reached, never less.
        f = (self.value - self.start) / (self.stop - self.start)
        self._fraction = max(self._fraction, min(1.0, max(0.0, f)))
        return self._fraction

    def text(self) -> str:
        elapsed = self.clock() - self.t0
        parts = [f"[{self.label}]"]
        if self.value is not None:
            parts.append(f"{self.parameter} = {self.value:.4f}")
        parts.append(f"{self.points}" + (f"/{self.total}" if self.total else "") + " pts")
        if elapsed > 0 and self.points:
            parts.append(f"{self.points / elapsed:.3g} pt/s")
        parts.append(clock(elapsed))
        f = self.fraction()
        if f is not None:
            parts.append(f"{100 * f:3.0f} %")
            if 0.01 < f < 1:
                parts.append(f"ETA {clock(elapsed * (1 - f) / f)}")
        return "  ".join(parts)

    def update(self, value: float | None = None, points: int | None = None) -> None:
        """Record progress; redraw at most every `min_interval` seconds."""
        if value is not None:
            self.value = float(value)
        self.points = self.points + 1 if points is None else int(points)
        if not self.enabled:
            self.fraction()
            return
        now = self.clock()
        if now - self._last < self.min_interval:
            return
        self._last = now
        self._draw()

    def _draw(self) -> None:
        line = self.text()
        pad = max(0, self._width - len(line))
        self._width = len(line)
        self._lines += 1
        try:
            self.stream.write(line + "\n" if self.as_log else "\r" + line + " " * pad)
            self.stream.flush()
        except (OSError, ValueError):   # a closed terminal must not kill a computation
            self.enabled = False

    # Callbacks with the signatures the solvers use.
    def continuation_callback(self, value: float, npoints: int) -> None:
        self.update(value, npoints)

    def sweep_callback(self, i: int, n: int, Lambda: float) -> None:
        self.total = n
        self.update(Lambda, i)

    def close(self, message: str = "") -> None:
        """Final redraw and newline (the line stays on screen as a record).

        In a log, a last line only when the stage wrote progress lines before (a short stage
        leaves just its status line).
        """
        if not self.enabled or (self.as_log and not self._lines):
            return
        if self.as_log:
            log(self.text() + (f"  {message}" if message else ""), stream=self.stream)
            return
        self._draw()
        try:
            self.stream.write((f"  {message}" if message else "") + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def log(message: str, enabled: bool = True, stream=None) -> None:
    """A plain status line (stage started / skipped / done) on stderr."""
    if not enabled:
        return
    stream = sys.stderr if stream is None else stream
    try:
        stream.write(message + "\n")
        stream.flush()
    except (OSError, ValueError):
        pass
