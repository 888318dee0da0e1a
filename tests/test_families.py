"""Scenario families (orchestrator.families): a parameter or mission setting given as a distribution is drawn
anew for every episode from its seed - the same seed the same value, every key on its own stream, within its
range, for every kind - and reaches the FMUs, the env's settings and its infos; a malformed distribution is
refused naming the file, the key and what was expected; the shipped families run with the shipped
baselines, and their ranges leave each mission doable."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from test_env_api import run_episode, same

from seaair.agents.evaluate import run_episode as evaluate_episode
from seaair.orchestrator.envs import make
from seaair.orchestrator.families import HELDOUT_SEED_MIN, parse_distribution, unit_draw
from seaair.orchestrator.scenario import ScenarioError, load_scenario
from seaair.runs import build

FAMILIES = ("isotherm-paper-random", "isotherm-eddy-random", "rendezvous-paper-random", "rendezvous-eddy-random")
SEEDS = range(200)


def dist(table, key="eddy.a"):
    return parse_distribution(table, key, "f.toml", f"parameters.{key}")


# ---- draws -------------------------------------------------------------------------------------------


def test_the_same_seed_draws_the_same_value_and_other_seeds_other_values():
    d = dist({"uniform": [0.0, 1.0]})
    assert [d.sample(s) for s in SEEDS] == [d.sample(s) for s in SEEDS]
    assert len({d.sample(s) for s in SEEDS}) == len(SEEDS)
    assert 0.0 < unit_draw(7, "eddy.a") < 1.0 and unit_draw(7, "eddy.a") == unit_draw(7, "eddy.a")


def test_each_key_draws_on_its_own_stream():
    """Another key's distribution, added or not, shifts no draw of this one; two keys with the same range draw
    different values."""
    alone = load_scenario("isotherm-paper", {"eddy.a": {"uniform": [200.0, 400.0]}})
    more = load_scenario("isotherm-paper", {"eddy.a": {"uniform": [200.0, 400.0]},
                                            "eddy.b": {"uniform": [200.0, 400.0]},
                                            "mission.direction": {"choice": ["ccw", "cw"]}})
    for seed in range(20):
        a, b = alone.draw(seed), more.draw(seed)
        assert a["eddy.a"] == b["eddy.a"]
        assert b["eddy.a"] != b["eddy.b"]
    assert list(more.family) == ["eddy.a", "eddy.b", "mission.direction"]


@pytest.mark.parametrize("table,check", [
    ({"uniform": [2.0, 5.0]}, lambda v: 2.0 <= v <= 5.0),
    ({"uniform": [3.0, 3.0]}, lambda v: v == 3.0),
    ({"normal": [10.0, 2.0], "clip": [8.0, 11.0]}, lambda v: 8.0 <= v <= 11.0),
    ({"normal": [0.0, 1.0]}, lambda v: abs(v) <= 8.3),
    ({"choice": ["ccw", "cw", ["cw", "ccw", "cw"]]}, lambda v: v in ("ccw", "cw", ["cw", "ccw", "cw"])),
    ({"choice": [1, 2, 3], "weights": [1.0, 0.0, 3.0]}, lambda v: v in (1, 3)),
    ({"choice": [{"uniform": [-0.8, -0.1]}, {"uniform": [0.1, 0.8]}]}, lambda v: 0.1 <= abs(v) <= 0.8),
], ids=["uniform", "uniform-point", "normal-clipped", "normal", "choice", "choice-weights", "mixture"])
def test_every_kind_draws_within_its_range(table, check):
    d = dist(table)
    values = [d.sample(s) for s in SEEDS]
    assert all(check(v) for v in values), values


def test_draws_follow_their_distribution():
    n = range(4000)
    u = [dist({"uniform": [2.0, 6.0]}).sample(s) for s in n]
    assert abs(np.mean(u) - 4.0) < 0.1 and abs(np.std(u) - 4 / math.sqrt(12)) < 0.05
    z = [dist({"normal": [5.0, 2.0]}).sample(s) for s in n]
    assert abs(np.mean(z) - 5.0) < 0.1 and abs(np.std(z) - 2.0) < 0.1
    w = [dist({"choice": ["a", "b"], "weights": [1, 3]}).sample(s) for s in n]
    assert abs(w.count("b") / len(w) - 0.75) < 0.03
    clipped = [dist({"normal": [0.0, 1.0], "clip": [0.0, 5.0]}).sample(s) for s in n]
    assert abs(clipped.count(0.0) / len(clipped) - 0.5) < 0.03  # the clipped half sits on the bound


def test_a_shared_draw_couples_keys():
    """Keys with the same `draw` name take the same number: equal choices the same position, uniforms the same
    quantile; without it they are independent."""
    core = [dist({"choice": [2.0, -2.0], "draw": "core"}, "eddy.dT"),
            dist({"choice": [{"uniform": [-0.8, -0.1]}, {"uniform": [0.1, 0.8]}], "draw": "core"}, "eddy.v_max"),
            parse_distribution({"choice": ["warm", "cold"], "draw": "core"}, "mission.polarity", "f.toml")]
    for s in SEEDS:
        dT, v_max, polarity = (d.sample(s) for d in core)
        assert (dT > 0) == (v_max < 0) == (polarity == "warm")
    a = dist({"uniform": [35.0, 70.0], "draw": "radius"}, "eddy.a")
    b = dist({"uniform": [28.0, 56.0], "draw": "radius"}, "eddy.b")
    assert all(math.isclose(b.sample(s) / a.sample(s), 0.8) for s in SEEDS)
    free = dist({"uniform": [28.0, 56.0]}, "eddy.b")
    assert not all(math.isclose(free.sample(s) / a.sample(s), 0.8) for s in SEEDS)


# ---- malformed distributions ---------------------------------------------------------------------------


@pytest.mark.parametrize("table,key,expected", [
    ({"uniform": [5.0, 1.0]}, "eddy.noise_std.uniform", "expected uniform = [lo, hi] with lo <= hi, got [5.0, 1.0]"),
    ({"uniformm": [1.0, 2.0]}, "eddy.noise_std", "expected a distribution: { uniform = [lo, hi] }"),
    ({"gamma": [1.0, 2.0]}, "eddy.noise_std", "or { choice = [a, b, ...] }"),
    ({"uniform": [1.0, 2.0], "choice": [1]}, "eddy.noise_std", "expected one kind of distribution, not uniform and"),
    ({"uniform": [1.0]}, "eddy.noise_std.uniform", "expected uniform = [lo, hi], two numbers (1 value), got [1.0]"),
    ({"normal": [1.0, 2.0, 3.0]}, "eddy.noise_std.normal", "expected normal = [mean, std], two numbers (3 values)"),
    ({"uniform": ["a", 2.0]}, "eddy.noise_std.uniform", "expected uniform = [lo, hi] of finite numbers"),
    ({"uniform": 2.0}, "eddy.noise_std.uniform", "two numbers (not a list), got 2.0"),
    ({"normal": [1.0, -0.1]}, "eddy.noise_std.normal", "expected normal = [mean, std] with std >= 0"),
    ({"normal": [1.0, 0.1], "clip": [2.0, 1.0]}, "eddy.noise_std.clip", "expected clip = [lo, hi] with lo <= hi"),
    ({"choice": []}, "eddy.noise_std.choice", "expected choice = [a, b, ...], a non-empty list of options"),
    ({"choice": [1.0, 2.0], "weights": [1.0]}, "eddy.noise_std.weights", "2 numbers >= 0 (one per option)"),
    ({"choice": [1.0, 2.0], "weights": [0, 0]}, "eddy.noise_std.weights", "with a positive sum"),
    ({"uniform": [1.0, 2.0], "draw": 3}, "eddy.noise_std.draw", "expected a non-empty name of a shared draw"),
    ({"choice": [{"uniform": [2.0, 1.0]}]}, "eddy.noise_std.choice[0].uniform", "lo <= hi"),
    # checked against the FMU's variable over the whole range
    ({"uniform": [-1.0, 1.0]}, "eddy.noise_std", "expected a value in [0.0, 100.0], got -1.0, which {'uniform'"),
    ({"normal": [0.5, 0.1]}, "eddy.noise_std", "(the farthest a normal draw goes; clip = [lo, hi] bounds it)"),
    ({"choice": [0.5, 200.0]}, "eddy.noise_std", "got 200.0, which {'choice': [0.5, 200.0]} can draw"),
])
def test_a_malformed_distribution_names_the_file_the_key_and_what_was_expected(table, key, expected):
    with pytest.raises(ScenarioError) as info:
        load_scenario("isotherm-paper", {"eddy.noise_std": table})
    message = str(info.value)
    assert message.startswith(str(load_scenario("isotherm-paper").path) + ": "), message
    assert f"'parameters.{key}'" in message and expected in message, message


def test_an_unknown_option_is_named_with_the_allowed_ones():
    with pytest.raises(ScenarioError, match=r"unknown key 'parameters.eddy.a.clip' of a uniform distribution; "
                                            r"allowed keys: uniform, draw"):
        load_scenario("isotherm-paper", {"eddy.a": {"uniform": [1.0, 2.0], "clip": [1.0, 2.0]}})
    with pytest.raises(ScenarioError, match=r"did you mean 'weights'"):
        load_scenario("isotherm-paper", {"eddy.a": {"choice": [1.0, 2.0], "weight": [1, 1]}})


def test_an_integer_parameter_takes_a_choice_only():
    with pytest.raises(ScenarioError, match=r"key 'parameters.eddy.wiggle_mode': expected \{ choice = \[...\] \} for "
                                            r"an integer parameter \(uniform and normal draw real numbers\)"):
        load_scenario("isotherm-paper", {"eddy.wiggle_mode": {"uniform": [1, 4]}})
    assert load_scenario("isotherm-paper", {"eddy.wiggle_mode": {"choice": [1, 4]}}).family


@pytest.mark.parametrize("key,table,expected", [
    ("observation", {"choice": ["onboard", "paper"]}, "expected one value, not a distribution: it shapes the "
                                                      "observation space"),
    ("control_period", {"uniform": [1.0, 2.0]}, "it is the decision period"),
    ("d_max", {"uniform": [-5.0, 5.0]}, "got -5.0, which {'uniform': [-5.0, 5.0]} can draw"),
    ("beidou_bytes", {"uniform": [20.0, 70.0]}, "(uniform and normal draw real numbers)"),
    ("direction", {"choice": ["ccw", "up"]}, "got 'up', which {'choice': ['ccw', 'up']} can draw"),
])
def test_a_mission_setting_drawn_per_episode_is_checked_over_its_range(key, table, expected):
    scenario = load_scenario("rendezvous-paper", {f"mission.{key}": table})
    with pytest.raises(ScenarioError) as info:
        make(scenario)
    message = str(info.value)
    assert message.startswith(f"{scenario.path}: key 'mission.{key}': ") and expected in message, message


def test_a_family_extends_a_scenario_and_a_distribution_replaces_the_bases_whole(tmp_path):
    (tmp_path / "base.toml").write_text('extends = "isotherm-paper"\n[parameters]\n'
                                        '"eddy.a" = { normal = [300.0, 10.0], clip = [250.0, 350.0] }\n')
    (tmp_path / "child.toml").write_text('extends = "base.toml"\n[parameters]\n'
                                         '"eddy.a" = { uniform = [200.0, 400.0] }\n"eddy.b" = 120.0\n'
                                         '[mission]\ndirection = { choice = ["cw"] }\n')
    child = load_scenario(tmp_path / "child.toml")
    assert child.family["eddy.a"].table() == {"uniform": [200.0, 400.0]}
    assert child.family["mission.direction"].sample(3) == "cw" and child.mission["direction"] == "cw"
    assert child.origins["parameters.eddy.a"] == str(tmp_path / "child.toml")
    assert child.resolved()["family"]["eddy.a"] == {"uniform": [200.0, 400.0]}
    (tmp_path / "bad.toml").write_text('extends = "base.toml"\n[parameters]\n"eddy.a" = { normal = [300.0, 60.0] }\n')
    with pytest.raises(ScenarioError, match=r"bad.toml: key 'parameters.eddy.a': expected a value in \[0.0"):
        load_scenario(tmp_path / "bad.toml")  # the base's clip is not merged into it
    assert "family" not in load_scenario("isotherm-paper").resolved()  # other run ids stay as they were


# ---- episodes --------------------------------------------------------------------------------------------


def iso_family(duration: float = 30.0, **mission):
    return make(load_scenario("isotherm-paper-random", {"duration": duration}), **mission)


def rdv_family(duration: float = 3600.0, **mission):
    """rendezvous-paper-random cut short, with the UAV launched within the episode."""
    return make(load_scenario("rendezvous-paper-random", {"duration": duration, "mission.control_period": 120.0,
                                                          "mission.launch_time": {"uniform": [0.0, 600.0]}}),
                **mission)


def test_each_episode_runs_with_its_draws():
    """The drawn FMU parameters reach the FMUs, the drawn settings the env; infos at reset say what was drawn,
    the same for the same seed; the spaces stay the same."""
    env = rdv_family()
    spaces = {a: (env.observation_space(a), env.action_space(a)) for a in env.possible_agents}
    seen = {}
    for seed in (3, 4, 3):
        obs, infos = env.reset(seed=seed)
        drawn = infos["uav_0"]["episode_parameters"]
        assert all(info["episode_parameters"] == drawn for info in infos.values())
        assert drawn == env.episode_parameters and drawn == env.scenario.draw(seed)
        assert seen.setdefault(seed, drawn) == drawn
        state = infos["usv_1"]["state"]
        assert (state["x"], state["y"]) == (drawn["usv_1.x0"], drawn["usv_1.y0"])
        assert env.settings.launch_time == drawn["mission.launch_time"] and env.E_bat == drawn["uav_0.E_bat"]
        assert env.settings.d_max == drawn["mission.d_max"] and env.link.d_max == drawn["mission.d_max"]
        assert env.schedule.period == drawn["mission.beidou_period"]
        assert env.plan()["launch_time"] == drawn["mission.launch_time"]
        assert env.start_value("uav_0", "E_bat", "test") == drawn["uav_0.E_bat"]
        assert {a: (env.observation_space(a), env.action_space(a)) for a in env.possible_agents} == spaces
    assert seen[3] != seen[4]
    env.close()


def test_a_setting_given_to_make_is_not_drawn():
    env = rdv_family(d_max=3000.0)
    _, infos = env.reset(seed=2)
    assert env.settings.d_max == 3000.0 and "mission.d_max" not in infos["uav_0"]["episode_parameters"]
    env.close()


def test_drawn_directions_and_polarity_reach_each_usv():
    env = make(load_scenario("isotherm-eddy-random", {"duration": 120.0}))
    for seed in range(6):
        _, infos = env.reset(seed=seed)
        drawn = env.episode_parameters
        assert env.pol == (1 if drawn["mission.polarity"] == "warm" else -1)
        assert (drawn["eddy.dT"] > 0) == (drawn["mission.polarity"] == "warm")
        assert all(infos[u]["sensor"]["polarity"] == env.pol for u in env.possible_agents)
    env = iso_family()
    for seed in range(6):
        env.reset(seed=seed)
        assert env.vehicles["usv_0"].direction == (1 if env.episode_parameters["mission.direction"] == "ccw" else -1)
    env.close()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("factory", [iso_family, rdv_family], ids=["isotherm-paper-random", "rendezvous-paper-random"])
def test_a_family_env_passes_the_pettingzoo_api_test(factory):
    env = factory()
    parallel_api_test(env, num_cycles=40)
    env.close()


def test_a_family_env_passes_the_pettingzoo_seed_test():
    parallel_seed_test(iso_family, num_cycles=25)


@pytest.mark.parametrize("factory", [iso_family, rdv_family], ids=["isotherm-paper-random", "rendezvous-paper-random"])
def test_a_reused_family_env_replays_a_fresh_one(factory):
    """Nothing of one episode's draws leaks into the next."""
    fresh = run_episode(factory(), seed=5, action_seed=1)
    env = factory()
    run_episode(env, seed=9, action_seed=2)
    again = run_episode(env, seed=5, action_seed=1)
    assert len(fresh) == len(again) and all(same(a, b) for a, b in zip(fresh, again))


def test_the_trace_records_the_draws(tmp_path):
    from seaair.orchestrator.trace import read_trace
    from seaair.runs import run

    scenario = load_scenario("isotherm-paper-random", {"duration": 20.0, "seed": 4})
    result = run(scenario, "contour", tmp_path / "r.mcap")
    start = next(e for e in read_trace(result.trace).events() if e["name"] == "start")
    drawn = start["fields"]["episode_parameters"]
    assert drawn.items() >= scenario.draw(4).items()  # the family's draws, and where start_jitter_m put the start
    assert set(drawn) - set(scenario.draw(4)) == {"usv_0.x0", "usv_0.y0"}
    assert drawn["usv_0.psi0"] == scenario.parameter("usv_0", "psi0")  # the scenario itself holds the seed's draws


def test_unseeded_episodes_stay_below_the_held_out_seeds():
    env = iso_family()
    seeds = []
    for _ in range(5):
        env.reset()
        seeds.append(env.episode_seed)
    assert seeds[0] == env.scenario.seed and all(0 <= s < HELDOUT_SEED_MIN for s in seeds) and len(set(seeds)) == 5
    env.close()


# ---- the shipped families ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name,policy", [("isotherm-paper-random", "contour"), ("isotherm-eddy-random", "contour"),
                                         ("rendezvous-paper-random", "planner"), ("rendezvous-eddy-random", "planner")])
def test_a_shipped_family_runs_with_its_baseline(name, policy):
    scenario = load_scenario(name, {"duration": 600.0})
    env, acting = build(scenario, policy)
    runs = [evaluate_episode(env, acting, seed) for seed in (HELDOUT_SEED_MIN, HELDOUT_SEED_MIN + 1)]
    assert all(math.isfinite(r["return"]) for r in runs)
    assert env.episode_parameters and set(scenario.family) <= set(env.episode_parameters)
    env.close()


def test_the_shipped_families_state_their_ranges_and_vary_what_the_issue_names():
    keys = {n: set(load_scenario(n).family) for n in FAMILIES}
    assert keys["isotherm-paper-random"] == {"usv_0.psi0", "eddy.a", "eddy.b", "eddy.theta", "eddy.noise_std",
                                             "mission.direction"}
    assert {"eddy.a", "eddy.b", "eddy.drift_u", "eddy.drift_v", "eddy.v_max", "eddy.dT",
            "mission.polarity"} == keys["isotherm-eddy-random"]
    for n in ("rendezvous-paper-random", "rendezvous-eddy-random"):
        assert {"uav_0.E_bat", "mission.launch_time", "mission.d_max", "mission.beidou_period",
                "usv_0.x0", "usv_2.y0"} <= keys[n]
        assert load_scenario(n).family["mission.d_max"].support() == [2000.0, 5000.0]
    for n in FAMILIES:
        text = (Path(load_scenario(n).path)).read_text()
        assert text.startswith("# A family of the") and "uniform" in text  # the ranges are stated in the file


def test_isotherm_paper_random_starts_within_2_km_and_can_lap_its_isotherm():
    env = iso_family(duration=1.0)
    sc = load_scenario("isotherm-paper-random")
    x0, y0 = sc.parameter("eddy", "x0"), sc.parameter("eddy", "y0")
    farthest = 0.0
    for seed in range(40):
        env.reset(seed=seed)
        p = env.episode_parameters
        farthest = max(farthest, math.hypot(p["usv_0.x0"] - x0, p["usv_0.y0"] - y0))
    assert 1500.0 < farthest <= 2000.0
    a, b = (sc.family[k].support()[1] for k in ("eddy.a", "eddy.b"))
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    speed = sc.parameter("usv_0", "U0")
    assert 2000.0 / speed + perimeter / speed < sc.duration  # reach from the farthest start, then a lap
    env.close()


def test_isotherm_eddy_random_currents_stay_below_the_usv_speed():
    sc = load_scenario("isotherm-eddy-random")
    drift = math.hypot(*(max(abs(v) for v in sc.family[k].support()) for k in ("eddy.drift_u", "eddy.drift_v")))
    swirl = max(abs(v) for v in sc.family["eddy.v_max"].support())
    assert drift + swirl < min(sc.parameter(u, "U0") for u in ("usv_0", "usv_1", "usv_2"))


def shortest_round_trip(env, spacing: float = 100.0) -> float:
    """Twice the along-course distance of the nearest point from which every USV's isotherm (as the episode
    starts) is within radio range of the UAV's course: the paper's objective as a bound, without link times."""
    s = np.arange(0.0, env.range_out + spacing, spacing)
    (x0, y0), c = env.course_origin, env.course
    T = env.true_field(x0 + s * math.cos(c), y0 + s * math.sin(c))
    needed = 0.0
    for v in env.vehicles.values():
        side = np.sign(T - v.T_target)
        crossings = np.nonzero(side[1:] != side[:-1])[0]
        assert crossings.size, f"{v.name}'s isotherm never crosses the UAV's course"
        needed = max(needed, float(s[crossings[0]]) - env.settings.d_max)
    return 2.0 * needed


@pytest.mark.parametrize("name", ["rendezvous-paper-random", "rendezvous-eddy-random"])
def test_rendezvous_families_leave_time_and_energy_for_the_shortest_round_trip(name):
    """However the draws fall, the UAV can launch, fly the shortest round trip that reads every USV at its
    best-range speed, and land within the episode, on the smallest battery."""
    sc = load_scenario(name)
    env = make(sc)
    E_vtol, t_vtol = sc.parameter("uav_0", "E_vtol"), sc.parameter("uav_0", "t_vtol")
    smallest = sc.family["uav_0.E_bat"].support()[0]
    latest = sc.family["mission.launch_time"].support()[1]
    for seed in range(5):
        env.reset(seed=seed)
        trip = shortest_round_trip(env)
        assert math.isfinite(trip) and trip > 0
        assert trip * env.wh_per_m + 2 * E_vtol < 0.9 * smallest
        assert latest + 2 * t_vtol + trip / 20.0 < sc.duration - 600.0  # ten minutes to spare
    env.close()
