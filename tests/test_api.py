"""The public API: everything from `gearhbm`, and gearhbm.Study run in memory."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gearhbm
from gearhbm.io import read_csv
from test_study import TINY

ROOT = Path(__file__).resolve().parents[1]


def test_the_root_exports_what_a_user_needs():
    for name in ("HarmonicBalance", "continuation", "ContinuationOptions", "FloquetOptions", "sweep",
                 "steady_state", "Branch", "SweepResult", "Study", "GearTrainModel", "ModelParams",
                 "load_parameter_set", "ConfigError", "ArgumentError", "GearHBMError", "Status"):
        assert name in gearhbm.__all__
        assert getattr(gearhbm, name) is not None
    with pytest.raises(AttributeError):
        gearhbm.no_such_name


def test_import_gearhbm_is_light():
    code = "import sys, gearhbm; print('casadi' in sys.modules); print(gearhbm.Branch.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "Branch"]


def test_study_from_text_runs_in_memory_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    study = gearhbm.Study.loads(TINY)
    assert study.kind == "single" and study.hb.R == 2
    assert study.config.continuation.stop == 1.5
    res = study.run(stages=["hbm", "ni"])
    assert isinstance(res.branch, gearhbm.Branch) and len(res.branch) > 5
    assert set(res.sweeps) == {"up", "down"} and isinstance(res.sweeps["up"], gearhbm.SweepResult)
    assert res.folder is None and list(tmp_path.iterdir()) == []
    assert gearhbm.Study.load(text=TINY).config.to_dict() == study.config.to_dict()


def test_study_run_into_a_folder(tmp_path):
    study = gearhbm.Study.loads(TINY)
    res = study.run(stages="hbm", out=tmp_path / "out")
    assert (tmp_path / "out/results/branch.csv").is_file() and res.manifest["status"] == "completed"
    again = study.run(stages="hbm", out=tmp_path / "out")          # up to date: read back from the folder
    assert again.manifest["stages"]["hbm"]["status"] == "skipped"
    np.testing.assert_array_equal(again.branch.param, res.branch.param)


def test_fig02_branch_in_memory_equals_the_stored_csv(tmp_path):
    """The in-memory branch is the stored one: every text column equal, every number within
    1e-10 of its column's scale (the folded AFT grid sums in another order than the code that
    wrote the file, so the 12 printed digits may differ in the last one); the Liouville error,
    itself a round-off measure of the monodromy (~1e-7), within verify's 1e-6."""
    from gearhbm.io import write_csv
    from gearhbm.study.verify import compare_tables
    folder = ROOT / "studies/fig02_frequency_response"
    study = gearhbm.Study.load(folder)
    res = study.run(stages=["hbm"])
    stored = read_csv(folder / "results/branch.csv")
    table = res.branch.table(study.config.hbm.rms_harmonics)
    assert list(table) == list(stored)
    write_csv(tmp_path / "branch.csv", table)
    new = read_csv(tmp_path / "branch.csv")
    report = compare_tables(stored, new, rtol=1e-10, ignore=("liouville_error",))
    assert report["ok"] and report["rows"] == len(stored["Lambda"]), report
    assert compare_tables(stored, new, rtol=1e-6)["ok"]
