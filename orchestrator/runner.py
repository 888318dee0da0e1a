"""Runs a scenario's system from start to end into an MCAP trace.

An FMU that fails mid-run ends the run cleanly: the error goes into the trace as an event, the trace
is finished and readable, and the result says what happened. Ctrl-C does the same and then propagates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .fmu import FmuError
from .master import MasterError
from .recording import OutputRecorder, open_run_trace
from .scenario import Scenario

SCENE_PERIOD_S = 10.0  # the Foxglove scene is a view, not data: a few frames a minute are enough


@dataclass
class RunResult:
    trace: Path
    status: str  # "ok" or "failed"
    steps: int
    sim_time: float
    error: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)


def run_plain(scenario: Scenario, trace_path: str | Path, *, progress: bool = False) -> RunResult:
    """Run with inputs at their start values (no mission, no policy)."""
    trace_path = Path(trace_path)
    trace_path.parent.mkdir(parents=True, exist_ok=True)
    master = scenario.master()
    decimation = int(scenario.trace.get("decimation", 1))
    scene_every = max(decimation, int(math.ceil(SCENE_PERIOD_S / scenario.step_size)))
    steps_done, error = 0, None
    with open_run_trace(trace_path, scenario, master, mode="plain") as trace:
        try:
            master.start()
            recorder = OutputRecorder(trace, master, scenario.roles)
            values = recorder.record(master.time)
            recorder.scene(master.time, values)
            trace.event(master.time, "start", f"run of {scenario.name} started", seed=scenario.seed)
            bar = tqdm(total=scenario.steps, disable=not progress, unit="step", desc=scenario.name)
            for k in range(1, scenario.steps + 1):
                master.step()
                steps_done = k
                if k % decimation == 0 or k == scenario.steps:
                    values = recorder.record(master.time)
                    if k % scene_every == 0:
                        recorder.scene(master.time, values)
                bar.update()
            bar.close()
            trace.event(master.time, "end", f"run of {scenario.name} finished", steps=steps_done)
        except (FmuError, MasterError) as exc:
            error = str(exc)
            fields = {"component": exc.component, "call": exc.call} if isinstance(exc, FmuError) else {}
            trace.event(master.time, "fmu_error", error, level="error", **fields)
        finally:
            master.close()
    return RunResult(trace_path, "failed" if error else "ok", steps_done,
                     scenario.step_size * steps_done, error)
