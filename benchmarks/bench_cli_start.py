"""Wall time of the commands that only read: ``gearhbm --help``, ``list``, ``check``, ``info``.

Run:  python benchmarks/bench_cli_start.py [--repeat 5] [--studies studies]

Each command runs as a new process, ``--repeat`` times, interleaved with ``python -c pass`` (the
interpreter start-up, the baseline of the same run), and the script prints per command the best
and median wall time, the time beyond start-up (best minus the best ``python -c pass``) and the
ratio to start-up, with ``uptime``'s load average before and after (the machine may be shared).
The target of issue 14: each at most 1 s beyond start-up. Nothing is written anywhere.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def wall_time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each command (default 5)")
    ap.add_argument("--studies", default=str(ROOT / "studies"), help="folder of study folders")
    args = ap.parse_args()
    studies = sorted(str(p.parent) for p in Path(args.studies).glob("*/study.toml"))
    fig02 = next((s for s in studies if s.endswith("fig02_frequency_response")), studies[0])
    script = Path(sys.executable).parent / "gearhbm"      # the console script, as a user runs it
    gearhbm = [str(script)] if script.is_file() else [sys.executable, "-m", "gearhbm.cli"]
    commands = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "gearhbm --help": gearhbm + ["--help"],
        "gearhbm list": gearhbm + ["list", "--studies", args.studies],
        f"gearhbm check studies/* ({len(studies)})": gearhbm + ["check", *studies],
        "gearhbm info fig02": gearhbm + ["info", fig02],
        "gearhbm info preset": gearhbm + ["info", "al-shyyab-kahraman-2005"],
    }
    print(f"load average before: {load_average()}")
    times: dict = {name: [] for name in commands}
    for _ in range(args.repeat):                 # interleaved: a load spike hits every command alike
        for name, cmd in commands.items():
            times[name].append(wall_time(cmd))
    base = min(times["python -c pass"])
    print(f"load average after:  {load_average()}")
    print(f"{'command':34s} {'best s':>8s} {'median s':>9s} {'beyond start-up s':>18s} {'x start-up':>11s}")
    for name, ts in times.items():
        best = min(ts)
        print(f"{name:34s} {best:8.3f} {statistics.median(ts):9.3f} {best - base:18.3f} {best / base:11.1f}"
              + ("" if name.startswith("python") or best - base <= 1.0 else "   (over the 1 s target)"))


if __name__ == "__main__":
    main()
