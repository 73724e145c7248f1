"""The declarative schema: docs tables and JSON Schema come from the declarations, library
option errors get the study-file prefix, and the engine keeps the one-line errors."""
from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest

from gearhbm.errors import ArgumentError, ConfigError
from gearhbm.model.gears import GearData
from gearhbm.study import reference
from gearhbm.study.config import ContinuationSection, NiSection, StabilitySection, loads_study
from gearhbm.study.model_section import GEAR_KEYS, GEARS
from gearhbm.study.schema import Key, build_options, in_section, parse_keys
from study_snippets import GEAR_PAIR_MODEL

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "study_file.md"
STUDY = GEAR_PAIR_MODEL + "[continuation]\nstart = 0.5\nstop = 1.5\n"


def test_committed_docs_tables_are_current():
    text = DOC.read_text()
    assert reference.render_docs(text) == text, \
        "regenerate: python -m gearhbm.study.reference --write-docs docs/study_file.md"
    assert set(reference.documented_blocks(text)) == set(reference.TABLES)


def test_docs_cite_no_missing_file():
    text = DOC.read_text()
    assert "DESIGN.md" not in text or (REPO / "DESIGN.md").is_file()


def test_every_option_field_has_a_doc():
    for sec in (ContinuationSection, StabilitySection, NiSection):
        undocumented = [k.name for k in sec.OPTIONS if not k.doc]
        assert not undocumented, f"{sec.SECTION}: declare a doc for {undocumented}"
    assert {k.name for k in GEARS} == set(GEAR_KEYS) == {f.name for f in dataclasses.fields(GearData)}


def test_json_schema_covers_every_committed_study():
    schema = json.loads(json.dumps(reference.json_schema()))      # plain JSON
    props = schema["properties"]
    for path in sorted((REPO / "studies").glob("*/study.toml")):
        data = tomllib.loads(path.read_text())
        for section, table in data.items():
            assert section in props, (path, section)
            known = props[section].get("properties")
            if known is None or not isinstance(table, dict):
                continue
            unknown = set(table) - set(known)
            assert not unknown, (path, section, unknown)


def test_json_schema_types_and_ranges():
    hbm = reference.json_schema()["properties"]["hbm"]["properties"]
    # an integer R, or one R_j per base frequency (multi-frequency HB)
    assert hbm["harmonics"]["oneOf"] == [{"type": "integer", "minimum": 1},
                                         {"type": "array", "items": {"type": "integer"}}]
    assert hbm["harmonics"]["default"] == 3
    assert hbm["method"]["enum"] == ["period_one", "multi_frequency"]
    assert hbm["aft"]["enum"] == ["sampled", "resolved"]


def test_schema_command_prints_the_json_schema(capsys):
    from gearhbm.cli import main
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "gearhbm study.toml"


@pytest.mark.parametrize("field", ["ds", "continuation.ds"])
def test_library_errors_get_the_section_prefix_either_way(field):
    err = in_section(ArgumentError(field, 0.5, "a number in [1e-06, 0.05]"), "continuation", ("ds",))
    assert isinstance(err, ConfigError)
    assert str(err) == "continuation.ds = 0.5 is not valid: expected a number in [1e-06, 0.05]"


def test_build_options_prefixes_bare_argument_errors():
    @dataclasses.dataclass(frozen=True)
    class Options:
        steps: int = 4

        def __post_init__(self):
            if self.steps < 4:
                raise ArgumentError("steps", self.steps, "an integer >= 4")

    keys = (Key("steps", "integer", 4, "steps"),)
    with pytest.raises(ConfigError) as info:
        build_options("stability", Options, keys, {"steps": 2})
    assert str(info.value) == "stability.steps = 2 is not valid: expected an integer >= 4"
    assert build_options("stability", Options, keys, {}) == {"steps": 4}


def test_engine_keeps_the_one_line_errors_and_suggestions():
    keys = (Key("harmonics", "integer", 3, ge=1), Key("time_points", "integer", 512, ge=lambda d: 2 * d["harmonics"] + 1))
    assert parse_keys("hbm", keys, {"harmonics": 4}) == {"harmonics": 4, "time_points": 512}
    with pytest.raises(ConfigError, match=r"^hbm.time_points = 8 is not valid: expected an integer >= 9$"):
        parse_keys("hbm", keys, {"harmonics": 4, "time_points": 8})
    with pytest.raises(ConfigError, match="did you mean 'harmonics'"):
        parse_keys("hbm", keys, {"harmonic": 4})
    with pytest.raises(ConfigError) as info:
        loads_study(STUDY + "[hbm]\nharmonics = 0\n")
    assert str(info.value) == "hbm.harmonics = 0 is not valid: expected an integer >= 1"


def test_check_exits_2_on_an_invalid_study(tmp_path, capsys):
    from gearhbm.cli import main
    (tmp_path / "study.toml").write_text(STUDY + "[hbm]\nharmonics = 0\n")
    assert main(["check", str(tmp_path)]) == 2
    assert "hbm.harmonics = 0 is not valid: expected an integer >= 1" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


def test_committed_studies_validate_against_the_json_schema():
    """With a JSON Schema validator at hand (optional), what editors will check: every committed
    study as written and normalized is valid, and a wrong key or range is flagged."""
    jsonschema = pytest.importorskip("jsonschema")
    from gearhbm.study.config import load_study
    schema = reference.json_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    for path in sorted((REPO / "studies").glob("*/study.toml")):
        data = tomllib.loads(path.read_text())
        assert not list(validator.iter_errors(data)), path
        if "design" not in data:
            assert not list(validator.iter_errors(load_study(path).to_dict())), path
    bad = {"hbm": {"harmonics": 0, "harmonic": 3}, "continuation": {"start": "x"}}
    assert {tuple(e.path) for e in validator.iter_errors(bad)} == {("hbm", "harmonics"), ("hbm",),
                                                                   ("continuation", "start"), ("continuation",)}
