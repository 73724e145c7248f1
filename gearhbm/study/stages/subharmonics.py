"""Stage ``subharmonics``: period-2, 4, ... branches switched from the period-1 branch.

It writes tables only (results/period2_*); the figures stage draws them.
"""
from __future__ import annotations

from gearhbm.progress import log
from gearhbm.study.config import build_model
from gearhbm.study.stages.base import Outcome, Stage, hash_of
from gearhbm.study.subharmonics import OUTPUTS, run_subharmonics


def run(ctx) -> Outcome:
    cfg = ctx.cfg
    s = cfg.subharmonics
    info, outs, branches = run_subharmonics(
        build_model(cfg), ctx.directory, sub=ctx.sub, harmonics=s.harmonics, time_points=s.time_points,
        depth=s.depth, lo=s.start, hi=s.stop, progress=(lambda msg: log(f"subharmonics: {msg}", ctx.progress)))
    timing = info.pop("timing", {})
    return Outcome(info, outs, value=branches, timing=timing)


STAGE = Stage(
    name="subharmonics", kinds=("single",), per_case=True, sections=("model", "subharmonics"),
    after=("hbm", "ni_up", "ni_down", "verify_ni"), needs=("hbm",),
    reads=(("hbm", "ni_up", "ni_down"), (".csv", ".npz", ".json")),
    config_hash=lambda cfg, inputs: hash_of({"sections": cfg.section_hash("model", "subharmonics"),
                                             "inputs": dict(sorted(inputs.items()))}),
    outputs=lambda cfg: OUTPUTS, run=run, enabled=lambda cfg: cfg.subharmonics is not None)
STAGES = (STAGE,)
