"""Pseudo-arclength continuation (gearhbm.continuation): folds, other parameters, limits, Fig. 2."""
import numpy as np
import pytest

import gearhbm
from gearhbm import ConfigError, ContinuationError, ModelParams
from gearhbm.errors import ArgumentError
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.model.equations import GearTrainModel

NAME = "al-shyyab-kahraman-2005"


def single_pair(**kw):
    """p'' + 0.1 p' + kappa(t) g(p) = 0.1 + forcing, b = 1: a gear pair with backlash (softening)."""
    return ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0], **kw)


CASES = {
    "forced": (dict(force_harmonics=[[[0.05, 0.0]]]), 0.3, 1.2),
    "parametric": (dict(mesh_stiffness=[[[0.2, 0.0]]]), 0.3, 1.3),
}


def folds(branch):
    return [s for s in branch.special_points if s.kind == "fold"]


def check_points_are_solutions(hb, branch, base_P=None, tol=1e-9):
    layout = hb.model.layout
    for lam, x in zip(branch.param, branch.x):
        if base_P is None:
            P = hb.model.P(lam)
        else:
            b, d = layout.path(branch.parameter, base_P)
            P = b + lam * d
        assert np.max(np.abs(hb.residual(x, P))) < tol


@pytest.mark.parametrize("case", sorted(CASES))
def test_two_folds_located_at_the_extrema_of_a_fine_branch(case):
    kw, start, stop = CASES[case]
    hb = HarmonicBalance(GearTrainModel(single_pair(**kw), smoothing=1e-2), harmonics=5, time_points=256)
    coarse = continuation(hb, "Lambda", start, stop, options=ContinuationOptions(ds=0.01, ds_max=0.05))
    fine = continuation(hb, "Lambda", start, stop, options=ContinuationOptions(ds=0.002, ds_max=0.002))
    for br in (coarse, fine):
        assert br.status == "completed"
        assert br.param[0] == start and br.param[-1] == pytest.approx(stop, abs=1e-12)
        f = folds(br)
        assert len(f) == 2 and all(s.located for s in f)
        assert [s.kind for s in br.special_points] == ["fold", "fold"]
        d = np.diff(br.param)
        assert np.any(d < 0) and np.any(d > 0)              # the branch turns back and forward again
        # softening: the upper fold comes first, then the branch turns back below it
        assert f[1].param < f[0].param
        assert start < f[1].param and f[0].param < stop
    check_points_are_solutions(hb, coarse)
    # the fold locations do not depend on the step (they are located, not just bracketed) ...
    np.testing.assert_allclose([s.param for s in folds(coarse)], [s.param for s in folds(fine)], atol=1e-6)
    # ... and agree with the turning points of the finely stepped branch
    lam = fine.param
    d = np.diff(lam)
    turns = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1       # local extrema of Lambda
    assert len(turns) == 2
    turn_up, turn_down = lam[turns[0]], lam[turns[1]]
    assert turn_up == np.max(lam[: turns[1]]) and turn_down == np.min(lam[turns[0]:])
    assert folds(fine)[0].param == pytest.approx(turn_up, abs=1e-4)
    assert folds(fine)[1].param == pytest.approx(turn_down, abs=1e-4)
    assert folds(fine)[0].param >= turn_up - 1e-9 and folds(fine)[1].param <= turn_down + 1e-9
    # at a fold the HB Jacobian d r / d x is singular (the branch is vertical in Lambda)
    for s in folds(coarse):
        sv = np.linalg.svd(hb.jacobian(s.x, hb.model.P(s.param))[1], compute_uv=False)
        sv_reg = np.linalg.svd(hb.jacobian(coarse.x[1], hb.model.P(coarse.param[1]))[1], compute_uv=False)
        assert sv[-1] / sv[0] < 1e-2 * sv_reg[-1] / sv_reg[0]


def test_downward_continuation_finds_the_same_folds():
    kw, start, stop = CASES["forced"]
    hb = HarmonicBalance(GearTrainModel(single_pair(**kw), smoothing=1e-2), harmonics=5, time_points=256)
    up = continuation(hb, "Lambda", start, stop)
    down = continuation(hb, "Lambda", stop, start)
    assert down.status == "completed" and down.param[-1] == pytest.approx(start)
    np.testing.assert_allclose(sorted(s.param for s in folds(down)), sorted(s.param for s in folds(up)),
                               atol=1e-6)


def test_continuation_in_damping_scale_matches_direct_solve():
    kw, _, _ = CASES["forced"]
    params = single_pair(**kw)
    hb = HarmonicBalance(GearTrainModel(params), harmonics=5, time_points=256)
    br = continuation(hb, "damping_scale", 1.0, 3.0, Lambda=1.0)
    assert br.status == "completed" and br.param[-1] == pytest.approx(3.0)
    assert np.all(br.contact[:, 0] >= 1)           # a nonlinear (separating) branch
    check_points_are_solutions(hb, br, base_P=hb.model.P(1.0))
    k = len(br.param) // 2
    scale = br.param[k]
    assert 1.2 < scale < 2.8
    direct = HarmonicBalance(GearTrainModel(params.replace(damping=[[0.1 * scale]])), 5, 256).solve(1.0)
    np.testing.assert_allclose(direct.x, br.x[k], rtol=0, atol=1e-8)
    # more damping, less vibration
    amp = np.array([np.hypot(x[1], x[2]) for x in br.x])
    assert amp[-1] < amp[0]


def test_continuation_in_kappa_matches_direct_solve():
    kw, _, _ = CASES["parametric"]
    params = single_pair(**kw)
    hb = HarmonicBalance(GearTrainModel(params), harmonics=5, time_points=256)
    br = continuation(hb, "kappa", 0.2, 0.05, Lambda=1.0)
    assert br.status == "completed" and br.param[-1] == pytest.approx(0.05)
    check_points_are_solutions(hb, br, base_P=hb.model.P(1.0))
    for k in (len(br.param) // 3, 2 * len(br.param) // 3):
        kappa = br.param[k]
        direct = HarmonicBalance(GearTrainModel(params.replace(mesh_stiffness=np.array([[[kappa, 0.0]]]))),
                                 5, 256).solve(1.0)
        np.testing.assert_allclose(direct.x, br.x[k], rtol=0, atol=1e-8)
    # kappa = 0.2 separates the teeth at Lambda = 1, kappa = 0.05 keeps them in contact
    assert br.contact[0, 0] >= 1 and br.contact[-1, 0] == 0


@pytest.mark.parametrize("corrector", ["rootfinder", "ipopt"])
def test_casadi_correctors_give_the_same_branch(corrector):
    kw, start, stop = CASES["forced"]
    hb = HarmonicBalance(GearTrainModel(single_pair(**kw), smoothing=1e-2), harmonics=5, time_points=256)
    ref = continuation(hb, "Lambda", start, stop)
    br = continuation(hb, "Lambda", start, stop, options=ContinuationOptions(corrector=corrector))
    assert br.status == "completed"
    np.testing.assert_allclose([s.param for s in folds(br)], [s.param for s in folds(ref)], atol=1e-6)
    check_points_are_solutions(hb, br)


@pytest.mark.parametrize("kw,field", [
    (dict(ds_max=-1.0), "ds_max"),
    (dict(ds_min=0.0), "ds_min"),
    (dict(ds=0.1, ds_max=0.05), "ds"),
    (dict(ds=1e-8), "ds"),
    (dict(ds_max=float("nan")), "ds_max"),
    (dict(tol=0.0), "tol"),
    (dict(tol=1e-2), "tol"),
    (dict(max_angle=120.0), "max_angle"),
    (dict(max_steps=0), "max_steps"),
    (dict(max_steps=10.5), "max_steps"),
    (dict(max_newton=True), "max_newton"),
    (dict(corrector="secant"), "corrector"),
    (dict(locate_tol=-1.0), "locate_tol"),
])
def test_options_validation_names_the_field(kw, field):
    with pytest.raises(ArgumentError) as ei:
        ContinuationOptions(**kw)
    assert ei.value.field == field                 # the argument itself, no study section
    assert str(ei.value).startswith(f"{field} = ") and not isinstance(ei.value, ConfigError)


def test_argument_errors():
    hb = HarmonicBalance(GearTrainModel(single_pair(**CASES["forced"][0])), 3, 64)
    with pytest.raises(ArgumentError) as ei:
        continuation(hb, "Lambda", 0.5, 0.5)
    assert ei.value.field == "stop"
    with pytest.raises(ArgumentError) as ei:
        continuation(hb, "Lambda", -0.5, 1.0)
    assert ei.value.field == "start"
    with pytest.raises(ArgumentError) as ei:
        continuation(hb, "f1", 0.1, 0.2)                    # no fixed Lambda given
    assert ei.value.field == "Lambda"
    with pytest.raises(ArgumentError) as ei:
        continuation(hb, "Lamda", 0.5, 1.0, Lambda=1.0)
    assert ei.value.field == "parameter" and "Lambda" in str(ei.value)


def test_branch_that_cannot_start_raises():
    hb = HarmonicBalance(GearTrainModel(single_pair(**CASES["forced"][0])), 3, 64)
    with pytest.raises(ContinuationError):
        continuation(hb, "Lambda", 0.3, 1.2, x0=np.full(hb.n, np.nan))


def test_max_steps_keeps_the_points():
    hb = HarmonicBalance(GearTrainModel(single_pair(**CASES["forced"][0])), 3, 64)
    br = continuation(hb, "Lambda", 0.3, 1.2, options=ContinuationOptions(max_steps=5))
    assert br.status == "max_steps"
    assert "max_steps" in br.message
    assert len(br.param) == 6 and br.x.shape == (6, hb.n)
    assert np.all(np.diff(br.param) > 0) and br.param[-1] < 1.2
    check_points_are_solutions(hb, br)


# --- the paper's Fig. 2 ------------------------------------------------------------------------
def paper_folds(R, Q, stop=2.6):
    hb = HarmonicBalance(GearTrainModel(gearhbm.load_parameter_set(NAME)), harmonics=R, time_points=Q)
    br = continuation(hb, "Lambda", 0.2, stop, options=ContinuationOptions(ds=0.01, ds_max=0.05))
    assert br.status == "completed"
    return br, [s.param for s in folds(br)]


def test_paper_fig2_jump_frequencies():
    br, f = paper_folds(3, 512)
    assert len(f) == 4
    # the paper (section 4.1): jumps at 0.836 and 0.57 (mode 1), 1.53 and 1.24 (mode 2)
    np.testing.assert_allclose(f, [0.836, 0.567, 1.534, 1.242], atol=5e-3)
    assert all(s.located for s in folds(br))


def test_paper_fig2_converged_R_moves_the_lower_mode1_fold():
    br, f = paper_folds(9, 1024, stop=1.0)
    assert len(f) == 2
    assert f[1] == pytest.approx(0.560, abs=3e-3)
    assert f[0] == pytest.approx(0.836, abs=3e-3)


# --- the fused corrector step ------------------------------------------------------------------
@pytest.mark.parametrize("parameter", ["Lambda", "kappa"])
def test_fused_step_is_the_bordered_newton_step(parameter):
    """One CasADi call gives r, J_y, the Newton step and the tangent of [J_y; t] (checked against
    the separate Jacobian and NumPy's solver), for Lambda (closed-form d r / d Lambda) and for
    another parameter (forward AD)."""
    from gearhbm.numerics.correctors import BorderedSystem
    model = GearTrainModel(gearhbm.load_parameter_set(NAME))
    hb = HarmonicBalance(model, harmonics=3, time_points=64)
    sol = hb.solve(1.3)
    base, d = model.layout.path(parameter, model.P(1.3))
    prob = BorderedSystem(hb, base, d)
    lam = 1.3 if parameter == "Lambda" else 0.3
    rng = np.random.default_rng(1)
    y = np.concatenate([sol.x, [lam]]) + 1e-3 * rng.standard_normal(hb.n + 1)
    t = rng.standard_normal(hb.n + 1)
    t /= np.linalg.norm(t)
    y_pred = y + 1e-3 * t
    nr, arc, dy, z, J = prob.step(y, t, y_pred)
    r, J_ref = prob.eval(y)
    np.testing.assert_allclose(J, J_ref, rtol=1e-12, atol=1e-12)
    assert nr == pytest.approx(np.max(np.abs(r)), rel=1e-14)
    assert arc == pytest.approx(t @ (y - y_pred), rel=1e-12)
    Ja = np.vstack([J_ref, t[None, :]])
    np.testing.assert_allclose(dy, np.linalg.solve(Ja, -np.concatenate([r, [arc]])), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(J_ref @ z, 0, atol=1e-10)
    assert t @ z == pytest.approx(1.0, abs=1e-10)


def test_locate_false_brackets_without_refining():
    hb = HarmonicBalance(GearTrainModel(single_pair(force_harmonics=[[[0.05, 0.0]]]), smoothing=1e-2),
                         harmonics=5, time_points=256)
    on = continuation(hb, "Lambda", 0.3, 1.2, options=ContinuationOptions())
    off = continuation(hb, "Lambda", 0.3, 1.2, options=ContinuationOptions(locate=False))
    np.testing.assert_array_equal(on.param, off.param)   # the branch itself does not change
    assert [s.kind for s in off.special_points] == [s.kind for s in on.special_points] == ["fold", "fold"]
    assert all(s.located for s in on.special_points) and not any(s.located for s in off.special_points)
    for a, b in zip(on.special_points, off.special_points):
        assert b.index == a.index and b.param == on.param[a.index]   # the bracket's first point


def test_jump_down_fold_staircase_narrows_with_Q():
    """The sampled dead zone's Jacobian jumps when a sample crosses the clearance, so with fine
    steps the lower mode-1 fold is a cluster of short folds; the cluster must shrink as Q grows
    (convergence in Q of the jump-down frequency), while the jump-up fold stays single."""
    fine = ContinuationOptions(ds=5e-4, ds_max=5e-4)
    width, centre = {}, {}
    for Q in (512, 2048):
        hb = HarmonicBalance(GearTrainModel(gearhbm.load_parameter_set(NAME)), harmonics=3, time_points=Q)
        f = np.array([s.param for s in folds(continuation(hb, "Lambda", 0.5, 0.9, options=fine))])
        up, down = f[f > 0.7], f[f < 0.7]
        assert len(up) == 1 and up[0] == pytest.approx(0.8355, abs=2e-4)
        assert len(down) >= 1 and np.all(np.abs(down - 0.5665) < 2e-3)
        width[Q], centre[Q] = np.ptp(down), down.mean()
    assert width[2048] < 0.2 * width[512]
    assert abs(centre[2048] - centre[512]) < width[512]


def test_ctrl_c_keeps_the_points_with_their_stability():
    """Stability is computed after tracing: an interrupted branch still gets the multipliers of
    every point it has, and its stability changes bracketed (not refined)."""
    from gearhbm.numerics.continuation import ContinuationInterrupted
    from gearhbm.numerics.floquet import FloquetOptions
    hb = HarmonicBalance(GearTrainModel(gearhbm.load_parameter_set(NAME)), harmonics=3, time_points=128)
    full = continuation(hb, "Lambda", 1.0, 2.2, stability=FloquetOptions())
    calls = {"n": 0}

    def progress(lam, n):
        calls["n"] += 1
        if lam > 1.9:
            raise KeyboardInterrupt
    with pytest.raises(ContinuationInterrupted) as info:
        continuation(hb, "Lambda", 1.0, 2.2, stability=FloquetOptions(), progress=progress)
    br = info.value.branch
    assert br.status == "interrupted" and 1.9 < br.param[-1] < 2.0
    n = len(br.param)
    assert br.multipliers.shape == (n, 4) and br.stable.shape == (n,)
    np.testing.assert_array_equal(br.multipliers, full.multipliers[:n])     # same points, same bits
    pd = [s for s in br.special_points if s.kind == "period_doubling"]
    assert len(pd) == 1 and not pd[0].located                               # 1.736, bracketed only
    assert abs(pd[0].param - 1.736) < 0.05


def test_ctrl_c_in_the_stability_pass_keeps_every_traced_point(monkeypatch):
    """A stop (Ctrl-C, SIGTERM, a time limit) after the last step, while the batched Floquet pass
    runs, still returns the whole traced branch (without multipliers), not nothing."""
    from gearhbm.numerics.continuation import ContinuationInterrupted
    from gearhbm.numerics.floquet import Floquet, FloquetOptions
    hb = HarmonicBalance(GearTrainModel(gearhbm.load_parameter_set(NAME)), harmonics=3, time_points=128)
    plain = continuation(hb, "Lambda", 1.0, 1.6)

    def stopped(self, *args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(Floquet, "analyse_batch", stopped)
    with pytest.raises(ContinuationInterrupted) as info:
        continuation(hb, "Lambda", 1.0, 1.6, stability=FloquetOptions())
    br = info.value.branch
    assert br.status == "interrupted" and "stability" in br.message
    assert br.multipliers is None
    np.testing.assert_array_equal(br.param, plain.param)                   # every traced point kept
