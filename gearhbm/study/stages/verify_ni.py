"""Stage ``verify_ni``: HBM at a converged R against every period-1 NI point of the sweeps."""
from __future__ import annotations

import numpy as np

from gearhbm.io import write_csv
from gearhbm.numerics.verification import compare_with_ni, summarize
from gearhbm.results.records import SweepResult
from gearhbm.study.config import build_model
from gearhbm.study.stages.base import Outcome, Stage, hash_of


def run(ctx) -> Outcome:
    cfg = ctx.cfg
    model = build_model(cfg)
    tables, info = [], {}
    for rel in sorted(r for r in ctx.inputs if r.endswith(".npz")):
        sw = SweepResult.load(ctx.directory / rel)
        tab = compare_with_ni(model, sw, cfg.verification.harmonics, cfg.verification.time_points,
                              cfg.stability.make_options(), cfg.hbm.rms_harmonics, cfg.hbm.aft, cfg.hbm.rms_orders)
        tables.append(tab)
        info[sw.direction] = summarize(tab, model.n_mesh)
    if not tables:
        return Outcome({"message": "no finished NI sweep to verify against"}, [])
    merged = {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
    rel = f"{ctx.sub}/hbm_vs_ni.csv"
    write_csv(ctx.directory / rel, merged)
    return Outcome(info, [rel], value=merged)


def _hash(cfg, inputs) -> str:
    """What the comparison depends on: the model, [verification], the Floquet settings, the AFT
    rule and the rms definition of [hbm], and the NI sweeps it reads."""
    h = cfg.hbm
    return hash_of({"sections": cfg.section_hash("model", "verification", "stability"),
                    "hbm": {"aft": h.aft, "rms_harmonics": h.rms_harmonics, "rms_orders": h.rms_orders},
                    "inputs": dict(sorted(inputs.items()))})


STAGE = Stage(
    name="verify_ni", kinds=("single",), per_case=True, sections=("model", "verification", "stability"),
    after=("ni_up", "ni_down"), reads=(("ni_up", "ni_down"), (".npz",)),
    config_hash=_hash,
    outputs=lambda cfg: ("results/hbm_vs_ni.csv",), writes_all=True, run=run,
    # multi-frequency HB: each torus NI point carries its own HB comparison (study/torus.py)
    enabled=lambda cfg: cfg.verification is not None and cfg.ni is not None and not cfg.hbm.multi_frequency)
STAGES = (STAGE,)
