"""FMUs that seaair did not shape: how the orchestrator takes in FMI 2.0 and FMI 3.0 FMUs from other tools.

The fixtures (fmus/testing, built by `make fmus` into build/fmus/testing/) are written the way other
exporters write FMUs: one self-contained C file each, a hand-written model description, nothing from
fmus/common.
- PartnerUSV (FMI 2.0): a partner's kinematic USV with its own names (heading_setpoint, pos_east, ...),
  positions in km, no current inputs, no energy outputs, no FMU-state support, and fault injection:
  `fail_at_time` (fmi2DoStep returns fmi2Error), `crash_at_time` (SIGSEGV inside fmi2DoStep) and
  `broken_reset` (fmi2Reset says OK but keeps the vehicle state).
- Counter3 (FMI 3.0): y integrates u (dy/dt = u unless `hold`), `steps` counts steps, FMU state get/set.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import FMU_DIR, ROOT, TEST_FMU_DIR
from fmpy.validation import validate_fmu

from seaair import cli
from seaair.orchestrator.fmu import Instance, describe, file_sha256
from seaair.orchestrator.master import ComponentSpec, Master
from seaair.orchestrator.runner import run_plain
from seaair.orchestrator.scenario import ScenarioError, load_scenario
from seaair.orchestrator.ssp import Connection
from seaair.orchestrator.trace import read_trace

ISOTHERM_SSD = ROOT / "scenarios" / "systems" / "isotherm.ssd"
# our usv role's names -> PartnerUSV's names
ALIASES = {"psi_cmd": "heading_setpoint", "U_cmd": "speed_setpoint", "x": "pos_east", "y": "pos_north",
           "psi": "heading", "U": "speed"}
REQUIRED = list(ALIASES)  # every required variable of the usv role; u_c, v_c, r, energy_used, soc are optional
OPTIONAL = ["u_c", "v_c", "r", "energy_used", "soc"]
START_KM = (0.22, 0.02)  # the paper replica's start (220 m, 20 m), in the partner's km


def swap_scenario(tmp: Path, partner: Path, *, aliases: dict[str, str] | None = ALIASES,
                  parameters: dict[str, float] | None = None, component: dict[str, str] | None = None) -> Path:
    """A scenario on the shipped isotherm system with usv_0 swapped for PartnerUSV (usv_1, usv_2 off)."""
    params = {"usv_0.east0": START_KM[0], "usv_0.north0": START_KM[1], "usv_0.heading0": 0.5,
              "usv_0.speed0": 1.5, **(parameters or {})}
    lines = [
        'name = "partner-swap"',
        f"system = {json.dumps(str(ISOTHERM_SSD))}",
        "step_size = 0.5",
        "duration = 20.0",
        "[parameters]",
        *(f'"{k}" = {json.dumps(v)}' for k, v in params.items()),
        "[components.usv_0]",
        f"source = {json.dumps(str(partner))}",
    ]
    if aliases:
        lines.append("aliases = { " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in aliases.items()) + " }")
    lines += [f"{k} = {json.dumps(v)}" for k, v in (component or {}).items()]
    lines += ["[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false"]
    path = tmp / "partner-swap.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---- the fixtures are valid FMUs, and not shipped models ----------------------------------------------


@pytest.mark.parametrize("fixture", ["partner_usv_fmu", "counter3_fmu"])
def test_the_foreign_fmus_pass_fmpy_validation(fixture, request):
    assert validate_fmu(str(request.getfixturevalue(fixture))) == []


def test_the_foreign_fmus_are_built_apart_from_the_shipped_models(partner_usv_fmu, counter3_fmu):
    assert {p.name for p in FMU_DIR.glob("*.fmu")}.isdisjoint({"PartnerUSV.fmu", "Counter3.fmu"})
    assert partner_usv_fmu.parent == counter3_fmu.parent == TEST_FMU_DIR
    for fmu in (partner_usv_fmu, counter3_fmu):
        info = describe(fmu)
        assert info.model_name not in ("Eddy", "USV", "UAV")
        assert describe(fmu).model_description.description.startswith("Test fixture")


# ---- role contracts: `seaair check` -------------------------------------------------------------------


def test_check_refuses_the_partner_usv_without_aliases_listing_everything_missing(partner_usv_fmu):
    proc = subprocess.run([sys.executable, "-m", "seaair", "check", str(partner_usv_fmu), "--role", "usv"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode != 0
    problems = proc.stderr
    for name in REQUIRED:
        assert f"{name}: missing" in problems
    for name in OPTIONAL:  # absent, but optional: not a problem
        assert f"{name}: " not in problems


def test_check_accepts_the_partner_usv_with_aliases(partner_usv_fmu, capsys):
    argv = ["check", str(partner_usv_fmu), "--role", "usv", *(f"--alias={k}={v}" for k, v in ALIASES.items())]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "OK: PartnerUSV.fmu can play 'usv'" in out
    assert "pos_east" in out and "optional, absent" in out


# ---- a partner FMU swapped into a shipped system ------------------------------------------------------


@pytest.fixture(scope="module")
def swapped(tmp_path_factory, partner_usv_fmu):
    tmp = tmp_path_factory.mktemp("swap")
    scenario = load_scenario(swap_scenario(tmp, partner_usv_fmu))
    result = run_plain(scenario, tmp / "swap.mcap")
    return scenario, result, read_trace(result.trace)


def test_a_swapped_partner_usv_runs_end_to_end(swapped):
    scenario, result, trace = swapped
    assert (result.status, result.error, result.steps) == ("ok", None, scenario.steps)
    assert trace.complete and trace.metadata["seaair.run"]["status"] == "ok"
    table = trace.table("/fmu/usv_0")  # recorded by the partner's own names
    assert table["time"][-1] == pytest.approx(scenario.duration)
    assert table["pos_east"][-1] > START_KM[0]  # it moved (heading 0.5 rad, 1.5 m/s)
    assert json.loads(trace.metadata["seaair.fmus"]["usv_0"])["model"] == "PartnerUSV"


def test_connections_to_optional_inputs_the_partner_lacks_are_dropped(swapped):
    scenario, _, _ = swapped
    assert scenario.dropped == ["eddy.probe[1].u -> usv_0.u_c", "eddy.probe[1].v -> usv_0.v_c"]
    kept = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in scenario.connections}
    assert ("usv_0", "x", "eddy", "probe[1].x") in kept and ("usv_0", "y", "eddy", "probe[1].y") in kept
    assert not any(c.end_element == "usv_0" for c in scenario.connections)


def test_partner_positions_reach_the_eddy_probe_converted_from_km_to_m(swapped):
    scenario, _, _ = swapped
    with scenario.master() as master:
        master.start()
        names = ["eddy.probe[1].x", "eddy.probe[1].y", "usv_0.x", "usv_0.y"]
        for k in range(6):
            v = master.get(names)
            if k == 0:  # the initial exchange too
                assert (v["usv_0.x"], v["usv_0.y"]) == pytest.approx(START_KM)
            assert v["eddy.probe[1].x"] == pytest.approx(1000.0 * v["usv_0.x"], rel=1e-12)
            assert v["eddy.probe[1].y"] == pytest.approx(1000.0 * v["usv_0.y"], rel=1e-12)
            master.step(3)
        assert v["eddy.probe[1].x"] > 220.0


def test_the_scene_shows_the_partner_vehicle_in_metres(swapped):
    _, _, trace = swapped
    positions = dict(zip(trace.table("/fmu/usv_0")["time"], trace.table("/fmu/usv_0")["pos_east"]))
    scenes = list(trace.messages("/scene"))
    assert scenes
    for t, scene in scenes:
        [entity] = [e for e in scene["entities"] if e["id"] == "usv_0"]
        assert entity["cubes"][0]["pose"]["position"]["x"] == pytest.approx(1000.0 * positions[t])


def test_a_swap_without_aliases_is_refused_before_the_run_listing_everything_missing(tmp_path, partner_usv_fmu):
    with pytest.raises(ScenarioError) as err:
        load_scenario(swap_scenario(tmp_path, partner_usv_fmu, aliases=None))
    message = str(err.value)
    assert "break their role contracts" in message
    for name in REQUIRED:  # all at once, not the first one only
        assert f"usv_0 (PartnerUSV.fmu) as usv: {name}: missing" in message
    for name in OPTIONAL:
        assert f"as usv: {name}:" not in message


def test_a_pinned_sha256_that_does_not_match_is_refused_naming_the_key(tmp_path, partner_usv_fmu):
    with pytest.raises(ScenarioError, match=r"key 'components\.usv_0\.sha256'"):
        load_scenario(swap_scenario(tmp_path, partner_usv_fmu, component={"sha256": "0" * 64}))
    pinned = load_scenario(swap_scenario(tmp_path, partner_usv_fmu, component={"sha256": file_sha256(partner_usv_fmu)}))
    assert pinned.component("usv_0").path == partner_usv_fmu.resolve()


# ---- fast reset falls back to what the FMU can do correctly -------------------------------------------


def test_the_broken_reset_fixture_really_keeps_its_state(partner_usv_fmu):
    """The bug the master must catch: after fmi2Reset and a new initialization the vehicle is still where
    the last run left it (with broken_reset=false it is back at east0)."""
    info = describe(partner_usv_fmu)
    for broken, back_at_start in ((True, False), (False, True)):
        inst = Instance(info, "probe")
        inst.instantiate()
        try:
            for _ in range(2):  # a run, then fmi2Reset and the same run again
                inst.set_values({"east0": 1.0, "speed0": 2.0, "broken_reset": broken})
                inst.enter_initialization(0.0)
                inst.exit_initialization()
                start = inst.get_values(["pos_east"])["pos_east"]
                for k in range(10):
                    inst.do_step(0.1 * k, 0.1)
                inst.reset()
            assert (start == 1.0) is back_at_start
        finally:
            inst.free()


@pytest.mark.parametrize(("broken", "strategy"), [(True, "reinstantiate"), (False, "reset")],
                         ids=["broken-reset", "good-reset"])
def test_the_master_resets_each_fmu_the_fastest_way_that_reproduces_the_first_episode(
        partner_usv_fmu, usv_fmu, broken, strategy):
    specs = [ComponentSpec("partner", partner_usv_fmu, {"broken_reset": broken, "speed0": 1.0, "heading0": 0.3},
                           aliases=ALIASES),
             ComponentSpec("ours", usv_fmu, {"psi0": 0.3})]
    names = ["partner.x", "partner.y", "partner.psi", "partner.U", "ours.x", "ours.y", "ours.psi", "ours.U"]
    with Master(specs, [], step_size=0.1) as master:
        master.start()
        master.set({"partner.psi_cmd": 1.0, "ours.psi_cmd": 1.0})  # turn, so that every output moves

        def episode() -> list[dict]:
            out = []
            for _ in range(15):
                master.step()
                out.append(master.get(names))
            return out

        first = episode()
        for _ in range(2):
            master.reset()
            master.set({"partner.psi_cmd": 1.0, "ours.psi_cmd": 1.0})
            assert episode() == first  # exactly, not approximately
        assert master.components["partner"].strategy == strategy  # it cannot get/set its state: no snapshot
        assert master.components["ours"].strategy == "snapshot"


# ---- an FMU failing mid-run ---------------------------------------------------------------------------


def test_an_fmu_failing_mid_run_leaves_a_finished_trace_and_a_failed_result(tmp_path, partner_usv_fmu):
    scenario = load_scenario(swap_scenario(tmp_path, partner_usv_fmu, parameters={"usv_0.fail_at_time": 5.0}))
    result = run_plain(scenario, tmp_path / "failed.mcap")
    assert result.status == "failed"
    assert result.steps == 10 and result.sim_time == pytest.approx(5.0)  # steps from t < 5 s succeeded
    assert "usv_0" in result.error and "injected failure: fail_at_time = 5 s" in result.error
    trace = read_trace(result.trace)
    assert trace.complete, trace.problem
    assert trace.metadata["seaair.run"]["status"] == "error"
    event = trace.events()[-1]
    assert (event["name"], event["level"], event["time"]) == ("fmu_error", "error", 5.0)
    assert event["fields"]["component"] == "usv_0" and event["fields"]["call"].startswith("fmi2DoStep")
    assert "injected failure" in event["message"]
    assert trace.table("/fmu/usv_0")["time"][-1] == pytest.approx(5.0)  # everything up to the failure kept


# ---- FMI 3.0 ------------------------------------------------------------------------------------------


def test_counter3_is_described_as_an_fmi3_co_simulation_fmu(counter3_fmu):
    info = describe(counter3_fmu)
    assert (info.fmi_version, info.model_identifier, info.can_get_set_state) == ("3.0", "Counter3", True)
    assert info.guid == "{3b0d6f52-9a1e-4c77-8e25-c0a1f3d9b764}"  # the instantiationToken
    v = info.variables
    assert [(n, v[n].kind, v[n].causality) for n in ("u", "y", "y0", "steps", "hold")] == [
        ("u", "real", "input"), ("y", "real", "output"), ("y0", "real", "parameter"),
        ("steps", "integer", "output"), ("hold", "boolean", "input")]
    assert (v["u"].unit, v["y"].unit) == ("m/s", "m") and info.units["m/s"].exponents[1:3] == (1, -1)


def test_counter3_instance_gets_and_sets_float64_int32_and_boolean(counter3_fmu):
    inst = Instance(describe(counter3_fmu), "counter")
    inst.instantiate()
    try:
        inst.set_values({"y0": 1.0})
        inst.enter_initialization(0.0)
        assert inst.get_values(["y"]) == {"y": 1.0}  # the initial unknown follows y0
        inst.exit_initialization()
        inst.set_values({"u": 2.0})
        for k in range(10):
            inst.do_step(0.1 * k, 0.1)
        assert inst.get_values(["y", "steps", "hold"]) == {"y": pytest.approx(3.0), "steps": 10, "hold": False}
        inst.set_values({"hold": True})
        inst.do_step(1.0, 0.1)
        assert inst.get_values(["y", "steps", "hold"]) == {"y": pytest.approx(3.0), "steps": 11, "hold": True}
        state = inst.get_state()
        inst.set_values({"hold": False})
        inst.do_step(1.1, 0.1)
        inst.set_state(state)
        inst.free_state(state)
        assert inst.get_values(["y", "steps", "hold"]) == {"y": pytest.approx(3.0), "steps": 11, "hold": True}
    finally:
        inst.free()


def test_counter3_runs_under_fmpy_simulate_fmu(counter3_fmu):
    result = fmpy.simulate_fmu(str(counter3_fmu), start_values={"u": 2.0, "y0": 1.0}, stop_time=1.0,
                               output_interval=0.1)
    assert result["y"][-1] == pytest.approx(3.0) and result["steps"][-1] == 10


def test_counter3_in_a_master_integrates_our_usv_speed_and_resets_by_snapshot(usv_fmu, counter3_fmu):
    specs = [ComponentSpec("usv", usv_fmu, {"U0": 0.8}), ComponentSpec("counter", counter3_fmu, {"y0": 2.0})]
    h, n = 0.1, 40
    with Master(specs, [Connection("usv", "U", "counter", "u")], step_size=h) as master:
        master.start()

        def episode() -> tuple[float, list[float]]:
            integral, speeds = 2.0, []
            for _ in range(n):
                speeds.append(master.get(["usv.U"])["usv.U"])  # what Counter3's u holds over the step
                integral += speeds[-1] * h
                master.step()
            out = master.get(["counter.y", "counter.steps"])
            assert out["counter.y"] == pytest.approx(integral, rel=1e-12, abs=1e-12)
            assert out["counter.steps"] == n
            return out["counter.y"], speeds

        first, speeds = episode()
        assert np.ptp(speeds) > 0.1  # the USV accelerates towards U_cmd: a real integral, not u * t
        master.reset()
        assert episode() == (first, speeds)
        assert master.components["counter"].strategy == "snapshot"


# ---- a crashing FMU takes its process down (the fixture the batch crash-isolation tests use) ------------


def test_crash_at_time_kills_the_simulating_process_with_sigsegv(partner_usv_fmu):
    simulate = "import fmpy, sys; fmpy.simulate_fmu(sys.argv[1], start_values={'crash_at_time': %s}, stop_time=1.0)"
    # not reached before the stop time: harmless
    subprocess.run([sys.executable, "-c", simulate % "5.0", str(partner_usv_fmu)], check=True, timeout=60)
    proc = subprocess.run([sys.executable, "-c", simulate % "0.5", str(partner_usv_fmu)], capture_output=True,
                          timeout=60)
    assert proc.returncode == -signal.SIGSEGV, (proc.returncode, proc.stderr[-2000:])
