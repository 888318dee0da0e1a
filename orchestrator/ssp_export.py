"""A scenario as an SSP 1.0 archive that other SSP engines run: what `seaair export` writes.

    SystemStructure.ssd
    resources/Eddy.fmu          each FMU the scenario runs, once, byte for byte the file the scenario loaded
    resources/USV.fmu           (a swapped partner FMU too; components that share a file share the entry)

What the SystemStructure.ssd holds, and why in that form:

- The scenario's enabled components (a disabled one is left out with its connections and parameters), each
  with typed connectors named by the FMU's own variables (aliases resolved: SSP matches connectors to FMU
  variables by name) and the units the FMU (or the scenario's `units` table) gives them, in `ssd:Units`.
- The scenario's connections. The master multiplies a connection's linear transformation with the unit
  conversion between its two ends; ecos applies the transformation and converts no units, so where a
  conversion is not the identity the whole (factor, offset) goes into the `ssc:LinearTransformation` and the
  connection says `suppressUnitConversion="true"` (an SSP tool that converts units must not do it twice).
- The scenario's resolved parameters (the system's defaults, the scenario seed for an integer `seed`
  parameter, the scenario's [parameters], in the FMU's units and by the FMU's names) as a component-level
  `ssd:ParameterBindings` with an inline `ssv:ParameterSet` on each `ssd:Component`. Names relative to the
  component are what every reader agrees on: ecos reads bindings on components only (a system-level set of
  `component.variable` names reaches no instance), ignores a binding's `prefix` and matches a set's names to
  the variables of the instance it is bound to; fmpy's reader keeps each component's bindings with it; and
  read_ssd merges them back into `component.variable` parameters. The set is named after
  the scenario: ecos applies a set only when asked for it by name (`ecos simulate --parameterSet NAME`,
  `EcosSimulation.init(parameter_set=NAME)`).
- `ssd:DefaultExperiment` with startTime 0 and stopTime the scenario's duration. SSP 1.0 has no attribute for
  the step size; it goes into the DefaultExperiment annotation that OSP tools define
  (`com.opensimulationplatform`: `osp:Algorithm/osp:FixedStepAlgorithm baseStepSize`), which libcosim reads
  and `seaair simulate` reads back (read_experiment); ecos parses it but takes the step from its caller.

What SSP 1.0 cannot say, the export refuses rather than drops: the Gauss-Seidel algorithm and components that
step every N communication steps (ecos and libcosim step every component with the base step, Jacobi).
"""
from __future__ import annotations

import hashlib
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lxml import etree

from .archive import read_file
from .fmu import FmuInfo, describe, unit_conversion
from .ssp import (
    SSC_NS,
    SSD_NS,
    SSP_DEFAULT_SSD,
    Component,
    Connection,
    Connector,
    SspError,
    System,
    Unit,
    _format_double,
    _Reader,
    ssd_document,
)
from .units import IDENTITY, UnitError, variable_unit

if TYPE_CHECKING:  # only the type: the export needs a resolved scenario, not the loader
    from .scenario import Scenario

__all__ = ["Experiment", "Export", "OSP_ANNOTATION", "OSP_NS", "export_scenario", "read_experiment",
           "scenario_system"]

OSP_ANNOTATION = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
_SSP_TYPES = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}
_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
# Fixed member times: the same scenario and FMUs give the same archive bytes.
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class Experiment:
    """An ssd:DefaultExperiment: start and stop time [s] and the step size of its OSP annotation [s]."""

    start_time: float | None = None
    stop_time: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class Export:
    """What export_scenario wrote."""

    path: Path
    parameter_set: str  # the name of every component's ssv:ParameterSet
    components: tuple[str, ...]
    resources: dict[str, str]  # archive member -> the FMU file it is a copy of


# ------------------------------------------------------------------------------------------ the system


def _connector(info: FmuInfo, comp: str, fmu_name: str, implied: str, declared: Mapping[str, str],
               units: dict[str, Unit]) -> Connector:
    """The connector of an FMU variable: its causality as kind, its SSP type, its unit (added to `units`)."""
    var = info.variables.get(fmu_name)
    if var is None:
        raise SspError(f"component {comp} ({info.path.name}) has no variable {fmu_name!r}")
    type_name = _SSP_TYPES.get(var.kind)
    if type_name is None or var.shape:
        raise SspError(f"{comp}.{fmu_name} is a {var.type_label()}: an SSP 1.0 connector carries a scalar "
                       f"Real, Integer, Boolean or String")
    kind = var.causality if var.causality in _KINDS else implied
    unit_name = None
    if var.kind == "real":
        try:
            vu = variable_unit(info, fmu_name, declared)
        except UnitError as exc:
            raise SspError(f"{comp}.{fmu_name}: {exc}") from None
        if vu.name is not None and vu.unit is not None:
            e = vu.unit.exponents
            unit = Unit(vu.name, kg=e[0], m=e[1], s=e[2], A=e[3], K=e[4], mol=e[5], cd=e[6], rad=e[7],
                        factor=vu.unit.factor, offset=vu.unit.offset)
            if units.setdefault(vu.name, unit) != unit:
                raise SspError(f"{comp}.{fmu_name}: unit {vu.name!r} means something else than in another "
                               f"component ({units[vu.name]} / {unit}); one SSD cannot hold both")
            unit_name = vu.name
    return Connector(fmu_name, kind, type_name, unit_name)


def _ssv_value(info: FmuInfo, comp: str, fmu_name: str, value: Any) -> float | int | bool:
    """A parameter value in the SSP type of the FMU variable it sets, so that every reader sets it as that type."""
    var = info.variables.get(fmu_name)
    if var is None:
        raise SspError(f"parameter {comp}.{fmu_name}: {info.path.name} has no such variable")
    if var.kind == "real" and not isinstance(value, bool):
        return float(value)
    if var.kind == "integer" and isinstance(value, int) and not isinstance(value, bool):
        return int(value)
    if var.kind == "boolean" and isinstance(value, bool):
        return value
    raise SspError(f"parameter {comp}.{fmu_name}: value {value!r} cannot be an SSP value of the FMU's "
                   f"{var.type_label()} variable")


def scenario_system(scenario: Scenario, folder: str | Path) -> tuple[System, dict[str, FmuInfo]]:
    """The system a scenario runs, as SSP can say it: its enabled components with sources under
    `folder`/resources/, FMU variable names throughout, connections with the master's whole transformation,
    and every component's resolved parameters. Also returns each component's FmuInfo."""
    if scenario.algorithm != "jacobi":
        raise SspError(f"scenario {scenario.name}: algorithm {scenario.algorithm!r} cannot be exported; SSP 1.0 "
                       f"engines (ecos, libcosim) step all components on the same inputs (jacobi)")
    stepped = [c.name for c in scenario.components if c.decimation != 1]
    if stepped:
        raise SspError(f"scenario {scenario.name}: {', '.join(stepped)} step every N communication steps "
                       f"(decimation); the export cannot say that so that every engine reads it alike")
    folder = Path(folder)
    infos = {c.name: describe(c.path) for c in scenario.components}
    specs = {c.name: c for c in scenario.components}
    declared = {c.name: dict(getattr(c, "units", {}) or {}) for c in scenario.components}
    members = _resource_names(infos)
    units: dict[str, Unit] = {}
    connectors: dict[str, dict[str, Connector]] = {n: {} for n in specs}
    connections = []
    for c in scenario.connections:
        ends = []
        for element, ours, implied in ((c.start_element, c.start_connector, "output"),
                                       (c.end_element, c.end_connector, "input")):
            if element not in specs:
                raise SspError(f"connection {c.start_element}.{c.start_connector} -> {c.end_element}."
                               f"{c.end_connector}: {element!r} is not an enabled component")
            fmu_name = specs[element].aliases.get(ours, ours)
            k = _connector(infos[element], element, fmu_name, implied, declared[element], units)
            connectors[element].setdefault(fmu_name, k)
            ends.append(fmu_name)
        (sv, dv) = (infos[c.start_element].variables[ends[0]], infos[c.end_element].variables[ends[1]])
        factor, offset, suppress = c.factor, c.offset, c.suppress_unit_conversion
        if sv.kind == "real" and not suppress:
            # As Master._link: the transformation applies in the source's unit, then units convert.
            try:
                uf, uo = unit_conversion(infos[c.start_element], sv.unit, infos[c.end_element], dv.unit)
            except ValueError as exc:
                raise SspError(f"connection {c.start_element}.{ends[0]} -> {c.end_element}.{ends[1]}: "
                               f"{exc}") from None
            if (uf, uo) != IDENTITY:
                factor, offset, suppress = factor * uf, offset * uf + uo, True
        connections.append(Connection(c.start_element, ends[0], c.end_element, ends[1], factor, offset,
                                      suppress))
    parameters: dict[str, float | int | bool] = {}
    for name, spec in specs.items():
        for ours, value in spec.parameters.items():  # the FMU's units already (Scenario resolves them)
            fmu_name = spec.aliases.get(ours, ours)
            parameters[f"{name}.{fmu_name}"] = _ssv_value(infos[name], name, fmu_name, value)
    components = {n: Component(n, folder / members[n], connectors=connectors[n]) for n in specs}
    system = System(name=scenario.name, components=components, connections=connections, parameters=parameters,
                    units=units)
    return system, infos


def _resource_names(infos: Mapping[str, FmuInfo]) -> dict[str, str]:
    """Each component's archive member: resources/<file name>, one per FMU content (by SHA-256); a name
    that two different FMUs share, even only by case (a case-insensitive file system merges them), gets
    the start of the hash."""
    by_hash: dict[str, str] = {}
    taken: set[str] = set()
    out = {}
    for name, info in infos.items():
        member = by_hash.get(info.sha256)
        if member is None:
            member = f"resources/{info.path.name}"
            if member.casefold() in taken:
                member = f"resources/{info.path.stem}-{info.sha256[:12]}{info.path.suffix}"
            by_hash[info.sha256] = member
            taken.add(member.casefold())
        out[name] = member
    return out


# ---------------------------------------------------------------------------------------- the experiment


def _experiment_element(stop_time: float, step_size: float) -> etree._Element:
    el = etree.Element(etree.QName(SSD_NS, "DefaultExperiment"), startTime="0.0",
                       stopTime=_format_double(stop_time))
    annotations = etree.SubElement(el, etree.QName(SSD_NS, "Annotations"))
    # The "osp" prefix declared on the annotation itself: OSP tools match prefixed tag names as written.
    annotation = etree.SubElement(annotations, etree.QName(SSC_NS, "Annotation"), type=OSP_ANNOTATION,
                                  nsmap={"osp": OSP_NS})
    algorithm = etree.SubElement(annotation, etree.QName(OSP_NS, "Algorithm"))
    etree.SubElement(algorithm, etree.QName(OSP_NS, "FixedStepAlgorithm"), baseStepSize=_format_double(step_size))
    return el


def read_experiment(ssd: str | Path) -> Experiment:
    """The ssd:DefaultExperiment of an .ssd file: start and stop time, and the step size of its OSP
    FixedStepAlgorithm annotation; None for what it does not give (or an .ssd without one)."""
    try:
        root = etree.parse(str(ssd)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        raise SspError(f"{ssd}: cannot be read: {exc}") from None
    el = root.find(f"{{{SSD_NS}}}DefaultExperiment")
    if el is None:
        return Experiment()

    number = _Reader(Path(ssd)).number  # the reader's own xs:double check and message
    step = None
    for fixed in el.iterfind(f"{{{SSD_NS}}}Annotations/{{{SSC_NS}}}Annotation[@type='{OSP_ANNOTATION}']"
                             f"/{{{OSP_NS}}}Algorithm/{{{OSP_NS}}}FixedStepAlgorithm"):
        step = number(fixed, "baseStepSize", None)
    return Experiment(number(el, "startTime", None), number(el, "stopTime", None), step)


# ------------------------------------------------------------------------------------------- the archive


def export_scenario(scenario: Scenario, path: str | Path) -> Export:
    """Write `scenario` as an SSP archive at `path` (see the module docstring). The archive is written to a
    temporary file beside it and renamed onto it: a failed export never leaves a half archive, nor destroys
    a file that was there."""
    path = Path(path).absolute()
    system, infos = scenario_system(scenario, path.parent)
    root = ssd_document(system, path.parent, bindings="component", parameter_set=scenario.name, where=path)
    root.append(_experiment_element(scenario.duration, scenario.step_size))
    ssd = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    resources: dict[str, bytes] = {}
    copied: dict[str, str] = {}
    for name, comp in system.components.items():
        member = comp.source.relative_to(path.parent).as_posix()
        if member in resources:
            continue
        info = infos[name]
        data, _ = read_file(info.path, what="FMU")
        sha = hashlib.sha256(data).hexdigest()
        pinned = scenario.pins.get(name)
        if sha != info.sha256 or (pinned is not None and sha != pinned):
            # The bytes copied must be the FMU the scenario loaded (and pinned), not a file replaced since.
            raise SspError(f"{info.path} changed after the scenario was loaded (SHA-256 {info.sha256}, now "
                           f"{sha}); not exported")
        resources[member] = data
        copied[member] = str(info.path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            with zipfile.ZipFile(f, "w") as zf:
                _member(zf, SSP_DEFAULT_SSD, ssd, zipfile.ZIP_DEFLATED)
                for member, data in resources.items():
                    _member(zf, member, data, zipfile.ZIP_STORED)  # an FMU is a zip already
            f.flush()
            os.fsync(f.fileno())  # on disk before the rename makes it the archive
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return Export(path, scenario.name, tuple(system.components), copied)


def _member(zf: zipfile.ZipFile, name: str, data: bytes, compression: int) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
    info.compress_type = compression
    info.external_attr = 0o100644 << 16  # a regular file, rw-r--r--
    zf.writestr(info, data)
