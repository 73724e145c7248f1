"""Design optimization: gradients vs finite differences, a known optimum, and a verification
that catches an NLP optimum on a branch a run-up never meets."""
from __future__ import annotations

import numpy as np
import pytest

from gearhbm.numerics.continuation import ContinuationOptions
from gearhbm.design.space import DesignSpace, DesignVariable, stiffness_harmonics
from gearhbm.model.stiffness import contact_ratio_harmonics
from gearhbm.errors import ConfigError
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.model.equations import GearTrainModel
from gearhbm.design.optimize import DesignProblem, NlpOptions, Objective, WarmStart, verify_design
from gearhbm.model.params import ModelParams

F = 0.05                     # force harmonic amplitude of the linear 1-DOF case
FAST_FLOQUET = FloquetOptions(steps=64, jit=False)


def linear_problem(c0=0.1, lo=0.05, hi=0.2, **nlp):
    """p'' + c p' + g(p) = 5 + F cos(Lambda t): teeth never separate, so it is linear."""
    p = ModelParams(stiffness=[[1.0]], damping=[[c0]], force=[5.0], backlash=[1.0],
                    force_harmonics=[[[F, 0.0]]])
    model = GearTrainModel(p)
    hb = HarmonicBalance(model, harmonics=1, time_points=16)
    space = DesignSpace(model.layout, model.P(1.0), [DesignVariable("C11", lo, hi, c0)])
    opts = NlpOptions(grid_points=5, **nlp)
    return DesignProblem(hb, space, Objective(band=(0.8, 1.2), response="p1_rms"), opts,
                         continuation_range=(0.7, 1.3),
                         continuation_options=ContinuationOptions(ds=0.02, ds_max=0.02),
                         stability=FAST_FLOQUET)


def impact_problem(smoothing=0.05, variables=None, band=(0.6, 1.2)):
    """One mesh with backlash and parametric stiffness: a softening jump (0.66 < Lambda < 0.9)."""
    p = ModelParams(stiffness=[[1.0]], damping=[[0.05]], force=[0.1], backlash=[1.0],
                    mesh_stiffness=[[[0.2, 0.0]]])
    model = GearTrainModel(p, smoothing=smoothing)
    hb = HarmonicBalance(model, harmonics=2, time_points=128)
    space = DesignSpace(model.layout, model.P(1.0), variables or [DesignVariable("kappa", 0.1, 0.3, 0.2),
                                                                  DesignVariable("C11", 0.04, 0.1, 0.05)])
    return DesignProblem(hb, space, Objective(band=band, response="p1_rms"), NlpOptions(grid_points=2, track_peaks=False),
                         continuation_range=(0.55, 1.3),
                         continuation_options=ContinuationOptions(ds=0.05, ds_max=0.1), stability=FAST_FLOQUET)


def linear_peak(c):
    return F / (c * np.sqrt(1 - c**2 / 4))


# --- the rectangular-wave stiffness --------------------------------------------------------------
def rectangular_wave(e, K):
    return [a for a, _ in contact_ratio_harmonics(e, K)]


def test_rectangular_wave_gives_the_paper_amplitudes():
    # Fig. 8: contact ratios 1.5, 1.7, 1.8, 1.9 -> kappa 0.42, 0.3, 0.2, 0.1; Fig. 11: 1.7 -> -0.18, 0.04.
    got = [rectangular_wave(e, 1)[0] for e in (1.5, 1.7, 1.8, 1.9)]
    assert np.allclose(got, [0.42, 0.30, 0.20, 0.10], atol=0.01)
    assert np.allclose(rectangular_wave(1.7, 3)[1:], [-0.18, 0.04], atol=0.005)
    assert stiffness_harmonics(1.7, 2).shape == (2, 2)
    with pytest.raises(ConfigError, match="contact ratio"):
        stiffness_harmonics(2.1, 1)


def test_design_space_maps_contact_ratio_and_aliases():
    p = ModelParams(stiffness=[[1.0, 0.3], [0.6, 3.4]], damping=[[0.05, 0.0], [0.0, 0.18]], force=[0.05, 0.19],
                    backlash=[1.0, 1.0], mesh_stiffness=[[[0.3, 0.0], [0, 0]], [[0.3, 0.0], [0, 0]]])
    model = GearTrainModel(p)
    lay = model.layout
    space = DesignSpace(lay, model.P(1.0), [DesignVariable("contact_ratio2", 1.4, 1.9, 1.7),
                                            DesignVariable("Gamma", 0, 6.3, 0), DesignVariable("b", 0.5, 2, 1)])
    P = space.P(np.array([1.8, 0.5, 1.5]), 0.9)
    assert P[lay.index["Lambda"]] == 0.9 and P[lay.index["phase"]] == 0.5
    assert P[lay.index["b1"]] == P[lay.index["b2"]] == 1.5
    assert np.isclose(P[lay.index["k2_c1"]], rectangular_wave(1.8, 1)[0])
    assert np.isclose(P[lay.index["k2_c2"]], rectangular_wave(1.8, 2)[1])
    assert P[lay.index["k1_c1"]] == 0.3                       # mesh 1 untouched
    with pytest.raises(ConfigError, match="design.nope"):
        DesignSpace(lay, model.P(1.0), [DesignVariable("nope", 0, 1, 0)])


# --- gradients -----------------------------------------------------------------------------------
def test_point_gradient_matches_finite_differences():
    prob = impact_problem()
    d = np.array([0.2, 0.05])
    lam = 1.0
    x = prob.solve_point(d, lam, None)
    y, g = prob.grad_point(x, d, lam)
    g = np.asarray(g).ravel()
    h = 1e-6
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        yp = prob.response(prob.solve_point(d + e, lam, x))[0][0]
        ym = prob.response(prob.solve_point(d - e, lam, x))[0][0]
        assert np.isclose(g[i], (yp - ym) / (2 * h), rtol=1e-4, atol=1e-7)


def test_peak_value_and_gradient_match_analytic_and_finite_differences():
    prob = linear_problem()
    d = np.array([0.1])
    x0 = prob.solve_point(d, 1.0, None)
    x, lam, mu = prob.solve_peak(d, 0, x0, 1.0)
    assert np.isclose(lam, np.sqrt(1 - 0.1**2 / 2), atol=1e-8)      # the peak of |H|
    assert np.isclose(prob.response(x)[0][0], linear_peak(0.1), rtol=1e-9)
    g = prob.peak_gradient(d, x, lam, mu)
    h = 1e-6
    vals = []
    for s in (1, -1):
        xs, ls, _ = prob.solve_peak(d + s * h, 0, x, lam)
        vals.append(prob.response(xs)[0][0])
    assert np.isclose(g[0], (vals[0] - vals[1]) / (2 * h), rtol=1e-5)
    assert np.isclose(g[0], (linear_peak(0.1 + h) - linear_peak(0.1 - h)) / (2 * h), rtol=1e-5)


# --- a known optimum -----------------------------------------------------------------------------
def test_optimizer_finds_the_damping_bound_and_the_exact_peak():
    prob = linear_problem()
    ws = prob.warm_start(np.array([0.1]))
    assert len(ws.peaks) == 1
    res = prob.optimize_from(ws)
    assert res.success
    assert np.isclose(res.d[0], 0.2, atol=1e-6)
    assert np.isclose(res.objective, linear_peak(0.2), rtol=1e-6)
    ver = verify_design(prob, res.d)
    # The continuation's points bracket the peak; the grid alone would miss it.
    assert ver.objective <= linear_peak(0.2) + 1e-9
    assert ver.objective > linear_peak(0.2) * (1 - 1e-3)


# --- verification catches an unreachable branch --------------------------------------------------
def test_verification_catches_an_nlp_optimum_on_the_lower_branch():
    prob = impact_problem(variables=[DesignVariable("C11", 0.049, 0.051, 0.05)], band=(0.78, 0.82))
    d = np.array([0.05])
    grid = prob.grid()
    # Start the NLP deliberately on the lower (no-impact) branch of the jump region.
    X = np.array([prob.solve_point(d, lam, None) for lam in grid])
    ws = WarmStart(d=d, Lambdas=grid, X=X, peaks=[])
    res = prob.solve_nlp(ws)
    assert res.success
    ver = verify_design(prob, res.d)
    # A run-up (and the stable upper branch) meets far more than the NLP claims.
    assert ver.objective > 2 * res.objective
    assert ver.hbm_stable == ver.objective


def test_objective_errors_name_the_field():
    with pytest.raises(ConfigError, match="objective.band"):
        Objective(band=(1.2, 0.8))
    with pytest.raises(ConfigError, match="objective.limits.p3_rms"):
        Objective(band=(0.5, 1.0), limits={"p3_rms": 1.0})
    with pytest.raises(ConfigError, match="nlp.hessian"):
        NlpOptions(hessian="bfgs")


# --- optimization study folders ------------------------------------------------------------------
TINY_OPT = """
[study]
name = "tiny_opt"

[model]
stiffness = [[1.0]]
damping = [[0.1]]
force = [5.0]
backlash = [1.0]
force1_harmonics = [[0.05, 0.0]]

[hbm]
harmonics = 1
time_points = 16

[continuation]
start = 0.7
stop = 1.3
ds = 0.02
ds_max = 0.02

[stability]
steps = 64
jit = false

[ni]
sweep = "up"
step = 0.1
transient_periods = 60
max_period = 2
record_periods = 2
samples_per_period = 32
harmonics = 2

[design]
variables = [{ name = "C11", lower = 0.05, upper = 0.2 }]

[objective]
band = [0.8, 1.2]
response = "p1_rms"

[nlp]
grid_points = 5
smoothing = 0.0
"""


def test_optimization_study_runs_records_and_resumes(tmp_path):
    from gearhbm.io import read_csv
    from gearhbm.study.optimization import run_optimization
    (tmp_path / "study.toml").write_text(TINY_OPT)
    m = run_optimization(tmp_path, progress=False)
    tried = read_csv(tmp_path / "results/designs_tried.csv")
    assert tried["nlp_status"][0] == "Solve_Succeeded"
    assert np.isclose(tried["C11"][0], 0.2, atol=1e-6)
    assert np.isclose(m["summary"]["optimum"]["verified_objective"], linear_peak(0.2), rtol=2e-3)
    assert m["summary"]["improvement"] > 0.4
    assert (tmp_path / "figures/before_after.png").is_file()
    m2 = run_optimization(tmp_path, progress=False)         # the start is recorded: skipped
    again = read_csv(tmp_path / "results/designs_tried.csv")
    assert "wall_time_s" not in again and again["nlp_iterations"][0] == tried["nlp_iterations"][0]
    assert np.isclose(m2["summary"]["optimum"]["C11"], m["summary"]["optimum"]["C11"], rtol=1e-10)


@pytest.mark.parametrize("edit, field", [
    ('band = [0.8, 1.2]', 'band = [0.8]'),
    ('name = "C11", lower = 0.05', 'name = "C99", lower = 0.05'),
    ('grid_points = 5', 'grid_points = 1'),
])
def test_optimization_study_errors_name_the_field(tmp_path, edit, field):
    from gearhbm.study.optimization import run_optimization
    (tmp_path / "study.toml").write_text(TINY_OPT.replace(edit, field))
    with pytest.raises(ConfigError) as err:
        run_optimization(tmp_path, progress=False)
    assert err.value.field.split(".")[0] in ("objective", "design", "nlp")
    assert not (tmp_path / "results").exists()


def test_repository_optimization_studies_validate():
    from pathlib import Path
    from gearhbm.study.optimization_schema import is_optimization_study, load_optimization
    root = Path(__file__).resolve().parents[1] / "studies"
    dirs = [p.parent for p in sorted(root.glob("*/study.toml")) if is_optimization_study(p.parent)]
    assert {d.name for d in dirs} >= {"opt_mesh_phase", "opt_contact_ratio"}
    for d in dirs:
        st = load_optimization(d)
        assert st.objective.band == (0.5, 1.7)


# --- the "peaks" formulation -----------------------------------------------------------------------
def test_peak_system_solution_is_a_local_max_along_the_branch():
    # The resonance peak of the softening jump: the curve's maximum sits near the fold.
    prob = impact_problem(smoothing=0.05)
    prob.nlp_options = NlpOptions(formulation="peaks")
    d = np.array([0.2, 0.05])
    br = prob.continuation_at(d)
    i = prob.branch_peaks(br, 0)[0]
    x, lam, mu = prob.solve_peak(d, 0, np.asarray(br.x[i]), float(br.param[i]))
    assert np.max(np.abs(prob.hb.residual(x, prob.P(d, lam)))) < 1e-9
    yp = prob.response(x)[0][0]
    y = np.array([prob.response(xb)[0][0] for xb in br.x[max(i - 5, 0): i + 6]])
    assert yp >= y.max() - 1e-12 and yp - y.max() < 1e-2 * yp   # the sampled maximum, refined


def test_peaks_formulation_finds_the_known_optimum_with_peaks_only():
    prob = linear_problem(formulation="peaks", trust_radius=0.5)
    ws = prob.warm_start(np.array([0.1]))
    assert len(ws.peaks) == 1 and len(ws.Lambdas) == 2 and ws.bias == [0.0]   # band ends only
    res = prob.optimize_from(ws)
    assert res.success and res.stats["points"] == 3
    assert np.isclose(res.d[0], 0.2, atol=1e-6)
    assert np.isclose(res.objective, linear_peak(0.2), rtol=1e-6)


def test_peak_bias_is_the_stable_max_near_an_unstable_peak():
    prob = impact_problem(smoothing=0.05, band=(0.6, 1.2))
    prob.nlp_options = NlpOptions(formulation="peaks", peak_window=0.1, warm_ds_max=0.05)
    d = np.array([0.2, 0.05])
    ws = prob.warm_start(d)
    assert ws.peaks and len(ws.bias) == len(ws.peaks)
    br = ws.branch
    lam, st = np.asarray(br.param), np.asarray(br.stable, bool)
    y = np.array([prob.response(x)[0][0] for x in br.x])
    for (row, x, lp, mu, _), b in zip(ws.peaks, ws.bias):
        assert b <= 0
        m = st & (np.abs(lam - lp) <= 0.1)
        assert b == 0 or (m.any() and np.isclose(prob.response(x)[0][0] + b, y[m].max()))
    assert any(b < 0 for b in ws.bias)        # the jump's peak lies past the stable end
