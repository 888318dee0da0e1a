"""`seaair report`: PDF reports from traces, training traces and batch folders.

seaair/cli.py adds the command with ``register(sub)``; everything about it lives here.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DESCRIPTION = """\
Write a PDF report from MCAP traces. What it reports on depends on what you give it:

  a run trace (seaair run ... --trace T.mcap)
      title page (scenario, system, every FMU's GUID and SHA-256, seed, versions, wall time, policy),
      scenario parameters, tracks over the temperature field, cross-track error, measured and true
      temperature, heading and speed, for mission 2 the UAV's round trip, distances, radio links, data
      read, speed, energy and state of charge, the episode's metrics, the event log and snapshots
  a training trace (DDPG / MADDPG training)
      returns and steps per episode with 50-episode moving averages, Q values and losses, and the
      tracking error at the evaluation episodes (the paper's Table 3)
  a batch folder (summary.json, runs/*.mcap)
      completion and success rates, metric distributions per scenario variant, failed runs and errors
  a folder of traces without summary.json
      one PDF with a section per trace

A trace cut short is reported as far as it can be read and marked INCOMPLETE on its title page.
The same inputs always give the same PDF bytes."""

EPILOG = """\
examples:
  seaair report out/isotherm-paper-seed1.mcap
  seaair report out/batch-noise/ -o noise.pdf --figures figs/
"""


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``report`` to the seaair command's subparsers."""
    p = subparsers.add_parser("report", help="PDF report from a trace, a training trace or a batch folder",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="TRACE_OR_DIR", help="an .mcap trace, a batch folder, or a folder of traces")
    p.add_argument("-o", "--output", metavar="report.pdf", default=None,
                   help="where to write the PDF (default: the trace's name with .pdf, or DIR/report.pdf)")
    p.add_argument("--figures", metavar="DIR", default=None, help="also write every page as a PNG into DIR")
    p.add_argument("--timings", action="store_true",
                   help="say what each step cost: reading the traces, each page, writing the fonts")
    p.set_defaults(func=cmd_report)
    return p


def default_output(source: Path) -> Path:
    return source / "report.pdf" if source.is_dir() else source.with_suffix(".pdf")


def cmd_report(args: argparse.Namespace) -> int:
    from .reports import ReportError, make_report

    source = Path(args.source)
    output = Path(args.output) if args.output else default_output(source)
    if output.resolve() == source.resolve():
        raise ReportError(f"the output {output} would overwrite the input")
    started = time.monotonic()
    result = make_report(source, output, figures_dir=args.figures)  # errors: one line by seaair.cli.main
    took = time.monotonic() - started
    print(f"wrote {result.output}: {result.kind} report, {result.pages} pages, from {len(result.sources)} "
          f"source{'s' if len(result.sources) != 1 else ''} in {took:.1f} s"
          + (f"; {len(result.figures)} PNGs in {args.figures}" if args.figures else ""))
    if args.timings:
        for step in result.timings:
            print(f"  {step.name:<16} {step.wall_s:6.2f} s wall  {step.cpu_s:6.2f} s CPU")
    for problem in result.incomplete:
        print(f"  INCOMPLETE: {problem}", file=sys.stderr)
    for warning in result.warnings:
        print(f"  warning: a page could not be drawn: {warning}", file=sys.stderr)
    return 0
