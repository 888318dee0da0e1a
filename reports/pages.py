"""Page furniture shared by every report: a page with its header, the INCOMPLETE banner, key-value and
column tables that wrap and spill over several pages, and a page that only says something."""
from __future__ import annotations

import textwrap
from collections.abc import Sequence

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .style import PAGE_SIZE

HEADER_TOP = 0.965
BANNER_COLOR = "#b30000"


def new_page(title: str, subtitle: str | None = None, banner: str | None = None) -> Figure:
    """An empty A4 landscape page with its title (and, for a trace that is not complete, a red banner)."""
    fig = Figure(figsize=PAGE_SIZE)
    fig.text(0.04, HEADER_TOP, title, fontsize=14, fontweight="bold", va="top")
    if subtitle:
        fig.text(0.04, HEADER_TOP - 0.035, subtitle, fontsize=9, color="0.3", va="top")
    if banner:
        add_banner(fig, banner)
    return fig


def add_banner(fig: Figure, text: str, y: float = 0.985) -> None:
    fig.text(0.96, y, textwrap.shorten(text, 150, placeholder=" …"), ha="right", va="top", fontsize=8,
             color="white", fontweight="bold",
             bbox={"boxstyle": "round,pad=0.3", "facecolor": BANNER_COLOR, "edgecolor": "none"})


def content_axes(fig: Figure, top: float = 0.87, bottom: float = 0.06, left: float = 0.04, right: float = 0.96
                 ) -> Axes:
    ax = fig.add_axes((left, bottom, right - left, top - bottom))
    ax.set_axis_off()
    return ax


def wrap(text: str, width: int) -> str:
    """Wrap a cell's text to ``width`` characters (long words such as hashes are not broken)."""
    out = []
    for para in str(text).split("\n"):
        out.extend(textwrap.wrap(para, width, break_long_words=False, break_on_hyphens=False) or [""])
    return "\n".join(out)


def _row_lines(row: Sequence[str]) -> int:
    return max((str(c).count("\n") + 1 for c in row), default=1)


def draw_table(ax: Axes, rows: Sequence[Sequence[str]], widths: Sequence[float], header: Sequence[str] | None = None,
               fontsize: float = 8.0, mono: Sequence[int] = (), bold_first: bool = False, top: float = 1.0) -> float:
    """Draw rows of already-wrapped text into ``ax`` (axes fractions; ``widths`` sum to at most 1).

    Returns the height used, as a fraction of the axes. ``mono`` lists columns set in a monospaced font
    (GUIDs, hashes); ``bold_first`` sets the first column in bold (key-value tables).
    """
    fig = ax.figure
    height_pt = ax.get_position().height * fig.get_figheight() * 72.0
    line = fontsize * 1.35 / height_pt
    pad = fontsize * 0.45 / height_pt
    xs = [0.0]
    for w in widths[:-1]:
        xs.append(xs[-1] + w)
    y = top
    table = ([list(header)] if header else []) + [list(r) for r in rows]
    for i, row in enumerate(table):
        is_header = header is not None and i == 0
        h = _row_lines(row) * line + 2 * pad
        if is_header:
            ax.add_patch(_rect(ax, y - h, h, sum(widths), "#dde4ee"))
        elif (i - (1 if header else 0)) % 2 == 1:
            ax.add_patch(_rect(ax, y - h, h, sum(widths), "#f4f6f9"))
        for j, cell in enumerate(row):
            weight = "bold" if is_header or (bold_first and j == 0) else "normal"
            family = "DejaVu Sans Mono" if (j in mono and not is_header) else "DejaVu Sans"
            ax.text(xs[j] + 0.005, y - pad, str(cell), fontsize=fontsize, va="top", ha="left",
                    fontweight=weight, family=family, transform=ax.transAxes, clip_on=False)
        y -= h
    return top - y


def _rect(ax: Axes, y: float, h: float, w: float, color: str) -> Rectangle:
    return Rectangle((0.0, y), w, h, facecolor=color, edgecolor="none", transform=ax.transAxes, zorder=0,
                     clip_on=False)


def table_height(rows: Sequence[Sequence[str]], fontsize: float, ax_height_in: float, header: bool) -> float:
    """The axes fraction :func:`draw_table` will use for these rows."""
    height_pt = ax_height_in * 72.0
    line = fontsize * 1.35 / height_pt
    pad = fontsize * 0.45 / height_pt
    return sum(_row_lines(r) * line + 2 * pad for r in rows) + ((line + 2 * pad) if header else 0.0)


def table_pages(title: str, rows: Sequence[Sequence[str]], widths: Sequence[float], header: Sequence[str] | None = None,
                subtitle: str | None = None, banner: str | None = None, fontsize: float = 8.0,
                mono: Sequence[int] = (), bold_first: bool = False, empty: str = "(none)", columns: int = 1
                ) -> list[Figure]:
    """A table over as many pages as it needs, its header repeated on each; ``columns`` > 1 sets a
    narrow table (name, value) side by side in that many columns per page."""
    top, bottom = 0.87, 0.06
    ax_h = (top - bottom) * PAGE_SIZE[1]
    blocks: list[list[Sequence[str]]] = [[]]
    used = table_height([], fontsize, ax_h, header is not None)
    for row in rows:
        h = table_height([row], fontsize, ax_h, False)
        if blocks[-1] and used + h > 1.0:
            blocks.append([])
            used = table_height([], fontsize, ax_h, header is not None)
        blocks[-1].append(row)
        used += h
    pages = [blocks[i:i + columns] for i in range(0, len(blocks), columns)]
    figs = []
    gap = 0.03
    width = (0.92 - gap * (columns - 1)) / columns
    for k, page in enumerate(pages):
        suffix = f" (continued, {k + 1}/{len(pages)})" if k else ""
        fig = new_page(title + suffix, subtitle, banner)
        for c, chunk in enumerate(page):
            left = 0.04 + c * (width + gap)
            ax = content_axes(fig, top=top, bottom=bottom, left=left, right=left + width)
            if chunk:
                draw_table(ax, chunk, widths, header, fontsize, mono, bold_first)
            else:
                ax.text(0.0, 1.0, empty, va="top", fontsize=fontsize + 1, color="0.4", transform=ax.transAxes)
        figs.append(fig)
    return figs


def message_page(title: str, text: str, banner: str | None = None) -> Figure:
    """A page that says something in words (a figure that could not be drawn, a section divider)."""
    fig = new_page(title, banner=banner)
    fig.text(0.06, 0.8, wrap(text, 110), fontsize=10, va="top", color="0.15")
    return fig


def no_data(ax: Axes, text: str) -> None:
    """Say in an empty panel why it is empty, instead of leaving a blank frame."""
    ax.text(0.5, 0.5, wrap(text, 60), ha="center", va="center", fontsize=9, color="0.45",
            transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])
