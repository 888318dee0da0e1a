"""The fleet planner (agents/baselines/fleet_planner.py), the number to beat in the fleet mission: it reads every
USV of fleet-24 on a seed, and the three of the single-UAV system; its plan is BeiDou messages that fit; it plans
from the reports that reached the coordinator; `seaair eval` runs it on fleet scenarios."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from seaair.agents.baselines.fleet_planner import FleetNominal, FleetPlanner, decode_plan, encode_plan
from seaair.agents.evaluate import run_episode
from seaair.agents.policy import load_policy, policy_info
from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario
from seaair.runs import PolicyMismatch, build


def test_the_planner_reads_every_usv_of_fleet_24():
    env = make("fleet-24")
    planner = FleetPlanner()
    m = run_episode(env, planner, seed=10001)
    assert m["usvs"] == 24 and m["usvs_read"] == 24 and m["fraction_read"] == 1.0
    assert m["success"] and m["uavs_battery_empty"] == 0 and m["uav_near_misses"] == 0
    assert m["time_to_read_all_s"] is not None and m["usvs_read_per_wh"] == pytest.approx(24 / m["uav_energy_wh"])
    assert sum(m["uav_energy_wh_per_uav"].values()) == pytest.approx(m["uav_energy_wh"])
    assert m["uav_energy_wh"] < 1500.0  # three UAVs out and back (the nominal flies each to range_out: ~1620 Wh)
    assert set(m["read_by"].values()) <= set(env.uavs)
    # every USV was given a meeting with a UAV, and the UAVs' trips fit the episode
    assert all(planner.meetings[u] is not None for u in env.usvs)
    assert all(L + 2 * 60.0 + 2 * S / 20.0 < env.scenario.duration for L, S in planner.trip.values())
    env.close()


def test_the_single_uav_system_as_a_fleet():
    env = make("rendezvous-eddy", kind="fleet")
    m = run_episode(env, FleetPlanner(), seed=10000)
    assert m["usvs_read"] == 3 and m["success"] and m["uav_energy_wh"] < 400.0
    env.close()


def test_the_plan_is_beidou_messages_that_fit():
    rng = np.random.default_rng(0)
    for m, n, limit in ((3, 24, 70), (8, 100, 70), (1, 3, 20), (16, 128, 70)):
        bits = math.ceil(math.log2(m + 1)) + 2
        header = rng.integers(0, 0xFFFF, 2 * m).tolist()
        codes = rng.integers(0, 1 << bits, n).tolist()
        messages = encode_plan(header, codes, bits, limit)
        assert all(len(msg) <= limit for msg in messages)
        assert len(messages) == math.ceil(math.ceil((32 * m + bits * n) / 8) / limit)
        assert decode_plan(messages, 2 * m, bits, n) == (header, codes)


def test_the_plan_waits_for_the_reports_and_the_others_for_the_plan():
    env = make("fleet-24")
    planner = FleetPlanner()
    obs, infos = env.reset(seed=10001)
    planner.reset(env)
    while True:
        actions = planner.act({a: obs[a] for a in env.agents}, infos)
        if planner.meetings is not None:
            break
        obs, _, _, _, infos = env.step(actions)
    known = infos[planner.coordinator]["knowledge"]  # what the coordinator knew when it decided
    t = planner.sent_at
    assert all(known[u].time <= t for u in env.usvs)  # a report of every USV had come: the first such decision
    assert t < env.settings.beidou_period + 2 * env.settings.control_period
    assert len(planner.messages) == 1 and planner.latency == env.settings.control_period  # 3 x 32 + 24 x 4 bits
    assert not planner.knows_plan("usv_0", t) and planner.knows_plan("uav_0", t)
    assert planner.knows_plan("usv_0", t + planner.latency)
    env.close()
    ideal = make("fleet-24", comms="ideal")
    planner.reset(ideal)
    obs, infos = ideal.reset(seed=10001)
    planner.act(obs, infos)
    assert planner.sent_at == 0.0 and planner.latency == 0.0  # everyone knows everything at once
    ideal.close()


def test_eval_runs_the_fleet_planner_on_fleet_scenarios(capsys):
    from seaair.cli import main

    assert policy_info("fleet-planner").missions == ("fleet",)
    assert "fleet" in policy_info("planner").missions and "fleet" in policy_info("contour").missions
    sc = load_scenario("fleet-24", {"fleet.usvs": 4, "fleet.uavs": 2, "duration": 7200.0})
    env, policy = build(sc, "planner")
    assert isinstance(policy, FleetPlanner)
    assert isinstance(load_policy("contour", env), FleetNominal)
    env.close()
    with pytest.raises(PolicyMismatch, match="fleet"):
        build(load_scenario("rendezvous-eddy"), "fleet-planner")
    rc = main(["eval", "fleet-24", "--policy", "fleet-planner", "--episodes", "1", "--json",
               "--set", "fleet.usvs=4", "--set", "fleet.uavs=2", "--set", "duration=7200"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["episodes"] == 1 and 0.0 <= out["fraction_read_mean"] <= 1.0 and "uav_near_misses_mean" in out
