"""`[run] max_wall_time` and `gearhbm run --max-wall-time`: a clean stop recorded as time_limit."""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import pytest

from gearhbm.progress import Progress

from gearhbm.cli import EXIT_TIME_LIMIT, main
from gearhbm.errors import ConfigError
from gearhbm.study.config import loads_study
from study_snippets import GEAR_PAIR_MODEL

# One case whose branch has many small steps (about 6000 points, a second without stability).
STUDY = """
[study]
name = "time limit"

""" + GEAR_PAIR_MODEL + """
[hbm]
harmonics = 3
time_points = 128

[continuation]
start = 0.5
stop = 3.0
ds = 0.0005
ds_max = 0.0005

[stability]
enabled = false       # the multipliers come in one batch after the stepping: only the stepping is cut

[figures]
enabled = false
"""


def write(d: Path, text: str) -> Path:
    d.mkdir(parents=True)
    (d / "study.toml").write_text(text)
    return d


def manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def rows(d: Path) -> list:
    with open(d / "results" / "branch.csv", newline="") as f:
        return list(csv.DictReader(f))


def slowed(monkeypatch):
    """1 ms per continuation point: the branch then needs seconds, so the limit surely cuts it."""
    step = Progress.continuation_callback

    def slow(self, value, npoints):
        time.sleep(1e-3)
        step(self, value, npoints)
    monkeypatch.setattr(Progress, "continuation_callback", slow)


@pytest.mark.parametrize("how", ["option", "file"])
def test_the_time_limit_stops_cleanly_keeps_the_points_and_a_rerun_completes(tmp_path, capsys, monkeypatch, how):
    text = STUDY + ("\n[run]\nmax_wall_time = 1.5\n" if how == "file" else "")
    d = write(tmp_path / "s", text)
    args = ["run", str(d), "--quiet"] + (["--max-wall-time", "1.5"] if how == "option" else [])
    with monkeypatch.context() as m:
        slowed(m)
        assert main(args) == EXIT_TIME_LIMIT == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1.5 s" in err[0] and "max_wall_time" in err[0]
    m = manifest(d)
    assert m["status"] == "time_limit" and m["stages"]["hbm"]["status"] == "time_limit"
    assert "1.5 s" in m["stages"]["hbm"]["error"] and "1.5 s" in m["message"]
    cut = rows(d)
    assert 0 < len(cut)
    # A rerun without the limit (the file's limit overridden by a larger one) completes the branch.
    assert main(["run", str(d), "--quiet", "--max-wall-time", "1e6"]) == 0
    m = manifest(d)
    assert m["status"] == "completed" and m["stages"]["hbm"]["status"] == "completed"
    full = rows(d)
    assert len(full) > len(cut) and full[:len(cut)] == cut
    assert float(full[-1]["Lambda"]) == pytest.approx(3.0)


def test_run_section_is_checked_in_one_line_and_enters_no_hash():
    base = loads_study(STUDY)
    limited = loads_study(STUDY + "\n[run]\nmax_wall_time = 30\n")
    assert limited.run.max_wall_time == 30 and base.run is None
    assert "run" not in base.to_dict() and limited.to_dict()["run"] == {"max_wall_time": 30}
    assert limited.config_hash() == base.config_hash()
    assert limited.section_hash("model", "hbm", "continuation", "run") == base.section_hash("model", "hbm", "continuation")
    assert type(limited).from_dict(limited.to_dict()) == limited
    for bad in ("0", "-1", "1e8", '"long"', "true", "inf", "nan"):
        with pytest.raises(ConfigError) as e:
            loads_study(STUDY + f"\n[run]\nmax_wall_time = {bad}\n")
        assert e.value.field == "run.max_wall_time" and "\n" not in str(e.value)
    with pytest.raises(ConfigError) as e:
        loads_study(STUDY + "\n[run]\nmax_time = 3\n")
    assert "max_time" in str(e.value)


def test_a_bad_max_wall_time_option_is_refused_before_computing(tmp_path, capsys):
    d = write(tmp_path / "s", STUDY)
    assert main(["run", str(d), "--quiet", "--max-wall-time", "0"]) == 2
    assert "max_wall_time" in capsys.readouterr().err
    assert not (d / "manifest.json").exists()
