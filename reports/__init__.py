"""seaair reports: metrics, figures and PDF reports made from MCAP traces.

    from seaair.reports import make_report
    result = make_report("out/isotherm-paper-seed1.mcap", "report.pdf", figures_dir="figs")

One entry point for every kind of input: a run trace (plain or mission), a training trace, a batch
folder (``summary.json`` + ``runs/*.mcap``) or a folder of traces (one PDF with a section per trace).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from seaair.orchestrator.trace import TRACE_METADATA, TraceError, read_trace

from .pdf import Page, Stopwatch, Timing, write_pdf

__all__ = ["ReportError", "ReportResult", "Timing", "make_report"]


class ReportError(ValueError):
    """The input cannot be reported on; the message says which file and why."""


@dataclass
class ReportResult:
    output: Path
    kind: str  # "run", "training", "batch" or "traces"
    pages: int
    page_titles: list[str]
    figures: list[Path]  # PNGs written with figures_dir
    sources: list[Path]  # traces (or summary.json) the report was made from
    incomplete: list[str] = field(default_factory=list)  # why a source was not complete, one per source
    warnings: list[str] = field(default_factory=list)  # pages that could not be drawn
    # what each step cost: "load" (reading the traces), then each page's drawing, then "finish"
    timings: list[Timing] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.incomplete


def _trace_pages(path: Path, footer: str | None = None) -> tuple[str, str, list[Page], str | None]:
    """(kind, title, pages, problem) of one trace; TraceError becomes ReportError."""
    from .data import load_run, load_training, nothing_readable, trace_kind

    try:
        trace = read_trace(path)
        if nothing_readable(trace):
            raise ReportError(trace.problem or f"{path}: nothing in it is readable")
        if TRACE_METADATA not in trace.metadata:  # a valid MCAP file another tool wrote
            raise ReportError(f"{path} is not a seaair trace: an MCAP file without the {TRACE_METADATA!r} "
                              f"metadata that seaair run, simulate, batch and train write")
        kind = trace_kind(trace)
        if kind == "training":
            from .figures_training import training_pages

            data = load_training(trace)
            pages, title = training_pages(data), f"seaair training report: {data.algo} {data.preset}".strip()
        else:
            from .figures_fleet import fleet_pages
            from .figures_run import run_pages

            run = load_run(trace)
            data = run
            pages = fleet_pages(run) if run.is_fleet else run_pages(run)
            title = f"seaair run report: {run.scenario_name}"
    except TraceError as exc:
        raise ReportError(f"cannot report on {path}: {exc}") from None
    for page in pages:
        page.footer = footer or path.name
    return kind, title, pages, (None if data.complete else data.problem or f"{path} is incomplete")


def make_report(path_or_dir: str | Path, output: str | Path, figures_dir: str | Path | None = None) -> ReportResult:
    """Write the PDF report of a trace, a batch folder or a folder of traces to ``output``.

    With ``figures_dir`` each page is also written there as a PNG. Raises :class:`ReportError` with a
    clear message for a missing path, a file that is not an MCAP trace or a folder with nothing to report;
    a truncated or damaged trace gives a report of what could be read, marked INCOMPLETE.
    """
    src = Path(path_or_dir)
    out = Path(output)
    if not src.exists():
        raise ReportError(f"{src} does not exist")
    if src.is_dir() and (src / "summary.json").exists():
        from .batch import BatchError, load_batch
        from .figures_batch import batch_pages

        watch = Stopwatch()
        try:
            batch = load_batch(src)
        except BatchError as exc:
            raise ReportError(str(exc)) from None
        load = watch.lap("load")
        written = write_pdf(batch_pages(batch), out, title=f"seaair batch report: {batch.scenario}",
                            footer=f"batch {src.name}", figures_dir=figures_dir)
        return ReportResult(out, "batch", written.pages, written.titles, written.figures, [src / "summary.json"],
                            [], written.warnings, [load, *written.timings])
    if src.is_dir():
        return _folder_report(src, out, figures_dir)
    watch = Stopwatch()
    kind, title, pages, problem = _trace_pages(src)
    load = watch.lap("load")
    written = write_pdf(pages, out, title=title, footer=src.name, figures_dir=figures_dir)
    return ReportResult(out, kind, written.pages, written.titles, written.figures, [src],
                        [problem] if problem else [], written.warnings, [load, *written.timings])


def _folder_report(src: Path, out: Path, figures_dir: str | Path | None) -> ReportResult:
    from .pages import message_page, table_pages

    traces = sorted(p for p in src.rglob("*.mcap") if p.is_file())
    if not traces:
        raise ReportError(f"{src} holds no summary.json and no .mcap traces: nothing to report")
    watch = Stopwatch()
    pages: list[Page] = []
    contents: list[list[str]] = []
    problems: list[str] = []
    for path in traces:
        rel = str(path.relative_to(src))
        try:
            kind, _, trace_pages, problem = _trace_pages(path, footer=rel)
        except ReportError as exc:
            message = str(exc)
            problems.append(message)
            contents.append([rel, "unreadable", message])
            pages.append(Page("unreadable", rel, lambda m=message, r=rel: message_page(r, m), footer=rel))
            continue
        if problem:
            problems.append(problem)
        contents.append([rel, kind, "INCOMPLETE: " + problem if problem else "complete"])
        pages.extend(trace_pages)
    from .pages import wrap

    rows = [[wrap(r, 40), k, wrap(s, 90)] for r, k, s in contents]
    cover = Page("contents", "Contents", lambda: table_pages(
        f"Report on {len(traces)} traces in {src.name}", rows, [0.3, 0.1, 0.6], header=["trace", "kind", "state"],
        subtitle="one section per trace, in this order; each starts with its title page"), footer=src.name)
    load = watch.lap("load")
    written = write_pdf([cover, *pages], out, title=f"seaair report: {src.name}", footer=src.name,
                        figures_dir=figures_dir)
    return ReportResult(out, "traces", written.pages, written.titles, written.figures, traces, problems,
                        written.warnings, [load, *written.timings])
