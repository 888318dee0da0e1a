"""The child process of one batch run: `python -m seaair.batch_worker SPEC.json`.

SPEC.json holds id (the batch's run id, recorded in the trace's "seaair.batch" metadata), scenario (path),
overrides (--set pairs, seed included), seed, policy (or null), trace (where to write the MCAP) and result
(where to write the outcome as JSON: status, error, metrics, steps, sim_time_s). seaair.batch starts one
of these per run, so that whatever the run's FMUs do to their process (segfault, abort, hang, leak) stays
in it; the parent reads the exit status and this result.

With SEAAIR_LIFELINE=1 (as seaair.batch starts it), stdin is the parent's lifeline: it is never
written, and EOF on it means the parent is gone, so this process exits rather than finish a run no one
will record.

A full disk (no space, over quota, over RLIMIT_FSIZE) while the run writes its files ends this process with
DISK_FULL_EXIT and a one-line error, so that the batch stops instead of failing every run after it.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any

from .supervise import watch_lifeline

DISK_FULL_EXIT = 74  # EX_IOERR: a file of the run could not be written for want of space
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
BATCH_METADATA = "seaair.batch"  # {"run_id": id}: what a resuming batch checks a trace against


def run(spec: dict[str, Any]) -> dict[str, Any]:
    from .orchestrator.scenario import load_scenario
    from .runs import run as run_one

    # the seed is one of the overrides, so the run is exactly `seaair run SCENARIO --set ... --seed N`; it runs
    # supervised like `seaair run`, so a crashing FMU's trace keeps every step before the crash. The run id in
    # the trace is what a resuming batch checks a summary row against (seaair.batch.untrusted).
    scenario = load_scenario(spec["scenario"], spec.get("overrides") or {})
    metadata = {BATCH_METADATA: {"run_id": spec["id"]}} if spec.get("id") else None
    result = run_one(scenario, spec.get("policy"), spec["trace"], isolate=True, metadata=metadata)
    return {"status": result.status, "error": result.error, "metrics": result.metrics, "steps": result.steps,
            "sim_time_s": result.sim_time}


def _write_result(path: Path, result: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(result, default=_number), encoding="utf-8")
    os.replace(tmp, path)  # the parent never reads half a result


def _number(obj: Any) -> Any:
    if hasattr(obj, "item"):  # numpy scalars in metrics
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m seaair.batch_worker SPEC.json", file=sys.stderr)
        return 2
    if os.environ.get("SEAAIR_LIFELINE") == "1":  # set by seaair.batch, which holds the other end
        watch_lifeline()
    spec = json.loads(Path(argv[0]).read_text(encoding="utf-8"))
    result_path = Path(spec["result"])
    try:
        result = run(spec)
    except Exception as exc:  # a run that cannot start (bad policy, unreadable FMU): a failed row, not a crash
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:
            # The trace's own write (named in exc.filename), or another file of the run's (FMU unpacking).
            where = exc.filename or spec["trace"]
            print(f"seaair batch run: cannot write {where}: {exc.strerror}", file=sys.stderr)
            with contextlib.suppress(OSError):  # small, so it may still fit; the exit status tells either way
                _write_result(result_path, {"status": "failed", "error": f"cannot write {where}: {exc.strerror}",
                                            "disk_full": [str(where), exc.strerror], "metrics": {}})
            return DISK_FULL_EXIT
        traceback.print_exc()
        _write_result(result_path, {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}})
        return 1
    _write_result(result_path, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
