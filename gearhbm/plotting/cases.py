"""Several cases in one figure (paper Figs. 6-11): one colour per case, contact regimes marked."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gearhbm.plotting.branches import plot_branch, plot_sweep
from gearhbm.plotting.labels import axis_label
from gearhbm.plotting.layout import add_top_axis, current_axes, finish_panels, new_figure
from gearhbm.plotting.styles import (
    CONTACT_STYLE, ENDED_EARLY_STYLE, NI_COLOR, NI_STYLE, NOT_PERIOD1_COLOR, STABLE_STYLE, UNSTABLE_STYLE,
    case_color, ended_early)
from gearhbm.plotting.tables import columns


def plot_contact(branch, y: str, x: str = "Lambda", ax=None, color: str = "k", labels: bool = True,
                 column: str = "contact", max_markers: int = 60):
    """Mark the branch points whose contact regime is single- or double-sided impact.

    Single-sided impacts get small ticks, double-sided ones small open circles, both thinned to
    at most `max_markers` per regime so that the curve stays visible.
    """
    ax = current_axes(ax)
    cols = columns(branch)
    if not cols or column not in cols or y not in cols:
        return ax
    regime = np.asarray(cols[column]).astype(str)
    xv, yv = np.asarray(cols[x], float), np.asarray(cols[y], float)
    for name, st in CONTACT_STYLE.items():
        idx = np.flatnonzero(regime == name)
        if idx.size == 0:
            continue
        if idx.size > max_markers:
            idx = idx[:: int(np.ceil(idx.size / max_markers))]
        ax.plot(xv[idx], yv[idx], linestyle="none", marker=st["marker"],
                markersize=3.0 if name == "single_sided" else 2.6, markerfacecolor="none",
                markeredgecolor=color, markeredgewidth=0.6, alpha=0.7, label=st["label"] if labels else None,
                zorder=4)
    return ax


def case_legend_handles(families, contact_shown: set = frozenset()) -> list:
    """Legend entries of a case overlay: a colour per case, then the line and marker styles used."""
    line = {k: v for k, v in STABLE_STYLE.items() if k != "color"}
    handles = [Line2D([], [], color=case_color(k), **line, label=f["label"]) for k, f in enumerate(families)]
    handles += [Line2D([], [], color="0.4", linewidth=STABLE_STYLE["linewidth"], label="stable"),
                Line2D([], [], color="0.4", linewidth=UNSTABLE_STYLE["linewidth"],
                       linestyle=UNSTABLE_STYLE["linestyle"], label="unstable")]
    directions = {sw[0] for f in families for sw in (f.get("sweeps") or ())}
    for d in ("up", "down"):
        if d in directions:
            st = NI_STYLE[d]
            handles.append(Line2D([], [], linestyle="none", marker=st["marker"], markerfacecolor="none",
                                  markeredgecolor=NI_COLOR[d], label=st["label"]))
    if directions:
        handles.append(Line2D([], [], linestyle="none", marker="x", color=NOT_PERIOD1_COLOR,
                              label="NI, not period-1"))
    for name in ("single_sided", "double_sided"):
        if name in contact_shown:
            st = CONTACT_STYLE[name]
            handles.append(Line2D([], [], linestyle="none", marker=st["marker"], markerfacecolor="none",
                                  markeredgecolor="0.3", label=st["label"]))
    if any(ended_early(f.get("status")) for f in families):
        handles.append(Line2D([], [], **ENDED_EARLY_STYLE, label="branch ended early"))
    return handles


def figure_cases(ys, families, parameter: str = "Lambda", rms_harmonics: int = 3, xlim=None,
                 ylim0: bool = True, title: str = "", max_markers: int | None = 80,
                 contact: bool = True, top_axis: tuple | None = None) -> Figure:
    """Panels (a), (b), ... for the columns `ys`, one curve family per case.

    top_axis : (label, units per unit Lambda) of a dimensional axis above the top panel.

    families : list of {"label", "branch", "special", "sweeps"} (branch.csv columns etc.), and
        optionally "status" (how the branch's continuation ended: a cross where it stopped early)
    Every case has its own colour; stable thick solid, unstable thin dashed, as in the paper.
    """
    fig, axes = new_figure(len(ys))
    shown: set = set()
    for ax, y in zip(axes, ys):
        for k, fam in enumerate(families):
            color = case_color(k)
            br = fam.get("branch")
            if br is not None:
                plot_branch(br, y, x=parameter, ax=ax, labels=False, color=color, status=fam.get("status"),
                            rms_harmonics=rms_harmonics)
                if contact:
                    plot_contact(br, y, x=parameter, ax=ax, color=color, labels=False)
                    shown |= set(np.asarray(br.get("contact", [])).astype(str).tolist())
            for sw in fam.get("sweeps") or ():
                direction, data = sw
                plot_sweep(data, y, ax=ax, direction=direction, labels=False, max_markers=max_markers)
        ax.set_xlabel(axis_label(parameter, words=True))
        ax.set_ylabel(axis_label(y, words=True))
    if parameter in ("Lambda", "Omega"):
        add_top_axis(axes[0], top_axis)
    finish_panels(fig, axes, xlim, ylim0, title=title,
                  handles=case_legend_handles(families, shown if contact else set()))
    return fig


def case_figures(kinds, families, n_mesh: int = 2, parameter: str = "Lambda", rms_harmonics: int = 3,
                 harmonics: int = 3, xlim=None, title: str = "", max_markers: int | None = 80,
                 top_axis: tuple | None = None) -> dict:
    """The figures of a multi-case study, {figure id: Figure}; ids as in the [figures] section."""
    kw = dict(parameter=parameter, rms_harmonics=rms_harmonics, xlim=xlim, title=title, max_markers=max_markers,
              top_axis=top_axis)
    out = {}
    if "rms" in kinds:
        out["rms"] = figure_cases([f"p{i + 1}_rms" for i in range(n_mesh)], families, **kw)
    if "mean" in kinds:
        out["mean"] = figure_cases([f"p{i + 1}_mean" for i in range(n_mesh)], families, ylim0=False, **kw)
    if "harmonics" in kinds:
        for m in range(1, n_mesh + 1):
            out[f"harmonics_p{m}"] = figure_cases([f"p{m}_A{r + 1}" for r in range(min(3, harmonics))],
                                                  families, **kw)
    return out
