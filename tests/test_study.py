"""Study runner, manifest, resume, failure handling, verification, figures and progress."""
from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import gearhbm.numerics.integrate as integrate
from gearhbm.errors import ConfigError
from gearhbm.io import read_csv, sha256_file
from gearhbm.progress import Progress
from gearhbm.study.manifest import StudyError, split_record
from gearhbm.study.runner import run_study
from gearhbm.study.verify import compare_tables, verify_study
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics

# One mesh, R = 2, coarse everything: the whole pipeline in well under a second.
TINY = """
[study]
name = "tiny"
description = "single gear pair, coarse"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.5) + """
[ni]
sweep = "both"
step = 0.25
transient_periods = 40
max_period = 2
record_periods = 2
samples_per_period = 32
harmonics = 2

[figures]
kinds = ["rms", "harmonics"]
dpi = 40
"""

EXPECTED = ["results/branch.csv", "results/special_points.csv", "results/branch.npz", "results/branch.json",
            "results/sweep_up.csv", "results/sweep_down.csv", "results/sweep_up.npz", "results/sweep_up.json",
            "results/sweep_down.npz", "results/sweep_down.json", "figures/rms.png", "figures/harmonics_p1.png",
            "manifest.json"]


def write_study(d: Path, text: str = TINY) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "study.toml").write_text(text)
    return d


def files_of(d: Path) -> dict:
    """{relative path: mtime_ns} of every file under d."""
    return {str(p.relative_to(d)): p.stat().st_mtime_ns for p in d.rglob("*") if p.is_file()}


def no_tmp_files(d: Path) -> bool:
    return not [p for p in d.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = write_study(tmp_path_factory.mktemp("tiny") / "tiny")
    manifest = run_study(d, progress=False)
    return d, manifest


@pytest.fixture
def tiny(finished, tmp_path):
    """A private copy of the finished tiny study (mtimes preserved)."""
    d = tmp_path / "tiny"
    shutil.copytree(finished[0], d)
    return d


def manifest_of(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def test_run_writes_every_file_and_a_consistent_manifest(finished):
    d, m = finished
    for rel in EXPECTED:
        assert (d / rel).is_file(), rel
    # the returned record is manifest.json plus the run record of timing.json
    manifest, timing = split_record(m)
    assert json.loads(json.dumps(manifest)) == manifest_of(d)
    assert json.loads(json.dumps(timing)) == json.loads((d / "timing.json").read_text())
    assert not {"started", "finished", "wall_time_s", "environment", "command"} & set(manifest_of(d))
    assert m["status"] == "completed"
    assert {k: v["status"] for k, v in m["stages"].items()} == \
        {"hbm": "completed", "ni_up": "completed", "ni_down": "completed", "figures": "completed"}
    # Every output is hashed, and the hashes are those of the files on disk.
    assert set(m["outputs"]) == set(EXPECTED) - {"manifest.json"}
    for rel, digest in m["outputs"].items():
        assert sha256_file(d / rel) == digest, rel
    assert m["config"]["study_toml_sha256"] == sha256_file(d / "study.toml")
    env = m["environment"]
    for key in ("gearhbm", "python", "numpy", "casadi", "matplotlib", "platform", "git_commit"):
        assert key in env
    for name in ("hbm", "ni_up", "ni_down", "figures"):
        assert m["stages"][name]["wall_time_s"] >= 0
        assert len(m["stages"][name]["config_hash"]) == 64
    assert no_tmp_files(d)


def test_output_columns_are_the_documented_ones(finished):
    d, _ = finished
    b = read_csv(d / "results/branch.csv")
    names = list(b)
    assert names[:7] == ["branch", "Lambda", "p1_rms", "p1_mean", "p1_A1", "p1_A2", "p1_rms_true"]
    for c in ("stable", "mu_abs_max", "mu1_re", "mu1_im", "mu2_re", "mu2_im"):
        assert c in names
    assert set(np.unique(b["stable"])) <= {0.0, 1.0}
    assert b["Lambda"][0] == pytest.approx(0.5) and b["Lambda"][-1] == pytest.approx(1.5)
    sp = read_csv(d / "results/special_points.csv")
    assert list(sp)[:3] == ["kind", "Lambda", "p1_rms"]
    assert "fold" in set(sp["kind"])                      # the softening jump of the single pair
    for direction in ("up", "down"):
        s = read_csv(d / f"results/sweep_{direction}.csv")
        assert list(s)[:4] == ["Lambda", "p1_rms", "p1_mean", "period"]
        assert len(s["Lambda"]) == 5
        assert np.all(np.diff(s["Lambda"]) > 0) == (direction == "up")


def test_two_mesh_study_columns_and_figures(tmp_path):
    """Coarse two-mesh run: the issue's column names for p1 and p2, and every figure."""
    text = """
    [model]
    preset = "al-shyyab-kahraman-2005"
    [hbm]
    harmonics = 3
    time_points = 64
    [continuation]
    start = 0.3
    stop = 0.45
    ds = 0.05
    [stability]
    steps = 64
    jit = false
    [ni]
    sweep = "up"
    step = 0.15
    transient_periods = 20
    max_period = 1
    record_periods = 1
    samples_per_period = 32
    harmonics = 3
    [figures]
    dpi = 30
    """
    d = write_study(tmp_path / "two", "\n".join(line.strip() for line in text.splitlines()))
    m = run_study(d, progress=False)
    assert m["status"] == "completed"
    b = list(read_csv(d / "results/branch.csv"))
    assert b[:12] == ["branch", "Lambda", "p1_rms", "p2_rms", "p1_mean", "p2_mean",
                      "p1_A1", "p1_A2", "p1_A3", "p2_A1", "p2_A2", "p2_A3"]
    assert [c for c in b if c.startswith("mu") and c != "mu_abs_max"] == \
        [f"mu{j}_{p}" for j in range(1, 5) for p in ("re", "im")]
    assert list(read_csv(d / "results/sweep_up.csv"))[:6] == \
        ["Lambda", "p1_rms", "p2_rms", "p1_mean", "p2_mean", "period"]
    assert list(read_csv(d / "results/special_points.csv"))[:4] == ["kind", "Lambda", "p1_rms", "p2_rms"]
    assert sorted(p.name for p in (d / "figures").iterdir()) == \
        ["harmonics_p1.png", "harmonics_p2.png", "mean.png", "rms.png"]
    assert not (d / "results/sweep_down.csv").exists()


def test_hbm_and_ni_agree_on_the_tiny_study(finished):
    """Where NI is period-1 and HBM is stable and unique, their rms agree (R = 2: to 5 %)."""
    d, _ = finished
    b = read_csv(d / "results/branch.csv")
    s = read_csv(d / "results/sweep_up.csv")
    for lam, rms, period in zip(s["Lambda"], s["p1_rms"], s["period"]):
        rows = np.flatnonzero(np.isclose(b["Lambda"], lam, atol=0.03) & (b["stable"] == 1))
        if period == 1 and rows.size:
            assert np.min(np.abs(b["p1_rms"][rows] - rms)) < 0.05 * rms + 0.01


def test_rerun_skips_and_touches_nothing(tiny):
    before = files_of(tiny)
    before.pop("manifest.json")
    m = run_study(tiny, progress=False)
    assert {v["status"] for v in m["stages"].values()} == {"skipped"}
    after = files_of(tiny)
    after.pop("manifest.json")
    assert after == before
    assert m["status"] == "completed"


def test_changed_config_recomputes_only_what_depends_on_it(tiny):
    text = (tiny / "study.toml").read_text().replace("step = 0.25", "step = 0.5")
    (tiny / "study.toml").write_text(text)
    hbm_mtime = (tiny / "results/branch.csv").stat().st_mtime_ns
    m = run_study(tiny, progress=False)
    st = {k: v["status"] for k, v in m["stages"].items()}
    assert st == {"hbm": "skipped", "ni_up": "completed", "ni_down": "completed", "figures": "completed"}
    assert (tiny / "results/branch.csv").stat().st_mtime_ns == hbm_mtime
    assert len(read_csv(tiny / "results/sweep_up.csv")["Lambda"]) == 3
    # A model change invalidates everything.
    (tiny / "study.toml").write_text(text.replace("force = [0.1]", "force = [0.12]"))
    m = run_study(tiny, progress=False)
    assert {v["status"] for v in m["stages"].values()} == {"completed"}


def test_force_and_only(tiny):
    before = files_of(tiny)
    m = run_study(tiny, only="ni", progress=False)
    assert m["stages"]["hbm"]["status"] == "completed"      # kept from the first run, untouched
    assert files_of(tiny)["results/branch.csv"] == before["results/branch.csv"]
    m = run_study(tiny, only="hbm", force=True, progress=False)
    assert m["stages"]["hbm"]["status"] == "completed"
    assert files_of(tiny)["results/branch.csv"] != before["results/branch.csv"]
    assert files_of(tiny)["results/sweep_up.csv"] == before["results/sweep_up.csv"]
    assert split_record(m)[0]["stages"]["ni_up"] == manifest_of(tiny)["stages"]["ni_up"]
    for rel, digest in m["outputs"].items():
        assert sha256_file(tiny / rel) == digest


def test_edited_or_deleted_output_is_recomputed(tiny):
    (tiny / "results/sweep_down.csv").unlink()
    with open(tiny / "results/sweep_up.csv", "a") as fh:
        fh.write("\n")
    m = run_study(tiny, progress=False)
    st = {k: v["status"] for k, v in m["stages"].items()}
    assert st["ni_up"] == st["ni_down"] == "completed" and st["hbm"] == "skipped"
    assert (tiny / "results/sweep_down.csv").is_file()


def test_removed_stage_is_retired(tiny):
    (tiny / "study.toml").write_text(TINY.replace('sweep = "both"', 'sweep = "up"'))
    m = run_study(tiny, progress=False)
    assert "ni_down" not in m["stages"]
    assert not (tiny / "results/sweep_down.csv").exists()
    assert "results/sweep_down.csv" not in m["outputs"]


def test_failing_stage_keeps_earlier_files_and_is_recorded(tmp_path, monkeypatch):
    d = write_study(tmp_path / "s")

    def boom(*args, **kwargs):
        raise RuntimeError("integrator exploded")
    monkeypatch.setattr(integrate, "sweep", boom)
    m = run_study(d, progress=False)
    assert m["status"] == "failed"
    assert m["stages"]["hbm"]["status"] == "completed"
    assert m["stages"]["ni_up"]["status"] == "failed"
    assert "integrator exploded" in m["stages"]["ni_up"]["error"]
    assert m["stages"]["figures"]["status"] == "completed"     # drawn from what finished
    for rel, digest in m["outputs"].items():
        assert sha256_file(d / rel) == digest
    assert not (d / "results/sweep_up.csv").exists()
    assert no_tmp_files(d)
    with pytest.raises(StudyError):
        run_study(d, progress=False, on_failure="raise")
    # Once the fault is gone, only the failed stages run.
    monkeypatch.undo()
    m = run_study(d, progress=False)
    st = {k: v["status"] for k, v in m["stages"].items()}
    assert st == {"hbm": "skipped", "ni_up": "completed", "ni_down": "completed", "figures": "completed"}


def test_ctrl_c_keeps_finished_stages(tmp_path, monkeypatch):
    d = write_study(tmp_path / "s")
    import gearhbm.numerics.integrate as integrate
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(integrate, "sweep", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_study(d, progress=False)
    m = manifest_of(d)
    assert m["status"] == "interrupted"
    assert m["stages"]["hbm"]["status"] == "completed"
    assert m["stages"]["ni_up"]["status"] == "interrupted"
    assert "ni_down" not in m["stages"]
    assert (d / "results/branch.csv").is_file() and no_tmp_files(d)
    monkeypatch.undo()
    m = run_study(d, progress=False)
    assert m["stages"]["hbm"]["status"] == "skipped" and m["stages"]["ni_up"]["status"] == "completed"


def test_ctrl_c_inside_a_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    d = write_study(tmp_path / "s")
    real_replace = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:                 # the third file written: in the middle of the hbm stage
            raise KeyboardInterrupt
        return real_replace(src, dst)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        run_study(d, progress=False)
    monkeypatch.undo()
    assert no_tmp_files(d)
    assert manifest_of(d)["stages"]["hbm"]["status"] == "interrupted"


def test_interrupted_sweep_keeps_its_points_but_is_not_final(tmp_path, monkeypatch):
    """integrate.sweep returns the finished points on Ctrl-C: they are saved, the stage reruns."""
    d = write_study(tmp_path / "s")
    import gearhbm.numerics.integrate as integrate
    real = integrate.sweep

    def partial(model, lam, **kw):
        res = real(model, lam[:2], **kw)
        res.meta["status"] = "interrupted"
        return res
    monkeypatch.setattr(integrate, "sweep", partial)
    with pytest.raises(KeyboardInterrupt):
        run_study(d, progress=False)
    assert len(read_csv(d / "results/sweep_up.csv")["Lambda"]) == 2
    m = manifest_of(d)
    assert m["stages"]["ni_up"]["status"] == "interrupted"
    assert sha256_file(d / "results/sweep_up.csv") == m["stages"]["ni_up"]["outputs"]["results/sweep_up.csv"]
    monkeypatch.undo()
    m = run_study(d, progress=False)
    assert m["stages"]["ni_up"]["status"] == "completed"
    assert len(read_csv(d / "results/sweep_up.csv")["Lambda"]) == 5


def test_sweep_that_stopped_at_a_failing_point_is_recorded_and_retried(tmp_path, monkeypatch):
    """CasADi turns a Ctrl-C inside CVODES into an integrator failure: such a sweep is not final."""
    d = write_study(tmp_path / "s")
    import gearhbm.numerics.integrate as integrate
    real = integrate.sweep

    def failing(model, lam, **kw):
        res = real(model, lam[:3], **kw)
        res.meta.update(status="failed", message="CVODES failed at Lambda = 1.0")
        return res
    monkeypatch.setattr(integrate, "sweep", failing)
    m = run_study(d, progress=False)
    assert m["status"] == "failed"
    assert m["stages"]["ni_up"]["status"] == m["stages"]["ni_down"]["status"] == "failed"
    assert "CVODES failed" in m["stages"]["ni_up"]["error"]
    assert len(read_csv(d / "results/sweep_up.csv")["Lambda"]) == 3      # partial result kept
    monkeypatch.undo()
    m = run_study(d, progress=False)
    assert m["stages"]["ni_up"]["status"] == "completed" and m["stages"]["hbm"]["status"] == "skipped"
    assert len(read_csv(d / "results/sweep_up.csv")["Lambda"]) == 5


def test_ctrl_c_swallowed_by_the_solver_still_stops_the_study(tmp_path, monkeypatch):
    """A real SIGINT, caught and turned into a failure inside the solver (as CasADi does)."""
    import signal
    d = write_study(tmp_path / "s")
    import gearhbm.numerics.integrate as integrate
    real = integrate.sweep

    def swallowing(model, lam, **kw):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10**6):          # the handler runs between bytecodes
                pass
        except KeyboardInterrupt:
            pass
        res = real(model, lam[:1], **kw)
        res.meta.update(status="failed", message="CVODES: rhs failed")
        return res
    monkeypatch.setattr(integrate, "sweep", swallowing)
    with pytest.raises(KeyboardInterrupt):
        run_study(d, progress=False)
    m = manifest_of(d)
    assert m["status"] == "interrupted" and m["stages"]["ni_up"]["status"] == "interrupted"
    assert "ni_down" not in m["stages"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler     # handler restored


def test_bad_config_writes_nothing(tmp_path):
    d = write_study(tmp_path / "s", TINY.replace("time_points = 64", "time_points = 4"))
    with pytest.raises(ConfigError) as info:
        run_study(d, progress=False)
    assert info.value.field == "hbm.time_points"
    assert sorted(p.name for p in d.iterdir()) == ["study.toml"]
    with pytest.raises(ConfigError):
        run_study(write_study(tmp_path / "t"), only="everything", progress=False)
    with pytest.raises(ConfigError):
        run_study(write_study(tmp_path / "u", TINY.split("[ni]")[0]), only="ni", progress=False)
    assert not (tmp_path / "t" / "manifest.json").exists()


def test_verify_passes_and_detects_a_changed_number(tiny):
    report = verify_study(tiny)
    assert report["ok"], report
    assert set(report["files"]) == {"branch.csv", "special_points.csv", "sweep_up.csv", "sweep_down.csv"}
    cols = read_csv(tiny / "results/sweep_up.csv")
    text = (tiny / "results/sweep_up.csv").read_text()
    old = repr(float(f"{cols['p1_rms'][2]:.12g}"))
    assert old in text
    (tiny / "results/sweep_up.csv").write_text(text.replace(old, repr(float(old) * 1.001), 1))
    report = verify_study(tiny)
    assert not report["ok"]
    assert not report["files"]["sweep_up.csv"]["ok"] and report["files"]["branch.csv"]["ok"]
    assert report["files"]["sweep_up.csv"]["worst_column"] == "p1_rms"


def test_compare_tables():
    a = {"x": np.array([1.0, 2.0, np.nan]), "k": np.array(["a", "b", "c"], dtype=object)}
    assert compare_tables(a, {"x": a["x"] * (1 + 1e-9), "k": a["k"]})["ok"]
    assert not compare_tables(a, {"x": a["x"] * (1 + 1e-3), "k": a["k"]}, rtol=1e-6)["ok"]
    assert not compare_tables(a, {"x": a["x"], "k": np.array(["a", "b", "d"], dtype=object)})["ok"]
    assert not compare_tables(a, {"k": a["k"], "x": a["x"]})["ok"]             # column order
    assert not compare_tables(a, {"x": a["x"][:2], "k": a["k"][:2]})["ok"]
    assert not compare_tables(a, {"x": np.array([1.0, np.nan, np.nan]), "k": a["k"]})["ok"]
    # Near-zero entries are judged on the column's scale, not their own.
    z = {"mu_im": np.array([0.5, 1e-17])}
    assert compare_tables(z, {"mu_im": np.array([0.5, -3e-16])})["ok"]
    # Numbers written in text cells (fold lists, bands) are judged the same way; the words, the
    # separators and the count of numbers must be equal (a fold more or less is a difference).
    t = {"jump_up": np.array(["0.835468935596;1.53398667184", "", "1.73640454794-2.05481861193"], dtype=object)}
    close = np.array(["0.835468935597;1.53398667184", "", "1.73640454794-2.05481861194"], dtype=object)
    report = compare_tables(t, {"jump_up": close})
    assert report["ok"] and 0 < report["max_rel_diff"] < 1e-11 and report["worst_column"] == "jump_up"
    assert not compare_tables(t, {"jump_up": close}, rtol=1e-13)["ok"]
    for other in (["0.835468935596", "", "1.73640454794-2.05481861193"],          # a fold less
                  ["0.835468935596;1.53398667184", "0.1", "1.73640454794-2.05481861193"],
                  ["0.835468935596,1.53398667184", "", "1.73640454794-2.05481861193"]):
        assert not compare_tables(t, {"jump_up": np.array(other, dtype=object)})["ok"]
    assert compare_tables({"c": np.array(["no_impact;single_sided"], dtype=object)},
                          {"c": np.array(["no_impact;double_sided"], dtype=object)})["message"]


# --- plotting ---------------------------------------------------------------------------------------
def test_branch_lines_break_where_stability_changes():
    from matplotlib.figure import Figure
    from gearhbm.plotting.branches import STABLE_STYLE, plot_branch
    cols = {"branch": np.zeros(9), "Lambda": np.arange(9.0), "p1_rms": np.arange(9.0) ** 2,
            "stable": np.array([1, 1, 1, 0, 0, 0, 1, 1, 1])}
    ax = Figure().add_subplot()
    assert plot_branch(cols, "p1_rms", ax=ax) is ax
    lines = ax.get_lines()
    assert len(lines) == 3
    widths = [ln.get_linewidth() for ln in lines]
    assert widths[0] == widths[2] == STABLE_STYLE["linewidth"] > widths[1]
    assert lines[1].get_linestyle() != "-"
    # No segment joins points of different stability.
    for ln in lines:
        xs = ln.get_xdata()
        assert len(set(cols["stable"][xs.astype(int)])) == 1
    assert ax.get_legend_handles_labels()[1] == ["HBM, stable", "HBM, unstable"]


def test_sweep_markers_and_special_points():
    from matplotlib.figure import Figure
    from gearhbm.plotting.branches import plot_special_points, plot_sweep, study_figures
    ax = Figure().add_subplot()
    up = {"Lambda": np.array([1.0, 2.0, 3.0]), "p1_rms": np.array([1.0, 2.0, 3.0]), "period": np.array([1, 2, 1])}
    plot_sweep(up, "p1_rms", ax=ax, direction="up")
    plot_sweep(up, "p1_rms", ax=ax, direction="down")
    lines = ax.get_lines()
    assert [ln.get_marker() for ln in lines] == ["s", "x", "v", "+"]
    assert lines[0].get_markerfacecolor() == "none"
    assert all(ln.get_linestyle() == "None" for ln in lines)
    rows = [{"kind": "fold", "Lambda": 1.5, "p1_rms": 1.5}, {"kind": "period_doubling", "Lambda": 2.5, "p1_rms": 2.0}]
    plot_special_points(rows, "p1_rms", ax=ax)
    assert ax.get_legend_handles_labels()[1][-2:] == ["fold", "period doubling"]
    figs = study_figures(("rms", "mean", "harmonics"), sweeps=[("up", up)], n_mesh=2)
    assert set(figs) == {"rms", "mean", "harmonics_p1", "harmonics_p2"}
    assert len(figs["rms"].axes) == 2 and len(figs["harmonics_p1"].axes) == 3


def test_axis_labels_follow_the_paper():
    from gearhbm.plotting.branches import axis_label
    assert axis_label("Lambda") == r"$\Lambda$"
    assert axis_label("p2_rms") == r"$p_2^{(\mathrm{rms})}$"
    assert axis_label("p1_mean") == r"$u_1^{(1)}$"
    assert axis_label("p2_A3") == r"$A_{3}^{(2)}$"


# --- progress ---------------------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_silent_off_a_terminal_and_informative_on_one():
    quiet = io.StringIO()
    p = Progress("hbm", start=0.0, stop=2.0, stream=quiet)
    p.update(1.0, 10)
    p.close()
    assert quiet.getvalue() == ""
    tty = _Tty()
    p = Progress("hbm", start=0.0, stop=2.0, stream=tty, min_interval=0.0)
    p.continuation_callback(1.0, 10)
    p.continuation_callback(0.5, 11)              # a fold: progress is the furthest point
    assert p.fraction() == 0.5
    p.close()
    out = tty.getvalue()
    assert "[hbm]" in out and "Lambda = 0.5000" in out and "11 pts" in out and "50 %" in out
    assert "ETA" in out and out.endswith("\n")
    tty = _Tty()
    p = Progress("ni up", stream=tty, min_interval=0.0)
    p.sweep_callback(3, 12, 0.7)
    assert "3/12 pts" in tty.getvalue() and "25 %" in tty.getvalue()
    off = _Tty()
    Progress("x", stream=off, enabled=False).update(1.0, 1)
    assert off.getvalue() == ""


@pytest.mark.slow
def test_fig02_study_runs_and_verifies(tmp_path):
    """The full Fig. 2 study (about a minute on 2 cores) reproduces its stored results."""
    src = Path(__file__).resolve().parents[1] / "studies" / "fig02_frequency_response"
    if not (src / "results" / "branch.csv").is_file():
        pytest.skip("fig02 results not stored yet")
    report = verify_study(src)
    assert report["ok"], report
