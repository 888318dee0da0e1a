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

A `[fleet]` table (usvs, uavs, ships and a placement pattern) may take the place of `system`: the system of N
USVs and M UAVs is generated and the vehicles placed round the eddy (orchestrator.fleet_scenario).

A file may extend another (`extends = "rendezvous-paper"`, a shipped name or a path relative to the file):
it is that scenario with this file's keys merged in, table by table and key by key (this file wins; its
`name` is its own). Relative paths stay relative to the file that wrote them.

Values the scenario gives for a role's variables (parameters by our names) are in the role's units
(orchestrator.roles); the master gets them in the FMU's (orchestrator.units). Every error names the file, the
key and what was expected (of a merged scenario: the file that wrote the key), and every problem of the
components (aliases, units, role contracts, parameters) is listed in one refusal. The file's shape (keys,
types) is declared in orchestrator.scenario_schema, which also exports it as JSON Schema; this module checks
what needs the system file and the FMUs: files exist, pinned hashes, role contracts, parameters against the
FMU's variables.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import sys
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .families import Distribution, draw_all, is_distribution, parse_distribution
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
MAX_EXTENDS = 8  # a deeper chain of `extends` is a mistake (or a cycle through links), not a design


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
    origins: dict[str, str] = field(default_factory=dict, repr=False)  # dotted key -> the file that wrote it
    # a scenario family's distributions (orchestrator.families) by --set name: "eddy.a", "mission.launch_time";
    # the parameters and mission above hold their draws for `seed`, and each episode draws anew
    family: dict[str, Distribution] = field(default_factory=dict)
    overridden: frozenset[str] = frozenset()  # the --set names applied over the files ("mission.ekf_q", ...)

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.step_size))

    def draw(self, seed: int) -> dict[str, Any]:
        """A family's values for episode `seed`, by --set name (parameters in their role's units); {} for a
        scenario without distributions."""
        return draw_all(self.family, seed)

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
                raise _err(_Where(self.path, self.origins), f"components.{name}.sha256",
                           f"the SHA-256 of {comp.info.path} (it changed after the scenario was loaded and is now "
                           f"{comp.info.sha256}; not run)", pinned)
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
            # only for a family, so that every other scenario's run ids stay as they were
            **({"family": {k: d.table() for k, d in sorted(self.family.items())}} if self.family else {}),
        }


def _where(path: Path | None) -> str:
    return str(path) if path else "<scenario>"


@dataclass(frozen=True)
class _Where:
    """Names the file behind a key: the scenario loaded or, for a key that a scenario it extends wrote, that
    file (`origins`: dotted key -> file; a key not in it is looked up by its tables, then the scenario's)."""

    path: Path | None
    origins: Mapping[str, str] = field(default_factory=dict)

    def __call__(self, key: str = "") -> str:
        while key:
            if key in self.origins:
                return self.origins[key]
            key = key.rpartition(".")[0]
        return _where(self.path)


def _err(where: _Where, key: str, expected: str, got: Any = None, *, show_got: bool = True) -> ScenarioError:
    return expected_error(where(key), key, expected, got, show_got=show_got)


def _close(name: str, names: Iterable[str]) -> str:
    """` (did you mean 'NAME'?)` for the closest of `names`, or ""."""
    close = difflib.get_close_matches(name, list(names), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


class _Problems:
    """What is wrong with a scenario's components (tables, aliases, units, parameters, role contracts),
    collected so that one refusal lists everything: a partner swap is fixed in one edit, not one per try."""

    def __init__(self, where: _Where) -> None:
        self.where = where
        self.errors: list[ScenarioError] = []
        self.roles: list[str] = []  # "usv_1 (P.fmu) as usv: x: missing", the role contract's own lines
        self.assumed: list[str] = []  # UnitAssumedWarning lines, said only of a scenario that is not refused

    def add(self, error: ScenarioError) -> None:
        self.errors.append(error)

    def raise_any(self) -> None:
        top = self.where()
        roles = "components break their role contracts:"
        if len(self.errors) + bool(self.roles) == 1:  # one problem, or only role problems: the message as ever
            raise self.errors[0] if self.errors else ScenarioError(f"{top}: {roles}\n  " + "\n  ".join(self.roles))
        if not self.errors:
            return
        # each item as its own message says it, less this file's name (a base file's is kept)
        items = [str(e).removeprefix(f"{top}: ") for e in self.errors]
        if self.roles:
            items.append(roles + "".join(f"\n      {line}" for line in self.roles))
        raise ScenarioError(f"{top}: {len(self.errors) + len(self.roles)} problems:\n  - " + "\n  - ".join(items))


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
    raw = _read_toml(path)
    if overrides:
        # set in this file's keys, they win over what a scenario it extends says, as its own keys do
        raw = apply_overrides(raw, overrides, path)
    scenario = resolve(raw, path)
    scenario.overridden = frozenset(overrides or ())
    return scenario


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read: {exc}") from None


def _extended(raw: dict[str, Any], path: Path | None,
              chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], dict[str, str], list[Path]]:
    """`raw` merged over the scenario it `extends` (and so on down the chain): tables key by key, this
    file's values winning; the base's relative paths made absolute, as they are relative to the base file.
    Returns the merged scenario (no `extends` key), which file wrote each dotted key, and the bases."""
    where = _where(path)
    own = {k: v for k, v in raw.items() if k != "extends"}
    origins: dict[str, str] = {}
    bases: list[Path] = []
    if "extends" in raw:
        text = raw["extends"]
        if not isinstance(text, str) or not text:
            raise expected_error(where, "extends", ScenarioFile.model_fields["extends"].description or "", text)
        base_path = _find_base(text, path)
        here = (*chain, path) if path else chain
        if base_path in here:
            cycle = " -> ".join(str(p) for p in (*here[here.index(base_path):], base_path))
            raise ScenarioError(f"{where}: key 'extends': the scenarios extend each other in a cycle: {cycle}")
        if len(here) > MAX_EXTENDS:
            raise ScenarioError(f"{where}: key 'extends': more than {MAX_EXTENDS} scenarios deep: "
                                + " -> ".join(str(p) for p in (*here, base_path)))
        base = _relative_to(_read_toml(base_path), base_path.parent)
        base.pop("name", None)  # a name names output files: a variant is not its base
        merged_base, origins, deeper = _extended(base, base_path, here)
        own = _merged(merged_base, own)
        bases = [base_path, *deeper]
    _note(origins, {k: v for k, v in raw.items() if k != "extends"}, where)
    return own, origins, bases


def _find_base(text: str, path: Path | None) -> Path:
    """What `extends` names: a file relative to the extending one, else a shipped scenario."""
    rel = (path.parent if path else Path.cwd()) / text
    if rel.is_file():
        return rel.resolve()
    shipped = SCENARIO_DIR / f"{text}.toml"
    if shipped.is_file():
        return shipped
    names = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.toml")))
    raise _err(_Where(path), "extends", f"a shipped scenario ({names}) or a scenario file (looked for {rel})", text)


def _relative_to(raw: dict[str, Any], folder: Path) -> dict[str, Any]:
    """A scenario's own relative paths (system, component sources) made absolute against its folder."""
    def absolute(value: Any) -> Any:
        return str(folder / value) if isinstance(value, str) and value and not Path(value).is_absolute() else value

    if "system" in raw:
        raw["system"] = absolute(raw["system"])
    components = raw.get("components")
    for table in components.values() if isinstance(components, dict) else ():
        if isinstance(table, dict) and "source" in table:
            table["source"] = absolute(table["source"])
    return raw


VALUE_TABLES = ("parameters", "mission")  # tables whose values are values: a distribution table is one, not merged


def _merged(base: Mapping[str, Any], child: Mapping[str, Any], depth: int = 0) -> dict[str, Any]:
    """`child` over `base`: where both have a table, the two merged key by key; otherwise the child's value.
    A value of [parameters] or [mission] replaces the base's whole, be it a distribution table."""
    out = copy.deepcopy(dict(base))
    for key, value in child.items():
        leaf = depth == 1
        if isinstance(value, dict) and isinstance(out.get(key), dict) and not leaf:
            out[key] = _merged(out[key], value, 1 if depth == 0 and key in VALUE_TABLES else 2)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _note(origins: dict[str, str], raw: Mapping[str, Any], where: str, prefix: str = "") -> None:
    """Record `where` as the file of each dotted key in `raw` (applied base first, so the last writer wins)."""
    for key, value in raw.items():
        dotted = f"{prefix}{key}"
        table = isinstance(value, dict) and prefix.rstrip(".") not in VALUE_TABLES  # a distribution is a value
        if not table:  # a value replaces what a base had under it; tables merge
            for stale in [k for k in origins if k.startswith(dotted + ".")]:
                del origins[stale]
        origins[dotted] = where
        if table:
            _note(origins, value, where, dotted + ".")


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


def parse_swaps(swaps: list[str] | None = None, aliases: list[str] | None = None,
                units: list[str] | None = None) -> dict[str, Any]:
    """--swap COMPONENT=FMU, --alias COMPONENT.OUR_NAME=FMU_NAME and --unit COMPONENT.FMU_NAME=UNIT as the
    overrides of a [components.COMPONENT] table's source, aliases and units (see apply_overrides). The FMU's
    path is taken relative to the working directory (where the command was typed), not to the scenario."""
    out: dict[str, Any] = {}
    for item in swaps or []:
        name, sep, fmu = item.partition("=")
        if not sep or not name.strip() or not fmu.strip():
            raise ScenarioError(f"--swap {item!r}: expected COMPONENT=FMU, e.g. usv_1=partner.fmu")
        out[f"components.{name.strip()}.source"] = str(Path(fmu.strip()).expanduser().resolve())
    for option, items, example, table in (("--alias", aliases, "usv_1.x=pos_east", "aliases"),
                                          ("--unit", units, "usv_1.hdg=deg", "units")):
        for item in items or []:
            name, sep, value = item.partition("=")
            component, dot, var = name.strip().partition(".")
            if not sep or not dot or not component or not var or not value.strip():
                what = "OUR_NAME=FMU_NAME" if table == "aliases" else "FMU_NAME=UNIT"
                raise ScenarioError(f"{option} {item!r}: expected COMPONENT.{what}, e.g. {example}")
            out[f"components.{component}.{table}.{var}"] = value.strip()
    return out


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], path: Path | None = None) -> dict[str, Any]:
    """NAME=VALUE overrides: a top-level key (seed, duration, ...), `mission.KEY` / `trace.KEY`, a component
    table's key `components.COMPONENT.KEY` (source, enabled, ...; `aliases.OUR_NAME`, `units.FMU_NAME` and
    `model.OUR_NAME` one entry each), or a parameter `component.variable`."""
    raw = copy.deepcopy(raw)
    # `extends` relates files; from the command line it would be relative to nothing
    settable = [k for k in ScenarioFile.model_fields if k not in TABLES and k != "extends"]
    for name, value in overrides.items():
        head, _, rest = name.partition(".")
        if not rest:
            if name not in settable:
                raise unknown_key_error(_where(path), "--set ", name, settable)
            raw[name] = value
        elif head in ("mission", "trace", "fleet"):
            _table(raw, head)[rest] = value
        elif head == "components":
            component, _, key = rest.partition(".")
            if not component or not key:
                raise ScenarioError(f"{_where(path)}: override {name!r}: expected components.COMPONENT.KEY, e.g. "
                                    "components.usv_1.source")
            table, (sub, _, var) = _table(_table(raw, "components"), component), key.partition(".")
            if sub in ("aliases", "units", "model") and var:  # one entry of the table, the others kept
                _table(table, sub)[var] = value
            else:
                table[key] = value  # a key the table lacks is refused by the schema, as in a file
        else:
            _table(raw, "parameters")[name] = value
    return raw


def _table(parent: dict[str, Any], key: str) -> dict[str, Any]:
    """parent[key] as a table to set keys in; a value that is no table is left for the schema to refuse."""
    table = parent.setdefault(key, {})
    return table if isinstance(table, dict) else {}


@dataclass
class _Component:
    """A component of the system as the scenario's [components.X] table leaves it."""

    source: Path
    role: str | None
    aliases: dict[str, str] = field(default_factory=dict)
    decimation: int = 1
    enabled: bool = True
    units: dict[str, str] = field(default_factory=dict)  # the FMU's variable name -> unit (the scenario's `units`)
    model: dict[str, float | bool] = field(default_factory=dict)  # our parameter -> the missions' value (`model`)
    found: bool = True  # False: its source is missing (a problem already listed), so nothing else is checked


def resolve(raw: dict[str, Any], path: Path | None = None) -> Scenario:
    """A scenario's shape checked (scenario_schema), then against its system file and FMUs, and resolved.
    A scenario that `extends` another is merged with it first; the Scenario's `raw` is the merged one."""
    raw, origins, bases = _extended(raw, path)
    where = _Where(path, origins)
    hint = (f" (neither {where()} nor the scenarios it extends set it: {', '.join(map(str, bases))})"
            if bases else "")
    merged = raw  # (a [fleet] table's system and placement are derived again from it: Scenario.raw resolves alike)
    if isinstance(raw.get("fleet"), dict):
        raw = _with_fleet(raw, path, origins, bases, where, hint)
    spec = validate(raw, where(), origin=where, missing_hint=hint)
    base = path.parent if path else Path.cwd()
    system_path, system = _read_system(spec.system, base, where)
    problems = _Problems(where)
    comps = _components(spec.components, system, system_path, base, where, problems)
    infos = _describe_enabled(comps, where, problems)
    connections = [c for c in system.connections if comps[c.start_element].enabled and comps[c.end_element].enabled]
    probes = _probes_used(connections)
    _check_aliases(comps, infos, system, spec.parameters, probes, where, problems)
    _check_units(comps, infos, where, problems)
    family: dict[str, Distribution] = {}
    given, params = _parameters(spec.parameters, spec.seed, system, system_path, comps, infos, where, problems,
                                family)
    _model_values(comps, infos, where, problems, given)
    mission = _mission(spec.mission, spec.seed, where, family)
    connections, dropped = _check_roles(comps, infos, connections, probes, problems)
    problems.raise_any()
    for line in problems.assumed:
        warnings.warn(line, UnitAssumedWarning, stacklevel=2)  # at resolve's caller, as ever
    connections = [_with_declared_units(c, comps, infos, where) for c in connections]
    return Scenario(
        name=spec.name or _default_name(path), path=path, description=spec.description,
        system_path=system_path, connections=connections, seed=spec.seed, step_size=spec.step_size,
        components=[ScenarioComponent(n, comps[n].source, params[n], comps[n].aliases, comps[n].decimation,
                                      units=comps[n].units, given=given[n])
                    for n in infos],
        roles={n: comps[n].role for n in infos if comps[n].role}, duration=spec.duration,
        start_time=spec.start_time, algorithm=spec.algorithm, mission=mission,
        trace=spec.trace.model_dump(exclude_unset=True),  # as written: absent keys stay out of run hashes
        raw=merged, dropped=dropped,
        pins={n: t.sha256.lower() for n, t in spec.components.items() if t.sha256 is not None},
        origins=dict(origins), family=family,
    )


def _with_fleet(raw: dict[str, Any], path: Path | None, origins: Mapping[str, str], bases: list[Path], where: _Where,
                hint: str) -> dict[str, Any]:
    """A scenario with a [fleet] table: its system generated and its vehicles placed (orchestrator.fleet_scenario).
    Of a [fleet] table and a system the one the more derived file wrote wins; one file may not write both."""
    from .fleet_scenario import expand_fleet

    if "system" in raw:
        files = [_where(path), *map(str, bases)]

        def rank(key: str) -> int:
            return files.index(origins[key]) if origins.get(key) in files else 0

        if rank("system") == rank("fleet"):
            raise _err(where, "fleet", "either a [fleet] table or a system, not both in one file (the table generates "
                                       "the system)", show_got=False)
        if rank("system") < rank("fleet"):
            return {k: v for k, v in raw.items() if k != "fleet"}
    spec = validate({**raw, "system": "<fleet>"}, where(), origin=where, missing_hint=hint)
    return expand_fleet({k: v for k, v in raw.items() if k != "system"}, spec.fleet, spec.seed, where)


def _mission(table: Mapping[str, Any], seed: int, where: _Where, family: dict[str, Distribution]) -> dict[str, Any]:
    """The [mission] table with each distribution drawn for `seed` (and added to `family`); the settings check
    what the values and distributions may be (orchestrator.envs.settings)."""
    out = {}
    for key, value in table.items():
        if is_distribution(value):
            dist = parse_distribution(value, f"mission.{key}", where(f"mission.{key}"))
            family[dist.key] = dist
            value = dist.sample(seed)
        out[key] = value
    return out


def _read_system(system_rel: str, base: Path, where: _Where) -> tuple[Path, System]:
    system_path = (base / system_rel).resolve()
    if not system_path.exists():
        raise _err(where, "system", f"an existing system file (looked for {system_path})", system_rel)
    try:
        return system_path, read_ssd(system_path)
    except SspError as exc:
        raise ScenarioError(f"{where('system')}: key 'system': {exc}") from None


def _components(tables: Mapping[str, ComponentTable], system: System, system_path: Path, base: Path,
                where: _Where, problems: _Problems) -> dict[str, _Component]:
    """The system's components with the scenario's swaps, aliases, roles and removals; pinned hashes checked."""
    comps = {n: _Component(c.source, role_of(n)) for n, c in system.components.items()}
    for name, table in tables.items():
        key = f"components.{name}"
        if name not in comps:
            problems.add(_err(where, key, f"a component of {system_path.name} ({', '.join(comps)})", show_got=False))
            continue
        comp = comps[name]
        if table.source is not None:
            comp.source = (base / table.source).resolve()
            if not comp.source.exists():
                problems.add(_err(where, f"{key}.source", f"an existing FMU file (looked for {comp.source})",
                                  table.source))
                comp.found = False
        comp.role = table.role or comp.role
        comp.aliases, comp.decimation, comp.enabled = dict(table.aliases), table.decimation, table.enabled
        comp.units, comp.model = dict(table.units), dict(table.model)
        if table.sha256 is not None and comp.found:
            # The hash of the bytes describe() read and extracted (what will run), not of a second read.
            try:
                actual = describe(comp.source).sha256 if comp.enabled else file_sha256(comp.source)
            except (ValueError, FileNotFoundError) as exc:
                problems.add(ScenarioError(f"{where(key + '.source')}: component {name}: {exc}"))
                comp.found = False
                continue
            pinned = table.sha256.lower()
            if actual != pinned:
                problems.add(_err(where, f"{key}.sha256", f"the SHA-256 of {comp.source} ({actual})", pinned))
    return comps


def _describe_enabled(comps: Mapping[str, _Component], where: _Where, problems: _Problems) -> dict[str, FmuInfo]:
    """The model description of each enabled component whose FMU is there, in system order."""
    infos = {}
    for name, comp in comps.items():
        if comp.enabled and comp.found:
            try:
                infos[name] = describe(comp.source)
            except (ValueError, FileNotFoundError) as exc:
                problems.add(ScenarioError(f"{where(f'components.{name}.source')}: component {name}: {exc}"))
    return infos


def _check_aliases(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], system: System,
                   parameters: Mapping[str, Any], probes: Mapping[str, int], where: _Where,
                   problems: _Problems) -> None:
    """Each alias maps one of our names to one of the FMU's: the key a variable or parameter of the
    component's role (or a name the system or the scenario uses for it), the value a variable of the FMU.
    A typo is refused here, where it would otherwise read as an optional variable that is absent."""
    for name, info in infos.items():
        comp = comps[name]
        if not comp.aliases:
            continue
        ours = _our_names(name, comp.role, system, parameters, probes.get(name, 1))
        for key, value in comp.aliases.items():
            dotted = f"components.{name}.aliases.{key}"
            plain = re.sub(r"^probe\[\d+\]\.", "probe[1].", key) if comp.role == "eddy" else key  # any probe
            if key not in ours and plain not in ours:
                what = (f"our name of a variable or parameter of the {comp.role} role" if comp.role else
                        f"our name of a variable of {name} that the system connects or the scenario sets")
                close = _close(key, ours)
                listed = f"; `seaair check FMU --role {comp.role}` lists them" if comp.role and not close else ""
                problems.add(ScenarioError(f"{_err(where, dotted, what, show_got=False)}{listed}{close}"))
            if value not in info.variables:
                error = _err(where, dotted, f"a variable of {info.path.name}, by the FMU's name", value)
                problems.add(ScenarioError(f"{error}{_close(value, info.variables)}"))


def _our_names(name: str, role: str | None, system: System, parameters: Mapping[str, Any], probes: int) -> list[str]:
    """The names a component's aliases may map: its role's contract (parameters included), the system's
    connectors and connection ends and parameter names for it, the scenario's parameter names for it and
    `seed` (the scenario seed's parameter)."""
    names = [r.name for r in contract(role, probes)] if role else []
    names += list(system.components[name].connectors)
    for c in system.connections:
        names += [c.start_connector] if c.start_element == name else []
        names += [c.end_connector] if c.end_element == name else []
    names += [qn.partition(".")[2] for qn in (*system.parameters, *parameters) if qn.partition(".")[0] == name]
    return list(dict.fromkeys([*names, "seed"]))


def _check_roles(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], connections: list[Connection],
                 probes: Mapping[str, int], problems: _Problems) -> tuple[list[Connection], list[str]]:
    """Role contracts, every requirement an FMU misses listed (in `problems`); connections to optional
    variables the FMU lacks are dropped (returned as "a.x -> b.y")."""
    dropped: list[str] = []
    for name, info in infos.items():
        role = comps[name].role
        if role is None:
            continue
        report = check_role(info, role, comps[name].aliases, probes=probes.get(name, 1), units=comps[name].units)
        problems.roles += [f"{name} ({info.path.name}) as {role}: {p}" for p in report.problems()]
        assumed = report.assumption()
        if assumed and report.ok:  # one line per component; the same scenario loaded again says it once
            problems.assumed.append(f"{name} ({info.path.name}) as {role}: {assumed} (the role's units); if they "
                                    f"are not, declare them in [components.{name}] units")
        absent = {r.requirement.name for r in report.rows if r.absent}
        keep = []
        for c in connections:
            end = c.start_connector if c.start_element == name else c.end_connector if c.end_element == name else None
            if end in absent:
                dropped.append(f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}")
            else:
                keep.append(c)
        connections = keep
    return connections, dropped


def _parameters(overrides: Mapping[str, Any], seed: int, system: System, system_path: Path,
                comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], where: _Where,
                problems: _Problems, family: dict[str, Distribution] | None = None,
                ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Each enabled component's parameters: the system's defaults, the scenario seed for every integer `seed`
    parameter, then the scenario's [parameters], each checked against the FMU's variable (every problem
    listed in `problems`); a distribution is checked over its whole range, drawn for `seed` and added to
    `family`. Returned twice: as given (a role's variables in the role's units) and as the FMU gets them (in
    its units)."""
    given: dict[str, dict[str, Any]] = {n: {} for n in infos}
    params: dict[str, dict[str, Any]] = {n: {} for n in infos}
    for qn, value in system.parameters.items():
        cname, _, var = qn.partition(".")
        if cname in params:
            given[cname][var] = value
            try:
                params[cname][var] = _to_fmu(infos[cname], comps[cname], var, value)
            except UnitError:  # a unit of another quantity: the role contract lists it
                params[cname][var] = value
    for name, info in infos.items():
        seed_var = info.variables.get(comps[name].aliases.get("seed", "seed"))
        if seed_var is not None and seed_var.causality == "parameter" and seed_var.kind == "integer":
            given[name]["seed"] = params[name]["seed"] = seed
    for qn, value in overrides.items():
        key = f"parameters.{qn}"
        cname, _, var = qn.partition(".")  # the schema has made sure of the dot
        if cname not in comps:
            problems.add(_err(where, key, f"a component of {system_path.name} ({', '.join(comps)})", show_got=False))
        elif cname in infos:  # a disabled component's parameters go with it
            fmu_name = comps[cname].aliases.get(var, var)

            def to_fmu(x: Any, c: str = cname, v: str = var) -> Any:
                return _to_fmu(infos[c], comps[c], v, x)

            try:
                if is_distribution(value):
                    dist = parse_distribution(value, qn, where(key), key)
                    _check_distribution(infos[cname], fmu_name, var, dist, key, where, to_fmu, comps[cname].role)
                    value = dist.sample(seed)
                    if family is not None:
                        family[qn] = dist
                given[cname][var], params[cname][var] = _checked_parameter(
                    infos[cname], fmu_name, var, value, key, where, to_fmu, comps[cname].role)
            except ScenarioError as exc:
                problems.add(exc)
            except UnitError:  # a unit of another quantity than the role's: the role contract lists it
                pass
    return given, params


def _check_distribution(info: FmuInfo, fmu_name: str, var: str, dist: Distribution, key: str, where: _Where,
                        to_fmu: Any, role: str | None) -> None:
    """Every value a distribution can draw fits the FMU's variable: its type, and its range at the ends."""
    fmu_var = info.variables.get(fmu_name)
    if fmu_var is not None and fmu_var.kind != "real" and dist.real:
        article = "an" if fmu_var.kind[0] in "aeiou" else "a"
        raise _err(where, key, f"{{ choice = [...] }} for {article} {fmu_var.kind} parameter (uniform and normal "
                               "draw real numbers)", dist.table())
    for edge in dist.support():
        try:
            _checked_parameter(info, fmu_name, var, edge, key, where, to_fmu, role)
        except ScenarioError as exc:
            reach = " (the farthest a normal draw goes; clip = [lo, hi] bounds it)" if (
                dist.kind == "normal" and dist.clip is None) else ""
            raise ScenarioError(f"{exc}, which {dist.table()} can draw{reach}") from None


def _to_fmu(info: FmuInfo, comp: _Component, var: str, value: Any) -> Any:
    """A value given for our variable `var` (in its role's unit) in the FMU's unit; as it is where either
    has no unit (a parameter the role does not name is in the FMU's own unit)."""
    fmu_name = comp.aliases.get(var, var)
    unit = role_unit(comp.role, var)
    if unit is None or fmu_name not in info.variables or not _is_number(value):
        return value
    f, o = conversion(info, fmu_name, unit, comp.units)  # the role check has refused a wrong quantity
    return value if (f, o) == IDENTITY else (value - o) / f


def _model_values(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], where: _Where,
                  problems: _Problems, given: dict[str, dict[str, Any]]) -> None:
    """Each component's `model` table into what the missions read of it (`given`): a parameter of its role
    (roles.contract) that its FMU has no variable for - a partner UAV with a power model of its own has no c1 or
    c2, one with a fixed take-off no t_vtol - with a value of the parameter's kind and range, in the role's unit.
    The FMU gets nothing of it. A parameter the FMU does have is set in [parameters], so that no value can go
    unseen by it."""
    for name, info in infos.items():
        comp = comps[name]
        reqs = {r.name: r for r in contract(comp.role) if r.causality == "parameter"} if comp.role else {}
        for var, value in comp.model.items():
            key = f"components.{name}.model.{var}"
            req = reqs.get(var)
            fmu_name = comp.aliases.get(var, var)
            if req is None:
                names = ", ".join(reqs)
                problems.add(_err(where, key, f"a parameter of the {comp.role} role ({names})" if comp.role else
                                  "a component with a role (eddy, usv_k, uav_k, or `role` in its table)", var,
                                  show_got=False))
            elif fmu_name in info.variables:
                problems.add(_err(where, key, f"a parameter that {info.path.name} has no variable for (it has "
                                              f"'{fmu_name}': set \"{name}.{var}\" in [parameters])", var,
                                  show_got=False))
            elif (req.kind == "boolean") != isinstance(value, bool):
                problems.add(_err(where, key, "true or false" if req.kind == "boolean" else
                                  f"a number, in {req.unit or 'the unit of the role'}", value))
            elif not isinstance(value, bool) and not math.isfinite(value):
                problems.add(_err(where, key, "a finite number", value))
            elif not isinstance(value, bool) and (expected := req.out_of_range(value)):
                problems.add(_err(where, key, f"{expected} (the {comp.role}'s {var}: no FMU checks it)", value))
            else:
                given[name][var] = value if isinstance(value, bool) else float(value)


_KIND_CHECKS = {"real": _is_number, "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
                "boolean": lambda v: isinstance(v, bool), "string": lambda v: isinstance(v, str),
                "binary": lambda v: False}  # TOML has no bytes: a Binary parameter keeps its start value


def _checked_parameter(info: FmuInfo, fmu_name: str, var: str, value: Any, key: str, where: _Where,
                       to_fmu: Any = None, role: str | None = None) -> tuple[Any, Any]:
    """A [parameters] value checked against the FMU variable it sets: causality, type and range (in the FMU's
    unit, after `to_fmu`). Returns it as given and as the FMU gets it."""
    fmu_var = info.variables.get(fmu_name)
    if fmu_var is None:
        # a role's parameter by our name, of a partner FMU that names it otherwise: say how to map it
        component = key.removeprefix("parameters.").partition(".")[0]
        ours = role is not None and var == fmu_name and var in {r.name for r in contract(role)}
        if ours:
            hint = f"; map '{var}' to the FMU's name in [components.{component}] aliases"
        else:  # a typo, or a mission setting (the UAV's launch time) written as a variable
            settable = [n for n, v in info.variables.items() if v.causality in ("parameter", "input")]
            hint = (f"{_close(var, settable)}; [parameters] sets FMU variables (`seaair check {info.path.name}` "
                    "lists them), [mission] the mission's settings")
        raise _err(where, key, f"a variable of {info.path.name}{hint}", var, show_got=False)
    if fmu_var.causality not in ("parameter", "input"):
        raise _err(where, key, f"a parameter or input (it is an {fmu_var.causality})", var, show_got=False)
    if not _KIND_CHECKS[fmu_var.kind](value):
        raise _err(where, key, f"a {fmu_var.kind} value", value)
    if fmu_var.kind != "real":
        fmu_value = value
    else:
        value = float(value)
        fmu_value = float(to_fmu(value)) if to_fmu is not None else value
    if fmu_var.kind != "boolean" and ((fmu_var.min is not None and fmu_value < fmu_var.min)
                                      or (fmu_var.max is not None and fmu_value > fmu_var.max)):
        converted = "" if fmu_value == value else f" in the FMU's unit ({fmu_value:g} {fmu_var.unit or ''})"
        raise _err(where, key, f"a value in [{fmu_var.min}, {fmu_var.max}]{converted}", value)
    return value, fmu_value


def _check_units(comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo], where: _Where,
                 problems: _Problems) -> None:
    """The scenario's `units`: each names a real variable of the FMU (by the FMU's name), and says what the
    FMU declares, if it declares a unit at all."""
    for name, info in infos.items():
        comp = comps[name]
        for var, unit in comp.units.items():
            key = f"components.{name}.units.{var}"
            fmu_var = info.variables.get(var)
            if fmu_var is None:
                alias = comp.aliases.get(var)
                hint = f"; {var!r} is our name for {alias!r}" if alias else _close(var, info.variables)
                problems.add(_err(where, key, f"a variable of {info.path.name}, by the FMU's name{hint}", var,
                                  show_got=False))
            elif fmu_var.kind != "real":
                problems.add(_err(where, key, f"a Real variable (it is {fmu_var.kind}: it has no unit)", var,
                                  show_got=False))
            else:
                try:
                    variable_unit(info, var, comp.units)
                except UnitError as exc:
                    problems.add(_err(where, key, f"the unit the FMU declares ({exc})", unit))


def _with_declared_units(c: Connection, comps: Mapping[str, _Component], infos: Mapping[str, FmuInfo],
                         where: _Where) -> Connection:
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
        ends_text = f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
        raise ScenarioError(f"{where()}: connection {ends_text}: units {a.name!r} and {b.name!r} measure "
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


__all__ = ["DEFAULT_START_TIME", "MAX_EXTENDS", "Scenario", "ScenarioComponent", "ScenarioError", "load_scenario",
           "resolve", "parse_sets", "parse_swaps", "apply_overrides", "contract", "find_scenario"]


def _default_name(path: Path | None) -> str:
    """The file's stem, when it is a safe name (it names the output files)."""
    if path is None:
        return "scenario"
    if re.fullmatch(NAME_PATTERN, path.stem) is None:
        raise ScenarioError(f"{path}: missing key 'name': the file name {path.stem!r} cannot name output files; "
                            f"expected a name of letters, digits, '.', '_' and '-'")
    return path.stem
