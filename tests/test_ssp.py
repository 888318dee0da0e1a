"""orchestrator.ssp: the shipped SSP systems and the reader / writer / validator of .ssd files."""
from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import fmpy.ssp.ssd
import pytest
from conftest import SCENARIOS, built_fmu
from fmpy import read_model_description

from seaair.orchestrator.archive import cache_root
from seaair.orchestrator.ssp import (
    Component,
    Connection,
    Connector,
    SspError,
    System,
    Unit,
    read_ssd,
    validate_ssd,
    write_ssd,
)

SYSTEMS = SCENARIOS / "systems"
SHIPPED = ["isotherm", "rendezvous"]
FMU_OF = {"eddy": "Eddy", "usv_0": "USV", "usv_1": "USV", "usv_2": "USV", "uav_0": "UAV"}


def expected_connections(with_uav: bool) -> set[tuple[str, str, str, str]]:
    conns = set()
    for k in range(3):
        usv, probe = f"usv_{k}", f"probe[{k + 1}]"
        conns |= {(usv, "x", "eddy", f"{probe}.x"), (usv, "y", "eddy", f"{probe}.y"),
                  ("eddy", f"{probe}.u", usv, "u_c"), ("eddy", f"{probe}.v", usv, "v_c")}
    if with_uav:
        conns |= {("uav_0", "x", "eddy", "probe[4].x"), ("uav_0", "y", "eddy", "probe[4].y")}
    return conns


def as_tuples(system: System) -> set[tuple[str, str, str, str]]:
    return {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in system.connections}


def pack_ssp(ssd: Path, archive: Path, resources: dict[str, Path] | None = None) -> Path:
    with zipfile.ZipFile(archive, "w") as zf:
        zf.write(ssd, "SystemStructure.ssd")
        for name, file in (resources or {}).items():
            zf.write(file, name)
    return archive


# ------------------------------------------------------------------------------------- shipped systems


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_system_is_schema_valid(name: str) -> None:
    assert validate_ssd(SYSTEMS / f"{name}.ssd") == []


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_system_has_the_documented_components_and_connections(name: str) -> None:
    system = read_ssd(SYSTEMS / f"{name}.ssd")
    with_uav = name == "rendezvous"
    assert system.name == name
    assert list(system.components) == ["eddy", "usv_0", "usv_1", "usv_2"] + (["uav_0"] if with_uav else [])
    assert as_tuples(system) == expected_connections(with_uav)
    assert len(system.connections) == len(expected_connections(with_uav)), "duplicate connections"
    assert all(c.factor == 1.0 and c.offset == 0.0 for c in system.connections)
    assert system.path == (SYSTEMS / f"{name}.ssd").absolute()


@pytest.mark.parametrize("name", SHIPPED)
def test_fmpy_reader_sees_the_same_system(name: str, tmp_path: Path) -> None:
    # fmpy reads (and schema-validates) only .ssp archives, so pack the .ssd into one.
    archive = pack_ssp(SYSTEMS / f"{name}.ssd", tmp_path / f"{name}.ssp")
    theirs = fmpy.ssp.ssd.read_ssd(str(archive), validate=True).system
    ours = read_ssd(SYSTEMS / f"{name}.ssd")
    their_components = [e for e in theirs.elements if isinstance(e, fmpy.ssp.ssd.Component)]
    assert [c.name for c in their_components] == list(ours.components)
    for c in their_components:
        assert (SYSTEMS / c.source).resolve() == ours.components[c.name].source
        assert {(k.name, k.kind) for k in c.connectors} == {
            (k.name, k.kind) for k in ours.components[c.name].connectors.values()}
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in theirs.connections} == as_tuples(ours)


@pytest.mark.parametrize("name", SHIPPED)
def test_sources_are_absolute_and_are_the_built_fmus(name: str) -> None:
    for comp in read_ssd(SYSTEMS / f"{name}.ssd").components.values():
        assert comp.source.is_absolute()
        assert comp.kind == "application/x-fmu-sharedlibrary"
        assert comp.source == built_fmu(FMU_OF[comp.name]).resolve(), comp.name


@pytest.mark.parametrize("name", SHIPPED)
def test_connectors_match_the_fmus_model_descriptions(name: str) -> None:
    system = read_ssd(SYSTEMS / f"{name}.ssd")
    fmus = {comp: read_model_description(str(built_fmu(fmu))) for comp, fmu in FMU_OF.items()
            if comp in system.components}
    variables = {comp: {v.name: v for v in md.modelVariables} for comp, md in fmus.items()}

    for c in system.connections:
        start = variables[c.start_element].get(c.start_connector)
        end = variables[c.end_element].get(c.end_connector)
        assert start is not None, f"{c.start_element}'s FMU has no variable {c.start_connector}"
        assert end is not None, f"{c.end_element}'s FMU has no variable {c.end_connector}"
        assert (start.causality, end.causality) == ("output", "input"), c
        assert start.type == end.type and start.unit == end.unit, c

    used = {(c.start_element, c.start_connector) for c in system.connections}
    used |= {(c.end_element, c.end_connector) for c in system.connections}
    declared = {(comp.name, k.name) for comp in system.components.values() for k in comp.connectors.values()}
    assert declared == used, "every connection end, and only those, is a declared connector"
    for comp in system.components.values():
        for k in comp.connectors.values():
            v = variables[comp.name][k.name]
            assert (k.kind, k.type, k.unit) == (v.causality, v.type, v.unit), f"{comp.name}.{k.name}"

    # Declared units are the FMUs' own unit definitions.
    definitions = {u.name: u.baseUnit for md in fmus.values() for u in md.unitDefinitions}
    assert set(system.units) == {k.unit for comp in system.components.values()
                                 for k in comp.connectors.values() if k.unit}
    for unit in system.units.values():
        base = definitions[unit.name]
        for b in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            assert getattr(unit, b) == int(getattr(base, b)), (unit.name, b)
        assert (unit.factor, unit.offset) == (float(base.factor), float(base.offset)), unit.name


# ---------------------------------------------------------------------------------------- round trips


def sample_system(folder: Path) -> System:
    fmus = folder / "fmus"
    connectors = {
        "x": Connector("x", "output", "Real", "m"),
        "y": Connector("y", "output", "Real", "m"),
        "u_c": Connector("u_c", "input", "Real", "m/s"),
    }
    return System(
        name="sample",
        components={
            "eddy": Component("eddy", fmus / "Eddy.fmu", connectors={
                "probe[1].x": Connector("probe[1].x", "input", "Real", "m"),
                "probe[1].y": Connector("probe[1].y", "input", "Real", "km"),
                "probe[1].u": Connector("probe[1].u", "output", "Real", "m/s"),
            }),
            "usv_0": Component("usv_0", fmus / "USV.fmu", connectors=connectors),
            "uav_0": Component("uav_0", fmus / "sub dir" / "UAV.fmu", connectors={
                "launch": Connector("launch", "input", "Boolean"),
                "x": Connector("x", "output", "Real", "m"),
            }),
        },
        connections=[
            Connection("usv_0", "x", "eddy", "probe[1].x"),
            Connection("usv_0", "y", "eddy", "probe[1].y", factor=0.001, offset=-0.25,  # m -> km, by hand
                       suppress_unit_conversion=True),
            Connection("eddy", "probe[1].u", "usv_0", "u_c", factor=1.5),
            Connection("uav_0", "x", "eddy", "probe[2].x"),  # connector not declared: write adds it
        ],
        parameters={
            "eddy.noise_std": 0.1,
            "eddy.T_core": -1.25e-7,
            "eddy.profile": 2,
            "eddy.wiggle_mode": -3,
            "uav_0.return_home": False,
            "usv_0.U_max": 2.5,
            "usv_1.flag": True,  # not a component: rejected on write
        },
        units={"m": Unit("m", m=1), "m/s": Unit("m/s", m=1, s=-1), "km": Unit("km", m=1, factor=1000.0)},
    )


def test_write_read_round_trip_preserves_everything(tmp_path: Path) -> None:
    system = sample_system(tmp_path)
    with pytest.raises(SspError, match="usv_1.flag"):
        write_ssd(system, tmp_path / "systems" / "sample.ssd")
    del system.parameters["usv_1.flag"]

    target = tmp_path / "systems" / "sample.ssd"
    write_ssd(system, target)
    assert validate_ssd(target) == []
    text = target.read_text()
    assert 'source="../fmus/Eddy.fmu"' in text, "sources are written relative to the .ssd's folder"
    assert 'source="../fmus/sub%20dir/UAV.fmu"' in text
    assert str(tmp_path) not in text

    back = read_ssd(target)
    assert back.path == target
    assert back.connections == system.connections
    assert back.parameters == system.parameters
    assert [type(v) for v in back.parameters.values()] == [type(v) for v in system.parameters.values()]
    assert back.units == system.units
    assert list(back.components) == list(system.components)
    for name, comp in system.components.items():
        assert back.components[name].source == comp.source.resolve()
        assert back.components[name].kind == comp.kind
    assert back.components["eddy"].connectors["probe[2].x"] == Connector("probe[2].x", "input")
    assert back.components["eddy"].connectors["probe[1].y"].unit == "km"

    # Writing what was read gives the same system again.
    write_ssd(back, tmp_path / "again.ssd")
    again = read_ssd(tmp_path / "again.ssd")
    assert dataclasses.replace(again, path=None) == dataclasses.replace(back, path=None)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_system_round_trips(name: str, tmp_path: Path) -> None:
    original = read_ssd(SYSTEMS / f"{name}.ssd")
    write_ssd(original, tmp_path / "copy.ssd")
    assert validate_ssd(tmp_path / "copy.ssd") == []
    copy = read_ssd(tmp_path / "copy.ssd")
    assert dataclasses.replace(copy, path=None) == dataclasses.replace(original, path=None)


# ----------------------------------------------------------------------------------------- parameters

HEADER = ('<?xml version="1.0" encoding="UTF-8"?>\n'
          '<ssd:SystemStructureDescription version="1.0" name="t"'
          ' xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
          ' xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
          ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">\n')


def bindings(parameters: str, prefix: str = "") -> str:
    prefix_attr = f' prefix="{prefix}"' if prefix else ""
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding{prefix_attr}><ssd:ParameterValues>'
            f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{parameters}</ssv:Parameters>'
            f'</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')


def document(elements: str = '<ssd:Component name="eddy" source="Eddy.fmu"/>', connections: str = "",
             system_bindings: str = "") -> str:
    conns = f"<ssd:Connections>{connections}</ssd:Connections>" if connections else ""
    return (HEADER + f'<ssd:System name="t">{system_bindings}<ssd:Elements>{elements}</ssd:Elements>'
            f"{conns}</ssd:System></ssd:SystemStructureDescription>\n")


def write(tmp_path: Path, text: str, name: str = "t.ssd") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_component_and_system_bindings_are_merged(tmp_path: Path) -> None:
    own = bindings('<ssv:Parameter name="noise_std"><ssv:Real value="0.5" unit="degC"/></ssv:Parameter>'
                   '<ssv:Parameter name="seed"><ssv:Integer value="7"/></ssv:Parameter>')
    component = f'<ssd:Component name="eddy" source="Eddy.fmu">{own}</ssd:Component>'
    # A binding's prefix is prepended to each of its names: "usv_0." + "seed" / "U_max".
    system_level = bindings('<ssv:Parameter name="seed"><ssv:Integer value="9"/></ssv:Parameter>'
                            '<ssv:Parameter name="U_max"><ssv:Real value="2"/></ssv:Parameter>',
                            prefix="usv_0.")
    path = write(tmp_path, document(component + '<ssd:Component name="usv_0" source="USV.fmu"/>',
                                    system_bindings=system_level))
    assert validate_ssd(path) == []
    assert read_ssd(path).parameters == {"eddy.noise_std": 0.5, "eddy.seed": 7, "usv_0.seed": 9,
                                         "usv_0.U_max": 2.0}

    # The enclosing system's binding overrides the component's own.
    path = write(tmp_path, document(component, system_bindings=bindings(
        '<ssv:Parameter name="eddy.seed"><ssv:Integer value="9"/></ssv:Parameter>'
        '<ssv:Parameter name="eddy.on"><ssv:Boolean value="1"/></ssv:Parameter>')))
    assert read_ssd(path).parameters == {"eddy.noise_std": 0.5, "eddy.seed": 9, "eddy.on": True}


def test_parameter_set_from_a_separate_ssv_file(tmp_path: Path) -> None:
    (tmp_path / "p.ssv").write_text(
        '<ssv:ParameterSet version="1.0" name="p" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"><ssv:Parameters>'
        '<ssv:Parameter name="eddy.a"><ssv:Real value="5e4"/></ssv:Parameter>'
        '</ssv:Parameters></ssv:ParameterSet>')
    binding = '<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>'
    path = write(tmp_path, document(system_bindings=binding))
    assert validate_ssd(path) == []
    assert read_ssd(path).parameters == {"eddy.a": 5e4}


# ------------------------------------------------------------------------------------------ validation


def test_validate_reports_schema_problems(tmp_path: Path) -> None:
    missing_version = document().replace(' version="1.0"', "", 1)
    problems = validate_ssd(write(tmp_path, missing_version))
    assert problems and "version" in problems[0] and "t.ssd" in problems[0]

    unknown_kind = document('<ssd:Component name="eddy" source="Eddy.fmu"><ssd:Connectors>'
                            '<ssd:Connector name="x" kind="sideways"/></ssd:Connectors></ssd:Component>')
    assert any("sideways" in p for p in validate_ssd(write(tmp_path, unknown_kind)))

    # Inline parameter sets are checked against the ParameterValues schema as well.
    bad_value = document(system_bindings=bindings(
        '<ssv:Parameter name="eddy.a"><ssv:Real value="wide"/></ssv:Parameter>'))
    problems = validate_ssd(write(tmp_path, bad_value))
    assert len(problems) == 1 and "wide" in problems[0]

    assert validate_ssd(write(tmp_path, "<ssd:System")) != []
    assert validate_ssd(tmp_path / "missing.ssd") != []


MALFORMED = {
    "not XML": ("this is <not xml", "not well-formed XML"),
    "wrong root": ('<fmiModelDescription fmiVersion="2.0"/>', "expected the root element"),
    "no source": (document('<ssd:Component name="eddy"/>'), "Component name='eddy'.*'source'"),
    "unknown element": (document(connections='<ssd:Connection startElement="usv_9" startConnector="x" '
                                             'endElement="eddy" endConnector="probe[1].x"/>'),
                        "startElement 'usv_9' is not a component"),
    "unsupported parameter type": (document(system_bindings=bindings(
        '<ssv:Parameter name="eddy.label"><ssv:String value="warm"/></ssv:Parameter>')),
        "unsupported parameter type ssv:String for parameter 'eddy.label'"),
    "system connector": (document(connections='<ssd:Connection startConnector="in" endElement="eddy" '
                                              'endConnector="probe[1].x"/>'),
                         "Connection.*connections to the system's own connectors are not supported"),
    "undeclared connector": (document('<ssd:Component name="eddy" source="Eddy.fmu"><ssd:Connectors>'
                                      '<ssd:Connector name="probe[1].u" kind="output"/></ssd:Connectors>'
                                      '</ssd:Component>',
                                      '<ssd:Connection startElement="eddy" startConnector="probe[1].u" '
                                      'endElement="eddy" endConnector="probe[1].x"/>'),
                             "endConnector 'probe\\[1\\].x' is not declared"),
    "parameter of no component": (document(system_bindings=bindings(
        '<ssv:Parameter name="noise_std"><ssv:Real value="1"/></ssv:Parameter>')),
        "parameter 'noise_std' must be named 'component.variable'"),
    "undeclared unit": (document('<ssd:Component name="eddy" source="Eddy.fmu"><ssd:Connectors>'
                                 '<ssd:Connector name="probe[1].x" kind="input"><ssc:Real unit="ft"/>'
                                 '</ssd:Connector></ssd:Connectors></ssd:Component>'),
                        "unit 'ft' is not declared"),
    "nested system": (document('<ssd:System name="inner"/>'), "System name='inner'.*only <ssd:Component>"),
    "two sources for one input": (document('<ssd:Component name="eddy" source="Eddy.fmu"/>'
                                           '<ssd:Component name="usv_0" source="USV.fmu"/>',
                                           '<ssd:Connection startElement="usv_0" startConnector="x" '
                                           'endElement="eddy" endConnector="probe[1].x"/>'
                                           '<ssd:Connection startElement="usv_0" startConnector="y" '
                                           'endElement="eddy" endConnector="probe[1].x"/>'),
                                  "'eddy.probe\\[1\\].x' is already driven"),
    "mapping transformation": (document(connections='<ssd:Connection startElement="eddy" startConnector="a" '
                                                    'endElement="eddy" endConnector="b">'
                                                    '<ssc:BooleanMappingTransformation><ssc:MapEntry '
                                                    'source="true" target="false"/>'
                                                    '</ssc:BooleanMappingTransformation></ssd:Connection>'),
                               "BooleanMappingTransformation.*only <ssc:LinearTransformation>"),
    "remote source": (document('<ssd:Component name="eddy" source="https://example.org/Eddy.fmu"/>'),
                      "expected a relative URI or a file: URI"),
}


@pytest.mark.parametrize("case", MALFORMED)
def test_malformed_documents_raise_clear_errors(case: str, tmp_path: Path) -> None:
    text, message = MALFORMED[case]
    path = write(tmp_path, text, name="bad.ssd")
    with pytest.raises(SspError, match=message) as info:
        read_ssd(path)
    assert str(path) in str(info.value), "the message names the file"
    assert isinstance(info.value, ValueError)


# --------------------------------------------------------------------------------------- .ssp archives


def test_ssp_archive_is_read_from_a_cache_folder(tmp_path: Path, eddy_fmu: Path, usv_fmu: Path) -> None:
    ssd = write(tmp_path, document('<ssd:Component name="eddy" source="resources/Eddy.fmu"/>'
                                   '<ssd:Component name="usv_0" source="resources/USV.fmu"/>',
                                   '<ssd:Connection startElement="usv_0" startConnector="x" '
                                   'endElement="eddy" endConnector="probe[1].x"/>'))
    archive = pack_ssp(ssd, tmp_path / "pkg.ssp", {"resources/Eddy.fmu": eddy_fmu,
                                                    "resources/USV.fmu": usv_fmu})
    assert validate_ssd(archive) == []
    system = read_ssd(archive)
    cache = cache_root().resolve()  # the user's private cache, not a shared folder
    assert system.path is not None and system.path.name == "SystemStructure.ssd"
    assert cache in system.path.resolve().parents
    for comp in system.components.values():
        assert comp.source.is_file() and comp.source.parent.name == "resources"
    assert system.components["eddy"].source.read_bytes() == eddy_fmu.read_bytes()
    assert as_tuples(system) == {("usv_0", "x", "eddy", "probe[1].x")}
    assert read_ssd(archive).path == system.path, "the same archive is extracted once"
    # fmpy reads the same archive.
    assert [e.name for e in fmpy.ssp.ssd.read_ssd(str(archive)).system.elements] == ["eddy", "usv_0"]


def test_ssp_archive_errors(tmp_path: Path) -> None:
    with pytest.raises(SspError, match="not an SSP archive"):
        read_ssd(write(tmp_path, "plain text", name="x.ssp"))
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("other.ssd", document())
    with pytest.raises(SspError, match=r"empty\.ssp.*SystemStructure\.ssd"):
        read_ssd(empty)
