"""The master algorithm: fixed-step co-simulation of any set of FMI 2.0 / 3.0 co-simulation FMUs.

Time is an integer tick: t_k = t0 + k * h, never an accumulated float. Each step, every component steps
from t_k to t_{k+1} (a component with decimation d steps every d ticks with d * h), then connection values
move from outputs to inputs through the SSP linear transformation (factor, offset) and the unit
conversion between the two variables' units:
- Jacobi (default): all components step on the inputs of t_k, then all connections update.
- Gauss-Seidel: components step in order; each one's outputs reach later components' inputs at once.
Reset between episodes restores an FMU-state snapshot taken after initialization, or calls fmi2Reset and
initializes again, whichever the FMU supports; the chosen way is checked once against a fresh instance
and replaced by re-instantiation when the FMU resets wrongly.
The master knows nothing of missions: names are "component.variable" and values are numbers (or the
strings, bytes and flat arrays of FMUs that have such variables).

Types: a connection joins variables of one family (real, integer, boolean, string, binary) and one shape.
Real values move as float64 through the transformation and arrive in the target's own type (a Float32
input rounds them to single precision); integers and booleans are copied in their own C types, never
through a float, so an Int64 or UInt64 arrives exactly, and a connection that could not carry every
value of its source (UInt64 -> Int32) is refused; Strings and Binaries are passed through as they are.
Array variables connect to arrays of the same shape, element by element.

Termination: an FMU may ask to end the simulation (fmi2Discard, fmi3Discard or fmi3's terminateSimulation
from its doStep). The master then finishes that communication step for every component, moves the values
across, and stops at that communication point: `step()` returns False and `terminated` (a `Termination`)
names the component that asked, the time and what it did. That is a normal end of the run, not an error;
a further `step()` raises MasterError until `reset()`.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from . import native_loop
from .fmu import FmuError, FmuInfo, Instance, Port, Variable, describe, unit_conversion
from .outcomes import MasterError, Termination, element_name
from .scenario_schema import MAX_STEPS

ALGORITHMS = ("jacobi", "gauss-seidel")
RESET_STRATEGIES = ("snapshot", "reset", "reinstantiate")


class ConnectionLike(Protocol):
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float
    offset: float


@dataclass
class ComponentSpec:
    """One component of a system: which FMU, its parameters, and how its variables are named."""

    name: str
    path: Path
    parameters: dict[str, float | int | bool] = field(default_factory=dict)
    aliases: dict[str, str] = field(default_factory=dict)  # our name -> the FMU's name
    decimation: int = 1


def split_name(qualified: str) -> tuple[str, str]:
    comp, sep, var = qualified.partition(".")
    if not sep or not comp or not var:
        raise MasterError(f"{qualified!r} is not of the form component.variable")
    return comp, var


class Component:
    """A component in the running system: its spec, its FMU instance and its reset bookkeeping."""

    def __init__(self, spec: ComponentSpec):
        self.spec = spec
        self.name = spec.name
        self.info: FmuInfo = describe(spec.path)
        self.instance: Instance | None = None
        self.strategy: str = "snapshot" if self.info.can_get_set_state else "reset"
        self.verified = False
        self.snapshot_ok = self.reset_ok = False
        self.snapshot: object | None = None
        self.applied: dict[str, float | int | bool] = {}

    def reset_way(self, same_parameters: bool) -> str:
        """How to get back to the start: a snapshot only holds the parameters it was taken with."""
        if self.strategy == "snapshot" and same_parameters and self.snapshot is not None:
            return "snapshot"
        if self.strategy in ("snapshot", "reset") and self.reset_ok:
            return "reset"
        return "reinstantiate"

    def fmu_name(self, name: str) -> str:
        return self.spec.aliases.get(name, name)

    def variable(self, name: str):
        fmu_name = self.fmu_name(name)
        var = self.info.variables.get(fmu_name)
        if var is None:
            alias = f" (alias of {name!r})" if fmu_name != name else ""
            raise MasterError(f"component {self.name} ({self.info.path.name}) has no variable {fmu_name!r}{alias}")
        return var

    def new_instance(self) -> Instance:
        inst = Instance(self.info, self.name)
        inst.instantiate()
        return inst


@dataclass
class _Link:
    src: str
    src_var: str
    dst: str
    dst_var: str
    factor: float
    offset: float
    kind: str
    size: int = 1  # values carried: an array link carries every element


class Reader:
    """Reads a fixed list of "component.variable" values with one FMI call per component and FMI type, as
    one float64 each: scalars of a numeric or boolean type only (an Int64 beyond 2**53 is rounded; for
    exact values, arrays, strings and binaries use Master.value_reader)."""

    def __init__(self, master: Master, names: Sequence[str]):
        self.names = list(names)
        self._master = master
        self._plan = master._plan(self.names, numbers=True)
        self._ports: list[tuple[Port, np.ndarray]] = []
        self.values = np.zeros(len(self.names))
        self._bind()

    def _bind(self) -> None:
        self._ports = [(self._master._components[c].instance.port(vs), idx) for c, vs, idx in self._plan]

    def read(self) -> np.ndarray:
        for port, idx in self._ports:
            self.values[idx] = port.read()
        return self.values

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.names, self.read().tolist()))


class ValueReader:
    """Reads a fixed list of "component.variable" values with one FMI call per component and FMI type, as
    exact Python values: float, int (Int64 and UInt64 exact), bool, str, bytes, and for an array a flat
    row-major list. What a trace records."""

    def __init__(self, master: Master, names: Sequence[str]):
        self.names = list(names)
        self._master = master
        self._plan = master._plan(self.names)
        self._ports: list[tuple[Port, list[int]]] = []
        self._bind()

    def _bind(self) -> None:
        self._ports = [(self._master._components[c].instance.port(vs), idx.tolist()) for c, vs, idx in self._plan]

    def read(self) -> list:
        out: list = [None] * len(self.names)
        for port, idx in self._ports:
            for i, x in zip(idx, port.python_values()):
                out[i] = x
        return out


class Writer:
    """Writes a fixed list of "component.variable" inputs with one FMI call per component and FMI type,
    from one float64 each (scalars of a numeric or boolean type; other values go through Master.set)."""

    def __init__(self, master: Master, names: Sequence[str]):
        self.names = list(names)
        for n in self.names:
            if n in master._connected_inputs:
                raise MasterError(f"{n} is fed by a connection; it cannot also be written directly")
        self._master = master
        self._plan = master._plan(self.names, numbers=True)
        self._ports: list[tuple[Port, np.ndarray]] = []
        self._bind()

    def _bind(self) -> None:
        self._ports = [(self._master._components[c].instance.port(vs), idx) for c, vs, idx in self._plan]

    def write(self, values: Sequence[float] | np.ndarray) -> None:
        values = np.asarray(values, dtype=float)
        for port, idx in self._ports:
            port.write(values[idx])


class Master:
    def __init__(
        self,
        components: Sequence[ComponentSpec],
        connections: Iterable[ConnectionLike] = (),
        *,
        step_size: float,
        start_time: float = 0.0,
        stop_time: float | None = None,
        algorithm: str = "jacobi",
        reset_strategy: str | None = None,
        native: bool | None = None,
    ):
        if algorithm not in ALGORITHMS:
            raise MasterError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
        _check_timing(step_size, start_time, stop_time)
        self.step_size, self.start_time, self.stop_time, self.algorithm = step_size, start_time, stop_time, algorithm
        self._components: dict[str, Component] = {}
        for spec in components:
            if spec.name in self._components:
                raise MasterError(f"two components are named {spec.name!r}")
            if spec.decimation < 1:
                raise MasterError(f"{spec.name}: decimation must be >= 1")
            self._components[spec.name] = comp = Component(spec)
            if reset_strategy is not None:
                if reset_strategy not in RESET_STRATEGIES:
                    raise MasterError(f"reset strategy must be one of {RESET_STRATEGIES}, not {reset_strategy!r}")
                if reset_strategy == "snapshot" and not comp.info.can_get_set_state:
                    raise MasterError(f"{spec.name}: the FMU cannot get and set its state; no snapshot reset")
                comp.strategy = reset_strategy
        self.order = list(self._components)
        self._links = [self._link(c) for c in connections]
        self._connected_inputs = {f"{lk.dst}.{lk.dst_var}" for lk in self._links}
        self.tick = 0
        self.started = False
        self.terminated: Termination | None = None  # set when an FMU asked to end the simulation
        self._readers: list[Reader | ValueReader | Writer] = []
        # Where a supervising process can see which component is in a call when the process dies (a
        # segfault in native code): int32 slot 0 = 1 + the component's index in `order`, 0 = none.
        self.marker: memoryview | None = None
        # The compiled loop (orchestrator/native_loop.py) when the system allows it; SEAAIR_NATIVE_LOOP=0 or
        # native=False keeps the Python loop below. Same results bit for bit either way.
        self.native = native_loop.enabled_by_environment() if native is None else bool(native)
        self._native: native_loop.NativeLoop | None | bool = None  # None: not built yet; False: not usable

    # ---- structure ----

    @property
    def components(self) -> Mapping[str, Component]:
        return self._components

    @property
    def time(self) -> float:
        return self.start_time + self.tick * self.step_size

    def _component(self, name: str) -> Component:
        try:
            return self._components[name]
        except KeyError:
            raise MasterError(f"no component named {name!r} (have: {', '.join(self._components)})") from None

    def _link(self, c: ConnectionLike) -> _Link:
        src, dst = self._component(c.start_element), self._component(c.end_element)
        sv, dv = src.variable(c.start_connector), dst.variable(c.end_connector)
        if sv.causality not in ("output", "parameter", "calculatedParameter", "local"):
            raise MasterError(f"connection source {src.name}.{c.start_connector} is an {sv.causality}, not an output")
        if dv.causality not in ("input", "parameter"):
            raise MasterError(f"connection target {dst.name}.{c.end_connector} is an {dv.causality}, not an input")
        where = (f"connection {src.name}.{c.start_connector} ({sv.type_label()}) -> "
                 f"{dst.name}.{c.end_connector} ({dv.type_label()})")
        if sv.kind != dv.kind:
            if "string" in (sv.kind, dv.kind) or "binary" in (sv.kind, dv.kind):
                why = "a String or Binary is passed only to a variable of its own type"
            else:
                why = f"it joins {_a(sv.kind)} to {_a(dv.kind)}"
            raise MasterError(f"{where}: {why}")
        if sv.shape != dv.shape:
            raise MasterError(f"{where}: an array connects only to an array of the same shape")
        factor, offset = float(getattr(c, "factor", 1.0)), float(getattr(c, "offset", 0.0))
        if sv.kind != "real" and (factor, offset) != (1.0, 0.0):
            raise MasterError(f"{where}: a linear transformation (factor {factor:g}, offset {offset:g}) applies "
                              f"to real values only")
        if sv.kind == "integer":
            (slo, shi), (dlo, dhi) = sv.int_range, dv.int_range
            if slo < dlo or shi > dhi:  # copied exactly, never clipped or wrapped
                raise MasterError(f"{where}: a {dv.type_name} ({dlo}..{dhi}) cannot hold every {sv.type_name} "
                                  f"({slo}..{shi})")
        if sv.kind == "real" and not getattr(c, "suppress_unit_conversion", False):
            try:
                uf, uo = unit_conversion(src.info, sv.unit, dst.info, dv.unit)
            except ValueError as exc:
                where = f"{src.name}.{c.start_connector} -> {dst.name}.{c.end_connector}"
                raise MasterError(f"connection {where}: {exc}") from None
            # SSP: the linear transformation applies to the value in the source unit; then convert units
            factor, offset = factor * uf, offset * uf + uo
        return _Link(src.name, sv.name, dst.name, dv.name, factor, offset, sv.kind, sv.size)

    def _plan(self, names: Sequence[str], numbers: bool = False) -> list[tuple[str, list[str], np.ndarray]]:
        """Group qualified names by (component, FMI call type): [(component, fmu names, indices into names)].
        With `numbers`, every name must be a scalar one float64 can carry (a Reader's or Writer's)."""
        groups: dict[tuple[str, str], tuple[list[str], list[int]]] = {}
        for i, qn in enumerate(names):
            cname, var = split_name(qn)
            comp = self._component(cname)
            v = comp.variable(var)
            if numbers and not v.scalar_number:
                raise MasterError(f"{qn} is a {v.type_label()}: a Reader or Writer carries one number per name; "
                                  f"read it with Master.value_reader or Master.get, set it with Master.set, "
                                  f"or record the run into an MCAP trace")
            vs, idx = groups.setdefault((cname, v.access), ([], []))
            vs.append(v.name)
            idx.append(i)
        return [(c, vs, np.array(idx, dtype=np.intp)) for (c, _), (vs, idx) in groups.items()]

    def reader(self, names: Sequence[str]) -> Reader:
        self._require_started()
        r = Reader(self, names)
        self._readers.append(r)
        return r

    def value_reader(self, names: Sequence[str]) -> ValueReader:
        self._require_started()
        r = ValueReader(self, names)
        self._readers.append(r)
        return r

    def writer(self, names: Sequence[str]) -> Writer:
        self._require_started()
        w = Writer(self, names)
        self._readers.append(w)
        return w

    def _require_started(self) -> None:
        if not self.started:
            raise MasterError("start() the master first")

    # ---- connections ----

    def _prepare_links(self) -> None:
        """Ports for every connection: per source component and FMI type one read, per target component and
        FMI type one write.

        Real links (the shipped models' only kind) share one float64 buffer: each source port's values land
        in their slice of `_src_values`, and each target port takes factor * value + offset of its elements
        from there, in its own type. Integer and boolean links copy elements from the source port's own
        buffer into the target's, in their C types (exact). String and Binary links are read and set by name
        (they are rare and have no numpy view)."""
        comps = self._components

        def var(c: str, name: str) -> Variable:
            return comps[c].info.variables[name]

        def unique_by_port(links: list[_Link], end: str) -> dict[tuple[str, str], list[str]]:
            out: dict[tuple[str, str], list[str]] = {}
            for lk in links:
                c, name = (lk.src, lk.src_var) if end == "src" else (lk.dst, lk.dst_var)
                names = out.setdefault((c, var(c, name).access), [])
                if name not in names:
                    names.append(name)
            return out

        def starts(port: Port) -> dict[str, int]:
            return dict(zip(port.names, port.offsets))  # first element of each variable in the port's buffer

        real = [lk for lk in self._links if lk.kind == "real"]
        exact = [lk for lk in self._links if lk.kind in ("integer", "boolean")]
        reads: dict[str, list[tuple[Port, slice | None]]] = {}
        at: dict[tuple[str, str], int] = {}  # (component, variable) -> first element in _src_values
        pos = 0
        for (c, _), names in unique_by_port(real, "src").items():
            port = comps[c].instance.port(names)
            for name, start in starts(port).items():
                at[(c, name)] = pos + start
            reads.setdefault(c, []).append((port, slice(pos, pos + port.count)))
            pos += port.count
        self._src_values = np.zeros(pos)
        self._dst: dict[str, tuple[tuple[Port, np.ndarray, np.ndarray, np.ndarray], ...]] = {}
        by_dst: dict[tuple[str, str], list[_Link]] = {}
        for lk in real:
            by_dst.setdefault((lk.dst, var(lk.dst, lk.dst_var).access), []).append(lk)
        for (c, _), lks in by_dst.items():
            port = comps[c].instance.port([lk.dst_var for lk in lks])
            idx = np.concatenate([at[(lk.src, lk.src_var)] + np.arange(lk.size) for lk in lks]).astype(np.intp)
            f = np.concatenate([np.full(lk.size, lk.factor) for lk in lks])
            o = np.concatenate([np.full(lk.size, lk.offset) for lk in lks])
            self._dst[c] = (*self._dst.get(c, ()), (port, idx, f, o))

        src_ports: dict[tuple[str, str], Port] = {}
        for key, names in unique_by_port(exact, "src").items():
            src_ports[key] = port = comps[key[0]].instance.port(names)
            reads.setdefault(key[0], []).append((port, None))  # read in place, no float64 buffer
        self._src_reads = {c: tuple(r) for c, r in reads.items()}
        self._exact_dst: dict[str, list[tuple[Port, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]]] = {}
        by_dst = {}
        for lk in exact:
            by_dst.setdefault((lk.dst, var(lk.dst, lk.dst_var).access), []).append(lk)
        for (c, _), lks in by_dst.items():
            port = comps[c].instance.port([lk.dst_var for lk in lks])
            dst_at = starts(port)
            pieces: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
            for lk in lks:
                key = (lk.src, var(lk.src, lk.src_var).access)
                si, di = pieces.setdefault(key, ([], []))
                si += range(starts(src_ports[key])[lk.src_var], starts(src_ports[key])[lk.src_var] + lk.size)
                di += range(dst_at[lk.dst_var], dst_at[lk.dst_var] + lk.size)
            self._exact_dst.setdefault(c, []).append((port, [
                (src_ports[key].values, np.array(si, dtype=np.intp), np.array(di, dtype=np.intp))
                for key, (si, di) in pieces.items()]))
        # which targets each source feeds, for Gauss-Seidel's immediate updates
        self._feeds = {c: sorted({lk.dst for lk in self._links if lk.src == c}, key=self.order.index)
                       for c in self._components}
        self._passthrough = [lk for lk in self._links if lk.kind in ("string", "binary")]
        self._native = None  # new ports: the compiled loop's tables are built again at the next step

    def _read_sources(self, names: Iterable[str]) -> None:
        for c in names:
            reads = self._src_reads.get(c)
            if reads is not None:
                for port, sl in reads:
                    values = port.read()
                    if sl is not None:
                        # A NaN or inf passed on would be blamed on whoever reads it: name its producer here.
                        if not np.isfinite(values).all():
                            bad = next(i for i, x in enumerate(values) if not np.isfinite(x))
                            raise MasterError(f"{c}: output {element_name(port, bad)} is {values[bad]} at "
                                              f"t = {self.time:g} s (the FMU returned a non-finite value)")
                        self._src_values[sl] = values

    def _write_targets(self, names: Iterable[str]) -> None:
        for c in names:
            dsts = self._dst.get(c)
            if dsts is not None:
                for port, idx, f, o in dsts:
                    np.multiply(self._src_values[idx], f, out=port.values)
                    port.values += o
                    port.write()
        if self._exact_dst:
            for c in names:
                for port, pieces in self._exact_dst.get(c, ()):
                    for src, si, di in pieces:
                        port.values[di] = src[si]
                    port.write()
        for lk in self._passthrough:
            if lk.dst in names:
                value = self._components[lk.src].instance.get_values([lk.src_var])[lk.src_var]
                self._components[lk.dst].instance.set_values({lk.dst_var: value})

    def _propagate_all(self) -> None:
        self._read_sources(self.order)
        self._write_targets(self.order)

    # ---- lifecycle ----

    def start(self) -> None:
        """Instantiate every component, apply parameters, initialize, and exchange initial values."""
        if self.started:
            raise MasterError("already started; use reset()")
        for comp in self._components.values():
            comp.instance = comp.new_instance()
        self._initialize(self._components.values())
        self._prepare_links()
        self._propagate_initial()
        for comp in self._components.values():
            if comp.strategy == "snapshot":
                comp.snapshot = comp.instance.get_state()
        self.started = True

    def _initialize(self, comps: Iterable[Component], overrides: Mapping[str, Mapping] | None = None) -> None:
        for comp in comps:
            params = {**comp.spec.parameters, **(overrides or {}).get(comp.name, {})}
            inst = comp.instance
            if params:
                try:
                    inst.set_values({comp.fmu_name(k): v for k, v in params.items()})
                except KeyError as exc:
                    raise MasterError(str(exc.args[0])) from None
            comp.applied = dict(params)
            inst.enter_initialization(self.start_time, self.stop_time)

    def _propagate_initial(self) -> None:
        # Initial values: exchange in initialization mode (twice, so values one connection deep settle),
        # leave it, and exchange once more so inputs match the outputs that initialization computed.
        for _ in range(2):
            self._propagate_all()
        for comp in self._components.values():
            comp.instance.exit_initialization()
        self._propagate_all()

    def native_loop(self) -> native_loop.NativeLoop | None:
        """The compiled loop when this system can use it now (built at the first call after start)."""
        if not self.native:
            return None
        native = self._native
        if native is None and self.started:
            native = self._native = native_loop.build(self) or False
        return native if native and native.usable() else None

    def step(self, n: int = 1) -> bool:
        """Advance n communication steps. True when all n were taken; False when an FMU asked to end the
        simulation: that step was finished for every component and its values moved across, the master
        stands at its communication point (`time`), and `terminated` says who asked and why."""
        if self.terminated is not None:
            raise MasterError(f"the simulation has ended: {self.terminated.message()}; reset() to run again")
        native = self.native_loop()
        if native is not None:
            return native.do_steps(n)
        h = self.step_size
        marker = self.marker
        for _ in range(n):
            t = self.start_time + self.tick * h
            asked: list[str] | None = None
            if self.algorithm == "jacobi":
                for i, name in enumerate(self.order):
                    comp = self._components[name]
                    d = comp.spec.decimation
                    if self.tick % d == 0:
                        if marker is not None:
                            marker[0] = i + 1
                        if comp.instance.do_step(t, d * h):
                            asked = [*(asked or ()), name]
                self.tick += 1
                self._propagate_all()
            else:
                for i, name in enumerate(self.order):
                    comp = self._components[name]
                    d = comp.spec.decimation
                    if self.tick % d == 0:
                        if marker is not None:
                            marker[0] = i + 1
                        if comp.instance.do_step(t, d * h):
                            asked = [*(asked or ()), name]
                        self._read_sources((name,))
                        self._write_targets(self._feeds[name])
                self.tick += 1
            if marker is not None:
                marker[0] = 0
            if asked is not None:
                first = self._components[asked[0]].instance
                self.terminated = Termination(asked[0], self.time, first.stop_reason or "it asked to stop",
                                              tuple(asked[1:]))
                return False
        return True

    def reset(self, parameters: Mapping[str, float | int | bool] | None = None) -> None:
        """Back to the start time, with optional parameter changes ("component.variable" -> value)."""
        self._require_started()
        overrides: dict[str, dict] = {}
        for qn, value in (parameters or {}).items():
            cname, var = split_name(qn)
            self._component(cname).variable(var)
            overrides.setdefault(cname, {})[var] = value
        self.tick = 0
        self.terminated = None
        fresh = []
        for comp in self._components.values():
            if not comp.verified:
                self._verify_reset(comp)
            wanted = {**comp.spec.parameters, **overrides.get(comp.name, {})}
            way = comp.reset_way(same_parameters=wanted == comp.applied)
            if way == "snapshot":
                comp.instance.set_state(comp.snapshot)
                continue
            if way == "reinstantiate":
                if comp.snapshot is not None:
                    comp.instance.free_state(comp.snapshot)
                    comp.snapshot = None
                comp.instance.free()
                comp.instance = comp.new_instance()
            else:
                comp.instance.reset()
            fresh.append(comp)
        if fresh:
            self._initialize(fresh, overrides)
            self._rebind()
            for _ in range(2):
                self._propagate_all()
            for comp in fresh:
                comp.instance.exit_initialization()
        self._propagate_all()
        for comp in fresh:
            if comp.strategy == "snapshot" and comp.snapshot_ok:
                if comp.snapshot is not None:
                    comp.instance.free_state(comp.snapshot)
                comp.snapshot = comp.instance.get_state()

    def _rebind(self) -> None:
        self._prepare_links()
        for r in self._readers:
            r._bind()

    def _verify_reset(self, comp: Component, steps: int = 3) -> None:
        """Once per component: do its fast resets give what a fresh instance gives? What fails is not used."""
        comp.verified = True
        outputs = [v.name for v in comp.info.outputs()]
        h = self.step_size * comp.spec.decimation

        def initialized(inst: Instance) -> None:
            if comp.spec.parameters:
                inst.set_values({comp.fmu_name(k): v for k, v in comp.spec.parameters.items()})
            inst.enter_initialization(self.start_time, self.stop_time)
            inst.exit_initialization()

        def run(inst: Instance) -> list[dict]:
            out = [inst.get_values(outputs)]
            for k in range(steps):
                stop = inst.do_step(self.start_time + k * h, h)
                out.append(inst.get_values(outputs))
                if stop:  # an FMU that asks to end so early is compared over the steps it takes
                    break
            return out

        probe = comp.new_instance()
        try:
            initialized(probe)
            state = probe.get_state() if comp.info.can_get_set_state else None
            expected = run(probe)  # a fresh instance's trajectory
            if state is not None:
                try:
                    probe.set_state(state)
                    comp.snapshot_ok = run(probe) == expected
                finally:
                    probe.free_state(state)
            try:
                probe.reset()
                initialized(probe)
                comp.reset_ok = run(probe) == expected
            except FmuError:
                comp.reset_ok = False
        except FmuError:
            comp.snapshot_ok = comp.reset_ok = False
        finally:
            probe.free()
        if comp.strategy == "snapshot" and not comp.snapshot_ok:
            comp.strategy = "reset"
        if comp.strategy == "reset" and not comp.reset_ok:
            comp.strategy = "reinstantiate"

    def close(self) -> None:
        for comp in self._components.values():
            if comp.instance is not None:
                try:
                    if comp.snapshot is not None:
                        comp.instance.free_state(comp.snapshot)
                        comp.snapshot = None
                except FmuError:
                    pass
                comp.instance.free()
                comp.instance = None
        self.started = False

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- slow-path access by name ----

    def get(self, names: Sequence[str]) -> dict[str, object]:
        """Values by name, exact (see ValueReader): the slow path, for setup, checks and tests."""
        out = {}
        for cname, vs, idx in self._plan(names):
            vals = self._components[cname].instance.get_values(vs)
            for i, v in zip(idx, vs):
                out[names[i]] = vals[v]
        return out

    def set(self, values: Mapping[str, object]) -> None:
        """Set values by name, each checked against its variable's FMI type (Instance.set_values)."""
        by_comp: dict[str, dict] = {}
        for qn, value in values.items():
            cname, var = split_name(qn)
            comp = self._component(cname)
            by_comp.setdefault(cname, {})[comp.variable(var).name] = value
        for cname, vals in by_comp.items():
            self._components[cname].instance.set_values(vals)


def _a(word: str) -> str:
    return f"{'an' if word[0] in 'aeiou' else 'a'} {word}"


def _check_timing(step_size: float, start_time: float, stop_time: float | None) -> None:
    """Refuse step sizes and durations a run could never finish with: t + h == t stalls the clock, a
    non-finite time never ends, and more than MAX_STEPS steps is a run of days."""
    import math

    if not (isinstance(step_size, (int, float)) and math.isfinite(step_size) and step_size > 0):
        raise MasterError(f"step size must be a positive finite number of seconds, not {step_size!r}")
    if not math.isfinite(start_time):
        raise MasterError(f"start time must be finite, not {start_time!r}")
    end = start_time if stop_time is None else stop_time
    if not math.isfinite(end):
        raise MasterError(f"stop time must be finite, not {stop_time!r}")
    if end + step_size == end or start_time + step_size == start_time:
        raise MasterError(f"step size {step_size!r} s is too small to advance the clock at t = {end!r} s "
                          f"(t + h == t in double precision)")
    if (end - start_time) / step_size > MAX_STEPS:
        raise MasterError(f"{(end - start_time) / step_size:.3g} steps of {step_size!r} s: more than "
                          f"{MAX_STEPS:.0e} communication steps; use a larger step size or a shorter run")
