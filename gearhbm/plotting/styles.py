"""Line and marker styles of every figure, in the style of the paper (Al-shyyab & Kahraman 2005).

Stable HBM solutions are thick solid lines, unstable ones thin dashed lines; NI results are open
markers (squares sweeping up, triangles sweeping down); special points are small filled markers.
"""
from __future__ import annotations

STABLE_STYLE = {"color": "k", "linewidth": 2.0, "linestyle": "-", "solid_capstyle": "butt"}
UNSTABLE_STYLE = {"color": "k", "linewidth": 0.8, "linestyle": (0, (4, 2))}
UNKNOWN_STYLE = {"color": "0.3", "linewidth": 1.2, "linestyle": "-"}

NI_STYLE = {"up": {"marker": "s", "other": "x", "label": "NI, sweep up"},
            "down": {"marker": "v", "other": "+", "label": "NI, sweep down"}}
NI_COLOR = {"up": "0.3", "down": "tab:blue"}
NOT_PERIOD1_COLOR = "tab:orange"

SPECIAL_STYLE = {
    "fold": {"marker": "o", "color": "tab:red", "label": "fold"},
    "period_doubling": {"marker": "D", "color": "tab:blue", "label": "period doubling"},
    "neimark_sacker": {"marker": "*", "color": "tab:green", "label": "Neimark-Sacker"},
    "branch_point": {"marker": "P", "color": "tab:purple", "label": "branch point"},
}
OTHER_SPECIAL_STYLE = {"marker": "^", "color": "0.2"}

# The last point of a branch whose continuation stopped before the end of its range
# (max_steps, step_too_small, ...): a cross no other marker uses.
ENDED_EARLY_STYLE = {"marker": "X", "markersize": 7.0, "markerfacecolor": "w", "markeredgecolor": "k",
                     "markeredgewidth": 1.0, "linestyle": "none", "zorder": 6}
# Statuses of a branch that covered what was asked (anything else ended early).
FINISHED_STATUSES = ("completed", "closed_loop")

CASE_COLORS = ("k", "tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
               "tab:pink", "tab:olive", "tab:cyan")
# Where the contact regime of a branch differs from "no_impact": small markers on the curve.
CONTACT_STYLE = {"single_sided": {"marker": "|", "label": "tooth separation (SSI)"},
                 "double_sided": {"marker": "o", "label": "back-side contact (DSI)"}}

# One colour per period so a period-doubling cascade reads at a glance (period 1 black as in the paper).
PERIOD_COLORS = {1: "k", 2: "tab:blue", 4: "tab:red", 8: "tab:green", 16: "tab:purple"}
NI_PERIOD_MARKERS = {1: "o", 2: "s", 4: "D", 8: "^"}


def case_color(k: int) -> str:
    """Colour of the k-th case of a multi-case figure (cycling through CASE_COLORS)."""
    return CASE_COLORS[k % len(CASE_COLORS)]


def period_color(m: int) -> str:
    """Colour of motions of period m (grey for periods without their own colour)."""
    return PERIOD_COLORS.get(m, "0.4")


def ended_early(status) -> bool:
    """True for a branch status that means the continuation stopped before its range ended."""
    return status is not None and str(status) not in FINISHED_STATUSES
