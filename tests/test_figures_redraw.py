"""Figures follow what they draw: ``--only X --force`` recomputes X and redraws the figures only
when X's results changed; ``--only figures --force`` and a full ``--force`` redraw them all.
Drawing a study's figures (and every figure kind) never imports pyplot."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gearhbm.study.runner import run_study
from study_snippets import GEAR_PAIR_MODEL, coarse_numerics

TESTS = Path(__file__).resolve().parent

TINY = """
[study]
name = "tiny_figures"
description = "single gear pair, coarse, figures only of the branch"

""" + GEAR_PAIR_MODEL + coarse_numerics(1.5) + """
[figures]
kinds = ["rms"]
dpi = 40
"""


def tiny(d: Path, text: str = TINY) -> Path:
    d.mkdir(parents=True)
    (d / "study.toml").write_text(text)
    return d


def statuses(m: dict) -> dict:
    return {k: v["status"] for k, v in m["stages"].items()}


def test_only_hbm_force_redraws_the_figures_only_when_the_branch_changed(tmp_path):
    d = tiny(tmp_path / "t")
    run_study(d, progress=False)
    png = d / "figures" / "rms.png"
    drawn = png.stat().st_mtime_ns
    # the same branch again (bit for bit): nothing to redraw
    m = run_study(d, only="hbm", force=True, progress=False)
    assert statuses(m) == {"hbm": "completed", "figures": "skipped"}
    assert png.stat().st_mtime_ns == drawn
    # asked for: every figure redrawn
    assert statuses(run_study(d, only="figures", force=True, progress=False))["figures"] == "completed"
    assert statuses(run_study(d, force=True, progress=False)) == {"hbm": "completed", "figures": "completed"}
    # another branch (Q is not in the figures' own hash, only in what they draw): redrawn
    (d / "study.toml").write_text(TINY.replace("time_points = 64", "time_points = 48"))
    drawn = png.stat().st_mtime_ns
    assert statuses(run_study(d, only="hbm", progress=False)) == {"hbm": "completed", "figures": "completed"}
    assert png.stat().st_mtime_ns != drawn


DRAW_EVERYTHING = """
import sys
sys.path.insert(0, {tests!r})
from gearhbm.study.runner import run_study
from gearhbm import plotting
run_study({study!r}, progress=False)                     # the figures stage of a study
from test_plotting import FIGURES                        # every figure kind on synthetic data
for fig in FIGURES.values():
    plotting.figure_bytes(fig, "png", 40)
fig = plotting.figure_before_after({{"design": ["baseline", "optimum"] * 2, "source": ["hbm"] * 4,
                                    "Lambda": [0.5, 0.5, 1.0, 1.0], "stable": [1, 1, 0, 1],
                                    "p1_rms": [0.1, 0.2, 0.3, 0.2]}}, (0.6, 0.9), title="t")
plotting.figure_bytes(fig, "png", 40)
plotting.figure_bytes(plotting.figure_grid_objective([0, 1, 2], [0.3, 0.1, 0.2], "phase", (1, 0.1)), "png", 40)
print(json.dumps(sorted(m for m in sys.modules if m.startswith("matplotlib.pyplot"))))
"""


def test_drawing_study_figures_imports_no_pyplot(tmp_path):
    d = tiny(tmp_path / "t")
    code = "import json\n" + DRAW_EVERYTHING.format(tests=str(TESTS), study=str(d))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin",
                              "GEARHBM_CACHE_DIR": str(tmp_path / "cache")})
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
    assert (d / "figures" / "rms.png").is_file()
