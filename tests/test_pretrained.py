"""The shipped pretrained policies: each says how it was made and how it scores, loads with
weights_only=True, and does its mission on the scenario it was trained for."""
from __future__ import annotations

import json

import pytest

from seaair.agents.evaluate import run_episode
from seaair.agents.policy import PRETRAINED, load_policy, policy_env_overrides
from seaair.agents.train import training_config
from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario

SHIPPED = sorted(p.name for p in PRETRAINED.iterdir() if (p / "policy.pt").exists())


def test_the_papers_four_controllers_are_shipped():
    assert {"isotherm-paper-ddpg", "isotherm-eddy-ddpg", "rendezvous-paper-maddpg", "rendezvous-eddy-maddpg"} <= \
        set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_has_its_command_evaluation_and_readme(name):
    folder = PRETRAINED / name
    config = json.loads((folder / "config.json").read_text())
    scenario = name.rsplit("-", 1)[0]
    assert config["command"].startswith(f"seaair train {scenario} --algo {config['algo']}")
    assert config["algo"] == name.rsplit("-", 1)[1]
    assert json.loads((folder / "eval.json").read_text())["episodes"] >= 10
    assert config["command"] in (folder / "README.md").read_text()


@pytest.mark.parametrize("name", [n for n in SHIPPED if n.endswith("-maddpg")])
def test_shipped_maddpg_policy_reads_every_usv_and_lands(name):
    """One noisy episode of the shipped scenario, with BeiDou messages (as shipped)."""
    scenario = load_scenario(name.rsplit("-", 1)[0])
    assert scenario.mission["comms"] == "beidou"
    env = make(scenario, **policy_env_overrides(str(PRETRAINED / name)))
    m = run_episode(env, load_policy(name, env), seed=10_000)
    env.close()
    assert m["success"] and m["usvs_read"] == 3 and m["uav_landed"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_was_made_with_todays_preset(name):
    """A preset changed without retraining would leave a shipped policy that its own command no longer makes."""
    import importlib

    config = json.loads((PRETRAINED / name / "config.json").read_text())
    preset = importlib.import_module(f"seaair.agents.{config['algo']}").preset
    hyper = config["hyperparameters"]
    # what `seaair train` options set over the preset (--episodes, --seed, --heading, --focal, --set mission.*)
    flags = {k: hyper[k] for k in ("episodes", "seed", "heading", "focal") if k in hyper}
    today = training_config(preset, config["preset"], config["sets"], **flags)
    assert json.loads(json.dumps(today.to_json())) == hyper


def test_the_shipped_fleet_policy_acts_zero_shot_on_a_fleet_it_never_saw():
    """fleet-24-shared was trained on 24 USVs and 3 UAVs; the same checkpoint drives fleet-100's 108 agents."""
    name = "fleet-24-shared"
    config = json.loads((PRETRAINED / name / "config.json").read_text())
    assert config["trained_agents"] == {"usv": 24, "uav": 3}
    scenario = load_scenario("fleet-100", {"duration": 1200.0})
    env = make(scenario, **policy_env_overrides(str(PRETRAINED / name)))
    policy = load_policy(name, env)
    obs, infos = env.reset(seed=10_000)
    policy.reset(env)
    acted = set()
    while env.agents:
        actions = policy.act({a: obs[a] for a in env.agents}, infos)
        assert set(actions) == set(env.agents) and all(env.action_space(a).contains(x) for a, x in actions.items())
        acted |= set(actions)
        obs, _, _, _, infos = env.step(actions)
    env.close()
    assert len(acted) == 108
