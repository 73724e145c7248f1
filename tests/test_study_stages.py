"""The optional study stages: [verification] (HBM against NI) and [subharmonics] (period 2)."""
from __future__ import annotations

import numpy as np
import pytest

from gearhbm.study.config import loads_study
from gearhbm.errors import ConfigError
from gearhbm.io import read_csv
from gearhbm.study.runner import run_study
from study_snippets import GEAR_PAIR_MODEL

# A single gear pair with parametric stiffness and a load large enough to keep the teeth in
# contact far from resonance: the period-1 points of the NI sweep are exactly HB solutions.
BASE = """
[study]
name = "stages"

""" + GEAR_PAIR_MODEL + """
[hbm]
harmonics = 4
time_points = 128

[continuation]
start = 0.5
stop = 2.6
ds = 0.05
ds_max = 0.1

[stability]
steps = 128
jit = false

[ni]
sweep = "up"
step = 0.3
transient_periods = 150
harmonics = 6

[figures]
enabled = false
"""


def test_verification_stage_compares_every_period1_point(tmp_path):
    d = tmp_path / "v"
    d.mkdir()
    (d / "study.toml").write_text(BASE + "\n[verification]\nharmonics = 12\ntime_points = 256\n")
    m = run_study(d, progress=False)
    assert m["stages"]["verify_ni"]["status"] == "completed"
    tab = read_csv(d / "results" / "hbm_vs_ni.csv")
    sweep = read_csv(d / "results" / "sweep_up.csv")
    assert len(tab["Lambda"]) == int(np.sum(sweep["period"] == 1)) > 3
    ok = tab["hb_stable"] == 1
    assert ok.sum() >= 3
    assert np.max(tab["p1_rms_rel_diff"][ok]) < 1e-4
    # A rerun with nothing changed skips it; a changed R reruns it.
    assert run_study(d, progress=False)["stages"]["verify_ni"]["status"] == "skipped"
    (d / "study.toml").write_text(BASE + "\n[verification]\nharmonics = 10\ntime_points = 256\n")
    assert run_study(d, progress=False)["stages"]["verify_ni"]["status"] == "completed"


@pytest.mark.parametrize("extra, field", [
    ("\n[verification]\nharmonics = 0\n", "verification.harmonics"),
    ("\n[verification]\nharmonics = 20\ntime_points = 30\n", "verification.time_points"),
    ("\n[verification]\nR = 9\n", "verification.R"),
    ("\n[subharmonics]\ntime_points = 1023\n", "subharmonics.time_points"),
    ("\n[subharmonics]\ndepth = 9\n", "subharmonics.depth"),
    ("\n[subharmonics]\nstart = 2.0\nstop = 1.0\n", "subharmonics.stop"),
    ("\n[subharmonics]\nfigure = \"x.txt\"\n", "subharmonics.figure"),
])
def test_stage_sections_are_validated(extra, field):
    with pytest.raises(ConfigError) as e:
        loads_study(BASE + extra)
    assert e.value.field == field


def test_verification_needs_ni():
    text = BASE[:BASE.index("[ni]")] + "[verification]\n"
    with pytest.raises(ConfigError) as e:
        loads_study(text)
    assert e.value.field == "verification"


def test_subharmonics_stage_on_the_parametric_resonance(tmp_path):
    d = tmp_path / "s"
    d.mkdir()
    # Stronger modulation, lighter damping: the first parametric resonance (Lambda near 2) opens.
    text = BASE.replace("mesh1_stiffness = [[0.2, 0.0]]", "mesh1_stiffness = [[0.3, 0.0]]")
    text = text.replace("damping = [[0.1]]", "damping = [[0.05]]")
    text = text.replace("[figures]\nenabled = false", "[figures]\nkinds = []")     # only the period-2 figure
    (d / "study.toml").write_text(text + "\n[subharmonics]\nharmonics = 8\ntime_points = 256\nstart = 1.5\nstop = 2.6\n")
    m = run_study(d, progress=False)
    assert m["stages"]["subharmonics"]["status"] == "completed", m["stages"]["subharmonics"]
    assert m["stages"]["hbm"]["info"]["special_points"].get("period_doubling", 0) >= 1
    table = read_csv(d / "results" / "period2_branches.csv")
    assert len(table["branch"]) > 5
    # The subharmonics stage writes tables only; the figures stage draws the period-2 figure.
    assert not [p for p in m["stages"]["subharmonics"]["outputs"] if p.startswith("figures/")]
    assert "figures/fig02_period2.png" in m["stages"]["figures"]["outputs"]
    png = d / "figures" / "fig02_period2.png"
    drawn = png.read_bytes()
    png.unlink()
    computed = m["stages"]["subharmonics"]
    m = run_study(d, only="figures", progress=False)     # drawn again from the stored tables alone
    assert m["stages"]["figures"]["status"] == "completed"
    assert m["stages"]["subharmonics"] == computed
    assert png.read_bytes() == drawn
