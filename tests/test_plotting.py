"""Figures: every kind renders on small synthetic data with nothing outside the canvas, axis labels
in words and symbols, a cross where a branch ended early, deterministic bytes, no pyplot state."""
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from gearhbm import plotting
from gearhbm.results.poincare_table import poincare_table
from gearhbm.results.records import Branch

HARMONICS = 3
LONG_LABEL = "a case label long enough to need its own legend column, Gamma = pi/2"


# --- synthetic results ------------------------------------------------------------------------------
def branch_columns(n: int = 40, lo: float = 0.2, hi: float = 2.6, shift: float = 0.0) -> dict:
    lam = np.linspace(lo, hi, n)
    peak = 0.02 + 0.1 / (1 + 20 * (lam - 1.2 - shift) ** 2)
    cols = {"branch": np.zeros(n), "Lambda": lam}
    for i in (1, 2):
        cols[f"p{i}_rms"] = peak * i
    for i in (1, 2):
        cols[f"p{i}_mean"] = 1.0 + 0.1 * i * np.sin(lam)
    for i in (1, 2):
        for r in range(1, HARMONICS + 1):
            cols[f"p{i}_A{r}"] = peak * i / r
    cols["stable"] = (np.abs(lam - 1.2 - shift) > 0.3).astype(int)
    cols["contact"] = np.where(lam > 1.5, "single_sided", np.where(lam < 0.4, "double_sided", "no_impact"))
    return cols


def special_columns() -> dict:
    return {"kind": np.array(["fold", "period_doubling", "neimark_sacker"]), "Lambda": np.array([0.9, 1.5, 2.0]),
            "p1_rms": np.array([0.05, 0.06, 0.03]), "p2_rms": np.array([0.1, 0.12, 0.06]),
            "index": np.array([10, 20, 30])}


def sweep_columns(direction: str) -> dict:
    lam = np.linspace(0.2, 2.6, 30)[:: 1 if direction == "up" else -1]
    cols = branch_columns(30)
    out = {"Lambda": lam}
    for key in ("p1_rms", "p2_rms", "p1_mean", "p2_mean", "p1_A1", "p1_A2", "p1_A3", "p2_A1", "p2_A2", "p2_A3"):
        out[key] = cols[key][:: 1 if direction == "up" else -1] * 1.01
    out["period"] = np.where(np.abs(lam - 1.9) < 0.15, 2, 1)
    return out


def synthetic_branch(period: int, lo: float, hi: float, n: int = 25, status: str = "completed") -> Branch:
    rng = np.random.default_rng(period)
    width = 2 * HARMONICS * period + 1
    x = 0.01 * rng.normal(size=(n, 2 * width))
    x[:, 0] = x[:, width] = 1.0
    return Branch("Lambda", np.linspace(lo, hi, n), x, n_mesh=2, harmonics=HARMONICS * period,
                  period_multiple=period, stable=(np.arange(n) % 10 < 6).astype(int), status=status)


def bifurcation_tables():
    lam = np.round(np.linspace(0.4, 1.0, 61), 6)
    period = np.where(lam < 0.5, 1, np.where(lam < 0.6, 2, np.where(lam < 0.8, 0, 1)))
    points = {"Lambda": [], "k": [], "p1": [], "p2": []}
    for L, m in zip(lam, period):
        for k in range(m or 8):
            points["Lambda"].append(L)
            points["k"].append(k)
            points["p1"].append(L + 0.05 * k)
            points["p2"].append(1 - L)
    return {"Lambda": lam, "period": period}, {k: np.asarray(v) for k, v in points.items()}


def every_figure() -> dict:
    """One figure of every kind the package draws, {kind: Figure}."""
    branch, special = branch_columns(), special_columns()
    sweeps = [("up", sweep_columns("up")), ("down", sweep_columns("down"))]
    figs = plotting.study_figures(("rms", "mean", "harmonics"), branch=branch, special=special, sweeps=sweeps,
                                  n_mesh=2, xlim=(0.2, 2.6), title="synthetic study", status="max_steps")
    figs["rms_rpm"] = plotting.study_figures(("rms",), branch=branch, special=special, sweeps=sweeps, n_mesh=2,
                                             xlim=(0.2, 2.6), title="a train with gear data",
                                             top_axis=("input speed [rpm]", 1177.19))["rms"]
    families = [{"label": label, "branch": branch_columns(shift=0.1 * k), "special": special_columns(),
                 "sweeps": sweeps if k == 0 else [], "status": "step_too_small" if k == 2 else "completed"}
                for k, label in enumerate(["Gamma = 0", "Gamma = pi", LONG_LABEL])]
    figs.update({f"cases_{kind}": fig for kind, fig in plotting.case_figures(
        ("rms", "mean", "harmonics"), families, n_mesh=2, xlim=(0.2, 2.6), title="synthetic cases",
        top_axis=("mesh frequency [Hz]", 1569.6)).items()})
    periods, points = bifurcation_tables()
    overlay = poincare_table([synthetic_branch(1, 0.4, 1.0), synthetic_branch(2, 0.5, 0.6)])
    figs["bifurcation"] = plotting.figure_bifurcation(periods, points, panels=[(0.4, 0.7), (0.7, 1.0)],
                                                      title="synthetic diagram", overlay=overlay)
    xs, ys = np.linspace(0.05, 0.4, 8), np.linspace(0.01, 0.1, 5)
    Z = np.outer(ys, xs)
    Z[1, 2] = np.nan
    figs["heat_map"] = plotting.figure_heat_map(
        xs, ys, Z, plotting.parameter_label("model.set.kappa"), plotting.parameter_label("model.overrides.damping_ratio"),
        plotting.quantity_label("p1_peak_rms_stable"), design=(0.3, 0.05), title="synthetic map")
    lam = np.linspace(0.2, 2.6, 25)
    counts = (np.add.outer(np.linspace(0, 2, 6), np.sin(3 * lam)) > 0.5).astype(int) + (lam > 1.5)
    figs["stability_chart"] = plotting.figure_stability_chart(
        lam, np.linspace(0.05, 0.4, 6), counts, plotting.parameter_label("model.set.kappa"), design_y=0.3,
        title="synthetic chart")
    p1 = synthetic_branch(1, 1.6, 2.2, status="max_steps")
    subs = [synthetic_branch(2, 1.7, 2.05), synthetic_branch(4, 1.8, 1.9, status="step_too_small")]
    ni = {"Lambda": np.linspace(1.6, 2.2, 20), "p1_rms": np.linspace(0.02, 0.05, 20),
          "p2_rms": np.linspace(0.05, 0.1, 20), "period": np.array([1] * 5 + [2] * 5 + [4] * 5 + [0] * 5)}
    figs["subharmonic"] = plotting.figure_subharmonic(p1, subs, sweeps=[ni], xlim=(1.6, 2.2), special=special)
    return figs


FIGURES = every_figure()


# --- nothing outside the canvas ---------------------------------------------------------------------
def named_extents(fig, renderer):
    """(name, window extent) of every legend, axis (ticks and label), title and text of the figure."""
    out = [(f"figure legend {k}", lg.get_window_extent(renderer)) for k, lg in enumerate(fig.legends)]
    out += [(f"figure text {t.get_text()!r}", t.get_window_extent(renderer)) for t in fig.texts if t.get_text()]
    for k, ax in enumerate(fig.axes):
        out.append((f"axes {k} x axis (ticks, label)", ax.xaxis.get_tightbbox(renderer)))
        out.append((f"axes {k} y axis (ticks, label)", ax.yaxis.get_tightbbox(renderer)))
        if ax.get_legend() is not None:
            out.append((f"axes {k} legend", ax.get_legend().get_window_extent(renderer)))
        for t in ax.texts:
            out.append((f"axes {k} text {t.get_text()!r}", t.get_window_extent(renderer)))
        out.append((f"axes {k} with its titles", ax.get_tightbbox(renderer)))
    return [(name, box) for name, box in out if box is not None]


@pytest.mark.parametrize("dpi", [72, 150, 300])
@pytest.mark.parametrize("kind", sorted(FIGURES))
def test_no_artist_outside_the_canvas(kind, dpi):
    fig = FIGURES[kind]
    assert isinstance(fig.canvas, FigureCanvasAgg)          # drawn on Agg, no pyplot figure manager
    fig.set_dpi(dpi)                                       # text extents do not scale exactly with dpi
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    tol = 0.5                                              # pixels (rounding of the text extents)
    extents = named_extents(fig, renderer)
    assert len(extents) >= 3
    for name, box in extents:
        assert (box.x0 >= canvas.x0 - tol and box.y0 >= canvas.y0 - tol and box.x1 <= canvas.x1 + tol
                and box.y1 <= canvas.y1 + tol), f"{kind}: {name} {box.bounds} outside {canvas.bounds}"
    whole = fig.get_tightbbox(renderer)                   # everything drawn, in inches
    inches = fig.bbox_inches
    assert whole.x0 >= -0.01 and whole.y0 >= -0.01
    assert whole.x1 <= inches.x1 + 0.01 and whole.y1 <= inches.y1 + 0.01


def test_every_figure_kind_is_covered():
    assert {"rms", "mean", "harmonics_p1", "harmonics_p2", "cases_rms", "cases_mean", "cases_harmonics_p1",
            "bifurcation", "heat_map", "stability_chart", "subharmonic"} <= set(FIGURES)


def test_a_long_legend_takes_fewer_columns_instead_of_leaving_the_canvas():
    fig = FIGURES["rms"]
    fig.canvas.draw()
    (legend,) = fig.legends
    assert legend.get_window_extent(fig.canvas.get_renderer()).width <= fig.bbox.width


# --- labels -----------------------------------------------------------------------------------------
def test_axis_labels_have_words_and_symbols():
    assert plotting.axis_label("Lambda", words=True) == r"mesh frequency $\Lambda$"
    assert plotting.axis_label("p1_rms", words=True) == r"rms of $p_1$"
    assert plotting.axis_label("p2_mean", words=True) == r"mean of $p_2$, $u_1^{(2)}$"
    assert plotting.axis_label("p1_A0.5", words=True) == r"harmonic 0.5 of $p_1$, $A_{0.5}^{(1)}$"
    assert plotting.axis_label("p1_rms") == r"$p_1^{(\mathrm{rms})}$"          # the bare symbol as before
    assert plotting.parameter_label("model.set.kappa") == r"stiffness amplitude $\kappa$ (model.set.kappa)"
    assert plotting.parameter_label("cases.x", {"cases.x": "my axis"}) == "my axis"
    ax = FIGURES["rms"].axes[1]
    assert ax.get_xlabel() == r"mesh frequency $\Lambda$" and ax.get_ylabel() == r"rms of $p_2$"
    assert FIGURES["bifurcation"].axes[0].get_ylabel() == r"Poincaré section $p_1(kT)$"


# --- a branch that ended early ----------------------------------------------------------------------
def end_markers(ax):
    """The crosses drawn (legend proxies have no data)."""
    return [ln for ln in ax.get_lines() if ln.get_marker() == plotting.ENDED_EARLY_STYLE["marker"]
            and len(ln.get_xdata())]


@pytest.mark.parametrize("status, marked", [("completed", False), ("closed_loop", False), ("max_steps", True),
                                            ("step_too_small", True), ("left_range", True)])
def test_a_branch_that_ended_early_ends_in_a_cross(status, marked):
    fig, (ax,) = plotting.new_figure(1)
    cols = branch_columns(12)
    plotting.plot_branch(cols, "p1_rms", ax=ax, status=status)
    marks = end_markers(ax)
    assert bool(marks) is marked
    if marked:
        assert marks[0].get_xdata()[0] == cols["Lambda"][-1] and marks[0].get_ydata()[0] == cols["p1_rms"][-1]
        assert f"branch ended early ({status})" in ax.get_legend_handles_labels()[1]


def test_the_status_of_a_branch_object_is_used():
    fig, (ax,) = plotting.new_figure(1)
    plotting.plot_branch(synthetic_branch(1, 1.0, 2.0, status="max_steps"), "p1_rms", ax=ax)
    assert len(end_markers(ax)) == 1
    fig, (ax,) = plotting.new_figure(1)
    plotting.plot_branch(synthetic_branch(1, 1.0, 2.0), "p1_rms", ax=ax)
    assert not end_markers(ax)


def test_figures_mark_early_ends_and_say_so_in_the_legend():
    assert all(end_markers(ax) for ax in FIGURES["rms"].axes)
    labels = [t.get_text() for t in FIGURES["rms"].legends[0].get_texts()]
    assert "branch ended early (max_steps)" in labels
    cases = FIGURES["cases_rms"]
    assert all(len(end_markers(ax)) == 1 for ax in cases.axes)      # only the third case stopped early
    assert "branch ended early" in [t.get_text() for t in cases.legends[0].get_texts()]
    sub = FIGURES["subharmonic"]                  # period 1 and period 4 stopped early
    assert all(len(end_markers(ax)) == 2 for ax in sub.axes)
    assert "branch ended early" in [t.get_text() for t in sub.legends[0].get_texts()]


# --- output -----------------------------------------------------------------------------------------
def test_figure_bytes_are_deterministic():
    # As a study writes them: a fresh figure saved once gives the same bytes on every run.
    first, second = every_figure(), every_figure()
    for kind, fmt in (("rms", "png"), ("cases_rms", "png"), ("heat_map", "pdf"), ("stability_chart", "svg"),
                      ("bifurcation", "png")):
        a, b = plotting.figure_bytes(first[kind], fmt, 60), plotting.figure_bytes(second[kind], fmt, 60)
        assert a == b, (kind, fmt)
    assert a[:4] == b"\x89PNG"


def test_plot_functions_draw_into_the_users_axes():
    from matplotlib.figure import Figure
    ax = Figure().add_subplot()
    assert plotting.plot_branch(branch_columns(), "p1_rms", ax=ax) is ax
    assert plotting.plot_sweep(sweep_columns("up"), "p1_rms", ax=ax) is ax
    assert plotting.plot_ni_periods(sweep_columns("up"), "p1_rms", ax=ax) is ax
    assert ax.get_xlabel() == r"mesh frequency $\Lambda$"


def test_poincare_table_lives_in_results_and_plotting_reexports_it():
    table = poincare_table([synthetic_branch(1, 1.0, 2.0, n=5), synthetic_branch(2, 1.0, 2.0, n=4)])
    assert plotting.poincare_table is poincare_table
    assert list(table["period"]) == [1] * 5 + [2] * 8
    assert list(table["k"]) == [0] * 5 + [0] * 4 + [1] * 4
    assert np.isfinite(table["p1"]).all() and np.isfinite(table["p2"]).all()


def test_a_train_with_gear_data_has_an_rpm_axis_on_top():
    fig = FIGURES["rms_rpm"]
    top = [c for ax in fig.axes for c in ax.child_axes]
    assert len(top) == 1 and top[0].get_xlabel() == "input speed [rpm]"
    fig.canvas.draw()
    lo, hi = top[0].get_xlim()
    assert lo == pytest.approx(0.2 * 1177.19) and hi == pytest.approx(2.6 * 1177.19)
