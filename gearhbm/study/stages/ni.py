"""Stages ``ni_up`` and ``ni_down``: numerical-integration sweeps in Lambda (group ``ni``)."""
from __future__ import annotations

import json

import numpy as np

from gearhbm.io import sha256_text, write_csv
from gearhbm.numerics import integrate
from gearhbm.progress import Progress
from gearhbm.results.records import SweepResult
from gearhbm.results.status import Status
from gearhbm.study.config import build_model
from gearhbm.study import torus
from gearhbm.study.interrupts import guarded
from gearhbm.study.stages.base import Outcome, Stage


def ni_hash(cfg, direction: str) -> str:
    # "files": 2 since the sweeps also save their arrays (.npz) for the verification stage.
    payload = {"direction": direction, "sections": cfg.section_hash("model", "ni"), "files": 2}
    if cfg.hbm.multi_frequency:        # each point also solves HB from the record: [hbm] counts
        payload["sections"] = cfg.section_hash("model", "ni", "hbm")
    return sha256_text(json.dumps(payload))


def run_sweep(ctx, direction: str) -> Outcome:
    cfg, sub = ctx.cfg, ctx.sub
    if cfg.hbm.multi_frequency:            # NI at the basis' mesh ratios, with HB from each record
        return torus.run_sweep(ctx, direction)
    ni = cfg.ni
    model = build_model(cfg, smoothing=ni.smoothing)
    grid = ni.grid()
    lam = grid if direction == "up" else grid[::-1]
    bar = Progress(f"ni {direction}", "Lambda", total=len(lam), enabled=None if ctx.progress else False)
    try:
        res = integrate.sweep(model, lam, direction=direction, options=ni.make_options(),
                    progress=guarded(bar.sweep_callback))
    finally:
        bar.close()
    rel = f"{sub}/sweep_{direction}.csv"
    write_csv(ctx.directory / rel, res.table())
    res.save(ctx.directory / sub / f"sweep_{direction}")   # coefficients and states, for verification
    period = np.asarray(res.period, dtype=int)
    periods = {str(k): int(np.sum(period == k)) for k in sorted(set(period.tolist()))}
    meta = res.meta or {}
    info = {"points": int(len(res.Lambda)), "requested": int(len(lam)),
            "result_status": meta.get("status", "completed"), "message": meta.get("message", ""),
            "periods": periods}
    # A sweep that stopped at a failing point is not final: a Ctrl-C that arrives inside CVODES
    # surfaces as an integrator failure, so the stage must run again next time.
    status = meta.get("status", "completed")
    outcome = Status(status) if status in ("interrupted", "failed") else Status.COMPLETED
    return Outcome(info, [rel, f"{sub}/sweep_{direction}.npz", f"{sub}/sweep_{direction}.json"], outcome, res)


def _stage(direction: str) -> Stage:
    return Stage(
        name=f"ni_{direction}", group="ni", kinds=("single",), per_case=True, sections=("model", "ni"),
        after=("hbm",), config_hash=lambda cfg, inputs: ni_hash(cfg, direction),
        outputs=lambda cfg: tuple(f"results/sweep_{direction}.{e}" for e in ("csv", "npz", "json")), writes_all=True,
        run=lambda ctx: run_sweep(ctx, direction),
        enabled=lambda cfg: cfg.ni is not None and direction in cfg.ni.directions,
        load=lambda directory: SweepResult.load(directory / "results" / f"sweep_{direction}"))


STAGES = (_stage("up"), _stage("down"))
