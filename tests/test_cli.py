"""The gearhbm command: exit codes, one-line errors, nothing written on a bad study file."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gearhbm.cli import main

from test_study import TINY, write_study

BAD_CASES = {
    "unknown key": (TINY.replace("harmonics = 2\ntime_points", "harmonicz = 2\ntime_points"), "hbm.harmonicz",
                    "did you mean 'harmonics'"),
    "negative backlash": (TINY.replace("backlash = [1.0]", "backlash = [-0.5]"), "model.backlash", "> 0"),
    "Q < 2R+1": (TINY.replace("time_points = 64", "time_points = 3"), "hbm.time_points", ">= 5"),
    "negative stiffness": (TINY.replace("[[0.2, 0.0]]", "[[0.7, 0.8]]"), "model.mesh1_stiffness",
                           "kappa_1(t) > 0"),
    "wrong type": (TINY.replace("step = 0.25", "step = \"fine\""), "ni.step", "a number"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_study_exits_2_with_one_line_and_writes_nothing(case, tmp_path, capsys):
    text, field, fragment = BAD_CASES[case]
    d = write_study(tmp_path / "s", text)
    for cmd in (["run", str(d)], ["check", str(d)], ["info", str(d)], ["verify", str(d)]):
        assert main(cmd) == 2, cmd
        out, err = capsys.readouterr()
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert field in lines[0] and fragment in lines[0]
        assert "Traceback" not in err
    assert sorted(p.name for p in d.iterdir()) == ["study.toml"]


def test_console_script_exit_code_and_message(tmp_path):
    """The real entry point, in a fresh interpreter: exit status 2, no traceback."""
    d = write_study(tmp_path / "s", BAD_CASES["Q < 2R+1"][0])
    proc = subprocess.run([sys.executable, "-c", "import sys; from gearhbm.cli import main; sys.exit(main())",
                           "run", str(d)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert "hbm.time_points" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in d.iterdir()) == ["study.toml"]


def test_run_rerun_verify_through_the_cli(tmp_path, capsys):
    d = write_study(tmp_path / "s", TINY.replace('kinds = ["rms", "harmonics"]', 'kinds = ["rms"]'))
    assert main(["run", str(d), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert out == "" and err == ""
    for rel in ("results/branch.csv", "results/special_points.csv", "results/branch.npz", "results/branch.json",
                "results/sweep_up.csv", "results/sweep_down.csv", "figures/rms.png", "manifest.json"):
        assert (d / rel).is_file(), rel
    assert main(["run", str(d)]) == 0
    out, err = capsys.readouterr()
    assert "skipped" in out and "hbm: up to date, skipped" in err
    assert main(["run", str(d), "--only", "figures", "--force", "--quiet"]) == 0
    m = json.loads((d / "manifest.json").read_text())
    assert m["stages"]["figures"]["status"] == "completed"
    # kept from the runs before (the all-skipped rerun left the manifest as it was: "completed")
    assert m["stages"]["hbm"]["status"] in ("completed", "skipped")
    assert main(["verify", str(d), "--quiet"]) == 0
    out, _ = capsys.readouterr()
    assert "verified" in out and "NOT" not in out
    assert main(["check", str(d)]) == 0
    assert "ok" in capsys.readouterr()[0]


def test_failed_stage_exits_1(tmp_path, capsys, monkeypatch):
    import gearhbm.numerics.continuation as continuation_module
    def boom(*a, **k):
        raise RuntimeError("no")
    monkeypatch.setattr(continuation_module, "continuation", boom)
    d = write_study(tmp_path / "s", TINY.split("[ni]")[0] + "[figures]\nenabled = false\n")
    assert main(["run", str(d), "--quiet"]) == 1
    err = capsys.readouterr()[1]
    assert "hbm" in err and "failed" in err


def test_only_ni_without_ni_section_is_a_config_error(tmp_path, capsys):
    d = write_study(tmp_path / "s", TINY.split("[ni]")[0])
    assert main(["run", str(d), "--only", "ni"]) == 2
    assert "ni" in capsys.readouterr()[1]
    assert sorted(p.name for p in d.iterdir()) == ["study.toml"]


def test_info_prints_the_paper_numbers(capsys):
    assert main(["info", "al-shyyab-kahraman-2005"]) == 0
    out = capsys.readouterr()[0]
    assert "0.96168, 1.8654" in out                 # omega_n1, omega_n2 (paper: 0.96, 1.86)
    assert "omega_c = 9861.99" in out
    assert "0.0463146, 0.186265" in out             # f1, f2 (paper: f2 = 4 f1 = 0.184)
    assert main(["info", "al-shyyab-kahraman-2005", "--convention", "physical", "--json"]) == 0
    s = json.loads(capsys.readouterr()[0])
    assert s["stiffness_W"][0][1] < 0
    assert main(["info", "no-such-train"]) == 2


def test_info_of_a_study_file(tmp_path, capsys):
    d = write_study(tmp_path / "s")
    assert main(["info", str(d / "study.toml")]) == 0
    out = capsys.readouterr()[0]
    assert "meshes:  1" in out and "static mesh deflection" in out and "[1.1]" in out


def test_list(tmp_path, capsys, monkeypatch):
    write_study(tmp_path / "studies" / "a")
    (tmp_path / "studies" / "b").mkdir()
    (tmp_path / "studies" / "b" / "study.toml").write_text("[hbm]\nharmonics = 0\n")
    monkeypatch.chdir(tmp_path)
    assert main(["list"]) == 0
    out = capsys.readouterr()[0]
    assert "al-shyyab-kahraman-2005" in out
    assert "a " in out and "[not run]" in out and "single gear pair" in out
    assert "INVALID" in out


def test_repository_studies_pass_check(capsys):
    root = Path(__file__).resolve().parents[1] / "studies"
    dirs = [str(p.parent) for p in sorted(root.glob("*/study.toml"))]   # optimization studies too
    assert any("opt_" in d for d in dirs)
    assert main(["check", *dirs]) == 0
    assert "INVALID" not in (capsys.readouterr(), main(["list", "--studies", str(root)]),
                             capsys.readouterr().out)[2]


def test_info_json_prints_the_general_form_the_solver_uses(tmp_path, capsys):
    """The flexible reducer: `gearhbm info --json` carries C, K, B, S, b, f of the general form,
    and they rebuild the solver's element equations (K + B kappa g(S y) = W diag(kappa) g)."""
    import numpy as np
    from gearhbm.model.parameter_sets import trains
    from gearhbm.study.config import loads_study
    text = trains.toml_snippet("three-stage-reducer-flexible") + """
[hbm]
harmonics = 27
time_points = 256

[continuation]
start = 0.2
stop = 0.6
"""
    d = tmp_path / "s"
    d.mkdir()
    (d / "study.toml").write_text(text)
    assert main(["info", str(d), "--json"]) == 0
    form = json.loads(capsys.readouterr()[0])["general_form"]
    p = loads_study(text).params()
    C, K, B, S = (np.array(form[k], float) for k in ("C", "K", "B", "S"))
    assert np.array_equal(C, p.damping) and S.shape == (3, 4) and K.shape == (4, 4)
    y = np.array([1.7, -1.3, 2.2, 0.4])                  # mesh deflections beyond the backlash
    b = np.array(form["b"])                              # one per mesh
    g = y.copy()                                         # the solver's g: dead zone on meshes, linear shaft
    g[list(p.meshes)] -= np.sign(y[list(p.meshes)]) * b
    assert np.allclose(K @ y + B @ (S @ y - np.sign(S @ y) * b), p.stiffness @ g)
