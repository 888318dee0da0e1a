"""The one run path (seaair.runs): every entry point - `seaair run`, `eval`, `batch`, `demo` and the Python
façade - builds the env for a scenario and a policy the same way, so a policy sees in a batch exactly what it
sees in a single run, and a policy that does not fit a scenario is refused before anything runs, naming both."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import seaair
from seaair import cli
from seaair.agents.checkpoint import PRETRAINED
from seaair.agents.evaluate import json_safe
from seaair.batch import flatten, run_batch
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace
from seaair.runs import PolicyMismatch, build

# Each shipped policy on its own scenario, short enough for a test; two seeds each.
SHIPPED = {
    "isotherm-paper-ddpg": ("isotherm-paper", {"duration": 200.0}),
    "isotherm-eddy-ddpg": ("isotherm-eddy", {"duration": 600.0}),
    "rendezvous-paper-maddpg": ("rendezvous-paper", {"duration": 1800.0}),
    "rendezvous-eddy-maddpg": ("rendezvous-eddy", {"duration": 1800.0}),
}
SEEDS = range(3, 5)


def as_row(metrics: dict) -> dict:
    return json.loads(json.dumps(json_safe(flatten(metrics))))  # a batch row: flat, strict JSON, NaN as null


@pytest.mark.parametrize("policy", sorted(SHIPPED))
def test_a_batch_gives_per_seed_exactly_the_metrics_of_a_single_run(policy, tmp_path):
    scenario, sets = SHIPPED[policy]
    batch = run_batch(scenario, seeds=SEEDS, sets=sets, policy=policy, out=tmp_path / "b", workers=2,
                      progress=False, report=False)
    assert batch.ok, [r["error"] for r in batch.rows]
    by_seed = {r["seed"]: r for r in batch.rows}
    for seed in SEEDS:
        single = seaair.run(scenario, policy, sets=sets, seed=seed, trace=tmp_path / f"run-{seed}.mcap")
        assert single.status == "ok"
        assert single.metrics, "a mission run reports metrics"
        assert by_seed[seed]["metrics"] == as_row(single.metrics), (policy, seed)
        ours = read_trace(tmp_path / f"run-{seed}.mcap")
        theirs = read_trace(tmp_path / "b" / by_seed[seed]["trace"])
        agent = "/agents/usv_0"
        assert ours.raw_messages(agent) == theirs.raw_messages(agent)


@pytest.mark.parametrize(("scenario", "policy", "fragments"), [
    ("rendezvous-paper", "isotherm-paper-ddpg",
     ["policy 'isotherm-paper-ddpg' acts in mission 1 (isotherm tracking)", "scenario 'rendezvous-paper' is "
      "mission 2 (sea-air rendezvous)", "trained on isotherm-paper"]),
    ("isotherm-paper", "rendezvous-paper-maddpg",
     ["policy 'rendezvous-paper-maddpg' acts in mission 2", "scenario 'isotherm-paper' is mission 1"]),
    ("isotherm-eddy", "planner", ["policy 'planner' acts in mission 2", "scenario 'isotherm-eddy' is mission 1"]),
])
def test_a_policy_for_another_mission_is_refused_naming_both(scenario, policy, fragments, capsys):
    assert cli.main(["run", scenario, "--policy", policy, "-q", "--trace", "unused.mcap"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("seaair: error: ")
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert "unknown key" not in err
    assert not Path("unused.mcap").exists()


def test_a_policy_whose_observation_does_not_fit_is_refused(tmp_path):
    folder = tmp_path / "wide"
    shutil.copytree(PRETRAINED / "isotherm-paper-ddpg", folder)
    config = json.loads((folder / "config.json").read_text())
    config["obs_dim"] += 1
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(PolicyMismatch, match=r"observes \d+ values per USV, but usv_0 of scenario "
                                             r"'isotherm-paper' gives \d+"):
        build(load_scenario("isotherm-paper"), str(folder))


def test_a_multi_agent_policy_for_other_agents_is_refused(tmp_path):
    folder = tmp_path / "four"
    shutil.copytree(PRETRAINED / "rendezvous-paper-maddpg", folder)
    config = json.loads((folder / "config.json").read_text())
    config["agents"] = ["usv_0", "usv_1", "uav_0"]
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(PolicyMismatch, match="acts for agents usv_0, usv_1, uav_0, but scenario 'rendezvous-paper' "
                                             "has usv_0, usv_1, usv_2, uav_0"):
        build(load_scenario("rendezvous-paper"), str(folder))


@pytest.mark.parametrize(("text", "fragment"), [
    ("{not json", "config.json: not valid JSON"),
    ('{"algo": "ppo", "hyperparameters": {"hidden": [8]}}',
     "key 'algo': expected one of ddpg, maddpg, shared, got 'ppo'"),
    ('{"algo": "ddpg", "obs_dim": 8, "act_dim": 1}', "key 'hyperparameters': expected an object"),
    ('{"algo": "ddpg", "hyperparameters": {"hidden": "abc"}}', "key 'hyperparameters.hidden': expected a list"),
])
def test_a_bad_policy_config_is_an_error_that_names_the_file(text, fragment, tmp_path, capsys):
    folder = tmp_path / "bad"
    shutil.copytree(PRETRAINED / "isotherm-paper-ddpg", folder)
    (folder / "config.json").write_text(text)
    assert cli.main(["run", "isotherm-paper", "--policy", str(folder), "-q", "--trace",
                     str(tmp_path / "t.mcap")]) == 2
    err = capsys.readouterr().err
    assert str(folder / "config.json") in err and fragment in err, err


def test_eval_uses_the_policys_env_settings(capsys):
    assert cli.main(["eval", "isotherm-paper", "--policy", "isotherm-paper-ddpg", "--episodes", "1",
                     "--set", "duration=60", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 1 and result["cross_track_mean_m"] >= 0


def test_the_facade_makes_the_env_a_policy_was_trained_on():
    env = seaair.make_env("isotherm-paper", policy="isotherm-paper-ddpg")
    plain = seaair.make_env("isotherm-paper")
    try:
        config = json.loads((PRETRAINED / "isotherm-paper-ddpg" / "config.json").read_text())
        assert env.observation_space("usv_0").shape == (config["obs_dim"],)
        assert plain.observation_space("usv_0").shape != env.observation_space("usv_0").shape
        policy = seaair.load_policy("isotherm-paper-ddpg", env)
        obs, infos = env.reset(seed=0)
        policy.reset(env)
        actions = policy.act(obs, infos)
        assert env.action_space("usv_0").contains(actions["usv_0"])
    finally:
        env.close()
        plain.close()


def test_the_facade_simulates_an_fmu_and_reports_a_run(tmp_path):
    out = seaair.simulate(seaair.fmu_path("USV"), stop_time=1.0, sets={"psi_cmd": 1.0})
    assert out["time"][0] == 0.0 and out["time"][-1] == pytest.approx(1.0)
    assert len(out["psi"]) == len(out["time"]) == 11
    result = seaair.run("isotherm-paper", "contour", sets={"duration": 30.0}, trace=tmp_path / "c.mcap")
    pdf = seaair.report(result.trace)
    assert pdf == tmp_path / "c.pdf" and pdf.read_bytes().startswith(b"%PDF")


def test_importing_seaair_loads_no_library(tmp_path):
    import subprocess
    import sys

    code = "import sys, seaair; print(sorted(m for m in sys.modules if m.startswith('seaair.')))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_simulate_writes_its_trace_with_run_metadata(tmp_path, capsys):
    fmu = seaair.fmu_path("USV")
    out = tmp_path / "usv.mcap"
    assert cli.main(["simulate", str(fmu), "--stop-time", "2", "--set", "psi_cmd=0.5", "-o", str(out)]) == 0
    trace = read_trace(out)
    assert trace.complete
    sim = trace.metadata["seaair.simulation"]
    assert sim["source"] == str(fmu) and json.loads(sim["sets"]) == {"psi_cmd": 0.5}
    ident = json.loads(trace.metadata["seaair.fmus"]["USV"])
    assert ident["sha256"] and ident["guid"]
    assert "seaair" in trace.metadata["seaair.versions"]
    assert trace.message_count("/fmu/USV") == 21
