"""The study runner under hostile conditions: a worker killed mid-grid, signals, a second run on
the same folder, outputs deleted behind the manifest's back."""
from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gearhbm.study.config import loads_study
from gearhbm.study.lock import LOCK, StudyLockedError
from gearhbm.study.runner import run_study
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics, write, stages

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


def result_files(d: Path) -> dict:
    """The result CSVs but timing.csv (wall times and worker pids differ from run to run)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted((d / "results").rglob("*.csv"))
            if p.name != "timing.csv"}


def _kill_one_worker_after_first_case(d: Path, killed: list, before: set) -> None:
    """SIGKILL one worker of this run once a case is recorded (workers busy, none idle).

    `before`: pids of child processes that existed before the run (left by earlier tests of the
    session, e.g. a Dask cluster's), which are not this run's workers.
    """
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            done = [k for k, v in stages(d).items() if k.startswith("case:") and v.get("status") == "completed"]
        except (OSError, ValueError, KeyError):
            done = []
        workers = [p for p in multiprocessing.active_children() if p.is_alive() and p.pid not in before]
        if done and workers:
            os.kill(workers[0].pid, signal.SIGKILL)
            killed.append(workers[0].pid)
            return
        time.sleep(0.02)


def test_a_killed_worker_costs_only_its_own_case(tmp_path):
    ref = write(tmp_path / "ref", GRID)
    run_study(ref, progress=False, figures=False)
    # The kill lands on a busy worker unless that worker was between cases at that instant (a
    # loaded machine): then no case is lost and everything completes, and the run is repeated.
    for attempt in range(4):
        d = write(tmp_path / f"s{attempt}", GRID)
        killed: list = []
        before = {p.pid for p in multiprocessing.active_children()}
        watcher = threading.Thread(target=_kill_one_worker_after_first_case, args=(d, killed, before))
        watcher.start()
        m = run_study(d, progress=False, jobs=2, figures=False)
        watcher.join()
        assert killed
        cases = {k: v for k, v in m["stages"].items() if k.startswith("case:")}
        assert len(cases) == len(loads_study(GRID).cases) == 8
        lost = [k for k, v in cases.items() if v["status"] != "completed"]
        if lost:
            break
        assert m["status"] == "completed" and result_files(d) == result_files(ref)
    assert len(lost) == 1, {k: (v["status"], v.get("error")) for k, v in cases.items()}
    assert cases[lost[0]]["status"] == "failed" and "worker died" in cases[lost[0]]["error"]
    assert m["status"] == "failed"
    m = run_study(d, progress=False, jobs=2, figures=False)         # the rerun completes it
    assert m["status"] == "completed"
    assert [v["status"] for k, v in m["stages"].items() if k.startswith("case:")].count("completed") == 1
    assert result_files(d) == result_files(ref)


# --- signals -----------------------------------------------------------------------------------------
# One case, slow enough (a few seconds) to be stopped in the middle of its continuation.
SLOW = """
[study]
name = "slow single case"

""" + GEAR_PAIR_MODEL + """
[hbm]
harmonics = 3
time_points = 128

[continuation]
start = 0.5
stop = 4.0
ds = 0.0004
ds_max = 0.0004

[stability]
steps = 64
jit = false

[figures]
enabled = false
"""


def start_run(d: Path, *extra):
    cmd = [sys.executable, "-c", "import sys; from gearhbm.cli import main; sys.exit(main())", "run", str(d), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MPLBACKEND": "Agg"})


def wait_for(d: Path, test, timeout: float = 60.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if test(stages(d)):
                return
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError("the run never got there")


def workers_of(pid: int) -> list[int]:
    """The pids of the spawned worker processes of `pid` (not its resource tracker)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
            out.append(int(stat.parent.name))
    return out


def none_alive(pids, within: float = 10.0) -> bool:
    deadline = time.time() + within
    while time.time() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return not any(alive(p) for p in pids)


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_stop_a_single_case_cleanly(tmp_path, signum, code):
    d = write(tmp_path / "s", SLOW)
    proc = start_run(d)
    wait_for(d, lambda st: (st.get("hbm") or {}).get("status") == "running")
    time.sleep(0.5)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    m = json.loads((d / "manifest.json").read_text())
    assert m["status"] == "interrupted" and m["stages"]["hbm"]["status"] == "interrupted"
    assert "Traceback" not in err and "cvodes" not in err.lower()
    assert err.strip().splitlines()[-1].startswith("gearhbm: ")


# The grid with cases of about a second: still running well after the first case is recorded.
SLOW_GRID = GRID.replace("ds = 0.01\nds_max = 0.01", "ds = 0.002\nds_max = 0.002")


def test_sigterm_stops_a_grid_and_its_workers_and_keeps_finished_cases(tmp_path):
    d = write(tmp_path / "s", SLOW_GRID)
    proc = start_run(d, "--jobs", "2", "--quiet")
    wait_for(d, lambda st: any(v.get("status") == "completed" for k, v in st.items() if k.startswith("case:")))
    workers = workers_of(proc.pid)
    assert workers
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    st = stages(d)
    assert proc.returncode == 143, (err[-3000:], {k: v["status"] for k, v in st.items()})
    assert "Traceback" not in err and "cvodes" not in err.lower()
    assert json.loads((d / "manifest.json").read_text())["status"] == "interrupted"
    assert any(v["status"] == "completed" for k, v in st.items() if k.startswith("case:"))
    assert not any(v["status"] == "running" for v in st.values())
    assert none_alive(workers, within=5.0)


def test_workers_exit_when_the_main_process_is_killed(tmp_path):
    d = write(tmp_path / "s", SLOW_GRID)
    proc = start_run(d, "--jobs", "2", "--quiet")
    wait_for(d, lambda st: any(v.get("status") == "completed" for k, v in st.items() if k.startswith("case:")))
    workers = workers_of(proc.pid)
    assert workers
    proc.kill()
    proc.communicate(timeout=30)
    assert none_alive(workers)


# --- the lock ----------------------------------------------------------------------------------------
SMALL = """
[study]
name = "small"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.5) + """
[figures]
enabled = false
"""


def gearhbm(*args):
    return subprocess.run([sys.executable, "-c", "import sys; from gearhbm.cli import main; sys.exit(main())", *args],
                          capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"}, timeout=120)


def test_a_second_run_on_a_locked_folder_refuses_in_one_line(tmp_path):
    # about 12 s of continuation: still running when the second run has started (then stopped)
    d = write(tmp_path / "s", SLOW.replace("0.0004", "0.0001"))
    first = start_run(d, "--quiet")
    try:
        wait_for(d, lambda st: (st.get("hbm") or {}).get("status") == "running")
        lock = json.loads((d / LOCK).read_text())
        assert lock["pid"] == first.pid and lock["host"] == socket.gethostname()
        before = (d / "manifest.json").read_bytes()
        second = gearhbm("run", str(d))
        assert second.returncode == 2
        assert second.stderr.count("\n") == 1 and "another gearhbm run" in second.stderr
        assert f"pid {first.pid}" in second.stderr
        assert (d / LOCK).is_file()
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert first.returncode == 130
    assert not (d / LOCK).exists()                      # removed at exit
    assert before != (d / "manifest.json").read_bytes()  # only by the first run


def test_a_stale_lock_is_taken_over_and_removed_at_exit(tmp_path):
    d = write(tmp_path / "s", SMALL)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (d / LOCK).write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname()}))
    m = run_study(d, progress=False)
    assert m["status"] == "completed" and not (d / LOCK).exists()
    (d / LOCK).write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname()}))    # alive: refused
    with pytest.raises(StudyLockedError):
        run_study(d, progress=False)
    assert (d / LOCK).is_file()


# --- outputs missing behind the manifest's back -----------------------------------------------------
WITH_NI = SMALL.replace("[figures]", """[ni]
start = 1.0
stop = 1.4
step = 0.1
transient_periods = 20
record_periods = 4

[figures]""")


@pytest.mark.parametrize("recorded", ["none", "some"])
def test_a_stage_whose_outputs_are_missing_is_rerun_and_verifies(tmp_path, recorded):
    d = write(tmp_path / "s", WITH_NI)
    run_study(d, progress=False)
    want = (d / "results" / "branch.csv").read_bytes()
    m = json.loads((d / "manifest.json").read_text())
    outputs = m["stages"]["hbm"]["outputs"]
    m["stages"]["hbm"]["outputs"] = {} if recorded == "none" else {"results/branch.json": outputs["results/branch.json"]}
    (d / "manifest.json").write_text(json.dumps(m))
    (d / "results" / "branch.csv").unlink()
    m = run_study(d, progress=False)
    assert m["stages"]["hbm"]["status"] == "completed"                  # rerun, not skipped
    assert (d / "results" / "branch.csv").read_bytes() == want
    assert set(m["stages"]["hbm"]["outputs"]) == set(outputs)
    assert run_study(d, progress=False)["stages"]["hbm"]["status"] == "skipped"
    v = gearhbm("verify", str(d), "--quiet")
    assert v.returncode == 0, v.stdout + v.stderr


# --- exit codes and temporary folders --------------------------------------------------------------
def test_a_single_case_whose_branch_ends_early_exits_3(tmp_path):
    d = write(tmp_path / "s", SMALL.replace("ds_max = 0.1", "ds_max = 0.1\nmax_steps = 3"))
    r = gearhbm("run", str(d), "--quiet")
    assert r.returncode == 3, r.stderr
    assert r.stderr.count("\n") == 1 and "max_steps" in r.stderr
    assert (d / "results" / "branch.csv").is_file()
    assert gearhbm("run", str(d), "--quiet").returncode == 3          # skipped, same answer
    ok = write(tmp_path / "ok", SMALL)
    assert gearhbm("run", str(ok), "--quiet").returncode == 0


def test_no_compile_folder_is_left_in_the_temp_directory(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    d = write(tmp_path / "s", SMALL.replace("jit = false", "jit = true"))
    env = {**os.environ, "MPLBACKEND": "Agg", "TMPDIR": str(tmp), "GEARHBM_CACHE": "off", "GEARHBM_COMPILE": "eager"}
    r = subprocess.run([sys.executable, "-c", "import sys; from gearhbm.cli import main; sys.exit(main())",
                        "run", str(d), "--quiet"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((d / "manifest.json").read_text())["status"] == "completed"
    assert list(tmp.iterdir()) == []


def test_ctrl_c_during_a_compile_is_an_interrupt_not_a_fallback(tmp_path):
    d = write(tmp_path / "s", SMALL.replace("jit = false", "jit = true"))
    env = {**os.environ, "MPLBACKEND": "Agg", "GEARHBM_CACHE": "off", "GEARHBM_COMPILE": "eager"}
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from gearhbm.cli import main; sys.exit(main())",
                             "run", str(d)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    deadline, compiler = time.time() + 60, None
    while compiler is None and time.time() < deadline and proc.poll() is None:
        compiler = next((p for p in descendants(proc.pid) if command(p) in ("gcc", "cc", "cc1", "clang")), None)
        time.sleep(0.005)
    assert compiler is not None, "no compiler seen"
    os.killpg(proc.pid, signal.SIGINT)           # what Ctrl-C in a terminal does: the whole group
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "failed" not in err.lower() and "Traceback" not in err
    assert json.loads((d / "manifest.json").read_text())["status"] == "interrupted"


def command(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        kids = [c for c in all_children(todo.pop())]
        found += kids
        todo += kids
    return found


def all_children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(stat.parent.name))
        except (OSError, ValueError):
            continue
    return out


# --- a study folder in a state the run cannot use ------------------------------------------------------
def test_a_rerun_of_an_up_to_date_study_leaves_the_manifest_alone(tmp_path):
    d = write(tmp_path / "s", WITH_NI)
    run_study(d, progress=False)
    before = (d / "manifest.json").stat().st_mtime_ns, (d / "manifest.json").read_bytes()
    m = run_study(d, progress=False)
    assert {v["status"] for v in m["stages"].values()} == {"skipped"}
    assert ((d / "manifest.json").stat().st_mtime_ns, (d / "manifest.json").read_bytes()) == before


@pytest.mark.parametrize("spoil", ["manifest_is_a_folder", "results_is_a_file", "figures_is_a_file"])
def test_a_folder_the_run_cannot_write_into_is_refused_in_one_line_before_computing(tmp_path, spoil):
    d = write(tmp_path / "s", WITH_NI.replace("enabled = false", "enabled = true"))
    if spoil == "manifest_is_a_folder":
        (d / "manifest.json").mkdir()
    else:
        (d / spoil.split("_")[0]).write_text("not a folder")
    r = gearhbm("run", str(d))
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("gearhbm: error: ") and "Traceback" not in r.stderr
    assert sorted(p.name for p in d.iterdir()) == sorted(["study.toml", spoil.split("_")[0] + (
        ".json" if spoil == "manifest_is_a_folder" else "")])


def test_stages_hbm_a_string_is_ignored_and_rerun(tmp_path):
    d = write(tmp_path / "s", SMALL)
    run_study(d, progress=False)
    m = json.loads((d / "manifest.json").read_text())
    m["stages"]["hbm"] = "completed"
    (d / "manifest.json").write_text(json.dumps(m))
    r = gearhbm("run", str(d), "--quiet")
    assert r.returncode == 0 and r.stderr == ""
    assert stages(d)["hbm"]["status"] == "completed"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_study_folder_is_refused_in_one_line(tmp_path):
    d = write(tmp_path / "s", SMALL)
    d.chmod(0o555)
    try:
        r = gearhbm("run", str(d))
    finally:
        d.chmod(0o755)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not writable" in r.stderr


def test_no_solver_error_text_when_stopped_inside_cvodes(tmp_path):
    d = write(tmp_path / "s", WITH_NI.replace("step = 0.1", "step = 0.002").replace("transient_periods = 20",
                                                                                  "transient_periods = 200"))
    proc = start_run(d)
    wait_for(d, lambda st: (st.get("ni_up") or {}).get("status") == "running")
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert stages(d)["ni_up"]["status"] == "interrupted"
    for text in ("rhs failed", "unrecoverable", "KeyboardInterrupt", "Traceback"):
        assert text not in err, err
    assert err.rstrip().splitlines()[-1].startswith("gearhbm: error: terminated")


# --- an interrupt in the middle of writing a finished task's files --------------------------------------
def _two_file_task(tag):
    files = {"results/t/a.csv": b"a," + tag.encode(), "results/t/b.csv": b"b," + tag.encode()}
    return {"status": "completed", "info": {}, "wall_time_s": 0.0, "files": files,
            "outputs": {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}}


def test_an_interrupt_between_a_tasks_files_still_writes_them_all(tmp_path, monkeypatch):
    """Ctrl-C after the first of a finished task's files: the harvest writes every file before the
    task is recorded completed (it once recorded it with its files gone: summary.csv crashed)."""
    from gearhbm.study import executors
    real, calls = executors.atomic_write_bytes, []

    def interrupted_once(path, data):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(path, data)
    monkeypatch.setattr(executors, "atomic_write_bytes", interrupted_once)
    stages: dict = {}
    task = executors.Task("case:t", "h", _two_file_task, ("x",), outputs=("results/t/*",))
    with pytest.raises(KeyboardInterrupt):
        executors.run_tasks([task], tmp_path, stages, {}, lambda: None, executors.SerialExecutor(), progress=False)
    assert stages["case:t"]["status"] == "completed"
    assert (tmp_path / "results/t/a.csv").read_bytes() == b"a,x"
    assert (tmp_path / "results/t/b.csv").read_bytes() == b"b,x"
