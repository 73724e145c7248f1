"""Reproducible study folders: a rerun rewrites every tracked file byte for byte.

What differs from run to run (dates, wall times, skipped-this-time, the command, the machine,
worker pids) lives in the git-ignored ``timing.json``, written by the manifest writer; nothing
reads it to decide what to run.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from gearhbm.study.executors import SerialExecutor
from gearhbm.study.manifest import (MANIFEST_VERSION, RUN_KEYS, STAGE_RUN_KEYS, TIMING_FILE, read_record,
                                    split_record)
from gearhbm.study.runner import run_study
from gearhbm.study.verify import verify_study
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics, write

SINGLE = """
[study]
name = "repro"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.2) + """
[ni]
sweep = "both"
step = 0.35
transient_periods = 30
max_period = 2
record_periods = 2
samples_per_period = 32
harmonics = 2

[figures]
kinds = ["rms"]
dpi = 30
"""

CASES = """
[study]
name = "repro cases"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.2) + """
[figures]
kinds = ["rms"]
dpi = 30

[[cases]]
name = "a"

[[cases]]
name = "b"
model.set.kappa = 0.3
"""


def tracked(d: Path) -> dict:
    """{path: bytes} of every file a study folder would commit (all but timing.json)."""
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != TIMING_FILE}


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    d = write(tmp_path_factory.mktemp("repro") / "single", SINGLE)
    run_study(d, progress=False)
    return d


def test_a_forced_rerun_rewrites_every_tracked_file_identically(single):
    before = tracked(single)
    timing_before = json.loads((single / TIMING_FILE).read_text())
    m = run_study(single, force=True, progress=False)
    assert {k: v["status"] for k, v in m["stages"].items()} == dict.fromkeys(m["stages"], "completed")
    assert tracked(single) == before
    timing = json.loads((single / TIMING_FILE).read_text())
    assert timing["command"]["force"] is True and timing_before["command"]["force"] is False
    assert timing["environment"]["python"] and timing["stages"]["hbm"]["wall_time_s"] >= 0


def test_the_manifest_holds_no_run_record(single):
    manifest = json.loads((single / "manifest.json").read_text())
    assert manifest["manifest_version"] == MANIFEST_VERSION
    assert not set(RUN_KEYS) & set(manifest)
    for entry in manifest["stages"].values():
        assert not set(STAGE_RUN_KEYS) & set(entry)
        assert entry["status"] == "completed"
    for name in ("results/sweep_up.json", "results/sweep_down.json"):
        assert "elapsed_s" not in json.loads((single / name).read_text())["meta"]


def test_resume_and_verify_do_not_need_the_timing_file(single, tmp_path):
    import shutil
    d = tmp_path / "copy"
    shutil.copytree(single, d)
    (d / TIMING_FILE).unlink()
    before = tracked(d)
    m = run_study(d, progress=False)
    assert {v["status"] for v in m["stages"].values()} == {"skipped"}
    assert tracked(d) == before and not (d / TIMING_FILE).exists()    # nothing to write
    assert read_record(d) == json.loads((d / "manifest.json").read_text())
    # one stage reruns: the others are recorded skipped in timing.json, completed in the manifest
    (d / "results/sweep_up.csv").unlink()
    m = run_study(d, progress=False)
    assert m["stages"]["ni_up"]["status"] == "completed" and m["stages"]["hbm"]["status"] == "skipped"
    timing = json.loads((d / TIMING_FILE).read_text())
    assert timing["stages"]["hbm"]["run"] == "skipped" and timing["stages"]["ni_up"]["run"] == "completed"
    assert tracked(d) == before
    (d / TIMING_FILE).unlink()
    report = verify_study(d)
    assert report["ok"] and all(f["max_rel_diff"] == 0 for f in report["files"].values())


def test_a_manifest_of_the_old_format_is_rewritten_once_without_recomputing(single, tmp_path):
    import shutil
    d = tmp_path / "old"
    shutil.copytree(single, d)
    (d / TIMING_FILE).unlink()
    current = (d / "manifest.json").read_bytes()
    old = json.loads(current)
    old.update(manifest_version=1, started="2026-01-01T00:00:00+00:00", finished="2026-01-01T00:01:00+00:00",
               wall_time_s=60.0, command={"only": None, "force": False}, environment={"python": "3"})
    for entry in old["stages"].values():
        entry.update(status="skipped", started="2026-01-01T00:00:00+00:00", wall_time_s=0.0,
                     computed_wall_time_s=12.5)
    (d / "manifest.json").write_text(json.dumps(old, indent=2) + "\n")
    m = run_study(d, progress=False)
    assert {v["status"] for v in m["stages"].values()} == {"skipped"}
    assert (d / "manifest.json").read_bytes() == current
    timing = json.loads((d / TIMING_FILE).read_text())
    assert timing["stages"]["hbm"]["computed_wall_time_s"] == 12.5      # carried over from the old record


def test_a_multi_case_study_writes_no_timing_table(tmp_path):
    d = write(tmp_path / "cases", CASES)
    run_study(d, progress=False, executor=SerialExecutor())
    before = tracked(d)
    assert not (d / "results/timing.csv").exists()
    timing = json.loads((d / TIMING_FILE).read_text())
    assert timing["stages"]["case:a"]["worker"] and timing["stages"]["case:b"]["computed_wall_time_s"] >= 0
    run_study(d, force=True, progress=False, executor=SerialExecutor())
    assert tracked(d) == before


def test_split_record_moves_every_run_key():
    record = {"manifest_version": MANIFEST_VERSION, "study": {"name": "x"}, "status": "completed",
              "started": "s", "finished": "f", "wall_time_s": 1.0, "command": {}, "environment": {},
              "stages": {"a": {"status": "skipped", "config_hash": "h", "outputs": {}, "info": {},
                               "started": "s", "wall_time_s": 0.0, "worker": "host:1", "traceback": "..."}},
              "outputs": {}}
    manifest, timing = split_record(record)
    assert manifest == {"manifest_version": MANIFEST_VERSION, "study": {"name": "x"}, "status": "completed",
                        "stages": {"a": {"status": "completed", "config_hash": "h", "outputs": {}, "info": {}}},
                        "outputs": {}}
    assert timing["stages"]["a"] == {"run": "skipped", "started": "s", "wall_time_s": 0.0, "worker": "host:1",
                                     "traceback": "..."}
    assert timing["wall_time_s"] == 1.0 and timing["environment"] == {}
