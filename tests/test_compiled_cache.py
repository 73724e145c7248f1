"""The persistent compiled-function cache (gearhbm.compiled) and the Floquet kernels that use it.

Every test points GEARHBM_CACHE_DIR at its own temporary folder (never the user's cache).
"""
import json
import multiprocessing
import os

import casadi as ca
import numpy as np
import pytest

from gearhbm import caches, compiled
from gearhbm.cli import main as cli_main
from gearhbm.model.equations import GearTrainModel
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.numerics import monodromy
from gearhbm.numerics.floquet import Floquet, FloquetOptions

R = 2


@pytest.fixture
def cache(tmp_path, monkeypatch):
    caches.clear("floquet")        # earlier kernels record their usage where they came from, not here
    monkeypatch.setenv(compiled.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(compiled.CACHE_SWITCH_ENV, raising=False)
    yield tmp_path / "cache"
    caches.clear("floquet")


def small_function():
    x = ca.SX.sym("x", 3)
    return ca.Function("small_fn", [x], [ca.fmax(x, 0.5) * ca.sin(x) / 3])


STRUCT = {"test": "small", "n": 3}


def entries(folder):
    d = folder / "compiled"
    return sorted(p.name for p in d.iterdir()) if d.is_dir() else []


def test_store_load_and_same_numbers(cache):
    x = np.array([0.1, 0.7, -2.0])
    ref = np.array(small_function()(x))
    f, _, loaded = compiled.load_or_compile(small_function, "small_fn", STRUCT)
    assert not loaded and np.array_equal(np.array(f(x)), ref)
    names = entries(cache)
    assert len(names) == 2 and any(n.endswith(".so") for n in names)
    g, _, loaded = compiled.load_or_compile(small_function, "small_fn", STRUCT)
    assert loaded and np.array_equal(np.array(g(x)), ref)
    assert compiled.load("small_fn", {**STRUCT, "n": 4}) is None       # another structure


def test_corrupt_or_foreign_entries_are_rebuilt(cache):
    compiled.load_or_compile(small_function, "small_fn", STRUCT)
    folder = cache / "compiled"
    lib = next(folder.glob("*.so"))
    lib.write_bytes(b"not a library")
    assert compiled.load("small_fn", STRUCT) is None                     # digest mismatch
    f, _, loaded = compiled.load_or_compile(small_function, "small_fn", STRUCT)
    assert not loaded and compiled.load("small_fn", STRUCT) is not None
    header = next(folder.glob("*.json"))
    meta = json.loads(header.read_text())
    meta["key"]["casadi"] = "0.0.0"                                      # a foreign key
    header.write_text(json.dumps(meta))
    assert compiled.load("small_fn", STRUCT) is None
    header.write_text("{ truncated")
    assert compiled.load("small_fn", STRUCT) is None
    assert compiled.load_or_compile(small_function, "small_fn", STRUCT)[2] is False


def test_cache_off_stores_nothing(cache, monkeypatch):
    monkeypatch.setenv(compiled.CACHE_SWITCH_ENV, "off")
    f, _, loaded = compiled.load_or_compile(small_function, "small_fn", STRUCT)
    assert not loaded and entries(cache) == []
    assert float(f(np.array([1.0, 1.0, 1.0]))[0]) == float(small_function()(np.ones(3))[0])


def _fill(folder):
    os.environ[compiled.CACHE_DIR_ENV] = folder
    f, _, _ = compiled.load_or_compile(small_function, "small_fn", STRUCT)
    return float(f(np.array([0.3, 0.9, 1.5]))[1])


def test_processes_filling_the_cache_at_once(cache):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(3) as pool:
        vals = pool.map(_fill, [str(cache)] * 3)
    assert len(set(vals)) == 1
    names = entries(cache)
    assert sum(n.endswith(".json") for n in names) == 1 and sum(n.endswith(".so") for n in names) == 1
    assert not [n for n in names if n.startswith(".")]                   # no temporary left
    assert compiled.load("small_fn", STRUCT) is not None


def orbit_and_P():
    model = GearTrainModel(load_parameter_set("al-shyyab-kahraman-2005"))
    nc = 2 * R + 1
    x = np.zeros(2 * nc)
    x[[0, 1, 3]] = [1.0, 0.8, 0.1]           # crosses both clearances
    x[[nc, nc + 1, nc + 2]] = [1.05, 0.3, 0.1]
    return model, x, [model.P(lam) for lam in (1.3, 0.15)]    # 0.15: a refined level too


def multipliers(model, x, Ps):
    F = Floquet(model, R, options=FloquetOptions(steps=64))
    return [F.analyse(x, P).multipliers for P in Ps] + \
        [r.multipliers for r in F.analyse_batch(np.repeat(x[None], 3, 0), np.array([Ps[0]] * 3), threads=2)]


def test_floquet_identical_with_empty_warm_and_no_cache(cache, monkeypatch):
    model, x, Ps = orbit_and_P()
    monkeypatch.setenv(monodromy.COMPILE_ENV, "never")
    interpreted = multipliers(model, x, Ps)
    caches.clear("floquet")
    monkeypatch.setenv(monodromy.COMPILE_ENV, "eager")
    empty = multipliers(model, x, Ps)
    assert sum(n.endswith(".json") for n in entries(cache)) == 2          # levels 0 and one refined
    caches.clear("floquet")
    monkeypatch.setenv(monodromy.COMPILE_ENV, "auto")
    warm = multipliers(model, x, Ps)
    F = Floquet(model, R, options=FloquetOptions(steps=64))
    assert F.function.class_name() == "External"                         # loaded, not rebuilt
    caches.clear("floquet")
    monkeypatch.setenv(compiled.CACHE_SWITCH_ENV, "off")
    monkeypatch.setenv(monodromy.COMPILE_ENV, "eager")
    none = multipliers(model, x, Ps)
    for a, b, c, d in zip(interpreted, empty, warm, none):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(b, c)
        np.testing.assert_array_equal(c, d)


def test_kernel_compiles_once_interpreting_costs_a_compile(cache, monkeypatch):
    monkeypatch.setenv(monodromy.COMPILE_ENV, "auto")
    model, x, Ps = orbit_and_P()
    F = Floquet(model, R, options=FloquetOptions(steps=64))
    assert F.function.class_name() != "External"                         # empty cache: interpreted
    before = F.analyse(x, Ps[0]).multipliers
    monodromy.kernel(model.shape, R, 1, FloquetOptions(steps=64), F.slope).charge(1e9)
    assert F.function.class_name() == "External"
    np.testing.assert_array_equal(F.analyse(x, Ps[0]).multipliers, before)
    assert Floquet(model, R, options=FloquetOptions(steps=64, jit=False)).function.class_name() != "External"


def test_cli_cache_info_and_clear(cache, capsys):
    compiled.load_or_compile(small_function, "small_fn", STRUCT)
    assert cli_main(["cache", "info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["entries"] == 1 and d["directory"] == str(cache) and d["functions"] == {"small_fn": 1}
    assert cli_main(["cache", "clear"]) == 0
    assert "removed 2 files" in capsys.readouterr().out
    assert compiled.info()["entries"] == 0


def test_cache_dir_defaults(monkeypatch, tmp_path):
    monkeypatch.delenv(compiled.CACHE_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compiled.cache_dir() == tmp_path / "gearhbm"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert str(compiled.cache_dir()).endswith(os.path.join(".cache", "gearhbm"))


def test_interpreted_time_is_summed_over_processes(cache, monkeypatch):
    monkeypatch.setenv(monodromy.COMPILE_ENV, "auto")
    model, x, Ps = orbit_and_P()
    opts = FloquetOptions(steps=64)
    F = Floquet(model, R, options=opts)
    k = monodromy.kernel(model.shape, R, 1, opts, F.slope)
    assert k.compiled is None
    k.charge(0.6 * monodromy.expected_compile_seconds())
    monodromy.clear_cache()              # records the time, as at the end of a process
    assert compiled.interpreted_seconds(monodromy.RK4_NAME, k.structure) > 0
    k2 = monodromy.kernel(model.shape, R, 1, opts, F.slope)
    assert k2.compiled is None and k2.spent >= 0.6 * monodromy.expected_compile_seconds()
    k2.charge(0.6 * monodromy.expected_compile_seconds())     # a second "process" pays the rest
    assert k2.compiled is not None


def test_clearing_through_the_registry_is_the_module_clear():
    """caches.clear("floquet") does what monodromy.clear_cache does: build times go with the functions."""
    from gearhbm import caches
    from gearhbm.numerics import monodromy
    monodromy.BUILD_SECONDS["probe"] = 1.0
    caches.clear("floquet")
    assert "probe" not in monodromy.BUILD_SECONDS and caches.sizes()["floquet"] == 0
