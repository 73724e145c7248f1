"""Figures of an optimization study: the response before and after, and the grid reference."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gearhbm.plotting.labels import axis_label
from gearhbm.plotting.layout import finish_panels, new_figure, single_axes
from gearhbm.plotting.margins import arrange_single

DESIGN_COLORS = (("baseline", "0.45"), ("optimum", "tab:red"))
BAND_COLOR = "tab:blue"


def figure_before_after(rows, band, title: str = "") -> Figure:
    """The rms of every mesh against Lambda for the baseline and the optimum design (one panel each).

    Parameters
    ----------
    rows : dict of columns
        ``results/response_before_after.csv``: design ("baseline", "optimum"), source ("hbm",
        "ni_up"), Lambda, stable, p1_rms (and p2_rms, ...).
    band : (float, float)
        The Lambda band the objective covers (shaded).
    title : str
        Figure title (the verified objective before and after).

    Returns
    -------
    matplotlib.figure.Figure
    """
    design, source = np.asarray(rows["design"]).astype(str), np.asarray(rows["source"]).astype(str)
    lam, stable = np.asarray(rows["Lambda"], float), np.asarray(rows["stable"], float) == 1
    ys = [f"p{i}_rms" for i in range(1, 9) if f"p{i}_rms" in rows]
    fig, axes = new_figure(len(ys), width=6.5)
    for k, (ax, y) in enumerate(zip(axes, ys)):
        yv = np.asarray(rows[y], float)
        for name, color in DESIGN_COLORS:
            hb = (design == name) & (source == "hbm")
            ax.plot(lam[hb], np.where(stable[hb], yv[hb], np.nan), color=color, linewidth=2.0,
                    label=f"{name} (HBM stable)" if k == 0 else None)
            ax.plot(lam[hb], np.where(~stable[hb], yv[hb], np.nan), color=color, linewidth=0.7, linestyle="--",
                    label=f"{name} (HBM unstable)" if k == 0 else None)
            ni = (design == name) & (source == "ni_up")
            ax.plot(lam[ni], yv[ni], linestyle="none", marker="s", markersize=2.5, markerfacecolor="none",
                    markeredgecolor=color, label=f"{name} (NI up)" if k == 0 else None)
        ax.axvspan(*band, color=BAND_COLOR, alpha=0.06, linewidth=0)
        ax.set_xlabel(axis_label("Lambda", words=True))
        ax.set_ylabel(axis_label(y, words=True))
    finish_panels(fig, axes, ylim0=False, max_columns=3, title=title)
    return fig


def figure_grid_objective(values, objective, name: str, optimum=None) -> Figure:
    """The verified objective of a grid over one design variable, and the optimizer's design.

    Parameters
    ----------
    values, objective : array_like
        The grid (``results/grid.csv``: the variable's column and ``objective``).
    name : str
        The design variable (x label).
    optimum : (float, float), optional
        The optimizer's verified design (variable, objective): a star.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = single_axes(6.0, 3.0)
    ax.plot(np.asarray(values, float), np.asarray(objective, float), marker="o", markersize=3,
            label="grid (exact continuation)")
    if optimum is not None:
        ax.plot([optimum[0]], [optimum[1]], linestyle="none", marker="*", markersize=12, color="tab:red",
                label="optimizer (verified)")
    ax.set_xlabel(name)
    ax.set_ylabel("verified peak rms")
    ax.legend(fontsize=8)
    ax.tick_params(direction="in", top=True, right=True)
    arrange_single(fig, ax)
    return fig
