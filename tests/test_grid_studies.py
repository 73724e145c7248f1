"""Grid and sample studies: axes, the summary table, failures, interruption and resume, and the
same study on a Dask LocalCluster (loopback only) giving the same bytes as the local run."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gearhbm.study.executors import DaskExecutor, SerialExecutor, make_executor
from gearhbm.study.grid import grid_patches
from gearhbm.study.config import loads_study
from gearhbm.errors import ConfigError
from gearhbm.io import read_csv
from gearhbm.study.runner import run_study
from gearhbm.results.summary import branch_summary, stable_count, unstable_bands
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics, write, stages

# One mesh, coarse: each case runs in a fraction of a second.
BASE = """
[study]
name = "tiny grid"

""" + GEAR_PAIR_MODEL + coarse_numerics(2.5) + """
[figures]
kinds = []
dpi = 40
"""

GRID = BASE + """
[grid]
model.set.kappa = { start = 0.1, stop = 0.3, num = 3 }
model.backlash = [[0.5], [1.0]]

[maps]
x = "model.set.kappa"
y = "model.set.kappa"
chart = "model.set.kappa"
design = { "model.set.kappa" = 0.2 }
"""


# --- axes ----------------------------------------------------------------------------------------
def test_range_axes_with_num_and_step_and_clean_values():
    p = grid_patches({"model": {"set": {"kappa": {"start": 0.1, "stop": 0.3, "step": 0.1}}}})
    assert [c["model"]["set"]["kappa"] for c in p] == [0.1, 0.2, 0.3]        # no 0.30000000000000004
    p = grid_patches({"hbm": {"harmonics": {"start": 3, "stop": 9, "step": 2}}})
    assert [c["hbm"]["harmonics"] for c in p] == [3, 5, 7, 9]                 # integers stay integers
    assert len(grid_patches({"model": {"set": {"kappa": {"start": 0.0, "stop": 0.4, "num": 5},
                                               "b1": [0.5, 1.0]}}})) == 10


def test_random_samples_are_seeded_and_joint():
    g = {"samples": 4, "seed": 7, "model": {"set": {"kappa": {"uniform": [0.1, 0.4]},
                                                    "b1": {"normal": [1.0, 0.05]}}}}
    a, b = grid_patches(g), grid_patches(dict(g))
    assert a == b and len(a) == 4
    assert [c["name"] for c in a] == ["sample=1", "sample=2", "sample=3", "sample=4"]
    assert all(0.1 <= c["model"]["set"]["kappa"] <= 0.4 for c in a)
    assert grid_patches({**g, "seed": 8}) != a
    crossed = grid_patches({**g, "hbm": {"harmonics": [2, 3]}})
    assert len(crossed) == 8 and crossed[0]["name"] == "harmonics=2_sample=1"


@pytest.mark.parametrize("grid, field", [
    ('model.set.kappa = { start = 0.1, stop = 0.3 }', "grid.model.set.kappa"),
    ('model.set.kappa = { start = 0.1, stop = 0.3, num = 3, step = 0.1 }', "grid.model.set.kappa"),
    ('model.set.kappa = { start = 0.3, stop = 0.1, step = 0.1 }', "grid.model.set.kappa.stop"),
    ('model.set.kappa = { uniform = [0.3, 0.1] }\nsamples = 3', "grid.model.set.kappa.uniform"),
    ('model.set.kappa = { uniform = [0.1, 0.3] }', "grid.samples"),
    ('samples = 3\nmodel.set.kappa = [0.1]', "grid.samples"),
])
def test_bad_axes_name_the_field(grid, field):
    with pytest.raises(ConfigError) as e:
        loads_study(BASE + "[grid]\n" + grid + "\n")
    assert e.value.field == field


def test_maps_axes_must_be_case_axes():
    with pytest.raises(ConfigError) as e:
        loads_study(GRID.replace('chart = "model.set.kappa"', 'chart = "model.set.zeta"'))
    assert e.value.field == "maps.chart"
    with pytest.raises(ConfigError) as e:
        loads_study(GRID.replace('x = "model.set.kappa"', 'x = "model.set.kappa"\nquantities = ["rms"]'))
    assert e.value.field == "maps.quantities"


# --- the summary of one branch -----------------------------------------------------------------------
def test_unstable_bands_and_stable_count_on_a_synthetic_branch():
    lam = np.array([1.0, 1.1, 1.2, 1.3, 1.4, 1.5])
    branch = {"branch": np.zeros(6), "Lambda": lam, "p1_rms": np.ones(6), "stable": np.array([1, 1, 0, 0, 1, 1.0]),
              "contact": np.array(["no_impact"] * 3 + ["single_sided"] * 3, dtype=object)}
    special = {"kind": np.array(["period_doubling", "period_doubling"], dtype=object),
               "Lambda": np.array([1.15, 1.35]), "index": np.array([1.0, 3.0])}
    assert unstable_bands(branch, special) == [(1.15, 1.35)]
    assert list(stable_count(branch, special, [1.05, 1.2, 1.45])) == [1, 0, 1]
    row = branch_summary(branch, special, n_mesh=1)
    assert row["unstable_width"] == pytest.approx(0.2) and row["period_doublings"] == 2
    assert row["contact_regimes"] == "no_impact;single_sided"


# --- running grids ------------------------------------------------------------------------------------
class HookedExecutor(SerialExecutor):
    """Runs each task in this process after ``before(args)`` (a case task's args[2] is its name)."""

    def __init__(self, before):
        self.before = before

    def submit(self, fn, *args):
        def task(*a):
            self.before(a)
            return fn(*a)
        return super().submit(task, *args)


def test_grid_summary_maps_and_a_failing_case(tmp_path):
    def flaky(args):
        if args[2] == "kappa=0.2_backlash=_1.0_":
            raise RuntimeError("boom")

    d = write(tmp_path / "s", GRID)
    m = run_study(d, progress=False, executor=HookedExecutor(flaky))
    st = m["stages"]
    assert m["status"] == "failed"
    assert st["case:kappa=0.2_backlash=_1.0_"]["status"] == "failed"
    assert "RuntimeError: boom" in st["case:kappa=0.2_backlash=_1.0_"]["error"]
    assert sum(v["status"] == "completed" for k, v in st.items() if k.startswith("case:")) == 5
    s = read_csv(d / "results" / "summary.csv")
    assert list(s["name"]) == [c.name for c in loads_study(GRID).cases]        # study order
    assert list(s["status"]).count("failed") == 1
    assert "RuntimeError: boom" in list(s["message"])
    ok = s["status"] == "completed"
    assert np.all(s["p1_peak_rms_stable"][ok].astype(float) > 0) and np.all(s["points"][ok].astype(float) > 5)
    assert s["points"][~ok][0] == ""                                        # no numbers for a failed case
    for f in ("map_p1_peak_rms_stable.png", "map_unstable_width.png", "stability_chart.png"):
        assert (d / "figures" / f).is_file()
    # the failed case is retried on the next run, the others are skipped
    m = run_study(d, progress=False, executor=SerialExecutor())
    assert m["status"] == "completed"
    assert [v["status"] for k, v in m["stages"].items() if k.startswith("case:")].count("completed") == 1


def test_an_interrupted_grid_resumes_without_recomputing(tmp_path):
    ref = write(tmp_path / "ref", GRID)
    run_study(ref, progress=False, executor=SerialExecutor(), figures=False)

    calls = []

    def interrupt_after_three(args):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(args[2])

    d = write(tmp_path / "s", GRID)
    with pytest.raises(KeyboardInterrupt):
        run_study(d, progress=False, executor=HookedExecutor(interrupt_after_three), figures=False)
    st = stages(d)
    assert [st[f"case:{n}"]["status"] for n in calls] == ["completed"] * 3
    assert sum(v["status"] == "interrupted" for v in st.values()) == 3
    partial = read_csv(d / "results" / "summary.csv")
    assert list(partial["status"]).count("completed") == 3
    assert not list((d / "results").rglob(".*.tmp"))                      # no half-written file

    done, calls[:] = list(calls), []
    run_study(d, progress=False, executor=HookedExecutor(lambda a: calls.append(a[2])), figures=False)
    assert len(calls) == 3 and not set(calls) & set(done)                   # none recomputed
    assert (d / "results" / "summary.csv").read_bytes() == (ref / "results" / "summary.csv").read_bytes()
    for c in loads_study(GRID).cases:
        rel = Path(c.folder) / "branch.csv"
        assert (d / rel).read_bytes() == (ref / rel).read_bytes()


def test_the_same_grid_on_a_dask_local_cluster_gives_the_same_bytes(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = write(tmp_path / "local", GRID)
    run_study(local, progress=False, jobs=2, figures=False)
    d = write(tmp_path / "dask", GRID)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster, timeout=30) as client:
        m = run_study(d, progress=False, executor=DaskExecutor(client=client), figures=False)
    assert m["status"] == "completed"
    assert (d / "results" / "summary.csv").read_bytes() == (local / "results" / "summary.csv").read_bytes()
    for c in loads_study(GRID).cases:
        for f in ("branch.csv", "special_points.csv", "branch.npz"):
            assert (d / c.folder / f).read_bytes() == (local / c.folder / f).read_bytes()


def test_a_bad_scheduler_address_is_a_config_error():
    with pytest.raises(ConfigError) as e:
        make_executor(1, "localhost:8786")
    assert e.value.field == "--scheduler" and "tcp://HOST:PORT" in str(e.value)
