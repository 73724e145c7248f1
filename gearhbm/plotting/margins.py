"""Where the axes go: margins from the text around each panel, computed once, before drawing.

A layout engine (constrained or tight) measures every artist of a figure, several times, and
makes ``savefig`` draw the whole figure once more before the real drawing; for a study's figures
that was most of their cost. Our figures have a fixed structure (a stack of panels, each with a
letter or title above, tick labels and an axis label below and to the left, an optional
dimensional axis on top; a title above and a legend below the stack; a colour bar at the right of
a map), so their margins follow from the font sizes and from the widths of the tick labels, which
are formatted here without creating a tick artist. The axis labels and titles are then pinned at
fixed offsets in points, so nothing is searched at draw time either. Offsets are in points, so a
figure keeps its layout at any dpi.
"""
from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib import cbook
from matplotlib.font_manager import FontProperties
from matplotlib.text import Annotation
from matplotlib.transforms import offset_copy

PAD = 5.0                 # free edge of the figure, points
TICK_PAD = 4.0            # tick label to spine (ticks point inward, so only the pad)
OUT_TICK = 3.5            # length of a tick that points outward (colour bars)
LABEL_PAD = 4.0           # axis label to its tick labels
TITLE_PAD = 4.0           # panel letter or title above the axes (or above its dimensional axis)
GAP = 6.0                 # between a panel's x label and the next panel's letter, or the legend
LINE = 1.25               # height of a text line per point of font size (ascent and descent)
MATH_LINE = 1.5           # the same for a label with sub- or superscripts ($A_1^{(1)}$)
COLORBAR_WIDTH = 11.0     # points
COLORBAR_GAP = 10.0       # between a map and its colour bar


def font_points(size) -> float:
    """A font size (points, or a name such as "medium") in points."""
    return FontProperties(size=size).get_size_in_points()


def text_width(renderer, text: str, size) -> float:
    """Width in points of `text` (plain or mathtext, one line or several) at font size `size`."""
    return max((line_width(renderer, line, font_points(size)) for line in str(text).split("\n") if line),
               default=0.0)


# Widths by (line, points, dpi): tick labels repeat from panel to panel and figure to figure, and
# laying out a line is most of what measuring costs. The width depends on the font and the dpi
# only, not on the renderer (which is not kept).
LINE_WIDTHS: dict = {}
MAX_CACHED = 4096


def line_width(renderer, line: str, points: float) -> float:
    """Width in points of one line of text at `points` (as drawn at the renderer's dpi)."""
    key = (line, points, renderer.dpi)
    width = LINE_WIDTHS.get(key)
    if width is None:
        w, _, _ = renderer.get_text_width_height_descent(line, FontProperties(size=points),
                                                         ismath=cbook.is_math_text(line))
        width = w * 72.0 / renderer.dpi
        if len(LINE_WIDTHS) < MAX_CACHED:
            LINE_WIDTHS[key] = width
    return width


def text_height(text: str, size) -> float:
    """Height in points of a label (its lines; taller with sub- or superscripts), 0 when empty."""
    if not text:
        return 0.0
    lines = str(text).split("\n")
    return font_points(size) * sum(MATH_LINE if cbook.is_math_text(t) else LINE for t in lines)


def shows_labels(axis) -> bool:
    """True when `axis` draws its major tick labels on either side."""
    params = axis.get_tick_params(which="major")
    return any(v for k, v in params.items() if k.startswith("label"))


def tick_labels(axis) -> list[str]:
    """The major tick labels `axis` will draw: its locator and formatter over its view interval."""
    if not shows_labels(axis):
        return []
    lo, hi = sorted(axis.get_view_interval())
    span = (hi - lo) or 1.0
    locs = np.asarray(axis.get_major_locator()(), float)
    locs = locs[(locs >= lo - 1e-9 * span) & (locs <= hi + 1e-9 * span)]
    return [s for s in axis.get_major_formatter().format_ticks(list(locs)) if s]


def tick_size(axis, default: str = "ytick.labelsize") -> float:
    """Font size in points of the tick labels of `axis` (as set by tick_params, else rcParams)."""
    size = axis.get_tick_params(which="major").get("labelsize")
    return font_points(size if size is not None else matplotlib.rcParams[default])


def tick_width(renderer, axis) -> float:
    """Width in points of the widest major tick label of `axis`, 0 without labels."""
    size = tick_size(axis)
    return max((text_width(renderer, s, size) for s in tick_labels(axis)), default=0.0)


def x_tick_height(axis) -> float:
    """Height in points of the tick labels of a horizontal axis, 0 without labels."""
    return tick_size(axis, "xtick.labelsize") * LINE if tick_labels(axis) else 0.0


def top_axis_height(ax) -> tuple[float, float]:
    """(height of a dimensional axis above `ax` with its label, offset of that label), points."""
    height = offset = 0.0
    for child in ax.child_axes:
        axis = child.xaxis
        up = TICK_PAD + x_tick_height(axis) + LABEL_PAD
        height = max(height, up + text_height(axis.get_label_text(), axis.label.get_fontsize()))
        offset = max(offset, up)
    return height, offset


def title_text(ax) -> tuple[str, str]:
    """(location, text) of the title of `ax`: its letter on the left, else its centred title."""
    for loc in ("left", "center"):
        if ax.get_title(loc=loc):
            return loc, ax.get_title(loc=loc)
    return "", ""


def above(ax) -> float:
    """Points taken above `ax` by its dimensional axis and its letter or title."""
    loc, text = title_text(ax)
    size = ax.title.get_fontsize()
    return top_axis_height(ax)[0] + (TITLE_PAD + text_height(text, size) if text else 0.0)


def below_offset(ax) -> float:
    """Points from the lower spine of `ax` to the top of its x label."""
    return TICK_PAD + x_tick_height(ax.xaxis) + LABEL_PAD


def below(ax) -> float:
    """Points taken below `ax` by its x tick labels and x label."""
    if not ax.get_xlabel():
        return TICK_PAD + x_tick_height(ax.xaxis)
    return below_offset(ax) + text_height(ax.get_xlabel(), ax.xaxis.label.get_fontsize())


def left_offset(renderer, ax) -> float:
    """Points from the left spine of `ax` to the edge of its y label that faces the axes."""
    return TICK_PAD + tick_width(renderer, ax.yaxis) + LABEL_PAD


def left(renderer, ax) -> float:
    """Points taken left of `ax` by its y tick labels and y label."""
    return left_offset(renderer, ax) + text_height(ax.get_ylabel(), ax.yaxis.label.get_fontsize())


def right_overhang(renderer, axes) -> float:
    """Points by which x tick labels (also of dimensional axes) may reach past the right spine:
    half of the last label, which may sit on the axis' end."""
    out = 0.0
    for ax in axes:
        for axis in [ax.xaxis] + [c.xaxis for c in ax.child_axes]:
            labels = tick_labels(axis)
            if labels:
                out = max(out, 0.5 * text_width(renderer, labels[-1], tick_size(axis, "xtick.labelsize")))
    return out


def annotations_inward(ax) -> None:
    """Annotations offset from a point (the "ended: ..." notes) hang towards the middle of `ax`:
    to the left of a point in its right half, so they stay inside the canvas."""
    lo, hi = ax.get_xlim()
    for t in ax.texts:
        if not isinstance(t, Annotation) or t.anncoords != "offset points" or hi == lo:
            continue
        dx, dy = t.xyann
        right_half = (t.xy[0] - lo) / (hi - lo) > 0.5
        t.xyann = (-abs(dx) if right_half else abs(dx), dy)
        t.set_horizontalalignment("right" if right_half else "left")


def pin_text(fig, ax, renderer, left_pt: float) -> None:
    """Axis labels and title of `ax` at fixed offsets in points (nothing is searched at draw time).

    left_pt : offset of the y label from the left spine (the same for every panel of a stack,
        so their labels line up)
    """
    annotations_inward(ax)
    if ax.get_ylabel():
        ax.yaxis.set_label_coords(0.0, 0.5, transform=offset_copy(ax.transAxes, fig=fig, x=-left_pt,
                                                                  units="points"))
    if ax.get_xlabel():
        ax.xaxis.set_label_coords(0.5, 0.0, transform=offset_copy(ax.transAxes, fig=fig, y=-below_offset(ax),
                                                                  units="points"))
    height, offset = top_axis_height(ax)
    for child in ax.child_axes:
        if child.xaxis.get_label_text():
            child.xaxis.set_label_coords(0.5, 1.0, transform=offset_copy(ax.transAxes, fig=fig, y=offset,
                                                                         units="points"))
    loc, text = title_text(ax)
    if text:
        ax.set_title(text, loc=loc, y=1.0, pad=height + TITLE_PAD, fontsize=ax.title.get_fontsize()
                     if loc == "center" else LETTER_SIZE)


LETTER_SIZE = 10          # the panel letters (a), (b), ...


def suptitle_height(title: str, size: float) -> float:
    """Points the figure title takes above the panels (with its gap)."""
    return text_height(title, size) + GAP if title else 0.0


def arrange_stack(fig, axes, title: str = "", title_size: float = 9, legend=None) -> None:
    """Place a vertical stack of panels: the same left edge and height for all, the figure title
    above, the figure `legend` (already created, lower centre) below, every label inside the canvas.
    """
    renderer = fig.canvas.get_renderer()
    W, H = fig.get_size_inches() * 72.0
    left_pt = max(left_offset(renderer, ax) for ax in axes)
    x0 = PAD + max(text_height(ax.get_ylabel(), ax.yaxis.label.get_fontsize()) for ax in axes) + left_pt
    x1 = W - PAD - max(right_overhang(renderer, axes), 0.0)
    top = PAD + suptitle_height(title, title_size) + above(axes[0])
    bottom = PAD + below(axes[-1])
    if legend is not None:
        bottom += GAP + legend.get_window_extent(renderer).height * 72.0 / renderer.dpi
        legend.set_bbox_to_anchor((0.5, PAD / H), transform=fig.transFigure)
    gaps = [below(a) + GAP + above(b) for a, b in zip(axes[:-1], axes[1:])]
    h = (H - top - bottom - sum(gaps)) / len(axes)
    y = H - top
    for k, ax in enumerate(axes):
        ax.set_position([x0 / W, (y - h) / H, (x1 - x0) / W, h / H])
        pin_text(fig, ax, renderer, left_pt)
        y -= h + (gaps[k] if k < len(gaps) else 0.0)
    if title:
        fig.suptitle(title, fontsize=title_size, y=1 - PAD / H, va="top")


def arrange_single(fig, ax, cax=None, footnote=None) -> None:
    """Place one axes (a map, a chart) and its colour bar axes `cax` (vertical, at the right).

    footnote : a figure text at the lower left (``fig.supxlabel``) to keep room for below the axes
    """
    renderer = fig.canvas.get_renderer()
    W, H = fig.get_size_inches() * 72.0
    x0 = PAD + left(renderer, ax)
    right = PAD + right_overhang(renderer, [ax])
    if cax is not None:
        bar_text = OUT_TICK + TICK_PAD + tick_width(renderer, cax.yaxis)
        bar_label = cax.yaxis.get_label_text()
        right = PAD + COLORBAR_GAP + COLORBAR_WIDTH + bar_text
        right += LABEL_PAD + text_height(bar_label, cax.yaxis.label.get_fontsize()) if bar_label else 0.0
    x1 = W - right
    top = PAD + above(ax)
    bottom = PAD + below(ax)
    if footnote is not None:
        bottom += text_height(footnote.get_text(), footnote.get_fontsize())
        footnote.set_y(PAD / H)
        footnote.set_verticalalignment("bottom")
    y0, y1 = bottom, H - top
    ax.set_position([x0 / W, y0 / H, (x1 - x0) / W, (y1 - y0) / H])
    pin_text(fig, ax, renderer, left_offset(renderer, ax))
    if cax is not None:
        c0 = x1 + COLORBAR_GAP
        cax.set_position([c0 / W, y0 / H, COLORBAR_WIDTH / W, (y1 - y0) / H])
        if cax.yaxis.get_label_text():
            cax.yaxis.set_label_coords(1.0, 0.5, transform=offset_copy(cax.transAxes, fig=fig, x=bar_text + LABEL_PAD,
                                                                       units="points"))


def legend_width(renderer, labels, ncol: int, fontsize: float) -> float:
    """Width in points of a frameless legend of `labels` in `ncol` columns (filled column by
    column, as matplotlib does), from matplotlib's default handle length and paddings."""
    rc = matplotlib.rcParams
    rows = -(-len(labels) // ncol)
    columns = [labels[k * rows:(k + 1) * rows] for k in range(ncol)]
    entry = (rc["legend.handlelength"] + rc["legend.handletextpad"]) * fontsize
    widths = [entry + max(text_width(renderer, t, fontsize) for t in col) for col in columns if col]
    return sum(widths) + rc["legend.columnspacing"] * fontsize * (len(widths) - 1) + 2 * rc["legend.borderpad"] * fontsize
