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
    sha256 = "..."

    [mission]                             # read by orchestrator.envs
    kind = "isotherm"

Every error names the file, the key and what was expected.
"""
from __future__ import annotations

import copy
import difflib
import math
import string
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .fmu import describe, file_sha256
from .master import ComponentSpec, Master
from .roles import check_role, contract, role_of
from .ssp import Connection, SspError, read_ssd

DEFAULT_START_TIME = "2026-01-01T00:00:00Z"
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"

TOP_KEYS = {
    "name": "a string",
    "description": "a string",
    "system": "a path to an .ssd or .ssp file, relative to the scenario",
    "seed": "a non-negative integer",
    "step_size": "a positive number of seconds",
    "duration": "a positive number of seconds",
    "start_time": 'a UTC timestamp such as "2026-01-01T00:00:00Z"',
    "algorithm": '"jacobi" or "gauss-seidel"',
    "parameters": 'a table of "component.variable" = value',
    "components": "a table of component tables",
    "mission": "a table",
    "trace": "a table",
}
COMPONENT_KEYS = {
    "source": "a path to an .fmu, relative to the scenario",
    "aliases": "a table of our variable name = the FMU's variable name",
    "sha256": "the FMU's SHA-256 as 64 hex digits",
    "role": '"eddy", "usv" or "uav"',
    "decimation": "an integer >= 1 (the component steps every N communication steps)",
    "enabled": "true or false (false removes the component and its connections)",
}
TRACE_KEYS = {"decimation": "an integer >= 1 (keep every Nth step in the trace)"}


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file, the key and what was expected."""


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

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.step_size))

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def parameter(self, component: str, name: str, fallback: Any = None) -> Any:
        """A component's parameter as the run will see it: the scenario's value, else the FMU's start value
        (through the component's aliases), else `fallback` (for a partner FMU without that parameter)."""
        spec = self.component(component)
        if name in spec.parameters:
            return spec.parameters[name]
        var = describe(spec.path).variables.get(spec.aliases.get(name, name))
        return var.start if var is not None and var.start is not None else fallback

    def master(self, **kwargs: Any) -> Master:
        return Master(self.components, self.connections, step_size=self.step_size,
                      stop_time=self.duration, algorithm=self.algorithm, **kwargs)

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
                         "parameters": dict(sorted(c.parameters.items())), "aliases": c.aliases,
                         "decimation": c.decimation}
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
    got_text = f", got {got!r}" if show_got else ""
    return ScenarioError(f"{_where(path)}: key '{key}': expected {expected}{got_text}")


def _unknown(path: Path | None, where: str, key: str, allowed: Mapping[str, str]) -> ScenarioError:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else f"; allowed keys: {', '.join(allowed)}"
    return ScenarioError(f"{_where(path)}: unknown key '{where}{key}'{hint}")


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
    for name, value in overrides.items():
        head, _, rest = name.partition(".")
        if not rest:
            if name not in TOP_KEYS or name in ("parameters", "components", "mission", "trace"):
                raise _unknown(path, "--set ", name, {k: v for k, v in TOP_KEYS.items() if k not in ("parameters",)})
            raw[name] = value
        elif head in ("mission", "trace"):
            raw.setdefault(head, {})[rest] = value
        else:
            raw.setdefault("parameters", {})[name] = value
    return raw


def resolve(raw: dict[str, Any], path: Path | None = None) -> Scenario:
    for key in raw:
        if key not in TOP_KEYS:
            raise _unknown(path, "", key, TOP_KEYS)
    base = path.parent if path else Path.cwd()

    def get(key: str, check, expected: str, default: Any = None) -> Any:
        if key not in raw:
            if default is None:
                raise ScenarioError(f"{_where(path)}: missing key '{key}': expected {expected}")
            return default
        value = raw[key]
        if not check(value):
            raise _err(path, key, expected, value)
        return value

    name = get("name", lambda v: isinstance(v, str) and v, TOP_KEYS["name"], path.stem if path else "scenario")
    description = get("description", lambda v: isinstance(v, str), TOP_KEYS["description"], "")
    system_rel = get("system", lambda v: isinstance(v, str) and v, TOP_KEYS["system"])
    seed = get("seed", lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**31, TOP_KEYS["seed"], 0)
    step = float(get("step_size", lambda v: _is_number(v) and v > 0, TOP_KEYS["step_size"]))
    duration = float(get("duration", lambda v: _is_number(v) and v > 0, TOP_KEYS["duration"]))
    start_time = get("start_time", _is_timestamp, TOP_KEYS["start_time"], DEFAULT_START_TIME)
    algorithm = get("algorithm", lambda v: v in ("jacobi", "gauss-seidel"), TOP_KEYS["algorithm"], "jacobi")
    params = get("parameters", lambda v: isinstance(v, dict), TOP_KEYS["parameters"], {})
    comp_tables = get("components", lambda v: isinstance(v, dict), TOP_KEYS["components"], {})
    mission = get("mission", lambda v: isinstance(v, dict), TOP_KEYS["mission"], {})
    trace = get("trace", lambda v: isinstance(v, dict), TOP_KEYS["trace"], {})
    if abs(duration / step - round(duration / step)) > 1e-9 * max(1.0, duration / step):
        raise _err(path, "duration", f"a whole number of step_size = {step} s", duration)
    for key, value in trace.items():
        if key not in TRACE_KEYS:
            raise _unknown(path, "trace.", key, TRACE_KEYS)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise _err(path, f"trace.{key}", TRACE_KEYS[key], value)

    system_path = (base / system_rel).resolve()
    if not system_path.exists():
        raise _err(path, "system", f"an existing system file (looked for {system_path})", system_rel)
    try:
        system = read_ssd(system_path)
    except SspError as exc:
        raise ScenarioError(f"{_where(path)}: key 'system': {exc}") from None

    # component swaps and removals
    sources = {n: c.source for n, c in system.components.items()}
    aliases: dict[str, dict[str, str]] = {n: {} for n in sources}
    decimation = {n: 1 for n in sources}
    roles = {n: role_of(n) for n in sources}
    pinned: dict[str, str] = {}
    enabled = {n: True for n in sources}
    for cname, table in comp_tables.items():
        where = f"components.{cname}"
        if cname not in sources:
            raise _err(path, where, f"a component of {system_path.name} ({', '.join(sources)})", cname, show_got=False)
        if not isinstance(table, dict):
            raise _err(path, where, "a table", table)
        for key, value in table.items():
            k = f"{where}.{key}"
            if key not in COMPONENT_KEYS:
                raise _unknown(path, where + ".", key, COMPONENT_KEYS)
            if key == "source":
                if not isinstance(value, str):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                src = (base / value).resolve()
                if not src.exists():
                    raise _err(path, k, f"an existing FMU file (looked for {src})", value)
                sources[cname] = src
            elif key == "aliases":
                if not (isinstance(value, dict) and all(isinstance(v, str) for v in value.values())):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                aliases[cname] = dict(value)
            elif key == "sha256":
                if not (isinstance(value, str) and len(value) == 64 and all(ch in string.hexdigits for ch in value)):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                pinned[cname] = value.lower()
            elif key == "role":
                if value not in ("eddy", "usv", "uav"):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                roles[cname] = value
            elif key == "decimation":
                if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                decimation[cname] = value
            elif key == "enabled":
                if not isinstance(value, bool):
                    raise _err(path, k, COMPONENT_KEYS[key], value)
                enabled[cname] = value
    for cname, digest in pinned.items():
        actual = file_sha256(sources[cname])
        if actual != digest:
            raise _err(path, f"components.{cname}.sha256", f"the SHA-256 of {sources[cname]} ({actual})", digest)

    names = [n for n in sources if enabled[n]]
    infos = {}
    for n in names:
        try:
            infos[n] = describe(sources[n])
        except (ValueError, FileNotFoundError) as exc:
            raise ScenarioError(f"{_where(path)}: component {n}: {exc}") from None
    connections = [c for c in system.connections if enabled[c.start_element] and enabled[c.end_element]]

    # role contracts: refuse before the run, listing everything missing
    probes = _probes_used(connections)
    dropped = []
    problems = []
    for n in names:
        if roles[n] is None:
            continue
        report = check_role(infos[n], roles[n], aliases[n], probes=probes.get(n, 1))
        problems += [f"{n} ({infos[n].path.name}) as {roles[n]}: {p}" for p in report.problems()]
        optional_absent = {r.requirement.name for r in report.rows if r.status == "optional, absent"}
        keep = []
        for c in connections:
            end = (c.start_connector if c.start_element == n else c.end_connector if c.end_element == n else None)
            if end in optional_absent:
                dropped.append(f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}")
            else:
                keep.append(c)
        connections = keep
    if problems:
        raise ScenarioError(f"{_where(path)}: components break their role contracts:\n  " + "\n  ".join(problems))

    # parameters: system defaults, then scenario overrides; the scenario seed feeds every `seed` parameter
    comp_params: dict[str, dict[str, Any]] = {n: {} for n in names}
    for qn, value in system.parameters.items():
        cname, _, var = qn.partition(".")
        if cname in comp_params:
            comp_params[cname][var] = value
    for n in names:
        seed_var = infos[n].variables.get(aliases[n].get("seed", "seed"))
        if seed_var is not None and seed_var.causality == "parameter" and seed_var.kind == "integer":
            comp_params[n]["seed"] = seed
    for qn, value in params.items():
        key = f"parameters.{qn}"
        cname, sep, var = qn.partition(".")
        if not sep or not var:
            raise _err(path, key, '"component.variable" as the parameter name', qn, show_got=False)
        if cname not in sources:
            raise _err(path, key, f"a component of {system_path.name} ({', '.join(sources)})", cname, show_got=False)
        if not enabled[cname]:
            continue
        fmu_var = infos[cname].variables.get(aliases[cname].get(var, var))
        if fmu_var is None:
            raise _err(path, key, f"a variable of {infos[cname].path.name}", var, show_got=False)
        if fmu_var.causality not in ("parameter", "input"):
            raise _err(path, key, f"a parameter or input (it is an {fmu_var.causality})", var, show_got=False)
        ok = {"real": _is_number, "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
              "boolean": lambda v: isinstance(v, bool)}[fmu_var.kind]
        if not ok(value):
            raise _err(path, key, f"a {fmu_var.kind} value", value)
        if fmu_var.kind != "boolean" and ((fmu_var.min is not None and value < fmu_var.min)
                                          or (fmu_var.max is not None and value > fmu_var.max)):
            raise _err(path, key, f"a value in [{fmu_var.min}, {fmu_var.max}]", value)
        comp_params[cname][var] = float(value) if fmu_var.kind == "real" else value

    components = [ComponentSpec(n, sources[n], comp_params[n], aliases[n], decimation[n]) for n in names]
    return Scenario(
        name=name, path=path, description=description, system_path=system_path, components=components,
        connections=connections, roles={n: roles[n] for n in names if roles[n]}, seed=seed, step_size=step,
        duration=duration, start_time=start_time, algorithm=algorithm, mission=dict(mission), trace=dict(trace),
        raw=raw, dropped=dropped,
    )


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


def _is_timestamp(value: Any) -> bool:
    from datetime import datetime

    if not isinstance(value, str):
        return False
    try:
        dt = datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        return False
    return dt.tzinfo is not None


__all__ = ["Scenario", "ScenarioError", "load_scenario", "resolve", "parse_sets", "apply_overrides", "contract",
           "find_scenario"]
