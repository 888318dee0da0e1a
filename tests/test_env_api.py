"""orchestrator.envs against the PettingZoo and Gymnasium APIs, for every observation / reward / comms
variant; rendering, the global state, and determinism (same seed -> same episode bit for bit, another
seed -> other noise, a reused env -> the same episode as a fresh one)."""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

from seaair.orchestrator.envs import make, make_gym
from seaair.orchestrator.scenario import load_scenario

ISO_VARIANTS = list(itertools.product(["paper", "onboard"], ["paper", "shaped"], [False, True]))
RDV_VARIANTS = list(itertools.product(["full", "paper"], ["shaped", "paper", "paper-local"], ["ideal", "beidou"]))


def iso_env(duration: float = 30.0, render_mode: str | None = None, **mission):
    """isotherm-paper cut to `duration` seconds (one decision a second)."""
    return make(load_scenario("isotherm-paper", {"duration": duration}), render_mode=render_mode, **mission)


def rdv_env(duration: float = 3600.0, render_mode: str | None = None, **mission):
    """rendezvous-paper with 120 s decisions, the UAV launched at once and a radio range that reaches the
    nearer USVs, so that agents leave mid-episode."""
    mission = {"control_period": 120.0, "launch_time": 0.0, "d_max": 20000.0, **mission}
    return make(load_scenario("rendezvous-paper", {"duration": duration}), render_mode=render_mode, **mission)


def iso_kwargs(observation, reward, back):
    return {"observation": observation, "reward": reward, "back": back, "back_patience": 2}


def same(a, b) -> bool:
    """Structural equality, bit for bit for floats and arrays, with NaN equal to NaN."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if hasattr(a, "__dataclass_fields__"):
        return same(vars(a), vars(b))
    return a == b


def run_episode(env, seed: int, action_seed: int = 0, max_steps: int = 10_000):
    """A whole episode with seeded random actions; every step's (obs, rewards, terms, truncs, infos)."""
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    steps = [(obs, infos)]
    for _ in range(max_steps):
        if not env.agents:
            break
        actions = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        steps.append(env.step(actions))
    return steps


# ---- PettingZoo -------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")  # PettingZoo reports API slips (a live agent without a reward ...) as warnings
@pytest.mark.parametrize("observation,reward,back", ISO_VARIANTS)
def test_isotherm_parallel_api(observation, reward, back):
    env = iso_env(**iso_kwargs(observation, reward, back))
    parallel_api_test(env, num_cycles=40)  # 30 decisions: the episodes run to their end
    env.close()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("observation,reward,back", ISO_VARIANTS)
def test_isotherm_parallel_seed(observation, reward, back):
    # PettingZoo's seed test compares infos with ==, so it stops before the last decision, whose metrics
    # may hold NaN (no cross-track error before acquisition); test_same_seed_same_episode covers the end.
    parallel_seed_test(lambda: iso_env(**iso_kwargs(observation, reward, back)), num_cycles=25)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("observation,reward,comms", RDV_VARIANTS)
def test_rendezvous_parallel_api(observation, reward, comms):
    env = rdv_env(observation=observation, reward=reward, comms=comms)
    parallel_api_test(env, num_cycles=40)  # 30 decisions
    env.close()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("observation,reward,comms", RDV_VARIANTS)
def test_rendezvous_parallel_seed(observation, reward, comms):
    # The whole hour, to its last decision, whose episode metrics say which USVs were never read (None,
    # not NaN: NaN is not equal to itself, and PettingZoo compares infos with ==)
    parallel_seed_test(lambda: rdv_env(observation=observation, reward=reward, comms=comms, d_max=5000.0),
                       num_cycles=100)


@pytest.mark.parametrize("variant", ISO_VARIANTS + RDV_VARIANTS, ids=lambda v: "-".join(map(str, v)))
def test_episode_stays_inside_the_spaces(variant):
    """What parallel_api_test does not check: observations in their spaces, float rewards, boolean flags,
    one entry per live agent in every dict, a dead agent never back."""
    if variant in ISO_VARIANTS:
        env = iso_env(**iso_kwargs(*variant))
    else:
        env = rdv_env(observation=variant[0], reward=variant[1], comms=variant[2])
    obs, infos = env.reset(seed=3)
    assert set(obs) == set(infos) == set(env.agents) == set(env.possible_agents)
    rng = np.random.default_rng(0)
    gone: set[str] = set()
    steps = 0
    while env.agents:
        live = list(env.agents)
        for a in live:
            assert env.observation_space(a).contains(obs[a]), (a, obs[a])
        obs, rew, term, trunc, infos = env.step(
            {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in live})
        steps += 1
        for d in (obs, rew, term, trunc, infos):
            assert set(d) == set(live)
        for a in live:
            assert type(rew[a]) is float and math.isfinite(rew[a])
            assert type(term[a]) is bool and type(trunc[a]) is bool
            assert not (term[a] and trunc[a])
            assert env.observation_space(a).contains(obs[a]), (a, obs[a])
        gone |= {a for a in live if term[a] or trunc[a]}
        assert set(env.agents) == set(live) - gone
    assert gone == set(env.possible_agents)
    assert steps == 30
    env.close()


# ---- Gymnasium --------------------------------------------------------------------------------------


@pytest.mark.parametrize("observation", ["paper", "onboard"])
@pytest.mark.parametrize("reward", ["paper", "shaped"])
def test_gymnasium_check_env(observation, reward):
    env = make_gym(load_scenario("isotherm-paper", {"duration": 30.0}), render_mode="rgb_array",
                   observation=observation, reward=reward)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # check_env can only try other render modes through a registered spec; ours has one mode, checked here
        warnings.filterwarnings("ignore", message=".*not having a spec.*")
        check_env(env)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env.close()
    env.close()  # closing twice is allowed


def test_gymnasium_runs_a_whole_episode():
    env = make_gym(load_scenario("isotherm-paper", {"duration": 20.0}), observation="paper")
    obs, info = env.reset(seed=0)
    n, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        n += 1
        assert env.observation_space.contains(obs) and isinstance(reward, float)
    assert (n, terminated, truncated) == (20, False, True)
    assert "metrics" in info
    env.close()


@pytest.mark.parametrize("name", ["isotherm-eddy", "rendezvous-paper"])
def test_make_gym_refuses_scenarios_without_exactly_one_usv(name):
    with pytest.raises(ValueError, match="exactly one USV"):
        make_gym(name)


# ---- rendering and state ----------------------------------------------------------------------------


@pytest.mark.parametrize("factory", [iso_env, rdv_env], ids=["isotherm", "rendezvous"])
def test_render_rgb_array(factory):
    env = factory(duration=600.0, render_mode="rgb_array")
    assert env.render() is None  # nothing to draw before the first reset
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(3):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    frames.append(env.render())
    for f in frames:
        assert isinstance(f, np.ndarray) and f.dtype == np.uint8
        assert f.ndim == 3 and f.shape[2] == 3 and f.shape[0] > 100 and f.shape[1] > 100
        assert f.std() > 0  # not a blank canvas
    env.close()


@pytest.mark.parametrize("factory", [iso_env, rdv_env], ids=["isotherm", "rendezvous"])
def test_render_mode_none_and_invalid(factory):
    env = factory()
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        factory(render_mode="human")


@pytest.mark.parametrize("factory,dim", [(iso_env, 4), (rdv_env, 16)], ids=["isotherm", "rendezvous"])
def test_state_has_a_fixed_shape(factory, dim):
    env = factory()
    env.reset(seed=0)
    shapes = {env.state().shape}
    rng = np.random.default_rng(0)
    while env.agents:
        env.step({a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents})
        s = env.state()
        shapes.add(s.shape)
        assert s.dtype == np.float32 and np.all(np.isfinite(s))
    env.reset(seed=1)
    shapes.add(env.state().shape)
    assert shapes == {(dim,)}
    env.close()


# ---- determinism ------------------------------------------------------------------------------------


@pytest.mark.parametrize("factory,kwargs", [
    (iso_env, {"observation": "onboard"}),
    (iso_env, {"observation": "paper", "reward": "paper", "back": True, "back_patience": 2}),
    (rdv_env, {"comms": "beidou"}),
    (rdv_env, {"comms": "ideal", "reward": "paper"}),
], ids=["iso-onboard", "iso-paper-back", "rdv-beidou", "rdv-ideal-paper"])
def test_same_seed_same_episode(factory, kwargs):
    a = run_episode(factory(**kwargs), seed=7)
    b = run_episode(factory(**kwargs), seed=7)
    assert len(a) == len(b) > 2
    for i, (sa, sb) in enumerate(zip(a, b)):
        assert same(sa, sb), f"step {i} differs"


def test_other_seed_other_noise():
    def sensed(env, seed):
        steps = run_episode(env, seed=seed, max_steps=5)
        return [s[0]["usv_0"] for s in steps], [s[-1]["usv_0"]["sensor"]["T_mean"] for s in steps]

    obs1, T1 = sensed(iso_env(observation="onboard"), 1)
    obs2, T2 = sensed(iso_env(observation="onboard"), 2)
    assert T1 != T2
    assert not np.array_equal(np.stack(obs1), np.stack(obs2))
    # mission 2: the USVs' thermometers (heading_obs, for the mission-1 controller) see other noise too
    r1 = run_episode(rdv_env(), seed=1, max_steps=3)
    r2 = run_episode(rdv_env(), seed=2, max_steps=3)
    assert r1[-1][-1]["usv_0"]["sensor"]["T_mean"] != r2[-1][-1]["usv_0"]["sensor"]["T_mean"]
    # and noise-free, the seed changes nothing
    quiet = {"eddy.noise_std": 0.0, "duration": 10.0}
    q1 = run_episode(make(load_scenario("isotherm-paper", quiet)), seed=1)
    q2 = run_episode(make(load_scenario("isotherm-paper", quiet)), seed=2)
    assert same(q1, q2)


def test_unseeded_resets_follow_the_scenario_seed():
    """reset() without a seed: the scenario's seed first, then a stream drawn from it - the same in any env."""
    e1, e2 = iso_env(observation="onboard"), iso_env(observation="onboard")
    seeds = []
    for _ in range(3):
        o1, _ = e1.reset()
        o2, _ = e2.reset()
        assert e1.episode_seed == e2.episode_seed
        assert np.array_equal(o1["usv_0"], o2["usv_0"])
        seeds.append(e1.episode_seed)
    assert seeds[0] == e1.scenario.seed and len(set(seeds)) == 3


@pytest.mark.parametrize("factory,kwargs", [
    (iso_env, {"observation": "paper", "reward": "paper", "back": True, "back_patience": 2}),
    (iso_env, {"reward": "shaped", "start_jitter_m": 20.0}),
    (rdv_env, {"reward": "shaped"}),
    (rdv_env, {"reward": "paper-local", "comms": "beidou"}),
], ids=["iso-paper-back", "iso-jitter", "rdv-shaped", "rdv-local-beidou"])
def test_a_reused_env_replays_a_fresh_one(factory, kwargs):
    """Nothing leaks from one episode into the next: after a whole episode, reset(seed) gives exactly what
    a fresh env gives."""
    fresh = run_episode(factory(**kwargs), seed=5, action_seed=1)
    env = factory(**kwargs)
    run_episode(env, seed=9, action_seed=2)
    again = run_episode(env, seed=5, action_seed=1)
    assert len(fresh) == len(again)
    for i, (sa, sb) in enumerate(zip(fresh, again)):
        assert same(sa, sb), f"step {i} differs"
