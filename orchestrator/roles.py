"""Role contracts: what a component must expose to play `eddy`, `usv` or `uav` in a mission.

A contract lists variables by our names, with causality, kind and unit. A partner FMU that names things
differently is mapped with aliases (our name -> the FMU's name); units need not be spelled the same, only
measure the same quantity (the master converts). `check_role` reports every requirement, so a refusal can
list everything that is missing at once.
"""
from __future__ import annotations

from dataclasses import dataclass

from .fmu import FmuInfo, UnitDef

# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) of the units contracts use.
_SI = {
    "m": (0, 1, 0, 0, 0, 0, 0, 0),
    "m/s": (0, 1, -1, 0, 0, 0, 0, 0),
    "rad": (0, 0, 0, 0, 0, 0, 0, 1),
    "rad/s": (0, 0, -1, 0, 0, 0, 0, 1),
    "degC": (0, 0, 0, 0, 1, 0, 0, 0),
    "K/m": (0, -1, 0, 0, 1, 0, 0, 0),
    "Wh": (1, 2, -2, 0, 0, 0, 0, 0),
    "1": (0, 0, 0, 0, 0, 0, 0, 0),
}


@dataclass(frozen=True)
class Requirement:
    name: str
    causality: str  # "input", "output" or "parameter"
    kind: str = "real"
    unit: str | None = None
    required: bool = True
    purpose: str = ""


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
    return reqs


USV = [
    Requirement("psi_cmd", "input", unit="rad", purpose="heading set-point"),
    Requirement("U_cmd", "input", unit="m/s", purpose="speed command"),
    Requirement("u_c", "input", unit="m/s", required=False, purpose="ocean current"),
    Requirement("v_c", "input", unit="m/s", required=False, purpose="ocean current"),
    Requirement("x", "output", unit="m", purpose="position"),
    Requirement("y", "output", unit="m", purpose="position"),
    Requirement("psi", "output", unit="rad", purpose="heading"),
    Requirement("U", "output", unit="m/s", purpose="speed through water"),
    Requirement("r", "output", unit="rad/s", required=False, purpose="yaw rate"),
    Requirement("energy_used", "output", unit="Wh", required=False, purpose="energy metric"),
    Requirement("soc", "output", unit="1", required=False, purpose="battery state"),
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
    Requirement("distance", "output", unit="m", required=False, purpose="distance metric"),
    Requirement("range_left", "output", unit="m", required=False, purpose="range reserve"),
]

ROLES = ("eddy", "usv", "uav")


def contract(role: str, probes: int = 1) -> list[Requirement]:
    if role == "eddy":
        return _probe_requirements(probes)
    if role == "usv":
        return USV
    if role == "uav":
        return UAV
    raise ValueError(f"unknown role {role!r}; roles are {', '.join(ROLES)}")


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

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "optional, absent")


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
        head = ("variable", "FMU variable", "causality", "type", "unit", "status")
        lines = [head]
        for r in self.rows:
            q = r.requirement
            lines.append((q.name, r.fmu_name, q.causality, q.kind, q.unit or "-",
                          r.status + ("" if q.required else " (optional)" if r.status == "ok" else "")))
        widths = [max(len(row[i]) for row in lines) for i in range(len(head))]
        fmt = "  ".join(f"{{:<{w}}}" for w in widths)
        out = [fmt.format(*row) for row in lines]
        out.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(out)


def _unit_ok(info: FmuInfo, unit: str | None, wanted: str | None) -> bool:
    if wanted is None:
        return True
    if unit is None:
        return wanted == "1"  # a dimensionless value may leave its unit out
    u: UnitDef | None = info.units.get(unit)
    if u is None:
        return unit == wanted
    return u.exponents == _SI[wanted]


def check_role(info: FmuInfo, role: str, aliases: dict[str, str] | None = None, probes: int = 1) -> RoleReport:
    aliases = aliases or {}
    rows = []
    for req in contract(role, probes):
        name = aliases.get(req.name, req.name)
        var = info.variables.get(name)
        if var is None:
            status = "missing" if req.required else "optional, absent"
        elif var.causality != req.causality and not (req.causality == "parameter" and var.causality == "input"):
            status = f"is {var.causality}, needs {req.causality}"
        elif var.kind != req.kind:
            status = f"is {var.kind}, needs {req.kind}"
        elif req.kind == "real" and not _unit_ok(info, var.unit, req.unit):
            status = f"unit {var.unit or 'none'} does not measure {req.unit}"
        else:
            status = "ok"
        rows.append(Row(req, name, status))
    return RoleReport(role, str(info.path), rows)
