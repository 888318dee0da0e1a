"""The shared-actor learner with mean-field critics (agents/shared.py): its networks do not grow with the
fleet, a policy trained on N agents of a role acts on another N, the critic pools the others (itself and the
finished left out), it trains end to end on mission 2 (CLI, checkpoints loaded with weights_only=True,
residual over the planner), and a seed fixes the weights to the byte."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from spread_env import SpreadEnv

from seaair import cli
from seaair.agents.checkpoint import CheckpointError
from seaair.agents.maddpg import MADDPG
from seaair.agents.policy import load_policy
from seaair.agents.shared import MeanFieldCritics, SharedConfig, SharedLearner, SharedPolicy
from seaair.agents.train import train
from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace

torch.set_num_threads(1)

# mission 2 made quick (as tests/test_maddpg.py): the UAV takes off at once and reads the USVs in a few decisions
READ_FAST = {"d_max": 1.0e7, "launch_time": 0.0, "control_period": 20.0, "data_volume": 5.0e6}


def rendezvous(duration: float = 400.0):
    return make(load_scenario("rendezvous-paper", {"duration": duration}), **READ_FAST)


def config(**changes) -> SharedConfig:
    base = dict(hidden=(32, 32), embed=8, batch_size=16, buffer_size=2000, warmup_episodes=1, episodes=4, seed=0,
                eval_every=100, eval_episodes=1, td3=True, heading="none", env={})
    return SharedConfig(**{**base, **changes})


def run_training(make_env, cfg: SharedConfig, out, episodes: int | None = None, resume: bool = False):
    probe = make_env()
    learner = SharedLearner(probe, cfg)
    probe.close()
    meta = {"algo": "shared", "preset": "test", "scenario": "test", "hyperparameters": cfg.to_json(),
            **learner.describe()}
    train(make_env, learner, episodes=episodes or cfg.episodes, out=out, seed=cfg.seed, eval_every=cfg.eval_every,
          eval_episodes=cfg.eval_episodes, config=meta, resume=resume, progress=False)
    return learner


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# ---- sizes independent of N ----

def test_actor_and_critic_sizes_do_not_depend_on_the_number_of_agents():
    small, large = SharedLearner(SpreadEnv(3, 1), config()), SharedLearner(SpreadEnv(7, 2), config())
    a, b = small.algo.nets[0], large.algo.nets[0]
    for role in ("usv", "uav"):
        assert n_params(a.actors[role]) == n_params(b.actors[role]) > 0
        assert a.critics.in_features[role] == b.critics.in_features[role]
    assert n_params(a.critics) == n_params(b.critics)
    # every weight of the checkpoint has the same shape: one file fits every fleet size
    assert {k: v.shape for k, v in a.state_dict().items()} == {k: v.shape for k, v in b.state_dict().items()}
    # MADDPG's critic, for contrast, reads every agent: 4 agents -> 9 agents more than doubles its input
    assert MADDPG([4] * 9, 1, config(ensemble=1)).joint_dim > 2 * MADDPG([4] * 4, 1, config()).joint_dim
    # only the replay memory holds the training env's agents
    assert small.algo.buffers[0].data["usv.obs"].shape[1:] == (3, 4)
    assert large.algo.buffers[0].data["usv.obs"].shape[1:] == (7, 4)


def test_the_critic_pools_the_others_without_itself_and_without_the_finished():
    torch.manual_seed(0)
    critics = MeanFieldCritics({"usv": (4, 1), "uav": (3, 1)}, (16, 16), embed=8, twins=2)
    assert critics.in_features == {"usv": 4 + 1 + 2 * (8 + 1), "uav": 3 + 1 + 2 * (8 + 1)}

    def q(obs, act, alive, own_act=None):
        return critics(obs, act, alive, own_act)["usv"]

    obs = {"usv": torch.randn(2, 5, 4), "uav": torch.randn(2, 2, 3)}
    act = {"usv": torch.rand(2, 5, 1) * 2 - 1, "uav": torch.rand(2, 2, 1) * 2 - 1}
    alive = {"usv": torch.tensor([[1, 1, 1, 1, 0], [1, 0, 1, 1, 1]], dtype=torch.float32), "uav": torch.ones(2, 2)}
    base = q(obs, act, alive)
    assert base.shape == (2, 2, 5)  # twins, batch, agents
    assert not torch.allclose(base[0], base[1])  # two independent critics
    torch.testing.assert_close(critics(obs, act, alive, twins=1)["usv"], base[:1])  # the first alone
    perm = torch.tensor([3, 0, 4, 1, 2])  # the order of the agents does not matter
    permuted = q({**obs, "usv": obs["usv"][:, perm]}, {**act, "usv": act["usv"][:, perm]},
                 {**alive, "usv": alive["usv"][:, perm]})
    torch.testing.assert_close(permuted, base[:, :, perm])
    dead = obs["usv"].clone()  # what a finished agent holds reaches no one
    dead[0, 4], dead[1, 1] = 99.0, -99.0
    live = (alive["usv"] > 0).expand(2, -1, -1)
    torch.testing.assert_close(q({**obs, "usv": dead}, act, alive)[live], base[live])
    own = {"usv": torch.full((2, 5, 1), 0.3), "uav": act["uav"]}  # the actor update: its own action, not the stored
    changed = act["usv"].clone()
    changed[:, 0] = -changed[:, 0]
    mine, other = q(obs, act, alive, own), q(obs, {**act, "usv": changed}, alive, own)
    torch.testing.assert_close(other[:, :, 0], mine[:, :, 0], rtol=1e-5, atol=1e-5)  # not in its own mean
    assert not torch.allclose(other[:, :, 2], mine[:, :, 2])  # but in the others'
    idx = torch.tensor([[4, 1], [0, 3]])  # the Q of some focal agents, the means over all: their rows of the whole
    torch.testing.assert_close(critics(obs, act, alive, focal={"usv": idx})["usv"],
                               base.gather(2, idx.unsqueeze(0).expand(2, -1, -1)))


# ---- a policy trained on N agents acts on another N ----

def test_a_policy_trained_on_three_usvs_acts_on_seven(tmp_path):
    learner = run_training(lambda: SpreadEnv(3, 1, finish_at=6), config(episodes=5), tmp_path)
    assert learner.updates_done() > 0
    state = torch.load(tmp_path / "policy.pt", weights_only=True)  # tensors only
    assert state["format"] == "seaair.policy/1"
    config_json = json.loads((tmp_path / "config.json").read_text())
    assert config_json["algo"] == "shared" and config_json["trained_agents"] == {"usv": 3, "uav": 1}
    mine = learner.policy()
    for n_usvs, n_uavs in ((3, 1), (7, 2), (1, 1)):
        env = SpreadEnv(n_usvs, n_uavs)
        policy = load_policy(str(tmp_path), env)
        assert isinstance(policy, SharedPolicy)
        obs, infos = env.reset(seed=5)
        policy.reset(env)
        mine.reset(env)
        while env.agents:
            actions = policy.act(obs, infos)
            assert set(actions) == set(obs) and all(a.shape == (1,) and abs(a[0]) <= 1 for a in actions.values())
            for agent, a in actions.items():  # each agent runs its role's actor on its own observation
                role = agent.split("_")[0]
                alone = learner.algo.act(0, {role: obs[agent][None]})[role][0]  # (a batch of one rounds apart)
                np.testing.assert_allclose(a, alone, rtol=0, atol=1e-6)
                np.testing.assert_allclose(a, mine.act({agent: obs[agent]}, infos)[agent], rtol=0, atol=1e-6)
            obs, _, _, _, infos = env.step(actions)
            obs = {a: obs[a] for a in env.agents}


def test_a_policy_trained_on_a_small_fleet_acts_on_fleet_24(tmp_path):
    """The fleet mission (orchestrator/envs/fleet.py) on the 3-USV system, residual over the fleet planner; the
    same policy file then acts for 24 USVs and 3 UAVs."""
    small = {"kind": "fleet", "launch_time": 0.0, "control_period": 600.0}

    def fleet3():
        return make(load_scenario("rendezvous-paper", {"duration": 6000.0}), **small)

    learner = run_training(fleet3, config(episodes=3, heading="contour", base="planner", focal=2, env=small),
                           tmp_path)
    assert learner.updates_done() > 0 and learner.describe()["mission"] == "fleet"
    env = make("fleet-24")
    policy = load_policy(str(tmp_path), env)
    obs, infos = env.reset(seed=1)
    policy.reset(env)
    for _ in range(3):
        actions = policy.act(obs, infos)
        assert set(actions) == set(obs) and len(actions) == 27
        assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())
        obs, _, _, _, infos = env.step(actions)
        obs = {a: obs[a] for a in env.agents}
    env.close()


def test_a_policy_is_refused_where_its_roles_do_not_fit(tmp_path):
    run_training(lambda: SpreadEnv(2, 1), config(episodes=2), tmp_path)
    env = rendezvous()
    with pytest.raises(CheckpointError, match="usv actor observes 4 values"):
        load_policy(str(tmp_path), env)
    env.close()
    learner = SharedLearner(SpreadEnv(2, 1), config())
    with pytest.raises(ValueError, match="replay memory holds"):  # one fleet per training
        learner.bind_env(SpreadEnv(4, 1))


# ---- training ----

def test_same_seed_same_weights_to_the_byte(tmp_path):
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        run_training(lambda: SpreadEnv(3, 1, finish_at=8), config(episodes=4, seed=seed), tmp_path / name)
    a, b, c = ((tmp_path / n / "policy.pt").read_bytes() for n in "abc")
    assert a == b and a != c


def test_resume_continues_as_if_uninterrupted(tmp_path):
    cfg = config(episodes=4, eval_every=2)
    run_training(lambda: SpreadEnv(3, 1), cfg, tmp_path / "straight")
    run_training(lambda: SpreadEnv(3, 1), cfg, tmp_path / "split", episodes=2)
    run_training(lambda: SpreadEnv(3, 1), cfg, tmp_path / "split", resume=True)
    assert (tmp_path / "straight" / "policy.pt").read_bytes() == (tmp_path / "split" / "policy.pt").read_bytes()


def test_focal_agents_train_on_live_agents_and_cost_less_with_a_large_fleet():
    learner = SharedLearner(SpreadEnv(40, 3), config(focal=4, batch_size=8, warmup_episodes=0))
    algo = learner.algo
    alive = {"usv": (torch.rand(8, 40) < 0.3).float(), "uav": torch.ones(8, 3)}
    focal = algo.pick_focal(alive)
    assert focal["uav"] is None and focal["usv"].shape == (8, 4)  # the 3 UAVs: all of them
    picked = alive["usv"].gather(1, focal["usv"])
    assert torch.equal(picked.sum(1), alive["usv"].sum(1).clamp(max=4))  # live agents first
    env = SpreadEnv(40, 3, horizon=12)
    learner.start_episode(0)
    obs, infos = env.reset(seed=0)
    learner.bind_env(env)
    while env.agents:
        actions = learner.act(obs, infos, explore=True)
        next_obs, rewards, terms, truncs, infos = env.step(actions)
        stats = learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
        obs = {a: next_obs[a] for a in env.agents}
    assert learner.updates_done() == 12 - 8 + 1 and all(np.isfinite(v) for v in stats[-1].values())


def test_sub_policies_store_their_episodes_in_their_own_replay():
    env = SpreadEnv(3, 1, horizon=5)
    learner = SharedLearner(env, config(ensemble=3, warmup_episodes=0, batch_size=4))
    steps = [0, 0, 0]
    for ep in range(6):
        learner.start_episode(ep)
        obs, infos = env.reset(seed=ep)
        learner.bind_env(env)
        while env.agents:
            actions = learner.act(obs, infos, explore=True)
            next_obs, rewards, terms, truncs, infos = env.step(actions)
            learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
            steps[learner.k] += 1
            obs = {a: next_obs[a] for a in env.agents}
    assert [len(b) for b in learner.algo.buffers] == steps and sum(steps) == 30 and max(steps) < 30
    assert len(learner.algo.nets) == 3 and learner.updates_done() > 0


def test_rendezvous_training_end_to_end_with_headings_from_the_contour_tracker(tmp_path):
    cfg = config(episodes=18, warmup_episodes=2, batch_size=32, heading="contour", eval_every=18, env=dict(READ_FAST))
    learner = run_training(rendezvous, cfg, tmp_path)
    assert learner.steps >= 200 and learner.updates_done() > 100  # a few hundred decisions
    for name in ("policy.pt", "config.json", "training_state.pt", "training.mcap", "history.json"):
        assert (tmp_path / name).exists(), name
    torch.load(tmp_path / "training_state.pt", weights_only=True)
    trace = read_trace(tmp_path / "training.mcap")
    assert len(list(trace.messages("/train/episode"))) == 18
    updates = [p for _, p in trace.messages("/train/update")]
    assert updates[-1]["critic_loss"] is not None and updates[-1]["q_mean"] is not None
    config_json = json.loads((tmp_path / "config.json").read_text())
    assert config_json["roles"]["usv"] == {"env_obs_dim": 12, "obs_dim": 12, "act_dim": 1, "heading": True,
                                           "base": False}
    assert config_json["roles"]["uav"]["act_dim"] == 1 and config_json["mission"] == "rendezvous"
    env = rendezvous()
    loaded, mine = load_policy(str(tmp_path), env), learner.policy()
    twin = rendezvous()
    obs, infos = env.reset(seed=3)
    obs2, infos2 = twin.reset(seed=3)
    loaded.reset(env)
    mine.reset(twin)
    while env.agents:
        a, b = loaded.act(obs, infos), mine.act(obs2, infos2)
        assert a.keys() == b.keys() == set(obs)
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])
            assert a[agent].shape == env.action_space(agent).shape
        obs, _, _, _, infos = env.step(a)
        obs2, _, _, _, infos2 = twin.step(b)
        obs, obs2 = {x: obs[x] for x in env.agents}, {x: obs2[x] for x in twin.agents}
    env.close()
    twin.close()


def test_residual_with_zero_correction_acts_as_the_planner_and_asks_it_once_a_decision():
    env = rendezvous()
    learner = SharedLearner(env, config(heading="contour", base="planner", batch_size=1000))  # (no updates)
    with torch.no_grad():  # the actors' last layers zero: no correction
        for actor in learner.algo.nets[0].actors.values():
            actor.net[-1].weight.zero_()
            actor.net[-1].bias.zero_()
    planner, twin = load_policy("planner", env), rendezvous()
    calls = []
    learner.start_episode(5)  # past warm-up
    obs, infos = env.reset(seed=2)
    obs2, infos2 = twin.reset(seed=2)
    learner.bind_env(env)
    act = learner.acting.base.act
    learner.acting.base.act = lambda o, i: calls.append(env.master.time) or act(o, i)
    planner.reset(twin)
    decisions = 0
    while env.agents:
        a, b = learner.act(obs, infos, explore=False), planner.act(obs2, infos2)
        assert a.keys() == b.keys()
        for agent in a:
            np.testing.assert_allclose(a[agent], b[agent], atol=1e-6)
        next_obs, rewards, terms, truncs, infos = env.step(a)
        learner.observe(obs, a, rewards, next_obs, terms, truncs, infos)
        obs2, _, _, _, infos2 = twin.step(b)
        obs, obs2 = {x: next_obs[x] for x in env.agents}, {x: obs2[x] for x in twin.agents}
        decisions += 1
    assert len(calls) == decisions and len(set(calls)) == len(calls)  # once a decision
    env.close()
    twin.close()


def test_cli_trains_shared_and_eval_and_run_use_it(tmp_path, capsys):
    out = tmp_path / "shared"
    assert cli.main(["train", "rendezvous-paper", "--algo", "shared", "--episodes", "1", "--focal", "2",
                     "--out", str(out), "--set", "duration=900", "-q"]) == 0
    assert "trained shared (default)" in capsys.readouterr().out
    assert json.loads((out / "config.json").read_text())["hyperparameters"]["focal"] == 2
    assert cli.main(["eval", "rendezvous-paper", "--policy", str(out), "--episodes", "1", "--set", "duration=900",
                     "--json"]) == 0
    assert "success_rate" in json.loads(capsys.readouterr().out)
    assert cli.main(["run", "rendezvous-paper", "--policy", str(out), "--set", "duration=900", "--in-process", "-q",
                     "--trace", str(tmp_path / "run.mcap")]) == 0
    assert (tmp_path / "run.mcap").exists()


def test_focal_is_an_option_of_the_shared_learner_only(tmp_path, capsys):
    assert cli.main(["train", "rendezvous-paper", "--algo", "maddpg", "--focal", "2", "--out", str(tmp_path / "m"),
                     "-q"]) == 2
    assert "--focal sets the shared learner's trained agents per transition: use --algo shared" in \
        capsys.readouterr().err
