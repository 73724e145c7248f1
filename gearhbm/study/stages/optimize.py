"""Stages of an optimization study: ``optimize`` (starts, verification, grid) and its ``figures``."""
from __future__ import annotations

from gearhbm.study.manifest import finished_inputs
from gearhbm.study.optimizer import FIGURE_FILES, RESULT_FILES, draw_optimization_figures, optimize_study
from gearhbm.study.stages.base import Outcome, Stage, hash_of

READS = (("optimize",), (".csv", ".json"))


def optimize(ctx) -> Outcome:
    # A forced run starts afresh; otherwise the starts recorded with this config are reused.
    summary, outs, timing = optimize_study(ctx.cfg.optimization, ctx.directory, force=ctx.memo.get("force", False),
                                           progress=ctx.progress)
    ctx.memo["summary"] = summary
    return Outcome({"improvement": summary.get("improvement")}, outs, value=summary, timing=timing)


def draw(ctx) -> Outcome:
    outs = draw_optimization_figures(ctx.directory, ctx.cfg.optimization)
    return Outcome({"figures": len(outs)}, outs)


def figures_hash(cfg, inputs) -> str:
    return hash_of({"inputs": dict(sorted(inputs.items()))})


def legacy_stages(old: dict, cfg) -> dict:
    """Stage records from a manifest written before optimizations ran through the study runner.

    Its files were then recorded only as a whole, under the config hash: they become the records
    of ``optimize`` and ``figures``, so an unchanged study is not recomputed.
    """
    if old.get("kind") != "optimization" or (old.get("config") or {}).get("config_hash") != cfg.config_hash():
        return {}
    outputs = old.get("outputs") if isinstance(old.get("outputs"), dict) else {}
    stages = {"optimize": {"status": "completed", "config_hash": cfg.config_hash(), "info": {},
                           "outputs": {k: v for k, v in outputs.items() if k in RESULT_FILES},
                           "wall_time_s": old.get("wall_time_s")}}
    inputs = finished_inputs(stages, *READS)
    stages["figures"] = {"status": "completed", "config_hash": figures_hash(cfg, inputs), "info": {},
                         "outputs": {k: v for k, v in outputs.items() if k in FIGURE_FILES}}
    return stages


OPTIMIZE = Stage(name="optimize", kinds=("optimization",), sections=("design", "objective", "nlp", "grid"),
                 config_hash=lambda cfg, inputs: cfg.config_hash(), outputs=lambda cfg: RESULT_FILES,
                 run=optimize, describe=lambda info: f"improvement {info.get('improvement', 0):.3f}")
FIGURES = Stage(name="figures", kinds=("optimization",), draws=True, after=("optimize",), needs=("optimize",),
                reads=READS, config_hash=figures_hash, outputs=lambda cfg: FIGURE_FILES, run=draw)
STAGES = (OPTIMIZE, FIGURES)
