"""The study-file reference, generated from the key declarations: docs tables and JSON Schema.

``docs/study_file.md`` holds one generated table per block ``<!-- keys: ID -->`` ...
``<!-- /keys -->``; :func:`render_docs` refills them (a test checks the committed file is
current). :func:`json_schema` is the JSON Schema of ``study.toml`` that ``gearhbm schema``
prints, for editors (taplo / Even Better TOML) to validate study files as they are typed.

    python -m gearhbm.study.reference --write-docs docs/study_file.md   # regenerate the tables
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from gearhbm.study import optimization_schema as opt
from gearhbm.study.config import SECTIONS
from gearhbm.study.grid import CASE_FIELDS, CASE_SECTIONS, GRID_FIELDS
from gearhbm.study.maps import MapsSection
from gearhbm.study.model_section import (CONVERTED, DIMENSIONLESS, EXPLICIT, GEARS, STIFFNESS_TABLE, TRAIN, TRAIN_GEAR,
                                         TRAIN_MESH, TRAIN_PART_NAMES, TRAIN_PARTS, TRAIN_SHAFT)
from gearhbm.study.schema import plain
from gearhbm.study.sections import (BifurcationSection, ContinuationSection, FiguresSection, HbmSection,
                                    NiSection, RunSection, StabilitySection, StudySection,
                                    SubharmonicsSection, VerificationSection)

# id of a docs block -> the keys its table lists
TABLES = {
    "study": StudySection.FIELDS, "model": EXPLICIT, "stiffness_table": STIFFNESS_TABLE,
    "model_converted": CONVERTED, "gears": GEARS, "train": TRAIN, "train_gear": TRAIN_GEAR,
    "train_shaft": TRAIN_SHAFT, "train_mesh": TRAIN_MESH, "hbm": HbmSection.FIELDS,
    "continuation": ContinuationSection.FIELDS, "continuation_options": ContinuationSection.OPTIONS,
    "stability": StabilitySection.FIELDS, "stability_options": StabilitySection.OPTIONS,
    "ni": NiSection.FIELDS, "ni_options": NiSection.OPTIONS, "figures": FiguresSection.FIELDS,
    "verification": VerificationSection.FIELDS, "subharmonics": SubharmonicsSection.FIELDS,
    "cases": CASE_FIELDS, "grid": GRID_FIELDS, "maps": MapsSection.FIELDS, "bifurcation": BifurcationSection.FIELDS,
    "run": RunSection.FIELDS,
    "design": opt.DESIGN, "design_variable": opt.VARIABLE, "objective": opt.OBJECTIVE, "nlp": opt.NLP,
    "optimization_grid": opt.GRID,
}
_BLOCK = re.compile(r"(<!-- keys: (\w+) -->\n)(.*?)(<!-- /keys -->)", re.S)
_TYPES = {"integer": "integer", "number": "number", "string": "string", "boolean": "bool", "list": "list",
          "table": "table", "any": "any"}


# --- docs tables ---------------------------------------------------------------------------------
def toml_text(value) -> str:
    """A default as it is written in TOML (``1e-6``, ``true``, ``"png"``, ``["a", "b"]``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return re.sub(r"e([+-])0(\d)", r"e\g<1>\2", repr(value)).replace("e+", "e")
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(x) for x in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_text(x)}" for k, x in value.items()) + "}"
    return str(value)


def _valid_text(key) -> str:
    if key.valid_doc is not None:
        return key.valid_doc
    if key.choices:
        return ", ".join(f"`{c}`" for c in key.choices)
    b = {n: getattr(key, n) for n in ("gt", "ge", "lt", "le") if getattr(key, n) is not None}
    if any(callable(x) for x in b.values()):
        return ""
    if key.type == "integer" and set(b) == {"ge", "le"}:
        return f"{b['ge']}..{b['le']}"
    if set(b) == {"gt", "lt"}:
        return f"({b['gt']:g}, {b['lt']:g})"
    ops = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    return ", ".join(f"{ops[n]} {x:g}" for n, x in b.items())


def _default_text(key) -> str:
    if key.default_doc is not None:
        return key.default_doc
    if key.required is not None:
        return "required"
    return "" if key.default is None else f"`{toml_text(key.default)}`"


def key_table(keys) -> str:
    """The markdown table of a declaration: key, type, default, valid range, meaning."""
    rows = ["| key | type | default | valid | meaning |", "| --- | --- | --- | --- | --- |"]
    for k in keys:
        rows.append(f"| `{k.name}` | {k.type_doc or _TYPES[k.type]} | {_default_text(k)} | {_valid_text(k)} "
                    f"| {k.doc} |")
    return "\n".join(rows) + "\n"


def render_docs(text: str) -> str:
    """`text` with every ``<!-- keys: ID -->`` block refilled from the declarations."""
    def fill(m):
        if m.group(2) not in TABLES:
            raise KeyError(f"docs block {m.group(2)!r} names no declared section ({', '.join(TABLES)})")
        return m.group(1) + key_table(TABLES[m.group(2)]) + m.group(4)
    return _BLOCK.sub(fill, text)


def documented_blocks(text: str) -> list[str]:
    """The ids of the generated blocks in `text`."""
    return [m.group(2) for m in _BLOCK.finditer(text)]


# --- JSON Schema -----------------------------------------------------------------------------------
def key_schema(key) -> dict:
    """JSON Schema of one key."""
    base = {"integer": {"type": "integer"}, "number": {"type": "number"}, "string": {"type": "string"},
            "boolean": {"type": "boolean"}, "list": {"type": "array"}, "table": {"type": "object"},
            "any": {}}[key.type]
    out = dict(key.json) if key.json is not None else dict(base)
    if key.choices and key.type == "string":
        out["enum"] = list(key.choices)
    for name, word in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                       ("le", "maximum")):
        b = getattr(key, name)
        if b is not None and not callable(b) and key.type in ("integer", "number"):
            out[word] = b
    if key.default is not None and key.required is None:
        out["default"] = plain(key.default)
    if key.doc:
        out["description"] = key.doc
    return out


def table_schema(keys, description: str = "", required: bool = True) -> dict:
    """JSON Schema of a table with exactly these keys."""
    out = {"type": "object", "properties": {k.name: key_schema(k) for k in keys}, "additionalProperties": False}
    needed = [k.name for k in keys if k.required is not None]
    if required and needed:
        out["required"] = needed
    if description:
        out["description"] = description
    return out


def _unique(keys) -> tuple:
    return tuple({k.name: k for k in keys}.values())


def json_schema() -> dict:
    """The JSON Schema (draft-07, what editors support widely) of study.toml, every section and key with its doc."""
    props = {
        "study": table_schema(StudySection.FIELDS, "free text (not part of any hash)"),
        "model": table_schema(_unique(EXPLICIT + CONVERTED), "explicit dimensionless coefficients, or "
                              'preset = "..." with overrides, or the conversion of a [gears] table', required=False),
        "gears": table_schema(GEARS, "dimensional data of the two-mesh train (SI units)"),
        "train": table_schema(TRAIN, "a gear train as a topology: shafts, gears, meshes (SI units)", required=False),
        "hbm": table_schema(HbmSection.FIELDS, "the harmonic-balance discretization"),
        "continuation": table_schema(ContinuationSection.FIELDS + ContinuationSection.OPTIONS,
                                     "pseudo-arclength continuation from start to stop"),
        "stability": table_schema(StabilitySection.FIELDS + StabilitySection.OPTIONS, "Floquet multipliers"),
        "ni": table_schema(NiSection.FIELDS + NiSection.OPTIONS, "numerical-integration frequency sweeps"),
        "figures": table_schema(FiguresSection.FIELDS, "which figures to draw and how"),
        "verification": table_schema(VerificationSection.FIELDS, "HBM against every period-1 NI point"),
        "subharmonics": table_schema(SubharmonicsSection.FIELDS, "period-2 (4, ...) branches"),
        "bifurcation": table_schema(BifurcationSection.FIELDS, "a Poincare-section sweep in Lambda by NI"),
        "maps": table_schema(MapsSection.FIELDS, "design maps of a multi-case study"),
        "run": table_schema(RunSection.FIELDS, "how a run is carried out (the wall-time limit; not part of any hash)"),
        "cases": {"type": "array", "description": "the cases of a multi-case study, each a patch of the base",
                  "items": {"type": "object", "additionalProperties": False,
                            "properties": {**{k.name: key_schema(k) for k in CASE_FIELDS},
                                           **{s: {"type": "object"} for s in CASE_SECTIONS},
                                           "ni": {"anyOf": [{"type": "object"}, {"const": False}]}}}},
        "grid": {"type": "object", "description": "axes of a multi-case study (samples, seed and nested keys), or "
                 "the reference grid of an optimization study (variable, points)"},
        "design": table_schema(opt.DESIGN, "the design variables of an optimization study"),
        "objective": table_schema(opt.OBJECTIVE, "what the optimization minimizes over the band"),
        "nlp": table_schema(opt.NLP, "the NLP and its IPOPT settings (NlpOptions)"),
    }
    assert set(props) == set(SECTIONS) | set(opt.OPT_SECTIONS)
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "gearhbm study.toml",
        "description": "A gearhbm study file (docs/study_file.md)",
        "type": "object", "additionalProperties": False, "properties": props,
        "definitions": {"contact_ratio_table": table_schema(STIFFNESS_TABLE, "mesh stiffness from the contact ratio"),
                  "gears_partial": table_schema(GEARS, "any [gears] key", required=False),
                  "dimensionless": table_schema(DIMENSIONLESS, "dimensionless values", required=False),
                  "design_variable": table_schema(opt.VARIABLE, "one design variable"),
                  **{f"train_{TRAIN_PART_NAMES[name]}": table_schema(keys, f"one of [[train.{name}]]")
                     for name, keys in TRAIN_PARTS.items()}},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gearhbm.study.reference", description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", metavar="FILE", help="refill the generated key tables of FILE in place")
    ap.add_argument("--check-docs", metavar="FILE", help="exit 1 if the key tables of FILE are not current")
    a = ap.parse_args(argv)
    if a.write_docs or a.check_docs:
        path = Path(a.write_docs or a.check_docs)
        text = path.read_text(encoding="utf-8")
        new = render_docs(text)
        if a.check_docs:
            return int(new != text)
        path.write_text(new, encoding="utf-8")
        return 0
    json.dump(json_schema(), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
