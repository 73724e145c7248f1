"""The study runner under hostile conditions: a worker killed mid-grid, signals, a second run on
the same folder, outputs deleted behind the manifest's back."""
from __future__ import annotations

import json
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

from gearhbm.study.config import loads_study
from gearhbm.study.runner import run_study
from study_snippets import GEAR_PAIR_MODEL

GRID = """
[study]
name = "hardening grid"

""" + GEAR_PAIR_MODEL + """
[hbm]
harmonics = 3
time_points = 128

[continuation]
start = 0.5
stop = 2.5
ds = 0.01
ds_max = 0.01

[stability]
steps = 64
jit = false

[figures]
kinds = []
dpi = 40

[grid]
model.set.kappa = { start = 0.1, stop = 0.3, num = 4 }
model.backlash = [[0.5], [1.0]]
"""


def write(d: Path, text: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "study.toml").write_text(text)
    return d


def stages(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())["stages"]


def result_files(d: Path) -> dict:
    """The result CSVs but timing.csv (wall times and worker pids differ from run to run)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted((d / "results").rglob("*.csv"))
            if p.name != "timing.csv"}


def _kill_one_worker_after_first_case(d: Path, killed: list) -> None:
    """SIGKILL one worker of this process once a case is recorded (workers busy, none idle)."""
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            done = [k for k, v in stages(d).items() if k.startswith("case:") and v.get("status") == "completed"]
        except (OSError, ValueError, KeyError):
            done = []
        workers = [p for p in multiprocessing.active_children() if p.is_alive()]
        if done and workers:
            os.kill(workers[0].pid, signal.SIGKILL)
            killed.append(workers[0].pid)
            return
        time.sleep(0.02)


def test_a_killed_worker_costs_only_its_own_case(tmp_path):
    ref = write(tmp_path / "ref", GRID)
    run_study(ref, progress=False, figures=False)
    d = write(tmp_path / "s", GRID)
    killed: list = []
    watcher = threading.Thread(target=_kill_one_worker_after_first_case, args=(d, killed))
    watcher.start()
    m = run_study(d, progress=False, jobs=2, figures=False)
    watcher.join()
    assert killed
    cases = {k: v for k, v in m["stages"].items() if k.startswith("case:")}
    assert len(cases) == len(loads_study(GRID).cases) == 8
    lost = [k for k, v in cases.items() if v["status"] != "completed"]
    assert len(lost) == 1, {k: (v["status"], v.get("error")) for k, v in cases.items()}
    assert cases[lost[0]]["status"] == "failed" and "worker died" in cases[lost[0]]["error"]
    assert m["status"] == "failed"
    m = run_study(d, progress=False, jobs=2, figures=False)         # the rerun completes it
    assert m["status"] == "completed"
    assert [v["status"] for k, v in m["stages"].items() if k.startswith("case:")].count("completed") == 1
    assert result_files(d) == result_files(ref)
