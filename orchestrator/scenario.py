"""Scenarios: a TOML file naming a system (.ssd), parameter overrides, component swaps, step size,
duration, seed and a mission block, validated and resolved into what the master runs.

    name = "isotherm-paper"
    system = "systems/isotherm.ssd"       # relative to the scenario file
    seed = 1
    step_size = 0.1                       # communication step [s]
    duration = 600.0                      # [s]
    start_time = "2026-01-01T00:00:00Z"   # UTC origin of the trace's log time

    [parameters]
    "eddy.noise_std" = 0.707

    [components.usv_1]                    # swap in a partner FMU, map its names, pin its hash
    source = "partner/usv.fmu"
    aliases = { x = "pos_x" }
    units = { hdg = "deg" }               # units the FMU does not declare, by the FMU's names
    sha256 = "..."

    [mission]                             # read by orchestrator.envs
    kind = "isotherm"

Values the scenario gives for a role's variables (parameters by our names) are in the role's units
(orchestrator.roles); the master gets them in the FMU's (orchestrator.units). Every error names the file, the
key and what was expected. The file's shape (keys, types) is declared in
orchestrator.scenario_schema, which also exports it as JSON Schema; this module checks what needs the system
file and the FMUs: files exist, pinned hashes, role contracts, parameters against the FMU's variables.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .fmu import FmuInfo, describe, file_sha256
from .master import ComponentSpec, Master
from .roles import check_role, contract, role_of, role_unit
from .scenario_schema import (
    DEFAULT_START_TIME,
    NAME_PATTERN,
    TABLES,
    ComponentTable,
    ScenarioError,
    ScenarioFile,
    expected_error,
    unknown_key_error,
    validate,
)
from .ssp import Connection, SspError, System, read_ssd
from .units import IDENTITY, UnitAssumedWarning, UnitError, between, conversion, variable_unit

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"


@dataclass
class ScenarioComponent(ComponentSpec):
    """A component as the scenario resolves it: the master's spec (`parameters` in the FMU's units), the
    scenario's unit declarations (the FMU's variable name -> unit) and its parameters as the scenario gives
    them (`given`, in the role's units)."""

    units: dict[str, str] = field(default_factory=dict)
    given: dict[str, float | int | bool] = field(default_factory=dict)


@dataclass
class Scenario:
    name: str
    path: Path | None
    description: str
    system_path: Path
    components: list[ComponentSpec]
    connections: list[Connection]
    roles: dict[str, str]
    seed: int
    step_size: float
    duration: float
    start_time: str
    algorithm: str
    mission: dict[str, Any]
    trace: dict[str, Any]
    raw: dict[str, Any] = field(repr=False)
    dropped: list[str] = field(default_factory=list)
    pins: dict[str, str] = field(default_factory=dict)  # component -> the sha256 its [components.X] table pins

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.step_size))

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def parameter(self, component: str, name: str, fallback: Any = None) -> Any:
        """A component's parameter as the run will see it, in its role's unit: the scenario's value, else the
        FMU's start value (through the component's aliases, converted), else `fallback` (for a partner FMU
        without that parameter)."""
        spec = self.component(component)
        given = getattr(spec, "given", spec.parameters)
        if name in given:
            return given[name]
        var = describe(spec.path).variables.get(spec.aliases.get(name, name))
        if var is None or var.start is None:
            return fallback
        f, o = self.unit_conversion(component, name) or IDENTITY
        return var.start if (f, o) == IDENTITY else f * var.start + o

    def unit_conversion(self, component: str, name: str) -> tuple[float, float] | None:
        """(factor, offset) taking `component`'s variable `name` (our name) from its FMU's unit to its role's:
        role = factor * fmu + offset; identity where either has no unit, None where the FMU has no such variable."""
        spec = self.component(component)
        info = describe(spec.path)
        fmu_name = spec.aliases.get(name, name)
        if fmu_name not in info.variables:
            return None
        return conversion(info, fmu_name, role_unit(self.roles.get(component), name), getattr(spec, "units", {}))

    def fmu_value(self, component: str, name: str, value: Any) -> Any:
        """A value for `component`'s variable `name` given in the role's unit, in its FMU's unit."""
        f, o = self.unit_conversion(component, name) or IDENTITY
        if (f, o) == IDENTITY or not _is_number(value):
            return value
        return (value - o) / f

    def master(self, **kwargs: Any) -> Master:
        master = Master(self.components, self.connections, step_size=self.step_size,
                        stop_time=self.duration, algorithm=self.algorithm, **kwargs)
        # The master describes each FMU again (a file replaced since loading is read anew) and its instances
        # load the extraction of exactly the bytes hashed into info.sha256: refuse before anything loads.
        for name, pinned in self.pins.items():
            comp = master.components.get(name)
            if comp is not None and comp.info.sha256 != pinned:
                raise _err(self.path, f"components.{name}.sha256", f"the SHA-256 of {comp.info.path} (it changed "
                           f"after the scenario was loaded and is now {comp.info.sha256}; not run)", pinned)
        return master

    def resolved(self) -> dict[str, Any]:
        """Everything that determines a run, as plain JSON-able data (for traces and run hashes)."""
        return {
            "name": self.name,
            "path": str(self.path) if self.path else None,
            "system": str(self.system_path),
            "seed": self.seed,
            "step_size": self.step_size,
            "duration": self.duration,
            "start_time": self.start_time,
            "algorithm": self.algorithm,
            "components": {
                c.name: {"source": str(c.path), "role": self.roles.get(c.name),
                         "parameters": dict(sorted(getattr(c, "given", c.parameters).items())), "aliases": c.aliases,
                         "decimation": c.decimation, **({"units": c.units} if getattr(c, "units", None) else {})}
                for c in self.components
            },
            "connections": [
                [f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}", c.factor, c.offset]
                for c in self.connections
            ],
            "mission": self.mission,
            "trace": self.trace,
        }


def _where(path: Path | None) -> str:
    return str(path) if path else "<scenario>"


def _err(path: Path | None, key: str, expected: str, got: Any = None, *, show_got: bool = True) -> ScenarioError:
    return expected_error(_where(path), key, expected, got, show_got=show_got)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def find_scenario(name_or_path: str | Path) -> Path:
    """A scenario by path, or by name among the shipped ones (`isotherm-paper` -> scenarios/isotherm-paper.toml)."""
    p = Path(name_or_path)
    if p.exists():
        return p.resolve()
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if shipped.exists():
        return shipped
    names = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
    raise ScenarioError(f"no scenario {str(name_or_path)!r}: not a file, and not a shipped scenario "
                        f"({', '.join(names)})")


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read, validate and resolve a scenario; `overrides` are --set NAME=VALUE pairs (see apply_overrides)."""
    path = find_scenario(name_or_path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read: {exc}") from None
    if overrides:
        raw = apply_overrides(raw, overrides, path)
    return resolve(raw, path)


def parse_value(text: str) -> Any:
    """A --set value as TOML would read it: 1.5, 3, true, "start"; bare words stay strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ScenarioError(f"--set {item!r}: expected NAME=VALUE, e.g. eddy.noise_std=0.5")
        out[name.strip()] = parse_value(value.strip())
    return out


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], path: Path | None = None) -> dict[str, Any]:
    """NAME=VALUE overrides: a top-level key (seed, duration, ...), `mission.KEY` / `trace.KEY`, or a
    parameter `component.variable`."""
    raw = copy.deepcopy(raw)
    settable = [k for k in ScenarioFile.model_fields if k not in TABLES]
    for name, value in overrides.items():
        head, _, rest = name.partition(".")
        if not rest:
            if name not in settable:
                raise unknown_key_error(_where(path), "--set ", name, settable)
            raw[name] = value
        elif head in ("mission", "trace"):
            raw.setdefault(head, {})[rest] = value
        else:
            raw.setdefault("parameters", {})[name] = value
    return raw


@dataclass
class _Component:
    """A component of the system as the scenario's [components.X] table leaves it."""

    source: Path
    role: str | None
    aliases: dict[str, str] = field(default_factory=dict)
    decimation: int = 1
    enabled: bool = True
    units: dict[str, str] = field(default_factory=dict)  # the FMU's variable name -> unit (the scenario's `units`)


def resolve(raw: dict[str, Any], path: Path | None = None) -> Scenario:
    """A scenario's shape checked (scenario_schema), then against its system file and FMUs, and resolved."""
    spec = validate(raw, _where(path))
    base = path.parent if path else Path.cwd()
    system_path, system = _read_system(spec.system, base, path)
    comps = _components(spec.components, system, system_path, base, path)
    infos = _describe_enabled(comps, path)
    _check_units(comps, infos, path)
    connections = [c for c in system.connections if comps[c.start_element].enabled and comps[c.end_element].enabled]
    connections, dropped = _check_roles(comps, infos, connections, path)
    connections = [_with_declared_units(c, comps, infos, path) for c in connections]
    given, params = _parameters(spec.parameters, spec.seed, system, system_path, comps, infos, path)
    return Scenario(
        name=spec.name or _default_name(path), path=path, description=spec.description,
        system_path=system_path, connections=connections, seed=spec.seed, step_size=spec.step_size,
        components=[ScenarioComponent(n, comps[n].source, params[n], comps[n].aliases, comps[n].decimation,
                                      units=comps[n].units, given=given[n])
                    for n in infos],
        roles={n: comps[n].role for n in infos if comps[n].role}, duration=spec.duration,
        start_time=spec.start_time, algorithm=spec.algorithm, mission=dict(spec.mission),
        trace=spec.trace.model_dump(exclude_unset=True),  # as written: absent keys stay out of run hashes
        raw=raw, dropped=dropped,
        pins={n: t.sha256.lower() for n, t in spec.components.items() if t.sha256 is not None},
    )


def _read_system(system_rel: str, base: Path, path: Path | None) -> tuple[Path, System]:
    system_path = (base / system_rel).resolve()
    if not system_path.exists():
        raise _err(path, "system", f"an existing system file (looked for {system_path})", system_rel)
    try:
        return system_path, read_ssd(system_path)
    except SspError as exc:
        raise ScenarioError(f"{_where(path)}: key 'system': {exc}") from None


def _components(tables: Mapping[str, ComponentTable], system: System, system_path: Path, base: Path,
                path: Path | None) -> dict[str, _Component]:
    """The system's components with the scenario's swaps, aliases, roles and removals; pinned hashes checked."""
    comps = {n: _Component(c.source, role_of(n)) for n, c in system.components.items()}
    for name, table in tables.items():
        where = f"components.{name}"
        if name not in comps:
            raise _err(path, where, f"a component of {system_path.name} ({', '.join(comps)})", show_got=False)
        comp = comps[name]
        if table.source is not None:
            comp.source = (base / table.source).resolve()
            if not comp.source.exists():
                raise _err(path, f"{where}.source", f"an existing FMU file (looked for {comp.source})", table.source)
        comp.role = table.role or comp.role
        comp.aliases, comp.decimation, comp.enabled = dict(table.aliases), table.decimation, table.enabled
        comp.units = dict(table.units)
        if table.sha256 is not None:
            # The hash of the bytes describe() read and extracted (what will run), not of a second read.
            try:
                actual = describe(comp.source).sha256 if comp.enabled else file_sha256(comp.source)
            except (ValueError, FileNotFoundError) as exc:
                raise ScenarioError(f"{_where(path)}: component {name}: {exc}") from None
            pinned = table.sha256.lower()
            if actual != pinned:
                raise _err(path, f"{where}.sha256", f"the SHA-256 of {comp.source} ({actual})", pinned)
    return comps


def _describe_enabled(comps: Mapping[str, _Component], path: Path | None) -> dict[str, FmuInfo]:
    """The model description of each enabled component, in system order."""
    infos = {}
    for name, comp in comps.items():
        if comp.enabled:
            try:
                infos[name] = describe(comp.source)
            except (ValueError, FileNotFoundError) as exc:
                raise ScenarioError(f"{_where(path)}: component {name}: {exc}") from None
    return infos


def _check_roles(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], connections: list[Connection],
                 path: Path | None) -> tuple[list[Connection], list[str]]:
    """Role contracts, refused before the run listing everything missing; connections to optional variables
    the FMU lacks are dropped (returned as "a.x -> b.y")."""
    probes = _probes_used(connections)
    dropped: list[str] = []
    problems: list[str] = []
    for name, info in infos.items():
        role = comps[name].role
        if role is None:
            continue
        report = check_role(info, role, comps[name].aliases, probes=probes.get(name, 1), units=comps[name].units)
        problems += [f"{name} ({info.path.name}) as {role}: {p}" for p in report.problems()]
        assumed = report.assumption()
        if assumed and report.ok:  # one line per component; the same scenario loaded again says it once
            warnings.warn(f"{name} ({info.path.name}) as {role}: {assumed} (the role's units); if they are "
                          f"not, declare them in [components.{name}] units", UnitAssumedWarning, stacklevel=3)
        absent = {r.requirement.name for r in report.rows if r.status == "optional, absent"}
        keep = []
        for c in connections:
            end = c.start_connector if c.start_element == name else c.end_connector if c.end_element == name else None
            if end in absent:
                dropped.append(f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}")
            else:
                keep.append(c)
        connections = keep
    if problems:
        raise ScenarioError(f"{_where(path)}: components break their role contracts:\n  " + "\n  ".join(problems))
    return connections, dropped


def _parameters(overrides: Mapping[str, Any], seed: int, system: System, system_path: Path,
                comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo],
                path: Path | None) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Each enabled component's parameters: the system's defaults, the scenario seed for every integer `seed`
    parameter, then the scenario's [parameters], each checked against the FMU's variable. Returned twice: as
    given (a role's variables in the role's units) and as the FMU gets them (in its units)."""
    given: dict[str, dict[str, Any]] = {n: {} for n in infos}
    params: dict[str, dict[str, Any]] = {n: {} for n in infos}
    for qn, value in system.parameters.items():
        cname, _, var = qn.partition(".")
        if cname in params:
            given[cname][var] = value
            params[cname][var] = _to_fmu(infos[cname], comps[cname], var, value)
    for name, info in infos.items():
        seed_var = info.variables.get(comps[name].aliases.get("seed", "seed"))
        if seed_var is not None and seed_var.causality == "parameter" and seed_var.kind == "integer":
            given[name]["seed"] = params[name]["seed"] = seed
    for qn, value in overrides.items():
        key = f"parameters.{qn}"
        cname, _, var = qn.partition(".")  # the schema has made sure of the dot
        if cname not in comps:
            raise _err(path, key, f"a component of {system_path.name} ({', '.join(comps)})", show_got=False)
        if cname in infos:  # a disabled component's parameters go with it
            fmu_name = comps[cname].aliases.get(var, var)
            given[cname][var], params[cname][var] = _checked_parameter(
                infos[cname], fmu_name, var, value, key, path,
                lambda x, c=cname, v=var: _to_fmu(infos[c], comps[c], v, x))
    return given, params


def _to_fmu(info: FmuInfo, comp: _Component, var: str, value: Any) -> Any:
    """A value given for our variable `var` (in its role's unit) in the FMU's unit; as it is where either
    has no unit (a parameter the role does not name is in the FMU's own unit)."""
    fmu_name = comp.aliases.get(var, var)
    unit = role_unit(comp.role, var)
    if unit is None or fmu_name not in info.variables or not _is_number(value):
        return value
    f, o = conversion(info, fmu_name, unit, comp.units)  # the role check has refused a wrong quantity
    return value if (f, o) == IDENTITY else (value - o) / f


_KIND_CHECKS = {"real": _is_number, "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
                "boolean": lambda v: isinstance(v, bool), "string": lambda v: isinstance(v, str),
                "binary": lambda v: False}  # TOML has no bytes: a Binary parameter keeps its start value


def _checked_parameter(info: FmuInfo, fmu_name: str, var: str, value: Any, key: str, path: Path | None,
                       to_fmu: Any = None) -> tuple[Any, Any]:
    """A [parameters] value checked against the FMU variable it sets: causality, type and range (in the FMU's
    unit, after `to_fmu`). Returns it as given and as the FMU gets it."""
    fmu_var = info.variables.get(fmu_name)
    if fmu_var is None:
        raise _err(path, key, f"a variable of {info.path.name}", var, show_got=False)
    if fmu_var.causality not in ("parameter", "input"):
        raise _err(path, key, f"a parameter or input (it is an {fmu_var.causality})", var, show_got=False)
    if not _KIND_CHECKS[fmu_var.kind](value):
        raise _err(path, key, f"a {fmu_var.kind} value", value)
    if fmu_var.kind != "real":
        fmu_value = value
    else:
        value = float(value)
        fmu_value = float(to_fmu(value)) if to_fmu is not None else value
    if fmu_var.kind != "boolean" and ((fmu_var.min is not None and fmu_value < fmu_var.min)
                                      or (fmu_var.max is not None and fmu_value > fmu_var.max)):
        converted = "" if fmu_value == value else f" in the FMU's unit ({fmu_value:g} {fmu_var.unit or ''})"
        raise _err(path, key, f"a value in [{fmu_var.min}, {fmu_var.max}]{converted}", value)
    return value, fmu_value


def _check_units(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], path: Path | None) -> None:
    """The scenario's `units`: each names a real variable of the FMU (by the FMU's name), and says what the
    FMU declares, if it declares a unit at all."""
    for name, info in infos.items():
        comp = comps[name]
        for var, unit in comp.units.items():
            key = f"components.{name}.units.{var}"
            fmu_var = info.variables.get(var)
            if fmu_var is None:
                alias = comp.aliases.get(var)
                hint = f"; {var!r} is our name for {alias!r}" if alias else ""
                raise _err(path, key, f"a variable of {info.path.name}, by the FMU's name{hint}", var, show_got=False)
            if fmu_var.kind != "real":
                raise _err(path, key, f"a Real variable (it is {fmu_var.kind}: it has no unit)", var, show_got=False)
            try:
                variable_unit(info, var, comp.units)
            except UnitError as exc:
                raise _err(path, key, f"the unit the FMU declares ({exc})", unit) from None


def _with_declared_units(c: Connection, comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo],
                         path: Path | None) -> Connection:
    """A connection with an end whose unit only the scenario declares: the master sees only the FMUs' units, so
    the conversion goes into the connection's linear transformation (applied to the value in the source's
    unit, as SSP's), and the master converts no more."""
    ends = []
    for element, connector in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
        comp = comps[element]
        ends.append((infos[element], comp.aliases.get(connector, connector), comp.units))
    if c.suppress_unit_conversion or not any(var in declared for _, var, declared in ends):
        return c
    (si, sv, sd), (di, dv, dd) = ends
    if sv not in si.variables or dv not in di.variables:
        return c  # the master names the missing variable
    a, b = variable_unit(si, sv, sd), variable_unit(di, dv, dd)
    if a.unit is None or b.unit is None:
        return c
    try:
        uf, uo = between(a.unit, b.unit)
    except UnitError:
        where = f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
        raise ScenarioError(f"{_where(path)}: connection {where}: units {a.name!r} and {b.name!r} measure "
                            f"different quantities") from None
    return dataclasses.replace(c, factor=c.factor * uf, offset=c.offset * uf + uo, suppress_unit_conversion=True)


def _probes_used(connections: list[Connection]) -> dict[str, int]:
    """Highest probe index each component is connected on (eddy probes are 1-based)."""
    out: dict[str, int] = {}
    for c in connections:
        for comp, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if conn.startswith("probe[") and "]" in conn:
                try:
                    i = int(conn[6:conn.index("]")])
                except ValueError:
                    continue
                out[comp] = max(out.get(comp, 1), i)
    return out


__all__ = ["DEFAULT_START_TIME", "Scenario", "ScenarioComponent", "ScenarioError", "load_scenario", "resolve",
           "parse_sets", "apply_overrides", "contract", "find_scenario"]


def _default_name(path: Path | None) -> str:
    """The file's stem, when it is a safe name (it names the output files)."""
    if path is None:
        return "scenario"
    if re.fullmatch(NAME_PATTERN, path.stem) is None:
        raise ScenarioError(f"{path}: missing key 'name': the file name {path.stem!r} cannot name output files; "
                            f"expected a name of letters, digits, '.', '_' and '-'")
    return path.stem
