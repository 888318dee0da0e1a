"""Batch throughput: runs per second with 1 and 2 local workers on the same batch, and their ratio.

Batch: isotherm-paper with the contour tracker, 8 seeds, duration shortened so one run (its own Python
process: start, imports, scenario, co-simulation, trace) takes about 1-2 s. Each repeat runs the whole
batch into a fresh folder (nothing skipped), through seaair.batch.run_batch exactly as
`seaair batch` does; the worker counts alternate between repeats so that a drift in machine load hits
both. Medians over the repeats. Target: 2 workers >= 1.7x the runs/s of 1 (on 2 cores). Each
configuration also reports the CPU seconds its batch got per wall second ("cores_used"), which shows
when other load on the machine, not the batch, set the numbers.
Prints JSON and writes it to bench/results/batch_scaling.json.

    .venv/bin/python bench/batch_scaling.py [--seeds 8] [--duration 900] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from publish import publish  # noqa: E402

from seaair.batch import run_batch  # noqa: E402

SCENARIO = "isotherm-paper"
POLICY = "contour"
TARGET_RATIO = 1.7
WORKERS = (1, 2)
RESULT = ROOT / "bench" / "results" / "batch_scaling.json"


def _cpu_s() -> float:
    # This process and every finished child (the runs are waited for here, so they are counted).
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def one_batch(workers: int, seeds: int, duration: float) -> tuple[float, float, list[float]]:
    """(wall s, CPU s, per-run wall s) of one whole batch into a fresh folder."""
    out = Path(tempfile.mkdtemp(prefix="seaair-bench-batch-"))
    try:
        c0, t0 = _cpu_s(), time.perf_counter()
        result = run_batch(SCENARIO, out=out, seeds=range(seeds), sets={"duration": duration}, policy=POLICY,
                           workers=workers, progress=False, report=False)
        elapsed, cpu = time.perf_counter() - t0, _cpu_s() - c0
        bad = [r for r in result.rows if r["status"] != "ok"]
        if bad:
            raise SystemExit(f"benchmark batch had failing runs: {bad[0]['status']}: {bad[0]['error']}")
        return elapsed, cpu, [r["wall_s"] for r in result.rows]
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--duration", type=float, default=900.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    load_before = os.getloadavg()
    one_batch(1, 1, args.duration)  # warm-up: FMU extraction cache, page cache
    elapsed: dict[int, list[float]] = {w: [] for w in WORKERS}
    cpu: dict[int, list[float]] = {w: [] for w in WORKERS}
    run_walls: dict[int, list[float]] = {w: [] for w in WORKERS}
    for _ in range(args.repeats):
        for w in WORKERS:
            e, c, walls = one_batch(w, args.seeds, args.duration)
            elapsed[w].append(e)
            cpu[w].append(c)
            run_walls[w] += walls
    per_workers = {
        str(w): {
            "runs_per_s": args.seeds / statistics.median(elapsed[w]),
            "batch_s_median": statistics.median(elapsed[w]),
            "batch_s_repeats": elapsed[w],
            "run_wall_s_median": statistics.median(run_walls[w]),
            # CPU seconds per wall second: ~workers when the machine gave the batch that many cores; less
            # means other load took them, and the runs/s say more about that load than about the batch.
            "cores_used_median": statistics.median(c / e for c, e in zip(cpu[w], elapsed[w])),
            "cpu_s_per_run_median": statistics.median(cpu[w]) / args.seeds,
        }
        for w in WORKERS
    }
    ratio = per_workers["2"]["runs_per_s"] / per_workers["1"]["runs_per_s"]
    report = {
        "benchmark": "batch_scaling",
        "scenario": SCENARIO,
        "policy": POLICY,
        "seeds": args.seeds,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "workers": per_workers,
        "speedup_2_over_1": ratio,
        "target_speedup": TARGET_RATIO,
        "meets_target": ratio >= TARGET_RATIO,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
                    "loadavg_before": [round(x, 2) for x in load_before],
                    "loadavg_after": [round(x, 2) for x in os.getloadavg()]},
    }
    publish(report, RESULT)


if __name__ == "__main__":
    main()
