"""Systems of any size: N USVs, M UAVs from K mother ships and one eddy, as an SSP 1.0 system (`seaair system`).

The system is wired as the shipped ones are (scenarios/systems/rendezvous.ssd for three USVs and a UAV), only
longer:

- `eddy`: the Eddy FMU when the vehicles need at most 8 probes, else Eddy128 (128 declared); its fixed
  parameter `n_probes` = N + M, so a step evaluates the probes the vehicles use and no more (a probe
  beyond them reads the field only when placed: fmus/eddy/eddy.c).
- `usv_0 .. usv_{N-1}`: usv_k.x, .y -> eddy.probe[k+1].x, .y (its thermometer); eddy.probe[k+1].u, .v ->
  usv_k.u_c, .v_c (the surface current drifts it).
- `uav_0 .. uav_{M-1}`: uav_j.x, .y -> eddy.probe[N+j+1].x, .y (its sea-surface thermometer reading).
- Ships are not components: a mother ship is a UAV's home, its start (x0, y0), to which it returns. UAV j
  flies from ship j mod K.

Where things start (parameters bound on each component, parameter set named after the system; a scenario
overrides any of them by component.variable):

- the eddy's centre (eddy.x0, .y0) at `centre`; its shape and temperatures stay the FMU's defaults (the
  paper's 300 m cone), for a scenario to set;
- USV k on the circle of `radius` around the centre at bearing 360 k / N degrees (from +x, counter-
  clockwise), heading clockwise along it;
- ship i on the circle of 2 `radius` at bearing 45 + 360 i / K degrees; a ship's UAVs head towards the
  centre, several of them fanned evenly over +-45 degrees about that course.

Written as an `.ssd` (FMU sources relative to it, pointing at the built FMUs) or as a self-contained `.ssp`
archive (SystemStructure.ssd and resources/*.fmu: what ecos and other SSP engines take), both with a
DefaultExperiment (start 0, stop, and the step size in the OSP annotation `seaair simulate` reads).
"""
from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from lxml import etree

from .archive import read_file
from .fmu import FmuInfo, describe
from .ssp import SSP_DEFAULT_SSD, Component, Connection, Connector, System, Unit, ssd_document
from .ssp_export import _connector, _experiment_element, _member

__all__ = ["EDDY_FMUS", "MAX_PROBES", "FleetSystem", "describe_fleet", "fleet_system", "write_fleet_system"]

RESOURCES = Path(__file__).resolve().parent.parent / "scenarios" / "systems" / "resources"
EDDY_FMUS = {8: "Eddy", 128: "Eddy128"}  # probes declared -> the shipped FMU
MAX_PROBES = max(EDDY_FMUS)
DEFAULT_RADIUS = 30_000.0  # m: USVs 30 km from the centre, ships 60 km (rendezvous-eddy: 21-49 km, 85 km)
FAN = math.pi / 4  # a ship's UAVs spread over +- 45 degrees about the course to the centre


@dataclass(frozen=True)
class FleetSystem:
    """What write_fleet_system wrote."""

    path: Path
    system: System
    eddy_fmu: str  # the model: Eddy or Eddy128
    n_probes: int
    ships: tuple[tuple[float, float], ...]  # each ship's position (the home of its UAVs)
    parameter_set: str


def _check_counts(usvs: int, uavs: int, ships: int | None) -> int:
    """The number of ships, after checking every count; a ValueError that says what is accepted."""
    for what, n, least in (("USVs", usvs, 1), ("UAVs", uavs, 0)):
        if isinstance(n, bool) or not isinstance(n, int) or n < least:
            raise ValueError(f"the number of {what} must be a whole number >= {least}, not {n!r}")
    if usvs > MAX_PROBES:
        raise ValueError(f"{usvs} USVs: at most {MAX_PROBES} (each USV samples the eddy at a probe of its own, and "
                         f"the largest Eddy FMU, {EDDY_FMUS[MAX_PROBES]}, has {MAX_PROBES})")
    if usvs + uavs > MAX_PROBES:
        raise ValueError(f"{_plural(usvs, 'USV')} and {_plural(uavs, 'UAV')} need {usvs + uavs} eddy probes (one a "
                         f"vehicle: each one's thermometer); the largest Eddy FMU, {EDDY_FMUS[MAX_PROBES]}, has "
                         f"{MAX_PROBES}")
    if ships is None:
        return 1 if uavs else 0
    if isinstance(ships, bool) or not isinstance(ships, int) or ships < 0:
        raise ValueError(f"the number of ships must be a whole number >= 1, not {ships!r}")
    if uavs == 0 and ships:
        raise ValueError(f"{ships} ships but no UAVs: a ship is the home of UAVs (give --uavs)")
    if uavs and ships < 1:
        raise ValueError(f"{_plural(uavs, 'UAV')} need at least 1 ship to fly from")
    if ships > uavs:
        raise ValueError(f"{ships} ships for {_plural(uavs, 'UAV')}: every ship is the home of at least one UAV")
    return ships


def _eddy_model(probes: int) -> str:
    return EDDY_FMUS[min(n for n in EDDY_FMUS if n >= probes)]


def _angle(a: float) -> float:
    """a in (-pi, pi]."""
    a = math.remainder(a, 2 * math.pi)
    return math.pi if a == -math.pi else a


def _mm(x: float) -> float:
    return round(x, 3)


def fleet_system(usvs: int, uavs: int, ships: int | None = None, *, name: str = "fleet",
                 radius: float = DEFAULT_RADIUS, centre: Sequence[float] = (0.0, 0.0),
                 resources: str | Path = RESOURCES) -> tuple[System, dict[str, FmuInfo]]:
    """The system of `usvs` USVs and `uavs` UAVs from `ships` mother ships (default 1, none without UAVs) around
    one eddy (see the module docstring), its FMUs from `resources`; and each component's FmuInfo."""
    system, infos, _ = _build(usvs, uavs, ships, name, radius, centre, Path(resources))
    return system, infos


def _build(usvs: int, uavs: int, ships: int | None, name: str, radius: float, centre: Sequence[float],
           resources: Path) -> tuple[System, dict[str, FmuInfo], list[tuple[float, float]]]:
    ships = _check_counts(usvs, uavs, ships)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"the radius must be a positive number of metres, not {radius!r}")
    cx, cy = (float(c) for c in centre)
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise ValueError(f"the centre must be two finite numbers (x, y in m), not {tuple(centre)!r}")
    if max(abs(cx), abs(cy)) + 2 * radius > 1e8:
        raise ValueError(f"centre {cx:g}, {cy:g} m with radius {radius:g} m puts vehicles beyond +-1e8 m")
    probes = usvs + uavs
    models = {"eddy": _eddy_model(probes), "usv": "USV", "uav": "UAV"}
    infos_by_model: dict[str, FmuInfo] = {}
    for model in models.values():
        path = resources / f"{model}.fmu"
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: build the FMUs with `make fmus`")
        infos_by_model[model] = describe(path)
    usv_names = [f"usv_{k}" for k in range(usvs)]
    uav_names = [f"uav_{j}" for j in range(uavs)]
    infos = {"eddy": infos_by_model[models["eddy"]]}
    infos.update({n: infos_by_model["USV"] for n in usv_names})
    infos.update({n: infos_by_model["UAV"] for n in uav_names})

    units: dict[str, Unit] = {}
    connectors: dict[str, dict[str, Connector]] = {n: {} for n in infos}

    def declare(comp: str, var: str, kind: str) -> None:
        connectors[comp][var] = _connector(infos[comp], comp, var, kind, {}, units)

    # connectors in the shipped systems' order: the eddy's probe positions, then the currents it gives
    for p in range(1, probes + 1):
        declare("eddy", f"probe[{p}].x", "input")
        declare("eddy", f"probe[{p}].y", "input")
    for p in range(1, usvs + 1):
        declare("eddy", f"probe[{p}].u", "output")
        declare("eddy", f"probe[{p}].v", "output")
    connections: list[Connection] = []
    for k, usv in enumerate(usv_names):
        for var, kind in (("x", "output"), ("y", "output"), ("u_c", "input"), ("v_c", "input")):
            declare(usv, var, kind)
        probe = f"probe[{k + 1}]"
        connections += [Connection(usv, "x", "eddy", f"{probe}.x"), Connection(usv, "y", "eddy", f"{probe}.y"),
                        Connection("eddy", f"{probe}.u", usv, "u_c"), Connection("eddy", f"{probe}.v", usv, "v_c")]
    for j, uav in enumerate(uav_names):
        declare(uav, "x", "output")
        declare(uav, "y", "output")
        probe = f"probe[{usvs + j + 1}]"
        connections += [Connection(uav, "x", "eddy", f"{probe}.x"), Connection(uav, "y", "eddy", f"{probe}.y")]

    parameters: dict[str, float | int | bool] = {"eddy.n_probes": probes, "eddy.x0": cx, "eddy.y0": cy}
    for k, usv in enumerate(usv_names):
        b = 2 * math.pi * k / usvs
        parameters[f"{usv}.x0"] = _mm(cx + radius * math.cos(b))
        parameters[f"{usv}.y0"] = _mm(cy + radius * math.sin(b))
        parameters[f"{usv}.psi0"] = _angle(b - math.pi / 2)  # clockwise along the circle
    homes = [(_mm(cx + 2 * radius * math.cos(b)), _mm(cy + 2 * radius * math.sin(b)))
             for b in (math.pi / 4 + 2 * math.pi * i / ships for i in range(ships))]
    for j, uav in enumerate(uav_names):
        i = j % ships
        sx, sy = homes[i]
        crew = len(range(i, uavs, ships))  # the UAVs of ship i
        fan = 0.0 if crew == 1 else -FAN + 2 * FAN * (j // ships) / (crew - 1)
        parameters[f"{uav}.x0"] = sx
        parameters[f"{uav}.y0"] = sy
        parameters[f"{uav}.heading"] = _angle(math.atan2(cy - sy, cx - sx) + fan)

    components = {n: Component(n, infos[n].path, connectors=connectors[n]) for n in infos}
    system = System(name=name, components=components, connections=connections, parameters=parameters, units=units)
    return system, infos, homes


def _plural(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _fleet_text(usvs: int, uavs: int, ships: int) -> str:
    """'10 USVs, 2 UAVs from 1 ship' or '3 USVs, no UAVs'."""
    air = f"{_plural(uavs, 'UAV')} from {_plural(ships, 'ship')}" if uavs else "no UAVs"
    return f"{_plural(usvs, 'USV')}, {air}"


def _comment(usvs: int, uavs: int, ships: int, eddy: str) -> str:
    p = usvs + uavs
    # (no double hyphen: an XML comment cannot hold one)
    lines = [f"A fleet of {_fleet_text(usvs, uavs, ships)} around one eddy, written by `seaair system` "
             f"(orchestrator/fleet_system.py).",
             f"eddy: {eddy}, n_probes = {p}. usv_k.x, .y -> eddy.probe[k+1].x, .y and eddy.probe[k+1].u, .v -> "
             f"usv_k.u_c, .v_c (k = 0..{usvs - 1})" + (f"; uav_j.x, .y -> eddy.probe[{usvs + 1}+j].x, .y "
                                                         f"(j = 0..{uavs - 1})." if uavs else "."),
             "A ship is its UAVs' home (x0, y0); uav_j flies from ship j mod K. Start values are bound on each "
             "component; scenarios override them by component.variable."]
    return "\n       ".join([" " + lines[0], *lines[1:]]) + " "


def write_fleet_system(path: str | Path, usvs: int, uavs: int, ships: int | None = None, *,
                       name: str | None = None, radius: float = DEFAULT_RADIUS,
                       centre: Sequence[float] = (0.0, 0.0), step_size: float = 1.0, stop_time: float = 600.0,
                       resources: str | Path = RESOURCES) -> FleetSystem:
    """Write the fleet system (fleet_system) to `path`: an `.ssd` whose FMU sources are relative paths to
    `resources`, or an `.ssp` archive holding the FMUs. The system and its parameter set are named `name`
    (default: the file's stem). The file is written beside itself and renamed onto `path`: a failure leaves
    what was there."""
    path = Path(path).absolute()
    suffix = path.suffix.lower()
    if suffix not in (".ssd", ".ssp"):
        raise ValueError(f"{path.name}: write a system as .ssd (FMUs referenced where they are built) or .ssp "
                         f"(an archive holding them)")
    for what, value in (("step size", step_size), ("stop time", stop_time)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"the {what} must be a positive number of seconds, not {value!r}")
    name = name or path.stem
    system, infos, homes = _build(usvs, uavs, ships, name, radius, centre, Path(resources))
    written, archived = system, {}
    if suffix == ".ssp":  # each FMU once, under resources/ in the archive
        comps = {}
        for n, comp in system.components.items():
            member = f"resources/{comp.source.name}"
            if member not in archived:
                archived[member] = read_file(comp.source, what="FMU")[0]
            comps[n] = replace(comp, source=path.parent / member)
        written = replace(system, components=comps)
    root = ssd_document(written, path.parent, bindings="component", parameter_set=name, where=path)
    root.insert(0, etree.Comment(_comment(usvs, uavs, len(homes), infos["eddy"].model_name)))
    root.append(_experiment_element(stop_time, step_size))
    text = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            if suffix == ".ssp":
                with zipfile.ZipFile(f, "w") as zf:
                    _member(zf, SSP_DEFAULT_SSD, text, zipfile.ZIP_DEFLATED)
                    for member, data in archived.items():
                        _member(zf, member, data, zipfile.ZIP_STORED)  # an FMU is a zip already
            else:
                f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return FleetSystem(path, system, infos["eddy"].model_name, usvs + uavs, tuple(homes), name)


def describe_fleet(done: FleetSystem) -> str:
    """One line on what was written, for the command."""
    s = done.system
    usvs = sum(n.startswith("usv_") for n in s.components)
    uavs = sum(n.startswith("uav_") for n in s.components)
    return (f"wrote {done.path.name}: {_fleet_text(usvs, uavs, len(done.ships))}, eddy {done.eddy_fmu} with "
            f"n_probes = {done.n_probes}; {len(s.components)} components, {len(s.connections)} connections, "
            f"parameter set {done.parameter_set!r}")
