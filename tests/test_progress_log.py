"""Progress in a log (stderr not a terminal): a plain line every ~10 s, never a redrawn one."""
from __future__ import annotations

import io

from gearhbm.progress import INTERVAL_ENV, LOG_INTERVAL, Progress, log_interval
from gearhbm.study.executors import TaskCounter


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_full_line_every_interval():
    out, clock = io.StringIO(), FakeClock()
    bar = Progress("hbm", "Lambda", 0.0, 2.0, stream=out, log_every=10.0, clock=clock)
    for i in range(1, 26):                  # one point a second for 25 s
        clock.t += 1.0
        bar.update(0.05 * i, i)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in out.getvalue()
    assert lines[0].startswith("[hbm]") and "Lambda = 0.5000" in lines[0] and "10 pts" in lines[0]
    assert "pt/s" in lines[0] and "ETA" in lines[0] and "Lambda = 1.0000" in lines[1]
    bar.close()
    assert len(out.getvalue().splitlines()) == 3          # where it ended


def test_a_short_stage_writes_nothing_to_a_log():
    out, clock = io.StringIO(), FakeClock()
    with Progress("ni up", total=5, stream=out, log_every=10.0, clock=clock) as bar:
        for i in range(5):
            clock.t += 0.5
            bar.sweep_callback(i + 1, 5, 0.5 + 0.1 * i)
    assert out.getvalue() == ""


def test_a_terminal_keeps_the_live_line():
    out, clock = Terminal(), FakeClock()
    bar = Progress("hbm", "Lambda", 0.0, 2.0, stream=out, min_interval=0.0, clock=clock)
    for i in range(1, 4):
        clock.t += 1.0
        bar.update(0.1 * i, i)
    assert out.getvalue().count("\r") == 3 and "\n" not in out.getvalue()
    bar.close()
    assert out.getvalue().endswith("\n")


def test_the_interval_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv(INTERVAL_ENV, raising=False)
    assert log_interval() == LOG_INTERVAL == 10.0
    monkeypatch.setenv(INTERVAL_ENV, "2.5")
    assert log_interval() == 2.5
    monkeypatch.setenv(INTERVAL_ENV, "nonsense")
    assert log_interval() == LOG_INTERVAL
    monkeypatch.setenv(INTERVAL_ENV, "0")
    assert not Progress("hbm", stream=io.StringIO()).enabled     # 0: no progress lines in a log


def test_grid_tasks_are_reported_every_interval_in_a_log():
    clock = FakeClock()
    counter = TaskCounter(100, every=10.0, clock_fn=clock)
    reported = []
    for i in range(100):                    # a task every 0.5 s: 50 s in all
        clock.t += 0.5
        counter.tick()
        if counter.due():
            reported.append(counter.done)
    assert reported == [20, 40, 60, 80, 100]         # every 10 s, and the last
    every = TaskCounter(3, every=0.0, clock_fn=clock)  # a terminal: every task
    assert [every.tick() and every.due() for _ in range(3)] == [True, True, True]
