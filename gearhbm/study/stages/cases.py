"""Stages of a multi-case study: ``case`` (a task per case) and ``summary`` (results/summary.csv).

A case is a pure function of its normalized config: its worker runs every per-case stage the
case's config enables (hbm, ni_up, ni_down, verify_ni, subharmonics) into a private temporary
folder and sends the files back in its record; the caller writes them (atomically) into
``results/case_<name>/``. So a worker on another machine needs no shared disk, and nothing
half-written ever lands in the study.
"""
from __future__ import annotations

import os
import socket
import tempfile
import time
from pathlib import Path

from gearhbm.io import sha256_file, sha256_text, write_json
from gearhbm.results.status import Status
from gearhbm.study.cases import SUMMARY, SummaryTable
from gearhbm.study.config import StudyConfig
from gearhbm.study.executors import Task
from gearhbm.study.manifest import digests, finished_inputs
from gearhbm.study.stages.base import Context, Stage
from gearhbm.study.stages.percase import BASIC, PER_CASE

# Per-case stage results the next stages may use (ended_early: a branch short of its range).
USABLE = (Status.COMPLETED, Status.ENDED_EARLY)


def case_stages(cfg) -> list:
    """The per-case stages a case's config enables, in order."""
    return [s for s in PER_CASE if s.enabled(cfg)]


def case_hash(case) -> str:
    """The case's config hash; with stages beyond hbm and ni, their hashes are folded in."""
    base = case.config_hash()
    extra = {s.name: s.config_hash(case.config, {}) for s in case_stages(case.config) if s.name not in BASIC}
    return base if not extra else sha256_text(f"{base}|" + "|".join(f"{k}={v}" for k, v in extra.items()))


def compute_case(config: dict, folder: str, name: str, label: str, config_hash: str) -> dict:
    """Compute one case; return its stage record with the files' contents (``files``)."""
    with tempfile.TemporaryDirectory(prefix="gearhbm-case-") as tmp:
        rec = compute_into(Path(tmp), config, folder, name, label, config_hash)
        rec["files"] = {rel: (Path(tmp) / rel).read_bytes() for rel in rec["outputs"]}
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


def compute_into(d: Path, config: dict, folder: str, name: str, label: str, config_hash: str) -> dict:
    """Run the case's per-case stages into d/folder; its record (info per stage, file digests)."""
    cfg = StudyConfig.from_dict(config)
    t0 = time.perf_counter()
    info, outputs, status = {}, [], Status.COMPLETED
    done: dict = {}
    for stage in case_stages(cfg):
        if any(n not in done or done[n]["status"] not in USABLE for n in stage.needs):
            continue
        inputs = finished_inputs(done, *stage.reads) if stage.reads[0] else {}
        out = stage.run(Context(cfg, d, progress=False, sub=folder, inputs=inputs))
        info[stage.name] = out.info
        outputs += out.outputs
        done[stage.name] = {"status": out.status, "outputs": digests(d, out.outputs)}
        if out.status != Status.COMPLETED and status in USABLE:
            status = out.status         # the first stage that fell short (ended_early) or failed
    rel = f"{folder}/case.json"
    write_json(d / rel, {"name": name, "label": label, "config_hash": config_hash, "config": config})
    outputs.append(rel)
    return {"status": status, "info": info, "outputs": {r: sha256_file(d / r) for r in outputs},
            "wall_time_s": round(time.perf_counter() - t0, 3)}


def case_tasks(cfg, directory, progress) -> list[Task]:
    return [Task(c.stage, case_hash(c), compute_case, (c.config.to_dict(), c.folder, c.name, c.label, case_hash(c)),
                 outputs=(f"{c.folder}/*",))
            for c in cfg.cases]


def summary_table(ctx) -> SummaryTable:
    if "summary_table" not in ctx.memo:
        ctx.memo["summary_table"] = SummaryTable(ctx.cfg, ctx.directory, ctx.stages)
    return ctx.memo["summary_table"]


def refresh_summary(ctx, stage: str | None) -> None:
    """After each case (stage) is recorded: its row, and the table rewritten (None: every row)."""
    table = summary_table(ctx)
    if stage is None:
        table.rows.clear()
    else:
        table.update(stage)
    ctx.stages["summary"] = {"status": "completed", "outputs": digests(ctx.directory, table.write())}


CASES = Stage(
    name="case", group="cases", kinds=("cases",), sections=("model", "hbm", "continuation", "stability", "ni"),
    config_hash=None, tasks=case_tasks, outputs=lambda cfg: ("results/case_*/*",))
SUMMARY_STAGE = Stage(
    name="summary", kinds=("cases",), after=("case",), config_hash=None, on_task=refresh_summary,
    outputs=lambda cfg: (SUMMARY,), run=None)
STAGES = (CASES, SUMMARY_STAGE)
