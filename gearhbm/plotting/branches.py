"""One case against its parameter: HBM branches, NI sweeps, special points (paper Figs. 2-5).

Stable HBM solutions are thick solid lines, unstable ones thin dashed lines, broken where the
stability changes (a line never joins a stable point to an unstable one); NI results are open
markers, squares for the up sweep and triangles for the down sweep; special points (folds, period
doubling, Neimark-Sacker, branch points) are small filled markers; a branch that stopped before
the end of its range ends in a cross.

Every ``plot_*`` function takes results (a :class:`~gearhbm.results.records.Branch` or
:class:`~gearhbm.results.records.SweepResult`, or the dict of columns of their CSV files) and an
optional ``ax`` and returns the axes. The ``figure_*`` functions build whole figures on their
own Agg canvas (no GUI backend, no pyplot state).
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gearhbm.plotting.labels import axis_label
from gearhbm.plotting.layout import add_top_axis, current_axes, figure_bytes, finish_panels, new_figure
from gearhbm.plotting.styles import (
    ENDED_EARLY_STYLE, NI_COLOR, NI_STYLE, NOT_PERIOD1_COLOR, OTHER_SPECIAL_STYLE, SPECIAL_STYLE,
    STABLE_STYLE, UNKNOWN_STYLE, UNSTABLE_STYLE, ended_early)
from gearhbm.plotting.tables import columns, special_rows, stability_runs

# figure_bytes and the styles were defined here before the split; `plotting.branches.X` keeps working.
__all__ = ["STABLE_STYLE", "UNSTABLE_STYLE", "SPECIAL_STYLE", "axis_label", "columns", "figure_bytes",
           "figure_harmonics", "figure_mean", "figure_panels", "figure_rms", "plot_branch", "plot_branch_end",
           "plot_response", "plot_special_points", "plot_sweep", "special_rows", "study_figures"]


def _parameter_column(cols: dict) -> str:
    names = list(cols)
    return names[1] if names[0] == "branch" else names[0]


def plot_branch(branch, y: str = "p1_rms", x: str | None = None, ax=None, rms_harmonics: int = 3,
                labels: bool = True, status: str | None = None, **style):
    """HBM branch: stable thick solid, unstable thin dashed, unknown stability medium solid.

    Parameters
    ----------
    branch : Branch or dict of branch.csv columns
    y : column to plot (``p1_rms``, ``p2_mean``, ``p1_A2``, ...)
    x : parameter column; default the first column after ``branch`` (the continuation parameter)
    labels : add legend labels (once per style)
    status : how the continuation ended (default: ``branch.status`` of a Branch); a branch that
        did not complete its range gets a cross at its last point (:func:`plot_branch_end`)
    style : overrides for every line (e.g. color)
    """
    ax = current_axes(ax)
    if status is None:
        status = getattr(branch, "status", None)
    cols = columns(branch, rms_harmonics)
    if not cols or y not in cols:
        return ax
    x = x or _parameter_column(cols)
    xv, yv = np.asarray(cols[x], float), np.asarray(cols[y], float)
    stable = np.asarray(cols.get("stable", np.full(len(xv), -1)), float).astype(int)
    bid = np.asarray(cols.get("branch", np.zeros(len(xv))), float)
    seen = set()
    for i0, i1 in stability_runs(stable, bid):
        s = stable[i0]
        base, name = ((STABLE_STYLE, "HBM, stable") if s == 1 else
                      (UNSTABLE_STYLE, "HBM, unstable") if s == 0 else (UNKNOWN_STYLE, "HBM"))
        kw = {**base, **style}
        if labels and name not in seen:
            kw["label"] = name
            seen.add(name)
        if i1 - i0 == 1:                 # an isolated point still shows
            kw.update(marker=".", markersize=3)
        ax.plot(xv[i0:i1], yv[i0:i1], **kw)
    if ended_early(status) and len(xv):
        plot_branch_end(xv[-1], yv[-1], status, ax=ax, labels=labels)
    ax.set_xlabel(axis_label(x, words=True))
    ax.set_ylabel(axis_label(y, words=True))
    return ax


def plot_branch_end(x: float, y: float, status: str, ax=None, labels: bool = True):
    """The cross that marks where a branch stopped before the end of its range (max_steps, ...).

    Beside it a short label says why and at which parameter value ("ended: step_too_small at
    0.532"), so the figure shows where the branch stops being computed, not where it ends.
    """
    ax = current_axes(ax)
    ax.plot([x], [y], **ENDED_EARLY_STYLE, label=f"branch ended early ({status})" if labels else None)
    ax.annotate(f"ended: {status} at {x:.4g}", (x, y), xytext=(4, 4), textcoords="offset points",
                fontsize=6, color="k", zorder=ENDED_EARLY_STYLE["zorder"])
    return ax


def plot_sweep(sweep, y: str = "p1_rms", ax=None, direction: str | None = None, labels: bool = True,
               markersize: float = 3.5, max_markers: int | None = None):
    """NI sweep as open markers; points that are not period-1 (for a torus sweep: not on the
    torus) are drawn as small crosses.

    max_markers : draw every k-th point so that at most this many markers show (None: all);
        a fine sweep would otherwise hide the HBM lines under its markers.
    """
    ax = current_axes(ax)
    cols = columns(sweep)
    if not cols or y not in cols or len(cols["Lambda"]) == 0:
        return ax
    if direction is None:
        direction = getattr(sweep, "direction", None) or "up"
    st = NI_STYLE.get(direction, NI_STYLE["up"])
    lam, yv = np.asarray(cols["Lambda"], float), np.asarray(cols[y], float)
    period = np.asarray(cols.get("period", np.ones(len(lam))), float).astype(int)
    # A torus sweep (multi-frequency study): the open markers are the motions on the torus (a
    # closed section curve, or a repeating one for commensurate bases), the crosses the others.
    torus = "on_torus" in cols
    steady = (np.asarray(cols["on_torus"], float).astype(int) == 1) | (period > 0) if torus else period == 1
    if max_markers and len(lam) > max_markers:
        k = int(np.ceil(len(lam) / max_markers))
        lam, yv, steady = lam[::k], yv[::k], steady[::k]
    names = ("on the torus", "off the torus") if torus else (None, "not period-1")
    if steady.any():
        ax.plot(lam[steady], yv[steady], linestyle="none", marker=st["marker"], markersize=markersize,
                markerfacecolor="none", markeredgecolor=NI_COLOR.get(direction, "0.3"), markeredgewidth=0.8,
                label=(f"{st['label']}, {names[0]}" if names[0] else st["label"]) if labels else None)
    if (~steady).any():
        ax.plot(lam[~steady], yv[~steady], linestyle="none", marker=st["other"], markersize=markersize * 0.9,
                color=NOT_PERIOD1_COLOR, markeredgewidth=0.7,
                label=f"{st['label']}, {names[1]}" if labels else None)
    ax.set_xlabel(axis_label("Lambda", words=True))
    ax.set_ylabel(axis_label(y, words=True))
    return ax


def _special_value(sp: dict, y: str, parameter: str, branch_cols: dict):
    """y at a special point: from its row when stored, else from the neighbouring branch rows."""
    if y in sp and sp[y] == sp[y]:
        return float(sp[y])
    if not branch_cols or y not in branch_cols or "index" not in sp:
        return None
    i = int(sp["index"])
    xv, yv = np.asarray(branch_cols[parameter], float), np.asarray(branch_cols[y], float)
    if not 0 <= i < len(xv):
        return None
    j = min(i + 1, len(xv) - 1)
    x0, x1, p = xv[i], xv[j], float(sp[parameter])
    if j > i and min(x0, x1) <= p <= max(x0, x1) and x1 != x0:
        return float(yv[i] + (p - x0) / (x1 - x0) * (yv[j] - yv[i]))
    # At a fold the parameter is an extremum: take the nearer neighbour.
    return float(yv[i] if abs(p - x0) <= abs(p - x1) else yv[j])


def plot_special_points(points, y: str = "p1_rms", ax=None, parameter: str = "Lambda", branch=None,
                        labels: bool = True, markersize: float = 4.5):
    """Small filled markers at folds, period doublings, Neimark-Sacker and branch points."""
    ax = current_axes(ax)
    rows = special_rows(points, parameter)
    bcols = columns(branch) if branch is not None else {}
    by_kind: dict = {}
    for sp in rows:
        v = _special_value(sp, y, parameter, bcols)
        if v is not None and parameter in sp:
            by_kind.setdefault(str(sp["kind"]), []).append((float(sp[parameter]), v))
    for kind, pts in by_kind.items():
        st = SPECIAL_STYLE.get(kind, {**OTHER_SPECIAL_STYLE, "label": kind})
        xs, ys = zip(*pts)
        ax.plot(xs, ys, linestyle="none", marker=st["marker"], color=st["color"], markersize=markersize,
                markeredgewidth=0.5, markeredgecolor="k", label=st["label"] if labels else None, zorder=5)
    return ax


def plot_response(ax, y: str, branch=None, special=None, sweeps=(), parameter: str = "Lambda",
                  rms_harmonics: int = 3, labels: bool = True, max_markers: int | None = None,
                  status: str | None = None):
    """One panel: HBM branch, NI sweeps and special points for column `y`.

    status : how the branch's continuation ended (default: ``branch.status`` of a Branch)
    """
    if status is None:
        status = getattr(branch, "status", None)
    bcols = columns(branch, rms_harmonics) if branch is not None else {}
    if bcols:
        plot_branch(bcols, y, x=parameter, ax=ax, labels=labels, status=status)
    for sw in sweeps:
        if sw is None:
            continue
        direction = sw[0] if isinstance(sw, tuple) else None
        data = sw[1] if isinstance(sw, tuple) else sw
        plot_sweep(data, y, ax=ax, direction=direction, labels=labels, max_markers=max_markers)
    if special is not None:
        plot_special_points(special, y, ax=ax, parameter=parameter, branch=bcols, labels=labels)
    ax.set_xlabel(axis_label(parameter, words=True))
    ax.set_ylabel(axis_label(y, words=True))
    return ax


# --- whole figures ---------------------------------------------------------------------------------
def figure_panels(ys, branch=None, special=None, sweeps=(), parameter: str = "Lambda",
                  rms_harmonics: int = 3, xlim=None, ylim0: bool = True, title: str = "",
                  max_markers: int | None = 80, status: str | None = None,
                  top_axis: tuple | None = None) -> Figure:
    """A figure with one panel (a), (b), ... per column in `ys`.

    top_axis : (label, units per unit Lambda) of a second x axis above the top panel, e.g. the
        input speed in rpm of a gear-train topology (``results.engineering.dimensional_axis``).
    """
    fig, axes = new_figure(len(ys))
    for k, (ax, y) in enumerate(zip(axes, ys)):
        plot_response(ax, y, branch=branch, special=special, sweeps=sweeps, parameter=parameter,
                      rms_harmonics=rms_harmonics, labels=(k == 0), max_markers=max_markers, status=status)
    if parameter in ("Lambda", "Omega"):
        add_top_axis(axes[0], top_axis)
    finish_panels(fig, axes, xlim, ylim0, title=title)
    return fig


def figure_rms(branch=None, special=None, sweeps=(), n_mesh: int = 2, **kw) -> Figure:
    """Fig. 2: p_1^(rms) (a) and p_2^(rms) (b) against the parameter."""
    return figure_panels([f"p{i + 1}_rms" for i in range(n_mesh)], branch, special, sweeps, **kw)


def figure_mean(branch=None, special=None, sweeps=(), n_mesh: int = 2, **kw) -> Figure:
    """Fig. 3: mean components u_1^(1) (a) and u_1^(2) (b)."""
    kw.setdefault("ylim0", False)
    return figure_panels([f"p{i + 1}_mean" for i in range(n_mesh)], branch, special, sweeps, **kw)


def figure_harmonics(branch=None, special=None, sweeps=(), mesh: int = 1, harmonics: int = 3,
                     **kw) -> Figure:
    """Figs. 4 and 5: amplitudes A_1..A_R of p_mesh, one panel each."""
    return figure_panels([f"p{mesh}_A{r + 1}" for r in range(harmonics)], branch, special, sweeps, **kw)


def study_figures(kinds, branch=None, special=None, sweeps=(), n_mesh: int = 2, parameter: str = "Lambda",
                  rms_harmonics: int = 3, harmonics: int = 3, xlim=None, title: str = "",
                  max_markers: int | None = 80, status: str | None = None,
                  top_axis: tuple | None = None) -> dict:
    """The figures of a study, {figure id: Figure}; ids as in the [figures] section.

    status : how the branch's continuation ended (``results/branch.json`` "status"); a branch that
        stopped early ends in a cross on every panel
    top_axis : (label, units per unit Lambda) of a dimensional axis above the top panels
    """
    kw = dict(parameter=parameter, rms_harmonics=rms_harmonics, xlim=xlim, title=title,
              max_markers=max_markers, status=status, top_axis=top_axis)
    out = {}
    if "rms" in kinds:
        out["rms"] = figure_rms(branch, special, sweeps, n_mesh, **kw)
    if "mean" in kinds:
        out["mean"] = figure_mean(branch, special, sweeps, n_mesh, **kw)
    if "harmonics" in kinds:
        for m in range(1, n_mesh + 1):
            out[f"harmonics_p{m}"] = figure_harmonics(branch, special, sweeps, mesh=m,
                                                      harmonics=min(3, harmonics), **kw)
    return out
