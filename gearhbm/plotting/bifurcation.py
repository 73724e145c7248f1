"""Bifurcation diagrams (paper Fig. 12): NI Poincare points against Lambda, HB branches over them."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gearhbm.plotting.labels import axis_label, period_label
from gearhbm.plotting.layout import current_axes, finish_panels, new_figure
from gearhbm.plotting.styles import period_color
from gearhbm.plotting.tables import joined_runs

# Bands narrower than this fraction of the diagram's range are not labelled (illegible).
MIN_LABELLED_BAND = 0.012


def _inside(lam: np.ndarray, xlim) -> np.ndarray:
    if xlim is None:
        return np.ones(lam.size, bool)
    return (lam >= xlim[0] - 1e-12) & (lam <= xlim[1] + 1e-12)


def _label_bands(ax, lam: np.ndarray, per: np.ndarray, bottom: float, top: float):
    """Write the period of each band above it (grey background where not periodic)."""
    span = max(top - bottom, 1e-9)
    cut = np.flatnonzero(per[1:] != per[:-1]) + 1
    edges = np.concatenate([[0], cut, [lam.size]])
    width = (lam[-1] - lam[0]) if lam.size > 1 else 1.0
    for a, b in zip(edges[:-1], edges[1:]):
        if (lam[b - 1] - lam[a]) < MIN_LABELLED_BAND * width and per[a] != 0:
            continue
        if per[a] == 0:
            ax.axvspan(lam[a], lam[b - 1], color="0.85", zorder=0, linewidth=0)
        ax.text(0.5 * (lam[a] + lam[b - 1]), top + 0.04 * span, period_label(int(per[a])),
                ha="center", va="bottom", fontsize=6)
    ax.set_ylim(bottom - 0.05 * span, top + 0.14 * span)


def plot_bifurcation(periods, points, ax=None, y: str = "p1", xlim=None, labels: bool = True,
                     markersize: float = 0.6):
    """Poincare points against Lambda as dots, with the period of each band written above it.

    periods : columns of bifurcation.csv (Lambda, period); points : columns of poincare.csv
    (Lambda, k, p1, p2, ...). Bands of equal period are labelled ``1T``, ``2T``, ... ``C`` (not
    periodic within max_period), as the paper labels Fig. 12.
    """
    ax = current_axes(ax)
    lam_p = np.asarray(points["Lambda"], float)
    yv = np.asarray(points[y], float)
    sel = _inside(lam_p, xlim)
    ax.plot(lam_p[sel], yv[sel], linestyle="none", marker=".", markersize=markersize, color="k", rasterized=True)
    lam, per = np.asarray(periods["Lambda"], float), np.asarray(periods["period"], float).astype(int)
    order = np.argsort(lam)
    lam, per = lam[order], per[order]
    keep = _inside(lam, xlim)
    lam, per = lam[keep], per[keep]
    if labels and lam.size:
        top = ax.get_ylim()[1] if yv[sel].size == 0 else float(np.max(yv[sel]))
        bottom = float(np.min(yv[sel])) if yv[sel].size else 0.0
        _label_bands(ax, lam, per, bottom, top)
    ax.set_xlabel(axis_label("Lambda", words=True))
    ax.set_ylabel(axis_label(y, words=True))
    return ax


def plot_poincare_branches(table, ax, y: str = "p1", xlim=None):
    """HB branches on a bifurcation diagram: stable solid, unstable dashed, one colour per period.

    table : the columns of :func:`gearhbm.results.poincare_table.poincare_table`
    """
    lam = np.asarray(table["Lambda"], float)
    branch_ids, section = np.asarray(table["branch"]), np.asarray(table["k"])
    for key in sorted({(int(b), int(k)) for b, k in zip(branch_ids, section)}):
        sel = (branch_ids == key[0]) & (section == key[1])
        m = int(np.asarray(table["period"])[sel][0])
        x, yv, st = lam[sel], np.asarray(table[y], float)[sel], np.asarray(table["stable"])[sel]
        for lo, hi in joined_runs(st):
            stable = st[lo] == 1
            ax.plot(x[lo:hi + 1], yv[lo:hi + 1], color=period_color(m), linewidth=1.6 if stable else 0.7,
                    linestyle="-" if stable else "--", alpha=0.9 if stable else 0.6)
    for m in sorted({int(v) for v in table["period"]}):
        ax.plot([], [], color=period_color(m), linewidth=1.6, label=f"HBM period {m} (stable solid)")
    if xlim is not None:
        ax.set_xlim(*xlim)


def figure_bifurcation(periods, points, panels=(), y: str = "p1", title: str = "", overlay=None) -> Figure:
    """Fig. 12: one panel per Lambda range in `panels` (default: the whole range).

    overlay : optional table of HB branch Poincare values (:func:`gearhbm.plotting.poincare_table`).
    """
    lam = np.asarray(periods["Lambda"], float)
    panels = list(panels) or [(float(lam.min()), float(lam.max()))]
    fig, axes = new_figure(len(panels), width=6.5, height=2.8)
    for ax, (lo, hi) in zip(axes, panels):
        plot_bifurcation(periods, points, ax=ax, y=y, xlim=(lo, hi))
        if overlay is not None:
            ylim = ax.get_ylim()
            plot_poincare_branches(overlay, ax, y=y)
            ax.set_ylim(*ylim)     # the NI points set the scale; branches outside it are clipped
        ax.set_xlim(lo, hi)
    finish_panels(fig, axes, None, ylim0=False, title=title)
    return fig
