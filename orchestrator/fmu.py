"""One FMU behind a small typed interface, for FMI 2.0 and FMI 3.0 co-simulation FMUs from any tool.

`describe(path)` reads what an FMU offers (variables, units, capabilities, GUID, SHA-256); `Instance`
runs one instance of it through fmpy's FMU2Slave / FMU3Slave. The FMU file is read once (orchestrator.archive):
its SHA-256, its model description and the binaries every instance loads all come from those same bytes,
extracted into the private, verified per-user cache. Hot-path calls go straight to the ctypes functions
with value-reference arrays prepared once (`Port`), and every status is checked: anything worse than a
warning raises `FmuError` with the messages the FMU logged, except an FMU's request to stop (fmi2Discard,
fmi3Discard or fmi3's terminateSimulation from doStep), which `Instance.do_step` answers with True.

Types: every variable keeps its FMI type (`Variable.type_name`: Float32, Int8, ..., UInt64, Enumeration,
String, Binary; FMI 2.0 Real, Integer, Boolean, Enumeration, String) and is read and written with that
type's own call and C type (`FMI_TYPES`), so an Int8 is never read with the Float64 call and a UInt64
never passes through a float64. `kind` is the coarse family (real, integer, boolean, string, binary) that
role contracts and connections reason about. FMI 3.0 arrays (`<Dimension>`) have a `shape`; their values
travel flattened in row-major order, as FMI 3.0 specifies. A dimension given by a structural parameter
takes the parameter's start value: seaair has no configuration mode, so structural parameters cannot
be set (refused by name).
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import stat
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
from fmpy import fmi2, fmi3

from . import archive, units

REAL_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = ("Integer", "Int32", "Int64", "Int16", "Int8", "UInt32", "UInt64", "UInt16", "UInt8", "Enumeration")
BOOLEAN_TYPES = ("Boolean",)
STRING_TYPES = ("String",)
BINARY_TYPES = ("Binary",)
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class FmuError(RuntimeError):
    """An FMU refused a call or failed; carries the component, the call and what the FMU logged."""

    def __init__(self, component: str, call: str, status: int | None, messages: Sequence[str] = ()):
        self.component, self.call, self.status, self.messages = component, call, status, list(messages)
        what = f"returned {STATUS_NAMES.get(status, status)}" if status is not None else "failed"
        detail = "; ".join(self.messages[-3:])
        super().__init__(f"{component}: {call} {what}" + (f": {detail}" if detail else ""))


@dataclass(frozen=True)
class FmiType:
    """How values of one FMI type are exchanged: its family, the C type of a value and the type in the
    names of its get/set calls (FMI 3.0 reads an Enumeration with fmi3GetInt64, FMI 2.0 with
    fmi2GetInteger)."""

    name: str
    kind: str  # "real", "integer", "boolean", "string" or "binary"
    ctype: type
    access: str

    @property
    def range(self) -> tuple[int, int] | None:
        """(min, max) an integer type holds; None for the other kinds."""
        if self.kind != "integer":
            return None
        info = np.iinfo(np.dtype(self.ctype))
        return int(info.min), int(info.max)


def _types(version: str, rows: Sequence[tuple[str, str, type, str]]) -> dict[tuple[str, str], FmiType]:
    return {(version, name): FmiType(name, kind, ctype, access) for name, kind, ctype, access in rows}


FMI_TYPES: dict[tuple[str, str], FmiType] = {
    **_types("2", [
        ("Real", "real", ctypes.c_double, "Real"),
        ("Integer", "integer", ctypes.c_int, "Integer"),
        ("Enumeration", "integer", ctypes.c_int, "Integer"),
        ("Boolean", "boolean", ctypes.c_int, "Boolean"),  # fmi2Boolean is an int
        ("String", "string", ctypes.c_char_p, "String"),
    ]),
    **_types("3", [
        ("Float64", "real", ctypes.c_double, "Float64"),
        ("Float32", "real", ctypes.c_float, "Float32"),
        ("Int8", "integer", ctypes.c_int8, "Int8"),
        ("UInt8", "integer", ctypes.c_uint8, "UInt8"),
        ("Int16", "integer", ctypes.c_int16, "Int16"),
        ("UInt16", "integer", ctypes.c_uint16, "UInt16"),
        ("Int32", "integer", ctypes.c_int32, "Int32"),
        ("UInt32", "integer", ctypes.c_uint32, "UInt32"),
        ("Int64", "integer", ctypes.c_int64, "Int64"),
        ("UInt64", "integer", ctypes.c_uint64, "UInt64"),
        ("Enumeration", "integer", ctypes.c_int64, "Int64"),
        ("Boolean", "boolean", ctypes.c_bool, "Boolean"),
        ("String", "string", ctypes.c_char_p, "String"),
        ("Binary", "binary", ctypes.POINTER(ctypes.c_uint8), "Binary"),
    ]),
}


# (min, max) of each integer call type (Int8, ..., UInt64, FMI 2.0 Integer): what a set must fit in
_INT_RANGES: dict[str, tuple[int, int]] = {t.access: t.range for t in FMI_TYPES.values() if t.range is not None}


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    kind: str  # "real", "integer", "boolean", "string" or "binary"
    causality: str
    variability: str
    unit: str | None
    start: object  # a number, bool, str or bytes; a flat row-major tuple for an array; None when not given
    min: float | int | None
    max: float | int | None
    description: str
    type_name: str = "Float64"  # the FMI type as declared: Float32, UInt64, Real, Enumeration, ...
    shape: tuple[int, ...] = ()  # () for a scalar; FMI 3.0 array dimensions, outermost first
    access: str = "Float64"  # the type in its get/set calls: variables with the same access share a call

    @property
    def size(self) -> int:
        """Number of values: 1 for a scalar, the product of the dimensions for an array."""
        return math.prod(self.shape)

    @property
    def scalar_number(self) -> bool:
        """A scalar of a numeric or boolean type: what one float64 can carry (an Int64 beyond 2**53 rounded)."""
        return not self.shape and self.kind in ("real", "integer", "boolean")

    @property
    def int_range(self) -> tuple[int, int] | None:
        """(min, max) of an integer variable's C type (Int8: -128..127, UInt64: 0..2**64-1); None otherwise."""
        return _INT_RANGES.get(self.access) if self.kind == "integer" else None

    def type_label(self) -> str:
        """The FMI type with the shape, for messages: "Float64", "Float64[2,3]"."""
        return self.type_name + (f"[{','.join(map(str, self.shape))}]" if self.shape else "")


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


def _number(text: object) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def _bound(kind: str, text: object) -> float | int | None:
    """A min or max: exact for integers (a UInt64 max does not survive float64)."""
    if kind == "integer":
        try:
            return int(str(text))
        except (TypeError, ValueError):
            pass
    return _number(text)


def _scalar_start(kind: str, raw: str) -> object:
    if kind == "boolean":
        return raw in ("true", "1")
    if kind == "string":
        return raw
    if kind == "binary":
        return bytes.fromhex(raw)
    if kind == "integer":
        try:
            return int(raw)  # exact: int(float(raw)) would round a UInt64
        except ValueError:
            value = _number(raw)
            return int(value) if value is not None and value.is_integer() else None
    return _number(raw)


def _start(kind: str, raw: object, shape: tuple[int, ...] = ()) -> object:
    if raw is None:
        return None
    if isinstance(raw, bool):
        return raw if kind == "boolean" else None
    if not shape:
        return _scalar_start(kind, str(raw))
    if kind in ("string", "binary"):
        return None  # fmpy keeps one <Start> of an array of strings; not worth guessing the rest
    # FMI 3.0 array start values: space-separated, row-major; a single value fills the array
    parts = [_scalar_start(kind, p) for p in str(raw).split()]
    size = math.prod(shape)
    if len(parts) == 1:
        parts *= size
    return tuple(parts) if len(parts) == size else None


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
    version = md.fmiVersion[0]
    variables = {}
    for v in md.modelVariables:
        fmi_type = FMI_TYPES.get((version, v.type))
        if fmi_type is None:  # clocks (no event mode here), and types of an FMI version not supported
            continue
        kind = fmi_type.kind
        shape = tuple(int(d) for d in (v.shape or ()))  # a structural-parameter dimension: its start value
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables[v.name] = Variable(
            name=v.name,
            vr=v.valueReference,
            kind=kind,
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            unit=unit,
            start=_start(kind, v.start, shape),
            min=_bound(kind, v.min),
            max=_bound(kind, v.max),
            description=v.description or "",
            type_name=v.type,
            shape=shape,
            access=fmi_type.access,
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
    """(factor, offset) taking a value in src_unit to dst_unit; identity when either is unknown. The logic
    lives in orchestrator.units, with every other conversion between an FMU and a role."""
    return units.unit_conversion(src, src_unit, dst, dst_unit)


# ---- logging --------------------------------------------------------------------------------------------

_messages: dict[bytes, deque[str]] = {}


def _log(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    q = _messages.get(instance)
    if q is not None:
        q.append(f"[{STATUS_NAMES.get(status, status)}] {text}")


_fmi2_logger = fmi2.fmi2CallbackLoggerTYPE(_log)


# ---- ports: prepared value-reference arrays -------------------------------------------------------------

class Port:
    """Values of a fixed list of variables of one FMI type, read or written in one FMI call.

    For numbers and booleans `values` is a numpy view (of the FMU's own C type: float32, int8, uint64, ...)
    of the ctypes buffer that the FMU reads from and writes into, so no copy is made on either side; array
    variables take `size` consecutive elements, row-major. String and Binary ports have no `values`:
    `read` gives a list of str / bytes and `write` takes one."""

    def __init__(self, instance: Instance, variables: Sequence[Variable]):
        if len({v.access for v in variables}) > 1:
            raise ValueError("a Port holds variables of one FMI type, read with one call")
        self.instance = instance
        self.variables = list(variables)
        default = "Float64" if instance.version == "3" else "Real"
        self.type: FmiType = FMI_TYPES[(instance.version, variables[0].type_name if variables else default)]
        self.kind = self.type.kind
        self.names = [v.name for v in variables]
        self.n = len(variables)
        self.count = sum(v.size for v in variables)  # values: an array counts its elements
        # first element of each variable in the buffer (and the end): arrays take `size` elements each
        self.offsets: list[int] = np.cumsum([0] + [v.size for v in variables]).tolist()
        self._arrays = any(v.shape for v in variables)
        self._vrs = (ctypes.c_uint32 * max(self.n, 1))(*[v.vr for v in variables])
        size = max(self.count, 1)
        self._buf = (self.type.ctype * size)()
        self._keep: list[object] = []  # what String / Binary pointers in _buf point into, alive until the next write
        self.values: np.ndarray | None = None
        if self.kind in ("string", "binary"):
            self._sizes = (ctypes.c_size_t * size)()
            # instance attributes shadow the numeric read/write, which stay branch-free on the hot path
            if self.kind == "string":
                self.read, self.write = self._read_string, self._write_string  # type: ignore[method-assign]
            else:
                self.read, self.write = self._read_binary, self._write_binary  # type: ignore[method-assign]
        else:
            self.values = np.ctypeslib.as_array(self._buf)[: self.count]
        self._get, self._set = instance._accessors(self.type)

    def read(self) -> np.ndarray | list:
        if self.n:
            self._get(self._vrs, self.n, self._buf, self.count)
        return self.values

    def write(self, values: Iterable | None = None) -> None:
        if values is not None:
            self.values[:] = values
        if self.n:
            self._set(self._vrs, self.n, self._buf, self.count)

    def _read_string(self) -> list[str]:
        if self.n:
            self._get(self._vrs, self.n, self._buf, self.count)
        # decoded at once: the FMU's pointers are valid only until its next call
        return [b.decode("utf-8", "replace") if b is not None else "" for b in self._buf[: self.count]]

    def _write_string(self, values: Iterable[str] | None = None) -> None:
        if values is not None:
            self._keep = [str(v).encode("utf-8") for v in values]
            for i, b in enumerate(self._keep):
                self._buf[i] = b
        if self.n:
            self._set(self._vrs, self.n, self._buf, self.count)

    def _read_binary(self) -> list[bytes]:
        if self.n:
            self._get(self._vrs, self.n, self._sizes, self._buf, self.count)
        return [ctypes.string_at(p, n) if n else b"" for p, n in zip(self._buf[: self.count], self._sizes)]

    def _write_binary(self, values: Iterable[bytes] | None = None) -> None:
        if values is not None:
            data = [bytes(v) for v in values]
            # a 1-byte buffer for empty values too, so that no pointer is NULL
            self._keep = [(ctypes.c_uint8 * max(len(d), 1)).from_buffer_copy(d or b"\0") for d in data]
            for i, (d, b) in enumerate(zip(data, self._keep)):
                self._buf[i] = ctypes.cast(b, self.type.ctype)
                self._sizes[i] = len(d)
        if self.n:
            self._set(self._vrs, self.n, self._sizes, self._buf, self.count)

    def python_values(self) -> list:
        """Read, and one exact Python value per variable: float, int (Int64 and UInt64 exact), bool, str,
        bytes, or for an array a flat row-major list of them."""
        raw = self.read()
        flat = raw.tolist() if isinstance(raw, np.ndarray) else raw
        if self.kind == "boolean" and self.instance.version == "2":
            flat = [bool(x) for x in flat]  # fmi2Boolean is an int
        if not self._arrays:
            return flat[: self.n]
        b, shapes = self.offsets, [v.shape for v in self.variables]
        return [flat[b[i]] if not shapes[i] else flat[b[i]:b[i + 1]] for i in range(self.n)]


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
        self.stop_reason: str | None = None  # why the FMU asked to end the simulation, once it has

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

    def _accessors(self, fmi_type: FmiType) -> tuple[Callable[..., None], Callable[..., None]]:
        """(get, set) of one FMI type, raw ctypes calls with the status checked: get(vrs, nvr, buf, nValues),
        and for Binary get(vrs, nvr, sizes, buf, nValues). FMI 2.0 has no nValues (no arrays)."""
        v = self.version
        names = (f"fmi{v}Get{fmi_type.access}", f"fmi{v}Set{fmi_type.access}")
        get_f, set_f = self._f[names[0]], self._f[names[1]]
        comp = self

        if v == "2":
            def get(vrs, n, buf, _count):
                s = get_f(comp.slave.component, vrs, n, buf)
                if s > 1:
                    comp.check(s, names[0])

            def put(vrs, n, buf, _count):
                s = set_f(comp.slave.component, vrs, n, buf)
                if s > 1:
                    comp.check(s, names[1])
        elif fmi_type.kind == "binary":
            def get(vrs, n, sizes, buf, count):
                s = get_f(comp.slave.component, vrs, n, sizes, buf, count)
                if s > 1:
                    comp.check(s, names[0])

            def put(vrs, n, sizes, buf, count):
                s = set_f(comp.slave.component, vrs, n, sizes, buf, count)
                if s > 1:
                    comp.check(s, names[1])
        else:
            def get(vrs, n, buf, count):
                s = get_f(comp.slave.component, vrs, n, buf, count)
                if s > 1:
                    comp.check(s, names[0])

            def put(vrs, n, buf, count):
                s = set_f(comp.slave.component, vrs, n, buf, count)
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

    def do_step(self, t: float, h: float) -> bool:
        """Step from t to t + h. True when the FMU asks to end the simulation: fmi2Discard or fmi3Discard
        from doStep, or fmi3's terminateSimulation flag. That is a request, not a failure (fmpy, too, ends
        such a run cleanly), so it is not an FmuError; `stop_reason` says what the FMU did. The FMU must
        not be stepped again (the master refuses to) until it is reset."""
        if self.version == "2":
            s = self._dostep(self.slave.component, t, h, 1)
        else:
            s = self._dostep(self.slave.component, t, h, True, *self._flag_refs)
            if s <= 1 and self._flags[1].value:
                return self._asked_to_stop(t, "fmi3DoStep set terminateSimulation", self._flags[3].value)
        if s > 1:
            if s == 2:  # Discard: the step was computed only in part; this master does not retry smaller steps
                return self._discarded(t)
            self.check(s, f"{'fmi2' if self.version == '2' else 'fmi3'}DoStep at t = {t:g}")
        return False

    def _discarded(self, t: float) -> bool:
        if self.version == "3":
            also = " and set terminateSimulation" if self._flags[1].value else ""
            return self._asked_to_stop(t, f"fmi3DoStep returned fmi3Discard{also}", self._flags[3].value)
        # FMI 2.0: the status functions say whether the FMU wants to stop and how far it got; an FMU that
        # does not implement them still ends the run (a discarded step cannot be taken back here)
        terminated, last = ctypes.c_int(0), ctypes.c_double(math.nan)
        try:
            ok_t = self._f["fmi2GetBooleanStatus"](self.slave.component, fmi2.fmi2Terminated,
                                                   ctypes.byref(terminated)) <= 1
            ok_l = self._f["fmi2GetRealStatus"](self.slave.component, fmi2.fmi2LastSuccessfulTime,
                                                ctypes.byref(last)) <= 1
        except Exception:  # pragma: no cover - fmpy loads every FMI 2.0 function
            ok_t = ok_l = False
        said = f"fmi2Terminated {'true' if terminated.value else 'false'}" if ok_t else "no fmi2Terminated status"
        return self._asked_to_stop(t, f"fmi2DoStep returned fmi2Discard ({said})", last.value if ok_l else None)

    def _asked_to_stop(self, t: float, what: str, last_successful: float | None) -> bool:
        known = last_successful is not None and math.isfinite(last_successful)
        self.stop_reason = f"{what} in the step from t = {t:g}" + (f" at t = {last_successful:g}" if known else "")
        return True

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

    def set_values(self, values: Mapping[str, object]) -> None:
        """Set variables by name, one call per FMI type. Every value is checked against its variable's type
        (an Int8 takes -128..127, a UInt64 0..2**64-1 exactly, a String a str, a Binary bytes) and an array
        takes its size of values, flat row-major or nested by its shape; a ValueError names the variable."""
        by_access: dict[str, list[tuple[Variable, list]]] = {}
        for name, value in values.items():
            var = self.variable(name)
            if var.causality == "structuralParameter":
                # changing one needs configuration mode, and would change the shapes described
                raise ValueError(f"{self.name}: {name} is a structural parameter; seaair runs FMUs with their "
                                 f"structural parameters at their start values ({var.start!r}) and cannot "
                                 f"set them")
            by_access.setdefault(var.access, []).append((var, _coerce(var, value)))
        for items in by_access.values():
            Port(self, [v for v, _ in items]).write([x for _, xs in items for x in xs])

    def get_values(self, names: Sequence[str]) -> dict[str, object]:
        """Variables by name as exact Python values (see `Port.python_values`), one call per FMI type."""
        by_access: dict[str, list[Variable]] = {}
        for n in names:
            var = self.variable(n)
            by_access.setdefault(var.access, []).append(var)
        out: dict[str, object] = {}
        for vars_ in by_access.values():
            for v, x in zip(vars_, Port(self, vars_).python_values()):
                out[v.name] = x
        return out


def _coerce(var: Variable, value: object) -> list:
    """The values to write for one variable, flat: one for a scalar, `size` for an array."""
    if not var.shape:
        return [_coerce_scalar(var, value)]
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise ValueError(f"{var.name} is a {var.type_label()} array; got {value!r}")
    items = np.asarray(list(value) if not isinstance(value, np.ndarray) else value, dtype=object)
    if items.shape != var.shape and (items.ndim != 1 or items.size != var.size):
        raise ValueError(f"{var.name} is a {var.type_label()} array ({var.size} values); got shape {items.shape}")
    return [_coerce_scalar(var, x) for x in items.reshape(-1).tolist()]


def _coerce_scalar(var: Variable, value: object) -> object:
    name, kind, type_name = var.name, var.kind, var.type_name
    if isinstance(value, np.generic):
        value = value.item()
    if kind == "real":
        if isinstance(value, (str, bytes)):
            raise ValueError(f"{name} is {type_name}, a number; got {value!r}")
        return float(value)
    if kind == "integer":
        if isinstance(value, float):
            if not value.is_integer():
                raise ValueError(f"{name} is {type_name}, an integer type; got {value}")
            value = int(value)
        if isinstance(value, (str, bytes)) or not isinstance(value, int):
            raise ValueError(f"{name} is {type_name}, an integer type; got {value!r}")
        lo, hi = _INT_RANGES[var.access]
        if not lo <= value <= hi:
            raise ValueError(f"{name} is {type_name} ({lo}..{hi}); {value} does not fit")
        return int(value)
    if kind == "boolean":
        if isinstance(value, str):
            if value.lower() in ("true", "1"):
                return True
            if value.lower() in ("false", "0"):
                return False
            raise ValueError(f"{name} is a Boolean; got {value!r}")
        return bool(value)
    if kind == "string":
        if not isinstance(value, str):
            raise ValueError(f"{name} is a String; got {value!r} ({type(value).__name__})")
        return value
    if not isinstance(value, (bytes, bytearray, memoryview)):
        raise ValueError(f"{name} is a Binary; got {value!r} ({type(value).__name__}); pass bytes")
    return bytes(value)
