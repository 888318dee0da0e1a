"""The classical baselines (agents/baselines): the contour tracker acquires and laps the paper replica's
isotherm, with and without the paper's sensor noise; the schedule planner reads every USV of the mission-2
replica in one round trip, flies at best-range speed when the USVs' windows allow it and slower when one
forces it; and its isotherm model's geometry against hand computations.

Bounds are measured ones with margin (bench/baselines.py over 16 seeds: mean cross-track 3.3 m with
noise, worst seed 3.8 m, acquired within 36 s, >= 1.19 laps; 0.64 m noise-free; the planner's flights
23.5-27.2 km over 50 seeds). The planner also holds the UAV's take-off when the USVs need the time (an
early launch) and reads every USV with a 2 km radio, within 15 % of the link-aware lower bound; the
"planner + best constant offset" baseline adds speed-action offsets fitted on training seeds."""
from __future__ import annotations

import math

import numpy as np
import pytest

from seaair.agents.baselines.planner import IsothermModel, SchedulePlanner
from seaair.agents.policy import load_policy
from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.actions import speed_action
from seaair.orchestrator.scenario import load_scenario


def run_episode(env, policy, seed: int) -> dict:
    obs, infos = env.reset(seed=seed)
    policy.reset(env)
    metrics = None
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act({a: obs[a] for a in env.agents}, infos))
        for info in infos.values():
            metrics = info.get("episode_metrics", metrics)
    return metrics


# ---- mission 1: the contour tracker ------------------------------------------------------------------


def test_contour_acquires_and_laps_noise_free():
    env = make(load_scenario("isotherm-paper", {"eddy.noise_std": 0.0}))
    m = run_episode(env, load_policy("contour", env), seed=1)
    env.close()
    assert m["acquire_time_s"] < 120.0, m
    assert m["laps"] >= 1.0, m  # in the commanded (counter-clockwise) direction, within 1200 s
    assert m["cross_track_mean_m"] < 1.5, m
    assert m["cross_track_max_m"] < 10.0, m


def test_contour_tracks_with_the_papers_noise():
    env = make(load_scenario("isotherm-paper"))  # sigma = 0.707 degC at 10 Hz
    assert env.scenario.component("eddy").parameters["noise_std"] == pytest.approx(0.5**0.5)
    policy = load_policy("contour", env)
    for seed in (1, 2):
        m = run_episode(env, policy, seed)
        assert math.isfinite(m["acquire_time_s"]) and m["acquire_time_s"] < 120.0, m
        assert m["laps"] >= 1.0, m
        assert m["cross_track_mean_m"] < 5.0, m
    env.close()


# ---- mission 2: the schedule planner -----------------------------------------------------------------


def test_planner_reads_every_usv_in_one_round_trip():
    env = make(load_scenario("rendezvous-paper"))  # BeiDou messages, the paper's noise
    assert env.settings.comms == "beidou"
    policy = load_policy("planner", env)
    for seed in (1, 2):
        m = run_episode(env, policy, seed)
        assert m["usvs_read"] == 3 and m["success"], m
        assert m["uav_landed"] and not m["uav_battery_empty"], m
        assert m["uav_distance_km"] < 40.0, m  # one short trip, not out to range_out (100 km) and back
    env.close()


def _plan_speed(env, decisions: int = 3) -> tuple[SchedulePlanner, list[float]]:
    """The planner's UAV speed commands over the first decisions (the plan is made once every USV has
    reported over BeiDou)."""
    policy = load_policy("planner", env)
    obs, infos = env.reset(seed=1)
    policy.reset(env)
    actions = []
    for _ in range(decisions):
        act = policy.act({a: obs[a] for a in env.agents}, infos)
        actions.append(float(act[env.uav][0]))
        obs, _, _, _, infos = env.step(act)
    return policy.speed, actions


def test_planner_flies_at_best_range_speed_when_the_windows_allow():
    env = make(load_scenario("rendezvous-paper"))
    planner, actions = _plan_speed(env)
    env.close()
    p = env.plan()
    v_star = float(np.clip((p["c2"] / p["c1"]) ** 0.25, *p["V_limits"]))
    assert v_star == pytest.approx(20.0)
    assert planner.V_plan == pytest.approx(v_star)
    assert actions == pytest.approx([speed_action(v_star, *p["V_limits"])] * len(actions), abs=1e-6)


def test_planner_slows_the_uav_when_a_window_forces_it():
    # usv_0 cannot cover its 28 km to the course by the best-range pass at 1.8 m/s: the UAV must pass later,
    # and with its take-off fixed (no hold) it can only fly slower
    env = make(load_scenario("rendezvous-paper", {"usv_0.U_max": 1.8}), launch_hold_max=0.0)
    planner, _ = _plan_speed(env)
    env.close()
    assert planner.V_plan < 19.0 and planner.t_launch == env.settings.launch_time


def test_planner_holds_the_take_off_when_the_usvs_need_the_time():
    # the same slow USV with the take-off free to wait: the UAV stays on deck and then flies at best range
    env = make(load_scenario("rendezvous-paper", {"usv_0.U_max": 1.8}))
    planner, _ = _plan_speed(env)
    assert planner.V_plan == pytest.approx(planner.V_star)
    assert env.aircraft.launch_at == planner.t_launch > env.settings.launch_time + 1800.0
    assert env.aircraft.launch_at <= env.settings.launch_time + env.settings.launch_hold_max
    env.close()


@pytest.mark.parametrize("scenario,mission", [
    ("rendezvous-paper", {"launch_time": 7200.0}),   # 2 h: every speed schedule of the UAV alone flies 200 km
    ("rendezvous-paper", {"launch_time": 9000.0}),
    ("rendezvous-paper", {"d_max": 2000.0}),         # a read takes 2.4 km even at V_min: 4.8 km of radio circle
    ("rendezvous-eddy", {"launch_time": 0.0}),       # no report from anyone yet at take-off time
    ("rendezvous-eddy", {"d_max": 2000.0}),
])
def test_planner_reads_every_usv_on_early_launches_and_short_radios(scenario, mission):
    env = make(load_scenario(scenario), **mission)
    policy = load_policy("planner", env)
    for seed in (10_003, 10_004):  # (seeds where the planner of before missed a USV with the 2 km radio)
        m = run_episode(env, policy, seed)
        assert m["success"] and not m["uav_battery_empty"] and not m["uav_reserve_return"], m
        assert m["uav_distance_lower_bound_km"] <= m["uav_distance_km"] <= 1.15 * m["uav_distance_lower_bound_km"], m
        assert m["uav_energy_lower_bound_wh"] <= m["uav_energy_wh"] <= 1.2 * m["uav_energy_lower_bound_wh"], m
    env.close()


# ---- mission 2: planner + the best constant offset -----------------------------------------------------


def test_planner_offset_adds_its_offsets_to_the_planners_speed_actions():
    from seaair.agents.baselines.offset import OffsetSpeeds, parse_spec

    assert parse_spec("planner-offset") is None
    assert parse_spec("planner-offset:0.25,-0.1") == (0.25, -0.1)
    for bad in ("planner-offset:0.25", "planner-offset:a,b", "planner-offset:2,0"):
        with pytest.raises(ValueError, match="planner-offset"):
            parse_spec(bad)
    env = make(load_scenario("rendezvous-paper", {"duration": 1800.0}))
    obs, infos = env.reset(seed=1)
    base, shifted = SchedulePlanner(), OffsetSpeeds(0.25, -0.5, SchedulePlanner())
    base.reset(env)
    shifted.reset(env)
    live = {a: obs[a] for a in env.agents}
    a0, a1 = base.act(live, infos), shifted.act(live, infos)
    for a in env.agents:
        want = np.clip(a0[a] + (-0.5 if a == env.uav else 0.25), -1.0, 1.0)
        assert a1[a] == pytest.approx(want) and a1[a].dtype == np.float32
    policy = load_policy("planner-offset:0.25,-0.5", env)
    assert (policy.speed.usv_offset, policy.speed.uav_offset) == (0.25, -0.5)
    env.close()
    with pytest.raises(ValueError, match="mission-2"):
        load_policy("planner-offset:0,0", make(load_scenario("isotherm-paper")))


def test_shielded_planner_offset_flies_the_planners_speed_where_the_read_shield_fires():
    from seaair.agents.baselines.offset import parse_spec

    assert parse_spec("planner-offset-shielded") is None
    assert parse_spec("planner-offset-shielded:0.25,0") == (0.25, 0.0)
    env = make(load_scenario("rendezvous-eddy-random"))  # this draw: a 2 km radio, the planner slows to read
    policy = load_policy("planner-offset-shielded:0.25,0.25", env)
    speeds = policy.speed
    assert speeds.shielded and (speeds.usv_offset, speeds.uav_offset) == (0.25, 0.25)
    obs, infos = env.reset(seed=1000058)
    policy.reset(env)
    fired = {"uav": 0, "usv": 0}
    while env.agents:
        actions = policy.act({a: obs[a] for a in env.agents}, infos)
        before = speeds.shield.fired
        for a in actions:  # either the planner's speed plus the offset, or (shielded) the planner's
            base = speeds.planned[a][-1]
            if actions[a][-1] != pytest.approx(min(base + 0.25, 1.0)):
                assert actions[a][-1] == base
                fired["uav" if a == env.uav else "usv"] += 1
        assert sum(fired.values()) == speeds.shield.fired >= before
        obs, _, _, _, infos = env.step(actions)
    assert fired["uav"] > 0 and fired["usv"] > 0, fired
    env.close()


def test_planner_offset_is_fitted_on_training_seeds():
    from seaair.agents.baselines import offset
    from seaair.agents.baselines.contour import ContourTracker
    from seaair.agents.hybrid import HybridPolicy

    env = make(load_scenario("rendezvous-paper"))
    tried = []

    def policy_for(usv, uav):
        tried.append((usv, uav))
        return HybridPolicy(ContourTracker(), offset.OffsetSpeeds(usv, uav))

    best = offset.fit_offsets(env, policy_for, grid=(0.0, 0.25), seeds=(1,))
    assert best in tried and set(tried) <= {(0.0, 0.0), (0.0, 0.25), (0.25, 0.0), (0.25, 0.25)}
    # each pair tried scored once, on the training seed; the best of them is the one returned (and cached)
    scores = {p: run_episode(env, HybridPolicy(ContourTracker(), offset.OffsetSpeeds(*p)), 1) for p in set(tried)}
    score = {p: m["uav_energy_wh"] + 1000.0 * (not m["success"]) for p, m in scores.items()}
    assert score[best] == min(score.values())
    n = len(tried)
    assert offset.fit_offsets(env, policy_for, grid=(0.0, 0.25), seeds=(1,)) == best and len(tried) == n
    assert min(offset.FIT_SEEDS) >= 0 and max(offset.FIT_SEEDS) < 10_000  # far below the evaluation seeds
    env.close()


def test_planner_usv_speeds_stay_within_limits_and_return_only_live_agents():
    env = make(load_scenario("rendezvous-paper", {"duration": 3000.0}))
    policy = load_policy("planner", env)
    obs, infos = env.reset(seed=3)
    policy.reset(env)
    while env.agents:
        live = {a: obs[a] for a in env.agents}
        act = policy.act(live, infos)
        assert set(act) == set(live)
        for a, v in act.items():
            assert v.shape == env.action_space(a).shape and np.all(np.abs(v) <= 1.0)
        obs, _, _, _, infos = env.step(act)
    env.close()


# ---- the isotherm model --------------------------------------------------------------------------------


def test_isotherm_model_circle_geometry():
    m = IsothermModel((0.0, 0.0), (0.0, 0.0), 1.0, 1.0, 0.0)  # circles: rho is the radius in metres
    rho, phi = m.locate(0.0, 1000.0, 0.0)
    assert rho == pytest.approx(1000.0) and phi == pytest.approx(math.pi / 2)
    # a quarter turn clockwise from north to east, three quarters counter-clockwise
    assert m.arc(rho, phi, 0.0, -1) == pytest.approx(math.pi / 2 * 1000.0, rel=1e-4)
    assert m.arc(rho, phi, 0.0, +1) == pytest.approx(3 * math.pi / 2 * 1000.0, rel=1e-4)
    assert m.advance(rho, phi, math.pi / 2 * 1000.0, -1) == pytest.approx(0.0, abs=1e-3)
    # a course from (3000, 0) heading west crosses the circle at 2 km and 4 km
    assert m.crossings(1000.0, (3000.0, 0.0), math.pi, 0.0) == pytest.approx([2000.0, 4000.0])


def test_isotherm_model_ellipse_drift_and_perimeter():
    a, b = 300.0, 150.0
    m = IsothermModel((300.0, 200.0), (0.1, 0.0), a, b, 0.0)
    h = ((a - b) / (a + b)) ** 2
    ramanujan = math.pi * (a + b) * (1.0 + 3.0 * h / (10.0 + math.sqrt(4.0 - 3.0 * h)))
    assert m.perimeter == pytest.approx(ramanujan, rel=1e-5)
    x, y = m.point(1.0, 0.3, 100.0)  # the centre has drifted 10 m east by t = 100 s
    rho, phi = m.locate(x, y, 100.0)
    assert (rho, phi) == pytest.approx((1.0, 0.3))
    assert m.locate(x - 10.0, y, 0.0) == pytest.approx((1.0, 0.3))
