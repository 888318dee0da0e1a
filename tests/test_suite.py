"""Held-out evaluation suites (seaair.suites, `seaair eval --suite`): the shipped suites cover both missions
over the shipped scenarios and the random families on seeds training never uses; a suite evaluates a
policy and its baseline on identical seeds (identical draws of a family), prints one table per variant and
valid JSON, and a malformed suite is refused naming the file and the key."""
from __future__ import annotations

import json
import math

import pytest

from seaair import cli
from seaair.agents.train import check_training_seeds, train
from seaair.orchestrator.families import HELDOUT_SEED_MIN
from seaair.orchestrator.scenario import load_scenario
from seaair.suites import SuiteError, load_suite, run_suite, suite_names

SHIPPED = ("mission1-heldout", "mission2-heldout")


def tiny_suite(tmp_path, seeds="[1000000, 1000007]", baseline="contour", extra=""):
    path = tmp_path / "tiny.toml"
    path.write_text(f'description = "two variants"\nbaseline = "{baseline}"\nseeds = {seeds}\n{extra}'
                    '[[variants]]\nscenario = "isotherm-paper"\n\n'
                    '[[variants]]\nname = "family"\nscenario = "isotherm-paper-random"\n'
                    'set = { "eddy.noise_std" = 0.0 }\n', encoding="utf-8")
    return path


def strict_json(text: str):
    """JSON that any parser reads: NaN or Infinity refused."""
    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


# ---- the shipped suites -------------------------------------------------------------------------------------


def test_one_shipped_suite_per_mission_over_the_shipped_scenarios_and_the_families():
    assert set(SHIPPED) <= set(suite_names())
    missions = {}
    for name in SHIPPED:
        suite = load_suite(name)
        scenarios = [load_scenario(v.scenario, v.sets) for v in suite.variants]  # every variant loads
        missions[name] = {s.mission["kind"] for s in scenarios}
        names = {s.name for s in scenarios}
        assert len(suite.seeds) >= 30 and all(v.policy for v in suite.variants)
        assert any(s.family for s in scenarios) and any(not s.family for s in scenarios)
        assert names >= ({"isotherm-paper", "isotherm-eddy", "isotherm-paper-random", "isotherm-eddy-random"}
                         if name == "mission1-heldout" else
                         {"rendezvous-paper", "rendezvous-eddy", "rendezvous-paper-random", "rendezvous-eddy-random"})
    assert missions == {"mission1-heldout": {"isotherm"}, "mission2-heldout": {"rendezvous"}}
    assert load_suite("mission1-heldout").baseline == "contour" and load_suite("mission2-heldout").baseline == "planner"


def test_the_fleet_suite_runs_the_fleet_24_policy_zero_shot_on_fleet_100_beside_the_fleet_planner():
    from seaair.agents.policy import policy_info

    suite = load_suite("fleet-heldout")
    assert suite.baseline == "planner" and len(suite.seeds) >= 20 and min(suite.seeds) >= HELDOUT_SEED_MIN
    scenarios = [load_scenario(v.scenario, v.sets) for v in suite.variants]
    assert [s.name for s in scenarios] == ["fleet-24", "fleet-100"]
    assert {s.mission["kind"] for s in scenarios} == {"fleet"}
    assert {v.policy for v in suite.variants} == {"fleet-24-shared"}  # one policy, trained on fleet-24 only
    info = policy_info("fleet-24-shared")
    assert info.trained_on == "fleet-24" and info.config["algo"] == "shared" and info.missions == ("fleet",)


# ---- held out from training ---------------------------------------------------------------------------------


def test_suite_seeds_are_disjoint_from_training_seeds():
    for name in SHIPPED:
        assert min(load_suite(name).seeds) >= HELDOUT_SEED_MIN
    check_training_seeds(0, 20_000, 10_000, 10)  # the paper's 20,000 MADDPG episodes fit below
    check_training_seeds(HELDOUT_SEED_MIN - 5, 5, HELDOUT_SEED_MIN - 1, 1)
    with pytest.raises(ValueError, match=r"training would use episode seeds 999999 to 1000000: seeds from 1000000 "
                                         r"up are held out for evaluation suites"):
        check_training_seeds(HELDOUT_SEED_MIN - 1, 2, 10_000, 5)
    with pytest.raises(ValueError, match=r"evaluation during training would use episode seeds 1000000 to 1000004"):
        check_training_seeds(0, 10, HELDOUT_SEED_MIN, 5)


def test_training_refuses_a_held_out_seed_before_it_starts(tmp_path):
    def never():
        pytest.fail("no env is made for a training that uses held-out seeds")

    with pytest.raises(ValueError, match="held out for evaluation suites"):
        train(never, None, episodes=10, out=tmp_path, seed=HELDOUT_SEED_MIN, eval_every=5, eval_episodes=1,
              config={})
    assert not any(tmp_path.iterdir())


def test_seaair_train_refuses_a_held_out_seed(tmp_path, capsys):
    status = cli.main(["train", "isotherm-paper", "--algo", "ddpg", "--episodes", "2", "--seed", "999999",
                       "--set", "duration=5", "--out", str(tmp_path / "t"), "-q"])
    assert status == 2
    assert "seeds from 1000000 up are held out" in capsys.readouterr().err


def test_a_suite_refuses_seeds_training_may_use(tmp_path):
    with pytest.raises(SuiteError, match=r"tiny.toml: key 'seeds': expected held-out seeds, 1000000 to 2147483647 "
                                         r"\(training uses the seeds below 1000000\), not 5"):
        load_suite(tiny_suite(tmp_path, seeds="[5, 1000000]"))
    with pytest.raises(SuiteError, match=r"not 999999"):
        load_suite(tiny_suite(tmp_path, seeds="{ start = 999999, count = 3 }"))


# ---- running a suite -----------------------------------------------------------------------------------------


def test_policy_and_baseline_run_on_identical_seeds_and_draws(tmp_path):
    suite = load_suite(tiny_suite(tmp_path))
    result = run_suite(suite, "random", sets={"duration": 20.0})
    assert result["seeds"] == [1_000_000, 1_000_007]
    assert [v["name"] for v in result["variants"]] == ["isotherm-paper", "family"]
    for v in result["variants"]:
        pol, base = v["policy"], v["baseline"]
        assert (pol["name"], base["name"]) == ("random", "contour")
        assert [e["seed"] for e in pol["episodes"]] == [e["seed"] for e in base["episodes"]] == result["seeds"]
        assert pol["metrics"]["episodes"] == base["metrics"]["episodes"] == 2
        draws = [[e.get("episode_parameters") for e in r["episodes"]] for r in (pol, base)]
        assert draws[0] == draws[1]
        assert bool(draws[0][0]) == bool(v["family"])  # a family's draws, the same for both
    first, second = (e["episode_parameters"] for e in result["variants"][1]["policy"]["episodes"])
    assert first != second and first["eddy.a"] == load_scenario("isotherm-paper-random").draw(1_000_000)["eddy.a"]
    json.dumps(result, allow_nan=False)  # None, never NaN
    m = result["variants"][0]["policy"]["metrics"]
    assert m["acquired_frac"] == 0.0 and m["lost_frac"] == 1.0  # random never acquires: lost, and still counted,
    assert m["cross_track_mean_m"] > 10.0  # with its mean over the whole episode, not left out of the mean


def test_seaair_eval_suite_prints_one_table_per_variant(tmp_path, capsys):
    path = tiny_suite(tmp_path)
    assert cli.main(["eval", "--suite", str(path), "--policy", "random", "--set", "duration=20", "-q"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("suite tiny: 2 variants x 2 seeds (1000000, 1000007), baseline contour\ntwo variants\n")
    tables = out.split("\n\n")[1:]
    assert [t.splitlines()[0].split(" (")[0] for t in tables] == ["isotherm-paper", "family"]
    for t in tables:
        header = t.splitlines()[1].split()
        assert header == ["metric", "random", "contour"]
        assert any(line.split()[0] == "cross_track_mean_m" for line in t.splitlines())
    assert "a family drawing eddy.a, eddy.b, eddy.theta, mission.direction, usv_0.psi0" in tables[1]
    assert "n/a" in out and "nan" not in out.lower()


def test_seaair_eval_suite_json_is_one_strict_json_object(tmp_path, capsys):
    path = tiny_suite(tmp_path)
    assert cli.main(["eval", "--suite", str(path), "--policy", "random", "--episodes", "1", "--set", "duration=20",
                     "--json", "-q"]) == 0
    result = strict_json(capsys.readouterr().out)
    assert result["suite"] == "tiny" and result["seeds"] == [1_000_000]  # --episodes: the first N seeds
    for v in result["variants"]:
        for role in ("policy", "baseline"):
            metrics = v[role]["metrics"]
            assert metrics["episodes"] == 1
            assert all(x is None or (isinstance(x, (int, float)) and math.isfinite(x)) for x in metrics.values())


def test_a_suite_variant_policy_runs_when_no_policy_is_given(tmp_path, capsys):
    path = tiny_suite(tmp_path, extra='policy = "random"\n')
    assert cli.main(["eval", "--suite", str(path), "--episodes", "1", "--set", "duration=5", "--json", "-q"]) == 0
    assert {v["policy"]["name"] for v in strict_json(capsys.readouterr().out)["variants"]} == {"random"}
    assert cli.main(["eval", "--suite", str(tiny_suite(tmp_path)), "--episodes", "1", "-q"]) == 2
    assert "variant 'isotherm-paper' names no policy and the suite none: give --policy" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["eval", "isotherm-paper", "--suite", "mission1-heldout", "--policy", "contour"],
     "--suite evaluates the suite's scenarios: give no SCENARIO"),
    (["eval", "--suite", "mission1-heldout", "--policy", "contour", "--seed", "3"], "--seed does not apply"),
    (["eval", "--suite", "no-such-suite", "--policy", "contour"],
     "no suite 'no-such-suite': not a .toml file, and not a shipped suite (beidou-loss, fleet-heldout, "
     "mission1-heldout, mission2-heldout"),
    (["eval", "--policy", "contour"], "give a SCENARIO, or --suite NAME"),
    (["eval", "isotherm-paper"], "--policy is required"),
])
def test_seaair_eval_suite_usage_errors(argv, message, capsys):
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("body,message", [
    ('baseline = "contour"\nseeds = [1000000]\n[[variants]]\nscenaro = "isotherm-paper"\n',
     "unknown key 'variants[0].scenaro' (did you mean 'scenario'?)"),
    ('seeds = [1000000]\n[[variants]]\nscenario = "isotherm-paper"\n', "missing key 'baseline'"),
    ('baseline = "contour"\n[[variants]]\nscenario = "isotherm-paper"\n', "missing key 'seeds'"),
    ('baseline = "contour"\nseeds = [1000000, 1000000]\n[[variants]]\nscenario = "isotherm-paper"\n',
     "key 'seeds': expected at most 10000 different seeds"),
    ('baseline = "contour"\nseeds = { start = 1000000, count = 0 }\n[[variants]]\nscenario = "isotherm-paper"\n',
     "key 'seeds.count': expected how many seeds, 1 to 10000, got 0"),
    ('baseline = "contour"\nseeds = [1000000]\n', "key 'variants': expected one or more [[variants]] tables"),
    ('baseline = "contour"\nseeds = [1000000]\n[[variants]]\nscenario = "isotherm-paper"\n'
     '[[variants]]\nscenario = "isotherm-paper"\n', "key 'variants[1].name': expected a name no other variant"),
    ('baseline = "contour"\nseeds = [1000000]\nvariant = 1\n', "unknown key 'variant' (did you mean 'variants'?)"),
])
def test_a_malformed_suite_names_the_file_and_the_key(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value), str(info.value)
