"""Figures in the style of the paper (Al-shyyab & Kahraman 2005, Figs. 2-5).

Stable HBM solutions are thick solid lines, unstable ones thin dashed lines, broken where the
stability changes (a line never joins a stable point to an unstable one); NI results are open
markers, squares for the up sweep and triangles for the down sweep; special points (folds, period
doubling, Neimark-Sacker, branch points) are small filled markers.

Every ``plot_*`` function takes results (a :class:`~gearhbm.results.Branch` or
:class:`~gearhbm.results.SweepResult`, or the dict of columns of their CSV files) and an optional
``ax`` and returns the axes. The ``figure_*`` functions build whole figures on
:class:`matplotlib.figure.Figure` objects, which need no GUI backend (they render with Agg).
"""
from __future__ import annotations

import re

import numpy as np
from matplotlib.figure import Figure

STABLE_STYLE = {"color": "k", "linewidth": 2.0, "linestyle": "-", "solid_capstyle": "butt"}
UNSTABLE_STYLE = {"color": "k", "linewidth": 0.8, "linestyle": (0, (4, 2))}
UNKNOWN_STYLE = {"color": "0.3", "linewidth": 1.2, "linestyle": "-"}
NI_STYLE = {"up": {"marker": "s", "other": "x", "label": "NI, sweep up"},
            "down": {"marker": "v", "other": "+", "label": "NI, sweep down"}}
NI_COLOR = {"up": "0.3", "down": "tab:blue"}
SPECIAL_STYLE = {
    "fold": {"marker": "o", "color": "tab:red", "label": "fold"},
    "period_doubling": {"marker": "D", "color": "tab:blue", "label": "period doubling"},
    "neimark_sacker": {"marker": "*", "color": "tab:green", "label": "Neimark-Sacker"},
    "branch_point": {"marker": "P", "color": "tab:purple", "label": "branch point"},
}


# --- data access -----------------------------------------------------------------------------------
def columns(obj, rms_harmonics: int = 3) -> dict:
    """Dict of columns of a Branch, SweepResult, CSV path or dict (returned as is)."""
    if obj is None:
        return {}
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, "special_points"):          # Branch
        return obj.table(rms_harmonics)
    if hasattr(obj, "table"):                   # SweepResult
        return obj.table()
    from gearhbm.io import read_csv
    return read_csv(obj)


def special_rows(obj, parameter: str = "Lambda") -> list[dict]:
    """Special points as rows: a Branch, a list of rows, or special_points.csv columns."""
    if obj is None:
        return []
    if hasattr(obj, "special_points"):
        return [sp.as_row(obj.parameter, obj.n_mesh) for sp in obj.special_points]
    if isinstance(obj, list):
        return obj
    cols = columns(obj)
    n = len(cols.get("kind", []))
    return [{k: v[i] for k, v in cols.items()} for i in range(n)]


def axis_label(name: str) -> str:
    """TeX label of a column name, in the paper's notation."""
    if name in ("Lambda", "Omega"):
        return r"$\Lambda$"
    m = re.fullmatch(r"p(\d)_rms", name)
    if m:
        return rf"$p_{m[1]}^{{(\mathrm{{rms}})}}$"
    m = re.fullmatch(r"p(\d)_rms_true", name)
    if m:
        return rf"true rms of $p_{m[1]}$"
    m = re.fullmatch(r"p(\d)_mean", name)
    if m:
        return rf"$u_1^{{({m[1]})}}$"
    m = re.fullmatch(r"p(\d)_A(\d+)", name)
    if m:
        return rf"$A_{{{m[2]}}}^{{({m[1]})}}$"
    return name


def _runs(stable: np.ndarray, branch: np.ndarray):
    """(start, stop) index ranges of constant stability within one branch id."""
    n = len(stable)
    if n == 0:
        return []
    cut = np.flatnonzero((stable[1:] != stable[:-1]) | (branch[1:] != branch[:-1])) + 1
    edges = np.concatenate([[0], cut, [n]])
    return list(zip(edges[:-1], edges[1:]))


# --- primitives ------------------------------------------------------------------------------------
def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt
        ax = plt.gca()
    return ax


def plot_branch(branch, y: str = "p1_rms", x: str | None = None, ax=None, rms_harmonics: int = 3,
                labels: bool = True, **style):
    """HBM branch: stable thick solid, unstable thin dashed, unknown stability medium solid.

    Parameters
    ----------
    branch : Branch or dict of branch.csv columns
    y : column to plot (``p1_rms``, ``p2_mean``, ``p1_A2``, ...)
    x : parameter column; default the first column after ``branch`` (the continuation parameter)
    labels : add legend labels (once per style)
    style : overrides for every line (e.g. color)
    """
    ax = _axes(ax)
    cols = columns(branch, rms_harmonics)
    if not cols or y not in cols:
        return ax
    names = list(cols)
    x = x or (names[1] if names[0] == "branch" else names[0])
    xv, yv = np.asarray(cols[x], float), np.asarray(cols[y], float)
    stable = np.asarray(cols.get("stable", np.full(len(xv), -1)), float).astype(int)
    bid = np.asarray(cols.get("branch", np.zeros(len(xv))), float)
    seen = set()
    for i0, i1 in _runs(stable, bid):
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
    ax.set_xlabel(axis_label(x))
    ax.set_ylabel(axis_label(y))
    return ax


def plot_sweep(sweep, y: str = "p1_rms", ax=None, direction: str | None = None, labels: bool = True,
               markersize: float = 3.5, max_markers: int | None = None):
    """NI sweep as open markers; points that are not period-1 are drawn as small crosses.

    max_markers : draw every k-th point so that at most this many markers show (None: all);
        a fine sweep would otherwise hide the HBM lines under its markers.
    """
    ax = _axes(ax)
    cols = columns(sweep)
    if not cols or y not in cols or len(cols["Lambda"]) == 0:
        return ax
    if direction is None:
        direction = getattr(sweep, "direction", None) or "up"
    st = NI_STYLE.get(direction, NI_STYLE["up"])
    lam, yv = np.asarray(cols["Lambda"], float), np.asarray(cols[y], float)
    period = np.asarray(cols.get("period", np.ones(len(lam))), float).astype(int)
    if max_markers and len(lam) > max_markers:
        k = int(np.ceil(len(lam) / max_markers))
        lam, yv, period = lam[::k], yv[::k], period[::k]
    p1 = period == 1
    if p1.any():
        ax.plot(lam[p1], yv[p1], linestyle="none", marker=st["marker"], markersize=markersize,
                markerfacecolor="none", markeredgecolor=NI_COLOR.get(direction, "0.3"), markeredgewidth=0.8,
                label=st["label"] if labels else None)
    if (~p1).any():
        ax.plot(lam[~p1], yv[~p1], linestyle="none", marker=st["other"], markersize=markersize * 0.9,
                color="tab:orange", markeredgewidth=0.7,
                label=f"{st['label']}, not period-1" if labels else None)
    ax.set_xlabel(axis_label("Lambda"))
    ax.set_ylabel(axis_label(y))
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
    ax = _axes(ax)
    rows = special_rows(points, parameter)
    bcols = columns(branch) if branch is not None else {}
    by_kind: dict = {}
    for sp in rows:
        v = _special_value(sp, y, parameter, bcols)
        if v is not None and parameter in sp:
            by_kind.setdefault(str(sp["kind"]), []).append((float(sp[parameter]), v))
    for kind, pts in by_kind.items():
        st = SPECIAL_STYLE.get(kind, {"marker": "^", "color": "0.2", "label": kind})
        xs, ys = zip(*pts)
        ax.plot(xs, ys, linestyle="none", marker=st["marker"], color=st["color"], markersize=markersize,
                markeredgewidth=0.5, markeredgecolor="k", label=st["label"] if labels else None, zorder=5)
    return ax


def plot_response(ax, y: str, branch=None, special=None, sweeps=(), parameter: str = "Lambda",
                  rms_harmonics: int = 3, labels: bool = True, max_markers: int | None = None):
    """One panel: HBM branch, NI sweeps and special points for column `y`."""
    bcols = columns(branch, rms_harmonics) if branch is not None else {}
    if bcols:
        plot_branch(bcols, y, x=parameter, ax=ax, labels=labels)
    for sw in sweeps:
        if sw is None:
            continue
        direction = sw[0] if isinstance(sw, tuple) else None
        data = sw[1] if isinstance(sw, tuple) else sw
        plot_sweep(data, y, ax=ax, direction=direction, labels=labels, max_markers=max_markers)
    if special is not None:
        plot_special_points(special, y, ax=ax, parameter=parameter, branch=bcols, labels=labels)
    ax.set_xlabel(axis_label(parameter))
    ax.set_ylabel(axis_label(y))
    return ax


# --- whole figures ---------------------------------------------------------------------------------
def _figure(n_panels: int, width: float = 6.0, height: float = 2.6) -> tuple:
    fig = Figure(figsize=(width, height * n_panels), layout="constrained")
    axes = fig.subplots(n_panels, 1, squeeze=False)[:, 0]
    return fig, list(axes)


def _finish(fig, axes, xlim=None, ylim0: bool = True):
    for k, ax in enumerate(axes):
        if len(axes) > 1:
            ax.set_title(f"({chr(ord('a') + k)})", loc="left", fontsize=10)
        if xlim is not None:
            ax.set_xlim(*xlim)
        if ylim0:
            ax.set_ylim(bottom=0)
        ax.tick_params(direction="in", top=True, right=True)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        # Below the panels: inside, it would cover the branches.
        fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(handles)), fontsize=7,
                   frameon=False)


def figure_panels(ys, branch=None, special=None, sweeps=(), parameter: str = "Lambda",
                  rms_harmonics: int = 3, xlim=None, ylim0: bool = True, title: str = "",
                  max_markers: int | None = 80) -> Figure:
    """A figure with one panel (a), (b), ... per column in `ys`."""
    fig, axes = _figure(len(ys))
    for k, (ax, y) in enumerate(zip(axes, ys)):
        plot_response(ax, y, branch=branch, special=special, sweeps=sweeps, parameter=parameter,
                      rms_harmonics=rms_harmonics, labels=(k == 0), max_markers=max_markers)
    _finish(fig, axes, xlim, ylim0)
    if title:
        fig.suptitle(title, fontsize=9)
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
                  max_markers: int | None = 80) -> dict:
    """The figures of a study, {figure id: Figure}; ids as in the [figures] section."""
    kw = dict(parameter=parameter, rms_harmonics=rms_harmonics, xlim=xlim, title=title,
              max_markers=max_markers)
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


def figure_bytes(fig: Figure, format: str = "png", dpi: int = 150) -> bytes:
    """Render a Figure with Agg to bytes (no metadata that changes from run to run)."""
    import io
    buf = io.BytesIO()
    meta = {"Software": None} if format in ("png", "pdf", "svg") else None
    if format == "pdf":
        meta = {"Creator": None, "Producer": None, "CreationDate": None}
    elif format == "svg":
        meta = {"Date": None, "Creator": None}
    fig.savefig(buf, format=format, dpi=dpi, metadata=meta)
    return buf.getvalue()


# --- several cases in one figure (Figs. 6-11) ---------------------------------------------------------
CASE_COLORS = ("k", "tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
               "tab:pink", "tab:olive", "tab:cyan")
# Where the contact regime of a branch differs from "no_impact": small markers on the curve.
CONTACT_STYLE = {"single_sided": {"marker": "|", "label": "tooth separation (SSI)"},
                 "double_sided": {"marker": "o", "label": "back-side contact (DSI)"}}


def plot_contact(branch, y: str, x: str = "Lambda", ax=None, color: str = "k", labels: bool = True,
                 column: str = "contact", max_markers: int = 60):
    """Mark the branch points whose contact regime is single- or double-sided impact.

    Single-sided impacts get small ticks, double-sided ones small open circles, both thinned to
    at most `max_markers` per regime so that the curve stays visible.
    """
    ax = _axes(ax)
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
        ax.plot(xv[idx], yv[idx], linestyle="none", marker=st["marker"], markersize=3.0 if name ==
                "single_sided" else 2.6, markerfacecolor="none", markeredgecolor=color, markeredgewidth=0.6,
                alpha=0.7, label=st["label"] if labels else None, zorder=4)
    return ax


def _case_legend(fig, axes, families, contact_shown: set):
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=CASE_COLORS[k % len(CASE_COLORS)], **{k2: v for k2, v in STABLE_STYLE.items()
                                                                          if k2 != "color"}, label=f["label"])
               for k, f in enumerate(families)]
    handles += [Line2D([], [], color="0.4", linewidth=2.0, label="stable"),
                Line2D([], [], color="0.4", linewidth=0.8, linestyle=(0, (4, 2)), label="unstable")]
    directions = {sw[0] for f in families for sw in (f.get("sweeps") or ())}
    for d in ("up", "down"):
        if d in directions:
            st = NI_STYLE[d]
            handles.append(Line2D([], [], linestyle="none", marker=st["marker"], markerfacecolor="none",
                                  markeredgecolor=NI_COLOR[d], label=st["label"]))
    if directions:
        handles.append(Line2D([], [], linestyle="none", marker="x", color="tab:orange", label="NI, not period-1"))
    for name in ("single_sided", "double_sided"):
        if name in contact_shown:
            st = CONTACT_STYLE[name]
            handles.append(Line2D([], [], linestyle="none", marker=st["marker"], markerfacecolor="none",
                                  markeredgecolor="0.3", label=st["label"]))
    wide = max(len(h.get_label()) for h in handles) > 22      # long case labels: fewer columns
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3 if wide else 4, len(handles)), fontsize=7,
               frameon=False)


def figure_cases(ys, families, parameter: str = "Lambda", rms_harmonics: int = 3, xlim=None,
                 ylim0: bool = True, title: str = "", max_markers: int | None = 80,
                 contact: bool = True) -> Figure:
    """Panels (a), (b), ... for the columns `ys`, one curve family per case.

    families : list of {"label", "branch", "special", "sweeps"} (branch.csv columns etc.)
    Every case has its own colour; stable thick solid, unstable thin dashed, as in the paper.
    """
    fig, axes = _figure(len(ys))
    shown: set = set()
    for ax, y in zip(axes, ys):
        for k, fam in enumerate(families):
            color = CASE_COLORS[k % len(CASE_COLORS)]
            br = fam.get("branch")
            if br is not None:
                plot_branch(br, y, x=parameter, ax=ax, labels=False, color=color)
                if contact:
                    plot_contact(br, y, x=parameter, ax=ax, color=color, labels=False)
                    shown |= set(np.asarray(br.get("contact", [])).astype(str).tolist())
            for sw in fam.get("sweeps") or ():
                direction, data = sw
                plot_sweep(data, y, ax=ax, direction=direction, labels=False, max_markers=max_markers)
        ax.set_xlabel(axis_label(parameter))
        ax.set_ylabel(axis_label(y))
    _finish(fig, axes, xlim, ylim0)
    _case_legend(fig, axes, families, shown if contact else set())
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def case_figures(kinds, families, n_mesh: int = 2, parameter: str = "Lambda", rms_harmonics: int = 3,
                 harmonics: int = 3, xlim=None, title: str = "", max_markers: int | None = 80) -> dict:
    """The figures of a multi-case study, {figure id: Figure}; ids as in the [figures] section."""
    kw = dict(parameter=parameter, rms_harmonics=rms_harmonics, xlim=xlim, title=title, max_markers=max_markers)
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


# --- bifurcation diagrams (Fig. 12) ------------------------------------------------------------------
def period_label(period: int) -> str:
    return "C" if period == 0 else f"{period}T"


def plot_bifurcation(periods, points, ax=None, y: str = "p1", xlim=None, labels: bool = True,
                     markersize: float = 0.6):
    """Poincare points against Lambda as dots, with the period of each band written above it.

    periods : columns of bifurcation.csv (Lambda, period); points : columns of poincare.csv
    (Lambda, k, p1, p2, ...). Bands of equal period are labelled ``1T``, ``2T``, ... ``C`` (not
    periodic within max_period), as the paper labels Fig. 12.
    """
    ax = _axes(ax)
    lam_p = np.asarray(points["Lambda"], float)
    yv = np.asarray(points[y], float)
    sel = np.ones(lam_p.size, bool) if xlim is None else (lam_p >= xlim[0] - 1e-12) & (lam_p <= xlim[1] + 1e-12)
    ax.plot(lam_p[sel], yv[sel], linestyle="none", marker=".", markersize=markersize, color="k", rasterized=True)
    lam, per = np.asarray(periods["Lambda"], float), np.asarray(periods["period"], float).astype(int)
    order = np.argsort(lam)
    lam, per = lam[order], per[order]
    if xlim is not None:
        keep = (lam >= xlim[0] - 1e-12) & (lam <= xlim[1] + 1e-12)
        lam, per = lam[keep], per[keep]
    if labels and lam.size:
        top = ax.get_ylim()[1] if yv[sel].size == 0 else float(np.max(yv[sel]))
        bottom = float(np.min(yv[sel])) if yv[sel].size else 0.0
        span = max(top - bottom, 1e-9)
        cut = np.flatnonzero(per[1:] != per[:-1]) + 1
        edges = np.concatenate([[0], cut, [lam.size]])
        width = (lam[-1] - lam[0]) if lam.size > 1 else 1.0
        for a, b in zip(edges[:-1], edges[1:]):
            if (lam[b - 1] - lam[a]) < 0.012 * width and per[a] != 0:
                continue                      # bands too narrow to label legibly
            if per[a] == 0:
                ax.axvspan(lam[a], lam[b - 1], color="0.85", zorder=0, linewidth=0)
            ax.text(0.5 * (lam[a] + lam[b - 1]), top + 0.04 * span, period_label(int(per[a])),
                    ha="center", va="bottom", fontsize=6)
        ax.set_ylim(bottom - 0.05 * span, top + 0.14 * span)
    ax.set_xlabel(axis_label("Lambda"))
    ax.set_ylabel(rf"$p_{y[1]}(kT)$" if re.fullmatch(r"p\d", y) else y)
    return ax


def figure_bifurcation(periods, points, panels=(), y: str = "p1", title: str = "", overlay=None) -> Figure:
    """Fig. 12: one panel per Lambda range in `panels` (default: the whole range).

    overlay : optional table of HB branch Poincare values (subharmonic_plots.poincare_table).
    """
    lam = np.asarray(periods["Lambda"], float)
    panels = list(panels) or [(float(lam.min()), float(lam.max()))]
    fig, axes = _figure(len(panels), width=6.5, height=2.8)
    for ax, (lo, hi) in zip(axes, panels):
        plot_bifurcation(periods, points, ax=ax, y=y, xlim=(lo, hi))
        if overlay is not None:
            from gearhbm.plotting.subharmonic import plot_poincare_branches
            ylim = ax.get_ylim()
            plot_poincare_branches(overlay, ax, y=y)
            ax.set_ylim(*ylim)     # the NI points set the scale; branches outside it are clipped
        ax.set_xlim(lo, hi)
    _finish(fig, axes, None, ylim0=False)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


# --- design maps of a grid study ----------------------------------------------------------------------
_PARAM_TEX = {"kappa": r"$\kappa$", "damping_ratio": r"$\zeta$", "torque": r"$T_1$ [N m]",
              "damping_scale": "damping scale", "load_scale": "load scale", "phase": r"$\Gamma$"}
_QUANTITY_TEXT = {"unstable_width": r"width of $\Lambda$ without stable period-1 motion",
                  "folds": "number of folds", "period_doublings": "number of period doublings"}


def parameter_label(path: str, labels: dict | None = None) -> str:
    """Axis label of a case axis: the [maps] label, else the parameter's symbol and its path."""
    if labels and path in labels:
        return labels[path]
    last = path.split(".")[-1]
    return f"{_PARAM_TEX[last]} ({path})" if last in _PARAM_TEX else path


def quantity_label(column: str) -> str:
    m = re.fullmatch(r"p(\d)_peak_rms(_stable)?", column)
    if m:
        return rf"peak $p_{m[1]}^{{(\mathrm{{rms}})}}$" + (" over stable solutions" if m[2] else " (all solutions)")
    m = re.fullmatch(r"p(\d)_peak_(\w+?)(_stable)?", column)
    if m:
        return rf"{axis_label(m[2])} of the peak of $p_{m[1]}$" + (" (stable)" if m[3] else "")
    return _QUANTITY_TEXT.get(column, column)


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges for pcolormesh around sorted centres (half-way between neighbours)."""
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else v[0] * np.array([0.95, 1.05])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _mark_design(ax, x, y, label="paper's design"):
    ax.plot([x], [y], marker="*", ms=13, mfc="w", mec="k", mew=1.2, ls="none", label=label, zorder=5)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)


def figure_heat_map(xs, ys, Z, x_label: str, y_label: str, value_label: str, design=None,
                    title: str = "") -> Figure:
    """A summary column over two axes (pcolormesh, one cell per case, colourbar); NaN = failed."""
    import matplotlib
    fig = Figure(figsize=(5.6, 4.4))
    ax = fig.add_subplot(1, 1, 1)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")     # grey: failed or incomplete
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z), cmap=cmap, shading="flat")
    fig.colorbar(mesh, ax=ax, label=value_label)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if design is not None:
        _mark_design(ax, *design)
    if np.isnan(Z).any():
        ax.text(0.01, -0.13, "grey: case failed or its branch ended early (see summary.csv)", fontsize=6,
                transform=ax.transAxes, va="top")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def figure_stability_chart(lam, values, counts, y_label: str, design_y=None, title: str = "",
                           parameter: str = "Lambda") -> Figure:
    """Stable period-1 solutions over (Lambda, axis): none (red), one (white), 2+ (blue)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    cmap = ListedColormap(["tab:red", "white", "tab:blue"])
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)
    mesh = ax.pcolormesh(_edges(np.asarray(lam, float)), _edges(np.asarray(values, float)),
                         np.minimum(counts, 2), cmap=cmap, norm=norm, shading="flat")
    bar = fig.colorbar(mesh, ax=ax, ticks=[0, 1, 2])
    bar.ax.set_yticklabels(["none\n(unstable)", "one", "2+\n(coexisting)"], fontsize=7)
    bar.set_label("stable period-1 solutions")
    ax.set_xlabel(axis_label(parameter))
    ax.set_ylabel(y_label)
    if design_y is not None:
        ax.axhline(design_y, color="k", lw=0.8, ls=":")
        ax.plot([], [], color="k", lw=0.8, ls=":", label="paper's design")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
