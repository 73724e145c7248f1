"""Study throughput (cases per second) against the number of local workers, and the cost per
case with and without reuse of the compiled CasADi functions.

    python benchmarks/bench_study_throughput.py [--cases 24] [--dask]

A grid over (kappa, zeta) on the Fig. 2 train (HBM branch with Floquet stability, R = 3,
Q = 512) is run with --jobs 1 and --jobs 2 (optionally on a Dask LocalCluster with 2 worker
processes too) in fresh folders; the summaries must be identical byte for byte. Then, in this
process, the same cases are computed one after another with the module caches kept (reuse, as a
long-lived worker does) and with the caches cleared before each case (a fresh process per case).
All ratios are measured in this run.
"""
from __future__ import annotations

import argparse
import os

# The timed paths are the compiled ones: compile at first use, as these benchmarks always measured
# (the default rule interprets until a compile pays off, which would time a warm-up artefact).
os.environ.setdefault("GEARHBM_COMPILE", "eager")
import math
import tempfile
import time
from pathlib import Path

from gearhbm import caches
from gearhbm.study.stages.cases import compute_case
from gearhbm.study.executors import DaskExecutor, SerialExecutor
from gearhbm.study.config import load_study
from gearhbm.study.runner import run_study

STUDY = """
[study]
name = "throughput"
[model]
preset = "al-shyyab-kahraman-2005"
convention = "paper"
[hbm]
harmonics = 3
time_points = 512
[continuation]
parameter = "Lambda"
start = 0.2
stop = 2.6
[stability]
method = "rk4"
[figures]
enabled = false
[grid]
model.set.kappa = {{ start = 0.1, stop = 0.4, num = {nk} }}
model.overrides.damping_ratio = {{ start = 0.04, stop = 0.1, num = {nz} }}
"""


def study_dir(root: Path, name: str, n: int) -> Path:
    nk = max(2, int(math.sqrt(n)))
    d = root / name
    d.mkdir()
    (d / "study.toml").write_text(STUDY.format(nk=nk, nz=max(1, n // nk)))
    return d


def timed_run(d: Path, **kw) -> float:
    t0 = time.perf_counter()
    m = run_study(d, progress=False, **kw)
    assert m["status"] == "completed", m["status"]
    return time.perf_counter() - t0


def per_case(d: Path, reuse: bool) -> float:
    cfg = load_study(d)
    t = []
    for c in cfg.cases:
        if not reuse:
            for name in ("hbm", "hbm_bordered_step", "floquet"):
                caches.clear(name)
        t0 = time.perf_counter()
        compute_case(c.config.to_dict(), c.folder, c.name, c.label, c.config_hash())
        t.append(time.perf_counter() - t0)
    return sum(t) / len(t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=24)
    ap.add_argument("--dask", action="store_true", help="also run on a Dask LocalCluster (2 processes)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        d1, d2 = study_dir(root, "j1", a.cases), study_dir(root, "j2", a.cases)
        n = len(load_study(d1).cases)
        t1 = timed_run(d1, executor=SerialExecutor())
        t2 = timed_run(d2, jobs=2)
        same = (d1 / "results/summary.csv").read_bytes() == (d2 / "results/summary.csv").read_bytes()
        print(f"{n} cases (Fig. 2 train, HBM + Floquet, R = 3, Q = 512)")
        print(f"  --jobs 1: {t1:7.1f} s  {n / t1:6.2f} cases/s")
        print(f"  --jobs 2: {t2:7.1f} s  {n / t2:6.2f} cases/s  speed-up {t1 / t2:.2f}, "
              f"parallel efficiency {100 * t1 / (2 * t2):.0f} %  (summary identical: {same})")
        if a.dask:
            import distributed
            d3 = study_dir(root, "dask", a.cases)
            with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                          dashboard_address=None) as cl, distributed.Client(cl) as client:
                t3 = timed_run(d3, executor=DaskExecutor(client=client))
            same3 = (d1 / "results/summary.csv").read_bytes() == (d3 / "results/summary.csv").read_bytes()
            print(f"  Dask LocalCluster, 2 workers: {t3:7.1f} s  {n / t3:6.2f} cases/s  (summary identical: {same3})")
        reuse, fresh = per_case(d1, True), per_case(d1, False)
        print(f"cost per case in one process: {reuse:.3f} s reusing the compiled functions, {fresh:.3f} s "
              f"building them for every case (x{fresh / reuse:.1f}); building once costs "
              f"{fresh - reuse:.2f} s")


if __name__ == "__main__":
    main()
