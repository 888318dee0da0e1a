"""What every run records in its MCAP trace: metadata (the resolved scenario, every FMU's identity,
seeds, versions), the scenario and system files as attachments, every component's outputs on
`/fmu/<component>`, and a Foxglove scene of the vehicles."""
from __future__ import annotations

import json
import platform
from collections.abc import Callable
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from . import units
from .master import Master
from .scenario import DEFAULT_START_TIME, Scenario
from .trace import TraceWriter, parse_start_time, vehicle_entity

VEHICLE_COLORS = {"usv": (0.1, 0.45, 0.85, 1.0), "uav": (0.9, 0.3, 0.1, 1.0)}
PACKAGES = ("seaair", "fmpy", "numpy", "mcap", "torch", "pettingzoo", "gymnasium")


def versions() -> dict[str, str]:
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


class OutputRecorder:
    """Writes every output of every component, one message per component per recorded step."""

    def __init__(self, trace: TraceWriter, master: Master, roles: dict[str, str] | None = None):
        self.trace, self.master = trace, master
        self.roles = roles or {}
        self.groups: list[tuple[str, list[str]]] = []
        names: list[str] = []
        for cname, comp in master.components.items():
            outs = comp.info.outputs()
            if not outs:
                continue
            schema = {
                "type": "object",
                "title": f"Outputs of {cname} ({comp.info.model_name})",
                "properties": {v.name: _schema(v) for v in outs},
            }
            trace.add_channel(f"/fmu/{cname}", f"seaair.fmu.{comp.info.model_name}", schema)
            self.groups.append((cname, [v.name for v in outs]))
            names += [f"{cname}.{v.name}" for v in outs]
        # exact values: an Int64 or UInt64 is not rounded through a float64, arrays come as lists
        self.reader = master.value_reader(names)
        self._binary = any(master.components[n.partition(".")[0]].variable(n.partition(".")[2]).kind == "binary"
                           for n in names)
        self._poses = {c: p for c in master.components if self.roles.get(c) in VEHICLE_COLORS
                       and (p := _pose_outputs(master.components[c])) is not None}

    def values(self) -> dict[str, dict[str, Any]]:
        vals = self.reader.read()
        if self._binary:
            vals = [_payload_value(x) for x in vals]
        out, i = {}, 0
        for cname, vars_ in self.groups:
            out[cname] = dict(zip(vars_, vals[i:i + len(vars_)]))
            i += len(vars_)
        return out

    def record(self, t: float) -> dict[str, dict[str, Any]]:
        values = self.values()
        for cname, payload in values.items():
            self.trace.write(f"/fmu/{cname}", t, payload)
        return values

    def scene(self, t: float, values: dict[str, dict[str, Any]]) -> None:
        entities = []
        for cname, payload in values.items():
            role, pose = self.roles.get(cname), self._poses.get(cname)
            if pose is not None:
                (x, fx, ox), (y, fy, oy), (psi, fp, op) = pose
                heading = _in_role(payload[psi], fp, op) if psi else 0.0
                size = (40.0, 16.0, 8.0) if role == "usv" else (60.0, 60.0, 10.0)
                entities.append(vehicle_entity(cname, _in_role(payload[x], fx, ox), _in_role(payload[y], fy, oy),
                                               heading, VEHICLE_COLORS[role], size=size,
                                               shape="cube" if role == "usv" else "sphere"))
        if entities:
            self.trace.scene_update(t, entities)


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
