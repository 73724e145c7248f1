"""Figures on the Agg canvas (no pyplot state): panels, their finish, legends that fit, bytes out.

No layout engine: :func:`finish_panels` places the panels once from the text around them
(:mod:`gearhbm.plotting.margins`), so ``savefig`` draws each figure exactly once. A figure changed
after it was finished can still be laid out by matplotlib: ``fig.set_layout_engine("constrained")``.
"""
from __future__ import annotations

import io

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gearhbm.plotting.margins import LETTER_SIZE, arrange_stack, legend_width

class SharedParserCanvas(FigureCanvasAgg):
    """The Agg canvas, whose renderers all use one mathtext parser.

    matplotlib gives every renderer a parser of its own, and a parse cache with it, so each
    figure parsed every label again ("mesh frequency $\\Lambda$", "$A_1^{(1)}$": about a tenth of a
    study figure's time); a parse depends only on the text, dpi and font, so one cache serves all.
    """

    parser = None

    def get_renderer(self):
        renderer = super().get_renderer()
        if SharedParserCanvas.parser is None:
            SharedParserCanvas.parser = renderer.mathtext_parser
        renderer.mathtext_parser = SharedParserCanvas.parser
        return renderer


# Legends below the panels keep this fraction of the figure's width free at either edge: text
# widths do not scale exactly with the dpi (hinting), and a legend measured at the figure's dpi
# must still fit when it is saved at another one.
LEGEND_MARGIN = 0.04


def new_figure(n_panels: int = 1, width: float = 6.0, height: float = 2.6) -> tuple[Figure, list]:
    """A Figure on its own Agg canvas with `n_panels` axes stacked vertically (placed by finish_panels)."""
    fig = Figure(figsize=(width, height * n_panels), layout=None)
    SharedParserCanvas(fig)
    axes = fig.subplots(n_panels, 1, squeeze=False)[:, 0]
    return fig, list(axes)


def single_axes(width: float, height: float) -> tuple[Figure, object]:
    """A Figure on its own Agg canvas with one axes (maps, charts; placed by margins.arrange_single)."""
    fig = Figure(figsize=(width, height), layout=None)
    SharedParserCanvas(fig)
    return fig, fig.add_subplot(1, 1, 1)


def current_axes(ax):
    """`ax`, or the current pyplot axes when None (interactive use of the plot_* functions)."""
    if ax is None:
        import matplotlib.pyplot as plt
        ax = plt.gca()
    return ax


def figure_legend(fig: Figure, handles, labels=None, max_columns: int = 4, fontsize: float = 7):
    """A legend below the panels with as many columns (up to `max_columns`) as fit the width.

    Below, not inside: inside it would cover the branches. Its width does not depend on where
    it is drawn, so it is measured once per trial column count before the figure is laid out.
    """
    handles = list(handles)
    if labels is None:
        labels = [h.get_label() for h in handles]
    labels = list(labels)
    if not handles:
        return None
    renderer = fig.canvas.get_renderer() if hasattr(fig.canvas, "get_renderer") else None
    room = fig.bbox.width * (1 - 2 * LEGEND_MARGIN)
    ncol = min(max_columns, len(handles))
    if renderer is not None:
        # the widest column count the text widths allow (cheap), then one legend, measured once
        room_pt = room * 72.0 / fig.dpi
        while ncol > 1 and legend_width(renderer, [str(t) for t in labels], ncol, fontsize) > room_pt:
            ncol -= 1
    for ncol in range(ncol, 0, -1):
        legend = fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=fontsize,
                            frameon=False, borderaxespad=0.0)
        if renderer is None or ncol == 1 or legend.get_window_extent(renderer).width <= room:
            return legend
        legend.remove()
    return None


def unique_handles(ax) -> tuple[list, list]:
    """Legend handles and labels of `ax`, one per label (several sweeps repeat theirs)."""
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    return list(uniq.values()), list(uniq.keys())


def finish_panels(fig: Figure, axes, xlim=None, ylim0: bool = True, legend: bool = True,
                  max_columns: int = 4, title: str = "", handles=None):
    """Panel letters (a), (b), ..., limits, inward ticks, one legend for the whole figure and the
    figure title, then the panels' place (:func:`gearhbm.plotting.margins.arrange_stack`).

    legend : a legend below the panels, of `handles` (default: those of the first panel, which
        is the one drawn with labels)
    title : figure title above the panels
    """
    for k, ax in enumerate(axes):
        if len(axes) > 1:
            ax.set_title(f"({chr(ord('a') + k)})", loc="left", fontsize=LETTER_SIZE)
        if xlim is not None:
            ax.set_xlim(*xlim)
        if ylim0:
            ax.set_ylim(bottom=0)
        ax.tick_params(direction="in", top=True, right=True)
    box = None
    if legend:
        entries = (list(handles), None) if handles is not None else unique_handles(axes[0])
        box = figure_legend(fig, *entries, max_columns=max_columns)
    arrange_stack(fig, axes, title=title, legend=box)


# zlib level of the PNGs: 3 compresses these figures within 2 % of the default 6 in half the time.
PNG_COMPRESSION = 3


def opaque_png(fig: Figure, dpi: int) -> bytes:
    """The figure drawn on its Agg canvas at `dpi`, as an RGB PNG (no alpha channel: an opaque
    figure's is 255 everywhere, and a quarter fewer bytes to compress), no text metadata."""
    from PIL import Image            # matplotlib's own dependency
    saved = fig.dpi
    fig.dpi = dpi
    try:
        fig.canvas.draw()
        width, height = fig.canvas.get_width_height(physical=True)
        image = Image.frombuffer("RGBA", (width, height), fig.canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
    finally:
        fig.dpi = saved
    buf = io.BytesIO()
    image.convert("RGB").save(buf, format="png", dpi=(dpi, dpi), compress_level=PNG_COMPRESSION)
    return buf.getvalue()


def figure_bytes(fig: Figure, format: str = "png", dpi: int = 150) -> bytes:
    """Render a Figure with Agg to bytes (no metadata that changes from run to run).

    A PNG of an opaque figure on an Agg canvas of its own (every figure of this package; not a
    pyplot window) is drawn directly and written as RGB; anything else goes through ``savefig``.
    """
    if (format == "png" and isinstance(fig.canvas, FigureCanvasAgg) and fig.canvas.manager is None
            and fig.get_facecolor()[3] == 1 and not matplotlib.rcParams["savefig.transparent"]):
        return opaque_png(fig, dpi)
    buf = io.BytesIO()
    meta = {"Software": None} if format in ("png", "pdf", "svg") else None
    if format == "pdf":
        meta = {"Creator": None, "Producer": None, "CreationDate": None}
    elif format == "svg":
        meta = {"Date": None, "Creator": None}
    # SVG ids are hashes salted with a random value unless a salt is set.
    with matplotlib.rc_context({"svg.hashsalt": "gearhbm"}):
        fig.savefig(buf, format=format, dpi=dpi, metadata=meta)
    return buf.getvalue()


def add_top_axis(ax, top_axis) -> None:
    """A second x axis above `ax` in dimensional units: top_axis = (label, units per unit x)."""
    if not top_axis:
        return
    label, scale = top_axis[0], float(top_axis[1])
    top = ax.secondary_xaxis("top", functions=(lambda x: x * scale, lambda u: u / scale))
    top.set_xlabel(label, fontsize=8)
    top.tick_params(labelsize=7)
