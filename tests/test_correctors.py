"""Every corrector traces the same branch: the Fig. 2 case (issue 16) and the spacing guard."""
import numpy as np
import pytest

import gearhbm
from gearhbm import ContinuationError, ModelParams
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics.continuation import ContinuationOptions, check_spacing, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import Branch

# The lower mode-1 fold of the exact dead zone is a staircase: the fold sits where a sample of
# the Q = 512 grid crosses the clearance, and correctors that stop at different iterates land on
# different treads. Measured spread 3e-4 (0.5665 newton and ipopt, 0.5668 rootfinder); every
# other special point agrees to 1e-4.
STAIRCASE = 5e-4


def runs(stable):
    """The stable/unstable segments of a branch as a list of flags (one per run)."""
    s = [bool(v) for v in stable]
    return [v for i, v in enumerate(s) if i == 0 or v != s[i - 1]]


@pytest.fixture(scope="module")
def fig2_branches():
    hb = HarmonicBalance(GearTrainModel(gearhbm.load_parameter_set("al-shyyab-kahraman-2005")),
                         harmonics=3, time_points=512)
    out = {}
    for corrector in ("newton", "rootfinder", "ipopt"):
        out[corrector] = continuation(hb, "Lambda", 0.2, 2.6, stability=FloquetOptions(),
                                      options=ContinuationOptions(corrector=corrector))
    return out


def test_fig2_newton_special_points(fig2_branches):
    br = fig2_branches["newton"]
    assert br.status == "completed" and br.success
    kinds = [(s.kind, round(s.param, 4)) for s in br.special_points]
    assert [k for k, _ in kinds] == ["fold", "fold", "neimark_sacker", "neimark_sacker",
                                     "fold", "fold", "period_doubling", "period_doubling"]
    np.testing.assert_allclose([p for _, p in kinds],
                               [0.8355, 0.5665, 0.5861, 0.5908, 1.5340, 1.2418, 1.7364, 2.0548], atol=1e-4)


@pytest.mark.parametrize("corrector", ["rootfinder", "ipopt"])
def test_fig2_every_corrector_finds_the_same_branch(fig2_branches, corrector):
    ref, br = fig2_branches["newton"], fig2_branches[corrector]
    assert br.status == "completed"
    assert [s.kind for s in br.special_points] == [s.kind for s in ref.special_points]
    np.testing.assert_allclose([s.param for s in br.special_points],
                               [s.param for s in ref.special_points], atol=STAIRCASE)
    assert all(s.located for s in br.special_points)
    assert runs(br.stable) == runs(ref.stable)
    # the whole mode-1 hysteresis loop is traced: the unstable middle branch between the folds
    mid = (br.param > 0.6) & (br.param < 0.8) & ~br.stable
    assert mid.sum() >= 3
    check_spacing(br)                                        # no jump between branches


def test_spacing_guard_fails_a_branch_with_a_gap():
    """A branch whose consecutive points are farther apart than their step is not 'completed'."""
    params = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                         force_harmonics=[[[0.05, 0.0]]])
    hb = HarmonicBalance(GearTrainModel(params), 3, 64)
    br = continuation(hb, "Lambda", 0.3, 1.2)
    check_spacing(br)
    keep = np.r_[0:5, 12:len(br)]                             # drop seven points: a jump
    gap = Branch(parameter=br.parameter, param=br.param[keep], x=br.x[keep], n_mesh=1,
                         harmonics=3, ds=br.ds[keep], status=br.status)
    with pytest.raises(ContinuationError, match="left the branch") as info:
        check_spacing(gap)
    assert info.value.branch is gap
