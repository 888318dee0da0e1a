"""`seaair system`: SSP systems of any size (orchestrator/fleet_system.py), valid SSP that the Master and ecos run
alike, wired as the shipped systems are, with an eddy that evaluates only the probes the vehicles use."""
from __future__ import annotations

import math
from pathlib import Path

import fmpy.ssp.ssd
import numpy as np
import pytest
from conftest import SCENARIOS
from test_ssp_export import assert_bit_for_bit, run_ecos, simulated

from seaair import cli
from seaair.orchestrator.fleet_system import MAX_PROBES, fleet_system, write_fleet_system
from seaair.orchestrator.simulate import build_master, output_names
from seaair.orchestrator.ssp import read_ssd, validate_ssd

SYSTEMS = SCENARIOS / "systems"


def as_tuples(system) -> set[tuple[str, str, str, str]]:
    return {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in system.connections}


def probe(name: str) -> int:
    """The probe index of an eddy variable name, 0 for others."""
    return int(name[6:name.index("]")]) if name.startswith("probe[") else 0


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    """The 10-USV / 2-UAV system as an archive (what ecos takes) and as an .ssd."""
    folder = tmp_path_factory.mktemp("fleet")
    write_fleet_system(folder / "fleet.ssd", 10, 2)
    write_fleet_system(folder / "fleet.ssp", 10, 2)
    return folder


# ---- valid SSP ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".ssd", ".ssp"])
def test_a_10_usv_2_uav_system_passes_the_ssp_schema(fleet, suffix):
    assert validate_ssd(fleet / f"fleet{suffix}") == []


def test_fmpy_reads_the_archive_validated_and_sees_the_same_system(fleet):
    theirs = fmpy.ssp.ssd.read_ssd(str(fleet / "fleet.ssp"), validate=True).system
    ours = read_ssd(fleet / "fleet.ssp")
    assert [e.name for e in theirs.elements] == list(ours.components)
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in theirs.connections} == \
        as_tuples(ours)


def test_the_system_has_every_vehicle_wired_as_the_shipped_systems(fleet):
    system = read_ssd(fleet / "fleet.ssd")
    usvs, uavs = [f"usv_{k}" for k in range(10)], ["uav_0", "uav_1"]
    assert list(system.components) == ["eddy", *usvs, *uavs]
    want = set()
    for k, usv in enumerate(usvs):
        p = f"probe[{k + 1}]"
        want |= {(usv, "x", "eddy", f"{p}.x"), (usv, "y", "eddy", f"{p}.y"), ("eddy", f"{p}.u", usv, "u_c"),
                 ("eddy", f"{p}.v", usv, "v_c")}
    for j, uav in enumerate(uavs):
        want |= {(uav, "x", "eddy", f"probe[{11 + j}].x"), (uav, "y", "eddy", f"probe[{11 + j}].y")}
    assert as_tuples(system) == want and len(system.connections) == len(want)
    assert system.components["eddy"].source.name == "Eddy128.fmu"
    assert system.parameters["eddy.n_probes"] == 12
    # USVs on the 30 km circle, heading clockwise along it; both UAVs from the one ship, fanned about its course
    for usv in usvs:
        x, y = system.parameters[f"{usv}.x0"], system.parameters[f"{usv}.y0"]
        assert math.hypot(x, y) == pytest.approx(30_000.0, abs=1e-2)
        assert math.cos(system.parameters[f"{usv}.psi0"] - (math.atan2(y, x) - math.pi / 2)) == pytest.approx(1.0)
    homes = {(system.parameters[f"{u}.x0"], system.parameters[f"{u}.y0"]) for u in uavs}
    assert homes == {(42426.407, 42426.407)}
    to_centre = -3 * math.pi / 4
    fan = sorted(math.remainder(system.parameters[f"{u}.heading"] - to_centre, 2 * math.pi) for u in uavs)
    assert fan == pytest.approx([-math.pi / 4, math.pi / 4])
    assert all(-math.pi < system.parameters[f"{u}.heading"] <= math.pi for u in uavs)


@pytest.mark.parametrize("name,uavs", [("rendezvous", 1), ("isotherm", 0)])
def test_three_usvs_give_the_shipped_systems_structure(tmp_path, name, uavs):
    """Same components, sources, connectors and connections as the hand-written .ssd."""
    ours = read_ssd(write_fleet_system(tmp_path / "f.ssd", 3, uavs).path)
    shipped = read_ssd(SYSTEMS / f"{name}.ssd")
    assert list(ours.components) == list(shipped.components)
    for n, comp in shipped.components.items():
        assert ours.components[n].source == comp.source
        assert list(ours.components[n].connectors.values()) == list(comp.connectors.values()), n
    assert ours.connections == shipped.connections
    assert ours.units == shipped.units


def test_ships_are_the_homes_uavs_fly_from_in_turn():
    system, _ = fleet_system(4, 5, 2)
    home = {j: (system.parameters[f"uav_{j}.x0"], system.parameters[f"uav_{j}.y0"]) for j in range(5)}
    assert home[0] == home[2] == home[4] != home[1] == home[3]
    assert all(math.hypot(*h) == pytest.approx(60_000.0, abs=1e-2) for h in home.values())


# ---- runs ---------------------------------------------------------------------------------------------------


def test_it_runs_300_steps_under_the_master_and_ecos_gives_the_same_values(fleet):
    master, qualified = build_master(fleet / "fleet.ssp", stop_time=300.0)
    names = [n for n in output_names(master, qualified)[0] if not n.startswith("eddy.") or probe(n[5:]) <= 14]
    ours = simulated(master, names)
    assert ours.shape == (301, 1 + len(names)) and np.isfinite(ours).all()
    col = {n: i + 1 for i, n in enumerate(names)}
    for k in range(10):  # every USV has moved and reads its own probe
        assert math.hypot(ours[-1, col[f"usv_{k}.x"]] - ours[0, col[f"usv_{k}.x"]],
                          ours[-1, col[f"usv_{k}.y"]] - ours[0, col[f"usv_{k}.y"]]) > 300.0
    theirs = run_ecos(fleet / "fleet.ssp", "fleet", names, 1.0, 300.0)
    assert_bit_for_bit(ours, theirs, names)


def test_the_compiled_loop_and_the_python_loop_agree_on_the_fleet(fleet):
    runs = []
    for native in (True, False):
        master, qualified = build_master(fleet / "fleet.ssd", stop_time=100.0, sets={"eddy.noise_std": 0.1})
        master.native = native
        names = output_names(master, qualified)[0]
        runs.append(simulated(master, names))
        assert (master.native_loop() is not None) == native
    assert_bit_for_bit(runs[0], runs[1], names)


def test_the_eddy_evaluates_the_probes_of_the_vehicles_only(fleet):
    """Probes 1..12 (the vehicles') follow time (sensor noise: a new draw every step, even on a UAV on deck);
    13..128 keep the sample of their initialization."""
    master, qualified = build_master(fleet / "fleet.ssd", stop_time=50.0, sets={"eddy.noise_std": 0.1})
    names = [n for n in output_names(master, qualified)[0] if n.startswith("eddy.probe[")]
    run = simulated(master, names)[:, 1:]
    moving = {probe(n[5:]) for i, n in enumerate(names) if n.endswith(".T") and np.ptp(run[:, i]) > 0}
    assert moving == set(range(1, 13))
    assert np.ptp(run[:, [i for i, n in enumerate(names) if probe(n[5:]) > 12]], axis=0).max() == 0.0


def test_128_vehicles_use_every_probe(tmp_path):
    path = write_fleet_system(tmp_path / "f128.ssd", MAX_PROBES - 8, 8, 4).path
    master, qualified = build_master(path, stop_time=5.0, sets={"eddy.noise_std": 0.1})
    names = [f"eddy.probe[{i}].T" for i in (1, 64, 120, 121, 128)] + ["usv_119.x", "uav_7.x"]
    run = simulated(master, names)
    assert run.shape == (6, 8) and np.isfinite(run).all()
    assert (np.ptp(run[:, 1:6], axis=0) > 0).all()  # each probe is evaluated every step: a new noise draw


def test_a_scenario_on_the_generated_3_usv_system_is_the_shipped_one(tmp_path):
    """rendezvous-eddy on `seaair system --usvs 3 --uavs 1` (eddy n_probes = 4) gives the shipped system's metrics,
    the distance bound too (None here: the hour ends before the UAV, launched at 1 h, could fly)."""
    import seaair

    write_fleet_system(tmp_path / "r31.ssd", 3, 1)
    metrics = []
    for system in ("", 'system = "r31.ssd"\n'):
        toml = tmp_path / f"s{len(metrics)}.toml"
        toml.write_text(f'extends = "{SCENARIOS / "rendezvous-eddy.toml"}"\n{system}duration = 3600.0\n')
        metrics.append(seaair.run(toml, policy="planner", seed=3).metrics)
    assert "uav_distance_lower_bound_km" in metrics[0]
    assert metrics[1] == metrics[0]


# ---- the command --------------------------------------------------------------------------------------------


def test_seaair_system_writes_a_system_seaair_simulate_runs(tmp_path, capsys):
    out = tmp_path / "fleet.ssd"
    assert cli.main(["system", "--usvs", "10", "--uavs", "2", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "10 USVs, 2 UAVs from 1 ship" in said and "Eddy128 with n_probes = 12" in said
    assert validate_ssd(out) == []
    csv = tmp_path / "fleet.csv"
    assert cli.main(["simulate", str(out), "--stop-time", "20", "-o", str(csv)]) == 0
    assert len(csv.read_text().splitlines()) == 22  # header, t = 0 .. 20


@pytest.mark.parametrize("args,words", [
    (["--usvs", "0"], ["--usvs", "at least 1"]),
    (["--usvs", "129"], ["129 USVs", "at most 128"]),
    (["--usvs", "100", "--uavs", "30"], ["130 eddy probes", "128"]),
    (["--usvs", "3", "--uavs", "2", "--ships", "3"], ["3 ships for 2 UAVs"]),
    (["--usvs", "3", "--ships", "2"], ["no UAVs"]),
    (["--usvs", "3", "--uavs", "1", "--ships", "0"], ["--ships", "at least 1"]),
    (["--usvs", "3", "--radius", "0"], ["radius"]),
    (["--usvs", "3", "-o", "fleet.xml"], [".ssd", ".ssp"]),
])
def test_bad_counts_are_refused_with_a_clear_message(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    try:
        status = cli.main(["system", *args])
    except SystemExit as exc:  # argparse's own refusal of a count below its least
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("seaair: error:") and all(w in err for w in words), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_generated_system_is_cached_per_fmu_folder(tmp_path, monkeypatch):
    # the cached system refers to its FMUs by a relative path: another checkout (or an installed wheel) sharing
    # the cache must get its own file, not one that points at FMUs that may be gone
    from seaair.orchestrator import fleet_scenario
    from seaair.orchestrator import fleet_system as fs

    monkeypatch.setenv("SEAAIR_CACHE", str(tmp_path / "cache"))
    here = fleet_scenario.fleet_system_file(3, 1, 1)
    other = tmp_path / "other" / "resources"
    other.mkdir(parents=True)
    for fmu in fs.RESOURCES.glob("*.fmu"):
        (other / fmu.name).write_bytes(fmu.read_bytes())
    monkeypatch.setattr(fs, "RESOURCES", other)
    there = fleet_scenario.fleet_system_file(3, 1, 1)
    assert here != there and here.exists() and there.exists()
    for path, folder in ((here, SCENARIOS / "systems" / "resources"), (there, other)):
        sources = {(path.parent / c.source).resolve().parent for c in read_ssd(path).components.values()}
        assert sources == {folder.resolve()}
