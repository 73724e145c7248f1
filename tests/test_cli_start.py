"""The commands that only read answer at once: no matplotlib (nor CasADi where the command does
not build a model) is imported by ``gearhbm --help``, ``list``, ``check`` and ``info``.

A structural check (which modules a fresh interpreter loaded), not a timed one:
benchmarks/bench_cli_start.py measures the wall times.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"
HEAVY = ("casadi", "matplotlib")

PROBE = """
import contextlib, io, json, sys
from gearhbm.cli import main
out = io.StringIO()
try:
    with contextlib.redirect_stdout(out):
        rc = main(sys.argv[1:])
except SystemExit as stop:
    rc = stop.code
print(json.dumps({"rc": rc, "out": out.getvalue(),
                  "heavy": sorted({m.split(".")[0] for m in sys.modules} & set(%r))}))
""" % (HEAVY,)


def probe(*args) -> dict:
    """Run ``gearhbm ARGS`` in a fresh interpreter; its exit code, output and heavy imports."""
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=120,
                          env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_importing_the_cli_loads_no_solver_and_no_plotting():
    assert probe("--version")["heavy"] == []


# (``gearhbm run --help`` lists the --only choices, which come from the stage registry: it may load more.)
@pytest.mark.parametrize("args", [["--help"], ["check", "--help"], ["list", "--studies", str(STUDIES)]])
def test_help_and_list_import_neither_casadi_nor_matplotlib(args):
    r = probe(*args)
    assert r["rc"] == 0 and r["heavy"] == [], r
    if args[0] == "list":
        assert "fig02_frequency_response" in r["out"] and "INVALID" not in r["out"]


@pytest.mark.parametrize("args", [["check", str(STUDIES / "fig02_frequency_response"),
                                   str(STUDIES / "fig06_mean_load"), str(STUDIES / "fig12_bifurcation"),
                                   str(STUDIES / "opt_mesh_phase")],
                                  ["info", str(STUDIES / "fig02_frequency_response")]])
def test_check_and_info_import_no_matplotlib(args):
    # They build the model, so CasADi still comes with gearhbm.model (its modules import it).
    r = probe(*args)
    assert r["rc"] == 0 and "matplotlib" not in r["heavy"], r


def test_check_prints_one_line_per_study():
    dirs = [STUDIES / name for name in ("fig02_frequency_response", "fig06_mean_load", "map_kappa_lambda",
                                        "fig12_bifurcation", "opt_mesh_phase")]
    r = probe("check", *map(str, dirs))
    lines = r["out"].strip().splitlines()
    assert len(lines) == len(dirs) and all(": ok (" in line for line in lines)
    grid = next(line for line in lines if "map_kappa_lambda" in line)
    assert "case(s)" in grid and "case:* (" in grid and "case:kappa" not in grid and len(grid) < 300
