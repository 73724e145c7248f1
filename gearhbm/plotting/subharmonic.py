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

__all__ = ["NI_PERIOD_MARKERS", "PERIOD_COLORS", "figure_subharmonic", "plot_ni_periods", "plot_period_branch"]


def plot_period_branch(branch, y: str = "p1_rms", ax=None, rms_harmonics: int = 3, labels: bool = True):
    """One branch of any period; y from ``period_m.branch_table`` (p1_rms, p2_mean, p1_A0.5...).

    A Branch that stopped before the end of its range ends in a cross (its ``status``).
    """
    ax = current_axes(ax)
    is_branch = hasattr(branch, "special_points")
    cols = period_m.branch_table(branch, rms_harmonics) if is_branch else branch
    m = int(np.asarray(cols["period"])[0])
    plot_branch(cols, y, x="Lambda", ax=ax, labels=False, color=period_color(m),
                status=getattr(branch, "status", None))
    if labels:
        ax.plot([], [], color=period_color(m), linewidth=2.0, label=f"HBM period {m}")
    pds = [s for s in getattr(branch, "special_points", []) if s.kind == "period_doubling"]
    for s in pds:
        v = period_m.period_rms(s.x, branch.n_mesh, m, rms_harmonics) if y.endswith("_rms") else None
        if v is not None:
            mesh = int(y[1]) - 1
            st = SPECIAL_STYLE["period_doubling"]
            ax.plot([s.param], [v[mesh]], linestyle="none", marker=st["marker"], color=period_color(2 * m),
                    markeredgecolor="k", markeredgewidth=0.5, markersize=4.5, zorder=5)
    return ax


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
                       rms_harmonics: int = 3, special=None):
    """Panels of ys against Lambda: period-1 branch, the subharmonic branches and NI by period."""
    fig, axes = new_figure(len(ys))
    for k, (ax, y) in enumerate(zip(axes, ys)):
        first = k == 0
        plot_branch(columns(period1_branch, rms_harmonics), y, x="Lambda", ax=ax, labels=False, color="k",
                    status=getattr(period1_branch, "status", None))
        if first:
            ax.plot([], [], color="k", linewidth=2.0, label="HBM period 1 (stable solid, unstable dashed)")
        seen = {1}
        for br in branches:
            m = br.period_multiple
            plot_period_branch(br, y, ax=ax, rms_harmonics=rms_harmonics, labels=first and m not in seen)
            seen.add(m)
        if special is not None:
            pd = [r for r in special_rows(special) if r["kind"] == "period_doubling"]
            plot_special_points(pd, y, ax=ax, labels=first)
        for sw in sweeps:
            plot_ni_periods(sw, y, ax=ax, labels=first)
        if first and any(_ends_early_inside(b, xlim) for b in [period1_branch, *branches]):
            ax.plot([], [], **ENDED_EARLY_STYLE, label="branch ended early")
        ax.set_xlabel(axis_label("Lambda", words=True))
        ax.set_ylabel(axis_label(y, words=True))
    finish_panels(fig, axes, xlim=xlim, max_columns=3)
    return fig


def _ends_early_inside(branch, xlim) -> bool:
    """True when `branch` stopped early at a parameter the figure shows (its cross is visible)."""
    if not ended_early(getattr(branch, "status", None)) or len(branch) == 0:
        return False
    end = float(np.asarray(branch.param)[-1])
    return xlim is None or xlim[0] <= end <= xlim[1]
