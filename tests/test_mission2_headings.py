"""Mission 2's headings: each USV's true cross-track distance is measured while the mission needs it, and a
mission-2 controller takes its headings from the contour tracker or from a trained mission-1 DDPG policy (the
paper's hybrid), sensing as that policy was trained to."""
from __future__ import annotations

import json

import numpy as np
import pytest

from seaair import cli
from seaair.agents.ddpg import DDPGPolicy
from seaair.agents.evaluate import run_episode
from seaair.agents.heading import HEADING_KEYS, heading_controller, heading_settings
from seaair.agents.policy import load_policy, policy_info
from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.geometry import cross_track
from seaair.orchestrator.scenario import load_scenario
from seaair.runs import build

EDDY_DDPG = "isotherm-eddy-ddpg"
USVS = ["usv_0", "usv_1", "usv_2"]


def eddy(duration: float = 3600.0):
    return load_scenario("rendezvous-eddy", {"duration": duration})


# ---- the USVs' tracking in mission 2 ----


def test_each_usv_reports_its_true_cross_track_while_it_is_an_agent():
    env = make(load_scenario("rendezvous-paper", {"duration": 3600.0}))
    policy = load_policy("planner", env)
    obs, infos = env.reset(seed=3)
    policy.reset(env)
    seen = {u: [] for u in USVS}
    while env.agents:
        obs, _, terms, truncs, infos = env.step(policy.act(obs, infos))
        probe = env.probe_state()
        for u in USVS:
            if u in infos:
                v, p = env.vehicles[u], probe[u]
                truth = cross_track(p["T_true"], v.T_target, p["dTdx"], p["dTdy"], env.pol)
                assert infos[u]["cross_track_m"] == pytest.approx(truth, rel=1e-12, abs=1e-9)
                seen[u].append(abs(truth))
                if terms[u] or truncs[u]:
                    assert infos[u]["metrics"]["cross_track_mean_m"] == pytest.approx(np.mean(seen[u]))
    metrics = next(i["episode_metrics"] for i in infos.values())
    env.close()
    tol = env.settings.tolerance_m
    assert all(errs and errs[0] <= tol for errs in seen.values())  # each starts on its isotherm: no approach
    assert metrics["usv_cross_track_mean_m"] == pytest.approx(np.mean([np.mean(e) for e in seen.values()]))
    assert metrics["usv_cross_track_max_m"] == pytest.approx(max(max(e) for e in seen.values()))


def test_a_usv_that_holds_its_course_leaves_the_isotherm_and_the_metric_says_so():
    """The same planner speeds with every heading change 0 against the contour tracker's headings."""
    env = make(eddy())
    planner = load_policy("planner", env)

    def straight(obs, infos):
        return {a: np.array([0.0, x[-1]], np.float32) if a in USVS else x
                for a, x in planner.act(obs, infos).items()}

    tracked = run_episode(env, planner, seed=5)["usv_cross_track_mean_m"]
    obs, infos = env.reset(seed=5)
    planner.reset(env)
    while env.agents:
        obs, _, _, _, infos = env.step(straight(obs, infos))
    held = next(i["episode_metrics"] for i in infos.values())["usv_cross_track_mean_m"]
    env.close()
    assert held > 3 * tracked


# ---- a mission-2 built-in with a DDPG policy's headings ----


def test_a_ddpg_heading_brings_the_settings_it_senses_by():
    trained = json.loads((policy_info(EDDY_DDPG).folder / "config.json").read_text())["hyperparameters"]["env"]
    want = {k: trained[k] for k in HEADING_KEYS if k in trained}
    assert want["estimator"] == "compass" and heading_settings(EDDY_DDPG) == want
    assert "reward" in trained and "reward" not in heading_settings(EDDY_DDPG)  # mission 1's, not its sensing
    assert heading_settings("contour") == {}
    assert policy_info(f"planner@{EDDY_DDPG}").env == want
    assert policy_info(f"planner@{EDDY_DDPG}").missions == ("rendezvous",)


def test_planner_at_a_ddpg_policy_steers_each_usv_as_that_policy_would():
    env, policy = build(eddy(), f"planner@{EDDY_DDPG}")
    assert env.settings.estimator == "compass" and env.settings.heading_range_deg == 20.0
    alone = heading_controller(EDDY_DDPG)
    obs, infos = env.reset(seed=2)
    policy.reset(env)
    alone.reset(env)
    for _ in range(5):
        actions = policy.act(obs, infos)
        own = alone.act({u: infos[u]["heading_obs"] for u in USVS if u in obs}, infos)
        for u in own:
            assert actions[u][0] == pytest.approx(float(own[u][0]), abs=1e-7)
        obs, _, _, _, infos = env.step(actions)
    env.close()
    assert isinstance(policy.heading, DDPGPolicy)


@pytest.mark.parametrize("spec, says", [
    ("rendezvous-eddy-maddpg@contour", "a trained policy keeps the heading controller"),
    ("planner@rendezvous-eddy-maddpg", "expected a mission-1 DDPG policy"),
    ("planner@no-such-policy", "use contour or a trained DDPG policy"),
    ("random@" + EDDY_DDPG, "gives a mission-2 built-in"),
    ("planner@", "expected SPEEDS@HEADING"),
])
def test_a_heading_that_cannot_be_given_is_refused(spec, says):
    with pytest.raises(ValueError, match=says):
        policy_info(spec)


def test_a_ddpg_heading_sensing_otherwise_is_refused_with_the_settings_it_needs():
    env = make(eddy())  # the scenario's own alpha-beta filter: 8 values per USV, where the policy wants 12
    policy = load_policy(f"planner@{EDDY_DDPG}", env)
    obs, infos = env.reset(seed=0)
    policy.reset(env)
    with pytest.raises(ValueError, match=r"observes 12 values per USV, usv_0 gives 8: .*estimator='compass'"):
        policy.act(obs, infos)
    env.close()


def test_training_with_a_ddpg_heading_keeps_its_settings_and_a_set_still_wins(tmp_path, capsys):
    out = tmp_path / "m2"
    assert cli.main(["train", "rendezvous-eddy", "--algo", "maddpg", "--episodes", "1", "--heading", EDDY_DDPG,
                     "--set", "duration=1200", "--set", "mission.ekf_q=0.3", "--out", str(out), "-q"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["hyperparameters"]["heading"] == EDDY_DDPG
    env = config["hyperparameters"]["env"]
    assert env["estimator"] == "compass" and env["heading_range_deg"] == 20.0 and env["ekf_q"] == 0.3
    capsys.readouterr()
    assert cli.main(["eval", "rendezvous-eddy", "--policy", str(out), "--episodes", "1", "--set", "duration=1200",
                     "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["usv_cross_track_mean_m"] > 0
