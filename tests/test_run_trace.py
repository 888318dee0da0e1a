"""Runs into MCAP traces (orchestrator.runner.run_plain + orchestrator.recording): reproducible payloads and
log times, the seed reaching the noise, and a trace that says what was run (metadata, attachments)."""
from __future__ import annotations

import hashlib
import json
from importlib import metadata as importlib_metadata

import fmpy
import numpy as np
import pytest
from conftest import FMU_DIR, SCENARIOS

from seaair.orchestrator.runner import run_plain
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import parse_start_time, read_trace
from seaair.reports.data import load_run

DURATION = 20.0  # isotherm-paper: 200 steps of 0.1 s


def run(tmp_path_factory, scenario_name: str, **sets):
    scenario = load_scenario(scenario_name, sets)
    path = tmp_path_factory.mktemp("runs") / f"{scenario_name}.mcap"
    result = run_plain(scenario, path)
    assert result.status == "ok", result.error
    return scenario, result, read_trace(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """isotherm-paper twice with seed 1, once with seed 2; rendezvous-paper once."""
    return {
        "a": run(tmp_path_factory, "isotherm-paper", duration=DURATION),
        "b": run(tmp_path_factory, "isotherm-paper", duration=DURATION),
        "seed2": run(tmp_path_factory, "isotherm-paper", duration=DURATION, seed=2),
        "rendezvous": run(tmp_path_factory, "rendezvous-paper", duration=60.0),
    }


def test_a_run_reports_what_it_did(runs):
    scenario, result, trace = runs["a"]
    assert result.steps == scenario.steps == 200
    assert result.sim_time == pytest.approx(DURATION)
    assert result.error is None
    assert trace.complete


def test_same_seed_gives_identical_payloads_and_log_times_on_every_topic(runs):
    (_, _, a), (_, _, b) = runs["a"], runs["b"]
    assert a.topics == b.topics
    for topic in a.topics:
        assert a.raw_messages(topic) == b.raw_messages(topic), topic
    assert a.attachments == b.attachments
    # only the wall-clock record may differ
    differing = {name for name in a.metadata if a.metadata[name] != b.metadata.get(name)}
    assert differing <= {"seaair.run"}


def test_another_seed_changes_the_measured_temperature_only(runs):
    (_, _, a), (_, _, c) = runs["a"], runs["seed2"]
    ta, tc = a.table("/fmu/eddy"), c.table("/fmu/eddy")
    assert (ta["probe[1].T"] != tc["probe[1].T"]).mean() > 0.99
    np.testing.assert_array_equal(ta["probe[1].T_true"], tc["probe[1].T_true"])
    np.testing.assert_array_equal(a.table("/fmu/usv_0")["x"], c.table("/fmu/usv_0")["x"])
    # the noise has the scenario's standard deviation (sigma = sqrt(0.5))
    noise = ta["probe[1].T"] - ta["probe[1].T_true"]
    assert np.std(noise) == pytest.approx(0.5 ** 0.5, rel=0.15)


def test_channels_are_one_per_component_plus_events_and_scene(runs):
    scenario, _, trace = runs["rendezvous"]
    components = [c.name for c in scenario.components]
    assert components == ["eddy", "usv_0", "usv_1", "usv_2", "uav_0"]
    for name in components:
        assert f"/fmu/{name}" in trace.topics
        assert trace.message_count(f"/fmu/{name}") == scenario.steps + 1
    assert {"/events", "/scene"} <= set(trace.topics)
    assert trace.schemas["/events"] == "foxglove.Log"
    assert trace.schemas["/scene"] == "foxglove.SceneUpdate"
    assert trace.schemas["/fmu/usv_0"] == "seaair.fmu.USV"
    assert [e["name"] for e in trace.events()] == ["start", "end"]
    # every output of the component is in its messages
    _, payload = next(trace.messages("/fmu/uav_0"))
    assert {"x", "y", "V", "phase", "soc", "range_left"} <= set(payload)
    assert isinstance(payload["phase"], int)


def test_disabled_components_have_no_channel(runs):
    _, _, trace = runs["a"]
    assert "/fmu/usv_0" in trace.topics and "/fmu/usv_1" not in trace.topics


def test_log_times_start_at_the_scenario_start_time_and_advance_by_the_step(runs):
    scenario, _, trace = runs["a"]
    start = parse_start_time(scenario.start_time)
    assert trace.start_time_ns == start
    times = [t for t, _ in trace.raw_messages("/fmu/eddy")]
    assert times == [start + k * 100_000_000 for k in range(scenario.steps + 1)]
    assert trace.raw_messages("/events")[0][0] == start
    assert trace.raw_messages("/events")[-1][0] == start + 20 * 1_000_000_000


def test_another_start_time_shifts_the_log_times(tmp_path_factory):
    scenario, _, trace = run(tmp_path_factory, "isotherm-paper", duration=1.0, start_time="2030-06-01T12:00:00Z")
    start = parse_start_time("2030-06-01T12:00:00Z")
    assert [t for t, _ in trace.raw_messages("/fmu/usv_0")][:3] == [start, start + 100_000_000, start + 200_000_000]
    assert next(trace.messages("/fmu/usv_0"))[0] == 0.0  # sim time read back from the log time


def test_metadata_carries_the_resolved_scenario(runs):
    scenario, _, trace = runs["a"]
    record = trace.metadata["seaair.scenario"]
    assert record["name"] == "isotherm-paper"
    resolved = json.loads(record["resolved"])
    assert resolved == json.loads(json.dumps(scenario.resolved()))
    assert resolved["duration"] == DURATION and resolved["seed"] == 1
    assert resolved["components"]["eddy"]["parameters"]["noise_std"] == pytest.approx(0.5 ** 0.5)


def test_metadata_identifies_every_fmu_by_guid_and_sha256(runs):
    scenario, _, trace = runs["rendezvous"]
    fmus = {name: json.loads(text) for name, text in trace.metadata["seaair.fmus"].items()}
    assert set(fmus) == {c.name for c in scenario.components}
    for name, ident in fmus.items():
        file = scenario.component(name).path
        assert file.parent == FMU_DIR and ident["path"] == str(file)
        assert ident["sha256"] == hashlib.sha256(file.read_bytes()).hexdigest()
        assert ident["guid"] == fmpy.read_model_description(str(file)).guid
        assert ident["fmi_version"] == "2.0"
    assert fmus["usv_1"]["model"] == "USV" and fmus["uav_0"]["model"] == "UAV"


def test_metadata_carries_seeds_and_versions(runs):
    _, _, trace = runs["seed2"]
    assert trace.metadata["seaair.seeds"] == {"scenario": "2"}
    assert json.loads(trace.metadata["seaair.scenario"]["resolved"])["components"]["eddy"]["parameters"]["seed"] == 2
    versions = trace.metadata["seaair.versions"]
    for package in ("fmpy", "numpy", "mcap"):
        assert versions[package] == importlib_metadata.version(package)
    assert versions["python"].count(".") == 2
    assert trace.metadata["seaair.invocation"] == {"mode": "plain"}


def test_scenario_and_system_files_are_attached(runs):
    _, _, trace = runs["rendezvous"]
    assert trace.attachments["rendezvous-paper.toml"] == (SCENARIOS / "rendezvous-paper.toml").read_bytes()
    assert trace.attachments["rendezvous.ssd"] == (SCENARIOS / "systems" / "rendezvous.ssd").read_bytes()


def test_trace_decimation_keeps_every_nth_step_and_the_last(tmp_path_factory):
    scenario, result, trace = run(tmp_path_factory, "isotherm-paper", duration=2.1, **{"trace.decimation": 10})
    times = trace.table("/fmu/usv_0")["time"]
    np.testing.assert_allclose(times, [0.0, 1.0, 2.0, 2.1])
    assert result.steps == 21


def test_an_fmu_error_ends_the_run_cleanly_with_an_event(tmp_path):
    scenario = load_scenario("isotherm-paper", {"duration": 1.0, "usv_0.T_yaw": 0.0})  # in range, but invalid
    result = run_plain(scenario, tmp_path / "failed.mcap")
    assert result.status == "failed" and result.steps == 0
    assert "usv_0" in result.error and "T_yaw" in result.error
    trace = read_trace(tmp_path / "failed.mcap")
    assert trace.complete  # finished and readable
    last = trace.events()[-1]
    assert last["name"] == "fmu_error" and last["level"] == "error"
    assert last["fields"] == {"component": "usv_0", "call": "fmi2ExitInitializationMode"}


# --- reading a finished run's trace ---------------------------------------------------------------


def test_a_mission_trace_reads_directly_as_mcaps_reader_reads_it(tmp_path):
    from seaair import runs as run_path

    scenario = load_scenario("rendezvous-eddy", {"duration": 1800.0})  # the demo's run, shorter
    path = tmp_path / "mission.mcap"
    assert run_path.run(scenario, "planner", path).status == "ok"
    direct, through_mcap = read_trace(path), read_trace(path)
    raw = direct._read_chunks()
    through_mcap._read_messages()
    assert raw is not None and raw == through_mcap._raw and list(raw) == list(through_mcap._raw)
    assert {t for t in raw if t.startswith("/agents/")} and len(raw["/scene"]) > 100
    direct._raw = raw
    for topic in [t for t in raw if t.startswith("/fmu/")]:  # the columns of both, bit for bit
        a, b = direct.table(topic), through_mcap.table(topic)
        assert a.keys() == b.keys() and all(a[k].dtype == b[k].dtype for k in a), topic
        assert all(np.array_equal(a[k].view(np.uint8), b[k].view(np.uint8)) for k in a), topic


def test_a_plain_runs_trace_reads_directly_as_mcaps_reader_reads_it(runs):
    for _, _, trace in runs.values():
        through_mcap = read_trace(trace.path)
        through_mcap._read_messages()
        assert read_trace(trace.path)._read_chunks() == through_mcap._raw


def test_a_mission_trace_records_the_settings_the_env_applied(tmp_path):
    """The scenario's [mission] block, a trained policy's own settings and a --set: the start event says which
    values the run had (isotherm-eddy-ddpg was trained with the compass filter's ekf_q 0.2 and 20 degrees a
    decision; the scenario's heading range is the tracker's)."""
    from seaair import runs as run_path

    scenario = load_scenario("isotherm-eddy", {"duration": 120.0, "mission.tolerance_m": 7.0})
    path = tmp_path / "mission.mcap"
    assert run_path.run(scenario, "isotherm-eddy-ddpg", path).status == "ok"
    start = next(m for _, m in read_trace(path).messages("/events/detail") if m["name"] == "start")
    applied = start["fields"]["mission_settings"]
    assert (applied["estimator"], applied["ekf_q"], applied["heading_range_deg"]) == ("compass", 0.2, 20.0)
    assert applied["tolerance_m"] == 7.0 and applied["kind"] == "isotherm"
    assert scenario.mission.get("heading_range_deg") != 20.0
    run = load_run(read_trace(path))  # the report reads them so, and lists what the scenario does not say
    assert run.setting("heading_range_deg") == 20.0 and run.setting("tolerance_m") == 7.0
    assert {"ekf_q", "heading_range_deg", "estimator"} <= set(run.applied_otherwise())
    assert "tolerance_m" not in run.applied_otherwise()  # the scenario's --set says it
