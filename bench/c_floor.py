"""The C floor of the co-simulation benchmarks: a master's FMUs stepped by the bare FMI calls in a C loop.

`CFloor(master, connections)` takes a started Master's FMI 2.0 instances (their fmi2Component handles and
the fmi2DoStep / fmi2GetReal / fmi2SetReal pointers of their libraries) and the system's connections (real,
identity: no factor, offset or unit conversion), and `run(n)` takes n Jacobi steps in
fmus/bench/c_floor.c: per step every fmi2DoStep, one fmi2GetReal per source component, the values copied
to the targets' buffers, one fmi2SetReal per target component, nothing else. The master only instantiates,
initializes, resets (`restart`) and reads back (`Master.get`); it is never stepped while the floor runs its
FMUs, so the floor's trajectory can be compared with another master's, bit for bit.

The library is build/cmake/bench/libseaair_c_floor.so, built by `make fmus` (the CMake target
seaair_c_floor of fmus/CMakeLists.txt; not installed); SEAAIR_C_FLOOR_LIBRARY names another. Run as a
script, this checks the floor's trajectory against the Python master's on rendezvous-paper and prints JSON:

    .venv/bin/python bench/c_floor.py [--steps N]
"""
from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from seaair.orchestrator.fmu import describe, unit_conversion
from seaair.orchestrator.master import ConnectionLike, Master

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "build" / "cmake" / "bench" / "libseaair_c_floor.so"
VERSION = 1

_p = ctypes.c_void_p


class CfComponent(ctypes.Structure):
    """cf_component of fmus/bench/c_floor.c."""

    _fields_ = [("component", _p), ("do_step", _p), ("get_real", _p), ("set_real", _p),
                ("src_vrs", _p), ("src_n", ctypes.c_int64), ("src_offset", ctypes.c_int64),
                ("dst_vrs", _p), ("dst_n", ctypes.c_int64), ("dst_buf", _p), ("dst_idx", _p)]


def library_path() -> Path:
    return Path(os.environ.get("SEAAIR_C_FLOOR_LIBRARY") or LIBRARY)


def load_library() -> ctypes.CDLL:
    """The built library; FileNotFoundError saying how to build it when it is missing or of another version."""
    path = library_path()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise FileNotFoundError(f"the C floor library {path} is not built ({exc}): run `make fmus`") from None
    lib.cf_version.restype = ctypes.c_int
    if lib.cf_version() != VERSION:
        raise FileNotFoundError(f"{path} is of another version: rebuild it with `make fmus`")
    lib.cf_run.argtypes = [_p, ctypes.c_int32, _p, ctypes.c_double, ctypes.c_double, ctypes.c_int64,
                           ctypes.c_int64]
    lib.cf_run.restype = ctypes.c_int64
    return lib


def build_ids() -> dict[str, str]:
    """The first 16 hex digits of the SHA-256 of each built file a benchmark runs (the FMUs, the compiled loop,
    this floor): which build the numbers are of. A benchmark compares them at its start and end, since a
    `make fmus` by someone else mid-run would mix two builds."""
    resources = ROOT / "scenarios" / "systems" / "resources"
    files = [*sorted(resources.glob("*.fmu")), resources / "libseaair_loop.so", library_path()]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest()[:16] if f.exists() else "missing" for f in files}


def real_outputs(master: Master) -> list[str]:
    """Every real output of every component, qualified: what a trajectory check compares."""
    return [f"{name}.{v.name}" for name, c in master.components.items() for v in c.info.outputs()
            if v.kind == "real"]


def _identity(master: Master, c: ConnectionLike) -> tuple[int, int]:
    """The (source vr, target vr) of a real connection the floor can carry as a plain copy; else ValueError."""
    src, dst = master.components[c.start_element], master.components[c.end_element]
    sv, dv = src.variable(c.start_connector), dst.variable(c.end_connector)
    if sv.kind != "real" or dv.kind != "real" or sv.shape or dv.shape:
        raise ValueError(f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}: the floor "
                         f"carries scalar reals only")
    scale = (1.0, 0.0) if getattr(c, "suppress_unit_conversion", False) else \
        unit_conversion(src.info, sv.unit, dst.info, dv.unit)
    if (getattr(c, "factor", 1.0), getattr(c, "offset", 0.0)) != (1.0, 0.0) or scale != (1.0, 0.0):
        raise ValueError(f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}: the floor "
                         f"copies values; this link transforms them")
    return sv.vr, dv.vr


class CFloor:
    """A started master's FMUs and connection table, stepped by cf_run."""

    def __init__(self, master: Master, connections: Iterable[ConnectionLike], lib: ctypes.CDLL | None = None, *,
                 components: Sequence[str] | None = None):
        """`components`: step only these (default: all, in the master's order), e.g. with no connections to
        time one kind of FMU's doStep alone."""
        if not master.started:
            raise ValueError("start the master first: the floor steps its instances")
        self.master = master
        self.order = list(master.order if components is None else components)
        self._run = (lib or load_library()).cf_run
        self.tick = 0
        self._keep: list[object] = []  # what the C side points into (rebuilt with the table)
        self._links = [(c.start_element, c.end_element, *_identity(master, c)) for c in connections]
        outside = {e for src, dst, _, _ in self._links for e in (src, dst)} - set(self.order)
        if outside:
            raise ValueError(f"connections to components the floor does not step: {', '.join(sorted(outside))}")
        # (source component, vr) -> its slot in `values`: each component's sources together, for one GetReal
        self._offsets: dict[tuple[str, int], int] = {}
        for name in self.order:
            for src, _, svr, _ in self._links:
                if src == name:
                    self._offsets.setdefault((src, svr), len(self._offsets))
        self.values = np.zeros(max(len(self._offsets), 1))
        self._table = self._build()

    def _build(self):
        links, offsets, order = self._links, self._offsets, self.order
        self._keep = []
        arr = (CfComponent * len(order))()
        for i, name in enumerate(order):
            inst = self.master.components[name].instance
            if inst.version != "2":
                raise ValueError(f"{name}: the C floor runs FMI 2.0 FMUs only")
            dll, c = inst.slave.dll, arr[i]
            c.component = inst.slave.component
            c.do_step, c.get_real, c.set_real = (ctypes.cast(getattr(dll, f), _p).value
                                                 for f in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal"))
            mine = sorted({svr for src, _, svr, _ in links if src == name}, key=lambda v: offsets[(name, v)])
            if mine:
                c.src_vrs, c.src_n, c.src_offset = self._uints(mine), len(mine), offsets[(name, mine[0])]
            into = [(svr, dvr, src) for src, dst, svr, dvr in links if dst == name]
            if into:
                idx = np.array([offsets[(src, svr)] for svr, _, src in into], dtype=np.int64)
                buf = np.zeros(len(into))
                self._keep += [idx, buf]
                c.dst_vrs, c.dst_n = self._uints([dvr for _, dvr, _ in into]), len(into)
                c.dst_buf, c.dst_idx = buf.ctypes.data, idx.ctypes.data
        self._keep.append(arr)
        return arr

    def _uints(self, vrs: Sequence[int]) -> int:
        a = (ctypes.c_uint32 * len(vrs))(*vrs)
        self._keep.append(a)
        return ctypes.addressof(a)

    def restart(self) -> None:
        """Back to the start: the master's own reset (snapshot, fmi2Reset or re-instantiation) of its FMUs."""
        self.master.reset()
        if self._handles() != [c.component for c in self._table]:
            self._table = self._build()  # a reset re-instantiated an FMU: new handles
        self.tick = 0

    def _handles(self) -> list[int]:
        return [self.master.components[name].instance.slave.component for name in self.order]

    def run(self, n: int) -> None:
        m = self.master
        done = self._run(self._table, len(self.order), self.values.ctypes.data, m.start_time, m.step_size,
                         self.tick, n)
        self.tick += done
        if done != n:
            raise RuntimeError(f"the C floor: an FMI call failed in the step from t = "
                               f"{m.start_time + self.tick * m.step_size:g} s")


def same_values(a: dict, b: dict) -> bool:
    """Bit for bit: every name present in both, with the same float64 bytes."""
    return a.keys() == b.keys() and all(np.float64(a[k]).tobytes() == np.float64(b[k]).tobytes() for k in a)


def main(argv: list[str] | None = None) -> int:
    from seaair.orchestrator.scenario import load_scenario

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="rendezvous-paper")
    p.add_argument("--steps", type=int, default=600, help="steps compared (default 600)")
    args = p.parse_args(argv)
    scenario = load_scenario(args.scenario)
    ref, floor_master = scenario.master(native=False), scenario.master(native=False)
    ref.start()
    floor_master.start()
    try:
        floor = CFloor(floor_master, scenario.connections)
        names = real_outputs(ref)
        same = True
        for _ in range(args.steps):  # every communication point, not only the last
            ref.step()
            floor.run(1)
            same = same and same_values(ref.get(names), floor_master.get(names))
    finally:
        ref.close()
        floor_master.close()
    print(json.dumps({"c_floor_library": str(library_path()), "scenario": args.scenario, "steps": args.steps,
                      "fmus": [describe(c.path).path.name for c in scenario.components],
                      "same_trajectory_as_master": same}, indent=2))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
