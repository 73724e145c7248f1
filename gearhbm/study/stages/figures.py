"""Stage ``figures``: draws what earlier stages stored (it reads files, it computes nothing).

One declaration per study kind: a single study draws its branch and sweeps (and, with
[subharmonics], the period-2, 4, ... overlay from the tables that stage stored), a multi-case study
one overlaid figure per kind and its maps, a bifurcation study Fig. 12.
"""
from __future__ import annotations

import json

from gearhbm.io import atomic_write_bytes, read_csv
from gearhbm.results.engineering import dimensional_axis
from gearhbm.study.bifurcation import draw_bifurcation_figure
from gearhbm.study.cases import draw_case_figures, draw_maps, summary_rows
from gearhbm.study.stages.base import FIGURES, RESULTS, Outcome, Stage, hash_of


def enabled(cfg) -> bool:
    return cfg.figures.enabled


# What the period-2 figure reads of the subharmonics stage: its tables, and the branch statuses
# of its summary (a branch that ended early gets a cross).
PERIOD2_TABLES = ("period2_branches.csv", "period2_special_points.csv")
PERIOD2_SUMMARY = "period2_summary.json"


def single_hash(cfg, inputs) -> str:
    c = cfg.continuation
    payload = {"figures": cfg.figures.to_dict(), "parameter": c.parameter, "xlim": [c.start, c.stop],
               "rms_harmonics": cfg.hbm.rms_harmonics, "harmonics": cfg.hbm.harmonics,
               "inputs": dict(sorted(inputs.items()))}
    s = cfg.subharmonics
    if s is not None:                  # only then: the hash of a study without it stays as it was
        payload["subharmonics"] = {"figure": s.figure, "xlim": [s.start, s.stop]}
    return hash_of(payload, sort_keys=True)


def draw_single(ctx) -> Outcome:
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    cfg, directory, inputs = ctx.cfg, ctx.directory, ctx.inputs
    f = cfg.figures
    if not inputs:
        return Outcome({"figures": 0, "message": "no finished results to plot"}, [])
    branch = special = None
    if f"{RESULTS}/branch.csv" in inputs:
        branch = read_csv(directory / RESULTS / "branch.csv")
        special = read_csv(directory / RESULTS / "special_points.csv")
    sweeps = [(d, read_csv(directory / RESULTS / f"sweep_{d}.csv")) for d in ("up", "down")
              if f"{RESULTS}/sweep_{d}.csv" in inputs]
    c = cfg.continuation
    xlim = (min(c.start, c.stop), max(c.start, c.stop))       # a downward branch: the same axis
    if c.parameter not in ("Lambda", "Omega") and branch is None:
        xlim = None
    # how the branch ended: a cross and a label where a branch short of its range stopped
    status = ((ctx.stages.get("hbm") or {}).get("info") or {}).get("result_status") if branch is not None else None
    figs = plotting.study_figures(f.kinds, branch=branch, special=special, sweeps=sweeps,
                                  n_mesh=cfg.params().n_mesh,
                                  parameter=c.parameter if branch is not None else "Lambda",
                                  rms_harmonics=cfg.hbm.rms_harmonics, harmonics=cfg.hbm.harmonics,
                                  xlim=xlim, title=cfg.study.name, max_markers=f.ni_markers or None,
                                  status=status, top_axis=dimensional_axis(cfg.params()))
    outputs = []
    for fid, fig in figs.items():
        rel = f"{FIGURES}/{f.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, f.format, f.dpi))
        outputs.append(rel)
    if cfg.subharmonics is not None and branch is not None:
        outputs += draw_period2(cfg, directory, inputs, branch, special, [sw for _, sw in sweeps])
    return Outcome({"figures": len(outputs)}, outputs)


def draw_period2(cfg, directory, inputs: dict, branch: dict, special: dict, sweeps: list) -> list:
    """[subharmonics] figure: the stored period-m branches over the period-1 branch and NI.

    Drawn only when the subharmonics stage finished (its tables are among the inputs).
    """
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    if not all(f"{RESULTS}/{name}" in inputs for name in PERIOD2_TABLES):
        return []
    s, res = cfg.subharmonics, directory / RESULTS
    statuses = {}
    if f"{RESULTS}/{PERIOD2_SUMMARY}" in inputs:
        stored = json.loads((res / PERIOD2_SUMMARY).read_text(encoding="utf-8"))
        statuses = {b["branch"]: b["status"] for b in stored.get("branches", [])}
    fig = plotting.figure_subharmonic(branch, read_csv(res / PERIOD2_TABLES[0]), sweeps=sweeps,
                                      xlim=(s.start, s.stop), special=special,
                                      period_special=read_csv(res / PERIOD2_TABLES[1]), statuses=statuses,
                                      ys=[f"p{i + 1}_rms" for i in range(cfg.params().n_mesh)])
    rel = f"{FIGURES}/{s.figure}"
    atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, "png", cfg.figures.dpi))
    return [rel]


def many_hash(cfg, inputs) -> str:
    """Figures of a multi-case or bifurcation study: its sections and the digests it draws."""
    return hash_of({"figures": cfg.figures.to_dict(), "inputs": dict(sorted(inputs.items())),
                    "labels": [getattr(c, "label", "") for c in cfg.cases],
                    "bifurcation": cfg.bifurcation.to_dict() if cfg.bifurcation else None,
                    "maps": cfg.maps.to_dict() if cfg.maps else None,
                    "continuation": cfg.continuation.to_dict()}, sort_keys=True)


def draw_cases(ctx) -> Outcome:
    cfg = ctx.cfg
    outs = draw_case_figures(cfg, ctx.directory, ctx.stages) if cfg.figures.kinds else []
    if cfg.maps is not None:
        outs += draw_maps(cfg, ctx.directory, summary_rows(ctx))
    return Outcome({"figures": len(outs)}, outs)


def draw_bifurcation(ctx) -> Outcome:
    outs = draw_bifurcation_figure(ctx.cfg, ctx.directory, overlay=f"{RESULTS}/overlay_branches.csv" in ctx.inputs)
    return Outcome({"figures": len(outs)}, outs)


def _figure_files(cfg) -> tuple:
    return (f"{FIGURES}/*",)


SINGLE = Stage(name="figures", kinds=("single",), draws=True, enabled=enabled,
               sections=("figures", "continuation", "hbm", "subharmonics"),
               after=("hbm", "ni_up", "ni_down", "subharmonics"),
               reads=(("hbm", "ni_up", "ni_down", "subharmonics"), (".csv", PERIOD2_SUMMARY)),
               config_hash=single_hash, outputs=_figure_files, run=draw_single)
CASES = Stage(name="figures", kinds=("cases",), draws=True, enabled=enabled,
              sections=("figures", "maps", "continuation"), after=("case", "summary"),
              reads=(("case:*",), (".csv",)), config_hash=many_hash, outputs=_figure_files, run=draw_cases)
BIFURCATION = Stage(name="figures", kinds=("bifurcation",), draws=True, enabled=enabled,
                    sections=("figures", "bifurcation", "continuation"), after=("merge", "overlay"),
                    needs=("merge",), reads=(("merge", "overlay"), (".csv",)), config_hash=many_hash,
                    outputs=_figure_files, run=draw_bifurcation)
STAGES = (SINGLE, CASES, BIFURCATION)
