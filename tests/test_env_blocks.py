"""A decision's co-simulation steps go through the compiled loop in blocks (MissionEnv.advance): the episode is
the one of taking the steps one at a time, bit for bit (observations, rewards, infos, events, tracks), for both
missions, the shipped policies, scenario variants (launch time, radio range, ideal comms, short messages)
and the Python loop; and a block is many steps long where nothing happens."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from seaair.orchestrator import native_loop
from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario
from seaair.runs import build

pytestmark = pytest.mark.skipif(native_loop.library() is None, reason="the compiled loop is not built (make fmus)")


def one_step_at_a_time(env) -> None:
    env.observers.append(lambda t: None)  # an observer reads the FMUs after every step: blocks of one step


def episode(env, act, decisions: int, seed: int) -> list[bytes]:
    obs, infos = env.reset(seed=seed)
    out = [pickle.dumps((obs, infos))]
    n = 0
    while env.agents and n < decisions:
        step = env.step(act(env, obs, infos))
        obs = {**obs, **step[0]}
        infos = step[4]
        out += [pickle.dumps(step), pickle.dumps(env.pop_events())]
        n += 1
    out.append(pickle.dumps((env.paths, getattr(env, "uav_path", None),
                             [getattr(v, "min_distance", None) for v in env.vehicles.values()])))
    return out


def random_actions(seed: int):
    rng = np.random.default_rng(seed)
    return lambda env, obs, infos: {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32)
                                    for a in env.agents}


def compare(make_env, act_for, decisions: int, seed: int = 3) -> list[bytes]:
    runs = []
    for per_step in (False, True):
        env = make_env()
        if per_step:
            one_step_at_a_time(env)
        runs.append(episode(env, act_for(env), decisions, seed))
        env.close()
    assert runs[0] == runs[1]
    return runs[0]


@pytest.mark.parametrize("scenario,policy", [("rendezvous-paper", "rendezvous-paper-maddpg"),
                                             ("rendezvous-eddy", "rendezvous-eddy-maddpg"),
                                             ("isotherm-eddy", "isotherm-eddy-ddpg")])
def test_a_shipped_policy_sees_the_episode_of_single_steps(scenario, policy):
    sc = load_scenario(scenario)
    policies = {}

    def make_env():
        env, policies["p"] = build(sc, policy)
        return env

    def act_for(env):
        p = policies["p"]
        p.reset(env)
        return lambda env, obs, infos: p.act({a: obs[a] for a in env.agents}, infos)

    out = compare(make_env, act_for, decisions=10_000, seed=sc.seed)
    if scenario.startswith("rendezvous"):
        events = {e[1] for chunk in out[2::2] for e in pickle.loads(chunk)}
        assert {"launched", "link_start", "data_read", "landed"} <= events  # the blocks met every event


@pytest.mark.parametrize("settings", [{"launch_time": 1234.0, "d_max": 8000.0}, {"comms": "ideal"},
                                      {"beidou_period": 97.0, "launch_time": 0.0},
                                      {"control_period": 60.0, "d_max": 1500.0},
                                      {"beidou_loss": 0.4, "beidou_delay": 75.0, "beidou_period": 150.0}])
def test_scenario_variants_with_random_actions(settings):
    compare(lambda: make("rendezvous-eddy", **settings), lambda env: random_actions(5), decisions=60)


@pytest.mark.parametrize("policy,params,settings,event", [
    ("planner", {}, {"launch_time": 7200.0}, "launch_held"),  # the planner holds the take-off
    ("contour", {"uav_0.E_bat": 200.0}, {"launch_time": 600.0, "launch_hold_max": 0.0}, "reserve_return"),
])
def test_a_held_take_off_and_the_battery_reserve_see_the_episode_of_single_steps(policy, params, settings, event):
    sc = load_scenario("rendezvous-paper", params)
    policies = {}

    def make_env():
        env, policies["p"] = build(sc, policy, **settings)
        return env

    def act_for(env):
        p = policies["p"]
        p.reset(env)
        return lambda env, obs, infos: p.act({a: obs[a] for a in env.agents}, infos)

    out = compare(make_env, act_for, decisions=10_000, seed=2)
    events = {e[1] for chunk in out[2::2] for e in pickle.loads(chunk)}
    assert {event, "landed"} <= events


def test_isotherm_paper_and_the_python_loop(monkeypatch):
    compare(lambda: make("isotherm-paper"), lambda env: random_actions(1), decisions=150)
    monkeypatch.setenv("SEAAIR_NATIVE_LOOP", "0")
    compare(lambda: make("rendezvous-paper", launch_time=600.0), lambda env: random_actions(2), decisions=8)


def test_quiet_steps_are_one_block():
    env = make("rendezvous-eddy")
    env.reset(seed=1)
    calls = []
    env.step({a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents})
    sampler = env._sampler
    run = sampler.run
    sampler.run = lambda n, stops=(): calls.append(n) or run(n, stops)
    env.step({a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents})
    # before launch, far from every event: the decision's 120 steps are one call of the compiled loop, short of
    # the next BeiDou report at most
    assert sum(calls) == env.steps_per_decision and len(calls) <= 3, calls
    env.close()


def test_a_decisions_sample_statistics_are_numpys_bits():
    from seaair.orchestrator.envs.sensing import _mean_std

    rng = np.random.default_rng(3)
    for n in (1, 2, 8, 9, 60, 129, 300, 1000):
        for _ in range(20):
            x = rng.normal(12.0, 10 ** rng.uniform(-3, 1), n)
            assert _mean_std(x.tolist(), 0.0) == (float(x.mean()), float(x.std()), n)
    assert _mean_std([], 4.5) == (4.5, 0.0, 1)


def test_the_closest_approach_of_a_block_is_the_least_hypot_of_its_rows():
    import math

    from seaair.orchestrator.envs.rendezvous import _closest

    rng = np.random.default_rng(4)
    for k in range(300):
        dx, dy = rng.normal(0, 10 ** rng.uniform(-2, 5), (2, 50, 3))
        if k % 3 == 0:
            dx[:] = dx[0]  # ties
        if k % 5 == 0:
            dy[rng.integers(50), 1] = np.nan  # a broken FMU: min's order over the rows decides
        current = [math.inf, 100.0, 1e-3]
        want = [min(c, *map(math.hypot, dx[:, j].tolist(), dy[:, j].tolist())) for j, c in enumerate(current)]
        assert pickle.dumps(_closest(current, dx, dy)) == pickle.dumps(want)


def test_beidou_reports_looked_up_per_episode_are_the_ones_computed_per_block():
    from seaair.orchestrator.envs.comms import BeidouSchedule

    schedule = BeidouSchedule(4, 600.0)
    start, h, ticks = 0.0, 1.0, 7200
    for tick in (0, 1, 149, 150, 151, 3000, 7000):
        n = min(300, ticks - tick)
        times = start + np.arange(tick + 1, tick + n + 1, dtype=np.int64) * h
        expected = schedule.due_between(start + tick * h, times)
        assert np.array_equal(schedule.due_after_tick(start, h, ticks, tick, n), expected)
