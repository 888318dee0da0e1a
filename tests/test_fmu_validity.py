"""The FMUs (Eddy, its 128-probe build Eddy128, USV, UAV) are valid FMI 2.0 co-simulation FMUs, self-describing
and rebuildable from their sources."""
from __future__ import annotations

import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.util import fmu_info
from fmpy.validation import validate_fmu
from fmu_helpers import fmu_instance

NAMES = ["Eddy", "Eddy128", "USV", "UAV"]

# Real variables without a physical dimension: they carry the unit "1".
DIMENSIONLESS = {
    "Eddy": {"wiggle_amp"},
    "Eddy128": {"wiggle_amp"},
    "USV": {"soc"},
    "UAV": {"soc", "eta"},
}


@pytest.fixture(params=NAMES)
def fmu(request) -> Path:
    return request.getfixturevalue(f"{request.param.lower()}_fmu")


def test_validate_fmu_reports_no_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_simulate_fmu_runs_each_fmu_alone_to_its_default_stop_time(fmu):
    md = fmpy.read_model_description(str(fmu))
    result = fmpy.simulate_fmu(str(fmu))
    assert result["time"][-1] == pytest.approx(float(md.defaultExperiment.stopTime))
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name].astype(float))), name


def test_every_real_variable_declares_a_defined_unit_and_dimensionless_ones_use_1(fmu):
    md = fmpy.read_model_description(str(fmu))
    defined = {u.name for u in md.unitDefinitions}
    dimensionless = set()
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"
            assert v.unit in defined, f"{v.name}: unit {v.unit} is not in <UnitDefinitions>"
            if v.unit == "1":
                dimensionless.add(v.name)
        else:
            assert v.unit is None, f"{v.type} {v.name} should not carry a unit"
        assert v.description, f"{v.name} has no description"
    assert dimensionless == DIMENSIONLESS[md.modelName]


def test_fmpy_info_lists_every_input_and_output_with_its_unit(fmu):
    md = fmpy.read_model_description(str(fmu))
    rows = {line.split()[0]: line for line in fmu_info(str(fmu)).splitlines() if line.startswith("  ")}
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            assert v.name in rows, f"{v.name} missing from fmpy info"
            if v.type == "Real":
                assert f" {v.unit} " in rows[v.name], rows[v.name]


def test_model_description_declares_state_and_variable_step_capabilities(fmu):
    cs = fmpy.read_model_description(str(fmu)).coSimulation
    assert cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize


def test_archive_holds_description_binary_and_buildable_sources(fmu):
    md = fmpy.read_model_description(str(fmu))
    name = md.coSimulation.modelIdentifier
    assert name == fmu.stem
    with zipfile.ZipFile(fmu) as z:
        files = set(z.namelist())
        build = ET.fromstring(z.read("sources/buildDescription.xml"))
        description = ET.fromstring(z.read("modelDescription.xml"))
    for required in ("modelDescription.xml", f"binaries/linux64/{name}.so",
                     "sources/buildDescription.xml", "sources/CMakeLists.txt"):
        assert required in files
    config = build.find("BuildConfiguration")
    assert config.get("modelIdentifier") == name
    listed = [f.get("name") for f in config.iter("SourceFile")]
    assert listed and all(f"sources/{s}" in files for s in listed)
    shipped = [f.get("name") for f in description.iterfind("CoSimulation/SourceFiles/File")]
    assert set(shipped) == set(listed)


def _one_step_outputs(fmu: Path, library_path: str | None) -> list[float]:
    with fmu_instance(fmu, library_path=library_path) as inst:
        names = inst.names("output", "Real")
        inst.step(1.0)
        return inst.get(names)


def _assert_library_matches_shipped_binary(fmu: Path, library: Path) -> None:
    assert library.is_file(), f"{library} was not built"
    rebuilt = _one_step_outputs(fmu, str(library))
    shipped = _one_step_outputs(fmu, None)
    assert all(math.isfinite(v) for v in rebuilt)
    assert rebuilt == pytest.approx(shipped, rel=1e-12, abs=1e-12)


def _sources(fmu: Path, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        for member in z.namelist():
            if member.startswith("sources/"):
                z.extract(member, tmp_path)
    return tmp_path / "sources"


def test_shipped_sources_build_a_working_library_with_their_cmakelists(fmu, tmp_path):
    cmake = shutil.which("cmake")
    assert cmake, "cmake is needed to check that the shipped sources build"
    sources = _sources(fmu, tmp_path)
    build = tmp_path / "build"
    for cmd in ([cmake, "-S", str(sources), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                [cmake, "--build", str(build)]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    _assert_library_matches_shipped_binary(fmu, build / f"{fmu.stem}.so")


def test_shipped_sources_compile_as_strict_c99_from_the_build_description(fmu, tmp_path):
    """What another platform's C99 compiler sees: only the files and library buildDescription.xml names."""
    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed to check that the shipped sources build"
    sources = _sources(fmu, tmp_path)
    config = ET.parse(sources / "buildDescription.xml").getroot().find("BuildConfiguration")
    files = [str(sources / f.get("name")) for f in config.iter("SourceFile")]
    libs = [f"-l{lib.get('name')}" for lib in config.iter("Library")]
    library = tmp_path / f"{fmu.stem}.so"
    cmd = [gcc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-shared", "-fPIC",
           f"-I{sources}", *files, "-o", str(library), *libs]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    _assert_library_matches_shipped_binary(fmu, library)
