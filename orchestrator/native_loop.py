"""The master's stepping loop in C (fmus/loop/seaair_loop.c), for systems it can run exactly as Master.step.

`build(master)` gives a NativeLoop when every component is an FMI 2.0 FMU whose doStep is the plain one (no
Python wrapper on the instance or the class), every connection is real, and the library is built
(libseaair_loop.so, beside the model FMUs: scenarios/systems/resources/, by `make fmus` or in a wheel);
otherwise None, and the master keeps its Python loop. The tables are the master's own prepared ports (their
value-reference arrays and ctypes buffers, the shared float64 source buffer, the target index, factor and
offset arrays), so the C loop makes the same FMI calls in the same order with the same arithmetic: results
are bit for bit the Python path's (tests/test_native_loop.py). Statuses, termination requests, the
finiteness check of outputs and the crash marker are those of Master.step, and a failure raises the same
FmuError / MasterError with the same message.

SEAAIR_NATIVE_LOOP=0 in the environment (or Master(..., native=False)) keeps the Python loop.
"""
from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .fmu import FmuError, Instance
from .outcomes import MasterError, Termination, element_name

if TYPE_CHECKING:  # pragma: no cover
    from .master import Master

LIBRARY_NAME = "libseaair_loop.so"
VERSION = 2
DONE, TERMINATED, FMU_ERROR, NONFINITE, STOPPED = 0, 1, 2, 3, 4
CALLS = {1: "fmi2DoStep", 2: "fmi2GetReal", 3: "fmi2SetReal", 4: "fmi2GetInteger", 5: "fmi2GetBoolean"}
KINDS = {"real": 0, "integer": 1, "boolean": 2}  # what sa_sample reads (FMI 2.0 types)
STOP_DIFFERS, STOP_WITHIN, STOP_BEYOND = 1, 2, 3
_DO_STEP = Instance.do_step  # a test or tool that wraps it (class or instance) gets the Python loop

_p = ctypes.c_void_p


class SaComponent(ctypes.Structure):
    _fields_ = [("component", _p), ("do_step", _p), ("get_real", _p), ("set_real", _p), ("get_integer", _p),
                ("get_boolean", _p), ("decimation", ctypes.c_int64),
                ("src_vrs", _p), ("src_n", ctypes.c_int64), ("src_buf", _p), ("src_offset", ctypes.c_int64),
                ("dst_vrs", _p), ("dst_n", ctypes.c_int64), ("dst_buf", _p), ("dst_idx", _p), ("dst_f", _p),
                ("dst_o", _p), ("feeds", _p), ("n_feeds", ctypes.c_int64)]


class SaSample(ctypes.Structure):
    _fields_ = [("comp", ctypes.c_int32), ("n", ctypes.c_int32), ("vrs", _p), ("col", ctypes.c_int64),
                ("kind", ctypes.c_int32), ("ibuf", _p)]


class SaStop(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int32), ("a", ctypes.c_int32), ("b", ctypes.c_int32), ("c", ctypes.c_int32),
                ("d", ctypes.c_int32), ("value", ctypes.c_double)]


class SaLoop(ctypes.Structure):
    _fields_ = [("version", ctypes.c_int32), ("ncomp", ctypes.c_int32), ("comps", _p),
                ("gauss_seidel", ctypes.c_int32), ("nsamples", ctypes.c_int32),
                ("start_time", ctypes.c_double), ("step_size", ctypes.c_double), ("src_values", _p),
                ("marker", _p), ("samples", _p), ("ncols", ctypes.c_int64), ("tick", ctypes.c_int64),
                ("asked", _p), ("fail_comp", ctypes.c_int32), ("fail_call", ctypes.c_int32),
                ("fail_status", ctypes.c_int32), ("fail_element", ctypes.c_int32), ("fail_time", ctypes.c_double),
                ("steps_done", ctypes.c_int64), ("rows_done", ctypes.c_int64), ("nstops", ctypes.c_int32),
                ("stops", _p)]


_lib: ctypes.CDLL | None | bool = None


def library_path() -> Path:
    """Where CMake puts the library: beside the model FMUs (the checkout's and a wheel's layout alike)."""
    return Path(__file__).resolve().parent.parent / "scenarios" / "systems" / "resources" / LIBRARY_NAME


def library() -> ctypes.CDLL | None:
    """The loaded library, or None when it is not built (or is of another version)."""
    global _lib
    if _lib is None:
        path = Path(os.environ.get("SEAAIR_NATIVE_LOOP_LIBRARY") or library_path())
        try:
            lib = ctypes.CDLL(str(path))
            lib.sa_version.restype = ctypes.c_int
            if lib.sa_version() != VERSION:
                raise OSError("version")
            lib.sa_step.argtypes = [ctypes.POINTER(SaLoop), ctypes.c_int64, _p, ctypes.c_int64, ctypes.c_int64]
            lib.sa_step.restype = ctypes.c_int
            _lib = lib
        except (OSError, AttributeError):
            _lib = False
    return _lib or None


def enabled_by_environment() -> bool:
    return os.environ.get("SEAAIR_NATIVE_LOOP", "1").strip().lower() not in ("0", "false", "no", "off")


def _honoured(master: Master) -> bool:
    """Can the C loop do what Master.step would? FMI 2.0 everywhere, real links only, plain doStep."""
    if Instance.do_step is not _DO_STEP:
        return False
    for comp in master._components.values():
        inst = comp.instance
        if inst is None or inst.version != "2" or "do_step" in vars(inst) or type(inst) is not Instance:
            return False
    if master._exact_dst or master._passthrough:
        return False
    for reads in master._src_reads.values():
        if len(reads) != 1 or reads[0][1] is None:
            return False
    return all(len(d) == 1 for d in master._dst.values())


def build(master: Master) -> NativeLoop | None:
    lib = library()
    if lib is None or not _honoured(master):
        return None
    return NativeLoop(master, lib)


def _addr(buf) -> int:
    return ctypes.addressof(buf)


class NativeLoop:
    """One master's tables for sa_step; rebuilt when the master rebinds its ports (reset with new instances)."""

    def __init__(self, master: Master, lib: ctypes.CDLL):
        self.master = master
        self._sa_step = lib.sa_step
        order = master.order
        comps = [master._components[n] for n in order]
        self._instances = [c.instance for c in comps]
        self._dicts = [vars(inst) for inst in self._instances]  # where a wrapped doStep would show
        self._keep: list[object] = []  # arrays the C side points into
        arr = (SaComponent * len(comps))()
        self._src_ports = []
        for i, comp in enumerate(comps):
            inst = comp.instance
            dll = inst.slave.dll
            c = arr[i]
            c.component = inst.slave.component
            c.do_step = ctypes.cast(dll.fmi2DoStep, _p).value
            c.get_real = ctypes.cast(dll.fmi2GetReal, _p).value
            c.set_real = ctypes.cast(dll.fmi2SetReal, _p).value
            c.get_integer = ctypes.cast(dll.fmi2GetInteger, _p).value
            c.get_boolean = ctypes.cast(dll.fmi2GetBoolean, _p).value
            c.decimation = comp.spec.decimation
            reads = master._src_reads.get(comp.name)
            port = None
            if reads:
                port, sl = reads[0]
                c.src_vrs, c.src_n, c.src_buf, c.src_offset = _addr(port._vrs), port.n, _addr(port._buf), sl.start
            self._src_ports.append(port)
            dsts = master._dst.get(comp.name)
            if dsts:
                dport, idx, f, o = dsts[0]
                idx64 = np.ascontiguousarray(idx, dtype=np.int64)
                f = np.ascontiguousarray(f, dtype=np.float64)
                o = np.ascontiguousarray(o, dtype=np.float64)
                self._keep += [idx64, f, o]
                c.dst_vrs, c.dst_n, c.dst_buf = _addr(dport._vrs), dport.n, _addr(dport._buf)
                c.dst_idx, c.dst_f, c.dst_o = idx64.ctypes.data, f.ctypes.data, o.ctypes.data
            feeds = np.array([order.index(d) for d in master._feeds.get(comp.name, ())], dtype=np.int32)
            self._keep.append(feeds)
            c.feeds, c.n_feeds = feeds.ctypes.data, len(feeds)
        self._comps = arr
        self._asked = np.zeros(len(comps), dtype=np.int8)
        self._src_values = master._src_values  # replaced by _prepare_links only, which drops this loop
        loop = self.loop = SaLoop()
        loop.version, loop.ncomp, loop.comps = VERSION, len(comps), _addr(arr)
        loop.gauss_seidel = int(master.algorithm == "gauss-seidel")
        loop.start_time, loop.step_size = master.start_time, master.step_size
        loop.src_values = self._src_values.ctypes.data
        loop.asked = self._asked.ctypes.data
        self._ref = ctypes.byref(loop)
        self._marker: object | None = None
        self.rows = self.steps = 0
        self.stopped = False

    def usable(self) -> bool:
        """Still what the C loop can honour (cheap: a doStep wrapped since the tables were built is not)."""
        return Instance.do_step is _DO_STEP and not any("do_step" in d for d in self._dicts)

    # -- sampling --

    def sample(self, names: Sequence[str]) -> SampleSet:
        """The outputs that `do_steps(..., samples=...)` reads after each sampled step: one FMI call per
        component and type (Real, Integer, Boolean scalars of FMI 2.0), columns in the order of `names`."""
        return SampleSet(self.master, names)

    # -- stepping --

    def do_steps(self, n: int, out: np.ndarray | None = None, every: int = 1, samples: SampleSet | None = None,
                 stops: Sequence[tuple[int, int, int, int, int, float]] = ()) -> bool:
        """Master.step(n) in C (named for the supervisor's stack dumps: the call that runs fmi2DoStep).
        With `out` (rows x len(samples.names), float64, C order) the sampled outputs after every step that
        ends on a multiple of `every` ticks go into its rows, columns in the order of the names; `rows` says
        how many were filled. `stops` (kind, a, b, c, d, value; columns of `out`) end the call after the first
        sampled row where one holds: then `stopped` is True and `steps` says how many steps were taken."""
        m = self.master
        loop = self.loop
        marker = m.marker
        if marker is not self._marker:
            self._marker = marker
            if marker is None:
                loop.marker = None
            else:
                view = np.frombuffer(marker, dtype=np.int32)
                loop.marker = view.ctypes.data  # the master keeps `marker` (and its memory) alive
                del view
        loop.tick = m.tick
        tick0 = m.tick
        if out is None:
            loop.nstops = 0
            rc = self._sa_step(self._ref, n, None, 0, 1)
        else:
            if samples is None:
                raise ValueError("out needs the samples it holds (NativeLoop.sample)")
            if out.dtype != np.float64 or not out.flags.c_contiguous or out.shape[-1] != len(samples.names):
                raise ValueError("out must be a C-ordered float64 array of rows x sampled names")
            loop.samples, loop.nsamples, loop.ncols = _addr(samples.table), samples.ntables, samples.ncols
            perm = samples.perm
            table = (SaStop * max(len(stops), 1))(*[SaStop(k, perm[a], perm[b], perm[c], perm[d], v)
                                                    for k, a, b, c, d, v in stops])
            loop.stops, loop.nstops = _addr(table), len(stops)
            raw = np.empty((out.shape[0], samples.ncols))
            rc = self._sa_step(self._ref, n, raw.ctypes.data, raw.shape[0], every)
            rows = loop.rows_done
            out[:rows] = raw[:rows][:, perm]
        m.tick = loop.tick
        self.rows = loop.rows_done
        self.steps = m.tick - tick0
        self.stopped = rc == STOPPED
        if rc in (DONE, STOPPED):
            return True
        if rc == TERMINATED:
            return self._terminated()
        i = loop.fail_comp
        name = m.order[i]
        inst = self._instances[i]
        if rc == FMU_ERROR:
            call = CALLS.get(loop.fail_call, "?")
            if loop.fail_call == 1:
                call = f"{call} at t = {loop.fail_time:g}"
            raise FmuError(inst.name, call, loop.fail_status, list(inst.log))
        if rc == NONFINITE:
            port = self._src_ports[i]
            bad = loop.fail_element
            raise MasterError(f"{name}: output {element_name(port, bad)} is {port.values[bad]} at "
                              f"t = {m.time:g} s (the FMU returned a non-finite value)")
        raise RuntimeError(f"sa_step returned {rc}")  # pragma: no cover

    def _terminated(self) -> bool:
        m = self.master
        t = m.start_time + (m.tick - 1) * m.step_size  # the communication point the step started from
        asked = [m.order[i] for i in np.flatnonzero(self._asked)]
        for name in asked:
            m._components[name].instance._discarded(t)
        first = m._components[asked[0]].instance
        m.terminated = Termination(asked[0], m.time, first.stop_reason or "it asked to stop", tuple(asked[1:]))
        return False


class SampleSet:
    """What sa_step samples: one table entry per component and FMI type, and the permutation from the C
    loop's grouped columns to the caller's order."""

    def __init__(self, master: Master, names: Sequence[str]):
        self.names = list(names)
        groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
        for col, qn in enumerate(self.names):
            cname, var = qn.split(".", 1)
            v = master._component(cname).variable(var)
            if v.kind not in KINDS or v.shape or v.type_name not in ("Real", "Integer", "Boolean"):
                raise ValueError(f"{qn} is a {v.type_label()}: the compiled loop samples FMI 2.0 Real, Integer "
                                 f"and Boolean scalars")
            groups.setdefault((cname, v.kind), []).append((col, v.vr))
        rows, self._keep = [], []
        self.perm = np.empty(len(self.names), dtype=np.intp)
        col = 0
        for (cname, kind), items in groups.items():
            vrs = (ctypes.c_uint32 * len(items))(*[vr for _, vr in items])
            ibuf = (ctypes.c_int32 * len(items))()
            self._keep += [vrs, ibuf]
            rows.append(SaSample(master.order.index(cname), len(items), _addr(vrs), col, KINDS[kind], _addr(ibuf)))
            for j, (orig, _) in enumerate(items):
                self.perm[orig] = col + j
            col += len(items)
        self.table = (SaSample * max(len(rows), 1))(*rows)
        self.ntables, self.ncols = len(rows), col
