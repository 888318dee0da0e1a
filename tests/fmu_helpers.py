"""Drive the built FMUs through fmpy the way a user would: extract, instantiate, set, step, read.

`fmu_instance(path, start)` is a context manager that yields an initialized `FmuInstance`; every message
the FMU logs through its logger callback lands in `instance.messages`, so a test can check what an FMU
said when it refused something.
"""
from __future__ import annotations

import atexit
import functools
import itertools
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from ctypes import byref
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

FMI2_ERROR = 3


@dataclass(frozen=True)
class LogMessage:
    status: int  # fmi2Status: 0 OK ... 3 error, 4 fatal
    category: str
    text: str


# fmpy's native logger proxy (it formats the variadic message, which ctypes cannot) keeps one Python
# logger for the whole process. Ours is a single, never-freed dispatcher that files each message
# under the instance's componentEnvironment key.
_LOGS: dict[int, list[LogMessage]] = {}
_KEYS = itertools.count(1)


def _dispatch(env, instance_name, status, category, message) -> None:
    msg = LogMessage(int(status), (category or b"").decode(errors="replace"),
                     (message or b"").decode(errors="replace"))
    target = _LOGS.get(env or 0)
    if target is None:
        print(f"[{(instance_name or b'?').decode(errors='replace')}] {msg.text}")
    else:
        target.append(msg)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


@functools.cache
def unzipped(fmu: Path) -> str:
    """The FMU extracted once per test session into a temporary folder."""
    folder = tempfile.mkdtemp(prefix=f"{Path(fmu).stem}-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return fmpy.extract(str(fmu), unzipdir=folder)


@functools.cache
def model_description(fmu: Path):
    return fmpy.read_model_description(str(fmu))


class FmuInstance:
    """One co-simulation instance of a built FMU, addressed by variable name."""

    def __init__(self, fmu: Path, name: str | None = None, library_path: str | None = None):
        self.fmu = Path(fmu)
        self.md = model_description(self.fmu)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.key = next(_KEYS)
        self.messages: list[LogMessage] = []
        _LOGS[self.key] = self.messages
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=unzipped(self.fmu),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name or f"{self.md.modelName}_{self.key}",
            libraryPath=library_path,
        )
        self.time = 0.0
        self._instantiated = False

    # -- lifecycle ----------------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = False) -> None:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOGGER
        callbacks.allocateMemory = _ALLOCATE
        callbacks.freeMemory = _FREE
        callbacks.componentEnvironment = self.key
        addLoggerProxy(byref(callbacks))  # also (re)points the process-wide proxy at _dispatch
        self.slave.instantiate(callbacks=callbacks, loggingOn=logging_on)
        self._instantiated = True

    def initialize(self, start_time: float = 0.0) -> None:
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.time = start_time

    def reset(self) -> None:
        self.slave.reset()
        self.time = 0.0

    def free(self) -> None:
        """Free the instance (if there is one) and unload the library; safe to call twice."""
        if self.slave is None:
            return
        if self._instantiated:
            self.slave.freeInstance()  # fmpy unloads the library here too
        else:
            self.slave.freeLibrary()
        self._instantiated = False
        self.slave = None
        _LOGS.pop(self.key, None)

    # -- values -------------------------------------------------------------------------------------

    def vr(self, name: str) -> int:
        return self.variables[name].valueReference

    def set(self, values: Mapping[str, float | int | bool]) -> None:
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v = self.variables[name]
            vrs, vals = by_type.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            vals.append(value)
        setters = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                   "Boolean": self.slave.setBoolean}
        for type_, (vrs, vals) in by_type.items():
            setters[type_](vrs, vals)

    def get(self, names: Sequence[str]) -> list:
        getters = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                   "Boolean": self.slave.getBoolean}
        out: list = [None] * len(names)
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(names):
            groups.setdefault(self.variables[name].type, []).append(i)
        for type_, idx in groups.items():
            values = getters[type_]([self.variables[names[i]].valueReference for i in idx])
            for i, value in zip(idx, values, strict=True):
                out[i] = value
        return out

    def __getitem__(self, name: str):
        return self.get([name])[0]

    def names(self, causality: str | None = None, type_: str | None = None) -> list[str]:
        return [v.name for v in self.md.modelVariables
                if (causality is None or v.causality == causality) and (type_ is None or v.type == type_)]

    # -- stepping -----------------------------------------------------------------------------------

    def step(self, h: float) -> None:
        self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time = self.time + h

    def record(
        self,
        names: Sequence[str],
        steps: int,
        h: float,
        inputs: Callable[[FmuInstance], Mapping[str, float | int | bool]] | None = None,
        until: Callable[[dict[str, float]], bool] | None = None,
    ) -> dict[str, np.ndarray]:
        """Step `steps` times (or until `until(sample)` holds) and return the time series of `names`,
        sampled at the start time and after every step. `inputs(self)` is applied before each step."""
        rows = [[self.time, *self.get(names)]]
        for _ in range(steps):
            if inputs is not None:
                self.set(inputs(self))
            self.step(h)
            rows.append([self.time, *self.get(names)])
            if until is not None and until(dict(zip(names, rows[-1][1:], strict=True))):
                break
        data = np.array(rows, dtype=float)
        series = {"time": data[:, 0]}
        series.update({name: data[:, i + 1] for i, name in enumerate(names)})
        return series

    # -- FMU state (the time goes with it) -----------------------------------------------------------

    def get_state(self):
        return self.slave.getFMUstate(), self.time

    def set_state(self, saved) -> None:
        state, time = saved
        self.slave.setFMUstate(state)
        self.time = time

    def free_state(self, saved) -> None:
        self.slave.freeFMUstate(saved[0])

    def errors(self) -> list[str]:
        return [m.text for m in self.messages if m.status >= FMI2_ERROR]


@contextmanager
def fmu_instance(
    fmu: Path,
    start: Mapping[str, float | int | bool] | None = None,
    *,
    initialize: bool = True,
    name: str | None = None,
    logging_on: bool = False,
    library_path: str | None = None,
) -> Iterator[FmuInstance]:
    """An instance with `start` values set and, unless `initialize=False`, initialized at t = 0."""
    inst = FmuInstance(fmu, name=name, library_path=library_path)
    try:
        inst.instantiate(logging_on=logging_on)
        if start:
            inst.set(start)
        if initialize:
            inst.initialize()
        yield inst
    finally:
        inst.free()
