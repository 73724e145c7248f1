"""Period-2, 4, ... branches overlaid on the period-1 response, in the paper's style.

Stable solutions thick solid, unstable thin dashed (:func:`~gearhbm.plotting.branches.plot_branch`);
one colour per period so the cascade reads at a glance (period 1 stays black as in the paper); NI
points coloured by the period NI detected (open markers: period 1; filled: its own period; crosses:
not periodic).
"""
from __future__ import annotations

import numpy as np

from gearhbm.plotting.branches import plot_branch, plot_special_points
from gearhbm.plotting.labels import axis_label
from gearhbm.plotting.layout import current_axes, finish_panels, new_figure
from gearhbm.plotting.styles import (
    ENDED_EARLY_STYLE, NI_PERIOD_MARKERS, PERIOD_COLORS, SPECIAL_STYLE, ended_early, period_color)
from gearhbm.plotting.tables import columns, special_rows
from gearhbm.results import period_m

__all__ = ["NI_PERIOD_MARKERS", "PERIOD_COLORS", "figure_subharmonic", "plot_ni_periods", "plot_period_branch",
           "split_branches"]


def split_branches(table) -> list[dict]:
    """The columns of ``period2_branches.csv`` (or a path to it) as one table per branch id."""
    cols = columns(table)
    ids = np.asarray(cols.get("branch", []), float)
    return [{k: np.asarray(v)[ids == bid] for k, v in cols.items()} for bid in dict.fromkeys(ids)]


def plot_period_branch(branch, y: str = "p1_rms", ax=None, rms_harmonics: int = 3, labels: bool = True,
                       special=None, status=None):
    """One branch of any period; y from ``period_m.branch_table`` (p1_rms, p2_mean, p1_A0.5...).

    branch : a Branch, or the columns of one branch of ``period2_branches.csv``
    special : for a table, its special points (``period2_special_points.csv`` rows or columns,
        other branch ids are left out); their stored p{k}_rms mark its period doublings
    status : for a table, how its continuation ended (``period2_summary.json``); a branch that
        stopped before the end of its range ends in a cross (a Branch says so itself)
    """
    ax = current_axes(ax)
    is_branch = hasattr(branch, "special_points")
    cols = period_m.branch_table(branch, rms_harmonics) if is_branch else columns(branch)
    m = int(np.asarray(cols["period"])[0])
    plot_branch(cols, y, x="Lambda", ax=ax, labels=False, color=period_color(m),
                status=getattr(branch, "status", None) if is_branch else status)
    if labels:
        ax.plot([], [], color=period_color(m), linewidth=2.0, label=f"HBM period {m}")
    if y.endswith("_rms"):
        pds = (_doublings_of_branch(branch, y, rms_harmonics) if is_branch
               else _doublings_of_table(special, y, int(np.asarray(cols["branch"])[0]) if "branch" in cols else None))
        st = SPECIAL_STYLE["period_doubling"]
        for lam, v in pds:
            ax.plot([lam], [v], linestyle="none", marker=st["marker"], color=period_color(2 * m),
                    markeredgecolor="k", markeredgewidth=0.5, markersize=4.5, zorder=5)
    return ax


def _doublings_of_branch(branch, y: str, rms_harmonics: int) -> list[tuple[float, float]]:
    """(Lambda, y) of the period doublings of a Branch, its rms computed from the solution."""
    mesh = int(y[1]) - 1
    return [(s.param, period_m.period_rms(s.x, branch.n_mesh, branch.period_multiple, rms_harmonics,
                                               branch.rms_grid)[mesh])
            for s in branch.special_points if s.kind == "period_doubling"]


def _doublings_of_table(special, y: str, branch_id) -> list[tuple[float, float]]:
    """(Lambda, y) of the stored period doublings of branch `branch_id` (rms as stored: 3 harmonics)."""
    rows = [r for r in special_rows(special) if r["kind"] == "period_doubling" and y in r
            and (branch_id is None or "branch" not in r or int(float(r["branch"])) == int(branch_id))]
    return [(float(r["Lambda"]), float(r[y])) for r in rows]


def plot_ni_periods(sweep, y: str = "p1_rms", ax=None, labels: bool = True, markersize: float = 3.5):
    """NI points with markers and colours by detected period (0 = not periodic: grey crosses)."""
    ax = current_axes(ax)
    cols = columns(sweep)
    lam, yv = np.asarray(cols["Lambda"], float), np.asarray(cols[y], float)
    per = np.asarray(cols["period"], float).astype(int)
    for m in sorted(set(per)):
        sel = per == m
        if m == 0:
            kw = dict(marker="x", color="0.5", label="NI, not periodic")
        else:
            kw = dict(marker=NI_PERIOD_MARKERS.get(m, "v"), markerfacecolor="none" if m == 1 else period_color(m),
                      markeredgecolor=period_color(m) if m > 1 else "0.3", label=f"NI, period {m}")
        if not labels:
            kw.pop("label")
        ax.plot(lam[sel], yv[sel], linestyle="none", markersize=markersize, markeredgewidth=0.7, **kw)
    return ax


def figure_subharmonic(period1_branch, branches, sweeps=(), ys=("p1_rms", "p2_rms"), xlim=None,
                       rms_harmonics: int = 3, special=None, period_special=None, statuses=None):
    """Panels of ys against Lambda: period-1 branch, the subharmonic branches and NI by period.

    period1_branch : a Branch or ``branch.csv`` columns; special its ``special_points.csv``
    branches : Branch objects, or ``period2_branches.csv`` columns (split by its ``branch`` column)
        or a list of such tables, one per branch
    period_special : for tables, ``period2_special_points.csv`` (the period doublings they mark)
    statuses : for tables, {branch id: status} as in ``period2_summary.json``
    """
    items = _period_branches(branches, statuses or {})
    fig, axes = new_figure(len(ys))
    for k, (ax, y) in enumerate(zip(axes, ys)):
        first = k == 0
        plot_branch(columns(period1_branch, rms_harmonics), y, x="Lambda", ax=ax, labels=False, color="k",
                    status=getattr(period1_branch, "status", None))
        if first:
            ax.plot([], [], color="k", linewidth=2.0, label="HBM period 1 (stable solid, unstable dashed)")
        seen = {1}
        for br, m, status in items:
            plot_period_branch(br, y, ax=ax, rms_harmonics=rms_harmonics, labels=first and m not in seen,
                               special=period_special, status=status)
            seen.add(m)
        if special is not None:
            pd = [r for r in special_rows(special) if r["kind"] == "period_doubling"]
            plot_special_points(pd, y, ax=ax, labels=first)
        for sw in sweeps:
            plot_ni_periods(sw, y, ax=ax, labels=first)
        ends = [(getattr(period1_branch, "status", None), period1_branch)] + [(st, br) for br, _, st in items]
        if first and any(_ends_early_inside(status, br, xlim) for status, br in ends):
            ax.plot([], [], **ENDED_EARLY_STYLE, label="branch ended early")
        ax.set_xlabel(axis_label("Lambda", words=True))
        ax.set_ylabel(axis_label(y, words=True))
    finish_panels(fig, axes, xlim=xlim, max_columns=3)
    return fig


def _period_branches(branches, statuses) -> list[tuple]:
    """(branch, period, status) of each subharmonic branch, from Branch objects or stored tables."""
    if isinstance(branches, dict) or not isinstance(branches, (list, tuple)):
        branches = split_branches(branches)
    items = []
    for br in branches:
        if hasattr(br, "special_points"):
            items.append((br, br.period_multiple, br.status))
            continue
        bid = int(np.asarray(br["branch"])[0]) if "branch" in br else None
        items.append((br, int(np.asarray(br["period"])[0]), statuses.get(bid)))
    return items


def _ends_early_inside(status, branch, xlim) -> bool:
    """True when a branch (or table) stopped early at a parameter the figure shows (its cross is visible)."""
    if not ended_early(status):
        return False
    lam = np.asarray(branch.param if hasattr(branch, "param") else columns(branch).get("Lambda", []), float)
    if len(lam) == 0:
        return False
    end = float(lam[-1])
    return xlim is None or xlim[0] <= end <= xlim[1]
