"""Plain co-simulation of one FMU or a system, with no mission: what `seaair simulate` runs.

Inputs keep their start values (or --set values); every output is recorded at every communication
point, t = 0 included, into CSV (`time` then every output) or an MCAP trace.
"""
from __future__ import annotations

import contextlib
import csv
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .fmu import describe
from .master import ComponentSpec, Master, MasterError, split_name
from .ssp import read_ssd


def build_master(
    source: str | Path, *, step_size: float | None, stop_time: float, sets: Mapping[str, Any] | None = None
) -> tuple[Master, bool]:
    """A master for an .fmu (one component named after its model) or an .ssd/.ssp system.

    Returns the master and whether output names should be qualified with the component name."""
    source = Path(source)
    sets = dict(sets or {})
    if source.suffix.lower() == ".fmu":
        info = describe(source)
        name = info.model_identifier
        params = {k.partition(".")[2] if k.startswith(name + ".") else k: v for k, v in sets.items()}
        for k in params:
            if k not in info.variables:
                raise MasterError(f"--set {k}: {source.name} has no variable {k!r}")
        h = step_size or info.default_step or 1.0
        return Master([ComponentSpec(name, source, params)], step_size=h, stop_time=stop_time), False
    system = read_ssd(source)
    params: dict[str, dict[str, Any]] = {n: {} for n in system.components}
    for qn, value in {**system.parameters, **sets}.items():
        comp, var = split_name(qn)
        if comp not in params:
            raise MasterError(f"--set {qn}: the system has no component {comp!r} ({', '.join(params)})")
        params[comp][var] = value
    specs = [ComponentSpec(n, c.source, params[n]) for n, c in system.components.items()]
    if step_size is None:
        from .ssp_export import read_experiment

        # An exported archive (`seaair export`) gives its step in the DefaultExperiment's OSP annotation.
        step_size = read_experiment(system.path).step_size if system.path is not None else None
    if step_size is None:
        raise MasterError("a system needs --step-size (its .ssd gives none in an ssd:DefaultExperiment)")
    return Master(specs, system.connections, step_size=step_size, stop_time=stop_time), True


def output_names(master: Master, qualified: bool) -> tuple[list[str], list[str]]:
    """(qualified names to read, column names to write) of every output of every component."""
    names, columns = [], []
    for comp in master.components.values():
        for v in comp.info.outputs():
            names.append(f"{comp.name}.{v.name}")
            columns.append(f"{comp.name}.{v.name}" if qualified else v.name)
    return names, columns


def simulate(
    master: Master,
    stop_time: float,
    names: list[str],
    on_row: Callable[[float, np.ndarray], None],
) -> int:
    """Run from the start to stop_time, calling on_row(t, outputs) at every communication point. Returns
    the number of steps taken: fewer when an FMU asked to end the simulation (`master.terminated` says
    who and when; the row of that communication point is written)."""
    steps = int(round(stop_time / master.step_size))
    master.start()
    reader = master.reader(names)
    on_row(master.time, reader.read())
    for k in range(steps):
        more = master.step()
        on_row(master.time, reader.read())
        if not more:
            return k + 1
    return steps


def simulate_to_trace(master: Master, source: str | Path, stop_time: float, path: str | Path,
                      sets: Mapping[str, Any]) -> str | None:
    """Run from the start to stop_time into an MCAP trace (every output at every communication point).
    An FMU that fails ends the run with the trace finished and the error recorded in it; returns the error."""
    from .fmu import FmuError
    from .recording import OutputRecorder, open_simulation_trace

    error = None
    with open_simulation_trace(path, source, master, stop_time=stop_time, sets=dict(sets)) as trace:
        try:
            master.start()
            recorder = OutputRecorder(trace, master)
            recorder.record(master.time)
            for _ in range(int(round(stop_time / master.step_size))):
                more = master.step()
                recorder.record(master.time)
                if not more:  # an FMU asked to end: a normal end at this communication point
                    stop = master.terminated
                    trace.event(master.time, "terminated", stop.message(), component=stop.component,
                                time=stop.time, reason=stop.reason)
                    break
        except (FmuError, MasterError) as exc:
            error = str(exc)
            fields = {"component": exc.component, "call": exc.call} if isinstance(exc, FmuError) else {}
            trace.event(master.time, "fmu_error", error, level="error", **fields)
            trace.close(error, record=False)
    return error


def column_kinds(master: Master, names: list[str]) -> list[str]:
    """"real", "integer" or "boolean" of each qualified output name: how its CSV column is written."""
    return [master.components[c].variable(v).kind for c, v in (split_name(n) for n in names)]


def write_csv(path: Path, columns: list[str], kinds: list[str] | None = None
              ) -> tuple[Callable[[float, np.ndarray], None], Callable[..., None]]:
    """(row, close) for a CSV of `columns`. Rows go to a hidden temporary beside `path` that close() renames
    onto it, so a failed simulation (an FMU error, a full disk) never destroys the file that was there.

    close(ok) keeps the file when ok; close() with no argument judges by whether an exception is on its way
    out, which is what a caller's `finally: close()` means."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")

    def named(exc: OSError) -> OSError:
        exc.filename = str(path)  # the file asked for (a failed write names none, open the temporary)
        return exc

    try:
        f = open(tmp, "w", newline="")
    except OSError as exc:
        raise named(exc) from None
    w = csv.writer(f)

    # integers and booleans stay integral (3, not 3.0), as fmpy writes them; reals as the shortest exact repr
    integral = [k in ("integer", "boolean") for k in (kinds or ["real"] * len(columns))]

    def row(t: float, values: np.ndarray) -> None:
        try:
            w.writerow([repr(float(t)), *(int(x) if i else repr(float(x)) for x, i in zip(values, integral))])
        except OSError as exc:
            raise named(exc) from None

    def close(ok: bool | None = None) -> None:
        if ok is None:
            ok = sys.exc_info()[1] is None
        try:
            if ok:
                f.flush()
                os.fsync(f.fileno())
            f.close()
            if ok:
                os.replace(tmp, path)
        except OSError as exc:
            if ok:
                raise named(exc) from None
        finally:
            with contextlib.suppress(OSError):
                f.close()  # idempotent; a failed flush above leaves the file open
            tmp.unlink(missing_ok=True)

    try:
        w.writerow(["time", *columns])
    except OSError as exc:
        close(False)
        raise named(exc) from None
    return row, close


def split_output_name(qualified: str) -> tuple[str, str]:
    return split_name(qualified)
