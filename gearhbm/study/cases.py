"""Multi-case studies: the summary table of the cases and their figures and maps.

A study with ``[[cases]]`` (or a ``[grid]``) is a base study plus, per case, a *patch*
(:mod:`gearhbm.study.grid`). Each case is a task of the ``case`` stage
(:mod:`gearhbm.study.stages.cases`) that writes ``results/case_<name>/`` and nothing else; this
module reads those folders back: ``results/summary.csv`` (one row per case), the overlaid
figures and the design maps.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gearhbm.io import atomic_write_bytes, read_csv, write_rows_csv
from gearhbm.results.engineering import dimensional_axis, has_scales
from gearhbm.results.summary import branch_summary, chart_cases, grid_of, read_case, stable_count, summary_columns
from gearhbm.study.grid import axis_values, case_axes
from gearhbm.study.manifest import OK


# --- the summary table ------------------------------------------------------------------------------
SUMMARY = "results/summary.csv"


class SummaryTable:
    """``results/summary.csv``: one row per case in study order, rewritten as cases finish.

    Every column is a pure function of the case's config (its files), so two runs of a study,
    wherever they ran, give the same bytes. Wall times and workers, which do differ from run to
    run, go to the study's ``timing.json`` (with the rest of the run record).
    """

    def __init__(self, cfg, directory: Path, stages: dict):
        self.cases = {c.stage: c for c in cfg.cases}
        self.directory, self.stages = directory, stages
        self.axes = case_axes(cfg.cases)
        self.parameter, self.n_mesh = cfg.continuation.parameter, cfg.params().n_mesh
        self.engineering = has_scales(cfg.params())
        self.rows: dict = {}

    def update(self, stage: str) -> None:
        if stage in self.cases:
            self.rows[stage] = self._row(self.cases[stage])

    def _row(self, case) -> dict:
        e = self.stages.get(case.stage) or {}
        st = e.get("status") or "pending"
        hbm = (e.get("info") or {}).get("hbm") or {}
        # skipped reads as completed; ended_early (a branch short of its range) stays as it is
        status = st if st == "ended_early" or st not in OK else "completed"
        row = {"name": case.name, **axis_values(case), "status": status,
               "solver_status": hbm.get("result_status", ""),
               "message": hbm.get("message", "") if st in OK else e.get("error", "")}
        if st in OK:
            row.update(branch_summary(*read_case(self.directory / case.folder), self.parameter, self.n_mesh))
        return row

    def ordered(self) -> list[dict]:
        for stage in self.cases:
            if stage not in self.rows:
                self.update(stage)
        return [self.rows[stage] for stage in self.cases]

    def write(self) -> list[str]:
        header = summary_columns(self.axes, self.parameter, self.n_mesh, self.engineering)
        write_rows_csv(self.directory / SUMMARY, self.ordered(), header=header)
        return [SUMMARY]


def summary_rows(ctx) -> list[dict]:
    """The summary rows of this run (the summary stage's table, or read now)."""
    table = ctx.memo.get("summary_table") or SummaryTable(ctx.cfg, ctx.directory, ctx.stages)
    return table.ordered()


def draw_case_figures(cfg, directory: Path, stages: dict) -> list[str]:
    """One overlaid figure per [figures] kind, a curve family per finished case."""
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    families = []
    for c in cfg.cases:
        entry = stages.get(c.stage) or {}
        if entry.get("status") not in OK:
            continue
        res = directory / c.folder
        sweeps = [(d, read_csv(res / f"sweep_{d}.csv")) for d in ("up", "down") if (res / f"sweep_{d}.csv").is_file()]
        # the branch's status puts a cross where a branch that ended early stopped
        status = ((entry.get("info") or {}).get("hbm") or {}).get("result_status")
        families.append({"label": c.label, "branch": read_csv(res / "branch.csv"),
                         "special": read_csv(res / "special_points.csv"), "sweeps": sweeps, "status": status})
    if not families:
        return []
    cont = cfg.continuation
    xlim = (min(cont.start, cont.stop), max(cont.start, cont.stop))
    figs = plotting.case_figures(cfg.figures.kinds, families, n_mesh=cfg.params().n_mesh,
                                 parameter=cont.parameter, rms_harmonics=cfg.hbm.rms_harmonics,
                                 harmonics=cfg.hbm.harmonics, xlim=xlim, title=cfg.study.name,
                                 max_markers=cfg.figures.ni_markers or None,
                                 top_axis=dimensional_axis(cfg.params()))
    outs = []
    for fid, fig in figs.items():
        rel = f"figures/{cfg.figures.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, cfg.figures.format, cfg.figures.dpi))
        outs.append(rel)
    return outs


def draw_maps(cfg, directory: Path, rows: list[dict]) -> list[str]:
    """Heat maps of the [maps] quantities over (x, y), and the stability chart over (Lambda, chart)."""
    from gearhbm import plotting      # matplotlib only when drawing (`gearhbm check` stays light)
    mp, fmt, dpi = cfg.maps, cfg.figures.format, cfg.figures.dpi
    done = [r for r in rows if r["status"] in ("completed", "ended_early")]
    figs = {}
    if mp.x is not None and done:
        design = (mp.design[mp.x], mp.design[mp.y]) if mp.x in mp.design and mp.y in mp.design else None
        # A branch that ended early (max_steps, step_too_small) only bounds its numbers: grey.
        whole = [r for r in done if r["solver_status"] == "completed"]
        for q in mp.quantities:
            xs, ys, Z = grid_of(whole, mp.x, mp.y, q)
            figs[f"map_{q}"] = plotting.figure_heat_map(
                xs, ys, Z, plotting.parameter_label(mp.x, mp.labels), plotting.parameter_label(mp.y, mp.labels),
                plotting.quantity_label(q), design=design, title=cfg.study.name)
    if mp.chart is not None and done:
        picked = chart_cases(done, mp.chart, case_axes(cfg.cases), mp.design)
        c = cfg.continuation
        lam = np.round(np.arange(c.start, c.stop + mp.chart_step / 2, mp.chart_step), 12)
        by_name = {case.name: case for case in cfg.cases}
        counts = np.array([stable_count(*read_case(directory / by_name[r["name"]].folder), lam, c.parameter)
                           for r in picked])
        figs["stability_chart"] = plotting.figure_stability_chart(
            lam, [r[mp.chart] for r in picked], counts, plotting.parameter_label(mp.chart, mp.labels),
            design_y=mp.design.get(mp.chart), title=cfg.study.name, parameter=c.parameter)
    outs = []
    for fid, fig in figs.items():
        rel = f"figures/{cfg.figures.file_name(fid)}"
        atomic_write_bytes(directory / rel, plotting.figure_bytes(fig, fmt, dpi))
        outs.append(rel)
    return outs
