"""The fixed layout of plotting.margins: nothing overlaps (a panel's x label and the next panel's
letter or dimensional axis, the legend and the last x label, the title and the top panel), the
panels of a stack share their left edge, and a map's colour bar keeps its labels on the canvas."""
import numpy as np
import pytest

from gearhbm.plotting.margins import legend_width
from test_plotting import FIGURES

STACKS = sorted(k for k, f in FIGURES.items() if k not in ("heat_map", "stability_chart"))


def panels(fig):
    """The stacked panels of a figure, top first (no colour bars, no secondary axes)."""
    axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    return sorted(axes, key=lambda ax: -ax.get_position().y0)


def overlap(a, b, tol: float = 0.5) -> bool:
    return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol


@pytest.mark.parametrize("kind", STACKS)
def test_stacked_panels_do_not_overlap_and_line_up(kind):
    fig = FIGURES[kind]
    fig.set_dpi(150)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    axes = panels(fig)
    assert len({round(ax.get_position().x0, 9) for ax in axes}) == 1          # one left edge
    for upper, lower in zip(axes[:-1], axes[1:]):
        below = upper.xaxis.get_tightbbox(renderer)                            # ticks and x label
        assert not overlap(below, lower.get_tightbbox(renderer)), f"{kind}: panels overlap"
    boxes = [ax.get_tightbbox(renderer) for ax in axes]
    for legend in fig.legends:
        box = legend.get_window_extent(renderer)
        assert not any(overlap(box, b) for b in boxes), f"{kind}: the legend covers a panel"
    if fig.get_suptitle():
        (title,) = [t for t in fig.texts if t.get_text() == fig.get_suptitle()]
        assert not overlap(title.get_window_extent(renderer), boxes[0]), f"{kind}: the title covers the top panel"


@pytest.mark.parametrize("kind", ["heat_map", "stability_chart"])
def test_a_map_and_its_colour_bar_do_not_overlap(kind):
    fig = FIGURES[kind]
    fig.set_dpi(150)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax, cax = fig.axes[0], fig.axes[1]
    assert not overlap(ax.get_tightbbox(renderer), cax.get_window_extent(renderer))
    assert cax.get_tightbbox(renderer).x1 <= fig.bbox.x1 + 0.5


def test_legend_width_is_what_matplotlib_draws():
    fig = FIGURES["rms"]
    renderer = fig.canvas.get_renderer()
    (legend,) = fig.legends
    fig.canvas.draw()
    labels = [t.get_text() for t in legend.get_texts()]
    columns = len({round(t.get_window_extent(renderer).x0) for t in legend.get_texts()})
    drawn = legend.get_window_extent(renderer).width * 72 / fig.dpi
    assert columns == 3
    assert np.isclose(legend_width(renderer, labels, columns, 7), drawn, rtol=0.01)
