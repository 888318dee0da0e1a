"""Run and training traces read into tidy numpy arrays, metadata and metrics: what the figures draw.

Everything goes through :func:`orchestrator.trace.read_trace`. A trace cut short still loads: whatever
is missing (a topic, a metadata record, the metrics written at the end) is simply absent here, and the
figures leave it out.
"""
from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from seaair.orchestrator.envs.settings import SETTINGS_OF_KIND, CommonSettings, RendezvousSettings
from seaair.orchestrator.fmu import FmuError
from seaair.orchestrator.roles import ROLES, role_of
from seaair.orchestrator.trace import Trace, TraceError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .eddy_field import EddyField, locate_fmu, probe_names

TRAINING_METADATA = "seaair.training"
TRAIN_EPISODE, TRAIN_UPDATE, TRAIN_EVAL = "/train/episode", "/train/update", "/train/eval"
TRAIN_EVAL_REWARDS = "/train/eval_rewards"
_UNIT_RE = re.compile(r"\[([^\]]+)\]\s*$")
_LENGTH_UNITS = {"m": 1.0, "km": 1000.0}
# The field is the run's own FMU at the run's times, so it gives back what the run recorded at the
# vehicles to rounding; more than this [degC] means it is not the run's field (other parameters).
FIELD_CHECK_TOL = 1e-9


def trace_kind(trace: Trace) -> str:
    """"training" for a training trace (its metadata or /train/* topics), else "run"."""
    if TRAINING_METADATA in trace.metadata or any(t.startswith("/train/") for t in trace.topics):
        return "training"
    return "run"


def _loads(text: str | None, default: Any) -> Any:
    if text is None:
        return default
    try:
        return json.loads(text)
    except ValueError:
        return default


def columns(trace: Trace, topic: str, fields: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """``time`` and float columns (NaN for null or absent) of a topic's scalar fields, by ``Trace.table``:
    only ``fields`` when given, so that a reader with a columnar path decodes no more than a page draws.
    Fields the schema lists but no message carries (a trace cut short) are simply absent."""
    try:
        table = trace.table(topic, fields)
    except TraceError:  # a listed field that no message has: take what there is
        table = trace.table(topic)
        if fields is not None:
            table = {k: v for k, v in table.items() if k == "time" or k in fields}
    return {name: np.asarray(values, dtype=float) for name, values in table.items()}


def _columns(payloads: list[tuple[float, dict[str, Any]]], keep_null: bool = False) -> dict[str, np.ndarray]:
    """Numeric columns of a list of (time, payload): nested dicts flattened with dots, NaN where absent;
    ``keep_null`` keeps a field that is null throughout (an evaluation whose USV never acquired its
    isotherm has no cross-track error, and its table row should say so)."""
    flat_rows = []
    names: dict[str, None] = {}
    for _, payload in payloads:
        flat = _flatten(payload)
        flat_rows.append(flat)
        for key, value in flat.items():
            if isinstance(value, (bool, int, float)) or value is None:
                names[key] = None
    out: dict[str, np.ndarray] = {"time": np.array([t for t, _ in payloads], dtype=float)}
    for name in names:
        values = [row.get(name) for row in flat_rows]
        if not any(isinstance(v, (bool, int, float)) for v in values) and not (
                keep_null and all(v is None for v in values)):
            continue
        out[name] = np.array([float(v) if isinstance(v, (bool, int, float)) else math.nan for v in values])
    return out


def _flatten(payload: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in payload.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            flat.update(_flatten(value, name))
        else:
            flat[name] = value
    return flat


# --- run traces -----------------------------------------------------------------------------------


# What the pages draw of each vehicle role (our names): only these columns of its topic are decoded.
DRAWN = {"usv": ("x", "y", "psi", "r", "U", "sog", "soc"),
         "uav": ("x", "y", "V", "distance", "range_left", "energy_used", "soc", "phase")}


@dataclass
class Vehicle:
    """One vehicle's outputs under our variable names; ``x``/``y`` always in metres."""

    name: str
    role: str  # "usv" or "uav"
    data: dict[str, np.ndarray]
    probe: str | None = None  # its probe on the eddy, e.g. "probe[1]"
    target_T: float | None = None  # mission 1/2: the isotherm it follows [degC]
    direction: str | None = None  # "ccw" or "cw"

    @property
    def t(self) -> np.ndarray:
        return self.data["time"]

    def has(self, name: str) -> bool:
        return name in self.data and bool(np.isfinite(self.data[name]).any())

    def at(self, t: float) -> tuple[float, float]:
        """Position [m] at time t (interpolated between recorded steps)."""
        return float(np.interp(t, self.t, self.data["x"])), float(np.interp(t, self.t, self.data["y"]))


@dataclass
class EddyInfo:
    name: str
    data: dict[str, np.ndarray]  # time, centre_x, centre_y, <probe>.T, <probe>.T_true
    field: EddyField | None  # only for our Eddy model, by its FMU, checked against the trace
    field_note: str  # why there is no field, or how it was checked


@dataclass
class RunData:
    path: Path
    complete: bool
    problem: str | None
    scenario_name: str
    description: str | None
    resolved: dict[str, Any]
    fmus: dict[str, dict[str, Any]]
    versions: dict[str, str]
    seeds: dict[str, str]
    invocation: dict[str, str]
    run_info: dict[str, str]
    trace_info: dict[str, str]
    attachments: list[str]
    eddy: EddyInfo | None
    usvs: list[Vehicle]
    uavs: list[Vehicle]
    others: list[str]  # components with outputs that play no role we draw
    agents: dict[str, dict[str, np.ndarray]]
    metrics: dict[str, dict[str, Any]]  # agent name or "all" -> the episode's metrics
    events: list[dict[str, Any]]
    t_end: float
    notes: list[str] = field(default_factory=list)  # what could not be read, said on the title page

    @property
    def mission(self) -> dict[str, Any]:
        mission = self.resolved.get("mission")
        return mission if isinstance(mission, dict) else {}

    @property
    def kind(self) -> str | None:
        """"isotherm" (mission 1), "rendezvous" (mission 2) or None for a plain run."""
        if not self.agents and not self.metrics:
            return None
        kind = self.mission.get("kind", CommonSettings.kind)
        if kind in ("isotherm", "rendezvous"):
            return kind
        return "rendezvous" if self.uavs else "isotherm"

    @property
    def policy(self) -> str | None:
        return self.invocation.get("policy")

    @property
    def vehicles(self) -> list[Vehicle]:
        return self.usvs + self.uavs

    def events_named(self, *names: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e.get("name") in names]

    def link_windows(self) -> dict[str, list[tuple[float, float]]]:
        """Per USV, the radio link's (start, end) times: link_start to link_end or data_read."""
        windows: dict[str, list[tuple[float, float]]] = {}
        open_at: dict[str, float] = {}
        for e in self.events:
            agent = str(e.get("fields", {}).get("agent", ""))
            t = float(e.get("time", 0.0))
            if e.get("name") == "link_start":
                open_at[agent] = t
            elif e.get("name") in ("link_end", "data_read") and agent in open_at:
                windows.setdefault(agent, []).append((open_at.pop(agent), t))
        for agent, t0 in open_at.items():
            windows.setdefault(agent, []).append((t0, self.t_end))
        return windows

    @property
    def is_fleet(self) -> bool:
        """A fleet's run (orchestrator/envs/fleet.py, or a system of several UAVs): its pages colour the
        vehicles by UAV and summarise the USVs, instead of one line and one legend entry per vehicle."""
        return self.mission.get("kind") == "fleet" or len(self.uavs) > 1

    def read_by(self) -> dict[str, str]:
        """USV -> the UAV whose radio completed its read: the data_read event's ``uav`` (the only UAV of a
        run with one), else the episode metrics' ``read_by``; a USV never read is absent."""
        only = self.uavs[0].name if len(self.uavs) == 1 else None
        out: dict[str, str] = {}
        for e in self.events_named("data_read"):
            f = e.get("fields", {})
            uav = f.get("uav", only)
            if uav is not None:
                out.setdefault(str(f.get("agent", "")), str(uav))
        recorded = self.metrics.get("all", {}).get("read_by")
        if isinstance(recorded, dict):
            for usv, uav in recorded.items():
                if isinstance(uav, str):
                    out.setdefault(str(usv), uav)
        return out

    def uav_link_windows(self) -> list[tuple[str, str, float, float, bool]]:
        """Every radio link as (USV, UAV, start, end, read): from link_start to link_end or data_read (read:
        it ended with all the USV's data read), or to the trace's end; in the order the links started."""
        only = self.uavs[0].name if len(self.uavs) == 1 else ""
        out: list[tuple[str, str, float, float, bool]] = []
        open_at: dict[tuple[str, str], int] = {}
        for e in self.events:
            name = e.get("name")
            if name not in ("link_start", "link_end", "data_read"):
                continue
            f = e.get("fields", {})
            key = (str(f.get("agent", "")), str(f.get("uav", only)))
            t = float(e.get("time", 0.0))
            if name == "link_start":
                open_at[key] = len(out)
                out.append((*key, t, self.t_end, False))
            elif key in open_at:
                k = open_at.pop(key)
                out[k] = (*key, out[k][2], t, name == "data_read")
        return out

    def read_times(self) -> dict[str, float]:
        """USV -> the time all its data had been read by the UAV."""
        out = {}
        for e in self.events_named("data_read"):
            agent = str(e.get("fields", {}).get("agent", ""))
            out.setdefault(agent, float(e.get("time", 0.0)))
        return out

    @cached_property
    def applied(self) -> dict[str, Any]:
        """The mission settings as the run's env applied them, from its start event (the scenario's, a trained
        policy's own, the episode's draws); {} for a plain run and for traces written before it was recorded."""
        start = self.events_named("start")
        applied = start[0].get("fields", {}).get("mission_settings") if start else None
        return applied if isinstance(applied, dict) else {}

    def applied_otherwise(self) -> dict[str, Any]:
        """The applied settings that are not what the scenario's [mission] block (or, for a key it leaves out,
        the settings' default) says."""
        defaults = SETTINGS_OF_KIND.get(self.applied.get("kind"), CommonSettings)
        return {k: v for k, v in self.applied.items() if v != self.mission.get(k, getattr(defaults, k, None))}

    def setting(self, key: str, settings: type[CommonSettings] = CommonSettings) -> Any:
        """A mission setting as the run had it: as applied (`applied`), else the scenario's [mission] value, else
        the default of the settings class that defines it (orchestrator/envs/settings.py)."""
        return self.applied.get(key, self.mission.get(key, getattr(settings, key)))

    def d_max(self) -> float:
        value = self.setting("d_max", RendezvousSettings)
        return float(value) if isinstance(value, (int, float)) else float(RendezvousSettings.d_max)

    def tolerance(self) -> float | None:
        value = self.setting("tolerance_m")
        return float(value) if isinstance(value, (int, float)) else None


def _role(name: str, spec: Any) -> str | None:
    """The role the resolved scenario recorded for the component; for a trace that records none (made
    before roles were recorded, or a component outside the scenario), the shipped systems' naming."""
    if isinstance(spec, dict) and "role" in spec:
        role = spec["role"]
        return role if role in ROLES else None
    return role_of(name)


def _outputs(trace: Trace, topic: str) -> dict[str, str]:
    """Output name -> unit, from the topic's JSON Schema (descriptions end in "[unit]")."""
    try:
        props = trace.json_schema(topic).get("properties", {})
    except Exception:  # a schema that is not JSON: take the names from the messages
        props = {}
    out = {}
    for name, spec in props.items():
        match = _UNIT_RE.search(str(spec.get("description", ""))) if isinstance(spec, dict) else None
        out[name] = match.group(1) if match else ""
    return out


def _per_usv(value: Any, index: int) -> Any:
    if isinstance(value, list):
        return value[index] if index < len(value) else None
    return value


def _aliases(spec: Any) -> dict[str, str]:
    aliases = spec.get("aliases") if isinstance(spec, dict) else None
    return {str(k): str(v) for k, v in aliases.items()} if isinstance(aliases, dict) else {}


def _probe_inputs(eddy_outputs: set[str]) -> dict[str, str]:
    """The eddy's probe x inputs -> their probe ("probe[1].x" -> "probe[1]"), by the eddy role's contract,
    for every probe the eddy has: the trace's schema of its topic lists each probe's T_true."""
    out: dict[str, str] = {}
    i = 1
    while (names := probe_names(i))["T_true"] in eddy_outputs:
        out[names["x"]] = names["x"].rpartition(".")[0]
        i += 1
    return out


def _probe_of(vehicle: str, vehicle_aliases: dict[str, str], eddy: str, eddy_aliases: dict[str, str],
              probe_inputs: dict[str, str], connections: list[Any]) -> str | None:
    """The eddy probe a vehicle's position drives: the recorded connection from the vehicle's x to a
    probe's x input. Connectors may be spelled by our names or by the FMUs' (aliases)."""
    vehicle_ours = {fmu: our for our, fmu in vehicle_aliases.items()}
    eddy_ours = {fmu: our for our, fmu in eddy_aliases.items()}
    for conn in connections:
        if not (isinstance(conn, list) and len(conn) >= 2):
            continue
        src, _, src_var = str(conn[0]).partition(".")
        dst, _, dst_var = str(conn[1]).partition(".")
        if src == vehicle and dst == eddy and vehicle_ours.get(src_var, src_var) == "x":
            probe = probe_inputs.get(eddy_ours.get(dst_var, dst_var))
            if probe is not None:
                return probe
    return None


def _our_eddy(fmu: dict[str, Any], spec: Any) -> bool:
    # Only our own model is known to be a pure function of time and position (fmus/eddy/eddy.c), which
    # is what lets its FMU be evaluated at any time without replaying the run.
    return (fmu.get("model") in ("Eddy", "Eddy128") and str(fmu.get("generation_tool", "")).startswith("seaair")
            and not _aliases(spec))


def _local(problem: str | None, path: Path) -> str | None:
    """The reader's sentence with the file's name instead of its full path, so that a report does not
    depend on where the trace happens to lie (same trace, same bytes)."""
    return problem.replace(str(path), path.name) if problem else problem


def nothing_readable(trace: Trace) -> bool:
    """True for a trace cut so early that neither metadata nor topics survived."""
    return not trace.topics and not trace.metadata


def load_run(trace: Trace) -> RunData:
    """Read a run trace (plain or mission) into :class:`RunData`."""
    meta = trace.metadata
    notes: list[str] = []
    scenario_meta = meta.get("seaair.scenario", {})
    resolved = _loads(scenario_meta.get("resolved"), {})
    if not scenario_meta:
        notes.append("the trace has no scenario record (seaair.scenario)")
    fmus = {name: _loads(text, {"raw": text}) for name, text in meta.get("seaair.fmus", {}).items()}
    components = resolved.get("components", {}) if isinstance(resolved.get("components"), dict) else {}
    description = None
    for name, data in trace.attachments.items():
        if name.endswith(".toml"):
            try:
                description = tomllib.loads(data.decode("utf-8")).get("description")
            except (UnicodeDecodeError, tomllib.TOMLDecodeError):
                pass
    fmu_topics = [t[len("/fmu/"):] for t in trace.topics if t.startswith("/fmu/")]
    names = list(dict.fromkeys(list(components) + fmu_topics))
    roles = {n: _role(n, components.get(n)) for n in names}
    mission = resolved.get("mission") if isinstance(resolved.get("mission"), dict) else {}
    connections = resolved.get("connections", []) if isinstance(resolved.get("connections"), list) else []
    eddy_name = next((n for n in names if roles[n] == "eddy"), None)
    eddy_aliases = _aliases(components.get(eddy_name))
    eddy_ours = {fmu: our for our, fmu in eddy_aliases.items()}
    probe_inputs = _probe_inputs({eddy_ours.get(n, n) for n in _outputs(trace, f"/fmu/{eddy_name}")}
                                 if eddy_name else set())

    usvs: list[Vehicle] = []
    uavs: list[Vehicle] = []
    others: list[str] = []
    for name in fmu_topics:
        role = roles.get(name)
        if role not in ("usv", "uav"):
            if role != "eddy":
                others.append(name)
            continue
        aliases = _aliases(components.get(name))
        ours = {fmu_name: our for our, fmu_name in aliases.items()}
        units = _outputs(trace, f"/fmu/{name}")
        wanted = [aliases.get(our, our) for our in DRAWN[role]]
        table = columns(trace, f"/fmu/{name}", [f for f in wanted if f in units] if units else None)
        data = {"time": table["time"]}
        for col, values in table.items():
            if col == "time":
                continue
            our = ours.get(col, col)
            values = np.asarray(values, dtype=float)
            if our in ("x", "y"):
                values = values * _LENGTH_UNITS.get(units.get(col, "m"), 1.0)
            data[our] = values
        if "x" not in data or "y" not in data:
            notes.append(f"{name} reports no position (x, y)")
            continue
        if not data["time"].size:
            notes.append(f"{name} has no recorded outputs")
            continue
        probe = (_probe_of(name, aliases, eddy_name, eddy_aliases, probe_inputs, connections)
                 if eddy_name else None)
        vehicle = Vehicle(name, role, data, probe)
        (usvs if role == "usv" else uavs).append(vehicle)

    eddy = _load_eddy(trace, eddy_name, fmus, resolved, usvs + uavs, notes) if eddy_name else None
    agents = {}
    for topic in trace.topics:
        if topic.startswith("/agents/"):
            agents[topic[len("/agents/"):]] = columns(trace, topic)
    metrics: dict[str, dict[str, Any]] = {}
    if "/mission/metrics" in trace.topics:
        for _, payload in trace.messages("/mission/metrics"):
            payload = dict(payload)
            metrics[str(payload.pop("agent", "all"))] = payload
    events = trace.events()
    ends = [v.t[-1] for v in usvs + uavs if v.t.size]
    ends += [float(e.get("time", 0.0)) for e in events]
    complete, problem = trace.complete, _local(trace.problem, trace.path)
    if "seaair.run" not in meta:
        notes.append("the run did not record its end (no seaair.run metadata)")
    run = RunData(
        path=trace.path, complete=complete, problem=problem,
        scenario_name=scenario_meta.get("name", resolved.get("name", "(unknown scenario)")),
        description=description, resolved=resolved, fmus=fmus,
        versions=dict(meta.get("seaair.versions", {})), seeds=dict(meta.get("seaair.seeds", {})),
        invocation=dict(meta.get("seaair.invocation", {})), run_info=dict(meta.get("seaair.run", {})),
        trace_info=dict(meta.get("seaair.trace", {})), attachments=sorted(trace.attachments),
        eddy=eddy, usvs=usvs, uavs=uavs, others=others, agents=agents, metrics=metrics, events=events,
        t_end=max(ends) if ends else 0.0, notes=notes,
    )
    # A mission's environment applied the settings' defaults to what its [mission] block leaves out; a
    # plain run had no environment, so only what the block says.
    applied = run.kind is not None
    direction = run.setting("direction") if applied else mission.get("direction")
    targets = run.setting("T_target") if applied else mission.get("T_target")
    for i, usv in enumerate(usvs):
        usv.direction = _per_usv(direction, i)
        target = _per_usv(targets, i)
        if isinstance(target, (int, float)):
            usv.target_T = float(target)
        elif target == "start" and eddy is not None and usv.probe and f"{usv.probe}.T_true" in eddy.data:
            values = eddy.data[f"{usv.probe}.T_true"]
            usv.target_T = float(values[0]) if values.size else None
    return run


def _load_eddy(trace: Trace, name: str, fmus: dict[str, Any], resolved: dict[str, Any],
               vehicles: list[Vehicle], notes: list[str]) -> EddyInfo | None:
    topic = f"/fmu/{name}"
    if topic not in trace.topics:
        return None
    available = _outputs(trace, topic)
    components = resolved.get("components") if isinstance(resolved.get("components"), dict) else {}
    spec = components.get(name, {})
    aliases = _aliases(spec)
    wanted = {our: aliases.get(our, our) for our in ("centre_x", "centre_y")}
    for v in vehicles:
        if v.probe:
            for q in ("T", "T_true"):
                wanted[f"{v.probe}.{q}"] = aliases.get(f"{v.probe}.{q}", f"{v.probe}.{q}")
    present = {our: fmu for our, fmu in wanted.items() if fmu in available} if available else wanted
    table = columns(trace, topic, list(present.values()))
    data = {"time": table["time"]}
    for our, fmu_name in present.items():
        if fmu_name in table:
            data[our] = np.asarray(table[fmu_name], dtype=float)
    fld, note = None, ""
    fmu = fmus.get(name, {})
    if _our_eddy(fmu, spec):
        fld, note = _open_field(name, fmu, resolved, data)
        if fld is not None:
            fld, note = _check_field(fld, note, data, vehicles)
        if fld is None:  # the reason on the title page, where it has room; the maps only say so
            notes.append(note)
            note = ("the field is not drawn (the title page says why): the maps show the temperature measured "
                    "at the vehicles")
    else:
        model = fmu.get("model", "unknown model")
        note = (f"{name} is not our Eddy model ({model}), so its field is not evaluated: "
                "the maps show the temperature it reported at the vehicles")
    return EddyInfo(name, data, fld, note)


def _open_field(name: str, identity: dict[str, Any], resolved: dict[str, Any], eddy: dict[str, np.ndarray]
                ) -> tuple[EddyField | None, str]:
    """The run's Eddy FMU, set up as the run had it; (None, why) when the file is not at hand."""
    info, where = locate_fmu(name, identity, resolved)
    if info is None:
        return None, f"the field of {name} is not drawn, since its FMU is not at hand: {where}"
    components = resolved.get("components")
    spec = components.get(name, {}) if isinstance(components, dict) else {}
    params = spec.get("parameters") if isinstance(spec.get("parameters"), dict) else {}
    step = resolved.get("step_size")
    decimation = spec.get("decimation", 1)
    try:
        fld = EddyField(info, name, params, step_size=float(step) if isinstance(step, (int, float)) else None,
                        decimation=decimation if isinstance(decimation, int) else 1,
                        start_time=float(eddy["time"][0]) if eddy["time"].size else 0.0)
    except (FmuError, ValueError, KeyError) as exc:
        return None, f"the field of {name} is not drawn, since its FMU ({info.path.name}) failed: {exc}"
    return fld, f"field evaluated by the run's Eddy FMU ({where})"


def _check_field(fld: EddyField, note: str, eddy: dict[str, np.ndarray], vehicles: list[Vehicle]
                 ) -> tuple[EddyField | None, str]:
    """Keep the field only if it gives back the true temperatures the run's FMU reported at the vehicles
    (the scenario's parameters may not be all the run set, e.g. a trace written by other code)."""
    t_eddy = eddy["time"]
    probed = [(v, eddy[f"{v.probe}.T_true"]) for v in vehicles
              if v.probe and f"{v.probe}.T_true" in eddy and v.t.size]
    if not probed or not t_eddy.size:
        return fld, note
    n = min([t_eddy.size] + [v.t.size for v, _ in probed])
    worst, checked = 0.0, set()
    try:
        for k in np.unique(np.linspace(0, n - 1, 50).astype(int)):
            # Both are recorded at the same communication points, where the probe sits at the vehicle.
            at = [(v, column) for v, column in probed if np.isclose(v.t[k], t_eddy[k])]
            if not at:
                continue
            model = fld.temperature(np.array([v.data["x"][k] for v, _ in at]),
                                    np.array([v.data["y"][k] for v, _ in at]), float(t_eddy[k]))
            err = np.abs(model - np.array([column[k] for _, column in at]))
            if np.isfinite(err).any():
                worst = max(worst, float(np.nanmax(err)))
                checked.update(v.name for v, _ in at)
    except FmuError as exc:
        fld.close()
        return None, f"the eddy field is not drawn, since its FMU failed: {exc}"
    if worst > FIELD_CHECK_TOL:
        fld.close()
        return None, (f"the eddy field is not drawn: the Eddy FMU with the scenario's parameters differs from "
                      f"the trace's true temperatures by up to {worst:.3g} degC")
    if checked:
        note += f", matching the trace's true temperatures at {len(checked)} vehicle{'s' * (len(checked) > 1)}"
    return fld, note


# --- training traces ------------------------------------------------------------------------------


@dataclass
class TrainingData:
    path: Path
    complete: bool
    problem: str | None
    algo: str
    preset: str
    config: dict[str, Any]
    scenario_name: str | None
    versions: dict[str, str]
    run_info: dict[str, str]
    episodes: dict[str, dict[str, np.ndarray]]  # agent ("" when not per agent) -> episode columns
    updates: dict[str, dict[str, np.ndarray]]  # agent ("" when not per agent) -> update columns
    evals: dict[str, np.ndarray]  # "episode" and one column per metric
    # training episode -> (decision period [s], reward per decision of its first evaluation episode)
    eval_rewards: dict[int, tuple[float, np.ndarray]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _group_by_agent(trace: Trace, topic: str) -> dict[str, dict[str, np.ndarray]]:
    if topic not in trace.topics:
        return {}
    groups: dict[str, list[tuple[float, dict[str, Any]]]] = {}
    for t, payload in trace.messages(topic):
        groups.setdefault(str(payload.get("agent", "")), []).append((t, payload))
    return {agent: _columns(rows) for agent, rows in sorted(groups.items())}


def load_training(trace: Trace) -> TrainingData:
    """Read a training trace (DDPG / MADDPG) into :class:`TrainingData`."""
    meta = trace.metadata
    training = meta.get(TRAINING_METADATA, {})
    config = _loads(training.get("config"), {})
    if not isinstance(config, dict):
        config = {"config": config}
    notes = [] if training else ["the trace has no training record (seaair.training)"]
    evals: dict[str, np.ndarray] = {}
    if TRAIN_EVAL in trace.topics:
        rows = list(trace.messages(TRAIN_EVAL))
        cols = _columns(rows, keep_null=True)
        # Eval messages carry their metrics either at the top level or in a "metrics" object.
        evals = {k[len("metrics."):] if k.startswith("metrics.") else k: v for k, v in cols.items()}
        evals.pop("time", None)
    eval_rewards = {}
    if TRAIN_EVAL_REWARDS in trace.topics:
        for _, p in trace.messages(TRAIN_EVAL_REWARDS):
            eval_rewards[int(p["episode"])] = (float(p.get("control_period_s", 1.0)),
                                               np.asarray(p.get("reward", []), dtype=float))
    scenario = meta.get("seaair.scenario", {}).get("name") or training.get("scenario") or config.get("scenario")
    return TrainingData(
        path=trace.path, complete=trace.complete, problem=_local(trace.problem, trace.path),
        algo=str(training.get("algo", config.get("algo", "?"))), preset=str(training.get("preset", "")),
        config=config, scenario_name=str(scenario) if scenario else None,
        versions=dict(meta.get("seaair.versions", {})), run_info=dict(meta.get("seaair.run", {})),
        episodes=_group_by_agent(trace, TRAIN_EPISODE), updates=_group_by_agent(trace, TRAIN_UPDATE),
        evals=evals, eval_rewards=eval_rewards, notes=notes,
    )
