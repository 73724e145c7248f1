"""Design maps of a grid study: heat maps of a summary column and the stability chart."""
from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure

from gearhbm.plotting.labels import axis_label
from gearhbm.plotting.layout import single_axes
from gearhbm.plotting.margins import arrange_single

FAILED_COLOR = "0.85"        # cells of cases that failed or whose branch ended early
STABLE_COUNT_COLORS = ("tab:red", "white", "tab:blue")    # none, one, two or more stable solutions


def cell_edges(v: np.ndarray) -> np.ndarray:
    """Cell edges for pcolormesh around sorted centres (half-way between neighbours)."""
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else v[0] * np.array([0.95, 1.05])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def mark_design(ax, x, y, label="paper's design"):
    """A white star at the reference design, with its own legend in the corner."""
    ax.plot([x], [y], marker="*", ms=13, mfc="w", mec="k", mew=1.2, ls="none", label=label, zorder=5)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)


def figure_heat_map(xs, ys, Z, x_label: str, y_label: str, value_label: str, design=None,
                    title: str = "") -> Figure:
    """A summary column over two axes (pcolormesh, one cell per case, colourbar); NaN = failed."""
    fig, ax = single_axes(5.6, 4.4)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=FAILED_COLOR)
    mesh = ax.pcolormesh(cell_edges(np.asarray(xs, float)), cell_edges(np.asarray(ys, float)),
                         np.ma.masked_invalid(Z), cmap=cmap, shading="flat")
    cax = fig.add_axes((0.9, 0.1, 0.03, 0.8))        # placed by arrange_single
    fig.colorbar(mesh, cax=cax, label=value_label)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if design is not None:
        mark_design(ax, *design)
    footnote = None
    if np.isnan(Z).any():
        footnote = fig.supxlabel("grey: case failed or its branch ended early (see summary.csv)", fontsize=6,
                                 x=0.02, ha="left")
    if title:
        ax.set_title(title, fontsize=9)
    arrange_single(fig, ax, cax, footnote=footnote)
    return fig


def figure_stability_chart(lam, values, counts, y_label: str, design_y=None, title: str = "",
                           parameter: str = "Lambda") -> Figure:
    """Stable period-1 solutions over (Lambda, axis): none (red), one (white), 2+ (blue)."""
    fig, ax = single_axes(6.4, 4.2)
    cmap = ListedColormap(list(STABLE_COUNT_COLORS))
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)
    mesh = ax.pcolormesh(cell_edges(np.asarray(lam, float)), cell_edges(np.asarray(values, float)),
                         np.minimum(counts, 2), cmap=cmap, norm=norm, shading="flat")
    cax = fig.add_axes((0.9, 0.1, 0.03, 0.8))        # placed by arrange_single
    bar = fig.colorbar(mesh, cax=cax)
    bar.set_ticks([0, 1, 2], labels=["none\n(unstable)", "one", "2+\n(coexisting)"])
    bar.ax.tick_params(labelsize=7)
    bar.set_label("stable period-1 solutions")
    ax.set_xlabel(axis_label(parameter, words=True))
    ax.set_ylabel(y_label)
    if design_y is not None:
        ax.axhline(design_y, color="k", lw=0.8, ls=":")
        ax.plot([], [], color="k", lw=0.8, ls=":", label="paper's design")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=9)
    arrange_single(fig, ax, cax)
    return fig
