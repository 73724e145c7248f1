"""Period-2, 4, ... branches overlaid on the period-1 response, in the paper's style.

Stable solutions thick solid, unstable thin dashed (``plotting.plot_branch``); one colour per
period so the cascade reads at a glance (period 1 stays black as in the paper); NI points
coloured by the period NI detected (open markers: period 1; filled: its own period; crosses:
not periodic).
"""
from __future__ import annotations

import numpy as np

from gearhbm.plotting import branches as plotting
from gearhbm.results import period_m as sh
PERIOD_COLORS = {1: "k", 2: "tab:blue", 4: "tab:red", 8: "tab:green", 16: "tab:purple"}
NI_PERIOD_MARKERS = {1: "o", 2: "s", 4: "D", 8: "^"}


def _color(m: int) -> str:
    return PERIOD_COLORS.get(m, "0.4")


def plot_period_branch(branch, y: str = "p1_rms", ax=None, rms_harmonics: int = 3, labels: bool = True):
    """One branch of any period; y from ``subharmonic.branch_table`` (p1_rms, p2_mean, p1_A0.5...)."""
    cols = sh.branch_table(branch, rms_harmonics) if hasattr(branch, "special_points") else branch
    m = int(np.asarray(cols["period"])[0])
    ax = plotting.plot_branch(cols, y, x="Lambda", ax=ax, labels=False, color=_color(m))
    if labels:
        ax.plot([], [], color=_color(m), linewidth=2.0, label=f"HBM period {m}")
    pds = [s for s in getattr(branch, "special_points", []) if s.kind == "period_doubling"]
    for s in pds:
        v = sh.period_rms(s.x, branch.n_mesh, m, rms_harmonics) if y.endswith("_rms") else None
        if v is not None:
            mesh = int(y[1]) - 1
            st = plotting.SPECIAL_STYLE["period_doubling"]
            ax.plot([s.param], [v[mesh]], linestyle="none", marker=st["marker"], color=_color(2 * m),
                    markeredgecolor="k", markeredgewidth=0.5, markersize=4.5, zorder=5)
    return ax


def plot_ni_periods(sweep, y: str = "p1_rms", ax=None, labels: bool = True, markersize: float = 3.5):
    """NI points with markers and colours by detected period (0 = not periodic: grey crosses)."""
    cols = plotting.columns(sweep)
    lam, yv = np.asarray(cols["Lambda"], float), np.asarray(cols[y], float)
    per = np.asarray(cols["period"], float).astype(int)
    for m in sorted(set(per)):
        sel = per == m
        if m == 0:
            kw = dict(marker="x", color="0.5", label="NI, not periodic")
        else:
            kw = dict(marker=NI_PERIOD_MARKERS.get(m, "v"), markerfacecolor="none" if m == 1 else _color(m),
                      markeredgecolor=_color(m) if m > 1 else "0.3", label=f"NI, period {m}")
        if not labels:
            kw.pop("label")
        ax.plot(lam[sel], yv[sel], linestyle="none", markersize=markersize, markeredgewidth=0.7, **kw)
    return ax


def figure_subharmonic(period1_branch, branches, sweeps=(), ys=("p1_rms", "p2_rms"), xlim=None,
                       rms_harmonics: int = 3, special=None):
    """Panels of ys against Lambda: period-1 branch, the subharmonic branches and NI by period."""
    fig, axes = plotting._figure(len(ys))
    for k, (ax, y) in enumerate(zip(axes, ys)):
        first = k == 0
        plotting.plot_branch(plotting.columns(period1_branch, rms_harmonics), y, x="Lambda", ax=ax,
                             labels=False, color="k")
        if first:
            ax.plot([], [], color="k", linewidth=2.0, label="HBM period 1 (stable solid, unstable dashed)")
        seen = {1}
        for br in branches:
            m = br.period_multiple
            plot_period_branch(br, y, ax=ax, rms_harmonics=rms_harmonics, labels=first and m not in seen)
            seen.add(m)
        if special is not None:
            pd = [r for r in plotting.special_rows(special) if r["kind"] == "period_doubling"]
            plotting.plot_special_points(pd, y, ax=ax, labels=first)
        for sw in sweeps:
            plot_ni_periods(sw, y, ax=ax, labels=first)
        ax.set_xlabel(plotting.axis_label("Lambda"))
        ax.set_ylabel(plotting.axis_label(y))
    # One legend entry per label (several sweeps repeat them).
    plotting._finish(fig, axes, xlim=xlim)
    if fig.legends:
        h, l = axes[0].get_legend_handles_labels()
        uniq = dict(zip(l, h))
        fig.legends.clear()
        fig.legend(list(uniq.values()), list(uniq.keys()), loc="outside lower center", ncol=3, fontsize=7,
                   frameon=False)
    return fig


def poincare_table(branches) -> dict:
    """Long table of the stroboscopic values p_l(t = k T), k = 0..m-1, of HB branches of any period m.

    T = 2 pi q / Lambda is the excitation period, so on the period-m fundamental tau = w0 t these
    are tau = 2 pi k / m: the same section the NI bifurcation diagram samples (t = k T from t = 0).
    """
    from gearhbm import fourier
    rows = {k: [] for k in ("branch", "period", "k", "Lambda", "stable", "p1", "p2")}
    for i, b in enumerate(branches):
        m = int(b.period_multiple)
        c = b.coefficients()                                     # (N, L, 2R+1)
        stable = np.asarray(b.stable, dtype=int) if b.stable is not None else np.full(len(b), -1)
        for k in range(m):
            p = fourier.evaluate(c, np.array([2 * np.pi * k / m]))[..., 0]    # (N, L)
            rows["branch"] += [i] * len(b)
            rows["period"] += [m] * len(b)
            rows["k"] += [k] * len(b)
            rows["Lambda"] += list(np.asarray(b.param, dtype=float))
            rows["stable"] += list(stable)
            rows["p1"] += list(p[:, 0])
            rows["p2"] += list(p[:, 1] if p.shape[1] > 1 else np.full(len(b), np.nan))
    return {k: np.asarray(v) for k, v in rows.items()}


def plot_poincare_branches(table, ax, y: str = "p1", xlim=None):
    """HB branches on a bifurcation diagram: stable solid, unstable dashed, one colour per period."""
    lam = np.asarray(table["Lambda"], float)
    for key in sorted({(int(b), int(k)) for b, k in zip(table["branch"], table["k"])}):
        sel = (np.asarray(table["branch"]) == key[0]) & (np.asarray(table["k"]) == key[1])
        m = int(np.asarray(table["period"])[sel][0])
        x, yv, st = lam[sel], np.asarray(table[y], float)[sel], np.asarray(table["stable"])[sel]
        for lo, hi in _runs(st):
            stable = st[lo] == 1
            ax.plot(x[lo:hi + 1], yv[lo:hi + 1], color=_color(m), linewidth=1.6 if stable else 0.7,
                    linestyle="-" if stable else "--", alpha=0.9 if stable else 0.6)
    for m in sorted({int(v) for v in table["period"]}):
        ax.plot([], [], color=_color(m), linewidth=1.6, label=f"HBM period {m} (stable solid)")
    if xlim is not None:
        ax.set_xlim(*xlim)


def _runs(flags):
    """(first, last) index of each run of equal values (consecutive runs share their end point)."""
    flags = np.asarray(flags)
    cut = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    edges = np.concatenate([[0], cut, [len(flags)]])
    return [(int(a), int(min(b, len(flags) - 1))) for a, b in zip(edges[:-1], edges[1:])]
