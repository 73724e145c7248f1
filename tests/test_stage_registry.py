"""The stage registry: one declaration per stage drives the plan, --only and `gearhbm check`."""
from __future__ import annotations

import pytest

from gearhbm.cli import build_parser, main
from gearhbm.errors import ConfigError
from gearhbm.study.config import loads_study
from gearhbm.study.stages.registry import REGISTRY, only_choices, plan
from test_study import TINY, write_study


def names(cfg, only=None, draw=True):
    return [s.name for s in plan(cfg, only, draw)]


def test_plan_follows_the_declarations():
    cfg = loads_study(TINY + "\n[verification]\nharmonics = 4\n")
    assert names(cfg) == ["hbm", "ni_up", "ni_down", "verify_ni", "figures"]
    assert names(cfg, "ni") == ["ni_up", "ni_down", "figures"]
    assert names(cfg, "hbm", draw=False) == ["hbm"]
    assert names(loads_study(TINY)) == ["hbm", "ni_up", "ni_down", "figures"]
    with pytest.raises(ConfigError) as err:
        plan(loads_study(TINY), "verify_ni")
    assert err.value.field == "only"
    with pytest.raises(ConfigError):
        plan(cfg, "chunks")                   # a stage of another kind of study


def test_every_stage_is_declared_once_per_kind():
    seen = set()
    for s in REGISTRY:
        for kind in s.kinds:
            assert (s.name, kind) not in seen
            seen.add((s.name, kind))
        assert (s.run is None) or (s.tasks is None)


def test_cli_only_choices_come_from_the_registry(tmp_path, capsys):
    parser = build_parser()
    assert {"hbm", "ni", "verify_ni", "subharmonics", "overlay", "cases", "chunks", "figures"} <= set(only_choices())
    for choice in only_choices():
        assert parser.parse_args(["run", "x", "--only", choice]).only == choice
    with pytest.raises(SystemExit):
        parser.parse_args(["run", "x", "--only", "bogus"])
    capsys.readouterr()
    d = write_study(tmp_path / "s")
    assert main(["run", str(d), "--only", "verify_ni", "--quiet"]) == 2
    assert "only" in capsys.readouterr()[1]
    assert sorted(p.name for p in d.iterdir()) == ["study.toml"]
