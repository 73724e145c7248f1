"""The case list of a multi-case study: ``[[cases]]`` patches and ``[grid]`` axes.

A study with ``[[cases]]`` (or a ``[grid]``) is a base study plus, per case, a *patch*: nested
tables that replace values of the base (``model.overrides.torque = 50.0``,
``model.set = {kappa = 0.1}``, ``ni = false``). Every case is validated as a full study before
anything runs.
"""
from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass

import numpy as np

from gearhbm.validation import check_keys, integer, is_number, number
from gearhbm.errors import ConfigError
from gearhbm.study.schema import Key

CASE_FIELDS = (
    Key("name", "string", None, "1-64 characters `A-Z a-z 0-9 _ . + = -`, unique; the results folder is "
        "`results/case_<name>/`", default_doc="`case<i>`"),
    Key("label", "string", None, "legend label in the overlaid figures", default_doc="the name"))
CASE_KEYS = tuple(k.name for k in CASE_FIELDS)
# Sections a case may change (a deep patch of the base study); figures and [study] are shared.
CASE_SECTIONS = ("model", "gears", "hbm", "continuation", "stability", "ni")
_NAME = re.compile(r"^[A-Za-z0-9_.+=-]{1,64}$")

# --- the case list ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One case: its name (folder results/case_<name>), legend label, patch and full config."""

    name: str
    label: str
    patch: dict
    config: object                   # StudyConfig of the case (no cases of its own)

    @property
    def folder(self) -> str:
        return f"results/case_{self.name}"

    @property
    def stage(self) -> str:
        return f"case:{self.name}"

    def config_hash(self) -> str:
        """Hash of everything the case's results depend on (not its name, label or figures)."""
        return self.config.section_hash("model", "hbm", "continuation", "stability", "ni")


def _merge(base: dict, patch: dict) -> dict:
    """Deep merge: tables merge key by key, any other value replaces; ``false`` drops a section."""
    out = dict(base)
    for k, v in patch.items():
        if v is False and k == "ni":
            out.pop(k, None)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _check_patch(where: str, patch: dict) -> None:
    check_keys(where, patch, CASE_KEYS + CASE_SECTIONS)
    for k, v in patch.items():
        if k in CASE_SECTIONS and not isinstance(v, dict) and not (k == "ni" and v is False):
            raise ConfigError(f"{where}.{k}", v, "a table of keys to change" +
                              (" (or false: no NI for this case)" if k == "ni" else ""))


RANGE_KEYS = ("start", "stop", "num", "step")
RANDOM_KINDS = ("uniform", "normal")
# Top-level [grid] keys: random sampling, not axes.
GRID_FIELDS = (
    Key("samples", "integer", None, "N joint random draws of the random axes (required with a random axis, "
        "not allowed without one)", ge=1, le=100_000, default_doc="none"),
    Key("seed", "integer", 0, "seed of numpy's PCG64 generator for the draws", ge=0))
GRID_OPTIONS = tuple(k.name for k in GRID_FIELDS)
MAX_CASES = 100_000


def _clean_number(v):
    """12 significant digits: range and sample values print (and hash) the same everywhere."""
    return v if isinstance(v, int) and not isinstance(v, bool) else float(f"{float(v):.12g}")


def _is_range(v) -> bool:
    return isinstance(v, dict) and bool(v) and set(v) <= set(RANGE_KEYS) and all(map(is_number, v.values()))


def _is_random(v) -> bool:
    return isinstance(v, dict) and len(v) == 1 and next(iter(v)) in RANDOM_KINDS


def _range_values(where: str, spec: dict) -> list:
    """{start, stop, num} (both ends, evenly spaced) or {start, stop, step} as a list of values."""
    if "start" not in spec or "stop" not in spec or ("num" in spec) == ("step" in spec):
        raise ConfigError(where, spec, "a range {start, stop, num} or {start, stop, step} (exactly one of num, step)")
    a, b = number(f"{where}.start", spec["start"]), number(f"{where}.stop", spec["stop"])
    if "num" in spec:
        n = integer(f"{where}.num", spec["num"], ge=1, le=MAX_CASES)
        if n == 1 and a != b:
            raise ConfigError(f"{where}.num", n, ">= 2 when start != stop")
        vals = np.linspace(a, b, n) if n > 1 else np.array([a])
    else:
        step = number(f"{where}.step", spec["step"], gt=0)
        if b < a:
            raise ConfigError(f"{where}.stop", b, f">= start = {a:g}")
        n = int(np.floor((b - a) / step + 1e-9)) + 1
        if n > MAX_CASES:
            raise ConfigError(f"{where}.step", step, f"a step giving at most {MAX_CASES} values")
        vals = a + step * np.arange(n)
    ints = all(isinstance(spec[k], int) for k in spec if k != "num")
    return [int(round(v)) if ints else _clean_number(v) for v in vals]


def _random_spec(where: str, spec: dict) -> tuple:
    kind, pair = next(iter(spec.items()))
    if not (isinstance(pair, list) and len(pair) == 2 and all(map(is_number, pair))):
        raise ConfigError(f"{where}.{kind}", pair, "[low, high]" if kind == "uniform" else "[mean, std]")
    lo, hi = float(pair[0]), float(pair[1])
    if kind == "uniform" and not hi > lo:
        raise ConfigError(f"{where}.uniform", pair, "[low, high] with high > low")
    if kind == "normal":
        number(f"{where}.normal[1]", hi, ge=0)
    return kind, lo, hi


def _grid_axes(grid: dict, prefix: str = "") -> list[tuple[str, object]]:
    """[(dotted path, values or random spec)]: every leaf of [grid] is an axis.

    A leaf is a list of values, a range table {start, stop, num | step}, or a random table
    {uniform = [low, high]} / {normal = [mean, std]} drawn `grid.samples` times.
    """
    axes = []
    for k, v in grid.items():
        path = f"{prefix}.{k}" if prefix else k
        if not prefix and k in GRID_OPTIONS:
            continue
        if _is_range(v):
            axes.append((path, _range_values(f"grid.{path}", v)))
        elif _is_random(v):
            axes.append((path, _random_spec(f"grid.{path}", v)))
        elif isinstance(v, dict):
            axes += _grid_axes(v, path)
        elif isinstance(v, list) and v:
            axes.append((path, v))
        else:
            raise ConfigError(f"grid.{path}", v, "a non-empty list of values, a range {start, stop, num} or "
                              "{start, stop, step}, or a random draw {uniform = [low, high]} or "
                              "{normal = [mean, std]} (one case per value)")
    return axes


def _samples(grid: dict, random_axes) -> list[dict]:
    """Joint random draws of the random axes: `samples` points from numpy's PCG64 with `seed`."""
    if not random_axes:
        if "samples" in grid or "seed" in grid:
            raise ConfigError("grid.samples", grid.get("samples", grid.get("seed")),
                              "absent unless an axis is random ({uniform = [low, high]} or {normal = [mean, std]})")
        return [{}]
    if "samples" not in grid:
        raise ConfigError("grid.samples", None, "an integer >= 1 (the number of random draws)")
    n = integer("grid.samples", grid["samples"], ge=1, le=MAX_CASES)
    rng = np.random.default_rng(integer("grid.seed", grid.get("seed", 0), ge=0))
    draws = {}
    for path, (kind, a, b) in random_axes:
        vals = rng.uniform(a, b, n) if kind == "uniform" else rng.normal(a, b, n)
        draws[path] = [_clean_number(v) for v in vals]
    return [{path: vals[j] for path, vals in draws.items()} for j in range(n)]


def _nested(path: str, value) -> dict:
    d = value
    for part in reversed(path.split(".")):
        d = {part: d}
    return d


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v).replace(" ", "")


def grid_patches(grid: dict) -> list[dict]:
    """One patch per point of the product of the [grid] axes (and random draws), named by its values."""
    axes = _grid_axes(grid)
    fixed = [(p, v) for p, v in axes if isinstance(v, list)]
    random_axes = [(p, v) for p, v in axes if not isinstance(v, list)]
    draws = _samples(grid, random_axes)
    total = len(draws) * math.prod(len(v) for _, v in fixed)      # exact (no int64 overflow)
    if total > MAX_CASES:
        raise ConfigError("grid", f"{total} cases", f"at most {MAX_CASES} cases")
    width = len(str(len(draws)))
    out = []
    for values in itertools.product(*(vals for _, vals in fixed)):
        for j, draw in enumerate(draws):
            patch: dict = {}
            parts = []
            for path, v in list(zip((p for p, _ in fixed), values)) + list(draw.items()):
                patch = _merge(patch, _nested(path, v))
                parts.append(f"{path.split('.')[-1]}={_value_text(v)}")
            # Sampled values are in the label; the name holds the fixed values and the draw number.
            named = parts[:len(fixed)] + ([f"sample={j + 1:0{width}d}"] if random_axes else [])
            name = re.sub(r"[^A-Za-z0-9_.+=-]", "_", "_".join(named))[:64]
            out.append({"name": name, "label": ", ".join(parts), **patch})
    return out


def build_cases(base: dict, specs, grid: dict, validate) -> tuple:
    """Validated Case records of [[cases]] then [grid] (ConfigError names the case and field).

    `validate` turns a study dict into its config (``StudyConfig.from_dict``).
    """
    if not isinstance(specs, (list, tuple)) or not all(isinstance(c, dict) for c in specs):
        raise ConfigError("cases", specs, "a list of tables ([[cases]])")
    patches = [dict(c) for c in specs] + (grid_patches(grid) if grid else [])
    if not patches:
        raise ConfigError("cases", [], "at least one case")
    cases, seen = [], set()
    for i, patch in enumerate(patches):
        where = f"cases[{i}]"
        _check_patch(where, patch)
        name = patch.get("name", f"case{i + 1}")
        if not isinstance(name, str) or not _NAME.match(name):
            raise ConfigError(f"{where}.name", name, "1-64 characters from A-Z a-z 0-9 _ . + = -")
        if name.lower() in seen:     # A and a are one folder on case-insensitive filesystems
            raise ConfigError(f"{where}.name", name, "a name no other case has (ignoring upper and lower case)")
        seen.add(name.lower())
        label = patch.get("label", name)
        if not isinstance(label, str):
            raise ConfigError(f"{where}.label", label, "a string (the legend text)")
        body = {k: v for k, v in patch.items() if k not in CASE_KEYS}
        merged = _merge(base, body)
        if "gears" in body and "preset" in merged.get("model", {}):
            raise ConfigError(f"{where}.gears", body["gears"], "absent when the base model is a preset "
                              "(change model.overrides instead)")
        try:
            cfg = validate(merged)
        except ConfigError as err:
            raise ConfigError(f"cases[{name}].{err.field}", err.value, err.valid) from None
        cases.append(Case(name=name, label=label, patch=body, config=cfg))
    return tuple(cases)


def _leaves(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for k, v in d.items():
        path = f"{prefix}.{k}" if prefix else k
        out += _leaves(v, path) if isinstance(v, dict) else [(path, v)]
    return out


def case_axes(cases) -> list[str]:
    """Dotted paths that some case patches (the summary's axis columns), in order of appearance."""
    return list(dict.fromkeys(p for c in cases for p, _ in _leaves(c.patch)))


def axis_values(case) -> dict:
    """{path: value} of a case's patch; lists and booleans as text (one CSV cell)."""
    out = {}
    for path, v in _leaves(case.patch):
        out[path] = v if isinstance(v, (int, float)) and not isinstance(v, bool) else \
            json.dumps(v, separators=(",", ":"))
    return out
