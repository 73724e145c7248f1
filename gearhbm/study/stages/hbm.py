"""Stage ``hbm``: the harmonic-balance branch by continuation, with Floquet stability."""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.io import write_csv, write_rows_csv
import gearhbm.numerics.continuation as continuation_module
from gearhbm.numerics.hbm import HarmonicBalance
from gearhbm.progress import Progress, log
from gearhbm.results.engineering import branch_columns, has_scales
from gearhbm.results.records import Branch
from gearhbm.results.status import Status
from gearhbm.study.config import build_model
from gearhbm.study.interrupts import guarded
from gearhbm.study import torus
from gearhbm.study.schema import in_section
from gearhbm.study.stages.base import Outcome, Stage

SECTIONS = ("model", "hbm", "continuation", "stability")
FILES = ("branch.csv", "special_points.csv", "branch.npz", "branch.json")


def harmonic_balance(cfg, model=None) -> HarmonicBalance:
    """The HarmonicBalance the study's [hbm] section configures."""
    h = cfg.hbm
    model = model if model is not None else build_model(cfg)
    try:
        return HarmonicBalance(model, harmonics=h.harmonics, time_points=h.time_points,
                               period_multiple=h.period_multiple, aft=h.aft)
    except ArgumentError as err:          # e.g. force harmonics that need a larger R: name the study key
        raise in_section(err, "hbm", ("harmonics", "time_points", "period_multiple", "aft")) from None


def continuation_kwargs(cfg) -> dict:
    """The keyword arguments of gearhbm.continuation that [continuation] and [stability] give."""
    c = cfg.continuation
    kwargs = dict(parameter=c.parameter, start=c.start, stop=c.stop, options=c.make_options(),
                  stability=cfg.stability.make_options())
    if c.Lambda is not None:
        kwargs["Lambda"] = c.Lambda
    if c.start_from != "static":
        kwargs["start_from"] = c.start_from
    return kwargs


def ended_early_info(branch: Branch, start: float, stop: float) -> dict | None:
    """How a branch fell short of its range (None when it reached ``stop``).

    ``reason``: the branch's status (max_steps, step_too_small, left_range, closed_loop);
    ``reached``: the parameter of its last point; ``farthest``: the parameter nearest ``stop``
    it got to; ``covered``: the fraction of the range start..stop up to ``farthest``.
    """
    if branch.status == Status.COMPLETED or not len(branch):
        return None
    sgn = 1.0 if stop > start else -1.0
    farthest = float(start + sgn * max(0.0, float(np.max(sgn * (np.asarray(branch.param) - start)))))
    return {"reason": str(branch.status), "message": branch.message, "reached": float(branch.param[-1]),
            "farthest": farthest, "stop": float(stop), "covered": abs(farthest - start) / abs(stop - start)}


def ended_early_line(parameter: str, early: dict) -> str:
    """The one stderr line of a branch that ended before the end of its range."""
    return (f"the branch ended early ({early['reason']}) at {parameter} = {early['reached']:.6g}, "
            f"{100 * early['covered']:.0f} % of the range to {early['stop']:g}: {early['message']}")


def special_header(parameter: str, n_mesh: int) -> list[str]:
    return ["kind", parameter] + [f"p{i + 1}_rms" for i in range(n_mesh)] + \
        ["multiplier_re", "multiplier_im", "index", "located"]


def run(ctx) -> Outcome:
    cfg, sub = ctx.cfg, ctx.sub
    if cfg.hbm.multi_frequency:            # quasi-periodic motions: the torus branch (study/torus.py)
        return torus.run_branch(ctx)
    c = cfg.continuation
    hb = harmonic_balance(cfg)
    bar = Progress("hbm", c.parameter, c.start, c.stop, enabled=None if ctx.progress else False)
    status = Status.COMPLETED
    try:
        branch = continuation_module.continuation(hb, **continuation_kwargs(cfg), progress=guarded(bar.continuation_callback))
    except continuation_module.ContinuationInterrupted as stop:
        # Ctrl-C: keep the points computed so far (the stage is marked interrupted).
        branch, status = stop.branch, Status.INTERRUPTED
    finally:
        bar.close()
    res = ctx.directory / sub
    branch.save(res / "branch")
    table = branch.table(cfg.hbm.rms_harmonics, orders=cfg.hbm.rms_orders)
    if has_scales(hb.model.params) and branch.parameter in ("Lambda", "Omega") and len(branch):
        table.update(branch_columns(branch, hb.model.params))   # rpm, Hz, N, um (a [train] model)
    write_csv(res / "branch.csv", table)
    rows = branch.special_rows(cfg.hbm.rms_harmonics, cfg.hbm.rms_orders)
    write_rows_csv(res / "special_points.csv", rows, header=special_header(branch.parameter, branch.n_mesh))
    kinds: dict = {}
    for sp in branch.special_points:
        kinds[sp.kind] = kinds.get(sp.kind, 0) + 1
    info = {"points": len(branch), "result_status": branch.status, "message": branch.message,
            "special_points": kinds}
    if branch.stable is not None and len(branch):
        info["unstable_points"] = int(np.sum(np.asarray(branch.stable) == 0))
    if branch.liouville_error is not None and len(branch):
        info["max_liouville_error"] = float(np.nanmax(branch.liouville_error))
    if "start" in branch.meta:
        info["start"] = branch.meta["start"]
    # A branch that ends early (step_too_small, max_steps, left_range, closed_loop) is a result of
    # its config: a rerun gives the same, so the stage's files are final (it is not rerun), but its
    # status says that the range is not covered, and why, here and on stderr.
    early = ended_early_info(branch, c.start, c.stop) if status == Status.COMPLETED else None
    if early is not None:
        info["ended_early"] = early
        status = Status.ENDED_EARLY
        where = "hbm" if sub == "results" else f"hbm, {sub.split('/')[-1]}"
        # with progress on; quiet, the CLI's last line says it (gearhbm run exits 3)
        log(f"gearhbm: warning: {where}: " + ended_early_line(c.parameter, early), ctx.progress)
    return Outcome(info, [f"{sub}/{f}" for f in FILES], status, branch)


def wants_branch(cfg) -> bool:
    """Every study has an HBM branch except a bifurcation diagram that starts at rest."""
    return cfg.kind != "bifurcation" or cfg.bifurcation.start_from == "hbm_upper"


STAGE = Stage(
    name="hbm", kinds=("single", "bifurcation"), per_case=True, sections=SECTIONS,
    config_hash=lambda cfg, inputs: cfg.section_hash(*SECTIONS),
    outputs=lambda cfg: tuple(f"results/{f}" for f in FILES), writes_all=True, run=run, enabled=wants_branch,
    load=lambda directory: Branch.load(directory / "results" / "branch"))
STAGES = (STAGE,)
