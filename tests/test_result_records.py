"""Result objects: one failure vocabulary (Status), short reprs, files that keep their strings."""
import json

import numpy as np
import pytest

from gearhbm import ConvergenceError, ModelParams
from gearhbm.errors import ArgumentError
from gearhbm.model.equations import GearTrainModel
from gearhbm.numerics.continuation import ContinuationOptions, continuation
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.results.records import Branch, SweepResult
from gearhbm.results.status import Status


@pytest.fixture(scope="module")
def hb():
    params = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                         force_harmonics=[[[0.05, 0.0]]])
    return HarmonicBalance(GearTrainModel(params, smoothing=1e-2), 5, 128)


def test_solve_failure_policy(hb):
    bad = hb.initial_guess(hb.model.P(0.8)) + 0.5
    with pytest.raises(ConvergenceError):
        hb.solve(0.8, x0=bad, max_iter=0)                       # on_failure="raise" by default
    sol = hb.solve(0.8, x0=bad, max_iter=0, on_failure="record")
    assert sol.status is Status.NOT_CONVERGED and not sol.success and "Newton stopped" in sol.message
    ok = hb.solve(0.4)
    assert ok.status is Status.COMPLETED and ok.success and ok.message == "converged"
    with pytest.raises(ArgumentError) as info:
        hb.solve(0.8, on_failure="ignore")
    assert info.value.field == "on_failure"


def test_stats_count_the_evaluations_of_this_instance(hb):
    r0, j0 = hb.stats.residual, hb.stats.jacobian
    x = hb.initial_guess(hb.model.P(0.8))
    hb.residual(x, hb.model.P(0.8))
    hb.jacobian(x, hb.model.P(0.8))
    assert (hb.stats.residual - r0, hb.stats.jacobian - j0) == (1, 1)
    continuation(hb, "Lambda", 0.3, 0.5)                      # fused corrector steps count too
    assert hb.stats.jacobian - j0 > 10


def test_branch_status_and_repr(hb, tmp_path):
    br = continuation(hb, "Lambda", 0.3, 1.2)
    assert br.status is Status.COMPLETED and br.status == "completed" and br.success
    text = repr(br)
    assert "\n" not in text and len(text) < 200
    assert f"{len(br)} points" in text and "fold x2" in text and "'completed'" in text
    assert repr(br.special_points[0]).startswith("SpecialPoint(fold, param=")
    assert "\n" not in repr(hb.solve(0.4)) and "status='completed'" in repr(hb.solve(0.4))
    br.save(tmp_path / "b")
    assert json.loads((tmp_path / "b.json").read_text())["status"] == "completed"
    assert '"status": "completed"' in (tmp_path / "b.json").read_text()
    back = Branch.load(tmp_path / "b")
    assert back.status is Status.COMPLETED
    short = continuation(hb, "Lambda", 0.3, 1.2, options=ContinuationOptions(max_steps=3))
    assert short.status is Status.MAX_STEPS and not short.success


def test_sweep_repr():
    sw = SweepResult(direction="up", Lambda=np.linspace(0.5, 1.0, 6), rms=np.zeros((6, 2)),
                     mean=np.zeros((6, 2)), period=np.array([1, 1, 2, 2, 1, 0]),
                     amplitudes=np.zeros((6, 2, 3)))
    assert repr(sw) == "SweepResult(up, 6 points, Lambda 0.5..1, n_mesh=2, periods [0, 1, 2])"


def test_to_pandas_gives_the_table_or_says_what_is_missing(hb):
    """to_pandas() holds exactly table()'s columns; without pandas it names the package to install."""
    br = continuation(hb, "Lambda", 0.3, 0.6)
    sw = SweepResult(direction="up", Lambda=np.linspace(0.5, 1.0, 6), rms=np.zeros((6, 2)),
                     mean=np.zeros((6, 2)), period=np.array([1, 1, 2, 2, 1, 0]),
                     amplitudes=np.zeros((6, 2, 3)))
    try:
        import pandas  # noqa: F401
    except ImportError:
        for obj in (br, sw):
            with pytest.raises(ImportError, match="pip install pandas"):
                obj.to_pandas()
        return
    for obj in (br, sw):
        df, cols = obj.to_pandas(), obj.table()
        assert list(df.columns) == list(cols)
        for k, v in cols.items():
            assert np.array_equal(df[k].to_numpy(), v, equal_nan=v.dtype.kind == "f")
