"""What `seaair report` costs against the traced run that made its trace: the demo's mission, run and reported.

Each round runs the demo's episode (`seaair demo`: scenario rendezvous-eddy, the shipped SCENARIO-maddpg
policy, else the planner) into a trace and then makes the PDF report of that trace; the two contenders
alternate in that order, round after round (interleaved), after one untimed warm-up of each on a short
episode. Modes (the same for both contenders):

- process (default): in this process, `seaair.runs.run(scenario, policy, trace, isolate=False)` (the env
  and the policy are built inside the timing, as a run builds them) against `seaair.reports.make_report`
  (reading the trace, opening its eddy FMU, drawing and writing every page);
- cli: the commands a person types, each in a new process: `seaair run SCENARIO --policy P --trace T
  --in-process --quiet` against `seaair report T -o PDF`, so both pay Python's start and their imports.

Timings: wall clock (time.perf_counter) and process CPU time (time.process_time; in cli mode the children's
user + system time). Keys: report_over_run, the median over the rounds of report wall / run wall (the issue's
target is <= 0.3), with its min/max; report_over_run_cpu likewise in CPU time; run and report (medians with
min/max); matplotlib_floor, the same number of pages each holding one axes with one two-point line,
written with matplotlib's PDF backend in the report's page size (the least a matplotlib report costs; a third
contender in every round), and matplotlib_floor_over_run; pages, the median cost of each step of make_report
("load" = reading the trace, one per page, then "finish" = the fonts written when the PDF closes) from
in-process reports; same_pdf_bytes, whether a trace
reported again gave the same PDF bytes (two runs' PDFs differ: each trace records its run's wall clock).
Prints JSON and writes bench/results/report_cost.json. About a minute with the defaults.

    .venv/bin/python bench/report_cost.py [--rounds R] [--mode process|cli] [--duration S] [--scenario NAME]
                                          [--policy P] [--cpu C]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from publish import machine, publish  # noqa: E402

from seaair import runs  # noqa: E402
from seaair.agents.checkpoint import pretrained_names  # noqa: E402
from seaair.orchestrator.scenario import Scenario, load_scenario  # noqa: E402
from seaair.reports import ReportResult, Timing, make_report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "report_cost.json"
SEAAIR = Path(sys.executable).with_name("seaair")
TARGET = 0.3
WARM_UP_S = 600.0  # simulated time of the untimed warm-up episode


def timed(call: Callable[[], Any]) -> tuple[float, float, Any]:
    """(wall s, CPU s of this process, result) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = call()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def timed_command(args: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the child: user + system) of one command; it must succeed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - wall
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


class Contenders:
    """The traced run and the report of its trace, in this process or as the seaair commands."""

    def __init__(self, scenario: Scenario, policy: str, sets: list[str], mode: str):
        self.scenario, self.policy, self.sets, self.mode = scenario, policy, sets, mode

    def run(self, trace: Path) -> tuple[float, float]:
        if self.mode == "cli":
            return timed_command([str(SEAAIR), "run", self.scenario.name, "--policy", self.policy, "--trace",
                                  str(trace), "--in-process", "--quiet", *self.sets])
        wall, cpu, result = timed(lambda: runs.run(self.scenario, self.policy, trace, isolate=False))
        if result.error:
            raise SystemExit(f"the run failed: {result.error}")
        return wall, cpu

    def report(self, trace: Path, pdf: Path) -> tuple[float, float, ReportResult | None]:
        """(wall, CPU, the result in process mode: it says what each page cost)."""
        if self.mode == "cli":
            return (*timed_command([str(SEAAIR), "report", str(trace), "-o", str(pdf)]), None)
        wall, cpu, result = timed(lambda: make_report(trace, pdf))
        if result.warnings:
            raise SystemExit(f"the report could not draw every page: {result.warnings}")
        return wall, cpu, result


def matplotlib_floor(pages: int, pdf: Path) -> tuple[float, float]:
    """(wall, CPU) of the least a matplotlib report of `pages` pages costs: each page one axes with one
    two-point line, saved to one PDF, in the report's style and page size."""
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    from seaair.reports.style import PAGE_SIZE

    matplotlib.use("pdf")

    def write() -> None:
        with PdfPages(pdf) as out:
            for _ in range(pages):
                fig = plt.figure(figsize=PAGE_SIZE)
                fig.add_subplot(111).plot([0.0, 1.0], [0.0, 1.0])
                out.savefig(fig)
                plt.close(fig)

    wall, cpu, _ = timed(write)
    return wall, cpu


def spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def page_breakdown(timings: list[list[Timing]]) -> dict[str, dict[str, float]]:
    """Median wall and CPU time of each step of make_report, over the rounds, in report order."""
    names = [t.name for t in timings[0]]
    return {name: {"wall_s": statistics.median(r[i].wall_s for r in timings),
                   "cpu_s": statistics.median(r[i].cpu_s for r in timings)} for i, name in enumerate(names)}


def contest(contenders: Contenders, warm: Contenders, rounds: int, folder: Path) -> dict[str, Any]:
    """The interleaved rounds: timings of both contenders, what each page cost, and the bytes check."""
    warm.run(folder / "warm.mcap")  # untimed: imports, the policy's and FMUs' first loads, the file cache
    warm.report(folder / "warm.mcap", folder / "warm.pdf")
    pages = make_report(folder / "warm.mcap", folder / "warm.pdf").pages
    matplotlib_floor(pages, folder / "floor.pdf")
    cost: dict[str, dict[str, list[float]]] = {k: {"wall_s": [], "cpu_s": []} for k in ("run", "report", "floor")}
    results: list[ReportResult] = []
    for r in range(rounds):
        trace, pdf = folder / f"run-{r}.mcap", folder / f"run-{r}.pdf"
        run_wall, run_cpu = contenders.run(trace)
        report_wall, report_cpu, result = contenders.report(trace, pdf)
        floor_wall, floor_cpu = matplotlib_floor(pages, folder / "floor.pdf")
        for name, wall, cpu in (("run", run_wall, run_cpu), ("report", report_wall, report_cpu),
                                ("floor", floor_wall, floor_cpu)):
            cost[name]["wall_s"].append(wall)
            cost[name]["cpu_s"].append(cpu)
        if result is not None:
            results.append(result)
    if not results:  # cli mode: what each page cost, from reports in this process after the contest
        results = [make_report(folder / f"run-{r}.mcap", folder / f"again-{r}.pdf") for r in range(rounds)]
    else:  # the same trace reported again must give the same bytes (each run's wall clock is in its trace)
        make_report(folder / "run-0.mcap", folder / "again-0.pdf")
    same = all((folder / f"again-{r}.pdf").read_bytes() == (folder / f"run-{r}.pdf").read_bytes()
               for r in range(rounds) if (folder / f"again-{r}.pdf").exists())
    ratios = [b / a for a, b in zip(cost["run"]["wall_s"], cost["report"]["wall_s"])]
    cpu_ratios = [b / a for a, b in zip(cost["run"]["cpu_s"], cost["report"]["cpu_s"])]
    floor_ratios = [b / a for a, b in zip(cost["run"]["wall_s"], cost["floor"]["wall_s"])]
    return {
        "report_over_run": statistics.median(ratios),
        "report_over_run_spread": {"min": min(ratios), "max": max(ratios)},
        "report_over_run_cpu": statistics.median(cpu_ratios),
        "report_over_run_cpu_spread": {"min": min(cpu_ratios), "max": max(cpu_ratios)},
        "target": TARGET,
        "meets_target": statistics.median(ratios) <= TARGET,
        "run": {k: spread(v) for k, v in cost["run"].items()},
        "report": {k: spread(v) for k, v in cost["report"].items()},
        "matplotlib_floor": {k: spread(v) for k, v in cost["floor"].items()},
        "matplotlib_floor_over_run": {"median": statistics.median(floor_ratios), "min": min(floor_ratios),
                                      "max": max(floor_ratios)},
        "pages": page_breakdown([result.timings for result in results]),
        "pdf_pages": results[0].pages,
        "same_pdf_bytes": same,
        "trace_bytes": (folder / "run-0.mcap").stat().st_size,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (>= 3)")
    ap.add_argument("--mode", choices=("process", "cli"), default="process",
                    help="in this process (default) or as the seaair commands, each a new process")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scenario's)")
    ap.add_argument("--scenario", default="rendezvous-eddy", help="scenario (default: the demo's)")
    ap.add_argument("--policy", default=None, help="policy (default: the demo's)")
    ap.add_argument("--cpu", type=int, default=None, help="pin this process (and its children) to one core")
    args = ap.parse_args()
    if args.rounds < 3:
        ap.error("--rounds must be >= 3")
    if args.cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})
    scenario = load_scenario(args.scenario, {"duration": args.duration} if args.duration else None)
    shipped = f"{scenario.name}-maddpg"
    policy = args.policy or (shipped if shipped in pretrained_names() else "planner")
    contenders = Contenders(scenario, policy, ["--set", f"duration={args.duration!r}"] if args.duration else [],
                            args.mode)
    warm = Contenders(load_scenario(args.scenario, {"duration": WARM_UP_S}), policy,
                      ["--set", f"duration={WARM_UP_S!r}"], args.mode)
    with tempfile.TemporaryDirectory(prefix="report-cost-") as folder:
        measured = contest(contenders, warm, args.rounds, Path(folder))
    out = {"scenario": scenario.name, "policy": policy, "mode": args.mode, "rounds": args.rounds,
           "sim_hours": scenario.duration / 3600.0, **measured,
           "machine": machine()}
    publish(out, RESULT)


if __name__ == "__main__":
    main()
