"""Whole-process start-up cost of ``gearhbm run --only hbm`` with an empty and a warm compiled cache.

Run:  python benchmarks/bench_cold_start.py [--repeat 1] [--keep]

For two studies, each copied or written into a temporary folder (the committed studies are never
touched): a copy of studies/fig02_frequency_response (the Fig. 2 branch) and a single gear pair
(R = 15, Q = 256) written here, it times

- ``python -c "import gearhbm"`` (the import time, interpreter start included);
- ``gearhbm run STUDY --only hbm --force --quiet`` as a new process with an empty
  GEARHBM_CACHE_DIR (a fresh temporary folder), then again with the same, now warm, folder;
- the process again with an empty cache and GEARHBM_COMPILE=eager (every Floquet function
  compiled at once, as a long branch would), then warm with all of them cached;
- the in-process branch time: the hbm stage's wall time (from timing.json) of a second run in
  one process whose functions are all built (and, from the full cache, compiled) already;

and prints the ratios of issue 13: warm <= import + 3 x branch + 0.5 s, empty <= 3 x warm,
with ``uptime``'s load average beside every number (the machine may be shared).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

GEAR_PAIR = """[study]
name = "single_gear_pair"
description = "One mesh, parametric stiffness: p'' + 0.1 p' + (1 + 0.2 cos(Lambda t)) g(p) = 0.1"

[model]
stiffness = [[1.0]]
damping = [[0.1]]
force = [0.1]
backlash = [1.0]
mesh1_stiffness = [[0.2, 0.0]]

[hbm]
harmonics = 15
time_points = 256

[continuation]
start = 0.5
stop = 2.5

[stability]
enabled = true
"""

IN_PROCESS = """
import json, sys, time
from gearhbm.cli import main
study = sys.argv[1]
main(["run", study, "--only", "hbm", "--force", "--quiet"])          # builds everything
t0 = time.perf_counter()
main(["run", study, "--only", "hbm", "--force", "--quiet"])
total = time.perf_counter() - t0
m = json.load(open(study + "/manifest.json"))
t = json.load(open(study + "/timing.json"))          # wall times live here, not in the manifest
print(json.dumps({"hbm": t["stages"]["hbm"]["wall_time_s"], "run": total,
                  "points": m["stages"]["hbm"]["info"].get("points")}))
"""


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip().split("load average:")[-1].strip()


def timed(cmd, env) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def stage_seconds(study: Path) -> dict:
    """Wall times of this run's hbm and figures stages (timing.json; a skipped stage is absent)."""
    t = json.loads((study / "timing.json").read_text())
    return {k: v["wall_time_s"] for k, v in t["stages"].items()
            if k in ("hbm", "figures") and v.get("run") == "completed" and "wall_time_s" in v}


def bench(name: str, study: Path, work: Path, repeat: int) -> dict:
    gearhbm_cmd = [str(Path(sys.executable).with_name("gearhbm"))]      # the console script
    cache = work / f"cache-{name}"
    env = dict(os.environ, GEARHBM_CACHE_DIR=str(cache))
    env.pop("GEARHBM_CACHE", None)
    env.pop("GEARHBM_COMPILE", None)
    out = {"name": name}
    out["import"] = min(timed([sys.executable, "-c", "import gearhbm"], env) for _ in range(3))
    out["import_load"] = load()
    run = gearhbm_cmd + ["run", str(study), "--only", "hbm", "--force", "--quiet"]
    empties, warms = [], []
    for _ in range(repeat):
        shutil.rmtree(cache, ignore_errors=True)
        empties.append((timed(run, env), load(), stage_seconds(study)))
        warms.append((timed(run, env), load(), stage_seconds(study)))
    out["empty"], out["empty_load"], out["empty_stages"] = min(empties)
    out["warm"], out["warm_load"], out["warm_stages"] = min(warms)
    out["cache_entries"] = len(list((cache / "compiled").glob("*.json"))) if (cache / "compiled").is_dir() else 0
    # The same with every function compiled at once (GEARHBM_COMPILE=eager), then warm: what the
    # cache saves when everything is compiled (a long branch, or the rent-or-buy rule paid).
    shutil.rmtree(cache, ignore_errors=True)
    eager = dict(env, GEARHBM_COMPILE="eager")
    out["eager"], out["eager_load"], out["eager_stages"] = timed(run, eager), load(), stage_seconds(study)
    out["full"], out["full_load"], out["full_stages"] = timed(run, env), load(), stage_seconds(study)
    out["full_entries"] = len(list((cache / "compiled").glob("*.json")))
    res = subprocess.run([sys.executable, "-c", IN_PROCESS, str(study)], env=env, check=True,
                         capture_output=True, text=True)
    ip = json.loads(res.stdout.strip().splitlines()[-1])
    out["branch"], out["in_process_run"], out["points"] = ip["hbm"], ip["run"], ip["points"]
    out["branch_load"] = load()
    return out


def report(r: dict) -> None:
    target_warm = r["import"] + 3 * r["branch"] + 0.5
    fig = r["warm_stages"].get("figures", 0.0)
    print(f"\n{r['name']}: {r['points']} points; compiled entries after the empty and warm runs "
          f"(rent-or-buy): {r['cache_entries']}, after GEARHBM_COMPILE=eager: {r['full_entries']}")
    print(f"  import gearhbm            {r['import']:7.2f} s   (load {r['import_load']})")
    print(f"  in-process branch (hbm)   {r['branch']:7.2f} s   (load {r['branch_load']}; "
          f"whole 2nd run in process {r['in_process_run']:.2f} s)")
    rows = [("empty cache", "empty"), ("warm cache", "warm"), ("empty, compile all", "eager"),
            ("warm, all compiled", "full")]
    for label, k in rows:
        print(f"  process, {label:18s} {r[k]:7.2f} s   (load {r[k + '_load']}; stages {r[k + '_stages']})")
    print(f"  warm / (import + 3 branch + 0.5 s) = {r['warm'] / target_warm:5.2f}   target <= 1: "
          f"{'met' if r['warm'] <= target_warm else 'NOT met'}")
    if fig:                     # figures are redrawn only when the branch came out different
        print(f"    the same without the figures stage ({fig:.2f} s) = {(r['warm'] - fig) / target_warm:5.2f}")
    print(f"  empty / warm                       = {r['empty'] / r['warm']:5.2f}   target <= 3: "
          f"{'met' if r['empty'] <= 3 * r['warm'] else 'NOT met'}")
    print(f"  all compiled: empty / warm         = {r['eager'] / r['full']:5.2f}; "
          f"warm / target = {r['full'] / target_warm:5.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="empty/warm pairs per study (best is kept)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder")
    ap.add_argument("--only", choices=("fig02", "pair"), help="one study only")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="gearhbm-cold-start-"))
    try:
        studies = []
        if args.only in (None, "fig02"):
            fig02 = work / "fig02_frequency_response"
            shutil.copytree(ROOT / "studies" / "fig02_frequency_response", fig02)
            studies.append(("fig02 branch", fig02))
        if args.only in (None, "pair"):
            pair = work / "single_gear_pair"
            pair.mkdir()
            (pair / "study.toml").write_text(GEAR_PAIR)
            studies.append(("single gear pair", pair))
        print(f"gearhbm cold start, {os.cpu_count()} cores, load at start {load()} "
              "(the machine may be shared: ratios are from one run)")
        for name, study in studies:
            report(bench(name, study, work, args.repeat))
    finally:
        if args.keep:
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
