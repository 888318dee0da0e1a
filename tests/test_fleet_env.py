"""Mission 2 for fleets (orchestrator.envs.fleet) and the [fleet] scenario table (orchestrator.fleet_scenario):
the PettingZoo API and seeding on a small fleet, the episode of blocks is the one of single steps (BeiDou reports,
losses and delays, near misses booked from the rows), observations whose size does not depend on the fleet,
metrics without a value are None (never NaN), near misses, and the placement and its errors."""
from __future__ import annotations

import math
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from seaair.orchestrator import native_loop
from seaair.orchestrator.envs import make, sensing
from seaair.orchestrator.envs.comms import BeidouNetwork, Report
from seaair.orchestrator.envs.fleet import FleetEnv
from seaair.orchestrator.envs.sensing import TemperatureBank, TemperatureFilter, add_columns, summaries
from seaair.orchestrator.scenario import ScenarioError, load_scenario, resolve

SMALL = {"fleet.usvs": 5, "fleet.uavs": 2, "duration": 3600.0, "mission.d_max": 20000.0}


def small(**sets):
    """fleet-24 cut to 5 USVs, 2 UAVs and an hour, with a radio range that reaches the USVs early on."""
    return load_scenario("fleet-24", {**SMALL, **sets})


def seeded_actions(seed: int, home: float = 0.05):
    """Uniform actions, the UAVs' home flag set one decision in 1/home (they launch and mostly fly on)."""
    rng = np.random.default_rng(seed)

    def act(env, obs, infos):
        out = {}
        for a in env.agents:
            x = rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32)
            if a.startswith("uav"):
                x[1] = 1.0 if rng.random() < home else -1.0
            out[a] = x
        return out
    return act


def episode(env, act, seed: int) -> tuple[list[bytes], dict]:
    obs, infos = env.reset(seed=seed)
    out = [pickle.dumps((obs, infos))]
    while env.agents:
        step = env.step(act(env, obs, infos))
        obs, infos = step[0], step[4]
        out += [pickle.dumps(step), pickle.dumps(env.pop_events())]
    out.append(pickle.dumps((env.paths, env.uav_paths)))
    return out, next(i["episode_metrics"] for i in infos.values())


def no_nan(x) -> bool:
    if isinstance(x, float):
        return not math.isnan(x)
    if isinstance(x, dict):
        return all(no_nan(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(no_nan(v) for v in x)
    return True


# ---- PettingZoo ---------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")
def test_a_small_fleet_passes_the_parallel_api_test():
    env = make(small(**{"mission.launch_time": 0.0}))
    assert isinstance(env, FleetEnv)
    assert env.possible_agents == [*(f"usv_{k}" for k in range(5)), "uav_0", "uav_1"]
    parallel_api_test(env, num_cycles=40)  # 30 decisions: the episodes run to their end
    env.close()


@pytest.mark.filterwarnings("error")
def test_a_small_fleet_passes_the_parallel_seed_test():
    # to the episode's last decision, whose metrics (None where there is no value) are compared too
    parallel_seed_test(lambda: make(small(**{"mission.launch_time": 0.0})), num_cycles=40)


def test_the_shipped_three_usv_system_runs_as_a_fleet():
    env = make("rendezvous-eddy", kind="fleet", launch_time=0.0, d_max=20000.0)
    assert env.usvs == ["usv_0", "usv_1", "usv_2"] and env.uavs == ["uav_0"]
    _, m = episode(env, seeded_actions(1), seed=2)
    assert m["usvs"] == 3 and 0 <= m["usvs_read"] <= 3 and m["uav_min_separation_m"] is None  # one UAV: no pair
    env.close()


# ---- blocks, determinism ----------------------------------------------------------------------------


@pytest.mark.skipif(native_loop.library() is None, reason="the compiled loop is not built (make fmus)")
@pytest.mark.parametrize("settings", [{}, {"comms": "ideal"},
                                      {"beidou_loss": 0.3, "beidou_delay": 50.0, "beidou_period": 150.0},
                                      {"d_max": 12000.0, "separation_m": 5000.0}])
def test_the_episode_of_blocks_is_the_one_of_single_steps(settings):
    sc = small(**{"mission.launch_time": [0.0, 120.0]})
    runs = []
    for per_step in (False, True):
        env = make(sc, **settings)
        if per_step:
            env.observers.append(lambda t: None)  # an observer makes every block one step long
        runs.append(episode(env, seeded_actions(3), seed=4)[0])
        env.close()
    assert runs[0] == runs[1]
    events = {e[1] for chunk in runs[0][2::2] for e in pickle.loads(chunk)}
    assert {"launched", "link_start", "data_read"} <= events or "d_max" in settings
    assert "near_miss" in events or "separation_m" not in settings


def test_same_seed_same_episode_other_seed_other_noise():
    sc = small(**{"mission.launch_time": 0.0})
    a, _ = episode(make(sc), seeded_actions(5), seed=7)
    b, _ = episode(make(sc), seeded_actions(5), seed=7)
    c, _ = episode(make(sc), seeded_actions(5), seed=8)
    assert a == b and a != c


def test_thermometers_stepped_together_are_each_filters_own_bits():
    # a fleet's alpha-beta filters go through a decision as one bank (TemperatureBank): the same state and
    # summaries, bit for bit, as each filter's add_many and summary, over blocks of any length
    rng = np.random.default_rng(3)
    n = sensing.BANK_MIN
    own, banked, columns = ([TemperatureFilter(tau, 1.0) for tau in np.linspace(45.0, 300.0, n).tolist()]
                            for _ in range(3))
    for fs in (own, banked, columns):
        for k, f in enumerate(fs):
            f.reset(18.0 + k)
    assert TemperatureBank.start(own[:-1]) is None  # too few to pay
    for _ in range(4):  # decisions
        blocks = [18.0 + rng.normal(0.0, 0.5, (k, n)).cumsum(axis=0) for k in rng.integers(1, 40, 3)]
        bank = TemperatureBank.start(banked)
        assert bank is not None
        for zs in blocks:
            for k, f in enumerate(own):
                f.add_many(zs[:, k].tolist())
            bank.add(zs)
            add_columns(columns, zs, np.zeros_like(zs))
        expected = [f.summary() for f in own]
        assert bank.summaries() == expected == summaries(columns)
        assert [(f.level, f.trend, f._samples) for f in banked] == [(f.level, f.trend, []) for f in own]
    bank = TemperatureBank.start(banked)
    bank.add(blocks[0])
    bank.write_back()  # (after a failed decision) the filters as add_many leaves them
    for k, f in enumerate(own):
        f.add_many(blocks[0][:, k].tolist())
    assert [(f.level, f.trend, f._samples) for f in banked] == [(f.level, f.trend, f._samples) for f in own]


def test_a_broadcast_is_its_messages_sent_one_by_one():
    for loss, delay in ((0.0, 0.0), (0.3, 50.0)):
        one, many = BeidouNetwork(loss, delay, seed=4), BeidouNetwork(loss, delay, seed=4)
        for t in range(0, 600, 7):
            k = t % 5
            rep = Report(k, float(t), 1.0, 2.0, 3.0, 0, 0.5, 1.0)
            receivers = tuple(j for j in range(5) if j != k)
            for j in receivers:
                one.send(float(t), k, j, rep)
            many.broadcast(float(t), k, receivers, rep)
            if t % 3 == 0:
                grouped = [(j, s, r) for js, s, r in many.arrivals_grouped(float(t)) for j in js]
                assert one.arrivals(float(t)) == grouped
        assert (one.messages, one.lost) == (many.messages, many.lost) and (one.lost > 0) == (loss > 0)


# ---- spaces, metrics, near misses -------------------------------------------------------------------


def test_observations_keep_their_size_whatever_the_fleet():
    sizes = set()
    for sets in ({}, {"fleet.usvs": 24, "fleet.uavs": 3}, {"fleet.usvs": 9, "fleet.uavs": 1}):
        env = make(small(**sets))
        sizes.add((env.observation_space("usv_0").shape, env.observation_space("uav_0").shape,
                   env.action_space("usv_0").shape, env.action_space("uav_0").shape))
        obs, _ = env.reset(seed=1)
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
        assert env.agent_roles["usv_0"] == "usv" and env.agent_roles["uav_0"] == "uav"
        env.close()
    assert len(sizes) == 1, sizes
    env = make(small(), k_usvs=2, k_uavs=1)
    assert env.observation_space("usv_0").shape == (5 + 7 + 2 * 5 + 4,)
    assert env.observation_space("uav_0").shape == (9 + 2 * 6 + 7 + 4,)


def test_metrics_without_a_value_are_none():
    env = make(small(duration=1200.0))
    _, m = episode(env, lambda env, obs, infos: {a: np.array([0.0, 1.0 if a.startswith("uav") else 0.0],
                                                              dtype=np.float32) for a in env.agents}, seed=1)
    assert no_nan(m)
    assert m["usvs_read"] == 0 and m["fraction_read"] == 0.0 and m["uav_energy_wh"] == 0.0  # held on deck
    assert m["usvs_read_per_wh"] is None and m["time_to_read_all_s"] is None and m["uav_min_separation_m"] is None
    assert m["uav_launched"] == {"uav_0": False, "uav_1": False} and m["read_times_s"]["usv_0"] is None
    assert m["near_miss_separation_m"] == 200.0
    env.close()


def test_two_uavs_on_one_course_are_near_misses():
    # fan 0: both UAVs of the ship fly the same course; launched together they stay within metres
    env = make(small(**{"fleet.fan_deg": 0.0, "mission.launch_time": 0.0, "duration": 1800.0}))
    out, m = episode(env, lambda env, obs, infos: {a: np.array([0.0, -1.0], dtype=np.float32) for a in env.agents},
                     seed=1)
    assert m["uav_near_misses"] == 1 and m["uav_min_separation_m"] < 1.0
    events = [e for chunk in out[2::2] for e in pickle.loads(chunk) if e[1] == "near_miss"]
    assert len(events) == 1 and {events[0][3]["agent"], events[0][3]["other"]} == {"uav_0", "uav_1"}
    env.close()


def test_a_uav_held_on_deck_launches_when_released():
    env = make(small(**{"mission.launch_time": 240.0}))
    env.reset(seed=1)
    hold = {a: np.array([0.0, 1.0 if a == "uav_0" else -1.0], dtype=np.float32) for a in env.agents}
    for _ in range(4):  # to t = 480 s: uav_1 took off at its launch time, uav_0 waits
        env.step(hold)
    assert env.aircraft["uav_1"].launched and not env.aircraft["uav_0"].launched
    env.step({a: np.array([0.0, -1.0], dtype=np.float32) for a in env.agents})
    launched = [e for e in env.pop_events() if e[1] == "launched"]
    assert [e[3]["agent"] for e in launched][-1] == "uav_0" and env.aircraft["uav_0"].launched
    env.close()


# ---- the battery reserve ----------------------------------------------------------------------------


def full_speed_never_home(env, obs, infos):
    return {a: np.array([1.0, -1.0] if a in env.aircraft else [0.0, 1.0], np.float32) for a in env.agents}


def test_the_battery_reserve_brings_every_uav_home_whatever_its_actions():
    """Actions that fly out at top speed and never ask for home: without the reserve both batteries empty in
    flight; with it each UAV turns home, flies at best-range speed, not the top speed it asks for, and lands
    with about the reserve's margin left."""
    sc = small(**{"mission.launch_time": 0.0, "uav_0.E_bat": 150.0, "uav_1.E_bat": 150.0})
    env = make(sc)
    obs, infos = env.reset(seed=1)
    fired, inbound_V = {}, {u: [] for u in env.uavs}
    while env.agents:
        obs, _, _, _, infos = env.step(full_speed_never_home(env, obs, infos))
        for e in env.pop_events():
            if e[1] == "reserve_return":
                fired[e[3]["agent"]] = e[0]
        for u in fired:
            if u in infos and infos[u]["state"]["phase"] == 3:
                inbound_V[u].append(infos[u]["state"]["V"])
    m = next(i["episode_metrics"] for i in infos.values())
    assert sorted(fired) == ["uav_0", "uav_1"]
    assert m["uav_reserve_return"] == m["uav_landed"] == {"uav_0": True, "uav_1": True}, m
    assert m["uavs_battery_empty"] == 0 and m["uavs_reserve_return"] == 2
    for u, air in env.aircraft.items():
        assert 0.0 < 150.0 - m["uav_energy_wh_per_uav"][u] < 0.15 * 150.0, m
        cruise = [V for V in inbound_V[u] if V > 0.0]  # (0 once it hovers down onto its ship)
        assert cruise and cruise[-1] == pytest.approx(air.V_best, abs=0.05) and air.V_best < air.V_limits[1] - 5.0
    env.close()
    off = make(sc, battery_reserve=False)
    _, m = episode(off, full_speed_never_home, seed=1)
    assert m["uav_battery_empty"] == {"uav_0": True, "uav_1": True} and m["uavs_reserve_return"] == 0, m
    off.close()


@pytest.mark.skipif(native_loop.library() is None, reason="the compiled loop is not built (make fmus)")
def test_the_battery_reserve_sees_the_episode_of_single_steps():
    # blocks end no later than the step the rule could fire: the same episode as stepping one step at a time
    sc = small(**{"mission.launch_time": [0.0, 120.0], "uav_0.E_bat": 150.0, "uav_1.E_bat": 120.0})
    runs = []
    for per_step in (False, True):
        env = make(sc)
        if per_step:
            env.observers.append(lambda t: None)
        out, m = episode(env, seeded_actions(3, home=0.0), seed=4)
        runs.append(out)
        env.close()
    assert runs[0] == runs[1]
    assert m["uavs_reserve_return"] == 2 and m["uavs_battery_empty"] == 0, m


# ---- the [fleet] table ------------------------------------------------------------------------------


def test_the_fleet_table_generates_the_system_and_places_the_usvs_on_their_isotherms():
    sc = load_scenario("fleet-24")
    assert [c.name for c in sc.components if c.name.startswith("usv")] == [f"usv_{k}" for k in range(24)]
    assert sc.parameter("eddy", "n_probes") == 27
    a, b, th = (sc.parameter("eddy", n) for n in ("a", "b", "theta"))
    isotherms = sc.raw["fleet"]["isotherms"]
    for k in range(24):
        x, y = sc.parameter(f"usv_{k}", "x0"), sc.parameter(f"usv_{k}", "y0")
        xe, ye = math.cos(th) * x + math.sin(th) * y, -math.sin(th) * x + math.cos(th) * y
        assert math.hypot(xe / a, ye / b) == pytest.approx(isotherms[k % 4], rel=1e-6)
    ship = (sc.parameter("uav_0", "x0"), sc.parameter("uav_0", "y0"))
    assert all((sc.parameter(f"uav_{j}", "x0"), sc.parameter(f"uav_{j}", "y0")) == ship for j in range(3))
    assert math.hypot(*ship) == pytest.approx(sc.raw["fleet"]["ship_distance_m"], rel=1e-6)
    directions = sc.mission["direction"]
    assert len(directions) == 24 and set(directions) <= {"cw", "ccw"}  # nearest-course, written into the mission
    again = load_scenario("fleet-24")
    assert again.system_path == sc.system_path and again.resolved() == sc.resolved()
    other = load_scenario("fleet-24", {"fleet.seed": 5})  # the jitter's seed moves the USVs, not the isotherms
    assert other.parameter("usv_3", "x0") != sc.parameter("usv_3", "x0")


def test_a_file_may_override_what_the_fleet_places(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text('extends = "fleet-24"\n[fleet]\nusvs = 4\nuavs = 1\n[parameters]\n"usv_2.x0" = 1234.0\n')
    sc = load_scenario(path)
    assert sc.parameter("usv_2", "x0") == 1234.0 and len(sc.components) == 6
    assert resolve(dict(sc.raw), path).resolved() == sc.resolved()  # its raw resolves alike (a child process)


@pytest.mark.parametrize("fleet, key, words", [
    ({"usvs": 120, "uavs": 10}, "fleet.uavs", "at most 8 UAVs beside 120 USVs"),
    ({"usvs": 4, "uavs": 2, "ships": 3}, "fleet.ships", "at most 2 ships"),
    ({"usvs": 0, "uavs": 1}, "fleet.usvs", "the number of USVs, an integer from 1 to 128"),
    ({"usvs": 4, "uavs": 1, "bearings_deg": [10.0, -10.0]}, "fleet.bearings_deg", "lo < hi"),
    ({"usvs": 4, "uavs": 1, "isotherms": []}, "fleet.isotherms", "elliptic radii"),
    ({"usvs": 4, "uavs": 1, "patern": "aligned"}, "fleet.patern", "did you mean 'pattern'"),
])
def test_a_wrong_fleet_table_is_refused_naming_file_and_key(tmp_path, fleet, key, words):
    path = tmp_path / "f.toml"
    with pytest.raises(ScenarioError) as info:
        resolve({"step_size": 1.0, "duration": 60.0, "fleet": fleet}, path)
    message = str(info.value)
    assert message.startswith(str(path)) and key in message and words in message, message


def test_a_fleet_and_a_system_in_one_file_are_refused(tmp_path):
    with pytest.raises(ScenarioError, match="key 'fleet': expected either a .fleet. table or a system"):
        resolve({"system": "x.ssd", "step_size": 1.0, "duration": 60.0, "fleet": {"usvs": 2, "uavs": 1}},
                tmp_path / "f.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = tmp_path / "g.toml"  # a [fleet] table over a base's system: the table wins
        path.write_text('extends = "rendezvous-eddy"\n[fleet]\nusvs = 3\nuavs = 1\n[mission]\nkind = "fleet"\n')
        assert len(load_scenario(path).components) == 5
