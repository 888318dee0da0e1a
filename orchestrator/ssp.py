"""SSP 1.0 System Structure Descriptions: read, write and validate `.ssd` files (and `.ssp` archives).

A system is a flat set of FMU components, the connections between their connectors and parameter
values bound by `"component.variable"` names. That is the subset of SSP 1.0 the master needs; anything
beyond it (nested systems, signal dictionaries, connections to system connectors, parameter mappings,
non-linear transformations) is refused with an `SspError` rather than silently ignored, because a
half-read system would simulate something other than what the file says.

Element and attribute names follow the normative SSP 1.0 XSDs bundled with fmpy (`fmpy/ssp/schema`).
"""
from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path, PurePosixPath
from urllib.parse import quote, unquote, urlsplit
from urllib.request import url2pathname

from lxml import etree

from .archive import ArchiveError, unpack

__all__ = [
    "Component",
    "Connection",
    "Connector",
    "SspError",
    "System",
    "Unit",
    "read_ssd",
    "ssd_document",
    "validate_ssd",
    "write_ssd",
]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB_NS = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
_PREFIX = {SSD_NS: "ssd", SSC_NS: "ssc", SSV_NS: "ssv", SSM_NS: "ssm", SSB_NS: "ssb"}

FMU_KIND = "application/x-fmu-sharedlibrary"
PARAMETER_SET_KIND = "application/x-ssp-parameter-set"
SSP_DEFAULT_SSD = "SystemStructure.ssd"
CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String")
_XS_INT = (-(2**31), 2**31 - 1)
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

ParameterValue = float | int | bool


class SspError(ValueError):
    """A system structure that cannot be read or written; the message names file, element and expectation."""


@dataclass(frozen=True)
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0  # ssc:LinearTransformation; identity when absent
    offset: float = 0.0
    # SSP: where the two ends' units differ the master converts, unless the author says the
    # transformation already is the whole conversion.
    suppress_unit_conversion: bool = False


@dataclass(frozen=True)
class Connector:
    """One ssd:Connector: a variable of the component's FMU that the system refers to."""

    name: str
    kind: str  # input | output | parameter | calculatedParameter | inout
    type: str | None = None  # Real | Integer | Boolean | String; None when the document gives no type
    unit: str | None = None  # name of an ssd:Units entry (Real only)


@dataclass(frozen=True)
class Unit:
    """An ssc:Unit: value_in_SI = factor * value + offset, SI dimension by base-unit exponents."""

    name: str
    kg: int = 0
    m: int = 0
    s: int = 0
    A: int = 0
    K: int = 0
    mol: int = 0
    cd: int = 0
    rad: int = 0
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class Component:
    name: str
    source: Path  # absolute path of the FMU (resolved relative to the .ssd file's folder)
    kind: str = FMU_KIND
    connectors: dict[str, Connector] = field(default_factory=dict)  # declared ssd:Connectors, by name


@dataclass
class System:
    name: str
    components: dict[str, Component]  # in document order
    connections: list[Connection]
    parameters: dict[str, ParameterValue]  # "component.variable" -> value
    path: Path | None = None  # the .ssd this was read from
    units: dict[str, Unit] = field(default_factory=dict)  # ssd:Units, by name


# --------------------------------------------------------------------------------------------- helpers


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _describe(el: etree._Element) -> str:
    """`<ssd:Component name='usv_0'> (line 12)`: how an element is named in error messages."""
    qname = etree.QName(el)
    tag = f"{_PREFIX.get(qname.namespace or '', '')}:{qname.localname}".lstrip(":")
    name = el.get("name")
    label = f"<{tag} name='{name}'>" if name is not None else f"<{tag}>"
    return f"{label} (line {el.sourceline})" if el.sourceline else label


def _children(el: etree._Element, ns: str, tag: str) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str) and c.tag == _q(ns, tag)]


def _child(el: etree._Element, ns: str, tag: str) -> etree._Element | None:
    found = _children(el, ns, tag)
    return found[0] if found else None


def _elements(el: etree._Element) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str)]  # skip comments and processing instructions


class _Reader:
    """Parses one .ssd file; keeps the file name so that every error can name it."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, el: etree._Element | None, what: str) -> SspError:
        where = f"{self.path}: {_describe(el)}: " if el is not None else f"{self.path}: "
        return SspError(where + what)

    def attr(self, el: etree._Element, name: str) -> str:
        value = el.get(name)
        if value is None or value == "":
            raise self.error(el, f"expected a non-empty attribute '{name}'")
        return value

    def number(self, el: etree._Element, name: str, default: float) -> float:
        text = el.get(name)
        if text is None:
            return default
        try:
            return float(text)
        except ValueError:
            raise self.error(el, f"attribute '{name}' must be an xs:double, got {text!r}") from None

    def integer(self, el: etree._Element, name: str, default: int) -> int:
        text = el.get(name)
        if text is None:
            return default
        try:
            return int(text.strip())
        except ValueError:
            raise self.error(el, f"attribute '{name}' must be an xs:int, got {text!r}") from None

    # ----------------------------------------------------------------------------------------- document

    def read(self) -> System:
        try:
            root = etree.parse(str(self.path)).getroot()
        except OSError as exc:
            raise SspError(f"{self.path}: cannot be read: {exc}") from exc
        except etree.XMLSyntaxError as exc:
            raise SspError(f"{self.path}: not well-formed XML: {exc}") from exc
        if root.tag != _q(SSD_NS, "SystemStructureDescription"):
            raise self.error(root, f"expected the root element <ssd:SystemStructureDescription> in "
                                   f"namespace {SSD_NS}")
        units = self.units(root)
        system_el = _child(root, SSD_NS, "System")
        if system_el is None:
            raise self.error(root, "expected a child element <ssd:System>")
        return self.system(system_el, units)

    def units(self, root: etree._Element) -> dict[str, Unit]:
        units: dict[str, Unit] = {}
        units_el = _child(root, SSD_NS, "Units")
        for u in _children(units_el, SSC_NS, "Unit") if units_el is not None else []:
            name = self.attr(u, "name")
            base = _child(u, SSC_NS, "BaseUnit")
            if base is None:
                raise self.error(u, "expected a child element <ssc:BaseUnit>")
            if name in units:
                raise self.error(u, f"unit '{name}' is declared twice")
            units[name] = Unit(name, **{b: self.integer(base, b, 0) for b in _BASE_UNITS},
                               factor=self.number(base, "factor", 1.0),
                               offset=self.number(base, "offset", 0.0))
        return units

    def system(self, el: etree._Element, units: dict[str, Unit]) -> System:
        name = self.attr(el, "name")
        for unsupported in ("SignalDictionaries",):
            if _child(el, SSD_NS, unsupported) is not None:
                raise self.error(_child(el, SSD_NS, unsupported), "signal dictionaries are not supported")
        components: dict[str, Component] = {}
        elements_el = _child(el, SSD_NS, "Elements")
        for c in _elements(elements_el) if elements_el is not None else []:
            if c.tag != _q(SSD_NS, "Component"):
                raise self.error(c, "only <ssd:Component> elements are supported in <ssd:Elements> "
                                    "(nested systems and signal dictionary references are not)")
            comp = self.component(c, units)
            if comp.name in components:
                raise self.error(c, f"component name '{comp.name}' is used twice; names must be unique")
            components[comp.name] = comp
        connections = self.connections(el, components)
        # Component-level bindings first so that the enclosing system's bindings override them: the
        # system is the context that configures its parts.
        parameters: dict[str, ParameterValue] = {}
        for c in _children(elements_el, SSD_NS, "Component") if elements_el is not None else []:
            parameters.update(self.bindings(c, components, owner=c.get("name")))
        parameters.update(self.bindings(el, components, owner=None))
        return System(name=name, components=components, connections=connections, parameters=parameters,
                      path=self.path, units=units)

    def component(self, el: etree._Element, units: dict[str, Unit]) -> Component:
        name = self.attr(el, "name")
        source = el.get("source")
        if not source:
            raise self.error(el, "expected attribute 'source' with the URI of the component's FMU")
        kind = el.get("type", FMU_KIND)
        connectors: dict[str, Connector] = {}
        connectors_el = _child(el, SSD_NS, "Connectors")
        for k in _children(connectors_el, SSD_NS, "Connector") if connectors_el is not None else []:
            connector = self.connector(k, units)
            if connector.name in connectors:
                raise self.error(k, f"connector '{connector.name}' is declared twice in component '{name}'")
            connectors[connector.name] = connector
        return Component(name=name, source=self.resolve_source(el, source), kind=kind, connectors=connectors)

    def resolve_source(self, el: etree._Element, source: str) -> Path:
        parts = urlsplit(source)
        if parts.fragment:
            raise self.error(el, f"source {source!r}: fragment identifiers (SSD variants, '#system' "
                                 f"references) are not supported")
        if parts.scheme == "file":
            return Path(url2pathname(parts.path)).resolve()
        if parts.scheme and len(parts.scheme) > 1:  # one letter is a Windows drive, not a scheme
            raise self.error(el, f"source {source!r}: expected a relative URI or a file: URI, "
                                 f"not scheme '{parts.scheme}'")
        path = Path(unquote(source))
        return (path if path.is_absolute() else self.path.parent / path).resolve()

    def connector(self, el: etree._Element, units: dict[str, Unit]) -> Connector:
        name = self.attr(el, "name")
        kind = self.attr(el, "kind")
        if kind not in CONNECTOR_KINDS:
            raise self.error(el, f"attribute 'kind' must be one of {', '.join(CONNECTOR_KINDS)}, "
                                 f"got {kind!r}")
        type_el = next((c for c in _elements(el) if etree.QName(c).namespace == SSC_NS), None)
        if type_el is None:
            return Connector(name, kind)
        type_name = etree.QName(type_el).localname
        if type_name not in CONNECTOR_TYPES:
            raise self.error(type_el, f"unsupported connector type; expected one of "
                                      f"{', '.join('ssc:' + t for t in CONNECTOR_TYPES)}")
        unit = type_el.get("unit") if type_name == "Real" else None
        if unit is not None and unit not in units:
            raise self.error(type_el, f"unit '{unit}' is not declared in <ssd:Units>")
        return Connector(name, kind, type_name, unit)

    def connections(self, system_el: etree._Element, components: dict[str, Component]) -> list[Connection]:
        connections: list[Connection] = []
        driven: dict[tuple[str, str], etree._Element] = {}
        connections_el = _child(system_el, SSD_NS, "Connections")
        for c in _children(connections_el, SSD_NS, "Connection") if connections_el is not None else []:
            ends = []
            for side in ("start", "end"):
                element = c.get(f"{side}Element")
                connector = self.attr(c, f"{side}Connector")
                if not element:
                    raise self.error(c, f"{side}Connector '{connector}' has no {side}Element: connections to "
                                        f"the system's own connectors are not supported; connect components "
                                        f"directly")
                if element not in components:
                    raise self.error(c, f"{side}Element '{element}' is not a component of this system "
                                        f"(known: {', '.join(components) or 'none'})")
                declared = components[element].connectors
                if declared and connector not in declared:
                    raise self.error(c, f"{side}Connector '{connector}' is not declared in the "
                                        f"<ssd:Connectors> of component '{element}'")
                ends.append((element, connector, declared.get(connector)))
            (se, sc, s_conn), (ee, ec, e_conn) = ends
            if s_conn is not None and s_conn.kind == "input":
                raise self.error(c, f"start connector '{se}.{sc}' is an input; a connection runs from an "
                                    f"output (or parameter) to an input")
            if e_conn is not None and e_conn.kind in ("output", "calculatedParameter"):
                raise self.error(c, f"end connector '{ee}.{ec}' is an {e_conn.kind}; a connection runs "
                                    f"from an output to an input (or parameter)")
            if (ee, ec) in driven:
                raise self.error(c, f"'{ee}.{ec}' is already driven by the connection on line "
                                    f"{driven[(ee, ec)].sourceline}; an input takes one source")
            driven[(ee, ec)] = c
            factor, offset = self.transformation(c)
            suppress = c.get("suppressUnitConversion") in ("true", "1")
            connections.append(Connection(se, sc, ee, ec, factor, offset, suppress))
        return connections

    def transformation(self, connection_el: etree._Element) -> tuple[float, float]:
        for t in _elements(connection_el):
            qname = etree.QName(t)
            if qname.namespace != SSC_NS:
                continue
            if qname.localname != "LinearTransformation":
                raise self.error(t, "unsupported transformation; only <ssc:LinearTransformation> "
                                    "is supported")
            return self.number(t, "factor", 1.0), self.number(t, "offset", 0.0)
        return 1.0, 0.0

    # --------------------------------------------------------------------------------------- parameters

    def bindings(self, el: etree._Element, components: dict[str, Component],
                 owner: str | None) -> dict[str, ParameterValue]:
        """Parameter values of one element's bindings, keyed "component.variable"."""
        values: dict[str, ParameterValue] = {}
        bindings_el = _child(el, SSD_NS, "ParameterBindings")
        for b in _children(bindings_el, SSD_NS, "ParameterBinding") if bindings_el is not None else []:
            binding_type = b.get("type", PARAMETER_SET_KIND)
            if binding_type != PARAMETER_SET_KIND:
                raise self.error(b, f"unsupported parameter binding type {binding_type!r}; expected "
                                    f"{PARAMETER_SET_KIND}")
            mapping = _child(b, SSD_NS, "ParameterMapping")
            if mapping is not None:
                raise self.error(mapping, "parameter mappings are not supported")
            parameter_set, reader = self.parameter_set(b)
            prefix = (owner + "." if owner else "") + b.get("prefix", "")
            params_el = _child(parameter_set, SSV_NS, "Parameters")
            for p in _children(params_el, SSV_NS, "Parameter") if params_el is not None else []:
                name = prefix + reader.attr(p, "name")
                if not any(name.startswith(c + ".") and len(name) > len(c) + 1 for c in components):
                    raise reader.error(p, f"parameter '{name}' must be named 'component.variable' with "
                                          f"one of the components {', '.join(components) or '(none)'}")
                values[name] = reader.parameter_value(p)
        return values

    def parameter_set(self, binding: etree._Element) -> tuple[etree._Element, _Reader]:
        """The ssv:ParameterSet of a binding, inline or from its source file, with the reader for its file."""
        source = binding.get("source")
        values_el = _child(binding, SSD_NS, "ParameterValues")
        if source:
            if values_el is not None:
                raise self.error(binding, "has both a 'source' and inline <ssd:ParameterValues>; "
                                          "expected one")
            if binding.get("sourceBase", "SSD") != "SSD":
                raise self.error(binding, "sourceBase='component' is not supported; expected 'SSD'")
            reader = _Reader(self.resolve_source(binding, source))
            try:
                root = etree.parse(str(reader.path)).getroot()
            except (OSError, etree.XMLSyntaxError) as exc:
                raise self.error(binding, f"parameter source {str(reader.path)!r} cannot be read: "
                                          f"{exc}") from exc
            if root.tag != _q(SSV_NS, "ParameterSet"):
                raise reader.error(root, "expected the root element <ssv:ParameterSet>")
            return root, reader
        if values_el is None:
            raise self.error(binding, "expected a 'source' attribute or inline <ssd:ParameterValues>")
        parameter_set = _child(values_el, SSV_NS, "ParameterSet")
        if parameter_set is None:
            raise self.error(values_el, "expected an inline <ssv:ParameterSet>")
        return parameter_set, self

    def parameter_value(self, p: etree._Element) -> ParameterValue:
        value_el = next((c for c in _elements(p) if etree.QName(c).namespace == SSV_NS), None)
        if value_el is None:
            raise self.error(p, "expected a value element <ssv:Real>, <ssv:Integer> or <ssv:Boolean>")
        kind = etree.QName(value_el).localname
        text = self.attr(value_el, "value").strip()
        try:
            if kind == "Real":
                # A unit on the value is taken to be the FMU variable's own unit; no conversion is done.
                return float(text)
            if kind == "Integer":
                return int(text)
            if kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                return text in ("true", "1")
        except ValueError:
            raise self.error(value_el, f"value {text!r} is not a valid ssv:{kind}") from None
        raise self.error(value_el, f"unsupported parameter type ssv:{kind} for parameter '{p.get('name')}'; "
                                   f"expected ssv:Real, ssv:Integer or ssv:Boolean")


# ------------------------------------------------------------------------------------------ .ssp archives


def _extract_ssp(archive: Path) -> Path:
    """The SystemStructure.ssd of an .ssp, in the verified extraction of the very bytes read (see
    orchestrator.archive); the FMUs in its resources/ come from that same extraction."""
    try:
        unpacked = unpack(archive, what="SSP archive")
    except ArchiveError as exc:
        raise SspError(str(exc)) from None
    if SSP_DEFAULT_SSD not in unpacked.members:
        raise SspError(f"{archive}: expected a {SSP_DEFAULT_SSD} at the top of the archive")
    return unpacked.folder / SSP_DEFAULT_SSD


def _ssd_file(path: str | Path) -> Path:
    path = Path(path).absolute()
    if path.suffix.lower() == ".ssp":
        return _extract_ssp(path)
    return path


# -------------------------------------------------------------------------------------------- public API


def read_ssd(path: str | Path) -> System:
    """Read an `.ssd` file, or the `SystemStructure.ssd` of an `.ssp` archive, into a `System`.

    Component sources become absolute paths (relative URIs resolve against the .ssd's folder; the FMU
    need not exist yet). Parameter bindings of the system and of its components are merged into
    `parameters`, a component's own binding overridden by the system's.
    """
    return _Reader(_ssd_file(path)).read()


def _format_double(value: float) -> str:
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(float(value))  # shortest text that reads back to the same double


def _parameter_element(name: str, value: object) -> etree._Element:
    p = etree.Element(_q(SSV_NS, "Parameter"), name=name)
    # bool before int: bool is an int subclass, and numpy scalars are numbers.* but not int/float.
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        etree.SubElement(p, _q(SSV_NS, "Boolean"), value="true" if value else "false")
    elif isinstance(value, numbers.Integral):
        if not _XS_INT[0] <= int(value) <= _XS_INT[1]:
            raise SspError(f"parameter '{name}': integer {value} is outside the 32-bit range of ssv:Integer")
        etree.SubElement(p, _q(SSV_NS, "Integer"), value=str(int(value)))
    elif isinstance(value, numbers.Real):
        etree.SubElement(p, _q(SSV_NS, "Real"), value=_format_double(float(value)))
    else:
        raise SspError(f"parameter '{name}': unsupported value {value!r} of type {type(value).__name__}; "
                       f"expected float, int or bool")
    return p


def _source_uri(source: Path, folder: Path) -> str:
    source = Path(source).absolute()
    try:
        rel = os.path.relpath(source, folder)
    except ValueError:  # another drive on Windows: no relative path exists
        return source.as_uri()
    return quote(PurePosixPath(*Path(rel).parts).as_posix(), safe="/")


def write_ssd(system: System, path: str | Path, *, bindings: str = "system",
              parameter_set: str = "parameters") -> None:
    """Write `system` as an SSP 1.0 `.ssd`; component sources are written relative to its folder.

    Connectors are those declared on each component; for a connection end that no connector declares,
    one is added with the kind the connection implies (output at the start, input at the end), so
    that the document stays self-describing. `bindings` and `parameter_set` are those of ssd_document.
    """
    path = Path(path).absolute()
    root = ssd_document(system, path.parent, bindings=bindings, parameter_set=parameter_set, where=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    etree.ElementTree(root).write(str(path), xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _owner(key: str, components: Mapping[str, Component]) -> str | None:
    """The component a "component.variable" name belongs to (the longest name that prefixes it), or None."""
    owners = [c for c in components if key.startswith(c + ".") and len(key) > len(c) + 1]
    return max(owners, key=len) if owners else None


def _parameter_bindings(parent: etree._Element, parameter_set: str,
                        values: Iterable[tuple[str, ParameterValue]]) -> None:
    bindings_el = etree.SubElement(parent, _q(SSD_NS, "ParameterBindings"))
    binding = etree.SubElement(bindings_el, _q(SSD_NS, "ParameterBinding"))
    values_el = etree.SubElement(binding, _q(SSD_NS, "ParameterValues"))
    pset = etree.SubElement(values_el, _q(SSV_NS, "ParameterSet"), version="1.0", name=parameter_set)
    params = etree.SubElement(pset, _q(SSV_NS, "Parameters"))
    for name, value in values:
        params.append(_parameter_element(name, value))


def ssd_document(system: System, folder: str | Path, *, bindings: str = "system",
                 parameter_set: str = "parameters", where: str | Path | None = None) -> etree._Element:
    """The `<ssd:SystemStructureDescription>` root of `system`, component sources relative to `folder`
    (the folder the .ssd will be in, which need not exist: an archive's root, say).

    bindings="system" writes the parameters as one system-level binding named `component.variable`;
    bindings="component" writes each component's own parameters as a binding on its <ssd:Component>,
    named by the variable alone, which is what engines that apply a parameter set per FMU instance (ecos)
    read. Both are SSP 1.0 and read back by read_ssd to the same `parameters`. The inline ssv:ParameterSet
    is named `parameter_set`: ecos applies a set only when it is asked for it by that name.
    """
    if bindings not in ("system", "component"):
        raise SspError(f"bindings must be 'system' or 'component', not {bindings!r}")
    folder = Path(folder).absolute()
    path = Path(where) if where is not None else folder / SSP_DEFAULT_SSD  # for messages
    components = system.components
    owners: dict[str, str] = {}
    for key in system.parameters:
        owner = _owner(key, components)
        if owner is None:
            raise SspError(f"{path}: parameter '{key}' must be named 'component.variable' with a component "
                           f"of system '{system.name}'")
        owners[key] = owner
    connectors = {name: dict(c.connectors) for name, c in components.items()}
    for c in system.connections:
        for element, connector, kind in ((c.start_element, c.start_connector, "output"),
                                         (c.end_element, c.end_connector, "input")):
            if element not in components:
                raise SspError(f"{path}: connection {c.start_element}.{c.start_connector} -> "
                               f"{c.end_element}.{c.end_connector} names '{element}', "
                               f"which is not a component")
            connectors[element].setdefault(connector, Connector(connector, kind))
    for name, conns in connectors.items():
        for k in conns.values():
            if k.unit is not None and k.unit not in system.units:
                raise SspError(f"{path}: connector '{name}.{k.name}' uses unit '{k.unit}', which is not in "
                               f"system.units")

    root = etree.Element(_q(SSD_NS, "SystemStructureDescription"), nsmap=NSMAP, version="1.0",
                         name=system.name, generationTool="seaair orchestrator.ssp")
    system_el = etree.SubElement(root, _q(SSD_NS, "System"), name=system.name)
    # TSystem extends TElement: its ParameterBindings come before Elements and Connections.
    if system.parameters and bindings == "system":
        _parameter_bindings(system_el, parameter_set, system.parameters.items())
    if components:
        elements = etree.SubElement(system_el, _q(SSD_NS, "Elements"))
        for comp in components.values():
            comp_el = etree.SubElement(elements, _q(SSD_NS, "Component"), name=comp.name, type=comp.kind,
                                       source=_source_uri(comp.source, folder))
            if connectors[comp.name]:
                conns_el = etree.SubElement(comp_el, _q(SSD_NS, "Connectors"))
                for k in connectors[comp.name].values():
                    k_el = etree.SubElement(conns_el, _q(SSD_NS, "Connector"), name=k.name, kind=k.kind)
                    if k.type is not None:
                        type_el = etree.SubElement(k_el, _q(SSC_NS, k.type))
                        if k.unit is not None:
                            type_el.set("unit", k.unit)
            own = [(key[len(comp.name) + 1:], value) for key, value in system.parameters.items()
                   if owners[key] == comp.name]
            if own and bindings == "component":  # TElement: ParameterBindings after Connectors
                _parameter_bindings(comp_el, parameter_set, own)
    if system.connections:
        conns = etree.SubElement(system_el, _q(SSD_NS, "Connections"))
        for c in system.connections:
            c_el = etree.SubElement(conns, _q(SSD_NS, "Connection"), startElement=c.start_element,
                                    startConnector=c.start_connector, endElement=c.end_element,
                                    endConnector=c.end_connector)
            if c.suppress_unit_conversion:
                c_el.set("suppressUnitConversion", "true")
            if c.factor != 1.0 or c.offset != 0.0:
                etree.SubElement(c_el, _q(SSC_NS, "LinearTransformation"),
                                 factor=_format_double(c.factor), offset=_format_double(c.offset))
    if system.units:
        units_el = etree.SubElement(root, _q(SSD_NS, "Units"))
        for u in system.units.values():
            u_el = etree.SubElement(units_el, _q(SSC_NS, "Unit"), name=u.name)
            base = etree.SubElement(u_el, _q(SSC_NS, "BaseUnit"))
            for b in _BASE_UNITS:
                if getattr(u, b):
                    base.set(b, str(getattr(u, b)))
            if u.factor != 1.0:
                base.set("factor", _format_double(u.factor))
            if u.offset != 0.0:
                base.set("offset", _format_double(u.offset))
    return root


@cache
def _schema(name: str) -> etree.XMLSchema:
    import fmpy.ssp  # the normative SSP 1.0 XSDs ship with fmpy

    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def validate_ssd(path: str | Path) -> list[str]:
    """Problems of an `.ssd` (or an `.ssp`'s SystemStructure.ssd) against the SSP 1.0 XSD; [] when valid.

    Inline ssv:ParameterSets are checked against the ParameterValues XSD too: the SSD schema accepts
    any content there (an XML Schema 1.0 limitation), so it would not catch a malformed value.
    """
    try:
        file = _ssd_file(path)
    except SspError as exc:
        return [str(exc)]
    try:
        tree = etree.parse(str(file))
    except OSError as exc:
        return [f"{file}: cannot be read: {exc}"]
    except etree.XMLSyntaxError as exc:
        return [f"{file}: not well-formed XML: {exc}"]
    problems: list[str] = []
    schema = _schema("SystemStructureDescription.xsd")
    if not schema.validate(tree):
        problems += [f"{file}:{e.line}:{e.column}: {e.message}" for e in schema.error_log]
    values_schema = _schema("SystemStructureParameterValues.xsd")
    for pset in tree.iter(_q(SSV_NS, "ParameterSet")):
        if pset.getparent() is None or pset.getparent().tag != _q(SSD_NS, "ParameterValues"):
            continue
        # Validated as a document of its own; error lines are relative to it, so add its start line.
        copy = etree.fromstring(etree.tostring(pset, with_tail=False))
        if not values_schema.validate(copy):
            problems += [f"{file}:{(pset.sourceline or 1) + e.line - 1}:{e.column}: {e.message}"
                         for e in values_schema.error_log]
    return problems
