"""orchestrator.scenario_schema: the declared shape of a scenario file. The exported JSON Schema accepts the
shipped scenarios and refuses what the loader refuses, its keys and descriptions are the loader's, and
pydantic's own wording never reaches a ScenarioError."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from conftest import SCENARIOS

from seaair.orchestrator.master import ALGORITHMS
from seaair.orchestrator.roles import ROLES
from seaair.orchestrator.scenario import ScenarioError, load_scenario, parse_sets, resolve
from seaair.orchestrator.scenario_schema import json_schema
from seaair.orchestrator.trace import parse_start_time

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SHIPPED = sorted(SCENARIOS.glob("*.toml"))
ISOTHERM_SSD = (SCENARIOS / "systems" / "isotherm.ssd").as_posix()
BASE = {"name": "t", "system": ISOTHERM_SSD, "step_size": 0.1, "duration": 1.0}
PYDANTIC_WORDING = ("Input should", "Field required", "Extra inputs", "validation error", "pydantic", "String should",
                    "should be", "type=", "errors.pydantic.dev")


@pytest.fixture(scope="module")
def schema() -> dict[str, Any]:
    return json_schema()


@pytest.fixture(scope="module")
def validator(schema) -> jsonschema.Draft202012Validator:
    jsonschema.Draft202012Validator.check_schema(schema)  # the schema itself is valid draft 2020-12
    return jsonschema.Draft202012Validator(schema)


def tables(schema: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The schema's tables with fixed keys, by the prefix their keys take in error messages."""
    return {"": schema, "components.usv_1.": schema["properties"]["components"]["additionalProperties"],
            "trace.": schema["properties"]["trace"]}


def refused(raw: dict[str, Any], tmp_path: Path) -> str:
    path = tmp_path / "t.toml"
    with pytest.raises(ScenarioError) as info:
        resolve(raw, path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for words in PYDANTIC_WORDING:
        assert words not in message, message
    return message


def nested(dotted_prefix: str, key: str, value: Any) -> dict[str, Any]:
    """BASE with `value` at `prefix + key`, e.g. ("trace.", "decimation", 0) -> {..., "trace": {"decimation": 0}}."""
    raw: dict[str, Any] = {k: v for k, v in BASE.items() if not (dotted_prefix == "" and k == key)}
    where = raw
    for part in dotted_prefix.rstrip(".").split(".") if dotted_prefix else []:
        where = where.setdefault(part, {})
    where[key] = value
    return raw


# ---- the JSON Schema ----------------------------------------------------------------------------------


def test_the_schema_is_draft_2020_12_with_a_title(schema):
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["title"] == "seaair scenario"
    # required unless the file extends another (the base then gives them)
    assert schema["if"] == {"not": {"required": ["extends"]}}
    # the system too, unless a [fleet] table generates it
    assert schema["then"]["if"] == {"not": {"required": ["fleet"]}}
    assert schema["then"]["then"]["required"] == ["system", "step_size", "duration"]
    assert schema["then"]["else"]["required"] == ["step_size", "duration"]
    assert "required" not in schema
    for prefix, table in tables(schema).items():
        assert table["additionalProperties"] is False, prefix
    params = schema["properties"]["parameters"]
    assert params["additionalProperties"] is False and params["propertyNames"]["description"]
    assert schema["properties"]["mission"]["additionalProperties"] is True  # checked by orchestrator.envs
    assert '"null"' not in json.dumps(schema)  # TOML has no null: a key is absent or has a value


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_validates_against_the_schema(validator, path):
    assert SHIPPED, "no shipped scenarios found"
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    errors = [e.message for e in validator.iter_errors(raw)]
    assert errors == []


@pytest.mark.parametrize("body", [
    "sead = 3\n",
    "[components.usv_1]\nenabeld = false\n",
    "[trace]\ndecimaton = 2\n",
    '[parameters]\nnoise_std = 0.5\n',       # not "component.variable"
    "seed = true\n",
    "seed = -1\n",
    'algorithm = "euler"\n',
    '[components.usv_1]\nsha256 = "abc"\n',
    '[components.usv_1]\nrole = "boat"\n',
    "[trace]\ndecimation = 0\n",
    "[components.usv_1]\ndecimation = true\n",
])
def test_what_the_loader_refuses_the_schema_refuses_too(tmp_path, validator, body):
    path = tmp_path / "t.toml"
    path.write_text(f'name = "t"\nsystem = "{ISOTHERM_SSD}"\nstep_size = 0.1\nduration = 1.0\n{body}')
    with pytest.raises(ScenarioError):
        load_scenario(path)
    assert not validator.is_valid(tomllib.loads(path.read_text()))


def test_the_schema_names_the_roles_and_algorithms_the_code_knows(schema):
    component = tables(schema)["components.usv_1."]
    assert tuple(component["properties"]["role"]["enum"]) == ROLES
    assert tuple(schema["properties"]["algorithm"]["enum"]) == ALGORITHMS


# ---- the schema's keys are the loader's -----------------------------------------------------------------


@pytest.mark.parametrize("prefix", ["", "components.usv_1.", "trace."])
def test_the_schema_keys_are_the_keys_the_loader_accepts(tmp_path, schema, prefix):
    keys = list(tables(schema)[prefix]["properties"])
    assert keys
    # a key missing from the schema would show here: the loader lists what it allows
    message = refused(nested(prefix, "zzzzzzzz", 1), tmp_path)
    assert message.endswith(f"unknown key '{prefix}zzzzzzzz'; allowed keys: {', '.join(keys)}")
    # a key the schema names but the loader refuses would show here
    for key in keys:
        try:
            resolve(nested(prefix, key, [["wrong"]]), tmp_path / "t.toml")
        except ScenarioError as exc:
            assert "unknown key" not in str(exc), str(exc)
        else:
            pytest.fail(f"{prefix}{key} = [['wrong']] was accepted")


@pytest.mark.parametrize("prefix", ["", "components.usv_1.", "trace."])
def test_every_key_is_described_by_the_text_of_its_error_message(tmp_path, schema, prefix):
    for key, node in tables(schema)[prefix]["properties"].items():
        description = node.get("description")
        assert description, f"{prefix}{key} has no description"
        message = refused(nested(prefix, key, [["wrong"]]), tmp_path)
        assert message.endswith(f"key '{prefix}{key}': expected {description}, got [['wrong']]"), message


def test_set_overrides_name_only_schema_keys(schema):
    with pytest.raises(ScenarioError) as info:
        load_scenario("isotherm-paper", {"zzzzzzzz": 1})
    allowed = str(info.value).split("allowed keys: ")[1].split(", ")
    assert allowed and set(allowed) <= set(schema["properties"])
    assert not {"parameters", "components", "mission", "trace"} & set(allowed)  # tables are set key by key


# ---- error messages: ours, never pydantic's ---------------------------------------------------------------


@pytest.mark.parametrize("change, pieces", [
    ({"seed": True}, ["key 'seed': expected a non-negative integer, got True"]),
    ({"seed": 2**31}, ["key 'seed': expected a non-negative integer, got 2147483648"]),
    ({"seed": 1.0}, ["key 'seed': expected a non-negative integer, got 1.0"]),
    ({"step_size": math.inf}, ["key 'step_size': expected a positive number of seconds, got inf"]),
    ({"duration": math.nan}, ["key 'duration': expected a positive number of seconds, at most 31622400 (366 days), "
                              "got nan"]),
    ({"duration": True}, ["key 'duration': expected a positive number of seconds, at most 31622400 (366 days), "
                          "got True"]),
    ({"name": ""}, ["key 'name': expected a name of letters, digits", "got ''"]),
    ({"name": "../../../tmp/x"}, ["key 'name': expected a name of letters, digits, '.', '_' and '-'",
                                  "it names the output files", "got '../../../tmp/x'"]),
    ({"name": "/etc/x"}, ["key 'name': expected a name of letters", "got '/etc/x'"]),
    ({"duration": 1e300}, ["key 'duration': expected a positive number of seconds, at most 31622400 (366 days)"]),
    ({"step_size": 1e-300, "duration": 1000.0}, ["key 'duration': expected a duration that step_size = 1e-300 s can "
                                                 "advance", "t + h == t"]),
    ({"step_size": 1e-6, "duration": 3e6}, ["key 'duration': expected at most 1e+09 steps of step_size = 1e-06 s"]),
    ({"trace": {"decimation": True}}, ["key 'trace.decimation': expected an integer >= 1", "got True"]),
    ({"trace": 3}, ["key 'trace': expected a table", "got 3"]),
    ({"components": {"usv_1": 3}}, ["key 'components.usv_1': expected a table", "got 3"]),
    ({"components": {"usv_1": {"aliases": {"x": 1}}}}, ["key 'components.usv_1.aliases': expected a table of our",
                                                        "got {'x': 1}"]),
    ({"components": {"usv_1": {"sha256": "g" * 64}}}, ["key 'components.usv_1.sha256': expected the FMU's SHA-256"]),
    ({"parameters": {"eddy.noise_std": [1.0]}}, ["key 'parameters.eddy.noise_std': expected a number", "got [1.0]"]),
    ({"parameters": {".noise_std": 1.0}}, ["key 'parameters..noise_std': expected \"component.variable\""]),
    ({"step_size": 0.3}, ["key 'duration': expected a whole number of step_size = 0.3 s, got 1.0"]),
    ({"sead": 1, "seed": True}, ["unknown key 'sead' (did you mean 'seed'?)"]),  # the typo first
    ({"Duration": 1.0}, ["unknown key 'Duration' (did you mean 'duration'?)"]),
])
def test_messages_name_the_key_and_what_was_expected(tmp_path, change, pieces):
    message = refused({**BASE, **change}, tmp_path)
    for piece in pieces:
        assert piece in message, f"{piece!r} not in {message!r}"


def test_a_missing_key_says_what_it_expects(tmp_path):
    message = refused({k: v for k, v in BASE.items() if k != "duration"}, tmp_path)
    assert message.endswith("missing key 'duration': expected a positive number of seconds, at most 31622400 "
                            "(366 days)")


# ---- start_time: the trace's parser decides ---------------------------------------------------------------


@pytest.mark.parametrize("text", ["2026-01-01T00:00:00Z", "2026-03-01T12:30:00.123456789Z", "2026-03-01 12:30+02:00",
                                  "2026-01-01T00:00:00", "1960-01-01T00:00:00Z", "2026-02-30T00:00:00Z", "yesterday",
                                  "2026-01-01"])
def test_start_time_is_accepted_exactly_when_the_trace_can_read_it(tmp_path, text):
    try:
        parse_start_time(text)
        readable = True
    except ValueError:
        readable = False
    if readable:
        assert load_scenario("isotherm-paper", parse_sets([f'start_time="{text}"'])).start_time == text
    else:
        message = refused({**BASE, "start_time": text}, tmp_path)
        expected = 'a UTC timestamp from 1970 on, such as "2026-01-01T00:00:00Z"'
        assert message.endswith(f"key 'start_time': expected {expected}, got {text!r}")


def test_a_file_that_extends_another_may_leave_out_what_the_base_sets(schema):
    import jsonschema

    jsonschema.validate({"extends": "rendezvous-paper", "parameters": {"eddy.noise_std": 0.0}}, schema)
    with pytest.raises(jsonschema.ValidationError, match="'system' is a required property"):
        jsonschema.validate({"parameters": {"eddy.noise_std": 0.0}}, schema)
