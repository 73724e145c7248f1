"""Multi-case studies, contact-ratio stiffness, contact regimes, period detection, bifurcation
diagrams and the general mesh ratio on nonlinear branch points."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gearhbm.numerics.poincare import detect_period, poincare_sweep, state_from_coefficients, upper_state
from gearhbm.study.executors import SerialExecutor
from gearhbm.study.grid import grid_patches
from gearhbm.cli import main
from gearhbm.study.config import loads_study
from gearhbm.errors import ConfigError
from gearhbm.results.records import contact_regime
from gearhbm.model.stiffness import contact_ratio_harmonics
from gearhbm.study.runner import run_study
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics

# One mesh, coarse: every case runs in well under a second.
BASE = """
[study]
name = "tiny cases"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.5) + """
[figures]
kinds = ["rms"]
dpi = 40
"""

CASES = BASE + """
[[cases]]
name = "k0.2"
label = "kappa = 0.2"

[[cases]]
name = "k0.3"
label = "kappa = 0.3"
model.set.kappa = 0.3

[[cases]]
name = "b0.5"
label = "b = 0.5"
model.backlash = [0.5]
ni = { sweep = "up", step = 0.25, transient_periods = 40, max_period = 2, record_periods = 2, samples_per_period = 32, harmonics = 2 }
"""


def write(tmp_path, text) -> Path:
    d = tmp_path / "study"
    d.mkdir(exist_ok=True)
    (d / "study.toml").write_text(text)
    return d


def statuses(d) -> dict:
    m = json.loads((d / "manifest.json").read_text())
    return {k: v["status"] for k, v in m["stages"].items() if k != "summary"}   # rewritten every run


# --- the case machinery ---------------------------------------------------------------------------
def test_cases_run_in_parallel_resume_and_recompute_only_what_changed(tmp_path):
    d = write(tmp_path, CASES)
    assert main(["run", str(d), "--jobs", "2", "--quiet"]) == 0
    assert statuses(d) == {"case:k0.2": "completed", "case:k0.3": "completed", "case:b0.5": "completed",
                           "figures": "completed"}
    for name in ("k0.2", "k0.3", "b0.5"):
        assert (d / "results" / f"case_{name}" / "branch.csv").is_file()
        assert json.loads((d / "results" / f"case_{name}" / "case.json").read_text())["name"] == name
    assert (d / "results" / "case_b0.5" / "sweep_up.csv").is_file()
    assert not (d / "results" / "case_k0.2" / "sweep_up.csv").exists()
    assert (d / "figures" / "rms.png").is_file()
    first = (d / "results" / "case_k0.3" / "branch.csv").read_bytes()

    # a rerun skips every case (and leaves manifest.json as it was: "completed" records results)
    before = (d / "manifest.json").read_bytes()
    assert main(["run", str(d), "--quiet"]) == 0
    assert (d / "manifest.json").read_bytes() == before
    assert set(statuses(d).values()) == {"completed"}

    # one changed case is recomputed, the others are not; the figure is redrawn
    (d / "study.toml").write_text(CASES.replace("model.set.kappa = 0.3", "model.set.kappa = 0.25"))
    m = run_study(d, progress=False, executor=SerialExecutor())
    st = {k: v["status"] for k, v in m["stages"].items() if k != "summary"}
    assert st == {"case:k0.2": "skipped", "case:k0.3": "completed", "case:b0.5": "skipped",
                  "figures": "completed"}
    assert (d / "results" / "case_k0.3" / "branch.csv").read_bytes() != first


def test_results_do_not_depend_on_the_executor(tmp_path):
    a = write(tmp_path / "a", CASES) if (tmp_path / "a").mkdir() is None else None
    b = write(tmp_path / "b", CASES) if (tmp_path / "b").mkdir() is None else None
    run_study(a, progress=False, jobs=2)
    run_study(b, progress=False, executor=SerialExecutor())
    for name in ("k0.2", "k0.3", "b0.5"):
        rel = Path("results") / f"case_{name}" / "branch.csv"
        assert (a / rel).read_bytes() == (b / rel).read_bytes()


def test_a_removed_case_loses_its_files(tmp_path):
    d = write(tmp_path, CASES)
    run_study(d, progress=False)
    text = CASES.split('[[cases]]\nname = "b0.5"')[0]
    (d / "study.toml").write_text(text)
    run_study(d, progress=False)
    assert not (d / "results" / "case_b0.5" / "branch.csv").exists()
    assert "case:b0.5" not in statuses(d)


def test_grid_expands_the_cartesian_product():
    cfg = loads_study(BASE + "[grid]\nmodel.set.kappa = [0.1, 0.2]\nmodel.backlash = [[1.0], [0.5]]\n")
    assert cfg.kind == "cases"
    assert [c.name for c in cfg.cases] == ["kappa=0.1_backlash=_1.0_", "kappa=0.1_backlash=_0.5_",
                                           "kappa=0.2_backlash=_1.0_", "kappa=0.2_backlash=_0.5_"]
    assert cfg.cases[1].label == "kappa=0.1, backlash=[0.5]"
    p = cfg.cases[3].config.params()
    assert p.mesh_stiffness[0, 0, 0] == pytest.approx(0.2) and p.backlash[0] == 0.5
    assert type(cfg).from_dict(cfg.to_dict()) == cfg
    assert len(grid_patches({"hbm": {"harmonics": [2, 3, 4]}})) == 3


def test_grid_over_preset_torque_and_damping():
    text = """[model]\npreset = "al-shyyab-kahraman-2005"\n[continuation]\nstart = 0.2\nstop = 2.6\n
[grid]\nmodel.overrides.torque = [50.0, 150.0]\nmodel.overrides.damping_ratio = [0.02]\n"""
    cfg = loads_study(text)
    f = [c.config.params().force[0] for c in cfg.cases]
    assert f[1] == pytest.approx(3 * f[0])


@pytest.mark.parametrize("patch,field", [
    ('model.set.kapa = 0.3', "cases[bad].model.set.kapa"),
    ('hbm.harmonics = 0', "cases[bad].hbm.harmonics"),
    ('figures.dpi = 10', "cases[0].figures"),
    ('ni = 3', "cases[0].ni"),
])
def test_case_errors_name_the_case_and_field(patch, field):
    with pytest.raises(ConfigError) as info:
        loads_study(BASE + f'[[cases]]\nname = "bad"\n{patch}\n')
    assert info.value.field == field


def test_case_names_must_be_unique_and_plain():
    with pytest.raises(ConfigError, match="a name no other case has"):
        loads_study(BASE + '[[cases]]\nname = "a"\n[[cases]]\nname = "a"\n')
    with pytest.raises(ConfigError) as info:
        loads_study(BASE + '[[cases]]\nname = "a/b"\n')
    assert info.value.field == "cases[0].name"
    with pytest.raises(ConfigError) as info:
        loads_study(BASE.replace('name = "tiny cases"', 'name = "x"\nkind = "cases"'))
    assert info.value.field == "cases"


# --- stiffness from the contact ratio ---------------------------------------------------------------
@pytest.mark.parametrize("eps,kappa", [(1.5, 0.42), (1.7, 0.30), (1.8, 0.20), (1.9, 0.10)])
def test_contact_ratio_gives_the_paper_fundamental(eps, kappa):
    (a1, b1), = contact_ratio_harmonics(eps)
    assert a1 == pytest.approx(kappa, abs=0.011) and b1 == 0.0


def test_contact_ratio_1_7_with_three_harmonics():
    a = [h[0] for h in contact_ratio_harmonics(1.7, 3)]
    np.testing.assert_allclose(a, [0.30, -0.18, 0.04], atol=0.005)


def test_contact_ratio_harmonics_are_the_fourier_series_of_the_wave():
    eps, r = 1.63, 0.4
    t = (np.arange(4096) + 0.5) / 4096                      # one mesh cycle
    d = eps - 1
    k = np.where(np.minimum(t, 1 - t) < d / 2, 1.0, r)      # double-pair zone centred on t = 0
    k /= k.mean()
    series = 1 + sum(a * np.cos(2 * np.pi * h * t) for h, (a, _) in
                     enumerate(contact_ratio_harmonics(eps, 40, r), 1))
    assert np.max(np.abs(series - k)[np.abs(np.minimum(t, 1 - t) - d / 2) > 0.02]) < 0.05
    assert contact_ratio_harmonics(1.7, 3, single_pair_ratio=1.0) == [[0.0, 0.0]] * 3


def test_contact_ratio_in_the_study_file():
    cfg = loads_study(BASE.replace("mesh1_stiffness = [[0.2, 0.0]]",
                                   "mesh1_stiffness = { contact_ratio = 1.7, harmonics = 3 }"))
    np.testing.assert_allclose(cfg.params().mesh_stiffness[0, :, 0], [0.3030, -0.1781, 0.0386], atol=1e-4)
    assert type(cfg).from_dict(cfg.to_dict()) == cfg
    for bad, field in (("contact_ratio = 2.3", "model.mesh1_stiffness.contact_ratio"),
                       ("contact_ratio = 1.7, harmonics = 0", "model.mesh1_stiffness.harmonics"),
                       ("contact_ratio = 1.7, single_pair_ratio = 1.5", "model.mesh1_stiffness.single_pair_ratio"),
                       ("contact = 1.7", "model.mesh1_stiffness.contact")):
        with pytest.raises(ConfigError) as info:
            loads_study(BASE.replace("mesh1_stiffness = [[0.2, 0.0]]", f"mesh1_stiffness = {{ {bad} }}"))
        assert info.value.field == field


# --- contact regimes -------------------------------------------------------------------------------------
def test_contact_regime_of_built_samples():
    tau = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    b = np.array([1.0])
    assert contact_regime(1.5 + 0.3 * np.cos(tau), b)[0] == 0          # always in contact
    assert contact_regime(1.2 + 0.5 * np.cos(tau), b)[0] == 1          # leaves the flank, no back side
    assert contact_regime(1.2 + 2.5 * np.cos(tau), b)[0] == 2          # reaches the back side (p < -b)
    assert contact_regime(-1.2 - 2.5 * np.cos(tau), b)[0] == 2         # loaded the other way round


def test_contact_regime_of_hb_solutions_built_to_have_each_regime():
    from gearhbm import load_parameter_set
    from gearhbm.numerics.hbm import HarmonicBalance
    from gearhbm.model.equations import GearTrainModel
    hb = HarmonicBalance(GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005")), harmonics=3,
                         time_points=128)
    P = hb.model.P(1.0)
    x = np.zeros(hb.n).reshape(2, -1)
    x[:, 0] = 1.5                                  # mean deflection beyond the backlash b = 1
    for a1, regime in ((0.3, 0), (0.8, 1), (2.8, 2)):
        x[:, 1] = a1
        assert hb.contact(x.ravel(), P).tolist() == [regime, regime]
    x[1, 1] = 0.3                                  # each mesh has its own regime
    assert hb.contact(x.ravel(), P).tolist() == [2, 0]


# --- period detection and bifurcation sweeps -------------------------------------------------------------
def test_period_of_signals_of_known_period():
    rng = np.random.default_rng(1)
    for m in (1, 2, 3, 5, 6, 12):
        cycle = rng.normal(size=(m, 2))
        assert detect_period(np.tile(cycle, (64 // m + 1, 1))[:64], 24, 1e-9) == m
    x = [0.3]
    for _ in range(2000):                          # logistic map r = 3.2: period 2
        x.append(3.2 * x[-1] * (1 - x[-1]))
    assert detect_period(np.array(x[-64:]), 24, 1e-6) == 2


def test_chaotic_signal_has_no_period():
    x = [0.3]
    for _ in range(1000):                          # logistic map r = 4: chaotic
        x.append(4.0 * x[-1] * (1 - x[-1]))
    assert detect_period(np.array(x[-64:]), 24, 1e-5) == 0


def test_state_from_coefficients():
    w0 = 0.7
    c = np.array([[0.5, 0.2, -0.1, 0.05, 0.3]])     # a0, a1, b1, a2, b2
    t = 1e-6
    p = lambda t: c[0, 0] + sum(c[0, 2 * k - 1] * np.cos(k * w0 * t) + c[0, 2 * k] * np.sin(k * w0 * t)
                                for k in (1, 2))
    y = state_from_coefficients(c, w0)
    assert y[0] == pytest.approx(p(0.0))
    assert y[1] == pytest.approx((p(t) - p(-t)) / (2 * t), rel=1e-6)


def test_poincare_sweep_finds_period_1_then_a_known_nonperiodic_case():
    """Single pair, paper-like: period 1 in the linear regime; the paper model at Lambda = 1.9
    (between the period-doubling points of Fig. 2) is not period-1."""
    from gearhbm import load_parameter_set
    from gearhbm.model.equations import GearTrainModel
    model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"))
    res = poincare_sweep(model, [0.3, 1.9], transient_periods=300, points=32, max_period=16)
    assert res["period"][0] == 1
    assert res["period"][1] != 1
    assert res["poincare"].shape == (2, 32, 4)


def test_bifurcation_study_runs_in_chunks(tmp_path):
    text = BASE + """
[bifurcation]
start = 0.8
stop = 1.0
step = 0.05
chunks = 2
transient_periods = 30
points = 8
max_period = 4
panels = [[0.8, 0.9], [0.9, 1.0]]
"""
    d = write(tmp_path, text)
    assert main(["run", str(d), "--jobs", "2", "--quiet"]) == 0
    assert statuses(d) == {"hbm": "completed", "chunk:1": "completed", "chunk:2": "completed",
                           "merge": "completed", "figures": "completed"}
    from gearhbm.io import read_csv
    per = read_csv(d / "results" / "bifurcation.csv")
    pts = read_csv(d / "results" / "poincare.csv")
    np.testing.assert_allclose(per["Lambda"], [0.8, 0.85, 0.9, 0.95, 1.0])
    assert len(pts["Lambda"]) == 5 * 8 and set(pts) >= {"Lambda", "k", "p1", "v1"}
    assert (d / "figures" / "bifurcation.png").is_file()
    before = (d / "manifest.json").read_bytes()
    assert main(["run", str(d), "--quiet"]) == 0
    assert (d / "manifest.json").read_bytes() == before       # every stage skipped: the manifest is left alone


def test_upper_state_takes_the_largest_solution():
    class B:
        param = np.array([0.5, 1.0, 0.8, 0.5])
        period_multiple = 1
        def coefficients(self):
            c = np.zeros((4, 1, 3))
            c[:, 0, 1] = [0.1, 0.2, 0.5, 0.9]
            return c
    y = upper_state(B(), 0.6)
    assert y[0] == pytest.approx(0.5 + (0.6 - 0.8) / (0.5 - 0.8) * 0.4)
    assert upper_state(B(), 1.2) is None


# --- general mesh ratio: HBM branch against NI at stable, nonlinear period-1 points ---------------------
@pytest.mark.parametrize("ratio,R", [("2", 6), ("3/2", 9)])
def test_mesh_ratio_branch_matches_ni_where_teeth_separate(ratio, R):
    from gearhbm import load_parameter_set
    from gearhbm.numerics.continuation import ContinuationOptions, continuation
    from gearhbm.numerics.floquet import FloquetOptions
    from gearhbm.numerics.hbm import HarmonicBalance
    from gearhbm.numerics.integrate import IntegrationOptions, steady_state
    from gearhbm.model.equations import GearTrainModel
    from gearhbm.model.params import as_fraction
    paper = load_parameter_set("al-shyyab-kahraman-2005")
    model = GearTrainModel(paper.replace(mesh_ratio=as_fraction("n", ratio)))
    hb = HarmonicBalance(model, harmonics=R, time_points=512)
    br = continuation(hb, "Lambda", 0.5, 0.62, options=ContinuationOptions(ds=0.02, ds_max=0.04),
                      stability=FloquetOptions())
    rms = br.rms(R)
    idx = [i for i in range(len(br)) if br.stable[i] == 1 and np.any(br.contact[i] > 0)]
    assert len(idx) >= 2
    q = model.shape.ratio_den
    for i in (idx[0], idx[-1]):
        y0 = state_from_coefficients(br.coefficients()[i], br.param[i] / q)
        ni = steady_state(model, float(br.param[i]), y0=y0,
                          options=IntegrationOptions(transient_periods=100, rms_harmonics=R, harmonics=R))
        assert ni["period"] == 1
        np.testing.assert_allclose(rms[i], ni["rms"], rtol=0, atol=1e-3)
        np.testing.assert_allclose(br.mean()[i], ni["mean"], rtol=0, atol=1e-3)


def test_new_keys_are_documented():
    from gearhbm.study import config as c
    doc = (Path(__file__).resolve().parents[1] / "docs" / "study_file.md").read_text()
    keys = c.BifurcationSection.KEYS + c.STIFFNESS_TABLE_KEYS + ("set", "kind", "name", "label", "--jobs")
    assert not [k for k in keys if f"`{k}`" not in doc and k != "--jobs"]
    assert "--jobs" in doc


def test_verify_reruns_every_case_and_names_the_file_that_changed(tmp_path):
    from gearhbm.study.verify import verify_study
    from gearhbm.io import read_csv
    d = write(tmp_path, CASES)
    run_study(d, progress=False, executor=SerialExecutor())
    report = verify_study(d, jobs=2)
    assert report["ok"], report
    assert {"case_k0.2/branch.csv", "case_b0.5/sweep_up.csv", "case_b0.5/special_points.csv"} <= set(report["files"])
    f = d / "results" / "case_k0.3" / "branch.csv"
    cols = read_csv(f)
    text = f.read_text()
    old = repr(float(f"{cols['p1_rms'][3]:.12g}"))
    assert old in text
    f.write_text(text.replace(old, repr(float(old) * 1.001), 1))
    report = verify_study(d)
    assert not report["ok"]
    assert not report["files"]["case_k0.3/branch.csv"]["ok"] and report["files"]["case_k0.2/branch.csv"]["ok"]
