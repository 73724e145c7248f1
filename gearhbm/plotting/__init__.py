"""Figures drawn from results (imports results and the bottom layer only).

Everything a study or a user draws is re-exported here: ``from gearhbm import plotting`` then
``plotting.plot_branch(branch, ax=ax)`` draws into the user's own axes. The modules, one job each:

- ``styles``: line and marker styles; ``labels``: axis labels in words and symbols;
  ``tables``: the results and columns the functions accept; ``layout``: figures on the Agg
  canvas, panel finish, legends that fit, ``figure_bytes``;
- ``branches``: one case (Figs. 2-5); ``cases``: several cases (Figs. 6-11);
  ``bifurcation``: Poincare diagrams (Fig. 12); ``subharmonic``: period-m branches;
  ``maps``: heat maps and stability charts of grid studies; ``optimization``: the response
  before and after an optimization and its grid reference; ``margins``: where the axes go.
"""
from gearhbm.plotting.bifurcation import figure_bifurcation, plot_bifurcation, plot_poincare_branches
from gearhbm.plotting.branches import (
    figure_harmonics, figure_mean, figure_panels, figure_rms, plot_branch, plot_branch_end, plot_response,
    plot_special_points, plot_sweep, study_figures)
from gearhbm.plotting.cases import case_figures, case_legend_handles, figure_cases, plot_contact
from gearhbm.plotting.labels import axis_label, parameter_label, period_label, quantity_label
from gearhbm.plotting.layout import (
    current_axes, figure_bytes, figure_legend, finish_panels, new_figure, single_axes)
from gearhbm.plotting.maps import figure_heat_map, figure_stability_chart
from gearhbm.plotting.optimization import figure_before_after, figure_grid_objective
from gearhbm.plotting.styles import (
    CASE_COLORS, ENDED_EARLY_STYLE, SPECIAL_STYLE, STABLE_STYLE, UNSTABLE_STYLE, ended_early)
from gearhbm.plotting.subharmonic import figure_subharmonic, plot_ni_periods, plot_period_branch, split_branches
from gearhbm.plotting.tables import columns, special_rows
from gearhbm.results.poincare_table import poincare_table

__all__ = [
    "CASE_COLORS",
    "ENDED_EARLY_STYLE",
    "SPECIAL_STYLE",
    "STABLE_STYLE",
    "UNSTABLE_STYLE",
    "axis_label",
    "case_figures",
    "case_legend_handles",
    "columns",
    "current_axes",
    "ended_early",
    "figure_before_after",
    "figure_bifurcation",
    "figure_bytes",
    "figure_cases",
    "figure_grid_objective",
    "figure_harmonics",
    "figure_heat_map",
    "figure_legend",
    "figure_mean",
    "figure_panels",
    "figure_rms",
    "figure_stability_chart",
    "figure_subharmonic",
    "finish_panels",
    "new_figure",
    "parameter_label",
    "period_label",
    "plot_bifurcation",
    "plot_branch",
    "plot_branch_end",
    "plot_contact",
    "plot_ni_periods",
    "plot_period_branch",
    "plot_poincare_branches",
    "plot_response",
    "plot_special_points",
    "plot_sweep",
    "poincare_table",
    "quantity_label",
    "single_axes",
    "special_rows",
    "split_branches",
    "study_figures",
]
