"""Figures drawn from results (imports results and the bottom layer only).

Everything a study or a user draws is re-exported here: ``from gearhbm import plotting`` then
``plotting.plot_branch(branch, ax=ax)`` draws into the user's own axes.
"""
from gearhbm.plotting.branches import (
    CASE_COLORS, SPECIAL_STYLE, STABLE_STYLE, UNSTABLE_STYLE, axis_label, case_figures, columns,
    figure_bifurcation, figure_bytes, figure_cases, figure_harmonics, figure_heat_map, figure_mean,
    figure_panels, figure_rms, figure_stability_chart, parameter_label, plot_bifurcation, plot_branch,
    plot_contact, plot_response, plot_special_points, plot_sweep, quantity_label, special_rows,
    study_figures)
from gearhbm.plotting.subharmonic import (
    figure_subharmonic, plot_ni_periods, plot_period_branch, plot_poincare_branches, poincare_table)

__all__ = [
    "CASE_COLORS", "SPECIAL_STYLE", "STABLE_STYLE", "UNSTABLE_STYLE", "axis_label", "case_figures",
    "columns", "figure_bifurcation", "figure_bytes", "figure_cases", "figure_harmonics",
    "figure_heat_map", "figure_mean", "figure_panels", "figure_rms", "figure_stability_chart",
    "figure_subharmonic", "parameter_label", "plot_bifurcation", "plot_branch", "plot_contact",
    "plot_ni_periods", "plot_period_branch", "plot_poincare_branches", "plot_response",
    "plot_special_points", "plot_sweep", "poincare_table", "quantity_label", "special_rows",
    "study_figures",
]
