"""Role contracts: what a component must expose to play `eddy`, `usv` or `uav` in a mission.

A contract lists variables by our names, with causality, kind and unit. A partner FMU that names things
differently is mapped with aliases (our name -> the FMU's name); units need not be spelled the same, only
measure the same quantity: every value between a role variable and its FMU is converted from the FMU's
unit to the role's (orchestrator.units), an FMU without a unit may have one declared by the scenario
(`units`, keyed by the FMU's names), and one with neither is taken to be in the role's unit.
`check_role` reports every requirement, so a refusal can list everything that is missing at once.

Required means the missions read it at every run. Optional inputs and outputs are handled when absent:
connections to them are dropped (currents), the env derives them (the yaw rate `r`, from successive
headings) or reports the metric as unavailable (`energy_used`, `soc`). Parameters are all optional for a
role: a plain co-simulation needs none, and a mission that reads one (its value comes from the scenario,
else the FMU's start value) refuses a component without it by name; their units convert the scenario's
values (in the role's unit) to the FMU's.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from . import units as _units
from .fmu import FmuInfo, Variable


@dataclass(frozen=True)
class Requirement:
    name: str
    causality: str  # "input", "output" or "parameter"
    kind: str = "real"
    unit: str | None = None  # a name of orchestrator.units.UNITS: what the mission reads and writes it in
    required: bool = True
    purpose: str = ""
    lo: float | None = None  # a parameter's physical range, for values no FMU checks (a component's `model`)
    hi: float | None = None
    lo_open: bool = False    # lo itself is out (a divisor)

    def out_of_range(self, value: float) -> str | None:
        """What a value of this parameter must be, where `value` is not that; None where it is."""
        low = self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo)
        if low or (self.hi is not None and value > self.hi):
            parts = ([f"{'>' if self.lo_open else '>='} {self.lo:g}"] if self.lo is not None else []) + (
                [f"<= {self.hi:g}"] if self.hi is not None else [])
            return "a value " + " and ".join(parts)
        return None


def _parameter(name: str, unit: str | None, purpose: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False) -> Requirement:
    # every parameter is optional for the role (see the module docstring); only reals, which have units
    return Requirement(name, "parameter", "real", unit, required=False, purpose=purpose, lo=lo, hi=hi,
                       lo_open=lo_open)


def _probe_requirements(n: int) -> list[Requirement]:
    reqs = []
    for i in range(1, n + 1):
        p = f"probe[{i}]"
        reqs += [
            Requirement(f"{p}.x", "input", unit="m", purpose="probe position"),
            Requirement(f"{p}.y", "input", unit="m", purpose="probe position"),
            Requirement(f"{p}.T", "output", unit="degC", purpose="measured temperature"),
            Requirement(f"{p}.T_true", "output", unit="degC", purpose="ground truth for metrics"),
            Requirement(f"{p}.dTdx", "output", unit="K/m", purpose="ground-truth gradient for metrics"),
            Requirement(f"{p}.dTdy", "output", unit="K/m", purpose="ground-truth gradient for metrics"),
            Requirement(f"{p}.u", "output", unit="m/s", required=False, purpose="surface current"),
            Requirement(f"{p}.v", "output", unit="m/s", required=False, purpose="surface current"),
        ]
    return reqs + EDDY


EDDY = [
    Requirement("centre_x", "output", unit="m", required=False, purpose="moving centre (else where it starts)"),
    Requirement("centre_y", "output", unit="m", required=False, purpose="moving centre (else where it starts)"),
    _parameter("x0", "m", "centre at the start: without centre outputs, and the planner"),
    _parameter("y0", "m", "centre at the start: without centre outputs, and the planner"),
    _parameter("a", "m", "planner: isotherm model", lo=0.0, lo_open=True),
    _parameter("b", "m", "planner: isotherm model", lo=0.0, lo_open=True),
    _parameter("theta", "rad", "planner: isotherm model"),
    _parameter("drift_u", "m/s", "planner: isotherm model"),
    _parameter("drift_v", "m/s", "planner: isotherm model"),
]


USV = [
    Requirement("psi_cmd", "input", unit="rad", purpose="heading set-point"),
    Requirement("U_cmd", "input", unit="m/s", purpose="speed command"),
    Requirement("u_c", "input", unit="m/s", required=False, purpose="ocean current"),
    Requirement("v_c", "input", unit="m/s", required=False, purpose="ocean current"),
    Requirement("x", "output", unit="m", purpose="position"),
    Requirement("y", "output", unit="m", purpose="position"),
    Requirement("psi", "output", unit="rad", purpose="heading"),
    Requirement("U", "output", unit="m/s", purpose="speed through water"),
    Requirement("r", "output", unit="rad/s", required=False, purpose="yaw rate (absent: derived from headings)"),
    Requirement("energy_used", "output", unit="Wh", required=False,
                purpose="energy metric (absent: reported unavailable)"),
    Requirement("soc", "output", unit="1", required=False,
                purpose="battery state, battery-empty end (absent: never empty)"),
    _parameter("x0", "m", "start position (scenarios set it; start_jitter_m moves it)"),
    _parameter("y0", "m", "start position (scenarios set it; start_jitter_m moves it)"),
    _parameter("psi0", "rad", "start heading (scenarios set it)"),
    _parameter("U0", "m/s", "missions: first speed command", lo=0.0),
    _parameter("r_max", "rad/s", "missions: scale of the observed yaw rate", lo=0.0, lo_open=True),
    _parameter("U_min", "m/s", "mission 2: range of the speed action", lo=0.0, lo_open=True),
    _parameter("U_max", "m/s", "mission 2: range of the speed action", lo=0.0, lo_open=True),
]

UAV = [
    Requirement("V_cmd", "input", unit="m/s", purpose="airspeed command"),
    Requirement("launch", "input", kind="boolean", purpose="take-off"),
    Requirement("turn_back", "input", kind="boolean", required=False, purpose="early turn-back"),
    Requirement("x", "output", unit="m", purpose="position"),
    Requirement("y", "output", unit="m", purpose="position"),
    Requirement("V", "output", unit="m/s", purpose="airspeed"),
    Requirement("phase", "output", kind="integer", purpose="flight phase"),
    Requirement("energy_used", "output", unit="Wh", purpose="energy metric"),
    Requirement("soc", "output", unit="1", purpose="battery state"),
    Requirement("distance", "output", unit="m", purpose="distance metric, efficiency reward"),
    Requirement("range_left", "output", unit="m", required=False, purpose="range reserve (recorded only)"),
    _parameter("x0", "m", "mission 2: the course's origin"),
    _parameter("y0", "m", "mission 2: the course's origin"),
    _parameter("heading", "rad", "mission 2: the course"),
    _parameter("range_out", "m", "mission 2: how far it flies out", lo=0.0, lo_open=True),
    _parameter("V_min", "m/s", "mission 2: range of the speed action", lo=0.0, lo_open=True),
    _parameter("V_max", "m/s", "mission 2: range of the speed action", lo=0.0, lo_open=True),
    _parameter("E_bat", "Wh", "mission 2: scale of the energy reward", lo=0.0, lo_open=True),
    # boolean: no unit (not a _parameter); listed because mission 2 reads it, so aliases may name it
    Requirement("return_home", "parameter", "boolean", required=False,
                purpose="mission 2: lands where it took off (else at return_x, return_y)"),
    _parameter("return_x", "m", "mission 2: where it lands (return_home false)"),
    _parameter("return_y", "m", "mission 2: where it lands (return_home false)"),
    _parameter("c1", None, "mission 2: cruise power P = c1 V^3 + c2 / V (W with V in m/s)", lo=0.0,
               lo_open=True),
    _parameter("c2", None, "mission 2: cruise power P = c1 V^3 + c2 / V (W with V in m/s)", lo=0.0,
               lo_open=True),
    _parameter("t_vtol", "s", "planner: take-off time", lo=0.0),
    _parameter("E_vtol", "Wh", "mission 2: energy of the landing (battery reserve, energy bound)", lo=0.0),
    _parameter("a_max", "m/s2", "planner: acceleration model", lo=0.0, lo_open=True),
    _parameter("m", "kg", "planner: acceleration energy", lo=0.0),
    _parameter("eta", "1", "planner: acceleration energy", lo=0.0, hi=1.0, lo_open=True),
]

ROLES = ("eddy", "usv", "uav")
_ROLE_UNITS = {"eddy": {q.name: q.unit for q in _probe_requirements(1)}, "usv": {q.name: q.unit for q in USV},
               "uav": {q.name: q.unit for q in UAV}}


def contract(role: str, probes: int = 1) -> list[Requirement]:
    if role == "eddy":
        return _probe_requirements(probes)
    if role == "usv":
        return USV
    if role == "uav":
        return UAV
    raise ValueError(f"unknown role {role!r}; roles are {', '.join(ROLES)}")


def role_unit(role: str | None, name: str) -> str | None:
    """The unit the role gives our variable `name` (None: no role, not a role variable, or not a real)."""
    if role not in ROLES:
        return None
    if role == "eddy":
        name = re.sub(r"^probe\[\d+\]\.", "probe[1].", name)  # every probe has the first one's units
    return _ROLE_UNITS[role].get(name)


def role_of(component_name: str) -> str | None:
    """The role a component plays by its name in the shipped systems: eddy, usv_k, uav_k."""
    if component_name == "eddy":
        return "eddy"
    for role in ("usv", "uav"):
        if component_name.startswith(role + "_"):
            return role
    return None


@dataclass(frozen=True)
class Row:
    requirement: Requirement
    fmu_name: str
    status: str  # "ok", "missing", "optional, absent", or what is wrong
    fmu_unit: str | None = None  # the unit the FMU (or the scenario's units) gives it
    unit_source: str = ""        # "FMU", "scenario", "none" (taken to be the role's unit), "" (not checked)
    conversion: tuple[float, float] | None = None  # role = factor * fmu + offset, where the unit is known
    note: str = ""  # what an accepted FMI type changes, e.g. "Float32: values are rounded to single precision"

    @property
    def assumed(self) -> bool:
        """No unit from the FMU or the scenario for a variable the role gives a dimensioned unit."""
        return self.unit_source == "none" and self.requirement.unit not in (None, "1")

    @property
    def absent(self) -> bool:
        """An optional requirement the FMU has no variable for."""
        return self.status == "optional, absent"

    @property
    def ok(self) -> bool:
        return self.status == "ok" or self.absent


@dataclass(frozen=True)
class RoleReport:
    role: str
    fmu: str
    rows: list[Row]

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.rows)

    def problems(self) -> list[str]:
        return [f"{r.requirement.name}" + (f" (as {r.fmu_name})" if r.fmu_name != r.requirement.name else "")
                + f": {r.status}" for r in self.rows if not r.ok]

    def table(self) -> str:
        head = ("variable", "FMU variable", "causality", "type", "FMU unit", "unit", "conversion", "status")
        lines = [head]
        for r in self.rows:
            q = r.requirement
            fmu_unit = (r.fmu_unit or "none") + (" (scenario)" if r.unit_source == "scenario" else "")
            lines.append((q.name, r.fmu_name, q.causality, q.kind, fmu_unit if r.unit_source else "-",
                          q.unit or "-", _units.describe(r.fmu_unit, q.unit, r.conversion) if r.unit_source else "-",
                          r.status + ("" if q.required else " (optional)" if r.status == "ok" else "")
                          + (f"; {r.note}" if r.note else "")))
        widths = [max(len(row[i]) for row in lines) for i in range(len(head))]
        fmt = "  ".join(f"{{:<{w}}}" for w in widths)
        out = [fmt.format(*row) for row in lines]
        out.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(out)

    def assumed(self) -> list[Row]:
        """Rows whose unit is taken to be the role's because nobody declares one."""
        return [r for r in self.rows if r.assumed]

    def assumption(self) -> str | None:
        """One line naming each variable without a unit and the role's unit it is taken in, or None."""
        rows = self.assumed()
        if not rows:
            return None
        named = [(r.fmu_name if r.fmu_name == r.requirement.name else f"{r.fmu_name} (our {r.requirement.name})")
                 + f" as {r.requirement.unit}" for r in rows]
        return "no unit declared for " + ", ".join(named)


def check_role(info: FmuInfo, role: str, aliases: dict[str, str] | None = None, probes: int = 1,
               units: Mapping[str, str] | None = None) -> RoleReport:
    """Every requirement of `role` against the FMU; `units` are the scenario's declarations (the FMU's
    variable name -> a unit name of orchestrator.units.UNITS) for variables the FMU gives no unit."""
    aliases = aliases or {}
    rows = []
    for req in contract(role, probes):
        name = aliases.get(req.name, req.name)
        var = info.variables.get(name)
        unit: dict = {}
        if var is None:
            status = "missing" if req.required else "optional, absent"
        elif var.causality != req.causality and not (req.causality == "parameter" and var.causality == "input"):
            status = f"is {var.causality}, needs {req.causality}"
        elif (wrong := _type_problem(var, req)) is not None:
            status = wrong
        else:
            status, unit = _unit_status(info, name, req, units)
            if status == "ok" and var.type_name in _TYPE_NOTES:
                unit["note"] = _TYPE_NOTES[var.type_name]
        rows.append(Row(req, name, status, **unit))
    return RoleReport(role, str(info.path), rows)


# The FMI types that can play a role variable of each kind, by their real type, not their family alone:
# a real role variable takes a float (a Float32 carries fewer digits), an integer one an integer type.
_ROLE_TYPES = {
    "real": ("Float64", "Float32", "Real"),
    "integer": ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Enumeration", "Integer"),
    "boolean": ("Boolean",),
}
_NEEDS = {
    "real": "Float64 or Float32 (FMI 2.0: Real)",
    "integer": "an integer type (Int8 ... UInt64, Enumeration; FMI 2.0: Integer)",
    "boolean": "Boolean",
}
# what an accepted type changes, said in the table
_TYPE_NOTES = {
    "Float32": "Float32: values are rounded to single precision",
    "Int64": "Int64: missions read it as a float64, exact to 2**53",
    "UInt64": "UInt64: missions read it as a float64, exact to 2**53",
}


def _type_problem(var: Variable, req: Requirement) -> str | None:
    """What keeps the variable's FMI type from playing the requirement, or None."""
    if var.shape:
        return f"is a {var.type_label()} array, needs a scalar: {_NEEDS[req.kind]}"
    if var.type_name not in _ROLE_TYPES[req.kind]:
        return f"is {var.type_name}, needs {_NEEDS[req.kind]}"
    return None


def _unit_status(info: FmuInfo, name: str, req: Requirement, declared: Mapping[str, str] | None) -> tuple[str, dict]:
    """A real variable's unit against the role's: ok with its conversion, or what is wrong."""
    if req.kind != "real":
        return "ok", {}
    try:
        vu = _units.variable_unit(info, name, declared)
    except _units.UnitError as exc:
        return str(exc).removeprefix(f"{name}: "), {"unit_source": "scenario"}
    found = {"fmu_unit": vu.name, "unit_source": vu.source}
    try:
        return "ok", {**found, "conversion": _units.to_role(vu, req.unit)}
    except _units.UnitError as exc:
        return str(exc) + (" (the scenario's units)" if vu.source == "scenario" else ""), found
