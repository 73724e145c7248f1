"""Continuation a study can steer: downward runs, a start from an NI steady state, the reversal
allowance, and branches that end before the end of their range (issue 11, item 6)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from gearhbm import load_parameter_set
from gearhbm.cli import EXIT_ENDED_EARLY, main
from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.params import as_fraction
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import steady_state
from gearhbm.study.config import loads_study
from study_snippets import write

PRESET_MODEL = """[model]
preset = "al-shyyab-kahraman-2005"
convention = "paper"
"""


@pytest.fixture(scope="module")
def paper_hb():
    model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"))
    return HarmonicBalance(model, harmonics=3, time_points=512)


def manifest(d):
    return json.loads((d / "manifest.json").read_text())


# --- start > stop ----------------------------------------------------------------------------------
def test_downward_run_gives_the_points_of_the_upward_run(paper_hb):
    hb = paper_hb
    up = continuation(hb, "Lambda", 0.2, 2.6)
    down = continuation(hb, "Lambda", 2.6, 0.2)
    assert up.status == down.status == "completed"
    assert down.param[0] == 2.6 and down.param[-1] == pytest.approx(0.2, abs=1e-12)
    # the same folds (the Fig. 2 folds), located from either side; the one at 1.2418 sits on the
    # staircase of the sampled exact dead zone (the test function is piecewise constant there)
    folds = [sorted(s.param for s in br.special_points if s.kind == "fold") for br in (up, down)]
    assert len(folds[0]) == 4
    np.testing.assert_allclose(folds[0], folds[1], rtol=0, atol=1e-4)
    # the same solutions: at each Lambda of the upward branch where the response is single
    # valued, the downward branch interpolated there converges (Newton at fixed Lambda) onto the
    # upward point within the continuation tolerance
    checked = 0
    for lo, hi in ((0.2, 0.5), (1.6, 2.6)):
        rows = np.flatnonzero((down.param >= lo) & (down.param <= hi))
        lam_d, x_d = down.param[rows][::-1], down.x[rows][::-1]
        assert np.all(np.diff(lam_d) > 0)
        for i in np.flatnonzero((up.param > lo) & (up.param < hi)):
            guess = np.array([np.interp(up.param[i], lam_d, x_d[:, k]) for k in range(hb.n)])
            sol = hb.solve(float(up.param[i]), x0=guess, tol=1e-10)
            np.testing.assert_allclose(sol.x, up.x[i], rtol=0, atol=1e-8)
            checked += 1
    assert checked > 20


def test_start_above_stop_from_a_study_file(tmp_path):
    text = PRESET_MODEL + """
[hbm]
harmonics = 3
time_points = 256

[continuation]
start = 2.6
stop = 1.8

[stability]
enabled = false

[ni]
sweep = "down"
step = 0.2
transient_periods = 50

[figures]
kinds = ["rms"]
"""
    cfg = loads_study(text)
    assert (cfg.continuation.start, cfg.continuation.stop) == (2.6, 1.8)
    assert (cfg.ni.start, cfg.ni.stop) == (1.8, 2.6)            # the NI window is the range, ascending
    d = write(tmp_path / "down", text)
    assert main(["run", str(d), "--quiet"]) == 0
    st = manifest(d)["stages"]
    assert st["hbm"]["status"] == "completed" and st["hbm"]["info"]["start"]["from"] == "static"
    lam = np.loadtxt(d / "results" / "branch.csv", delimiter=",", skiprows=1, usecols=1)
    assert lam[0] == 2.6 and lam[-1] == pytest.approx(1.8) and np.all(np.diff(lam) < 0)


def test_stop_equal_to_start_is_refused():
    text = PRESET_MODEL + "[continuation]\nstart = 1.0\nstop = 1.0\n"
    with pytest.raises(ConfigError) as err:
        loads_study(text)
    assert err.value.field == "continuation.stop" and "different from start" in str(err.value)


def test_new_keys_keep_older_hashes_and_are_written_when_set():
    base = PRESET_MODEL + "[continuation]\nstart = 0.2\nstop = 2.6\n"
    plain = loads_study(base).continuation.to_dict()
    assert "start_from" not in plain and "reversal" not in plain
    same = loads_study(base.replace("stop = 2.6", 'stop = 2.6\nstart_from = "static"\nreversal = 0.0')).continuation
    assert same.to_dict() == plain
    steered = loads_study(base.replace("stop = 2.6", 'stop = 2.6\nstart_from = "ni"\nreversal = 0.2')).continuation
    assert steered.to_dict() == {**plain, "start_from": "ni", "reversal": 0.2}
    assert steered.make_options().reversal == 0.2
    for bad, field in (('start_from = "rest"', "continuation.start_from"), ("reversal = -0.1", "continuation.reversal"),
                       ("reversal = 2", "continuation.reversal")):
        with pytest.raises(ConfigError) as err:
            loads_study(base + bad + "\n")
        assert err.value.field == field


# --- start_from = "ni" -----------------------------------------------------------------------------
def test_start_from_ni_starts_on_the_ni_steady_state(paper_hb):
    hb = paper_hb
    ss = steady_state(hb.model, 0.8)
    assert ss["period"] == 1
    br = continuation(hb, "Lambda", 0.8, 1.0, start_from="ni")
    start = br.meta["start"]
    assert start["from"] == "ni" and start["ni_period"] == 1
    assert start["guess_residual"] < 1e-3 and start["residual"] <= 1e-10
    np.testing.assert_allclose(start["ni_rms"], ss["rms"], rtol=1e-12)
    np.testing.assert_allclose(br.rms(3)[0], ss["rms"], rtol=2e-3)
    # at 0.8 NI settles on the resonant motion, not the one Newton finds from the static guess
    static = continuation(hb, "Lambda", 0.8, 1.0, options=ContinuationOptions(max_steps=2))
    assert static.meta["start"]["from"] == "static"
    assert br.rms(3)[0, 0] > 2 * static.rms(3)[0, 0]


def test_start_from_ni_needs_the_mesh_frequency_and_no_x0(paper_hb):
    with pytest.raises(ArgumentError) as err:
        continuation(paper_hb, "kappa", 0.2, 0.3, Lambda=1.0, start_from="ni")
    assert err.value.field == "start_from"
    with pytest.raises(ArgumentError):
        continuation(paper_hb, "Lambda", 0.8, 1.0, start_from="ni", x0=np.zeros(paper_hb.n))
    with pytest.raises(ArgumentError):
        continuation(paper_hb, "Lambda", 0.8, 1.0, start_from="rest")


def test_start_from_ni_in_a_study_file_records_the_start(tmp_path):
    d = write(tmp_path / "ni", PRESET_MODEL + """
[hbm]
harmonics = 3
time_points = 256

[continuation]
start = 0.8
stop = 1.0
start_from = "ni"

[stability]
enabled = false

[figures]
enabled = false
""")
    assert main(["run", str(d), "--quiet"]) == 0
    info = manifest(d)["stages"]["hbm"]["info"]
    assert info["start"]["from"] == "ni" and info["start"]["ni_period"] == 1
    assert info["start"]["residual"] <= 1e-10 and info["start"]["guess_residual"] < 1e-3


# --- reversal allowance ----------------------------------------------------------------------------
@pytest.mark.parametrize("start", [0.6, 0.7])
def test_reversal_allowance_bounds_the_dip_below_the_start(paper_hb, start):
    hb = paper_hb
    # started on the overhang of the mode-1 resonance, the branch turns back at the fold 0.8355
    first = continuation(hb, "Lambda", start, 2.0)
    assert first.status == "left_range" and first.param.max() < 0.84
    allowance = 0.1
    br = continuation(hb, "Lambda", start, 2.0, options=ContinuationOptions(reversal=allowance))
    reach = allowance * (2.0 - start)
    if br.status == "completed":                 # 0.6: it turns at the fold 0.5665 and comes back
        assert br.param.min() >= start - reach and br.param.min() < start - 0.03
        assert br.param[-1] == pytest.approx(2.0)
    else:                                        # 0.7: the fold is farther back than the allowance
        assert br.status == "left_range"
        assert br.param[:-1].min() >= start - reach > br.param[-1]


# --- branches that end early -----------------------------------------------------------------------
def test_an_early_branch_is_ended_early_in_the_manifest_on_stderr_and_exit_3(tmp_path, capsys):
    d = write(tmp_path / "short", PRESET_MODEL + """
[hbm]
harmonics = 3
time_points = 256

[continuation]
start = 1.8
stop = 2.6
max_steps = 4

[stability]
enabled = false

[figures]
kinds = ["rms"]
""")
    assert main(["run", str(d), "--quiet"]) == EXIT_ENDED_EARLY
    err = capsys.readouterr().err
    hbm = manifest(d)["stages"]["hbm"]
    assert hbm["status"] == "ended_early"
    early = hbm["info"]["ended_early"]
    assert early["reason"] == "max_steps" and early["stop"] == 2.6 and 1.8 < early["reached"] < 2.6
    assert 0 < early["covered"] < 1
    assert "ended early (max_steps, last point at" in err and f"{early['reached']:.6g}" in err
    assert (d / "figures" / "rms.png").is_file()
    # the files are final: a rerun skips the stage (the manifest stays as it is) and still exits 3
    assert main(["run", str(d), "--quiet"]) == EXIT_ENDED_EARLY
    assert "up to date" not in capsys.readouterr().err
    assert manifest(d)["stages"]["hbm"] == hbm


def test_the_branch_figure_marks_and_labels_where_the_branch_ended(paper_hb):
    from gearhbm.plotting.branches import figure_rms
    br = continuation(paper_hb, "Lambda", 1.8, 2.6, options=ContinuationOptions(max_steps=4))
    fig = figure_rms(br, n_mesh=2)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(t.startswith("ended: max_steps at ") for t in texts)
    done = continuation(paper_hb, "Lambda", 1.8, 2.0)
    assert not [t for ax in figure_rms(done, n_mesh=2).axes for t in ax.texts if t.get_text().startswith("ended")]


# --- n = 3/2 (the Fig. 10 train) -------------------------------------------------------------------
N32 = PRESET_MODEL + """
[model.dimensionless]
mesh_ratio = "3/2"

[hbm]
harmonics = 9                 # three harmonics of mesh 2 (3/2 Lambda) on the fundamental Lambda/2
time_points = 512

[continuation]
start = 0.2
stop = 2.6
start_from = "ni"

[stability]
method = "rk4"

[figures]
enabled = false
"""


def test_mesh_ratio_three_halves_covers_its_whole_range_from_a_study_file(tmp_path):
    d = write(tmp_path / "n32", N32)
    assert main(["run", str(d), "--quiet"]) == 0
    hbm = manifest(d)["stages"]["hbm"]
    assert hbm["status"] == "completed" and hbm["info"]["result_status"] == "completed"
    assert hbm["info"]["start"]["from"] == "ni" and hbm["info"]["start"]["ni_period"] == 1
    assert hbm["info"]["max_liouville_error"] < 1e-6 and hbm["info"]["special_points"]["period_doubling"] > 0
    lam = np.loadtxt(d / "results" / "branch.csv", delimiter=",", skiprows=1, usecols=1)
    assert lam[0] == 0.2 and lam[-1] == pytest.approx(2.6) and lam.min() >= 0.2


def test_mesh_ratio_three_halves_downward_is_reported_ended_early():
    """From the high end the n = 3/2 branch follows a large-p1 solution through a fold at 0.86
    back above its start: not the branch of the upward run, and never reported "completed"."""
    model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=as_fraction("n", "3/2")))
    br = continuation(HarmonicBalance(model, harmonics=3, time_points=512), "Lambda", 2.6, 0.2)
    assert br.status == "left_range" and 0.8 < br.param.min() < 0.9 and br.param[-1] > 2.6


def test_a_case_whose_branch_ends_early_is_ended_early_and_still_drawn(tmp_path, capsys):
    from study_snippets import GEAR_PAIR_MODEL, coarse_numerics
    d = write(tmp_path / "cases", GEAR_PAIR_MODEL + coarse_numerics(1.5) + """
[figures]
kinds = ["rms"]

[[cases]]
name = "whole"

[[cases]]
name = "short"
continuation.max_steps = 3
""")
    assert main(["run", str(d), "--quiet"]) == 0
    err = capsys.readouterr().err
    st = manifest(d)["stages"]
    assert st["case:whole"]["status"] == "completed"
    assert st["case:short"]["status"] == "ended_early" and "error" not in st["case:short"]
    assert st["case:short"]["info"]["hbm"]["ended_early"]["reason"] == "max_steps"
    assert "case(s) short ended early" in err
    assert st["figures"]["status"] == "completed" and (d / "figures" / "rms.png").is_file()
    rows = (d / "results" / "summary.csv").read_text().splitlines()
    short = next(r for r in rows if r.startswith("short,"))
    assert ",ended_early,max_steps," in short


def test_start_from_ni_refuses_a_motion_of_another_period():
    from gearhbm.errors import ContinuationError
    model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio=as_fraction("n", "3/2")))
    with pytest.raises(ContinuationError, match="NI period 2 at Lambda = 2.6.*period-1"):
        continuation(HarmonicBalance(model, harmonics=3, time_points=256), "Lambda", 2.6, 0.2, start_from="ni")
