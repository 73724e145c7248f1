"""A single study with ``[hbm] method = "multi_frequency"``: the torus branch and its NI sweeps.

The ``hbm`` stage traces the multi-frequency HB branch in Lambda
(:mod:`gearhbm.numerics.torus_continuation`) with Lyapunov stability when ``[stability]`` is on,
and writes the same files as a period-one branch, so the figures stage draws it unchanged:

    results/branch.csv         Lambda, p{l}_rms (rms at mesh l's own orders), p{l}_mean,
                               p{l}_rms_true, stable, lyapunov_max, liouville_error
    results/special_points.csv the folds (turning points in Lambda)
    results/branch.npz         the coefficients, the frequency vectors k and the base ratios
    results/branch.json        how the branch ended

The ``ni_up`` / ``ni_down`` stages integrate the same equations at the mesh ratios of the
basis (:mod:`gearhbm.numerics.torus_sweep`), fit each record on the torus basis and solve HB from
that fit: ``sweep_{up,down}.csv`` hold NI's rms, its period (0: not periodic), the torus test and
the HB rms of the same motion beside it.
"""
from __future__ import annotations

import numpy as np

from gearhbm.errors import ArgumentError
from gearhbm.io import atomic_write_bytes, npz_bytes, write_csv, write_json, write_rows_csv
from gearhbm.numerics.multi_frequency import MultiFrequencyHB, torus_excitation
from gearhbm.numerics.phase_locked import LockedHB
from gearhbm.numerics.torus_continuation import trace
from gearhbm.numerics.torus_sweep import TorusSweepOptions, sweep_torus
from gearhbm.progress import Progress
from gearhbm.results.status import Status
from gearhbm.study.config import build_model
from gearhbm.study.interrupts import INTERRUPTS, guarded
from gearhbm.study.schema import in_section
from gearhbm.study.stages.base import Outcome

BRANCH_FILES = ("branch.csv", "special_points.csv", "branch.npz", "branch.json")


def multi_frequency_hb(cfg) -> MultiFrequencyHB:
    """The MultiFrequencyHB the study's [hbm] section configures (checked at load)."""
    h = cfg.hbm
    params = build_model(cfg).params
    d = len(torus_excitation(params, h.mesh_ratios).rates)      # one base per distinct mesh frequency
    try:
        c = cfg.continuation
        extra = {} if c.parameter in ("Lambda", "Omega") else {"parameter": c.parameter, "Lambda": c.Lambda}
        return MultiFrequencyHB(params, list(h.base_harmonics(d)), list(h.base_time_points(d)), h.truncation,
                                ratios=h.mesh_ratios, smoothing=h.smoothing, **extra)
    except ArgumentError as err:
        raise in_section(err, "hbm", ("harmonics", "time_points", "truncation", "mesh_ratios")) from None


def run_branch(ctx) -> Outcome:
    cfg, sub = ctx.cfg, ctx.sub
    c, o = cfg.continuation, cfg.continuation.make_options()
    hb = multi_frequency_hb(cfg)
    name = "Lambda" if hb.parameter == "Lambda" else c.parameter     # the column, as the study names it
    bar = Progress("hbm (multi-frequency)", name, c.start, c.stop, enabled=None if ctx.progress else False)
    bars = [bar]

    def on_stability(done, total, lam):
        # the stability pass runs after the trace: its own progress line, so a long pass is not silent
        if len(bars) == 1:
            bar.close()
            bars.append(Progress("hbm stability", name, total=total, enabled=None if ctx.progress else False))
        bars[-1].sweep_callback(done, total, lam)
    try:
        branch = trace(hb, c.start, c.stop, ds=o.ds, ds_min=o.ds_min, ds_max=o.ds_max, max_steps=o.max_steps,
                       stability=cfg.stability.enabled,      # its own tol (a 2-norm: 1e-9)
                       callback=guarded(lambda n, lam: bar.continuation_callback(lam, n)),
                       stability_callback=guarded(on_stability))
    finally:
        bars[-1].close()        # the trace's bar is closed when the stability pass starts
    res = ctx.directory / sub
    table = {"branch": np.zeros(len(branch), dtype=int),
             **{name if k == hb.parameter else k: v for k, v in branch.table(cfg.hbm.rms_harmonics).items()}}
    if "stable" not in table:
        table["stable"] = np.full(len(branch), -1)
    write_csv(res / "branch.csv", table)
    lam = branch.Lambda
    turns = [i for i in range(1, len(lam) - 1) if (lam[i] - lam[i - 1]) * (lam[i + 1] - lam[i]) < 0]
    L = hb.L
    rows = [{"kind": "fold", name: lam[i], **{f"p{l + 1}_rms": table[f"p{l + 1}_rms"][i] for l in range(L)},
             "multiplier_re": "", "multiplier_im": "", "index": i, "located": 0} for i in turns]
    header = ["kind", name] + [f"p{l + 1}_rms" for l in range(L)] + ["multiplier_re", "multiplier_im",
                                                                     "index", "located"]
    write_rows_csv(res / "special_points.csv", rows, header=header)
    atomic_write_bytes(res / "branch.npz", npz_bytes({name: lam, "x": branch.x, "orders": hb.basis.orders,
                                                      "rates": np.asarray(hb.excitation.rates)}))
    write_json(res / "branch.json", {"method": "multi_frequency", "status": str(Status(branch.status).value),
                                     "message": branch.message, "harmonics": list(hb.basis.R),
                                     "time_points": list(hb.basis.Q), "truncation": hb.basis.truncation,
                                     "rates": list(hb.excitation.rates), "unknowns": hb.n})
    info = {"points": len(branch), "result_status": str(Status(branch.status).value), "message": branch.message,
            "method": "multi_frequency", "special_points": {"fold": len(turns)} if turns else {},
            "bases": list(hb.excitation.rates), "unknowns": hb.n}
    if branch.stability:
        info["stability_method"] = branch.stability[0].method
        info["unstable_points"] = int(np.sum(table["stable"] == 0))
        info["max_liouville_error"] = float(np.max(table["liouville_error"]))
    status = Status.INTERRUPTED if INTERRUPTS.flag else Status.COMPLETED
    return Outcome(info, [f"{sub}/{f}" for f in BRANCH_FILES], status, None)


def run_sweep(ctx, direction: str) -> Outcome:
    cfg, sub = ctx.cfg, ctx.sub
    hb = multi_frequency_hb(cfg)
    grid = cfg.ni.grid()
    lam = grid if direction == "up" else grid[::-1]
    n = cfg.ni.options
    opts = TorusSweepOptions(transient=int(n.get("transient_periods", 300)), record=200,
                             max_period=int(n.get("max_period", 16)), rtol=float(n.get("rtol", 1e-9)),
                             atol=float(n.get("atol", 1e-11)))
    h = cfg.hbm
    locked = LockedHB(hb, h.locked_harmonics, h.locked_time_points or None) if h.locked_harmonics else None
    bar = Progress(f"ni {direction}", "Lambda", total=len(lam), enabled=None if ctx.progress else False)
    try:
        cols = sweep_torus(hb, lam, opts, callback=guarded(lambda i, x: bar.sweep_callback(i, len(lam), x)),
                           stability=cfg.stability.enabled, locked=locked)
    finally:
        bar.close()
    res = ctx.directory / sub
    write_csv(res / f"sweep_{direction}.csv", cols)
    atomic_write_bytes(res / f"sweep_{direction}.npz", npz_bytes(cols))
    periods = {str(k): int(np.sum(cols["period"] == k)) for k in sorted(set(cols["period"].tolist()))}
    ok = np.isfinite(cols["hb_max_rel_diff"])
    tried = cols["coexist_on_torus"] >= 0
    info = {"points": int(len(lam)), "periods": periods, "on_torus": int(np.sum(cols["on_torus"])),
            "coexisting_tori_confirmed": f"{int(np.sum(cols['coexist_on_torus'] == 1))} of {int(np.sum(tried))}",
            "hb_max_rel_diff": float(np.max(cols["hb_max_rel_diff"][ok])) if ok.any() else None}
    if locked is not None:
        info["hb_locked"] = int(np.sum(cols["hb_locked"]))     # points solved by period-one HB
    write_json(res / f"sweep_{direction}.json", {"method": "multi_frequency", "direction": direction, **info})
    return Outcome(info, [f"{sub}/sweep_{direction}.{e}" for e in ("csv", "npz", "json")], Status.COMPLETED, None)
