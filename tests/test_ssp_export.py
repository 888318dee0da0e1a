"""`seaair export`: a scenario as an SSP 1.0 archive that other engines run as seaair does.

ecos (the C++ SSP engine, `ecospy` on PyPI) loads the exported rendezvous-paper archive and gives every
output of every component at every communication point bit for bit what `seaair simulate` gives for the
same system and parameters; fmpy's SSP reader sees the parameters on the components; `seaair simulate` of
the archive reproduces the scenario; a swapped partner FMU travels in resources/ with its own names."""
from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path
from typing import Any

import fmpy.ssp.ssd
import numpy as np
import pytest
from conftest import ROOT
from lxml import etree

from seaair import cli
from seaair.orchestrator import ssp_export
from seaair.orchestrator.fmu import describe
from seaair.orchestrator.scenario import Scenario, load_scenario
from seaair.orchestrator.simulate import build_master, output_names, simulate
from seaair.orchestrator.ssp import SSD_NS, SSP_DEFAULT_SSD, read_ssd, validate_ssd
from seaair.orchestrator.ssp_export import export_scenario, read_experiment

SYSTEMS = ROOT / "scenarios" / "systems"
HORIZON = 600.0  # simulated seconds compared against ecos
PARTNER_ALIASES = {"psi_cmd": "heading_setpoint", "U_cmd": "speed_setpoint", "x": "pos_east", "y": "pos_north",
                   "psi": "heading", "U": "speed", "x0": "east0", "y0": "north0", "psi0": "heading0"}


def ecos():
    """The ecospy module; a clear failure (nothing installed here) when it or its native library is missing."""
    try:
        import ecospy
    except ImportError as exc:
        pytest.fail(f"ecospy is not installed ({exc}): it is a test dependency, `pip install -c constraints.txt "
                    f"-e '.[dev]'`")
    except OSError as exc:  # the CDLL load at import: libecosc.so needs Debian's libtbb12
        pytest.fail(f"ecospy cannot load its native library ({exc}): install libtbb12 "
                    f"(`apt-get update && apt-get install -y libtbb12`; .ci/run does)")
    ecospy.EcosLib.set_log_level("warn")
    return ecospy


def resolved_parameters(scenario: Scenario) -> dict[str, Any]:
    """Every enabled component's parameters as the FMU gets them: by the FMU's name, in its unit."""
    return {f"{c.name}.{c.aliases.get(k, k)}": v for c in scenario.components for k, v in c.parameters.items()}


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def run_master(source: Path, stop_time: float, step_size: float | None = None) -> tuple[list[str], np.ndarray]:
    """seaair simulate's run of an .ssd/.ssp (no --set): every output at every communication point."""
    master, qualified = build_master(source, step_size=step_size, stop_time=stop_time)
    names, _ = output_names(master, qualified)
    return names, simulated(master, names)


def simulated(master: Any, names: list[str]) -> np.ndarray:
    """The master's run (seaair simulate's loop) closed at the end: a row [t, *values] a communication point."""
    rows: list[list[float]] = []
    try:
        simulate(master, names, lambda t, v: rows.append([t, *v.tolist()]))
    finally:
        master.close()
    return np.array(rows)


def run_ecos(archive: Path, parameter_set: str, names: list[str], step_size: float, stop_time: float) -> np.ndarray:
    """ecos's run of the archive with its parameter set: the same outputs read after init and every step."""
    ecospy = ecos()
    info = {name: describe(c.source) for name, c in read_ssd(archive).components.items()}
    sim = ecospy.EcosSimulation(ssp_path=str(archive), step_size=step_size)
    try:
        getters = {"real": sim.get_real, "integer": sim.get_integer, "boolean": sim.get_bool}
        reads = []
        for n in names:  # ecos names a variable instance::variable
            comp, var = n.split(".", 1)
            reads.append((getters[info[comp].variables[var].kind], f"{comp}::{var}"))
        assert sim.init(parameter_set=parameter_set)
        rows = [[sim.get_time(), *(float(get(i)) for get, i in reads)]]
        for _ in range(int(round(stop_time / step_size))):
            sim.step(1)
            rows.append([sim.get_time(), *(float(get(i)) for get, i in reads)])
        sim.terminate()
    finally:
        sim.free()
    return np.array(rows)


def assert_bit_for_bit(ours: np.ndarray, theirs: np.ndarray, names: list[str]) -> None:
    assert ours.shape == theirs.shape
    different = np.argwhere(ours != theirs)  # exact float equality, every value
    shown = [f"{(['time', *names])[c]} at row {r}: {ours[r, c]!r} != {theirs[r, c]!r}" for r, c in different[:5]]
    assert len(different) == 0, f"{len(different)} values differ, e.g. " + "; ".join(shown)


# ------------------------------------------------------------------------------------------ rendezvous-paper


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Scenario]:
    """rendezvous-paper exported by the command, as a user would."""
    archive = tmp_path_factory.mktemp("export") / "rp.ssp"
    assert cli.main(["export", "rendezvous-paper", "-o", str(archive)]) == 0
    return archive, load_scenario("rendezvous-paper")


def test_the_archive_validates_and_holds_each_fmu_once(exported):
    archive, scenario = exported
    assert validate_ssd(archive) == []
    with zipfile.ZipFile(archive) as zf:
        members = zf.namelist()
        assert members == [SSP_DEFAULT_SSD, "resources/Eddy.fmu", "resources/USV.fmu", "resources/UAV.fmu"]
        for c in scenario.components:  # the exact files the scenario runs (three USVs share one)
            assert zf.read(f"resources/{c.path.name}") == c.path.read_bytes(), c.name


def test_parameters_are_bound_on_the_components_and_read_back(exported):
    archive, scenario = exported
    system = read_ssd(archive)
    assert list(system.components) == [c.name for c in scenario.components]
    assert system.parameters == resolved_parameters(scenario)
    assert system.parameters["eddy.seed"] == scenario.seed and system.parameters["usv_2.psi0"] == 2.9229
    with zipfile.ZipFile(archive) as zf:
        doc = etree.fromstring(zf.read(SSP_DEFAULT_SSD))
    # none on the system: ecos would bind a system-level set of component.variable names to nothing
    assert doc.find(f"{{{SSD_NS}}}System/{{{SSD_NS}}}ParameterBindings") is None
    assert len(doc.findall(f".//{{{SSD_NS}}}Component/{{{SSD_NS}}}ParameterBindings")) == 5
    assert read_experiment(system.path) == ssp_export.Experiment(0.0, scenario.duration, scenario.step_size)


def test_fmpy_reads_the_component_bindings(exported):
    archive, scenario = exported
    ssd = fmpy.ssp.ssd.read_ssd(str(archive), validate=True)
    assert ssd.system.parameterBindings == []
    seen = {}
    for comp in ssd.system.elements:
        (binding,) = comp.parameterBindings
        (pset,) = binding.parameterValues
        assert pset.name == scenario.name
        for p in pset.parameters:
            seen[f"{comp.name}.{p.name}"] = int(p.value) if p.type == "Integer" else float(p.value)
    assert seen == resolved_parameters(scenario)


def test_seaair_simulate_of_the_archive_is_the_scenarios_system(exported, tmp_path):
    """`seaair simulate x.ssp` (its step from the archive) = `seaair simulate` of rendezvous.ssd with the
    scenario's parameters, bit for bit (the CSV writes shortest round-trip reprs)."""
    archive, scenario = exported
    sets = [a for k, v in resolved_parameters(scenario).items() for a in ("--set", f"{k}={json.dumps(v)}")]
    plain, again = tmp_path / "plain.csv", tmp_path / "archive.csv"
    argv = ["simulate", str(SYSTEMS / "rendezvous.ssd"), "--step-size", "1", "--stop-time", str(HORIZON)]
    assert cli.main(argv + sets + ["-o", str(plain)]) == 0
    assert cli.main(["simulate", str(archive), "--stop-time", str(HORIZON), "-o", str(again)]) == 0
    (h1, a), (h2, b) = read_csv(plain), read_csv(again)
    assert h1 == h2 and a.shape == (int(HORIZON) + 1, len(h1))
    assert_bit_for_bit(a, b, h1[1:])
    assert a[0, h1.index("usv_0.x")] == 10000.0 and a[-1, h1.index("usv_0.x")] != 10000.0  # bound, and moving


def test_ecos_runs_the_archive_as_seaair_does(exported):
    """ecos, with the archive's parameter set, every output of every component at every communication point
    over 600 s equal to the last bit to the master's run of the same system (inputs the missions would drive
    stay at their start values in both)."""
    archive, scenario = exported
    master, qualified = build_master(SYSTEMS / "rendezvous.ssd", step_size=scenario.step_size, stop_time=HORIZON,
                                     sets=resolved_parameters(scenario))
    names, _ = output_names(master, qualified)
    ours = simulated(master, names)
    theirs = run_ecos(archive, scenario.name, names, scenario.step_size, HORIZON)
    assert_bit_for_bit(ours, theirs, names)
    assert len(set(ours[:, 1 + names.index("eddy.probe[4].T")])) > 100  # the noise too, at every step


# ------------------------------------------------------------------------------------------------ a partner


def partner_scenario(tmp: Path, partner: Path) -> Path:
    """The isotherm system with usv_0 swapped for PartnerUSV (km positions, its own names; parameters given by
    our names in the role's units), usv_1 and usv_2 off, 10 s."""
    lines = ['name = "partner-export"', f"system = {json.dumps(str(SYSTEMS / 'isotherm.ssd'))}",
             "step_size = 0.5", "duration = 10.0", "seed = 7", "[parameters]", '"eddy.noise_std" = 0.5',
             '"usv_0.x0" = 220.0', '"usv_0.y0" = 20.0', '"usv_0.psi0" = 0.5', '"usv_0.U_cmd" = 1.25',
             '"usv_0.T_heading" = 3.0', "[components.usv_0]", f"source = {json.dumps(str(partner))}",
             "aliases = { " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in PARTNER_ALIASES.items()) + " }",
             "[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false"]
    path = tmp / "partner-export.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_partner_fmu_is_exported_with_its_own_names(partner_usv_fmu, tmp_path):
    scenario = load_scenario(partner_scenario(tmp_path, partner_usv_fmu))
    done = export_scenario(scenario, tmp_path / "partner.ssp")
    assert done.components == ("eddy", "usv_0")  # disabled components are left out
    assert done.resources == {"resources/Eddy.fmu": str(describe(SYSTEMS / "resources" / "Eddy.fmu").path),
                              "resources/PartnerUSV.fmu": str(partner_usv_fmu.resolve())}
    with zipfile.ZipFile(done.path) as zf:
        assert zf.read("resources/PartnerUSV.fmu") == partner_usv_fmu.read_bytes()
    assert validate_ssd(done.path) == []
    system = read_ssd(done.path)
    usv = {k.split(".", 1)[1]: v for k, v in system.parameters.items() if k.startswith("usv_0.")}
    # the partner's names; positions in its km (220 m given in the role's metres)
    assert usv == {"east0": 0.22, "north0": 0.02, "heading0": 0.5, "speed_setpoint": 1.25, "T_heading": 3.0}
    assert system.parameters["eddy.seed"] == 7
    links = {(c.start_element, c.start_connector, c.end_element, c.end_connector): c for c in system.connections}
    # km -> m folded into the transformation (ecos converts no units), and said so; no currents (it has none)
    x = links[("usv_0", "pos_east", "eddy", "probe[1].x")]
    assert (x.factor, x.offset, x.suppress_unit_conversion) == (1000.0, 0.0, True)
    assert set(links) == {("usv_0", "pos_east", "eddy", "probe[1].x"), ("usv_0", "pos_north", "eddy", "probe[1].y")}
    assert system.components["usv_0"].connectors["pos_east"].unit == "km"

    # seaair simulate of the archive = the scenario's own master, bit for bit; and ecos agrees
    master = scenario.master()
    names, _ = output_names(master, True)
    ours = simulated(master, names)
    archive_names, again = run_master(done.path, scenario.duration)
    assert archive_names == names
    assert_bit_for_bit(ours, again, names)
    assert_bit_for_bit(ours, run_ecos(done.path, scenario.name, names, scenario.step_size, scenario.duration), names)
    assert ours[0, 1 + names.index("usv_0.pos_east")] == 0.22
    master, _ = build_master(done.path, step_size=None, stop_time=scenario.duration)
    try:
        master.start()  # the eddy's probe gets the partner's km in metres
        assert master.get(["eddy.probe[1].x", "eddy.probe[1].y"]) == {"eddy.probe[1].x": 220.0, "eddy.probe[1].y": 20.0}
    finally:
        master.close()


# ---------------------------------------------------------------------------------------- refusals, writing


def test_what_ssp_cannot_say_is_refused_by_name(tmp_path, capsys):
    stepped = tmp_path / "stepped.toml"
    stepped.write_text(f"system = {json.dumps(str(SYSTEMS / 'rendezvous.ssd'))}\nstep_size = 1.0\nduration = 10.0\n"
                       "[components.uav_0]\ndecimation = 2\n", encoding="utf-8")
    for argv, said in ((["rendezvous-paper", "--set", "algorithm=gauss-seidel"],
                        "algorithm 'gauss-seidel' cannot be exported"),
                       ([str(stepped)], "uav_0 step every N communication steps")):
        assert cli.main(["export", *argv, "-o", str(tmp_path / "x.ssp")]) == 2
        assert said in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stepped.toml"]  # nothing written


def test_a_failed_export_leaves_the_file_that_was_there(exported, tmp_path, monkeypatch):
    archive, scenario = exported
    target = tmp_path / "rp.ssp"
    target.write_bytes(b"the old archive")

    def full_disk(zf: zipfile.ZipFile, name: str, data: bytes, compression: int) -> None:
        if name.startswith("resources/"):
            raise OSError(28, "No space left on device")
        zf.writestr(name, data)

    monkeypatch.setattr(ssp_export, "_member", full_disk)
    with pytest.raises(OSError, match="No space"):
        export_scenario(scenario, target)
    assert target.read_bytes() == b"the old archive"
    assert [p.name for p in tmp_path.iterdir()] == ["rp.ssp"]  # no partial file left beside it
    monkeypatch.undo()
    export_scenario(scenario, target)
    assert target.read_bytes() == archive.read_bytes()  # the same scenario gives the same bytes
