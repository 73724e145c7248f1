"""Study-file schema: every error names its field and range; normalization and round trip."""
from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gearhbm.study.config import StudyConfig, build_model, load_study, loads_study
from gearhbm.errors import ConfigError
from gearhbm.model.parameter_sets import load_parameter_set
from study_snippets import GEAR_PAIR_MODEL, TABLE1_GEARS, TWO_MESH_MODEL

REPO = Path(__file__).resolve().parents[1]
# Optimization studies ([design] section) are validated by gearhbm.optimize_cli (test_optimize.py).
STUDY_FILES = sorted(p for p in (REPO / "studies").glob("*/study.toml") if "[design]" not in p.read_text())

ONE_MESH = """
""" + GEAR_PAIR_MODEL + """[continuation]
start = 0.5
stop = 1.5
"""

PRESET = """
[model]
preset = "al-shyyab-kahraman-2005"
[continuation]
start = 0.2
stop = 2.6
"""

EXPLICIT_2 = "\n" + TWO_MESH_MODEL + """mesh_ratio = 1
[hbm]
harmonics = 3
time_points = 256
smoothing = 0.0
[continuation]
parameter = "Lambda"
start = 0.2
stop = 2.6
[ni]
sweep = "both"
step = 0.01
"""


def with_(base: str, extra: str) -> str:
    """Study text with `extra` lines merged into their sections (TOML forbids repeated tables)."""
    sections: dict = {}
    order = []
    cur = None
    for line in textwrap.dedent(base + "\n" + extra).splitlines():
        s = line.strip()
        if s.startswith("[") and not s.startswith("[["):
            cur = s
            if cur not in sections:
                sections[cur] = []
                order.append(cur)
            continue
        if s and cur is not None:
            key = s.split("=")[0].strip()
            sections[cur] = [x for x in sections[cur] if x.split("=")[0].strip() != key] + [s]
    return "\n".join(f"{h}\n" + "\n".join(sections[h]) for h in order) + "\n"


@pytest.mark.parametrize("path", STUDY_FILES, ids=[p.parent.name for p in STUDY_FILES])
def test_every_repository_study_validates(path):
    cfg = load_study(path)
    assert StudyConfig.from_dict(cfg.to_dict()) == cfg


def test_repository_has_the_fig02_study():
    assert any(p.parent.name == "fig02_frequency_response" for p in STUDY_FILES)
    cfg = load_study(REPO / "studies" / "fig02_frequency_response")
    assert (cfg.hbm.harmonics, cfg.hbm.time_points, cfg.hbm.smoothing) == (3, 512, 0.0)
    assert cfg.model.preset == "al-shyyab-kahraman-2005" and cfg.model.convention == "paper"
    assert cfg.ni is not None and cfg.ni.directions == ("up", "down")


def test_the_issue_example_keys_work_and_match_the_preset():
    cfg = loads_study(EXPLICIT_2)
    p = cfg.params()
    ref = load_parameter_set("al-shyyab-kahraman-2005")
    # The issue's numbers are the preset's, rounded to 4 digits.
    np.testing.assert_allclose(p.stiffness, ref.stiffness, atol=1e-4)
    np.testing.assert_allclose(p.force, ref.force, atol=1e-4)
    assert cfg.ni.start == 0.2 and cfg.ni.stop == 2.6     # defaults to the continuation range


@pytest.mark.parametrize("text", [ONE_MESH, PRESET, EXPLICIT_2])
def test_round_trip(text):
    cfg = loads_study(text)
    d = cfg.to_dict()
    assert StudyConfig.from_dict(d) == cfg
    assert StudyConfig.from_dict(json.loads(json.dumps(d))) == cfg

    def no_none(x):
        if isinstance(x, dict):
            return all(no_none(v) for v in x.values())
        if isinstance(x, list):
            return all(no_none(v) for v in x)
        return x is not None
    assert no_none(d)                                    # TOML has no null


def test_normalized_hash_ignores_spelling_not_values():
    a = loads_study(ONE_MESH)
    b = loads_study(with_(ONE_MESH.replace("[1.0]]", "[1]]"), "[hbm]\nharmonics = 3\n"))
    assert a.config_hash() == b.config_hash()            # 1 vs 1.0, a default written out
    c = loads_study(with_(ONE_MESH, "[hbm]\nharmonics = 4\n"))
    assert c.config_hash() != a.config_hash()
    assert c.section_hash("model") == a.section_hash("model")


def test_preset_overrides_and_dimensionless_values():
    base = loads_study(PRESET).params()
    cfg = loads_study(with_(PRESET, "[model.overrides]\ntorque = 150.0\n"))
    np.testing.assert_allclose(cfg.params().force, 1.5 * base.force)
    cfg = loads_study(with_(PRESET, "[model.dimensionless]\nforce = [0.1, 0.2]\nmesh2_stiffness = [[0.2, 0.0]]\n"))
    p = cfg.params()
    np.testing.assert_allclose(p.force, [0.1, 0.2])
    np.testing.assert_allclose(p.mesh_stiffness[:, 0, 0], [0.3, 0.2])
    np.testing.assert_allclose(p.stiffness, base.stiffness)
    phys = loads_study(with_(PRESET, "[model]\nconvention = \"physical\"\n")).params()
    assert phys.stiffness[0, 1] < 0 < base.stiffness[0, 1]


def test_gears_table_reproduces_the_preset():
    text = TABLE1_GEARS + '[model]\nconvention = "paper"\n[continuation]\nstart = 0.2\nstop = 2.6\n'
    cfg = loads_study(text)
    ref = load_parameter_set("al-shyyab-kahraman-2005")
    np.testing.assert_allclose(cfg.params().stiffness, ref.stiffness, rtol=1e-12)
    np.testing.assert_allclose(cfg.params().force, ref.force, rtol=1e-12)
    assert StudyConfig.from_dict(cfg.to_dict()) == cfg


def test_ni_grid_and_build_model():
    cfg = loads_study(with_(ONE_MESH, "[ni]\nstep = 0.1\n[hbm]\nsmoothing = 0.01\n"))
    g = cfg.ni.grid()
    assert g[0] == 0.5 and g[-1] == 1.5 and len(g) == 11
    assert build_model(cfg).smoothing == 0.01
    assert build_model(cfg, smoothing=0.0).smoothing == 0.0


# (text, field named by the error, fragment of the valid range / hint)
BAD = [
    # unknown keys and sections, with the closest suggestion
    (with_(ONE_MESH, "[hbm]\nharmonic = 3\n"), "hbm.harmonic", "did you mean 'harmonics'"),
    (with_(ONE_MESH, "[hbmm]\nharmonics = 3\n"), "hbmm", "did you mean 'hbm'"),
    (with_(ONE_MESH, "[continuation]\nstep = 0.1\n"), "continuation.step", "did you mean"),
    (with_(ONE_MESH, "[model]\nbacklsh = [1.0]\n"), "model.backlsh", "did you mean 'backlash'"),
    (with_(PRESET, "[model.overrides]\ntorq = 1.0\n"), "model.overrides.torq", "did you mean 'torque'"),
    (PRESET.replace("2005\"", "2006\""), "model.preset", "did you mean 'al-shyyab-kahraman-2005'"),
    # negative backlash
    (ONE_MESH.replace("backlash = [1.0]", "backlash = [-1.0]"), "model.backlash", "> 0"),
    (with_(PRESET, "[model.overrides]\nbacklash = [-3e-5, 3e-5]\n"), "model.overrides.backlash", "> 0"),
    (with_(PRESET, "[model.dimensionless]\nbacklash = [1.0, 0.0]\n"), "model.dimensionless.backlash", "> 0"),
    # Q < 2R + 1
    (with_(ONE_MESH, "[hbm]\nharmonics = 10\ntime_points = 16\n"), "hbm.time_points", ">= 21"),
    (with_(ONE_MESH, "[hbm]\nharmonics = 0\n"), "hbm.harmonics", ">= 1"),
    # a mesh stiffness that goes negative
    (ONE_MESH.replace("[[0.2, 0.0]]", "[[1.2, 0.0]]"), "model.mesh1_stiffness", "kappa_1(t) > 0"),
    (with_(PRESET, "[model.overrides]\nmesh1_stiffness = [[0.9, 0.6]]\n"), "model.overrides.mesh1_stiffness",
     "kappa_1(t) > 0"),
    (with_(PRESET, "[model.dimensionless]\nmesh2_stiffness = [[1.5, 0.0]]\n"),
     "model.dimensionless.mesh2_stiffness", "kappa_2(t) > 0"),
    # wrong types
    (with_(ONE_MESH, "[hbm]\ntime_points = \"256\"\n"), "hbm.time_points", "an integer"),
    (with_(ONE_MESH, "[hbm]\nharmonics = 3.0\n"), "hbm.harmonics", "an integer"),
    (with_(ONE_MESH, "[hbm]\nsmoothing = true\n"), "hbm.smoothing", "a number"),
    (ONE_MESH.replace("force = [0.1]", "force = [\"0.1\"]"), "model.force", "numbers"),
    (with_(ONE_MESH, "[stability]\njit = \"yes\"\n"), "stability.jit", "true or false"),
    (with_(ONE_MESH, "[continuation]\nstart = \"0.5\"\n"), "continuation.start", "a number"),
    (with_(ONE_MESH, "[figures]\nkinds = \"rms\"\n"), "figures.kinds", "a list"),
    (with_(ONE_MESH, "[study]\nname = 3\n"), "study.name", "a string"),
    ("hbm = 3\n" + ONE_MESH, "hbm", "a table"),
    # ranges
    (ONE_MESH.replace("stop = 1.5", "stop = 0.5"), "continuation.stop", "different from start = 0.5"),
    (ONE_MESH.replace("start = 0.5", "start = 0.0"), "continuation.start", "> 0"),
    (ONE_MESH.replace("start = 0.5", "start = inf"), "continuation.start", "finite"),
    (ONE_MESH.replace("start = 0.5\n", ""), "continuation.start", "required"),
    (with_(ONE_MESH, "[continuation]\nds = 0.5\n"), "continuation.ds", "0.05"),
    (with_(ONE_MESH, "[continuation]\ncorrector = \"newtn\"\n"), "continuation.corrector", "newton"),
    (with_(ONE_MESH, "[stability]\nsteps = 2\n"), "stability.steps", ">= 4"),
    (with_(ONE_MESH, "[stability]\nmethod = \"rk5\"\n"), "stability.method", "rk4"),
    (with_(ONE_MESH, "[ni]\nsweep = \"sideways\"\n"), "ni.sweep", "'both'"),
    (with_(ONE_MESH, "[ni]\nstep = -0.1\n"), "ni.step", "> 0"),
    (with_(ONE_MESH, "[ni]\nrtol = 0.5\n"), "ni.rtol", "1e-3"),
    (with_(ONE_MESH, "[ni]\nstart = 2.0\n"), "ni.stop", "> 2"),
    (with_(ONE_MESH, "[figures]\ndpi = 5\n"), "figures.dpi", ">= 20"),
    (with_(ONE_MESH, "[figures]\nkinds = [\"rms\", \"phase\"]\n"), "figures.kinds", "'rms'"),
    (with_(ONE_MESH, "[figures]\nnames = { rms = \"../x\" }\n"), "figures.names.rms", "file name"),
    (ONE_MESH.replace("stiffness = [[1.0]]", "stiffness = [[-1.0]]"), "model.stiffness", "> 0"),
    (with_(ONE_MESH, "[model]\nmesh_ratio = 0\n"), "model.mesh_ratio", "positive"),
    (with_(ONE_MESH, "[model]\nmesh2_stiffness = [[0.1, 0.0]]\n"), "model.mesh2_stiffness", "one mesh"),
    (with_(PRESET, "[model]\nconvention = \"physics\"\n"), "model.convention", "'physical'"),
    (with_(PRESET, "[model]\nforce = [0.1, 0.2]\n"), "model.force", "[model.dimensionless]"),
    (with_(PRESET, "[model]\nomega_c = -1.0\n"), "model.omega_c", "> 0"),
    (with_(PRESET, "[continuation]\nparameter = \"kapa\"\nLambda = 1.0\n"), "continuation.parameter", "kappa"),
    (with_(PRESET, "[continuation]\nparameter = \"kappa\"\n"), "continuation.Lambda", "fixed"),
    (with_(ONE_MESH, "[model]\nforce1_harmonics = [[0.1, 0.0], [0.1, 0.0]]\n[hbm]\nharmonics = 1\n"),
     "hbm.harmonics", ">= 2"),
    ("[model\n", "study.toml", "valid TOML"),
    ("[continuation]\nstart = 1.0\nstop = 2.0\n", "model", "preset"),
]


@pytest.mark.parametrize("text,field,fragment", BAD, ids=[b[1] + "-" + str(i) for i, b in enumerate(BAD)])
def test_bad_study_names_field_and_range(text, field, fragment):
    with pytest.raises(ConfigError) as info:
        loads_study(text)
    err = info.value
    assert err.field == field, str(err)
    assert fragment in str(err), str(err)
    assert "\n" not in str(err).strip()


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_study(tmp_path)
    assert "study.toml" in str(info.value)


def test_continuation_in_another_parameter():
    cfg = loads_study(with_(PRESET, "[continuation]\nparameter = \"kappa\"\nstart = 0.1\nstop = 0.4\n"
                                    "Lambda = 1.2\n[ni]\nstart = 0.5\nstop = 1.0\n"))
    assert cfg.continuation.Lambda == 1.2
    assert StudyConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError) as info:
        loads_study(with_(PRESET, "[continuation]\nparameter = \"kappa\"\nstart = 0.1\nstop = 0.4\n"
                                  "Lambda = 1.2\n[ni]\nstep = 0.1\n"))
    assert info.value.field == "ni.start"


def test_every_key_is_documented():
    from gearhbm.study import config as c
    doc = (REPO / "docs" / "study_file.md").read_text()
    keys = {"study": c.StudySection.KEYS, "model": c.DIMENSIONLESS_KEYS + c.ModelSection.PRESET_KEYS,
            "gears": c.GEAR_KEYS, "hbm": c.HbmSection.KEYS, "continuation": c.ContinuationSection.ALL_KEYS,
            "stability": c.StabilitySection.ALL_KEYS, "ni": c.NiSection.ALL_KEYS, "figures": c.FiguresSection.KEYS}
    missing = [f"{s}.{k}" for s, ks in keys.items() for k in ks if f"`{k}`" not in doc]
    assert not missing, f"keys missing from docs/study_file.md: {missing}"
