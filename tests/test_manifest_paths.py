"""A crafted manifest.json cannot make a run read or delete files outside the study folder."""
from __future__ import annotations

import json
import warnings

import pytest

from gearhbm.io import sha256_file
from gearhbm.study.manifest import UnsafePathWarning, checked_outputs, inside, is_fresh, retire
from gearhbm.study.runner import run_study
from test_study import TINY, write_study

BASE = TINY.split("[ni]")[0] + "[figures]\nenabled = false\n"


def test_inside_refuses_parent_and_absolute_paths(tmp_path):
    assert inside(tmp_path, "results/branch.csv") == (tmp_path / "results/branch.csv").resolve()
    for rel in ("../victim.txt", "results/../../victim.txt", "/etc/passwd", str(tmp_path / "x"), "", "a\\..\\b"):
        assert inside(tmp_path, rel) is None


def test_a_crafted_manifest_deletes_nothing_outside(tmp_path):
    d = write_study(tmp_path / "study", BASE)
    run_study(d, progress=False)
    outside = tmp_path / "victim.txt"
    outside.write_text("keep me")
    absolute = tmp_path / "absolute.txt"
    absolute.write_text("keep me too")
    m = json.loads((d / "manifest.json").read_text())
    m["stages"]["ni_down"] = {"status": "completed", "config_hash": "wrong",
                              "outputs": {"../victim.txt": sha256_file(outside),
                                          str(absolute): sha256_file(absolute)}}
    m["stages"]["hbm"]["outputs"]["../victim.txt"] = sha256_file(outside)
    m["stages"]["hbm"]["config_hash"] = "changed"          # hbm reruns and retires its old files
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.warns(UnsafePathWarning):
        m2 = run_study(d, progress=False)
    assert outside.read_text() == "keep me" and absolute.read_text() == "keep me too"
    assert m2["status"] == "completed" and "ni_down" not in m2["stages"]
    assert all(not rel.startswith(("..", "/")) for rel in m2["outputs"])


def test_undeclared_paths_are_ignored_and_never_fresh(tmp_path):
    (tmp_path / "results").mkdir()
    other = tmp_path / "notes.txt"
    other.write_text("mine")
    entry = {"status": "completed", "config_hash": "h", "outputs": {"notes.txt": sha256_file(other)}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnsafePathWarning)
        assert checked_outputs(tmp_path, entry, ("results/*",)) == {}
        assert not is_fresh(tmp_path, entry, "h", ("results/*",))
        retire(tmp_path, entry, patterns=("results/*",))
    assert other.read_text() == "mine"
    assert not is_fresh(tmp_path, {"status": "completed", "config_hash": "h", "outputs": {}}, "h")
