"""The child process of a supervised run (`python -m seaair.run_child SPEC.json`): runs the episode with every
trace call sent through a pipe to the supervising process (seaair.supervise), which writes the trace."""
from __future__ import annotations

import faulthandler
import json
import mmap
import signal
import sys
from functools import partial
from pathlib import Path
from typing import Any

from .orchestrator.scenario import resolve
from .runs import run
from .supervise import PipeTraceWriter, send, watch_lifeline


def main(argv: list[str]) -> int:
    spec = json.loads(Path(argv[0]).read_text(encoding="utf-8"))
    watch_lifeline()
    signal.signal(signal.SIGTERM, _raise_interrupt)
    faulthandler.enable()  # a native crash prints the Python stack into the output the parent keeps
    fd = spec["fd"]
    with open(spec["marker"], "r+b") as f:
        marker = memoryview(mmap.mmap(f.fileno(), 8)).cast("i")  # the mapping outlives the file object
    try:
        scenario = resolve(spec["raw"], Path(spec["path"]) if spec["path"] else None)
        scenario.overridden = frozenset(spec["overridden"])
        result = run(scenario, spec["policy"], spec["trace"], trace_writer=partial(PipeTraceWriter, fd),
                     marker=marker)
    except ValueError as exc:  # the user's mistake found before the run (a policy that does not fit, ...)
        if not send(fd, "error", (exc,), {}, strict=False):
            send(fd, "error", (ValueError(str(exc)),), {})
        return 2
    send(fd, "result", (result,), {})
    return 0


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
