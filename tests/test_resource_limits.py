"""The reproducers of issue 15 decided at the study-file level: each is refused before computing,
in one line naming the right field (and, for sizes, the estimate)."""
from __future__ import annotations

import time

import pytest

from gearhbm.errors import ConfigError
from gearhbm.study.config import load_study, loads_study
from study_snippets import TWO_MESH_MODEL

BASE = TWO_MESH_MODEL + """[hbm]
harmonics = 3
time_points = 128
aft = "resolved"
[continuation]
start = 1.0
stop = 1.4
[figures]
enabled = false
"""


def refused(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        loads_study(text)
    assert "\n" not in str(info.value)
    return info.value


def with_keys(section: str, *lines: str) -> str:
    head = f"[{section}]\n"
    if head not in BASE:
        return BASE + head + "\n".join(lines) + "\n"
    return BASE.replace(head, head + "\n".join(lines) + "\n")


def test_base_is_valid():
    assert loads_study(BASE).hbm.harmonics == 3


SIZES = [
    (BASE.replace("harmonics = 3\ntime_points = 128", "harmonics = 1000000\ntime_points = 2000001"),
     "hbm.harmonics", "GB"),
    (BASE.replace("harmonics = 3", "harmonics = 9223372036854775807"), "hbm.harmonics", "GB"),
    (with_keys("hbm", "period_multiple = 1000000"), "hbm.period_multiple", "<= 3"),
    (with_keys("ni", "samples_per_period = 1000000000"), "ni.samples_per_period", "GB"),
    (with_keys("ni", "transient_periods = 1000000000000"), "ni.transient_periods", "steps"),
    (with_keys("ni", "record_periods = 1000000000000"), "ni.record_periods", "GB"),
    (with_keys("ni", "max_steps = 1000000000000"), "ni.max_steps", "steps"),
    (with_keys("stability", "steps = 1000000000000"), "stability.steps", "steps"),
    (with_keys("stability", "max_num_steps = 1000000000000"), "stability.max_num_steps", "steps"),
    (with_keys("stability", "threads = 1000000"), "stability.threads", "0..1024"),
    (with_keys("continuation", "max_newton = 1000000000"), "continuation.max_newton", "steps"),
    (with_keys("continuation", "max_steps = 1000000000000"), "continuation.max_steps", "GB"),
    (with_keys("continuation", "ds_max = 1e300"), "continuation.ds_max", "range"),
    (with_keys("continuation", "ds_min = 1e-300", "ds = 0.01"), "continuation.ds_min", ">= 1e-12"),
    (BASE.replace("start = 1.0", "start = 1e-300"), "continuation.start", "natural frequency"),
    (BASE.replace("stop = 1.4", "stop = 1e300"), "continuation.stop", "natural frequency"),
    (with_keys("subharmonics", "time_points = 1000000000"), "subharmonics.time_points", "GB"),
    (with_keys("ni", "") + "[verification]\nharmonics = 200\ntime_points = 100000000\n", "verification.time_points",
     "GB"),
]


@pytest.mark.parametrize("text,field,part", SIZES, ids=[s[1] for s in SIZES])
def test_sizes_refused_with_the_estimate(text, field, part):
    err = refused(text)
    assert err.field == field and part in err.valid, str(err)


def test_many_stiffness_harmonics_refused_fast():
    t = time.perf_counter()
    err = refused(BASE.replace("mesh1_stiffness = [[0.3, 0.0]]", "mesh1_stiffness = ["
                               + ", ".join(["[0.0001, 0.0]"] * 5000) + "]"))
    assert err.field == "model.mesh1_stiffness" and "at most" in err.valid
    assert time.perf_counter() - t < 2.0


@pytest.mark.parametrize("par,start,stop,field", [("kappa", 0.1, 1.5, "continuation.stop"),
                                                   ("b1", -1, 1.5, "continuation.start"),
                                                   ("W11", -1, 1.5, "continuation.start"),
                                                   ("C11", -1, 0.1, "continuation.start")])
def test_continuation_range_stays_physical(par, start, stop, field):
    err = refused(BASE.replace("start = 1.0\nstop = 1.4", f'parameter = "{par}"\nstart = {start}\nstop = {stop}\n'
                               "Lambda = 1.2"))
    assert err.field == field and "physical" in err.valid and "holds on [" in err.valid, str(err)


def test_physical_continuation_range_accepted():
    cfg = loads_study(BASE.replace("start = 1.0\nstop = 1.4", 'parameter = "kappa"\nstart = 0.1\nstop = 0.5\n'
                                   "Lambda = 1.2"))
    assert cfg.continuation.parameter == "kappa"


def test_right_field_named():
    assert refused(with_keys("ni", "harmonics = 1000000000")).field == "ni.harmonics"
    err = refused(BASE.replace("start = 1.0", 'parameter = "frobnicate"\nstart = 1.0'))
    assert err.field == "continuation.parameter"


def test_colliding_names_refused():
    err = refused(BASE.replace("enabled = false", 'enabled = false\nnames = {rms = "x", mean = "x"}'))
    assert err.field == "figures.names.mean"
    err = refused(BASE.replace("enabled = false", 'enabled = false\nnames = {mean = "RMS"}'))
    assert err.field == "figures.names.mean"
    err = refused(BASE + '[[cases]]\nname = "A"\n[[cases]]\nname = "a"\n')
    assert err.field == "cases[1].name" and "case" in err.valid


def test_negative_damping_matrix_refused():
    err = refused(BASE.replace("damping   = [[0.0537,", "damping   = [[-0.0537,"))
    assert err.field == "model.damping" and ">= 0" in err.valid


@pytest.mark.parametrize("data", [BASE.encode("utf-16"), bytes(range(256)) * 4, b"a = " + b"[" * 5000])
def test_unreadable_study_file_one_line(tmp_path, data):
    (tmp_path / "study.toml").write_bytes(data)
    with pytest.raises(ConfigError) as info:
        load_study(tmp_path)
    assert "\n" not in str(info.value)


def test_grid_validation_is_fast():
    text = BASE + "[grid]\nhbm.harmonics = {start = 3, stop = 42, num = 40}\nmodel.set.kappa = {start = 0.1, " \
        "stop = 0.3, num = 50}\n"
    t = time.perf_counter()
    cfg = loads_study(text)
    assert len(cfg.cases) == 2000
    assert time.perf_counter() - t < 6.0          # 6.7 s before the cases shared their parsed sections


def test_grid_product_counted_exactly():
    axes = "\n".join(f"model.set.f{i} = {{start = 0.01, stop = 0.02, num = 100000}}" for i in (1, 2)) + \
        "\nmodel.set.kappa = {start = 0.1, stop = 0.2, num = 100000}\n" \
        "continuation.ds = {start = 0.001, stop = 0.002, num = 100000}\n"
    err = refused(BASE + "[grid]\n" + axes)
    assert err.field == "grid" and "at most 100000" in err.valid


def test_maps_chart_step_bounded():
    text = BASE + '[grid]\nmodel.set.kappa = [0.1, 0.2]\n[maps]\nchart = "model.set.kappa"\nchart_step = 1e-300\n'
    assert refused(text).field == "maps.chart_step"


def test_bifurcation_and_lambda_windows():
    bif = BASE + "[bifurcation]\nstart = 0.5\nstop = 1.0\nstep = 0.01\nstart_from = \"rest\"\n"
    assert loads_study(bif).bifurcation.stop == 1.0
    assert refused(bif.replace("start = 0.5", "start = 1e-300")).field == "bifurcation.start"
    assert refused(bif + "transient_periods = 1000000000000\n").field == "bifurcation.transient_periods"
    assert refused(with_keys("ni", "start = 1.0", "stop = 1e300")).field == "ni.stop"


def test_nlp_counts_bounded(tmp_path):
    from gearhbm.study.optimization_schema import load_optimization
    text = BASE.replace("stop = 1.4", "stop = 2.0") + '[design]\nvariables = [{name = "phase", lower = 0.0, ' \
        'upper = 1.0}]\n[objective]\nband = [1.2, 1.8]\n[nlp]\nmax_iter = 1000000000\n'
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(ConfigError) as info:
        load_optimization(tmp_path)
    assert info.value.field == "nlp.max_iter" and "1..100000" in info.value.valid
