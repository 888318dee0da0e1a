"""Text placed so that it neither overlaps nor leaves its axes: vertical event labels along a time axis,
and the size a legend will take (to lay a page out round it before anything is drawn).

Sizes come from the font's own metrics (``matplotlib.textpath``), the ones the renderers use, so the
layout is decided without a renderer and is the same on every run.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from matplotlib.axes import Axes
from matplotlib.font_manager import FontProperties
from matplotlib.patheffects import withStroke
from matplotlib.text import Annotation
from matplotlib.textpath import text_to_path

LINE_EM = 1.07  # a line of text is this many font sizes high (DejaVu Sans' ascent + descent)
PAD = 2.0  # [pt] between a label and its line, and between a label and the axes' frame
GAP = 1.5  # [pt] kept free between two labels
HALO = withStroke(linewidth=2.0, foreground="white")  # readable over the lines it crosses


def text_width(text: str, fontsize: float) -> float:
    """Width [pt] of one line of text at ``fontsize``."""
    width, _, _ = text_to_path.get_text_width_height_descent(text, FontProperties(size=fontsize), ismath=False)
    return float(width)


def legend_size(labels: Sequence[str], fontsize: float) -> tuple[float, float]:
    """(width, height) [pt] of a one-column legend of these labels with matplotlib's default spacing: the
    widest label plus handle, pads and frame; a line per label plus the label spacing between them."""
    if not labels:
        return 0.0, 0.0
    widest = max(text_width(label, fontsize) for label in labels)
    # handle 2.0 + text pad 0.8 + border pads 2 x 0.4 + frame (font sizes)
    width = widest + 4.6 * fontsize
    height = len(labels) * (LINE_EM + 0.5) * fontsize - 0.5 * fontsize + 1.0 * fontsize
    return width, height


@dataclass(frozen=True)
class Label:
    x: float  # data coordinate on the axes' x axis
    text: str
    color: str = "0.3"


def vertical_labels(ax: Axes, labels: Sequence[Label], fontsize: float = 7.0) -> list[Annotation]:
    """Write each label upright beside its vertical line at x, hanging from the top of the axes, on the
    right of the line (on its left where the right would leave the axes). A label that would overlap one
    already placed moves down below it; one that fits nowhere keeps the top. The axes' x limits and
    position must be final, as in a page laid out by a grid spec."""
    fig = ax.figure
    pos = ax.get_position()
    width = pos.width * fig.get_figwidth() * 72.0
    height = pos.height * fig.get_figheight() * 72.0
    x0, x1 = ax.get_xlim()
    thick = LINE_EM * fontsize
    placed: list[tuple[float, float, float, float]] = []  # (left, right, bottom, top) [pt] in the axes
    out = []
    for label in sorted(labels, key=lambda item: item.x):
        if not (min(x0, x1) <= label.x <= max(x0, x1)) or x1 == x0:
            continue
        at = (label.x - x0) / (x1 - x0) * width
        left = at + PAD if at + PAD + thick <= width - PAD else at - PAD - thick
        length = text_width(label.text, fontsize)
        top = _free_top(placed, left, left + thick, length, height)
        placed.append((left, left + thick, top - length, top))
        out.append(ax.annotate(label.text, (label.x, 1.0), xycoords=("data", "axes fraction"),
                               xytext=(left - at, top - height), textcoords="offset points", rotation=90,
                               ha="left", va="top", fontsize=fontsize, color=label.color, annotation_clip=False,
                               path_effects=[HALO]))
    return out


def _free_top(placed: list[tuple[float, float, float, float]], left: float, right: float, length: float,
              height: float) -> float:
    """The highest top [pt] at which a label of this extent overlaps nothing placed and stays inside."""
    near = [box for box in placed if box[0] < right + GAP and left - GAP < box[1]]
    for top in sorted({height - PAD, *(box[2] - GAP for box in near)}, reverse=True):
        if top - length < PAD:
            break
        if all(top - length >= box[3] + GAP or top <= box[2] - GAP for box in near):
            return top
    return height - PAD
