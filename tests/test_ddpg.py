"""DDPG (agents/ddpg.py) as a specification: it learns a task with a known optimum, its TD target bootstraps
through truncation and never through termination, the learner stores truncated transitions as not
terminated, and a seed fixes the first updates exactly."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

from seaair.agents.ddpg import DDPG, PRESETS, DDPGConfig, DDPGLearner, preset

torch.set_num_threads(1)

SLOPE = 0.5  # the optimum of the one-step task: a*(x) = 0.5 x


class OneStepEnv:
    """A minimal PettingZoo-like parallel env: each agent sees x ~ U(-1, 1), acts a in [-1, 1], gets
    -(a - 0.5 x)^2 and the episode terminates. Its optimum is known: a*(x) = 0.5 x."""

    def __init__(self, agents: tuple[str, ...] = ("usv_0", "usv_1"), seed: int = 0):
        self.possible_agents = list(agents)
        self.agents: list[str] = []
        self.rng = np.random.default_rng(seed)

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.x = {a: self.rng.uniform(-1.0, 1.0, 1).astype(np.float32) for a in self.agents}
        return dict(self.x), {a: {} for a in self.agents}

    def step(self, actions):
        rewards = {a: -float((np.asarray(actions[a]).reshape(-1)[0] - SLOPE * self.x[a][0]) ** 2) for a in self.agents}
        obs = {a: self.rng.uniform(-1.0, 1.0, 1).astype(np.float32) for a in self.agents}
        terms = dict.fromkeys(self.agents, True)
        truncs = dict.fromkeys(self.agents, False)
        infos = {a: {} for a in self.agents}
        self.agents = []
        return obs, rewards, terms, truncs, infos

    def close(self) -> None:
        pass


def small_config(**changes) -> DDPGConfig:
    base = dict(hidden=(64, 64), batch_size=64, buffer_size=10_000, actor_lr=1e-3, critic_lr=3e-3, gamma=0.9,
                tau=0.05, warmup_steps=0, normalize_obs=False, seed=0)
    return DDPGConfig(**{**base, **changes})


def actor_error(actor_fn) -> tuple[float, float, float]:
    """Largest and RMS distance of the actor from a*(x) = 0.5 x on a grid, and the slope of a fitted line."""
    xs = np.linspace(-1.0, 1.0, 41, dtype=np.float32).reshape(-1, 1)
    acts = np.asarray(actor_fn(xs), dtype=float).reshape(-1)
    err = acts - SLOPE * xs.reshape(-1)
    return float(np.max(np.abs(err))), float(np.sqrt(np.mean(err**2))), float(np.polyfit(xs.reshape(-1), acts, 1)[0])


def assert_near_optimum(actor_fn) -> None:
    worst, rms, slope = actor_error(actor_fn)
    assert worst < 0.15 and rms < 0.08, (worst, rms)
    assert abs(slope - SLOPE) < 0.1, slope


def fill_one_step(algo: DDPG, n: int, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
        a = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
        algo.remember(x, a, -float((a[0] - SLOPE * x[0]) ** 2), rng.uniform(-1, 1, 1).astype(np.float32), True)


# ---- learning ----

@pytest.mark.parametrize("td3", [False, True])
def test_ddpg_learns_the_optimum_of_a_one_step_task(td3):
    algo = DDPG(1, 1, small_config(td3=td3))
    assert actor_error(algo.act)[1] > 0.2  # an untrained actor is not already there
    fill_one_step(algo, 2000)
    for _ in range(400):
        algo.update()
    assert_near_optimum(algo.act)


STEPS = 500


def test_learner_shares_one_policy_and_learns_through_act_and_observe():
    """DDPGLearner on a PettingZoo-like env: explore, store every agent's transition in one buffer, update."""
    env = OneStepEnv(seed=3)
    learner = DDPGLearner(env, small_config(warmup_steps=100, normalize_obs=True, noise_sigma=0.3,
                                            noise_final_sigma=0.3, episodes=1))
    learner.start_episode(0)
    for _ in range(STEPS):
        obs, infos = env.reset()
        actions = learner.act(obs, infos, explore=True)
        assert set(actions) == set(obs) and all(a.shape == (1,) and a.dtype == np.float32 for a in actions.values())
        assert all(-1.0 <= a[0] <= 1.0 for a in actions.values())
        next_obs, rewards, terms, truncs, infos = env.step(actions)
        learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
    assert len(learner.algo.buffer) == 2 * STEPS  # both agents' transitions, one shared buffer
    assert learner.updates_done() == STEPS - 31  # an update per step once a batch is there (step 32 on)
    policy = learner.policy()
    assert_near_optimum(lambda xs: np.stack([policy.act({"usv_0": x}, {})["usv_0"] for x in xs]))


# ---- TD targets: no bootstrap through termination, full bootstrap through truncation ----

def random_batch(obs_dim: int, b: int = 16, seed: int = 5):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, generator=g), torch.randn(b, obs_dim, generator=g))


@pytest.mark.parametrize("td3", [False, True])
def test_td_target_is_the_reward_when_terminated(td3):
    algo = DDPG(3, 2, small_config(td3=td3, target_noise=0.2))
    rew, next_obs = random_batch(3)
    y = algo.td_target(rew, next_obs, torch.ones(16))
    assert torch.equal(y, rew)  # exactly r: nothing of Q' leaks in


def test_td_target_bootstraps_fully_when_not_terminated():
    algo = DDPG(3, 2, small_config(td3=False, gamma=0.93))
    rew, next_obs = random_batch(3)
    with torch.no_grad():
        by_hand = rew + 0.93 * algo.critic_targets[0](next_obs, algo.actor_target(next_obs))
    torch.testing.assert_close(algo.td_target(rew, next_obs, torch.zeros(16)), by_hand, rtol=0, atol=1e-6)
    # mixed batch: per row, r where terminated, r + gamma Q' where not (a truncated episode's last step)
    term = (torch.arange(16) % 2).float()
    torch.testing.assert_close(algo.td_target(rew, next_obs, term), torch.where(term > 0, rew, by_hand),
                               rtol=0, atol=1e-6)


def test_td3_target_is_the_smaller_of_the_twin_targets():
    algo = DDPG(3, 2, small_config(td3=True, target_noise=0.0, gamma=0.9))
    rew, next_obs = random_batch(3)
    with torch.no_grad():
        a = algo.actor_target(next_obs)
        q = torch.minimum(algo.critic_targets[0](next_obs, a), algo.critic_targets[1](next_obs, a))
    torch.testing.assert_close(algo.td_target(rew, next_obs, torch.zeros(16)), rew + 0.9 * q, rtol=0, atol=1e-6)


def test_td3_target_smooths_with_clipped_noise():
    """TD3's target policy smoothing: a' = clip(mu'(s') + clip(N(0, sigma), -c, c), -1, 1), by hand."""
    algo = DDPG(3, 2, small_config(td3=True, target_noise=10.0, target_noise_clip=0.5, gamma=0.8))
    rew, next_obs = random_batch(3, b=64)
    algo.gen.manual_seed(11)  # the smoothing noise comes from the algorithm's own generator
    y = algo.td_target(rew, next_obs, torch.zeros(64))
    with torch.no_grad():
        a = algo.actor_target(next_obs)
        noise = (torch.randn(a.shape, generator=torch.Generator().manual_seed(11)) * 10.0).clamp(-0.5, 0.5)
        a_smooth = (a + noise).clamp(-1.0, 1.0)
        q = torch.minimum(algo.critic_targets[0](next_obs, a_smooth), algo.critic_targets[1](next_obs, a_smooth))
    assert (noise.abs() == 0.5).float().mean() > 0.9  # sigma 10 clipped to +-0.5 nearly always
    torch.testing.assert_close(y, rew + 0.8 * q, rtol=0, atol=1e-6)


def test_learner_stores_truncation_as_not_terminated_and_termination_as_terminated():
    env = OneStepEnv()
    learner = DDPGLearner(env, small_config(batch_size=10_000))  # no updates: only the buffer matters
    o = {a: np.full(1, 0.25, np.float32) for a in env.possible_agents}
    acts = {a: np.zeros(1, np.float32) for a in env.possible_agents}
    rews = dict.fromkeys(env.possible_agents, -1.0)
    learner.observe(o, acts, rews, o, dict.fromkeys(env.possible_agents, False),
                    dict.fromkeys(env.possible_agents, True), {})
    learner.observe(o, acts, rews, o, dict.fromkeys(env.possible_agents, True),
                    dict.fromkeys(env.possible_agents, False), {})
    learner.observe(o, acts, rews, o, {"usv_0": False, "usv_1": True}, {"usv_0": True, "usv_1": False}, {})
    buf = learner.algo.buffer
    assert len(buf) == 6
    np.testing.assert_array_equal(buf.data["terminated"][:6], [0, 0, 1, 1, 0, 1])
    np.testing.assert_array_equal(buf.data["rew"][:6], -1.0)


# ---- determinism ----

def run_updates(seed: int, n: int = 12):
    algo = DDPG(3, 2, small_config(seed=seed, td3=True, batch_size=32, normalize_obs=True))
    rng = np.random.default_rng(42)  # the same transitions whatever the seed
    for _ in range(200):
        o = rng.standard_normal(3).astype(np.float32)
        algo.remember(o, rng.uniform(-1, 1, 2).astype(np.float32), float(rng.standard_normal()),
                      rng.standard_normal(3).astype(np.float32), bool(rng.random() < 0.1))
    losses = [algo.update() for _ in range(n)]
    params = [p.detach().clone() for m in (algo.actor, *algo.critics, algo.actor_target, *algo.critic_targets)
              for p in m.parameters()]
    return losses, params


def test_first_updates_are_identical_for_a_seed_and_differ_for_another():
    losses_a, params_a = run_updates(7)
    losses_b, params_b = run_updates(7)
    assert losses_a == losses_b
    assert all(torch.equal(p, q) for p, q in zip(params_a, params_b))
    losses_c, params_c = run_updates(8)
    assert losses_c != losses_a
    assert not all(torch.equal(p, q) for p, q in zip(params_a, params_c))


def test_training_state_round_trip_continues_identically():
    def make():
        algo = DDPG(3, 2, small_config(seed=3, batch_size=16))
        rng = np.random.default_rng(0)
        for _ in range(64):
            algo.remember(rng.standard_normal(3), rng.uniform(-1, 1, 2), float(rng.standard_normal()),
                          rng.standard_normal(3), False)
        return algo

    a = make()
    for _ in range(5):
        a.update()
    state = copy.deepcopy(a.training_state())
    expected = [a.update() for _ in range(5)]
    b = DDPG(3, 2, small_config(seed=99, batch_size=16))  # different init, overwritten by the state
    b.load_training_state(state)
    assert [b.update() for _ in range(5)] == expected
    assert all(torch.equal(p, q) for p, q in zip(a.actor.parameters(), b.actor.parameters()))


# ---- configuration ----

def test_presets_are_copies_and_unknown_names_are_refused():
    cfg = preset("paper", seed=5)
    assert cfg.seed == 5 and not cfg.td3 and cfg.noise == "ou"
    cfg.env["w1"] = 123.0
    assert PRESETS["paper"].env.get("w1") != 123.0
    with pytest.raises(ValueError, match="unknown preset 'nope'.*paper"):
        preset("nope")


def test_config_json_round_trip():
    cfg = preset("default", hidden=(16, 8), seed=3)
    d = cfg.to_json()
    assert d["hidden"] == [16, 8]
    assert DDPGConfig.from_json({**d, "not_a_field": 1}) == cfg


def test_creating_a_learner_leaves_the_global_torch_rng_alone():
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    DDPG(3, 1, small_config(seed=123))
    assert torch.equal(torch.rand(3), expected)


# ---- residual headings over the contour tracker ----

def isotherm_env(config: DDPGConfig, duration: float = 1200.0):
    from seaair.orchestrator.envs import make
    from seaair.orchestrator.scenario import load_scenario

    return make(load_scenario("isotherm-eddy", {"duration": duration}), **config.env)


def test_a_fresh_residual_policy_acts_as_the_contour_tracker():
    from seaair.agents.baselines.contour import ContourTracker

    cfg = preset("residual")
    env, twin = isotherm_env(cfg), isotherm_env(cfg)
    learner = DDPGLearner(env, cfg)
    assert learner.obs_dim == env.observation_space("usv_0").shape[0] + 1  # the tracker's action observed
    policy, tracker = learner.policy(), ContourTracker()
    obs, infos = env.reset(seed=4)
    obs2, infos2 = twin.reset(seed=4)
    policy.reset(env)
    tracker.reset(twin)
    moved = 0.0
    while env.agents:  # the actor starts with a zero last layer: no correction, the tracker's headings exactly
        a, b = policy.act(obs, infos), tracker.act(obs2, infos2)
        assert a.keys() == b.keys()
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])
            moved = max(moved, abs(float(b[agent][0])))
        obs, _, _, _, infos = env.step(a)
        obs2, _, _, _, infos2 = twin.step(b)
    assert moved > 0.0  # the tracker did steer
    env.close()
    twin.close()


def test_the_residual_learner_stores_its_correction_beside_the_trackers_action():
    cfg = preset("residual", warmup_steps=0, residual_scale=0.5)
    env = isotherm_env(cfg)
    learner = DDPGLearner(env, cfg)
    calls = []
    act = learner.residual.controller.act
    learner.residual.controller.act = lambda o, i: calls.append(env.master.time) or act(o, i)
    learner.start_episode(0)
    next_obs, infos = env.reset(seed=1)
    for _ in range(4):  # past the tracker's warm-up, so its actions are not all zero
        obs = next_obs
        actions = learner.act(obs, infos, explore=True)
        next_obs, rewards, terms, truncs, infos = env.step(actions)
        learner.observe(obs, actions, rewards, next_obs, terms, truncs, infos)
    assert calls == [0.0, 60.0, 120.0, 180.0, 240.0]  # once a decision: observe() and the next act() share it
    data, d, n = learner.algo.buffer.data, env.observation_space("usv_0").shape[0], len(env.possible_agents)
    last = slice(3 * n, 4 * n)  # the fourth decision's transitions, one per USV
    base, net = data["obs"][last, d], data["act"][last, 0]
    assert np.any(base != 0.0)
    for k, agent in enumerate(env.possible_agents):  # heading action = clip(tracker + scale * net)
        assert actions[agent][0] == pytest.approx(np.clip(base[k] + 0.5 * net[k], -1, 1), abs=1e-6)
        np.testing.assert_array_equal(data["obs"][3 * n + k, :d], obs[agent])
    env.close()


@pytest.mark.parametrize("name", ["residual-gated", "residual-approach"])
@pytest.mark.parametrize("x0,near", [(2600.0, False), (600.0, True)])  # 2 km off the isotherm; on it
def test_a_gated_residual_corrects_on_its_side_of_the_isotherm_and_leaves_the_other_to_the_tracker(x0, near, name):
    # residual-gated corrects near the isotherm and leaves the approach from afar to the tracker; residual-approach
    # the other way round
    from seaair.orchestrator.envs import make
    from seaair.orchestrator.scenario import load_scenario

    cfg = preset(name, warmup_steps=0, residual_scale=0.5)
    acts_near = name == "residual-gated"
    env = make(load_scenario("isotherm-paper", {"eddy.noise_std": 0.0, "usv_0.x0": x0, "usv_0.y0": 200.0,
                                                "usv_0.psi0": math.pi / 2}), **cfg.env)
    learner = DDPGLearner(env, cfg)
    with torch.no_grad():  # a trained actor's corrections are not zero
        torch.nn.init.normal_(learner.algo.actor.net[-1].weight, std=1.0)
    learner.start_episode(0)
    obs, infos = env.reset(seed=1)
    tracker = learner.residual.controller
    weights = []
    for _ in range(8):
        actions = learner.act(obs, infos, explore=False)
        base, w = learner.residual.base_actions(obs, infos), learner.residual.weights
        net = learner._seen["usv_0"][1][0]
        e = abs(tracker.errors["usv_0"])
        w_near = np.clip(2.0 - e / cfg.residual_gate, 0.0, 1.0)
        assert w[0] == pytest.approx(w_near if acts_near else 1.0 - w_near)
        assert actions["usv_0"][0] == pytest.approx(np.clip(base[0] + 0.5 * w[0] * net, -1, 1), abs=1e-6)
        weights.append(float(w[0]))
        obs, _, _, _, infos = env.step(actions)
    # where the correction acts it acts in full; elsewhere the tracker alone steers (weight 0)
    assert all(x == (1.0 if near == acts_near else 0.0) for x in weights)
    env.close()


def test_a_gate_is_a_positive_error_of_the_tracker_on_one_side_of_the_isotherm():
    from seaair.agents.residual import ResidualActions

    with pytest.raises(ValueError, match="positive normalized error of the contour tracker, not 1.0 over 'planner'"):
        ResidualActions("planner", 0.1, ["uav_0"], gate=1.0)
    with pytest.raises(ValueError, match="positive normalized error of the contour tracker, not -1.0"):
        ResidualActions("contour", 0.1, ["usv_0"], gate=-1.0)
    with pytest.raises(ValueError, match="on the side 'near' or 'far', not 'middle'"):
        ResidualActions("contour", 0.1, ["usv_0"], gate=1.0, side="middle")


@pytest.mark.parametrize(("name", "gate", "side"), [("residual", None, "near"), ("residual-approach", 1.0, "far")])
def test_a_residual_checkpoint_loads_with_its_tracker_and_gate(tmp_path, name, gate, side):
    from seaair import cli
    from seaair.orchestrator.scenario import load_scenario
    from seaair.runs import build

    out = tmp_path / "res"
    assert cli.main(["train", "isotherm-eddy", "--algo", "ddpg", "--preset", name, "--episodes", "1",
                     "--set", "duration=600", "--out", str(out), "-q"]) == 0
    env, policy = build(load_scenario("isotherm-eddy", {"duration": 600.0}), str(out))
    assert (policy.base, policy.residual_scale, policy.residual_gate) == ("contour", 0.1, gate)
    with pytest.raises(RuntimeError, match="call reset"):
        type(policy)(policy.actor, policy.norm, "p", {}, "contour").act({}, {})
    obs, infos = env.reset(seed=0)
    policy.reset(env)
    assert (policy.residual.gate, policy.residual.side) == (gate, side)
    actions = policy.act(obs, infos)
    assert set(actions) == set(obs) and all(-1.0 <= float(a[0]) <= 1.0 for a in actions.values())
    env.close()
