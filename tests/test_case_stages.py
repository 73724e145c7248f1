"""A case of a multi-case study runs every per-case stage its config enables (here verify_ni)."""
from __future__ import annotations

import json

from gearhbm.io import read_csv
from gearhbm.study.executors import SerialExecutor
from gearhbm.study.runner import run_study
from test_study import TINY, write_study

CASES = TINY + """
[verification]
harmonics = 6
time_points = 128

[[cases]]
name = "a"
model.set.kappa = 0.2

[[cases]]
name = "b"
model.set.kappa = 0.3
"""


def test_cases_run_verify_ni_per_case(tmp_path):
    d = write_study(tmp_path / "s", CASES.replace('kinds = ["rms", "harmonics"]', "kinds = []"))
    m = run_study(d, progress=False, executor=SerialExecutor())
    assert m["status"] == "completed"
    for name in ("a", "b"):
        entry = m["stages"][f"case:{name}"]
        assert f"results/case_{name}/hbm_vs_ni.csv" in entry["outputs"]
        assert set(entry["info"]) >= {"hbm", "ni_up", "ni_down", "verify_ni"}
        table = read_csv(d / f"results/case_{name}/hbm_vs_ni.csv")
        assert len(next(iter(table.values()))) > 0
    again = run_study(d, progress=False, executor=SerialExecutor())
    assert {k: v["status"] for k, v in again["stages"].items() if k.startswith("case:")} == \
        {"case:a": "skipped", "case:b": "skipped"}
    json.loads((d / "results/case_a/case.json").read_text())
