"""`seaair batch`: the command line of seaair.batch. `register(subparsers)` adds it to a parser."""
from __future__ import annotations

import argparse
import sys
from typing import Any

DESCRIPTION = """\
Run a scenario many times headless: every seed of --seeds times every point of the --grid (their
cartesian product), each run in its own process, so a crashing or hanging FMU costs that run only.

Into --out DIR go runs/<id>.mcap (a trace per run), summary.csv and summary.json (a row per run: id,
seed, params, status, error, trace, metrics, wall_s; rewritten after every finished run) and, at the
end, report.pdf when the reports package can make one. A run's id is a hash of its resolved scenario,
policy and seed and of the contents of its FMUs and policy files: run the same command again and the runs
whose status is ok (and whose trace is a complete trace of that run) are skipped, the failed, timed-out
and never-started ones run (resume after Ctrl-C, a crash or a reboot; add seeds or grid values to extend
a batch); after an FMU is rebuilt or a policy retrained, its runs run again. A full disk stops the batch
with one line; the finished runs stay in summary.json, and the same command resumes.

Statuses: ok; failed (an FMU error, an exception, or the process killed by a signal: the error says
which, with the run's last output lines); timeout (killed after --timeout seconds); pending (not run).
Exit status 0 when every run is ok, 1 otherwise."""

EPILOG = """\
examples:
  seaair batch isotherm-paper --seeds 0:8 --policy contour --out out/b1
  seaair batch isotherm-paper --seeds 0:4 --grid eddy.noise_std=0,0.35,0.707 --grid usv_0.U0=1,1.5 \\
      --policy contour --workers 4 --timeout 600 --retries 1 --out out/noise
  seaair batch rendezvous-eddy --seeds 0:100 --policy planner --scheduler tcp://10.0.0.5:8786 --out out/rdv"""


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add `batch` to an argparse sub-parser set (what build_parser's add_subparsers returns)."""
    from .arguments import count, seconds

    p = subparsers.add_parser("batch", help="run seeds x parameter grid headless, crash-isolated and resumable",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name (e.g. isotherm-paper) or .toml file")
    p.add_argument("--seeds", metavar="A:B", default=None,
                   help="seeds A, A+1, ..., B-1: half-open like Python's range, so 0:8 is 8 runs 0..7; a single "
                        "number is one seed (default: the scenario's seed)")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="a grid axis: NAME is any --set name (eddy.noise_std, usv_0.U0, mission.T_target, "
                        "duration, ...), values are read like --set values (TOML: 1.5, true, \"ccw\", [1,2]); "
                        "repeat for more axes, the batch runs their cartesian product with every seed")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="a fixed override for every run, as in `seaair run --set` (repeatable)")
    from .arguments import POLICY_HELP, swap_options

    swap_options(p)  # a partner swap for every run, as in `seaair run --swap`
    p.add_argument("--policy", metavar="P", default=None,
                   help=f"who acts: {POLICY_HELP}; without it every run is a plain co-simulation with inputs at "
                        "their start values")
    p.add_argument("--workers", type=count(1), default=None, metavar="N",
                   help="runs at a time on this machine (default: the number of CPU cores); ignored with "
                        "--scheduler, where the cluster's worker threads decide")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on a Dask cluster (needs seaair[dask]; its workers need seaair installed and the "
                        "FMUs built at the same paths); traces come back to --out on this machine")
    p.add_argument("--timeout", type=seconds, default=None, metavar="S",
                   help="kill a run after S seconds of wall-clock time (process start included): status timeout")
    p.add_argument("--retries", type=count(0, 100), default=0, metavar="N",
                   help="run a failed or timed-out run up to N more times (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="batch folder: traces, summary, report (resumable)")
    p.add_argument("--no-report", action="store_true", help="do not make report.pdf at the end")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_batch)
    return p


def cmd_batch(args: argparse.Namespace) -> int:
    from .arguments import scenario_overrides
    from .batch import DiskFull, parse_grid, parse_seeds, run_batch

    try:
        result = run_batch(args.scenario, out=args.out, seeds=parse_seeds(args.seeds), grid=parse_grid(args.grid),
                           sets=scenario_overrides(args), policy=args.policy, workers=args.workers,
                           scheduler=args.scheduler, timeout=args.timeout, retries=args.retries,
                           progress=not args.quiet, report=not args.no_report)
    except DiskFull as exc:  # its message is the whole story: what could not be written, what is kept
        print(f"seaair: error: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{n} {s}" for s, n in result.counts.items() if n)
    skipped = f" ({result.skipped} already done before)" if result.skipped else ""
    print(f"batch: {len(result.rows)} runs: {counts}{skipped}; summary {result.out / 'summary.csv'}"
          + (f", report {result.report}" if result.report else ""))
    for row in result.rows:
        if row["status"] != "ok":
            first = (row["error"] or "").splitlines()[0] if row["error"] else ""
            print(f"  {row['id']} seed {row['seed']} {row['params'] or ''}: {row['status']}: {first}")
    return 0 if result.ok else 1
