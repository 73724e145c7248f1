"""Axis labels in words and the paper's symbols ("mesh frequency $\\Lambda$", "rms of $p_1$")."""
from __future__ import annotations

import re

# Words and symbol of each model parameter a study may vary (the last part of its path).
PARAMETER_TEXT = {
    "Lambda": ("mesh frequency", r"$\Lambda$"), "Omega": ("mesh frequency", r"$\Lambda$"),
    "kappa": ("stiffness amplitude", r"$\kappa$"), "damping_ratio": ("damping ratio", r"$\zeta$"),
    "torque": ("input torque", r"$T_1$ [N m]"), "phase": ("mesh phase", r"$\Gamma$"),
    "mesh_phase": ("mesh phase", r"$\Gamma$"), "damping_scale": ("damping scale", ""),
    "load_scale": ("load scale", ""),
}
QUANTITY_TEXT = {"unstable_width": r"width of $\Lambda$ without stable period-1 motion",
                 "folds": "number of folds", "period_doublings": "number of period doublings"}


def _mesh(i: str) -> str:
    return f"$p_{i}$"


def axis_label(name: str, words: bool = False) -> str:
    """Label of a column name in the paper's notation; ``words=True`` adds what it is.

    ``axis_label("p1_rms")`` is ``$p_1^{(\\mathrm{rms})}$``; with words, ``rms of $p_1$``.
    """
    if name in PARAMETER_TEXT:
        text, symbol = PARAMETER_TEXT[name]
        if not words:
            return symbol or text
        return f"{text} {symbol}".strip()
    m = re.fullmatch(r"p(\d)_rms", name)
    if m:
        return f"rms of {_mesh(m[1])}" if words else rf"$p_{m[1]}^{{(\mathrm{{rms}})}}$"
    m = re.fullmatch(r"p(\d)_rms_true", name)
    if m:
        return f"true rms of {_mesh(m[1])}"
    m = re.fullmatch(r"p(\d)_mean", name)
    if m:
        symbol = rf"$u_1^{{({m[1]})}}$"
        return f"mean of {_mesh(m[1])}, {symbol}" if words else symbol
    m = re.fullmatch(r"p(\d)_A(\d+(?:\.\d+)?)", name)
    if m:
        symbol = rf"$A_{{{m[2]}}}^{{({m[1]})}}$"
        return f"harmonic {m[2]} of {_mesh(m[1])}, {symbol}" if words else symbol
    m = re.fullmatch(r"p(\d)", name)
    if m:
        return f"Poincaré section $p_{m[1]}(kT)$" if words else rf"$p_{m[1]}(kT)$"
    return name


def parameter_label(path: str, labels: dict | None = None) -> str:
    """Axis label of a case axis: the [maps] label, else the parameter in words, symbol and path."""
    if labels and path in labels:
        return labels[path]
    last = path.split(".")[-1]
    if last not in PARAMETER_TEXT:
        return path
    return f"{axis_label(last, words=True)} ({path})"


def quantity_label(column: str) -> str:
    """Colour-bar label of a summary column (peak rms, widths, counts)."""
    m = re.fullmatch(r"p(\d)_peak_rms(_stable)?", column)
    if m:
        return f"peak rms of {_mesh(m[1])}" + (" over stable solutions" if m[2] else " (all solutions)")
    m = re.fullmatch(r"p(\d)_peak_(\w+?)(_stable)?", column)
    if m:
        return f"{axis_label(m[2], words=True)} of the peak of {_mesh(m[1])}" + (" (stable)" if m[3] else "")
    return QUANTITY_TEXT.get(column, column)


def period_label(period: int) -> str:
    """Band label of a bifurcation diagram: ``1T``, ``2T``, ... or ``C`` (not periodic)."""
    return "C" if period == 0 else f"{period}T"
