"""One FMU behind a small typed interface, for FMI 2.0 and FMI 3.0 co-simulation FMUs from any tool.

`describe(path)` reads what an FMU offers (variables, units, capabilities, GUID, SHA-256); `Instance`
runs one instance of it through fmpy's FMU2Slave / FMU3Slave. The FMU file is read once (orchestrator.archive):
its SHA-256, its model description and the binaries every instance loads all come from those same bytes,
extracted into the private, verified per-user cache. Hot-path calls go straight to the ctypes functions
with value-reference arrays prepared once (`Port`), and every status is checked: anything worse than a
warning raises `FmuError` with the messages the FMU logged.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import stat
import threading
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
from fmpy import fmi2, fmi3

from . import archive

REAL_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = ("Integer", "Int32", "Int64", "Int16", "Int8", "UInt32", "UInt64", "UInt16", "UInt8", "Enumeration")
BOOLEAN_TYPES = ("Boolean",)
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class FmuError(RuntimeError):
    """An FMU refused a call or failed; carries the component, the call and what the FMU logged."""

    def __init__(self, component: str, call: str, status: int | None, messages: Sequence[str] = ()):
        self.component, self.call, self.status, self.messages = component, call, status, list(messages)
        what = f"returned {STATUS_NAMES.get(status, status)}" if status is not None else "failed"
        detail = "; ".join(self.messages[-3:])
        super().__init__(f"{component}: {call} {what}" + (f": {detail}" if detail else ""))


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    kind: str  # "real", "integer" or "boolean"
    causality: str
    variability: str
    unit: str | None
    start: float | int | bool | None
    min: float | None
    max: float | None
    description: str


@dataclass(frozen=True)
class UnitDef:
    """SI base-unit exponents plus factor and offset: value_SI = factor * value + offset."""

    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class FmuInfo:
    path: Path
    sha256: str
    fmi_version: str
    guid: str
    model_name: str
    model_identifier: str
    generation_tool: str
    variables: dict[str, Variable]
    units: dict[str, UnitDef]
    can_get_set_state: bool
    can_serialize_state: bool
    can_vary_step: bool
    default_step: float | None
    model_description: object = field(repr=False)

    def outputs(self) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == "output"]


def _kind(type_name: str) -> str | None:
    if type_name in REAL_TYPES:
        return "real"
    if type_name in INTEGER_TYPES:
        return "integer"
    if type_name in BOOLEAN_TYPES:
        return "boolean"
    return None


def _number(text: object) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def _start(kind: str, raw: object) -> float | int | bool | None:
    if raw is None:
        return None
    if kind == "boolean":
        return raw in (True, "true", "1", 1)
    value = _number(raw)
    if value is None:
        return None
    return int(value) if kind == "integer" else value


def file_sha256(path: Path) -> str:
    """SHA-256 of a regular file (FIFOs and devices are refused, the size is capped)."""
    return hashlib.sha256(archive.read_file(path, what="FMU")[0]).hexdigest()


_describe_cache: dict[tuple, FmuInfo] = {}
_extract_cache: dict[str, str] = {}  # sha256 -> the verified extraction of those bytes
_cache_lock = threading.Lock()


def _version(path: Path, st: os.stat_result) -> tuple:
    # inode and ctime too: a file replaced by rename, or rewritten with its mtime put back, is a new version
    return (str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def describe(path: str | Path) -> FmuInfo:
    """What an FMU offers: variables, units, capabilities, identity. Cached per file version.

    `sha256` is the hash of the bytes that were read, and the model description and the binaries instances
    load come from the extraction of those same bytes, so a pin checked against it holds for what runs."""
    path = Path(path).resolve()
    if not path.exists():
        raise FileNotFoundError(f"FMU not found: {path}")
    with _cache_lock:
        info = _describe_cache.get(_version(path, path.stat()))
        if info is not None:
            return info
    unpacked = archive.unpack(path, what="FMU")  # ArchiveError is a ValueError naming the FMU
    if "modelDescription.xml" not in unpacked.members:
        raise ValueError(f"{path} is not a readable FMU: it has no modelDescription.xml")
    try:
        md = fmpy.read_model_description(str(unpacked.folder), validate=False)
    except Exception as exc:  # fmpy raises several types for broken XML
        raise ValueError(f"{path} is not a readable FMU: {exc}") from exc
    cs = md.coSimulation
    if cs is None:
        raise ValueError(f"{path} does not support co-simulation (FMI {md.fmiVersion}); "
                         "seaair needs a co-simulation FMU")
    units = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        if b is None:
            units[u.name] = UnitDef((0,) * 8)
        else:
            units[u.name] = UnitDef((b.kg, b.m, b.s, b.A, b.K, b.mol, b.cd, b.rad), b.factor, b.offset)
    variables = {}
    for v in md.modelVariables:
        kind = _kind(v.type)
        if kind is None or v.shape:  # strings, binaries, clocks and arrays are not exchanged
            continue
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables[v.name] = Variable(
            name=v.name,
            vr=v.valueReference,
            kind=kind,
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            unit=unit,
            start=_start(kind, v.start),
            min=_number(v.min),
            max=_number(v.max),
            description=v.description or "",
        )
    info = FmuInfo(
        path=path,
        sha256=unpacked.sha256,
        fmi_version=md.fmiVersion,
        guid=md.guid if md.fmiVersion.startswith("2") else md.instantiationToken,
        model_name=md.modelName,
        model_identifier=cs.modelIdentifier,
        generation_tool=md.generationTool or "",
        variables=variables,
        units=units,
        can_get_set_state=bool(cs.canGetAndSetFMUstate),
        can_serialize_state=bool(cs.canSerializeFMUstate),
        can_vary_step=bool(cs.canHandleVariableCommunicationStepSize),
        default_step=_number(md.defaultExperiment.stepSize) if md.defaultExperiment else None,  # fmpy gives text
        model_description=md,
    )
    with _cache_lock:
        _describe_cache[_version(path, unpacked.stat)] = info  # the version that was read, not the one stat()ed
        _extract_cache[info.sha256] = str(unpacked.folder)
    return info


def extract_once(info: FmuInfo) -> str:
    """Folder holding the verified extraction of the bytes `info` was described from, with a binary for
    this platform; a ValueError names the FMU and what is missing."""
    with _cache_lock:
        folder = _extract_cache.get(info.sha256)
    if folder is None or not os.path.isdir(folder):
        # An FmuInfo made elsewhere, or a cache entry removed since: extract again, only the same content.
        unpacked = archive.unpack(info.path, what="FMU")
        if unpacked.sha256 != info.sha256:
            raise ValueError(f"{info.path} changed since it was described (sha256 {info.sha256}, now "
                             f"{unpacked.sha256}); describe it again")
        folder = str(unpacked.folder)
        with _cache_lock:
            _extract_cache[info.sha256] = folder
    _check_binary(info, Path(folder))
    return folder


def _check_binary(info: FmuInfo, folder: Path) -> None:
    """fmpy looks for binaries/<platform>/<modelIdentifier><ext>; say plainly when it is not there."""
    platform = fmpy.platform if info.fmi_version.startswith("2") else fmpy.platform_tuple
    rel = f"binaries/{platform}/{info.model_identifier}{fmpy.sharedLibraryExtension}"
    try:
        regular = stat.S_ISREG(os.lstat(folder / rel).st_mode)
        problem = None if regular else "is not a regular file"
    except (FileNotFoundError, NotADirectoryError):
        problem = "is missing"
    if problem is not None:
        binaries = folder / "binaries"
        present = sorted(p.name for p in binaries.iterdir() if p.is_dir()) if binaries.is_dir() else []
        raise ValueError(f"{info.path}: {rel} {problem}: the FMU has no binary for this platform ({platform}); "
                         f"platforms present: {', '.join(present) or 'none'}")


def unit_conversion(src: FmuInfo, src_unit: str | None, dst: FmuInfo, dst_unit: str | None) -> tuple[float, float]:
    """(factor, offset) taking a value in src_unit to dst_unit; identity when either is unknown."""
    if not src_unit or not dst_unit or src_unit == dst_unit:
        return 1.0, 0.0
    a, b = src.units.get(src_unit), dst.units.get(dst_unit)
    if a is None or b is None:
        return 1.0, 0.0
    if a.exponents != b.exponents:
        raise ValueError(f"units {src_unit!r} and {dst_unit!r} measure different quantities")
    # SI = fa*x + oa = fb*y + ob  =>  y = (fa/fb) x + (oa - ob)/fb
    return a.factor / b.factor, (a.offset - b.offset) / b.factor


# ---- logging --------------------------------------------------------------------------------------------

_messages: dict[bytes, deque[str]] = {}


def _log(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    q = _messages.get(instance)
    if q is not None:
        q.append(f"[{STATUS_NAMES.get(status, status)}] {text}")


_fmi2_logger = fmi2.fmi2CallbackLoggerTYPE(_log)


# ---- ports: prepared value-reference arrays -------------------------------------------------------------

_CTYPES = {
    ("2", "real"): ctypes.c_double,
    ("2", "integer"): ctypes.c_int,
    ("2", "boolean"): ctypes.c_int,
    ("3", "real"): ctypes.c_double,
    ("3", "integer"): ctypes.c_int32,
    ("3", "boolean"): ctypes.c_bool,
}


class Port:
    """Values of a fixed list of variables of one kind, read or written in one FMI call.

    `values` is a numpy view of the ctypes buffer that the FMU reads from and writes into, so no copy is
    made on either side."""

    def __init__(self, instance: Instance, variables: Sequence[Variable]):
        kinds = {v.kind for v in variables}
        if len(kinds) > 1:
            raise ValueError("a Port holds variables of one kind")
        self.instance = instance
        self.kind = kinds.pop() if kinds else "real"
        self.names = [v.name for v in variables]
        n = len(variables)
        self._vrs = (ctypes.c_uint32 * max(n, 1))(*[v.vr for v in variables])
        ctype = _CTYPES[(instance.version, self.kind)]
        self._buf = (ctype * max(n, 1))()
        self.values = np.ctypeslib.as_array(self._buf)[:n] if ctype is not ctypes.c_bool else None
        self.n = n
        self._get, self._set = instance._accessors(self.kind)

    def read(self) -> np.ndarray:
        if self.n:
            self._get(self._vrs, self.n, self._buf)
        return self.values if self.values is not None else np.array(self._buf[: self.n], dtype=bool)

    def write(self, values: Iterable[float] | None = None) -> None:
        if values is not None:
            if self.values is not None:
                self.values[:] = values
            else:
                for i, v in enumerate(values):
                    self._buf[i] = bool(v)
        if self.n:
            self._set(self._vrs, self.n, self._buf)


# ---- instances ------------------------------------------------------------------------------------------

_instance_counter = 0


class Instance:
    """One running instance of an FMU (FMI 2.0 or 3.0 co-simulation)."""

    def __init__(self, info: FmuInfo, name: str, *, logging: bool = False):
        global _instance_counter
        _instance_counter += 1
        self.info, self.name = info, name
        self.version = info.fmi_version[0]
        if self.version not in ("2", "3"):
            raise ValueError(f"{info.path}: FMI {info.fmi_version} is not supported (use FMI 2.0 or 3.0)")
        try:
            folder = extract_once(info)
        except ValueError as exc:  # no binary for this platform, or the file changed: a failed load of this one
            raise FmuError(name, "load", None, [str(exc)]) from None
        self._key = f"{name}#{_instance_counter}".encode()
        self.log: deque[str] = deque(maxlen=50)
        _messages[self._key] = self.log
        cls = fmi2.FMU2Slave if self.version == "2" else fmi3.FMU3Slave
        self.slave = cls(
            guid=info.guid,
            unzipDirectory=folder,
            modelIdentifier=info.model_identifier,
            instanceName=self._key.decode(),
        )
        self._f = self.slave._functions  # raw ctypes functions, for calls on the hot path
        self.logging = logging
        self._dostep = self._f["fmi2DoStep" if self.version == "2" else "fmi3DoStep"]
        self._flags = [ctypes.c_bool() for _ in range(3)] + [ctypes.c_double()]
        self._flag_refs = [ctypes.byref(f) for f in self._flags]
        self.instantiated = False

    # -- calls with status checks --

    def check(self, status: int, call: str) -> None:
        if status > 1:
            raise FmuError(self.name, call, status, list(self.log))

    def _call(self, call: str, fn, *args) -> None:
        try:
            fn(*args)
        except fmpy.fmi1.FMICallException as exc:
            raise FmuError(self.name, call, exc.status, list(self.log)) from None
        except FmuError:
            raise
        except Exception as exc:
            raise FmuError(self.name, call, None, [*self.log, str(exc)]) from exc

    def _accessors(self, kind: str):
        names = {
            ("2", "real"): ("fmi2GetReal", "fmi2SetReal"),
            ("2", "integer"): ("fmi2GetInteger", "fmi2SetInteger"),
            ("2", "boolean"): ("fmi2GetBoolean", "fmi2SetBoolean"),
            ("3", "real"): ("fmi3GetFloat64", "fmi3SetFloat64"),
            ("3", "integer"): ("fmi3GetInt32", "fmi3SetInt32"),
            ("3", "boolean"): ("fmi3GetBoolean", "fmi3SetBoolean"),
        }[(self.version, kind)]
        get_f, set_f = self._f[names[0]], self._f[names[1]]
        comp = self

        if self.version == "2":
            def get(vrs, n, buf):
                s = get_f(comp.slave.component, vrs, n, buf)
                if s > 1:
                    comp.check(s, names[0])

            def put(vrs, n, buf):
                s = set_f(comp.slave.component, vrs, n, buf)
                if s > 1:
                    comp.check(s, names[1])
        else:
            def get(vrs, n, buf):
                s = get_f(comp.slave.component, vrs, n, buf, n)
                if s > 1:
                    comp.check(s, names[0])

            def put(vrs, n, buf):
                s = set_f(comp.slave.component, vrs, n, buf, n)
                if s > 1:
                    comp.check(s, names[1])
        return get, put

    # -- lifecycle --

    def instantiate(self) -> None:
        if self.version == "2":
            callbacks = fmi2.fmi2CallbackFunctions()
            callbacks.logger = _fmi2_logger
            callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(callbacks))  # formats the FMU's printf-style messages
            except Exception:  # pragma: no cover - the proxy ships with fmpy's binaries
                pass
            self._callbacks = callbacks
            self._call("fmi2Instantiate", self.slave.instantiate, False, callbacks, self.logging)
        else:
            log = self.log

            def log_message(env, status, category, message):
                text = message.decode("utf-8", "replace") if message else ""
                log.append(f"[{STATUS_NAMES.get(status, status)}] {text}")

            self._call("fmi3InstantiateCoSimulation", self.slave.instantiate, False, self.logging, False, False,
                       log_message)
        self.instantiated = True

    def enter_initialization(self, start_time: float, stop_time: float | None = None) -> None:
        if self.version == "2":
            self._call("fmi2SetupExperiment", self.slave.setupExperiment, None, start_time, stop_time)
            self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)
        else:
            self._call("fmi3EnterInitializationMode", self.slave.enterInitializationMode, None, start_time, stop_time)

    def exit_initialization(self) -> None:
        name = "fmi2ExitInitializationMode" if self.version == "2" else "fmi3ExitInitializationMode"
        self._call(name, self.slave.exitInitializationMode)

    def do_step(self, t: float, h: float) -> None:
        if self.version == "2":
            s = self._dostep(self.slave.component, t, h, 1)
        else:
            s = self._dostep(self.slave.component, t, h, True, *self._flag_refs)
            if s <= 1 and self._flags[1].value:
                raise FmuError(self.name, "fmi3DoStep", s, [*self.log, "the FMU asked to terminate the simulation"])
        if s > 1:
            self.check(s, f"{'fmi2' if self.version == '2' else 'fmi3'}DoStep at t = {t:g}")

    def reset(self) -> None:
        self._call("reset", self.slave.reset)

    def terminate(self) -> None:
        self._call("terminate", self.slave.terminate)

    def free(self) -> None:
        if self.instantiated:
            self.instantiated = False
            try:
                self.slave.fmi2FreeInstance(self.slave.component) if self.version == "2" else \
                    self.slave.fmi3FreeInstance(self.slave.component)
            finally:
                _messages.pop(self._key, None)

    # -- FMU state --

    def get_state(self) -> object:
        return self._state_call("getFMUstate", "getFMUState")

    def set_state(self, state: object) -> None:
        self._state_call("setFMUstate", "setFMUState", state)

    def free_state(self, state: object) -> None:
        self._state_call("freeFMUstate", "freeFMUState", state)

    def _state_call(self, name2: str, name3: str, *args):
        fn = getattr(self.slave, name2 if self.version == "2" else name3)
        try:
            return fn(*args)
        except fmpy.fmi1.FMICallException as exc:
            raise FmuError(self.name, name2, exc.status, list(self.log)) from None

    # -- slow-path access by name (setup, parameters, tests) --

    def variable(self, name: str) -> Variable:
        try:
            return self.info.variables[name]
        except KeyError:
            raise KeyError(f"{self.name} ({self.info.path.name}) has no variable {name!r}") from None

    def port(self, names: Sequence[str]) -> Port:
        return Port(self, [self.variable(n) for n in names])

    def set_values(self, values: dict[str, float | int | bool]) -> None:
        by_kind: dict[str, list[tuple[Variable, object]]] = {}
        for name, value in values.items():
            var = self.variable(name)
            by_kind.setdefault(var.kind, []).append((var, value))
        for kind, items in by_kind.items():
            port = Port(self, [v for v, _ in items])
            port.write([_coerce(kind, v.name, x) for v, x in items])

    def get_values(self, names: Sequence[str]) -> dict[str, float | int | bool]:
        out: dict[str, float | int | bool] = {}
        by_kind: dict[str, list[Variable]] = {}
        for n in names:
            var = self.variable(n)
            by_kind.setdefault(var.kind, []).append(var)
        for kind, vars_ in by_kind.items():
            vals = Port(self, vars_).read()
            for v, x in zip(vars_, vals):
                out[v.name] = float(x) if kind == "real" else int(x) if kind == "integer" else bool(x)
        return out


def _coerce(kind: str, name: str, value: object) -> float | int | bool:
    if kind == "real":
        return float(value)
    if kind == "integer":
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{name} is an Integer; got {value}")
        return int(value)
    if isinstance(value, str):
        if value.lower() in ("true", "1"):
            return True
        if value.lower() in ("false", "0"):
            return False
        raise ValueError(f"{name} is a Boolean; got {value!r}")
    return bool(value)

