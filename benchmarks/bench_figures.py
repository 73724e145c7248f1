"""The figures stage of the Fig. 2 study, now and at the commit issue 13 was measured against.

Run:  python benchmarks/bench_figures.py [--repeat 3] [--rounds 3] [--baseline COMMIT] [--no-baseline]

Both sides run the same probe in processes of their own, each on a copy of its own tree's
studies/fig02_frequency_response (the committed folder is never touched): one warm-up run of
``run_study(only="figures", force=True)`` (imports, font cache, mathtext parser), then `repeat`
timed runs; `rounds` such processes per side, the two sides alternating; the best run is kept. The probe wraps ``plotting.branches.figure_panels`` (building each of
the four panel figures), ``plotting.figure_bytes`` (drawing and encoding each PNG) and
``plotting.figure_subharmonic`` (the period-2 figure, which the figures stage draws only since
after the baseline), so every figure gets its build and draw time, and the stage its total.

The baseline tree is ``git archive`` of the commit into a temporary folder, run with PYTHONPATH
pointing at it and removed afterwards. Its default is the commit before plotting moved onto the
Agg canvas (c46189a), when issue 13 measured the stage at 8.0 s for four PNGs on a quiet
machine. The baseline draws no dimensional (Hz) axis and no period-2 figure: the ratio of the
four common figures is the fair one, the stage total is printed beside it. ``uptime``'s load
average is printed before and after (the machine may be shared; both sides run interleaved).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "3c6ea9d"           # parent of c46189a (plotting split, Agg canvas); issue 13 filed against it
STUDY = "studies/fig02_frequency_response"

PROBE = r"""
import json, sys, time
study, repeat = sys.argv[1], int(sys.argv[2])
import gearhbm
from gearhbm import plotting
import gearhbm.plotting.branches as branches
from gearhbm.study.runner import run_study

log = []
def timed(kind, fn):
    def wrapper(*args, **kw):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        log.append((kind, time.perf_counter() - t0))
        return out
    return wrapper
branches.figure_panels = timed("build", branches.figure_panels)
plotting.figure_bytes = timed("draw", plotting.figure_bytes)
if hasattr(plotting, "figure_subharmonic"):
    plotting.figure_subharmonic = timed("build_period2", plotting.figure_subharmonic)

best = None
for k in range(repeat + 1):
    log.clear()
    t0, c0 = time.perf_counter(), time.process_time()
    run_study(study, only="figures", force=True, progress=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    builds = [t for kind, t in log if kind == "build"]
    draws = [t for kind, t in log if kind == "draw"]
    period2 = [t for kind, t in log if kind == "build_period2"]
    run = {"total": total, "cpu": cpu, "build": builds, "draw": draws[:len(builds)],
           "period2": (period2[0] + draws[len(builds)]) if period2 and len(draws) > len(builds) else None}
    if k > 0 and (best is None or total < best["total"]):
        best = run
best["gearhbm"] = gearhbm.__file__
print(json.dumps(best))
"""

FIGURES = ("fig02 rms (2 panels)", "fig03 mean (2 panels)", "fig04 p1 harmonics (3 panels)",
           "fig05 p2 harmonics (3 panels)")


def pngs(run: dict) -> int:
    return len(run["draw"]) + (run["period2"] is not None)


def load() -> str:
    out = subprocess.run(["uptime"], capture_output=True, text=True).stdout
    return out.strip().split("load average:")[-1].strip()


def probe(tree: Path, work: Path, repeat: int, name: str) -> dict:
    study = work / f"study-{name}"
    shutil.rmtree(study, ignore_errors=True)
    shutil.copytree(tree / STUDY, study)
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg", GEARHBM_CACHE_DIR=str(work / "cache"))
    res = subprocess.run([sys.executable, "-c", PROBE, str(study), str(repeat)], env=env, capture_output=True,
                         text=True, cwd=work)
    if res.returncode != 0:
        raise RuntimeError(f"{name}: the probe failed:\n{res.stderr[-2000:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if not out["gearhbm"].startswith(str(tree)):
        raise RuntimeError(f"{name}: imported gearhbm from {out['gearhbm']}, not from {tree}")
    return out


def baseline_tree(commit: str, work: Path) -> Path:
    tree = work / "baseline-tree"
    tree.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    return tree


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per process (best is kept)")
    ap.add_argument("--rounds", type=int, default=3, help="processes per side, the sides interleaved")
    ap.add_argument("--baseline", default=BASELINE, help=f"commit to compare with (default {BASELINE})")
    ap.add_argument("--no-baseline", action="store_true", help="time the current tree only")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="gearhbm-bench-figures-"))
    try:
        print(f"fig02 figures stage, {os.cpu_count()} cores, load at start {load()}")
        trees = {"now": ROOT}
        if not args.no_baseline:
            try:
                trees["baseline"] = baseline_tree(args.baseline, work)
            except subprocess.CalledProcessError as err:
                print(f"no tree of {args.baseline} ({err.stderr.decode(errors='replace').strip()}); compare with "
                      "issue 13's 8.0 s for four PNGs on a quiet machine")
        best: dict = {}
        for _ in range(args.rounds):               # interleaved, so a change of load hits both
            for name, tree in list(trees.items()):
                try:
                    run = probe(tree, work, args.repeat, name)
                except RuntimeError as err:
                    if name == "now":
                        raise
                    print(f"baseline {args.baseline} could not be run ({err}); compare with issue 13's "
                          "8.0 s for four PNGs on a quiet machine")
                    del trees[name]
                    continue
                if name not in best or run["total"] < best[name]["total"]:
                    best[name] = run
        now, base = best["now"], best.get("baseline")
        rows = [("figure", "now build", "now draw", "base build", "base draw", "base / now")]
        for k, name in enumerate(FIGURES):
            nb, nd = now["build"][k], now["draw"][k]
            row = [name, f"{nb * 1e3:.0f} ms", f"{nd * 1e3:.0f} ms"]
            if base is not None:
                bb, bd = base["build"][k], base["draw"][k]
                row += [f"{bb * 1e3:.0f} ms", f"{bd * 1e3:.0f} ms", f"{(bb + bd) / (nb + nd):.2f}"]
            rows.append(tuple(row))
        width = [max(len(r[i]) for r in rows if len(r) > i) for i in range(len(rows[0]))]
        for r in rows:
            print("  " + "  ".join(c.ljust(w) for c, w in zip(r, width)))
        four = sum(now["build"][:4]) + sum(now["draw"][:4])
        print(f"  the four figures now: {four:.3f} s; period-2 figure (now in this stage): "
              f"{now['period2'] or 0:.3f} s; whole stage now: {now['total']:.3f} s ({pngs(now)} PNGs, "
              f"CPU {now['cpu']:.3f} s)")
        if base is not None:
            four_base = sum(base["build"][:4]) + sum(base["draw"][:4])
            print(f"  the four figures at {args.baseline}: {four_base:.3f} s; whole stage: {base['total']:.3f} s "
                  f"({pngs(base)} PNGs, CPU {base['cpu']:.3f} s)")
            print(f"  baseline / now, four figures: {four_base / four:.2f}; whole stage: "
                  f"{base['total'] / now['total']:.2f}")
        print(f"  against issue 13's 8.0 s (quiet machine, four PNGs): {8.0 / now['total']:.1f}x less "
              f"(target: under 1/4, i.e. < 2.0 s)")
        print(f"load at end {load()}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
