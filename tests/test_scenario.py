"""orchestrator.scenario: the shipped scenarios load, and every mistake in a scenario file is refused before
the run with a ScenarioError that names the file, the key and what was expected."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import SCENARIOS

from seaair.orchestrator.fmu import describe
from seaair.orchestrator.scenario import (
    DEFAULT_START_TIME,
    ScenarioError,
    find_scenario,
    load_scenario,
    parse_sets,
    parse_value,
)

SHIPPED = ["isotherm-paper", "isotherm-eddy", "rendezvous-paper", "rendezvous-eddy"]
ISOTHERM_SSD = (SCENARIOS / "systems" / "isotherm.ssd").as_posix()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads(name):
    s = load_scenario(name)
    assert s.path == SCENARIOS / f"{name}.toml"
    assert s.name == name
    assert s.steps * s.step_size == pytest.approx(s.duration)
    assert s.start_time == DEFAULT_START_TIME
    assert s.mission["kind"] in ("isotherm", "rendezvous")
    names = [c.name for c in s.components]
    assert names[0] == "eddy" and all(s.roles[n] for n in names)
    for c in s.components:
        info = describe(c.path)
        assert set(c.parameters) <= set(info.variables)
        if "seed" in info.variables:
            assert c.parameters["seed"] == s.seed  # the scenario seed reaches every seeded FMU
        if c.name != "eddy":
            assert c.path.name in ("USV.fmu", "UAV.fmu")
    for c in s.connections:
        assert c.start_element in names and c.end_element in names


def test_disabled_components_leave_with_their_connections():
    s = load_scenario("isotherm-paper")
    assert [c.name for c in s.components] == ["eddy", "usv_0"]
    assert {c.start_element for c in s.connections} | {c.end_element for c in s.connections} == {"eddy", "usv_0"}
    assert s.component("usv_0").parameters["T_yaw"] == 0.2
    assert s.component("eddy").parameters["noise_std"] == pytest.approx(0.5 ** 0.5)


def test_rendezvous_paper_places_the_vehicles_in_kilometres():
    s = load_scenario("rendezvous-paper")
    starts = {c.name: (c.parameters.get("x0"), c.parameters.get("y0")) for c in s.components}
    assert starts["usv_0"] == (10000.0, 0.0)
    assert starts["usv_1"] == (20000.0, 15000.0)
    assert starts["usv_2"] == (50000.0, 25000.0)
    assert starts["uav_0"] == (30000.0, 30000.0)


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="no scenario 'nowhere'.*isotherm-paper"):
        find_scenario("nowhere")


# ---- errors ---------------------------------------------------------------------------------------------


def scenario_file(tmp_path: Path, body: str, *, system: str | None = ISOTHERM_SSD) -> Path:
    head = 'name = "t"\nstep_size = 0.1\nduration = 1.0\n'
    if system is not None:
        head += f'system = "{system}"\n'
    path = tmp_path / "t.toml"
    path.write_text(head + body)
    return path


def refused(path: Path, *pieces: str) -> str:
    """Load must fail with a message naming the file and every piece given."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    for piece in pieces:
        assert piece in message, f"{piece!r} not in {message!r}"
    return message


def test_a_minimal_scenario_loads(tmp_path):
    s = load_scenario(scenario_file(tmp_path, ""))
    assert s.steps == 10 and s.seed == 0 and s.algorithm == "jacobi"
    assert [c.name for c in s.components] == ["eddy", "usv_0", "usv_1", "usv_2"]


def test_malformed_toml_says_where(tmp_path):
    path = scenario_file(tmp_path, "seed = = 3\n")
    message = refused(path, "not valid TOML", "line 5")
    assert re.search(r"column \d+", message)


def test_unknown_key_suggests_the_right_one(tmp_path):
    refused(scenario_file(tmp_path, "sead = 3\n"), "unknown key 'sead'", "did you mean 'seed'?")


def test_unknown_key_in_a_component_table_suggests_the_right_one(tmp_path):
    refused(scenario_file(tmp_path, "[components.usv_1]\nenabeld = false\n"),
            "unknown key 'components.usv_1.enabeld'", "did you mean 'enabled'?")


def test_unknown_key_without_a_close_match_lists_the_allowed_ones(tmp_path):
    refused(scenario_file(tmp_path, "[trace]\nwhatever = 2\n"), "unknown key 'trace.whatever'",
            "allowed keys: decimation")


@pytest.mark.parametrize("body, key, expected", [
    ('seed = "one"\n', "'seed'", "expected a non-negative integer, got 'one'"),
    ("seed = -1\n", "'seed'", "expected a non-negative integer, got -1"),
    ('algorithm = "euler"\n', "'algorithm'", "expected \"jacobi\" or \"gauss-seidel\", got 'euler'"),
    ('start_time = "yesterday"\n', "'start_time'", "expected a UTC timestamp"),
    ("parameters = 3\n", "'parameters'", "expected a table"),
    ("[trace]\ndecimation = 0\n", "'trace.decimation'", "expected an integer >= 1 (keep every Nth step"),
    ("[components.usv_1]\nenabled = 1\n", "'components.usv_1.enabled'", "expected true or false (false removes"),
    ('[components.usv_1]\nsha256 = "abc"\n', "'components.usv_1.sha256'", "expected the FMU's SHA-256"),
    ('[parameters]\n"eddy.seed" = 1.5\n', "'parameters.eddy.seed'", "integer value, got 1.5"),
    ('[parameters]\n"eddy.noise_std" = "high"\n', "'parameters.eddy.noise_std'", "expected a real value"),
    ('[parameters]\n"usv_0.x0" = true\n', "'parameters.usv_0.x0'", "expected a real value, got True"),
])
def test_wrong_types_are_refused(tmp_path, body, key, expected):
    refused(scenario_file(tmp_path, body), f"key {key}", expected)


def test_wrong_type_of_step_size(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(f'system = "{ISOTHERM_SSD}"\nstep_size = "fast"\nduration = 1.0\n')
    refused(path, "key 'step_size'", "expected a positive number of seconds, got 'fast'")


@pytest.mark.parametrize("missing", ["system", "step_size", "duration"])
def test_missing_required_key(tmp_path, missing):
    lines = {"system": f'system = "{ISOTHERM_SSD}"', "step_size": "step_size = 0.1", "duration": "duration = 1.0"}
    path = tmp_path / "t.toml"
    path.write_text("\n".join(v for k, v in lines.items() if k != missing) + "\n")
    refused(path, f"missing key '{missing}'", "expected a")


def test_duration_must_be_a_whole_number_of_steps(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(f'system = "{ISOTHERM_SSD}"\nstep_size = 0.3\nduration = 1.0\n')
    refused(path, "key 'duration'", "expected a whole number of step_size = 0.3 s, got 1.0")
    path.write_text(f'system = "{ISOTHERM_SSD}"\nstep_size = 0.3\nduration = 2.1\n')  # 7 steps, 2.1/0.3 = 7.000..01
    assert load_scenario(path).steps == 7


def test_unknown_component_in_parameters(tmp_path):
    refused(scenario_file(tmp_path, '[parameters]\n"boat.x0" = 1.0\n'),
            "key 'parameters.boat.x0'", "expected a component of isotherm.ssd (eddy, usv_0, usv_1, usv_2)")


def test_parameter_name_without_a_component(tmp_path):
    refused(scenario_file(tmp_path, '[parameters]\nx0 = 1.0\n'),
            "key 'parameters.x0'", 'expected "component.variable"')


def test_unknown_variable_in_parameters(tmp_path):
    refused(scenario_file(tmp_path, '[parameters]\n"usv_0.speed" = 1.0\n'),
            "key 'parameters.usv_0.speed'", "expected a variable of USV.fmu")


def test_a_misspelt_variable_is_answered_with_the_closest_settable_name(tmp_path):
    refused(scenario_file(tmp_path, '[parameters]\n"usv_0.U_mx" = 1.0\n'),
            "key 'parameters.usv_0.U_mx'", "expected a variable of USV.fmu (did you mean 'U_max'?)",
            "`seaair check USV.fmu` lists them")


def test_an_output_is_not_a_parameter(tmp_path):
    refused(scenario_file(tmp_path, '[parameters]\n"usv_0.soc" = 1.0\n'),
            "key 'parameters.usv_0.soc'", "expected a parameter or input (it is an output)")


@pytest.mark.parametrize("name, value, bounds", [
    ("eddy.noise_std", -0.5, "[0.0, 100.0]"),
    ("usv_0.U_max", 25.0, "[0.0, 20.0]"),
    ("eddy.profile", 3, "[1, 2]"),  # an Integer variable: its bounds are integers
])
def test_value_outside_the_fmus_range(tmp_path, name, value, bounds):
    refused(scenario_file(tmp_path, f'[parameters]\n"{name}" = {value}\n'),
            f"key 'parameters.{name}'", f"expected a value in {bounds}, got {value}")


def test_unknown_component_table(tmp_path):
    refused(scenario_file(tmp_path, "[components.boat]\nenabled = false\n"),
            "key 'components.boat'", "expected a component of isotherm.ssd")


def test_missing_system_file(tmp_path):
    refused(scenario_file(tmp_path, "", system="nowhere.ssd"), "key 'system'", "expected an existing system file")


def test_pinned_hash_must_match(tmp_path):
    refused(scenario_file(tmp_path, f'[components.usv_0]\nsha256 = "{"0" * 64}"\n'),
            "key 'components.usv_0.sha256'", "expected the SHA-256 of")


# ---- --set overrides ------------------------------------------------------------------------------------


def test_set_values_are_read_as_toml():
    assert parse_sets(["eddy.noise_std=0.5", "seed=7", "duration=10", "mission.T_target=\"start\"",
                       "uav_0.launch=true", "mission.direction=[\"cw\", \"ccw\"]", "mission.comms=beidou"]) == {
        "eddy.noise_std": 0.5, "seed": 7, "duration": 10, "mission.T_target": "start", "uav_0.launch": True,
        "mission.direction": ["cw", "ccw"], "mission.comms": "beidou"}
    assert type(parse_value("7")) is int and type(parse_value("7.0")) is float
    assert parse_value("1e-3") == 1e-3


@pytest.mark.parametrize("item", ["noise_std", "=3", ""])
def test_set_needs_name_equals_value(item):
    with pytest.raises(ScenarioError, match="expected NAME=VALUE"):
        parse_sets([item])


def test_set_overrides_reach_the_parameters():
    s = load_scenario("isotherm-paper", parse_sets(["eddy.noise_std=0.5", "seed=7", "duration=10"]))
    assert s.seed == 7 and s.duration == 10.0 and s.steps == 100
    eddy = s.component("eddy")
    assert eddy.parameters["noise_std"] == 0.5 and eddy.parameters["seed"] == 7
    assert s.resolved()["components"]["eddy"]["parameters"]["noise_std"] == 0.5
    assert s.raw["seed"] == 7
    # the file itself is untouched: a plain load gives the shipped values
    assert load_scenario("isotherm-paper").seed == 1


def test_set_overrides_mission_and_trace_tables():
    s = load_scenario("isotherm-paper", parse_sets(["mission.T_target=11.5", "trace.decimation=10"]))
    assert s.mission["T_target"] == 11.5 and s.trace == {"decimation": 10}


def test_set_overrides_are_validated_like_the_file():
    with pytest.raises(ScenarioError, match=r"unknown key '--set sed' \(did you mean 'seed'\?\)"):
        load_scenario("isotherm-paper", {"sed": 7})
    with pytest.raises(ScenarioError, match=r"parameters\.eddy\.noise_std.*expected a value in \[0\.0, 100\.0\]"):
        load_scenario("isotherm-paper", {"eddy.noise_std": -1.0})
    with pytest.raises(ScenarioError, match="key 'duration': expected a whole number"):
        load_scenario("isotherm-paper", {"duration": 10.05})


def test_a_seed_parameter_overrides_the_scenario_seed_for_that_component():
    s = load_scenario("isotherm-paper", {"seed": 7, "eddy.seed": 9})
    assert s.seed == 7 and s.component("eddy").parameters["seed"] == 9
