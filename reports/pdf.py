"""Assembling pages into one PDF, reproducibly: the same pages give the same bytes.

Reproducible because the PDF carries no creation or modification date and fixed Creator/Producer
strings, every page is drawn under the same fixed rcParams (never the user's matplotlibrc), and
figures are plain :class:`matplotlib.figure.Figure` objects (no pyplot state carried between reports).
A page whose drawing fails becomes a page that says why, so one odd series never costs the whole report.
"""
from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from .pages import message_page
from .style import PNG_DPI, RC_PARAMS

PDF_METADATA = {
    "Creator": "seaair reports",
    "Producer": "seaair reports (matplotlib)",
    "CreationDate": None,
    "ModDate": None,
}


@dataclass
class Page:
    """One page (or a run of pages, e.g. a long table) of a report, drawn only when the PDF is written."""

    name: str  # short slug, used for the PNG file names
    title: str
    draw: Callable[[], Figure | Sequence[Figure]]
    footer: str | None = None  # overrides the report's footer (a folder report names each page's trace)


@dataclass(frozen=True)
class Timing:
    """What one step of making a report cost: wall clock and this process's CPU time [s]."""

    name: str
    wall_s: float
    cpu_s: float


class Stopwatch:
    """Times steps one after another: each :meth:`lap` closes the step begun at the previous one."""

    def __init__(self) -> None:
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def lap(self, name: str) -> Timing:
        wall, cpu = time.perf_counter(), time.process_time()
        timing = Timing(name, wall - self._wall, cpu - self._cpu)
        self._wall, self._cpu = wall, cpu
        return timing


@dataclass
class Written:
    pages: int = 0
    titles: list[str] = field(default_factory=list)  # one per PDF page
    figures: list[Path] = field(default_factory=list)  # PNG files written
    warnings: list[str] = field(default_factory=list)  # pages that could not be drawn
    timings: list[Timing] = field(default_factory=list)  # one per Page (drawing and writing it), then "finish"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-").lower() or "page"


def write_pdf(pages: Sequence[Page], output: str | Path, *, title: str, footer: str = "",
              figures_dir: str | Path | None = None) -> Written:
    """Draw every page into ``output`` (and a PNG of each into ``figures_dir``). The PDF is written to a
    temporary name beside it and moved into place, so a failure (a page that raises, a full disk) never
    leaves a half-written report and never destroys the one that was there; the PNGs likewise."""
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    png_dir = Path(figures_dir) if figures_dir is not None else None
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
    partial = _partial(output)  # hidden and per process: two reports into one folder do not collide
    written = Written()
    watch = Stopwatch()
    try:
        with matplotlib.rc_context(RC_PARAMS), PdfPages(partial, metadata={**PDF_METADATA, "Title": title}) as pdf:
            for page in pages:
                for j, fig in enumerate(_draw(page, written)):
                    written.pages += 1
                    written.titles.append(page.title)
                    label = f"{page.footer or footer}   page {written.pages}".strip()
                    fig.text(0.96, 0.012, label, ha="right", va="bottom", fontsize=7, color="0.45")
                    pdf.savefig(fig)
                    if png_dir is not None:
                        suffix = f"-{j + 1}" if j else ""
                        png = png_dir / f"{written.pages:02d}-{_slug(page.name)}{suffix}.png"
                        _save_png(fig, png)
                        written.figures.append(png)
                written.timings.append(watch.lap(page.name))
        os.replace(partial, output)
        written.timings.append(watch.lap("finish"))  # fonts and cross-reference table, written on close
    finally:
        partial.unlink(missing_ok=True)
    return written


def _partial(path: Path) -> Path:
    return path.with_name(f".{path.name}.partial-{os.getpid()}")


def _save_png(fig: Figure, png: Path) -> None:
    tmp = _partial(png)
    try:
        fig.savefig(tmp, format="png", dpi=PNG_DPI, metadata={"Software": "seaair reports"})
        os.replace(tmp, png)
    finally:
        tmp.unlink(missing_ok=True)


def _draw(page: Page, written: Written) -> list[Figure]:
    try:
        figs = page.draw()
        return [figs] if isinstance(figs, Figure) else list(figs)
    except Exception as exc:  # one page's data is odd: say so on the page, keep the rest of the report
        text = f"{type(exc).__name__}: {exc}"
        written.warnings.append(f"{page.title}: {text}")
        return [message_page(page.title, f"This page could not be drawn from the trace ({text}).")]
