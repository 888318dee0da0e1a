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

DEFAULT_STOP_S = 10.0  # for an FMU or system whose default experiment gives no stop time


def build_master(
    source: str | Path, *, step_size: float | None = None, stop_time: float | None = None,
    start_time: float | None = None, sets: Mapping[str, Any] | None = None,
) -> tuple[Master, bool]:
    """A master for an .fmu (one component named after its model) or an .ssd/.ssp system, over the
    experiment the flags give, else the FMU's or system's default experiment (else from 0 to DEFAULT_STOP_S).

    `sets` are checked per variable (it exists, is a parameter or input, has the value's type and range).
    Returns the master and whether output names should be qualified with the component name."""
    source = Path(source)
    sets = dict(sets or {})
    if source.suffix.lower() == ".fmu":
        info = describe(source)
        name = info.model_identifier
        params = {k.partition(".")[2] if k.startswith(name + ".") else k: v for k, v in sets.items()}
        for k, v in params.items():
            check_value(info, name, k, v, "--set", settable=("parameter", "input"))
        de = info.model_description.defaultExperiment  # fmpy gives its attributes as text
        default = (_number(de.startTime), _number(de.stopTime), info.default_step) if de else (None, None, None)
        t0, t1, h = _experiment(start_time, stop_time, step_size, default, f"{source.name}'s default experiment")
        return Master([ComponentSpec(name, source, params)], step_size=h, start_time=t0, stop_time=t1), False
    system = read_ssd(source)
    params: dict[str, dict[str, Any]] = {n: {} for n in system.components}
    for qn, value in {**system.parameters, **sets}.items():
        comp, var = split_name(qn)
        if comp not in params:
            raise MasterError(f"--set {qn}: the system has no component {comp!r} ({', '.join(params)})")
        if qn in sets:
            check_value(describe(system.components[comp].source), comp, var, value, "--set",
                        settable=("parameter", "input"))
        params[comp][var] = value
    specs = [ComponentSpec(n, c.source, params[n]) for n, c in system.components.items()]
    from .ssp_export import read_experiment

    # An .ssd's DefaultExperiment (an exported archive also gives its step in the OSP annotation)
    ex = read_experiment(system.path) if system.path is not None else None
    default = (ex.start_time, ex.stop_time, ex.step_size) if ex else (None, None, None)
    t0, t1, h = _experiment(start_time, stop_time, step_size, default, "the system's ssd:DefaultExperiment")
    return Master(specs, system.connections, step_size=h, start_time=t0, stop_time=t1), True


def _experiment(start: float | None, stop: float | None, step: float | None,
                default: tuple[float | None, float | None, float | None], where: str) -> tuple[float, float, float]:
    t0 = start if start is not None else (default[0] if default[0] is not None else 0.0)
    t1 = stop if stop is not None else (default[1] if default[1] is not None else t0 + DEFAULT_STOP_S)
    h = step if step is not None else default[2]
    if h is None:
        raise MasterError(f"no step size: give --step-size, since {where} gives none")
    if not t1 > t0:
        raise MasterError(f"the stop time {t1:g} s is not after the start time {t0:g} s")
    return t0, t1, h


def _number(text: Any) -> float | None:
    return None if text in (None, "") else float(text)


def check_variable(info: Any, component: str, name: str, what: str, *, settable: tuple[str, ...]) -> Any:
    """The variable `name` of an FMU that `what` (e.g. "--set") wants to set: refused, named, when it does
    not exist (with did-you-mean) or has another causality."""
    import difflib

    var = info.variables.get(name)
    if var is None:
        close = difflib.get_close_matches(name, list(info.variables), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise MasterError(f"{what} {name}: {info.path.name} has no variable {name!r}{hint}")
    if var.causality not in settable:
        raise MasterError(f"{what} {name}: {component}.{name} is an {var.causality}; only "
                          f"{' or '.join(settable)} variables can be set")
    return var


_TYPE_OK = {"real": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
            "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
            "boolean": lambda v: isinstance(v, bool), "string": lambda v: isinstance(v, str),
            "binary": lambda v: isinstance(v, (bytes, bytearray))}
_EXPECTED = {"real": "a number", "integer": "an integer", "boolean": "true or false", "string": "a string",
             "binary": "bytes"}


def check_value(info: Any, component: str, name: str, value: Any, what: str, *,
                settable: tuple[str, ...]) -> None:
    """Refuse a value for a variable it cannot go to, naming the variable: unknown, of another causality,
    another type, or outside [min, max]."""
    var = check_variable(info, component, name, what, settable=settable)
    if not _TYPE_OK.get(var.kind, lambda v: False)(value):
        raise MasterError(f"{what} {name}: {component}.{name} is {getattr(var, 'type_name', var.kind)}; expected "
                          f"{_EXPECTED.get(var.kind, var.kind)}, got {value!r}")
    if var.kind in ("real", "integer") and ((var.min is not None and value < var.min)
                                            or (var.max is not None and value > var.max)):
        raise MasterError(f"{what} {name}: {component}.{name} = {value!r} is outside [{var.min}, {var.max}]")


class InputTable:
    """Input values over time from a CSV file in fmpy's convention: a `time` column, then one column per
    input (the FMU's variable name, or component.variable for a system). Real inputs are interpolated
    linearly between rows, integers and booleans hold the last row's value; before the first row and after
    the last the first and last values hold."""

    def __init__(self, path: str | Path, master: Master, qualified: bool):
        path = Path(path)
        try:
            with open(path, newline="", encoding="utf-8") as f:
                rows = list(csv.reader(f))
        except (OSError, UnicodeDecodeError) as exc:
            raise MasterError(f"--input {path}: cannot be read: {exc}") from None
        if not rows or not rows[0] or rows[0][0].strip() != "time":
            raise MasterError(f"--input {path}: expected a header row starting with 'time', then input names")
        header = [h.strip() for h in rows[0]]
        (only,) = master.components.values() if not qualified else (None,)
        self.names: list[str] = []
        for col in header[1:]:
            comp_name, var = split_name(col) if qualified else (only.name, col)
            comp = master.components.get(comp_name)
            if comp is None:
                raise MasterError(f"--input {path}: column {col!r}: no component {comp_name!r}")
            check_variable(comp.info, comp_name, var, f"--input {path}: column", settable=("input",))
            self.names.append(f"{comp_name}.{var}")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
        except ValueError as exc:
            raise MasterError(f"--input {path}: a value is not a number: {exc}") from None
        if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(header):
            raise MasterError(f"--input {path}: expected rows of {len(header)} numbers under the header")
        if not np.all(np.isfinite(data)) or np.any(np.diff(data[:, 0]) < 0):
            raise MasterError(f"--input {path}: times must be finite and non-decreasing, values finite")
        kinds = column_kinds(master, self.names)
        for j, (name, kind) in enumerate(zip(self.names, kinds), start=1):
            if kind in ("integer", "boolean") and np.any(data[:, j] != np.round(data[:, j])):
                raise MasterError(f"--input {path}: column {name}: a {kind} input takes whole numbers")
        self.time, self.values, self.hold = data[:, 0], data[:, 1:], [k != "real" for k in kinds]
        self._writer = None

    def at(self, t: float) -> np.ndarray:
        out = np.empty(len(self.names))
        for j, hold in enumerate(self.hold):
            col = self.values[:, j]
            if hold:
                k = max(int(np.searchsorted(self.time, t, side="right")) - 1, 0)
                out[j] = col[k]
            else:
                out[j] = np.interp(t, self.time, col)
        return out

    def apply(self, master: Master) -> None:
        """Set the inputs to their values at the master's time (call after master.start())."""
        if self._writer is None:
            self._writer = master.writer(self.names)
        self._writer.write(self.at(master.time))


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
    names: list[str],
    on_row: Callable[[float, np.ndarray], None],
    inputs: InputTable | None = None,
) -> int:
    """Run the master's experiment (start to stop time), calling on_row(t, outputs) at every communication
    point, inputs (if any) set at each point before the step from it. Returns the number of steps taken:
    fewer when an FMU asked to end the simulation (`master.terminated` says who and when; the row of that
    communication point is written)."""
    master.start()
    reader = master.reader(names)
    return _points(master, inputs, lambda t: on_row(t, reader.read()))


def _points(master: Master, inputs: InputTable | None, at_point: Callable[[float], Any]) -> int:
    """Step a started master through its experiment, setting inputs and calling at_point(t) at every
    communication point, the start included; the number of steps taken (fewer when an FMU asked to end)."""
    if inputs is not None:
        inputs.apply(master)
    at_point(master.time)
    steps = int(round((master.stop_time - master.start_time) / master.step_size))
    for k in range(steps):
        more = master.step()
        if inputs is not None:
            inputs.apply(master)
        at_point(master.time)
        if not more:
            return k + 1
    return steps


def simulate_to_trace(master: Master, source: str | Path, path: str | Path, sets: Mapping[str, Any],
                      inputs: InputTable | None = None) -> str | None:
    """Run from the start to stop_time into an MCAP trace (every output at every communication point).
    An FMU that fails ends the run with the trace finished and the error recorded in it; returns the error."""
    from .fmu import FmuError
    from .recording import OutputRecorder, open_simulation_trace

    error = None
    with open_simulation_trace(path, source, master, stop_time=master.stop_time, sets=dict(sets)) as trace:
        try:
            master.start()
            _points(master, inputs, OutputRecorder(trace, master).record)
            stop = master.terminated
            if stop is not None:  # an FMU asked to end: a normal end at this communication point
                trace.event(master.time, "terminated", stop.message(), component=stop.component,
                            time=stop.time, reason=stop.reason)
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
