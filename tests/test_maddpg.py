"""MADDPG (agents/maddpg.py) as a specification: centralized critics over every agent's observation and
action, finished agents masked and never revived, no bootstrap through termination and full bootstrap
through truncation, policy ensembles with their own replay, batched = per-agent loop, checkpoints that
act identically after loading, and seeded first updates."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from seaair.agents.maddpg import MADDPG, AgentNets, MADDPGConfig, MADDPGLearner
from seaair.agents.policy import load_policy, policy_info
from seaair.agents.train import train
from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace

torch.set_num_threads(1)

# Mission 2 made quick: the UAV takes off at once, its radio reaches every USV, a USV's data takes 20 s,
# decisions every 20 s. The UAV reads the USVs one after another (decisions 5, 6, 7) and lands at 12.
READ_FAST = {"d_max": 1.0e7, "launch_time": 0.0, "control_period": 20.0, "data_volume": 5.0e6}


def rendezvous(duration: float = 400.0):
    return make(load_scenario("rendezvous-paper", {"duration": duration}), **READ_FAST)


def config(**changes) -> MADDPGConfig:
    base = dict(hidden=(32, 32), batch_size=8, buffer_size=2000, warmup_episodes=1, episodes=4, seed=0,
                eval_every=100, eval_episodes=1, env=dict(READ_FAST))
    return MADDPGConfig(**{**base, **changes})


def run_episode(env, learner, episode: int, seed: int) -> None:
    """The training loop of agents.train, one episode."""
    learner.start_episode(episode)
    obs, infos = env.reset(seed=seed)
    while env.agents:
        actions = learner.act(obs, infos, explore=True)
        next_obs, rewards, terms, truncs, infos = env.step(actions)
        learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
        obs = {a: next_obs[a] for a in env.agents}


def params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b))


def fill(algo: MADDPG, k: int = 0, n: int = 64, seed: int = 0) -> None:
    """Random transitions with some finished agents (alive 0, zero inputs) and some terminations."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        alive = (rng.random(algo.n) < 0.8).astype(np.float32)
        term = ((rng.random(algo.n) < 0.2) & (alive > 0)).astype(np.float32)
        m = alive[:, None]
        algo.buffers[k].add(obs=rng.standard_normal((algo.n, algo.obs_dim)) * m,
                            act=rng.uniform(-1, 1, (algo.n, algo.act_dim)) * m,
                            rew=rng.standard_normal(algo.n) * alive,
                            next_obs=rng.standard_normal((algo.n, algo.obs_dim)) * m, alive=alive, terminated=term)


# ---- the centralized critic ----

def test_joint_input_holds_every_agents_observation_action_and_alive_flag():
    algo = MADDPG([3, 5], 1, config())
    assert algo.obs_dim == 5 and algo.joint_dim == 2 * (5 + 1 + 1)
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(4, 2, 5, generator=g), torch.rand(4, 2, 1, generator=g) * 2 - 1
    alive = torch.ones(4, 2)
    j = algo.joint(obs, act, alive)
    assert j.shape == (2, 4, 14)
    layout = torch.cat([obs[:, 0], act[:, 0], alive[:, :1], obs[:, 1], act[:, 1], alive[:, 1:]], dim=-1)
    assert torch.equal(j[0], layout) and torch.equal(j[1], layout)  # every critic sees the same joint input
    # a finished agent: zero observation and action, alive 0
    alive[:, 1] = 0.0
    j = algo.joint(obs, act, alive)
    assert torch.equal(j[0, :, :7], layout[:, :7])
    assert torch.equal(j[0, :, 7:], torch.zeros(4, 7))


def test_each_critic_depends_on_the_other_agents_observation_and_action():
    algo = MADDPG([3, 5], 1, config())
    nets = algo.nets[0]
    g = torch.Generator().manual_seed(1)
    obs, act, alive = torch.randn(8, 2, 5, generator=g), torch.rand(8, 2, 1, generator=g) * 2 - 1, torch.ones(8, 2)
    with torch.no_grad():
        q = nets.q(algo.joint(obs, act, alive))
        for other, me in ((1, 0), (0, 1)):
            act2 = act.clone()
            act2[:, other] = -act2[:, other]
            obs2 = obs.clone()
            obs2[:, other] += 1.0
            q_act = nets.q(algo.joint(obs, act2, alive))
            q_obs = nets.q(algo.joint(obs2, act, alive))
            assert (q_act[me] - q[me]).abs().min() > 0, "critic ignores another agent's action"
            assert (q_obs[me] - q[me]).abs().min() > 0, "critic ignores another agent's observation"


# ---- targets ----

def test_td_target_by_hand_no_bootstrap_through_termination_full_through_truncation():
    algo = MADDPG([3, 5], 1, config(gamma=0.9))
    g = torch.Generator().manual_seed(2)
    B = 6
    rew, nobs = torch.randn(B, 2, generator=g), torch.randn(B, 2, 5, generator=g)
    alive = torch.ones(B, 2)
    # rows: none terminated (a truncated last step or a middle one), agent 0 terminated, agent 1, both
    term = torch.tensor([[0, 0], [1, 0], [0, 1], [1, 1], [0, 0], [1, 0]], dtype=torch.float32)
    y = algo.td_target(0, rew, nobs, alive, term)
    assert y.shape == (2, B)
    t = algo.targets[0]
    with torch.no_grad():
        for b in range(B):
            for i in range(2):
                if term[b, i]:
                    assert y[i, b] == rew[b, i]  # exactly the reward
                    continue
                nxt_alive = alive[b] * (1 - term[b])  # who is still in the mission in s'
                a_next = [torch.tanh(t.actor(nobs[b, j].reshape(1, 1, 5).expand(2, 1, 5)))[j, 0] for j in range(2)]
                x = torch.cat([torch.cat([nobs[b, j] * nxt_alive[j], a_next[j] * nxt_alive[j], nxt_alive[j:j + 1]])
                               for j in range(2)])
                q = t.critic(x.reshape(1, 1, -1).expand(2, 1, -1))[i, 0, 0]
                torch.testing.assert_close(y[i, b], rew[b, i] + 0.9 * q, rtol=0, atol=1e-6)


def test_update_trains_on_the_td_target_and_only_live_agents_errors():
    algo = MADDPG([3, 5], 1, config(batch_size=32))
    fill(algo, n=100)
    rng_state = copy.deepcopy(algo.buffers[0].rng.bit_generator.state)
    b = {k: torch.as_tensor(v) for k, v in algo.buffers[0].sample(32).items()}
    algo.buffers[0].rng.bit_generator.state = rng_state
    with torch.no_grad():
        y = algo.td_target(0, b["rew"], b["next_obs"], b["alive"], b["terminated"])
        q = algo.nets[0].q(algo.joint(b["obs"], b["act"], b["alive"]))
    mask = b["alive"].T
    assert 0 < mask.sum() < mask.numel()  # the batch holds finished agents
    expected = float(((q - y) ** 2 * mask).sum() / mask.sum())
    out = algo.update(0)
    assert out["critic_loss"] == pytest.approx(expected, rel=1e-5)


# ---- finished agents in the replay ----

def test_finished_agents_are_masked_and_never_revived_in_the_buffer():
    env = rendezvous()
    learner = MADDPGLearner(env, config())
    starts = []
    for ep in range(2):
        starts.append(len(learner.algo.buffers[0]))
        run_episode(env, learner, ep, seed=ep)
    starts.append(len(learner.algo.buffers[0]))
    env.close()
    data = learner.algo.buffers[0].data
    assert learner.updates_done() > 0  # the second episode trained
    for lo, hi in zip(starts, starts[1:]):
        alive, term = data["alive"][lo:hi], data["terminated"][lo:hi]
        assert alive[0].tolist() == [1.0] * 4
        assert (np.diff(alive, axis=0) <= 0).all(), "an agent came back after it finished"
        assert (alive[-1, :3] == 0.0).all() and alive[-1, 3] == 1.0  # the USVs left before the UAV's last step
        assert ((term > 0) <= (alive > 0)).all()
        # an agent terminates on its last live transition and is dead from the next one on
        for i in range(4):
            last = int(np.nonzero(alive[:, i])[0].max())
            assert term[last, i] == 1.0
            assert (term[:last, i] == 0.0).all()
        dead = alive == 0
        for key in ("obs", "act", "next_obs"):
            assert (data[key][lo:hi][dead] == 0).all(), key
        assert (data["rew"][lo:hi][dead] == 0).all()
        assert (data["obs"][lo:hi][~dead].any(axis=-1)).all()


def test_truncated_agents_are_stored_as_not_terminated():
    env = rendezvous(duration=60.0)  # three decisions, nobody read, the UAV still flying
    learner = MADDPGLearner(env, config())
    run_episode(env, learner, 0, seed=0)
    env.close()
    buf = learner.algo.buffers[0]
    assert len(buf) == 3
    np.testing.assert_array_equal(buf.data["alive"][:3], 1.0)
    np.testing.assert_array_equal(buf.data["terminated"][:3], 0.0)


# ---- ensembles ----

def test_ensemble_episodes_use_one_sub_policy_its_own_replay_and_update_only_it():
    env = rendezvous()
    learner = MADDPGLearner(env, config(ensemble=3, warmup_episodes=0, batch_size=4))
    algo = learner.algo
    assert len(algo.nets) == len(algo.buffers) == len(algo.targets) == 3
    picked = []
    for ep in range(6):
        sizes = [len(b) for b in algo.buffers]
        before = [params(m) for m in algo.nets]
        before_t = [params(m) for m in algo.targets]
        learner.start_episode(ep)
        k = learner.k
        picked.append(k)
        assert 0 <= k < 3
        # the episode: as run_episode, without calling start_episode again
        obs, infos = env.reset(seed=ep)
        steps = 0
        while env.agents:
            actions = learner.act(obs, infos, explore=True)
            next_obs, rewards, terms, truncs, infos = env.step(actions)
            learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
            obs = {a: next_obs[a] for a in env.agents}
            steps += 1
        grown = [len(b) - s for b, s in zip(algo.buffers, sizes)]
        assert grown[k] == steps and sum(grown) == steps, grown  # the episode's transitions, all in buffers[k]
        for j in range(3):  # updates from the 4th transition on: sub-policy k learnt, the others did not
            assert same(params(algo.nets[j]), before[j]) == (j != k), (j, k)
            assert same(params(algo.targets[j]), before_t[j]) == (j != k), (j, k)
    env.close()
    assert len(set(picked)) >= 2, picked  # k ~ unif(0, K) per episode


def test_update_k_changes_only_sub_policy_k():
    algo = MADDPG([3, 5], 1, config(ensemble=3))
    for k in range(3):
        fill(algo, k=k, seed=k)
    before = [params(m) for m in algo.nets]
    before_t = [params(m) for m in algo.targets]
    algo.update(1)
    assert same(params(algo.nets[0]), before[0]) and same(params(algo.nets[2]), before[2])
    assert same(params(algo.targets[0]), before_t[0]) and same(params(algo.targets[2]), before_t[2])
    assert not same(params(algo.nets[1]), before[1]) and not same(params(algo.targets[1]), before_t[1])


# ---- batched networks = a loop over agents ----

def copy_batched_into_loop(batched: AgentNets, loop: AgentNets) -> None:
    with torch.no_grad():
        for src, dsts in ((batched.actor, loop.actors), (batched.critic, loop.critics)):
            for i, dst in enumerate(dsts):
                for w_s, w_d in zip(src.weights, dst.weights):
                    w_d.copy_(w_s[i:i + 1])
                for b_s, b_d in zip(src.biases, dst.biases):
                    b_d.copy_(b_s[i:i + 1])


def test_batched_and_per_agent_nets_compute_the_same():
    n, obs_dim, joint = 3, 6, 3 * (6 + 1 + 1)
    torch.manual_seed(0)
    b = AgentNets(n, obs_dim, 1, joint, (16, 16), batched=True)
    loop = AgentNets(n, obs_dim, 1, joint, (16, 16), batched=False)
    copy_batched_into_loop(b, loop)
    x, j = torch.randn(n, 10, obs_dim), torch.randn(n, 10, joint)
    with torch.no_grad():
        torch.testing.assert_close(b.act(x), loop.act(x), rtol=0, atol=1e-6)
        torch.testing.assert_close(b.q(j), loop.q(j), rtol=0, atol=1e-6)
        # the batched module holds n independent networks: agent i's output is its own MLP's
        for i in range(n):
            h = x[i]
            for layer, (w, bias) in enumerate(zip(b.actor.weights, b.actor.biases)):
                h = h @ w[i] + bias[i]
                if layer < len(b.actor.weights) - 1:
                    h = torch.relu(h)
            torch.testing.assert_close(b.act(x)[i], torch.tanh(h), rtol=0, atol=1e-6)


def test_batched_and_per_agent_training_agree():
    batched = MADDPG([3, 5, 4], 1, config(batched=True, batch_size=16))
    loop = MADDPG([3, 5, 4], 1, config(batched=False, batch_size=16))
    copy_batched_into_loop(batched.nets[0], loop.nets[0])
    copy_batched_into_loop(batched.targets[0], loop.targets[0])
    fill(batched, n=80, seed=4)
    fill(loop, n=80, seed=4)
    for _ in range(4):
        sb, sl = batched.update(0), loop.update(0)
        for key in sb:
            assert sb[key] == pytest.approx(sl[key], rel=1e-4, abs=1e-6), key
    check = copy.deepcopy(loop.nets[0])
    copy_batched_into_loop(batched.nets[0], check)
    for p, q in zip(check.parameters(), loop.nets[0].parameters()):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5)
    obs = np.random.default_rng(0).standard_normal((3, 5)).astype(np.float32)
    np.testing.assert_allclose(batched.act(0, obs), loop.act(0, obs), rtol=0, atol=1e-5)


# ---- checkpoints ----

def test_checkpoint_round_trip_acts_identically(tmp_path):
    cfg = config(episodes=2, warmup_episodes=1)
    probe = rendezvous()
    learner = MADDPGLearner(probe, cfg)
    probe.close()
    meta = {"algo": "maddpg", "preset": "test", "scenario": "rendezvous-paper", "hyperparameters": cfg.to_json(),
            **learner.describe()}
    result = train(rendezvous, learner, episodes=2, out=tmp_path, seed=0, eval_every=1, eval_episodes=1,
                   config=meta, progress=False)
    assert result.episodes == 2 and learner.updates_done() > 0
    for name in ("policy.pt", "config.json", "training_state.pt", "training.mcap", "history.json"):
        assert (tmp_path / name).exists(), name
    trace = read_trace(tmp_path / "training.mcap")  # the paper's Figure 18: each evaluation's reward per decision
    rewards = [p for _, p in trace.messages("/train/eval_rewards")]
    evals = [p for _, p in trace.messages("/train/eval")]
    assert [p["episode"] for p in rewards] == [p["episode"] for p in evals] == [0, 1]
    for r, e in zip(rewards, evals):  # one evaluation episode: its rewards sum to its return
        assert len(r["reward"]) > 1 and sum(r["reward"]) == pytest.approx(e["return_mean"])
    env = rendezvous()
    loaded = load_policy(str(tmp_path), env)
    mine = learner.policy()
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.standard_normal((4, learner.algo.obs_dim)).astype(np.float32)
        np.testing.assert_array_equal(loaded.algo.act(0, x), mine.algo.act(0, x))
    obs, infos = env.reset(seed=3)
    loaded.reset(env)
    mine.reset(env)
    for _ in range(3):
        a, b = loaded.act(obs, infos), mine.act(obs, infos)
        assert a.keys() == b.keys() == set(obs)
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])
        obs, _, _, _, infos = env.step(a)
        obs = {x: obs[x] for x in env.agents}
    env.close()


# ---- determinism ----

def updates_for(seed: int, n: int = 6):
    algo = MADDPG([3, 5, 4], 1, config(seed=seed, batch_size=16))
    fill(algo, n=80, seed=11)  # the same transitions whatever the seed
    stats = [algo.update(0) for _ in range(n)]
    return stats, params(algo.nets[0]) + params(algo.targets[0])


def test_first_updates_are_identical_for_a_seed_and_differ_for_another():
    s1, p1 = updates_for(3)
    s2, p2 = updates_for(3)
    assert s1 == s2 and same(p1, p2)
    s3, p3 = updates_for(4)
    assert s3 != s1 and not same(p1, p3)


def test_learner_episodes_are_reproducible_for_a_seed():
    def trained(seed: int):
        env = rendezvous()
        learner = MADDPGLearner(env, config(seed=seed))
        for ep in range(2):
            run_episode(env, learner, ep, seed=ep)
        env.close()
        return learner

    a, b, c = trained(0), trained(0), trained(1)
    assert a.updates_done() == b.updates_done() > 0
    for key, arr in a.algo.buffers[0].data.items():
        np.testing.assert_array_equal(arr, b.algo.buffers[0].data[key], err_msg=key)
    assert same(params(a.algo.nets[0]), params(b.algo.nets[0]))
    assert not np.array_equal(a.algo.buffers[0].data["act"], c.algo.buffers[0].data["act"])


# ---- residual speeds over the schedule planner ----

def test_residual_policy_with_zero_correction_acts_as_the_planner():
    env = rendezvous()
    learner = MADDPGLearner(env, config(base="planner"))
    assert learner.obs_dims == [int(env.observation_space(a).shape[0]) + 1 for a in env.possible_agents]
    policy = learner.policy()
    with torch.no_grad():  # the last layer zero: every network outputs 0, i.e. no correction
        for p in (policy.algo.nets[0].actor.weights[-1], policy.algo.nets[0].actor.biases[-1]):
            p.zero_()
    planner = load_policy("planner", env)
    twin = rendezvous()
    obs, infos = env.reset(seed=2)
    obs2, infos2 = twin.reset(seed=2)
    policy.reset(env)
    planner.reset(twin)
    while env.agents:
        a, b = policy.act(obs, infos), planner.act(obs2, infos2)
        assert a.keys() == b.keys()
        for agent in a:
            np.testing.assert_allclose(a[agent], b[agent], atol=1e-6)
        obs, _, _, _, infos = env.step(a)
        obs2, _, _, _, infos2 = twin.step(b)
        obs, obs2 = {x: obs[x] for x in env.agents}, {x: obs2[x] for x in twin.agents}
    env.close()
    twin.close()


def test_residual_learner_stores_the_correction_and_the_base_action_it_observed():
    env = rendezvous()
    learner = MADDPGLearner(env, config(base="planner", residual_scale=0.5))
    calls = []
    act = learner.residual.controller.act
    learner.residual.controller.act = lambda o, i: calls.append(env.master.time) or act(o, i)
    learner.start_episode(0)
    obs, infos = env.reset(seed=0)
    actions = learner.act(obs, infos, explore=True)
    net, base = learner._net_action.copy(), learner._base.copy()
    for i, a in enumerate(env.possible_agents):  # speed = clip(base + scale * net)
        assert actions[a][-1] == pytest.approx(np.clip(base[i] + 0.5 * net[i, 0], -1, 1), abs=1e-6)
    next_obs, rewards, terms, truncs, infos = env.step(actions)
    learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
    learner.act({a: next_obs[a] for a in env.agents}, infos, explore=True)
    assert calls == [0.0, 20.0]  # the base is asked once per decision: observe() and the next act() share it
    data = learner.algo.buffers[0].data
    np.testing.assert_array_equal(data["act"][0], net)
    for i, a in enumerate(env.possible_agents):
        d = env.observation_space(a).shape[0]
        np.testing.assert_array_equal(data["obs"][0, i, :d], obs[a])
        assert data["obs"][0, i, d] == base[i]
    env.close()


def test_a_learner_built_on_a_probe_env_plans_on_the_env_it_trains_in(tmp_path):
    probe = rendezvous()  # as `seaair train` does: the learner is built on an env that is then closed
    learner = MADDPGLearner(probe, config(base="planner", episodes=1))
    probe.close()
    envs, times = [], []
    act = learner.residual.controller.act

    def make_env():
        envs.append(rendezvous())
        return envs[-1]

    learner.residual.controller.act = lambda o, i: times.append(envs[0].master.time) or act(o, i)
    train(make_env, learner, episodes=1, out=tmp_path / "out", seed=0, eval_every=10, eval_episodes=1, config={},
          progress=False)
    assert len(times) > 3 and times == sorted(set(times))  # the base asked anew at each decision's time
    assert learner.env is envs[0]


# ---- the read shield round the UAV's learned speed ----

# A draw of rendezvous-eddy-random with a 2 km radio range: the UAV slows down to finish reading usv_2.
def short_range():
    return make(load_scenario("rendezvous-eddy-random")), 1000058


def test_the_planners_shield_keeps_a_speed_unless_it_outruns_a_read_or_leaves_a_meeting_point():
    env, seed = short_range()
    hybrid = load_policy("planner", env)  # HybridPolicy(ContourTracker(), SchedulePlanner())
    planner = hybrid.speed
    obs, infos = env.reset(seed=seed)
    assert env.settings.d_max < 2100.0
    hybrid.reset(env)
    seen = {"reading": 0, "no look-ahead": 0, "USV waiting": 0, "USV on its way": 0}
    fast, slow = planner.V_max, planner.V_min
    while env.agents:
        actions = hybrid.act({a: obs[a] for a in env.agents}, infos)
        for u in set(actions) - {env.uav}:  # a USV at its meeting point waits, at the slowest; else any speed
            lo, hi = planner.plan["usv_limits"][u]
            waiting = planner.waiting[u]
            seen["USV waiting" if waiting else "USV on its way"] += 1
            assert planner.shield_usv(u, hi) == (lo if waiting else hi) and planner.shield_usv(u, lo) == lo
        if env.uav in actions:
            if planner.lookahead is None:  # nobody within reach, or nobody left: any speed stands
                seen["no look-ahead"] += 1
                assert planner.shield(fast) == fast and planner.shield(slow) == slow
            elif env.link.active is not None and planner.last_V < fast:
                seen["reading"] += 1
                assert planner.shield(fast) == planner.last_V  # faster than the planner mid-read: the planner's
                assert planner.shield(planner.last_V) == planner.last_V
        obs, _, _, _, infos = env.step({a: actions[a] for a in env.agents})
    assert all(seen.values()), seen
    env.close()


def test_a_shielded_learner_flies_and_stores_the_planners_speed_where_the_shield_fires():
    env, seed = short_range()
    learner = MADDPGLearner(env, config(base="planner", residual_scale=0.5, read_shield=True, env={}))
    with torch.no_grad():  # every network asks for full speed: +0.5 over the planner's action
        learner.algo.nets[0].actor.biases[-1].fill_(10.0)
    learner.start_episode(1)  # past the warm-up: the networks act
    obs, infos = env.reset(seed=seed)
    shielded = {"uav": 0, "usv": 0}
    while env.agents:
        actions = learner.act(obs, infos, explore=False)
        net, base, fired = learner._net_action, learner._base, learner.shield.fired
        for i, a in enumerate(env.possible_agents):
            if a not in actions:
                continue
            if net[i, 0] == 0.0:  # shielded: the planner's speed, no correction
                assert actions[a][-1] == base[i]
                shielded["uav" if a == env.uav else "usv"] += 1
            else:
                assert actions[a][-1] == pytest.approx(min(base[i] + 0.5 * net[i, 0], 1.0), abs=1e-6)
        assert learner.shield.fired == fired == sum(shielded.values())
        next_obs, rewards, terms, truncs, infos = env.step(actions)
        learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
        obs = {a: next_obs[a] for a in env.agents}
    assert shielded["uav"] > 0 and shielded["usv"] > 0, shielded  # the UAV mid-read, USVs waiting for it
    data = learner.algo.buffers[0].data
    stored = data["act"][: learner.steps, :, 0][data["alive"][: learner.steps] > 0]
    assert np.count_nonzero(stored == 0.0) == sum(shielded.values())  # the buffer holds what was flown
    assert learner.policy().shield is not None and learner.config.to_json()["read_shield"] is True
    assert "read_shield" not in config(base="planner").to_json()  # configs from before the shield read the same
    env.close()


def test_the_read_shield_needs_the_planner_as_base():
    env = rendezvous()
    with pytest.raises(ValueError, match="planner"):
        MADDPGLearner(env, config(read_shield=True))
    env.close()


def test_a_policy_name_plus_shield_acts_inside_the_read_shield_and_other_policies_are_refused():
    env, seed = short_range()
    name = "rendezvous-eddy-random-maddpg"  # shipped: trained inside the shield
    assert load_policy(name, env).shield is not None
    plain = "rendezvous-paper-random-maddpg"  # shipped: trained without it, over the planner
    assert load_policy(plain, env).shield is None
    shielded = load_policy(plain + "+shield", env)
    assert shielded.shield is not None and shielded.name.endswith("+shield")
    assert policy_info(plain + "+shield").missions == ("rendezvous",)
    obs, infos = env.reset(seed=seed)
    shielded.reset(env)
    while env.agents:
        obs, _, _, _, infos = env.step(shielded.act(obs, infos))
    assert shielded.shield.fired > 0  # it fires on the 2 km draw
    for other, why in (("isotherm-eddy-ddpg+shield", "a ddpg policy"), ("planner+shield", "a built-in")):
        with pytest.raises(ValueError, match=why):
            policy_info(other)
    env.close()
