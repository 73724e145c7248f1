"""A [train] study file: parsed, refused with the field named, and run to the numbers of [gears]."""

import numpy as np
import pytest

from gearhbm.errors import ConfigError
from gearhbm.io import read_csv
from gearhbm.model.parameter_sets import trains
from gearhbm.study.config import StudyConfig, loads_study
from gearhbm.study.runner import run_study
from study_snippets import TABLE1_GEARS, coarse_numerics, write

PAPER_TRAIN = trains.toml_snippet("al-shyyab-kahraman-2005")

# The same train as a [gears] table (Table 1), reduced with the physical convention.
PAPER_GEARS = '[model]\nconvention = "physical"\n\n' + TABLE1_GEARS


def test_train_study_parses_and_normalizes():
    cfg = loads_study(PAPER_TRAIN + coarse_numerics())
    assert cfg.model.source == "train"
    d = cfg.to_dict()
    assert d["model"] == {"convention": "physical"} and d["train"]["input_gear"] == "g1"
    assert StudyConfig.from_dict(d) == cfg
    preset = loads_study('[train]\npreset = "al-shyyab-kahraman-2005"\n' + coarse_numerics())
    assert np.array_equal(preset.params().stiffness, cfg.params().stiffness)
    assert preset.to_dict()["train"] == {"preset": "al-shyyab-kahraman-2005"}
    half = loads_study('[train]\npreset = "al-shyyab-kahraman-2005"\ninput_torque = 50.0\n' + coarse_numerics())
    assert np.allclose(half.params().force, cfg.params().force / 2, rtol=1e-14)


@pytest.mark.parametrize("text, field", [
    ('[model]\nconvention = "paper"\n' + PAPER_TRAIN, "model.convention"),
    (PAPER_TRAIN.replace("teeth = 40", "teeth = 0", 1), "train.gears[1].teeth"),
    (PAPER_TRAIN.replace('gears = ["g3", "g4"]', 'gears = ["g2", "g3"]'), "train.meshes[1].gears"),
    (PAPER_TRAIN.replace('gears = ["g3", "g4"]', 'gears = ["g3", "g5"]'), "train.meshes[1].gears"),
    (PAPER_TRAIN.replace('gears = ["g4"]', 'gears = []'), "train.shafts[2].gears"),
    (PAPER_TRAIN.replace("stiffness = 500000000.0", "stifness = 5e8"), "train.meshes[0].stifness"),
    (PAPER_TRAIN.replace("[[train.gears]]\nname = \"g1\"", "[[train.gears]]\nname = \"g1\"\ncolour = 1"),
     "train.gears[0].colour"),
    ('[train]\npreset = "paper"\n', "train.preset"),
    ('[train]\ninput_gear = "g1"\n', "train.characteristic_length"),
    (PAPER_TRAIN + "\n[gears]\ntorque = 1.0\n", "gears"),
])
def test_bad_train_tables_are_refused_naming_the_field(text, field):
    with pytest.raises(ConfigError) as err:
        loads_study(text + coarse_numerics())
    assert err.value.field == field, str(err.value)


def test_a_gear_on_no_shaft_is_refused():
    text = PAPER_TRAIN.replace('[[train.shafts]]\nname = "output"\ngears = ["g4"]\ndamping = 0.0\n', "")
    with pytest.raises(ConfigError) as err:
        loads_study(text + coarse_numerics())
    assert err.value.field == "train.gears[3]"


def test_train_study_runs_to_the_numbers_of_the_gears_study(tmp_path):
    numerics = coarse_numerics(stop=1.2)
    a = write(tmp_path / "train", PAPER_TRAIN + numerics)
    b = write(tmp_path / "gears", PAPER_GEARS + numerics)
    for d in (a, b):
        assert run_study(d, only="hbm", progress=False)["status"] == "completed"
    ta, tb = read_csv(a / "results/branch.csv"), read_csv(b / "results/branch.csv")
    # The [train] branch has every column of the [gears] one, plus its engineering columns.
    engineering = [c for c in ta if c not in tb]
    assert [c for c in ta if c in tb] == list(tb)
    assert {"input_rpm", "f_mesh1_Hz", "F1_peak_N", "dynamic_factor1", "dte2_um"} <= set(engineering)
    for l in (1, 2):             # the mean mesh force is the static one, so the peak is at least that
        assert np.min(np.asarray(ta[f"dynamic_factor{l}"], float)) >= 1 - 1e-9
    assert len(ta["Lambda"]) > 10
    for col in tb:
        if not all(isinstance(v, (int, float)) for v in tb[col]):
            assert list(ta[col]) == list(tb[col]), col           # contact labels, stability flags
            continue
        x, y = np.asarray(ta[col], dtype=float), np.asarray(tb[col], dtype=float)
        assert x.shape == y.shape, col
        scale = max(np.nanmax(np.abs(y)), 1e-300) if np.any(np.isfinite(y)) else 1.0
        if col == "liouville_error":        # a rounding-error measure: its digits are noise
            scale = 1.0
        assert np.allclose(x, y, rtol=0, atol=1e-9 * scale, equal_nan=True), col


BAD_VALUES = [-1, 0, 1e300, "three", True, [1, 2], {"a": 1}, float("nan"), [], ["g1", "g1"], [[1, 2, 3]], 2.5]


def _train_variants():
    import copy
    import tomllib
    base = tomllib.loads(PAPER_TRAIN)["train"]
    out = []
    for key in base:
        if key in ("gears", "shafts", "meshes"):
            for i, item in enumerate(base[key]):
                for k in list(item) + ["stiffness", "between", "contact_ratio", "module"]:
                    out += [(f"{key}[{i}].{k}", (key, i, k, bad)) for bad in BAD_VALUES]
        else:
            out += [(key, (key, None, None, bad)) for bad in BAD_VALUES]
    variants = []
    for label, (key, i, k, bad) in out:
        d = copy.deepcopy(base)
        if i is None:
            d[key] = bad
        else:
            d[key][i][k] = bad
        variants.append((label, d))
    return variants


def test_fuzzed_train_tables_are_refused_in_one_line_or_accepted():
    """Every bad value in every key of every part: a one-line ConfigError naming a train field
    (or the model it would build), never another exception."""
    from gearhbm.study.config import StudyConfig
    import tomllib
    numerics = tomllib.loads(coarse_numerics())
    refused = 0
    for label, d in _train_variants():
        try:
            StudyConfig.from_dict({"train": d, **numerics})
        except ConfigError as err:
            refused += 1
            assert "\n" not in str(err), (label, str(err))
            assert err.field.startswith(("train", "model", "continuation", "hbm")), (label, str(err))
    assert refused > 300


REDUCER_NUMERICS = coarse_numerics(0.6).replace("harmonics = 2", "harmonics = 27").replace(
    "time_points = 64", "time_points = 256")


@pytest.mark.parametrize("name, n", [("three-stage-reducer", 3), ("three-stage-reducer-flexible", 4)])
def test_general_train_studies_parse(name, n):
    cfg = loads_study(trains.toml_snippet(name) + REDUCER_NUMERICS)
    assert cfg.params().n_mesh == n
    preset = loads_study(f'[train]\npreset = "{name}"\n' + REDUCER_NUMERICS).params()
    assert np.array_equal(preset.stiffness, cfg.params().stiffness)


def test_a_train_grid_reports_the_peak_dynamic_factor_of_every_mesh(tmp_path):
    text = PAPER_TRAIN + coarse_numerics(stop=1.2) + """
[[cases]]
name = "R2"

[[cases]]
name = "R3"
hbm.harmonics = 3
"""
    d = write(tmp_path / "grid", text)
    run_study(d, progress=False, figures=False)
    rows = read_csv(d / "results/summary.csv")
    for l in (1, 2):
        peaks = np.asarray(rows[f"dynamic_factor{l}_peak"], float)
        assert peaks.shape == (2,) and np.all(peaks >= 1)
        assert np.all(np.asarray(rows[f"dynamic_factor{l}_peak_stable"], float) <= peaks)
