"""A closed branch is traced once: the period-2 loop between the two period doublings of a
parametrically excited gear pair (its two T-shifted halves meet at both doublings)."""
import numpy as np

import gearhbm
from gearhbm.numerics import branch_switching as bs
from gearhbm.numerics.continuation import ContinuationOptions, passes_start, continuation
from gearhbm.numerics.floquet import FloquetOptions
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.model.params import ModelParams


def test_period2_loop_closes_once():
    p = ModelParams(stiffness=[[1.0]], damping=[[0.05]], force=[0.1], backlash=[1.0],
                    mesh_stiffness=[[[0.3, 0.0]]])
    model = gearhbm.GearTrainModel(p)
    hb = HarmonicBalance(model, 4, 128)
    p1 = continuation(hb, "Lambda", 0.5, 2.6, options=ContinuationOptions(ds=0.05, ds_max=0.1),
                      stability=FloquetOptions())
    pd = sorted(s.param for s in p1.special_points if s.kind == "period_doubling")
    assert len(pd) == 2
    (loop,) = bs.subharmonic_branches(model, p1, harmonics=8, time_points=256, depth=1,
                                      bounds=(0.5, 3.0), both=False)
    assert loop.status == "closed_loop", loop.message
    assert loop.param.max() >= pd[1] - 1e-3 and loop.param.min() <= pd[0]
    assert len(loop) < 2000                # once round, not until max_steps
    # It really came back: the last point is next to the first.
    assert np.linalg.norm(loop.x[-1] - loop.x[0]) < 0.2 * np.max(np.abs(loop.x))


def testpasses_start_geometry():
    y0, t0 = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    # a step through the start in the start direction, after going round
    assert passes_start(np.array([-0.1, 0.0]), np.array([0.1, 0.0]), y0, t0, t0, travelled=10.0)
    # the same step right after starting: not a loop yet
    assert not passes_start(np.array([-0.1, 0.0]), np.array([0.1, 0.0]), y0, t0, t0, travelled=0.5)
    # passing through the start backwards (a turning branch): not a closed loop
    assert not passes_start(np.array([0.1, 0.0]), np.array([-0.1, 0.0]), y0, t0, -t0, travelled=10.0)
    # passing far from it
    assert not passes_start(np.array([-0.1, 1.0]), np.array([0.1, 1.0]), y0, t0, t0, travelled=10.0)
