"""The child process of one batch run: `python -m seaair.batch_worker SPEC.json`.

SPEC.json holds scenario (path), overrides (--set pairs, seed included), seed, policy (or null), trace
(where to write the MCAP) and result (where to write the outcome as JSON: status, error, metrics, steps,
sim_time_s). seaair.batch starts one of these per run, so that whatever the run's FMUs do to their
process (segfault, abort, hang, leak) stays in it; the parent reads the exit status and this result.

With SEAAIR_LIFELINE=1 (as seaair.batch starts it), stdin is the parent's lifeline: it is never
written, and EOF on it means the parent is gone, so this process exits rather than finish a run no one
will record.
"""
from __future__ import annotations

import json
import os
import sys
import threading
import traceback
from pathlib import Path
from typing import Any

LOST_PARENT_EXIT = 75  # EX_TEMPFAIL: the batch that started this run is gone


def _watch_lifeline() -> None:
    def watch() -> None:
        # os.read on the raw descriptor: sys.stdin's buffered reader would hold a lock that a daemon
        # thread blocked at interpreter exit turns into a fatal error.
        try:
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        os._exit(LOST_PARENT_EXIT)

    if os.environ.get("SEAAIR_LIFELINE") == "1":  # set by seaair.batch, which holds the other end
        threading.Thread(target=watch, name="lifeline", daemon=True).start()


def run(spec: dict[str, Any]) -> dict[str, Any]:
    from .orchestrator.scenario import load_scenario
    from .runs import run as run_one

    # the seed is one of the overrides, so the run is exactly `seaair run SCENARIO --set ... --seed N`
    scenario = load_scenario(spec["scenario"], spec.get("overrides") or {})
    result = run_one(scenario, spec.get("policy"), spec["trace"])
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
    _watch_lifeline()
    spec = json.loads(Path(argv[0]).read_text(encoding="utf-8"))
    result_path = Path(spec["result"])
    try:
        result = run(spec)
    except Exception as exc:  # a run that cannot start (bad policy, unreadable FMU): a failed row, not a crash
        traceback.print_exc()
        _write_result(result_path, {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "metrics": {}})
        return 1
    _write_result(result_path, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
