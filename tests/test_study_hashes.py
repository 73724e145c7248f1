"""Every committed study still normalizes and hashes exactly as its manifest records.

The stage-hash rule is copied here (test-local) from the runner as it was when the results
were computed, so a schema change that moves any hash fails this test, whatever the runner
becomes. A study whose hashes moved would recompute its results on the next run.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from gearhbm.io import sha256_text
from gearhbm.study.config import load_study
from gearhbm.study.optimization_schema import load_optimization

REPO = Path(__file__).resolve().parents[1]
STUDIES = sorted(p.parent for p in (REPO / "studies").glob("*/study.toml") if (p.parent / "manifest.json").is_file())
OK = ("completed", "skipped", "ended_early")     # a branch that ends early is a finished result


def manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def is_optimization(d: Path) -> bool:
    return "[design]" in (d / "study.toml").read_text()


def stage_inputs(stages: dict, names, suffixes) -> dict:
    inputs = {}
    for name in names:
        entry = stages.get(name) or {}
        if entry.get("status") in OK:
            inputs.update((rel, h) for rel, h in (entry.get("outputs") or {}).items() if rel.endswith(suffixes))
    return inputs


def single_stage_hash(cfg, stage: str, stages: dict) -> str:
    """The single-study rule: which sections (and which earlier outputs) each stage covers."""
    if stage == "hbm":
        return cfg.section_hash("model", "hbm", "continuation", "stability")
    if stage in ("ni_up", "ni_down"):
        # a multi-frequency study's sweeps also solve HB from each record: [hbm] counts there
        sections = cfg.section_hash("model", "ni", "hbm") if cfg.hbm.multi_frequency else cfg.section_hash("model", "ni")
        return sha256_text(json.dumps({"direction": stage[3:], "sections": sections, "files": 2}))
    if stage == "verify_ni":
        inputs = stage_inputs(stages, ("ni_up", "ni_down"), (".npz",))
        h = cfg.hbm      # the AFT rule and the rms definition of [hbm] enter the comparison too
        return sha256_text(json.dumps({"sections": cfg.section_hash("model", "verification", "stability"),
                                       "hbm": {"aft": h.aft, "rms_harmonics": h.rms_harmonics,
                                               "rms_orders": h.rms_orders},
                                       "inputs": dict(sorted(inputs.items()))}))
    if stage == "subharmonics":
        inputs = stage_inputs(stages, ("hbm", "ni_up", "ni_down"), (".csv", ".npz", ".json"))
        return sha256_text(json.dumps({"sections": cfg.section_hash("model", "subharmonics"),
                                       "inputs": dict(sorted(inputs.items()))}))
    assert stage == "figures"
    # The figures stage also draws the period-2 figure from the subharmonics tables (and reads
    # the branch statuses of its summary); a study without [subharmonics] hashes as before.
    inputs = stage_inputs(stages, ("hbm", "ni_up", "ni_down", "subharmonics"), (".csv", "period2_summary.json"))
    payload = {"figures": cfg.figures.to_dict(), "parameter": cfg.continuation.parameter,
               "xlim": [cfg.continuation.start, cfg.continuation.stop],
               "rms_harmonics": cfg.hbm.rms_harmonics, "harmonics": cfg.hbm.harmonics,
               "inputs": dict(sorted(inputs.items()))}
    if cfg.subharmonics is not None:
        payload["subharmonics"] = {"figure": cfg.subharmonics.figure,
                                   "xlim": [cfg.subharmonics.start, cfg.subharmonics.stop]}
    return sha256_text(json.dumps(payload, sort_keys=True))


def multi_figures_hash(cfg, stages: dict) -> str:
    """The figures stage of a multi-case or bifurcation study."""
    tasks = [n for n in stages if n.startswith(("case:", "chunk:")) or n == "hbm"]
    inputs = {}
    for name in tasks:
        e = stages.get(name) or {}
        if e.get("status") in OK:
            inputs.update({r: h for r, h in (e.get("outputs") or {}).items() if r.endswith(".csv")})
    return sha256_text(json.dumps({"figures": cfg.figures.to_dict(), "inputs": dict(sorted(inputs.items())),
                                   "labels": [c.label for c in cfg.cases],
                                   "bifurcation": cfg.bifurcation.to_dict() if cfg.bifurcation else None,
                                   "maps": cfg.maps.to_dict() if cfg.maps else None,
                                   "continuation": cfg.continuation.to_dict()}, sort_keys=True))


def chunk_hashes(cfg) -> dict:
    bif = cfg.bifurcation
    hbm_hash = cfg.section_hash("model", "hbm", "continuation", "stability")
    out = {"hbm": hbm_hash} if bif.start_from == "hbm_upper" else {}
    n = max(int(round((bif.stop - bif.start) / bif.step)), 1) + 1
    for k in range(1, min(bif.chunks, n) + 1):
        out[f"chunk:{k}"] = sha256_text(f"{hbm_hash if bif.start_from == 'hbm_upper' else ''}|{bif.to_dict()}|{k}|"
                                        f"{cfg.section_hash('model')}")
    return out


@pytest.mark.parametrize("d", STUDIES, ids=[d.name for d in STUDIES])
def test_committed_study_hashes_are_unchanged(d):
    m = manifest(d)
    if is_optimization(d):
        # The optimization runs as the runner's "optimize" stage (older manifests: a top-level hash).
        recorded = (m["stages"].get("optimize") or {}).get("config_hash") or m["config"].get("config_hash")
        assert load_optimization(d).config_hash == recorded
        return
    cfg = load_study(d)
    assert cfg.to_dict() == m["config"]["normalized"]
    assert cfg.config_hash() == m["config"]["normalized_sha256"]
    stages = m["stages"]
    expected = {}
    if cfg.kind == "single":
        expected = {name: single_stage_hash(cfg, name, stages) for name in stages}
    elif cfg.kind == "cases":
        expected = {c.stage: c.config_hash() for c in cfg.cases}
        expected["figures"] = multi_figures_hash(cfg, stages)
    else:
        # The computing stages (the start branch and the chunks); merge, overlay and figures are
        # the runner's own bookkeeping of what those wrote.
        expected = chunk_hashes(cfg)
        assert set(expected) <= set(stages)
    checked = [n for n in expected if n in stages]
    if cfg.kind != "bifurcation":
        assert len(checked) >= len(stages) - 1      # all but the summary of a multi-case study
    for name in checked:
        assert stages[name]["config_hash"] == expected[name], name
