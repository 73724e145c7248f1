"""Stages of a bifurcation study: ``chunk`` (tasks), ``merge`` and the HB ``overlay``.

The HBM start branch is the ``hbm`` stage (declared in stages/hbm.py for this kind too).
"""
from __future__ import annotations

from gearhbm.io import sha256_text, write_csv
from gearhbm.study.bifurcation import MERGED, OVERLAY, chunk_grids, compute_chunk, overlay_branches, write_merged
from gearhbm.study.executors import Task
from gearhbm.study.stages.base import Outcome, Stage, hash_of
from gearhbm.study.stages.hbm import SECTIONS as HBM_SECTIONS


def _from_branch(cfg) -> bool:
    return cfg.bifurcation.start_from == "hbm_upper"


def chunk_tasks(cfg, directory, progress) -> list[Task]:
    bif = cfg.bifurcation
    conf = cfg.to_dict()
    hbm_hash = cfg.section_hash(*HBM_SECTIONS) if _from_branch(cfg) else ""
    tasks = []
    for k, g in enumerate(chunk_grids(bif), 1):
        h = sha256_text(f"{hbm_hash}|{bif.to_dict()}|{k}|{cfg.section_hash('model')}")
        tasks.append(Task(f"chunk:{k}", h, compute_chunk, (conf, str(directory), k, g.tolist(), bool(progress)),
                          outputs=(f"results/chunks/chunk_{k}_periods.csv", f"results/chunks/chunk_{k}_poincare.csv")))
    return tasks


def merge(ctx) -> Outcome:
    outs, (periods, points) = write_merged(ctx.cfg, ctx.directory)
    return Outcome({"points": int(len(periods["Lambda"]))}, outs, value={"periods": periods, "poincare": points})


def overlay(ctx) -> Outcome:
    table = overlay_branches(ctx.cfg, ctx.directory)
    write_csv(ctx.directory / OVERLAY, table)
    branches = sorted({int(b) for b in table["branch"]})
    return Outcome({"branches": len(branches)}, [OVERLAY], value=table)


CHUNKS = Stage(
    name="chunk", group="chunks", kinds=("bifurcation",), after=("hbm",), needs=("hbm",),
    sections=("model", "bifurcation", *HBM_SECTIONS), config_hash=None, tasks=chunk_tasks,
    outputs=lambda cfg: ("results/chunks/chunk_*_periods.csv", "results/chunks/chunk_*_poincare.csv"))
MERGE = Stage(
    name="merge", kinds=("bifurcation",), after=("chunk",), needs=("chunk:*",),
    reads=(("chunk:*",), (".csv",)), sections=("bifurcation",),
    config_hash=lambda cfg, inputs: hash_of({"chunks": len(chunk_grids(cfg.bifurcation)),
                                             "inputs": dict(sorted(inputs.items()))}),
    outputs=lambda cfg: MERGED, run=merge)
OVERLAY_STAGE = Stage(
    name="overlay", kinds=("bifurcation",), after=("hbm",), needs=("hbm",),
    reads=(("hbm",), (".npz", ".json")), sections=("model", "stability", "bifurcation"),
    config_hash=lambda cfg, inputs: hash_of({"sections": cfg.section_hash("model", "stability", "bifurcation"),
                                             "inputs": dict(sorted(inputs.items()))}),
    outputs=lambda cfg: (OVERLAY,), run=overlay, describe=lambda info: f"{info.get('branches', 0)} HB branches",
    enabled=lambda cfg: _from_branch(cfg) and cfg.bifurcation.overlay_depth > 0)
STAGES = (CHUNKS, MERGE, OVERLAY_STAGE)
