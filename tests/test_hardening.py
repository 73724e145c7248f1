"""Folds on a hardening oscillator: the symmetric gap oscillator p'' + c p' + g(p) = F cos(Lambda t).

Without preload the effective stiffness grows from 0 (inside the gap) towards 1 with amplitude,
so the resonance leans to the right: the upper fold has the larger amplitude. Continuation must
pass both folds, and numerical-integration sweeps must jump where the folds are.
"""
import numpy as np
import pytest

import gearhbm
from gearhbm.numerics.continuation import continuation
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.numerics.integrate import sweep
from gearhbm.model.params import ModelParams


@pytest.fixture(scope="module")
def gap_model():
    p = ModelParams(stiffness=[[1.0]], damping=[[0.05]], force=[0.0], backlash=[0.2],
                    mesh_stiffness=[[]], force_harmonics=[[[0.15, 0.0]]])
    return gearhbm.GearTrainModel(p)


@pytest.fixture(scope="module")
def gap_branch(gap_model):
    hb = HarmonicBalance(gap_model, 7, 512)
    x0 = np.zeros(hb.n)
    x0[1] = 0.4           # a double-sided motion: inside the gap alone the mean is undetermined
    return continuation(hb, "Lambda", 0.3, 1.5, x0=x0)


def test_two_folds_lean_right(gap_branch):
    folds = sorted((s for s in gap_branch.special_points if s.kind == "fold"), key=lambda s: s.param)
    assert len(folds) == 2
    lower, upper = folds
    assert upper.param > lower.param + 0.05
    assert upper.rms[0] > 5 * lower.rms[0]          # hardening: the big-amplitude end is to the right
    lam = gap_branch.param
    assert np.isclose(lam.max(), upper.param, atol=1e-4)   # the branch turns back at the folds
    i_up = np.argmax(lam)
    assert np.isclose(lam[i_up:].min(), lower.param, atol=1e-4)


def test_ni_jumps_at_the_folds(gap_model, gap_branch):
    lower, upper = sorted((s.param for s in gap_branch.special_points if s.kind == "fold"))
    grid = np.round(np.arange(0.70, 1.10, 0.01), 10)
    up = sweep(gap_model, grid, "up", y0=np.array([0.4, 0.0]))
    i = int(np.argmax(-np.diff(up.rms[:, 0])))        # largest drop: the jump down
    assert up.Lambda[i] <= upper + 0.002 and up.Lambda[i + 1] >= upper - 0.002
    down = sweep(gap_model, grid, "down", y0=np.array([0.3, 0.0]))
    j = int(np.argmax(np.diff(down.rms[:, 0])))        # largest rise: the jump up
    assert down.Lambda[j] >= lower - 0.002 and down.Lambda[j + 1] <= lower + 0.002
