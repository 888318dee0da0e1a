"""What every run records in its MCAP trace: metadata (the resolved scenario, every FMU's identity,
seeds, versions), the scenario and system files as attachments, every component's outputs on
`/fmu/<component>`, and a Foxglove scene of the vehicles.

A component whose outputs are all scalars a float64 holds exactly (Real, Integer up to 32 bits, Boolean) is
recorded on a table channel: fixed-layout protobuf messages (orchestrator.trace_tables), which a block of
rows from a compiled stepping loop writes at once (`OutputRecorder.record_rows`). Others (arrays, Int64,
String, Binary) keep their JSON channel."""
from __future__ import annotations

import functools
import json
import platform
from collections.abc import Callable
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from . import units
from .master import Master
from .scenario import DEFAULT_START_TIME, Scenario
from .trace import TableField, TraceWriter, Vehicle, VehicleScene, parse_start_time, sim_time_ns, sim_times_ns
from .trace_tables import proto_identifier

VEHICLE_COLORS = {"usv": (0.1, 0.45, 0.85, 1.0), "uav": (0.9, 0.3, 0.1, 1.0)}
PACKAGES = ("seaair", "fmpy", "numpy", "mcap", "torch", "pettingzoo", "gymnasium")


def versions() -> dict[str, str]:
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str]:
    # once per process: importlib.metadata scans site-packages, milliseconds a run otherwise
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            continue
    return out


def fmu_identities(master: Master) -> dict[str, dict[str, str]]:
    return {
        name: {"model": c.info.model_name, "guid": c.info.guid, "sha256": c.info.sha256, "path": str(c.info.path),
               "fmi_version": c.info.fmi_version, "generation_tool": c.info.generation_tool}
        for name, c in master.components.items()
    }


def run_metadata(scenario: Scenario, master: Master, **extra: Any) -> dict[str, dict[str, str]]:
    return {
        "seaair.scenario": {"name": scenario.name, "resolved": json.dumps(scenario.resolved(), sort_keys=True)},
        "seaair.fmus": {name: json.dumps(ident, sort_keys=True) for name, ident in fmu_identities(master).items()},
        "seaair.seeds": {"scenario": str(scenario.seed)},
        "seaair.versions": versions(),
        **({"seaair.invocation": {k: str(v) for k, v in extra.items()}} if extra else {}),
    }


def run_attachments(scenario: Scenario) -> list[tuple[str, bytes, str]]:
    out = []
    if scenario.path is not None and Path(scenario.path).exists():
        out.append((Path(scenario.path).name, Path(scenario.path).read_bytes(), "application/toml"))
    if scenario.system_path.exists():
        out.append((scenario.system_path.name, scenario.system_path.read_bytes(), "application/xml"))
    return out


def open_run_trace(path: str | Path, scenario: Scenario, master: Master, *,
                   writer: Callable[..., TraceWriter] = TraceWriter, **extra: Any) -> TraceWriter:
    """The trace of a run; `writer` makes it (a supervised run's child passes one that forwards each call)."""
    return writer(
        path,
        start_time_ns=parse_start_time(scenario.start_time),
        metadata=run_metadata(scenario, master, **extra),
        attachments=run_attachments(scenario),
    )


def open_simulation_trace(path: str | Path, source: str | Path, master: Master, *, stop_time: float,
                          sets: dict[str, Any]) -> TraceWriter:
    """The trace of a plain simulation of an FMU or system (no scenario): the same metadata a run records,
    with what was simulated in place of the resolved scenario, and the system file attached."""
    source = Path(source)
    metadata = {
        "seaair.simulation": {"source": str(source.absolute()), "step_size": repr(master.step_size),
                              "stop_time": repr(float(stop_time)), "sets": json.dumps(sets, sort_keys=True)},
        "seaair.fmus": {name: json.dumps(ident, sort_keys=True) for name, ident in fmu_identities(master).items()},
        "seaair.versions": versions(),
        "seaair.invocation": {"mode": "simulate"},
    }
    attachments = ([(source.name, source.read_bytes(), "application/xml")]
                   if source.suffix.lower() == ".ssd" and source.is_file() else [])
    return TraceWriter(path, start_time_ns=parse_start_time(DEFAULT_START_TIME), metadata=metadata,
                       attachments=attachments)


_JSON_TYPES: dict[str, dict[str, str]] = {
    "real": {"type": "number"}, "integer": {"type": "integer"}, "boolean": {"type": "boolean"},
    "string": {"type": "string"},
    "binary": {"type": "string", "contentEncoding": "base16"},  # JSON has no bytes: hex, as FMI's start values
}


def _schema(v: Any) -> dict[str, Any]:
    """JSON schema of one output: its type, or for an array a list of them, flat row-major (FMI 3.0's order)."""
    item = _JSON_TYPES[v.kind]
    if not v.shape:
        return {**item, "description": _describe(v)}
    shape = "x".join(map(str, v.shape))
    return {"type": "array", "items": item, "minItems": v.size, "maxItems": v.size,
            "description": f"{_describe(v)} ({v.type_name}[{shape}], flattened row-major)"}


def _payload_value(x: Any) -> Any:
    """What a trace stores of one exact value: bytes as hex, everything else as it is (ints stay exact)."""
    if isinstance(x, bytes):
        return x.hex()
    if isinstance(x, list) and x and isinstance(x[0], bytes):
        return [b.hex() for b in x]
    return x


# FMI type (as its get/set calls name it) -> the protobuf type of its table field; a type not here (Int64,
# UInt64, an FMI 3.0 Enumeration read as Int64: beyond a float64's 53 bits) keeps the component on JSON
_TABLE_TYPES = {
    "Real": "double", "Float64": "double", "Float32": "double",
    "Integer": "sfixed32", "Int8": "sfixed32", "UInt8": "sfixed32", "Int16": "sfixed32", "UInt16": "sfixed32",
    "Int32": "sfixed32", "UInt32": "sfixed64",
    "Boolean": "bool",
}


def _table_fields(outs: list[Any]) -> list[TableField] | None:
    """The table fields of a component's outputs, or None when one of them needs JSON."""
    if any(v.shape or v.access not in _TABLE_TYPES for v in outs):
        return None
    return [TableField(v.name, _TABLE_TYPES[v.access], v.description, v.unit or "") for v in outs]


class OutputRecorder:
    """Writes every output of every component, one message per component per recorded step.

    `names` are the columns of a row ("component.variable", in order). When `takes_rows`, every output is a
    scalar a float64 holds exactly and `record_rows` takes k steps' rows at once; `record(t)` reads and
    writes one step, giving the same messages, byte for byte, as `record_rows` of that one row.
    `tables=False` records every component as JSON (the format before table channels; for measuring)."""

    def __init__(self, trace: TraceWriter, master: Master, roles: dict[str, str] | None = None, *,
                 tables: bool = True):
        self.trace, self.master = trace, master
        self.roles = roles or {}
        self.groups: list[tuple[str, list[str]]] = []
        self.names: list[str] = []
        self._spans: list[tuple[str, int, int, bool]] = []  # (topic, first column, end column, table channel)
        for cname, comp in master.components.items():
            outs = comp.info.outputs()
            if not outs:
                continue
            topic, title = f"/fmu/{cname}", f"Outputs of {cname} ({comp.info.model_name})"
            fields = _table_fields(outs) if tables else None
            if fields is not None:
                trace.add_table_channel(topic, f"seaair.fmu.{proto_identifier(comp.info.model_name)}", fields,
                                        title=title)
            else:
                schema = {"type": "object", "title": title, "properties": {v.name: _schema(v) for v in outs}}
                trace.add_channel(topic, f"seaair.fmu.{comp.info.model_name}", schema)
            self._spans.append((topic, len(self.names), len(self.names) + len(outs), fields is not None))
            self.groups.append((cname, [v.name for v in outs]))
            self.names += [f"{cname}.{v.name}" for v in outs]
        self._slices = [(cname, vars_, dict.fromkeys(vars_), a, b)
                        for (cname, vars_), (_, a, b, _) in zip(self.groups, self._spans)]
        variables = [master.components[n.partition(".")[0]].variable(n.partition(".")[2]) for n in self.names]
        self.takes_rows = all(table for *_, table in self._spans)
        self._topics = [topic for topic, *_ in self._spans]
        # Integer and Boolean columns as Python int and bool, as an exact read gives them
        self._ints = [i for i, v in enumerate(variables) if v.kind == "integer"]
        self._bools = [i for i, v in enumerate(variables) if v.kind == "boolean"]
        if self.takes_rows:
            self.row_reader = master.reader(self.names)  # one float64 per output: exact for these types
        else:
            # exact values: an Int64 or UInt64 is not rounded through a float64, arrays come as lists
            self.reader = master.value_reader(self.names)
        self._binary = any(v.kind == "binary" for v in variables)
        self._poses = {c: p for c in master.components if self.roles.get(c) in VEHICLE_COLORS
                       and (p := _pose_outputs(master.components[c])) is not None}
        # (component, pose, colour, size, shape) of each vehicle the scene shows, in the components' order
        self._vehicles = [(c, *pose, VEHICLE_COLORS[self.roles[c]], *_body(self.roles[c]))
                          for c, pose in self._poses.items()]
        column = {n: i for i, n in enumerate(self.names)}
        self._pose_columns = [tuple(column.get(f"{c}.{name}", -1) for name, _, _ in pose)
                              for c, pose in self._poses.items()]
        self._prepare_scene()

    def _prepare_scene(self) -> None:
        """What scene_from_row needs, made once: where each vehicle's x, y and heading sit in a row (a heading
        without an output: column -1, overwritten with 0.0), their (factor, offset) to the role's units (m,
        rad), and the scene's template."""
        self._scene_vehicles = [Vehicle(c, 0.0, 0.0, 0.0, color, 0.0, size, shape)
                                for c, _, _, _, color, size, shape in self._vehicles]
        self._pose_take = np.array([i for columns in self._pose_columns for i in columns], np.intp)
        self._pose_units = [(factor, offset) for _, x, y, psi, *_ in self._vehicles
                            for _, factor, offset in (x, y, psi)]
        self._plain_poses = all(u == (1.0, 0.0) for u in self._pose_units)  # a row's values are the poses
        self._no_heading = [3 * i + 2 for i, (_, _, _, psi, *_) in enumerate(self._vehicles) if psi[0] is None]
        # a TraceWriter renders it from the numbers; another writer (a supervised run's pipe) gets Vehicles
        self._scene = VehicleScene(self._scene_vehicles) if isinstance(self.trace, TraceWriter) else None

    def values(self) -> dict[str, dict[str, Any]]:
        return self._grouped(self._read())

    def _read(self) -> list[Any]:
        if self.takes_rows:
            return self._typed(self.row_reader.read().tolist())
        vals = self.reader.read()
        return [_payload_value(x) for x in vals] if self._binary else vals

    def _typed(self, vals: list[Any]) -> list[Any]:
        for i in self._ints:
            vals[i] = int(vals[i])
        for i in self._bools:
            vals[i] = bool(vals[i])
        return vals

    def _grouped(self, vals: list[Any]) -> dict[str, dict[str, Any]]:
        out = {}
        for cname, vars_, keys, a, b in self._slices:
            payload = keys.copy()  # the keys in place: updating them is cheaper than building a dict
            payload.update(zip(vars_, vals[a:b]))
            out[cname] = payload
        return out

    def record(self, t: float) -> dict[str, dict[str, Any]]:
        """Read every output now and write one message per component at simulation time `t` [s]."""
        vals = self._read()
        ns = sim_time_ns(t)
        for (_, vars_), (topic, a, b, table) in zip(self.groups, self._spans):
            if table:
                self.trace.write_row(topic, ns, vals[a:b])
            else:
                self.trace.write(topic, t, dict(zip(vars_, vals[a:b])))
        return self._grouped(vals)

    def record_rows(self, times_s: np.ndarray, rows: np.ndarray) -> None:
        """Write k recorded steps at once: `times_s` (k,) simulation times [s], `rows` (k, len(names)) float64
        in the order of `names` (what a compiled stepping loop samples). Needs `takes_rows`."""
        if not self.takes_rows:
            json_only = [topic for topic, *_, table in self._spans if not table]
            raise ValueError(f"outputs of {', '.join(json_only)} are not all scalars a float64 holds exactly "
                             f"(Real, Integer, Boolean): record them with record(t)")
        rows = np.asarray(rows, dtype=np.float64)
        ns = sim_times_ns(np.asarray(times_s, dtype=np.float64))
        if rows.shape != (len(ns), len(self.names)):
            raise ValueError(f"rows must have shape ({len(ns)}, {len(self.names)}) for {len(ns)} times, "
                             f"got {rows.shape}")
        write_steps = getattr(self.trace, "write_table_rows", None)
        if write_steps is not None:  # every component's message of a step in turn, as record(t) writes them
            write_steps(self._topics, ns, rows)
            return
        for topic, a, b, _ in self._spans:
            self.trace.write_rows(topic, ns, rows[:, a:b])

    def values_from_row(self, row: np.ndarray) -> dict[str, dict[str, Any]]:
        """What `record` returns, from one row of `record_rows` (Integer as int, Boolean as bool): for `scene`."""
        vals = (row if type(row) is np.ndarray and row.dtype == np.float64 else np.asarray(row, np.float64)).tolist()
        if len(vals) != len(self.names):
            raise ValueError(f"a row has {len(self.names)} values, got {len(vals)}")
        return self._grouped(self._typed(vals))

    def scene(self, t: float, values: dict[str, dict[str, Any]]) -> None:
        vehicles = []
        for cname, (x, fx, ox), (y, fy, oy), (psi, fp, op), color, size, shape in self._vehicles:
            payload = values.get(cname)
            if payload is not None:
                heading = _in_role(payload[psi], fp, op) if psi else 0.0
                vehicles.append(Vehicle(cname, _in_role(payload[x], fx, ox), _in_role(payload[y], fy, oy), heading,
                                        color, 0.0, size, shape))
        if vehicles:
            self.trace.vehicle_scene(t, vehicles)  # what scene_update of their vehicle_entity writes

    def scene_from_row(self, t: float, row: np.ndarray) -> None:
        """`scene(t, values_from_row(row))`, the same message, without building the values of every output:
        the vehicles' poses taken from the row and rendered by the scene prepared for this recorder."""
        if not self._scene_vehicles:
            return
        poses = self._pose_values(row)
        if self._scene is not None:
            self.trace.posed_scene(t, self._scene, poses)
            return
        each = iter(poses)
        self.trace.vehicle_scene(t, [Vehicle(v.entity_id, x, y, heading, *v[4:])
                                     for v, x, y, heading in zip(self._scene_vehicles, each, each, each)])

    def scenes_from_rows(self, times_s: np.ndarray, rows: np.ndarray) -> None:
        """`scene_from_row` of each of k rows (k, len(names)) at its time (k,) [s], the same messages, at once."""
        if not self._scene_vehicles or not len(times_s):
            return
        writer = getattr(self.trace, "posed_scenes", None)
        if self._scene is None or writer is None:
            for t, row in zip(np.asarray(times_s, np.float64).tolist(), rows):
                self.scene_from_row(t, row)
            return
        poses = np.asarray(rows, dtype=np.float64)[:, self._pose_take]
        if not self._plain_poses:
            for k, (factor, offset) in enumerate(self._pose_units):
                if not (factor == 1.0 and offset == 0.0):  # as _in_role: identity untouched (-0.0 stays)
                    poses[:, k] = factor * poses[:, k] + offset
        poses[:, self._no_heading] = 0.0
        writer(np.asarray(times_s, np.float64), self._scene, poses)

    def _pose_values(self, row: np.ndarray) -> list[float]:
        """x, y, heading of every vehicle, flat, in the role's units (m, rad), from one row of `record_rows`."""
        picked = np.asarray(row, dtype=np.float64)[self._pose_take].tolist()
        if not self._plain_poses:
            picked = [_in_role(value, factor, offset) for value, (factor, offset) in zip(picked, self._pose_units)]
        for k in self._no_heading:
            picked[k] = 0.0  # a vehicle without a heading output points along +x
        return picked


def _body(role: str | None) -> tuple[tuple[float, float, float], str]:
    """A vehicle's size [m] and shape in the scene: a USV's hull, a UAV's sphere."""
    return ((40.0, 16.0, 8.0), "cube") if role == "usv" else ((60.0, 60.0, 10.0), "sphere")


def _in_role(value: float, factor: float, offset: float) -> float:
    # identity untouched, so a shipped FMU's scene is the same bytes as ever (even -0.0)
    return value if factor == 1.0 and offset == 0.0 else factor * value + offset


Pose = tuple[tuple[str, float, float], tuple[str, float, float], tuple[str | None, float, float]]


def _pose_outputs(comp: Any) -> Pose | None:
    """A vehicle's position and heading outputs by the FMU's own names (a partner FMU's aliases applied),
    each with the (factor, offset) taking it to the role's unit, metres and radians (orchestrator.units:
    the FMU's unit, else the scenario's `units`, else taken as the role's)."""
    outputs = {v.name: v for v in comp.info.outputs()}
    x, y = comp.fmu_name("x"), comp.fmu_name("y")
    if x not in outputs or y not in outputs:
        return None
    psi = next((comp.fmu_name(n) for n in ("psi", "cog") if comp.fmu_name(n) in outputs), None)
    declared = getattr(comp.spec, "units", {})  # a scenario's component declares them; a bare spec none
    try:
        (fx, ox), (fy, oy) = (units.conversion(comp.info, v, "m", declared) for v in (x, y))
        fp, op = units.conversion(comp.info, psi, "rad", declared) if psi else units.IDENTITY
    except units.UnitError:  # a position that is no length (a run the scenario did not check): no pose
        return None
    return (x, fx, ox), (y, fy, oy), (psi, fp, op)


def _describe(v: Any) -> str:
    return f"{v.description} [{v.unit}]" if v.unit else v.description
