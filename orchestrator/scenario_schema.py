"""The declared shape of a scenario file: which keys exist, their types, and what each one expects.

One set of pydantic models validates the TOML and produces the JSON Schema (`json_schema`), and each key's
description is the "expected ..." text of its error message, so the loader, its errors and the exported
schema cannot disagree. Checks that need the system file or the FMUs live in orchestrator.scenario.
"""
from __future__ import annotations

import copy
import difflib
import functools
from collections.abc import Callable, Iterable, Mapping
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator
from pydantic.json_schema import GenerateJsonSchema, WithJsonSchema
from pydantic_core import PydanticCustomError, core_schema

from .trace import parse_start_time
from .units import UNIT_NAMES

DEFAULT_START_TIME = "2026-01-01T00:00:00Z"
TABLES = ("parameters", "components", "mission", "trace", "fleet")  # top-level keys that are tables, not --set values


# Here rather than in orchestrator.scenario (which re-exports it) so both modules raise the one class.
class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file, the key and what was expected."""


def expected_error(where: str, key: str, expected: str, got: Any = None, *, show_got: bool = True) -> ScenarioError:
    """`FILE: key 'a.b': expected WHAT, got VALUE`, the one form of every wrong-value message."""
    got_text = f", got {got!r}" if show_got else ""
    return ScenarioError(f"{where}: key '{key}': expected {expected}{got_text}")


def unknown_key_error(where: str, prefix: str, key: str, allowed: Iterable[str]) -> ScenarioError:
    """`FILE: unknown key 'PREFIXkey'` with the closest allowed key, or the list of them."""
    allowed = list(allowed)
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else f"; allowed keys: {', '.join(allowed)}"
    return ScenarioError(f"{where}: unknown key '{prefix}{key}'{hint}")


# ---- the models -------------------------------------------------------------------------------------------

# `X | None = None` below means "absent" (TOML has no null); the exported schema leaves null out.
NonEmpty = Annotated[str, Field(min_length=1)]
Seconds = Annotated[float, Field(gt=0, allow_inf_nan=False)]
# A scenario's name names its output files (out/NAME-seedN.mcap): a plain file name, never a path.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$"
SafeName = Annotated[str, Field(pattern=NAME_PATTERN)]
MAX_DURATION_S = 366 * 86400.0  # a year of simulated time: longer is a typo (an eddy lives months)
MAX_STEPS = 10**9  # the master's limit too: a billion communication steps is days of computing
Every = Annotated[int, Field(ge=1)]


def _utc_timestamp(text: str) -> str:
    parse_start_time(text)  # the trace writer reads it with this parser, so accept exactly what it accepts
    return text


class _Table(BaseModel):
    # strict: no coercion, so seed = true or enabled = 1 are refused rather than read as 1 or True
    model_config = ConfigDict(strict=True, extra="forbid")


# A unit by name, from orchestrator.units' table (the exported schema lists them as an enum).
UnitName = Annotated[Literal[UNIT_NAMES], Field(description=f"a unit name, one of {', '.join(UNIT_NAMES)}")]


class ComponentTable(_Table):
    """a table (swap, rename, pin or remove one component of the system)"""

    source: str | None = Field(None, description="a path to an .fmu, relative to the scenario")
    aliases: dict[str, str] = Field({}, description="a table of our variable name = the FMU's variable name")
    units: dict[str, UnitName] = Field(
        {}, description="a table of the FMU's variable name = its unit, for variables the FMU declares no unit for")
    model: dict[str, bool | float] = Field(
        {}, description="a table of our parameter name = the value the missions take for a parameter of the role "
                        "that the FMU has no variable for (its power model, take-off, ...), in the role's unit; the "
                        "FMU gets none of them")
    sha256: Annotated[str, Field(pattern=r"^[0-9a-fA-F]{64}$")] | None = Field(
        None, description="the FMU's SHA-256 as 64 hex digits")
    role: Literal["eddy", "usv", "uav"] | None = Field(None, description='"eddy", "usv" or "uav"')
    decimation: Every = Field(1, description="an integer >= 1 (the component steps every N communication steps)")
    enabled: bool = Field(True, description="true or false (false removes the component and its connections)")


class TraceTable(_Table):
    """a table of trace settings"""

    decimation: Every = Field(1, description="an integer >= 1 (keep every Nth step in the trace)")


class FleetTable(_Table):
    """a table (a fleet instead of a system file: N USVs and M UAVs from K mother ships round the eddy, the
    system generated by orchestrator.fleet_system and the vehicles placed on a stated pattern, seeded)"""

    usvs: Annotated[int, Field(ge=1, le=128)] = Field(description="the number of USVs, an integer from 1 to 128")
    uavs: Annotated[int, Field(ge=1, le=127)] = Field(
        description="the number of UAVs, an integer >= 1 (USVs and UAVs together at most 128: an eddy probe each)")
    ships: Annotated[int, Field(ge=1)] = Field(
        1, description="the number of mother ships, an integer from 1 to the number of UAVs (UAV j flies from ship j "
                       "mod K)")
    isotherms: Annotated[list[Annotated[float, Field(gt=0, allow_inf_nan=False)]], Field(min_length=1)] = Field(
        [0.4, 0.6, 0.8, 1.0], description="the USVs' isotherms as elliptic radii of the eddy's shape (1: the ellipse "
                                          "of its semi-axes a, b), a list of positive numbers; USV k is on isotherm k "
                                          "mod their count")
    pattern: Literal["staggered", "aligned"] = Field(
        "staggered", description='"staggered" (each isotherm\'s USVs evenly over the sector of bearings, isotherm i '
                                 'turned by i / (number of isotherms) of their spacing) or "aligned" (the same '
                                 'bearings on every isotherm)')
    bearings_deg: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)] = (
        Field([-180.0, 180.0], description="[lo, hi] with lo < hi <= lo + 360: the sector of bearings round the eddy "
                                           "centre the USVs are spread over, in degrees from the first ship's bearing"))
    jitter_deg: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.0, description="a number >= 0: each USV's bearing moved by a uniform draw in [-jitter_deg, jitter_deg] "
                         "degrees (seeded)")
    seed: Annotated[int, Field(ge=0, lt=2**31)] | None = Field(
        None, description="the placement's seed, a non-negative integer (default: the scenario's seed)")
    ship_distance_m: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        60000.0, description="a positive number: the ships' distance from the eddy centre in metres")
    ship_bearing_deg: Annotated[float, Field(allow_inf_nan=False)] = Field(
        45.0, description="a number: the first ship's bearing from the eddy centre, in degrees counter-clockwise from "
                          "east (the other ships evenly round)")
    direction: Literal["cw", "ccw", "nearest-course"] | None = Field(
        None, description='"cw", "ccw" or "nearest-course" (each USV the way round its isotherm that meets a UAV\'s '
                          'course sooner): the USVs\' mission.direction, which the file then leaves out')
    fan_deg: Annotated[float, Field(ge=0, le=90, allow_inf_nan=False)] = Field(
        20.0, description="a number from 0 to 90: a ship's UAVs head towards the eddy centre, their courses fanned "
                          "evenly over +-fan_deg degrees")


ParameterName = Annotated[str, Field(pattern=r"^[^.]+\..+$", description='"component.variable" as the parameter name')]
# A distribution table (orchestrator.families checks it and says what is wrong): drawn anew each episode.
_NUMBER_PAIR = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_DRAW = {"draw": {"type": "string", "minLength": 1,
                  "description": "a shared draw's name: keys with the same name get the same random number"}}
DISTRIBUTION_SCHEMA = {
    "description": "a distribution, drawn anew for every episode from its seed",
    "oneOf": [
        {"type": "object", "required": ["uniform"], "additionalProperties": False,
         "properties": {"uniform": {**_NUMBER_PAIR, "description": "[lo, hi], lo <= hi"}, **_DRAW}},
        {"type": "object", "required": ["normal"], "additionalProperties": False,
         "properties": {"normal": {**_NUMBER_PAIR, "description": "[mean, std], std >= 0"},
                        "clip": {**_NUMBER_PAIR, "description": "[lo, hi]: draws clipped to it"}, **_DRAW}},
        {"type": "object", "required": ["choice"], "additionalProperties": False,
         "properties": {"choice": {"type": "array", "minItems": 1,
                                   "description": "the options (a value, or a distribution table)"},
                        "weights": {"type": "array", "items": {"type": "number", "minimum": 0},
                                    "description": "one weight >= 0 per option"}, **_DRAW}},
    ],
}
Distribution = Annotated[dict[str, Any], WithJsonSchema(DISTRIBUTION_SCHEMA)]
DISTRIBUTION_TEXT = ("a distribution table ({ uniform = [lo, hi] }, { normal = [mean, std] } or "
                     "{ choice = [a, b, ...] })")
# Any TOML scalar: its type and range are checked against the FMU's variable once the system is read.
ParameterValue = Annotated[bool | int | float | str | Distribution,
                           Field(description="a number, boolean or string (checked against the FMU's variable), or "
                                             f"{DISTRIBUTION_TEXT}")]


class ScenarioFile(_Table):
    """A seaair scenario: a system (.ssd/.ssp), parameter overrides, component swaps, timing and a mission."""

    model_config = ConfigDict(title="seaair scenario")

    name: SafeName | None = Field(
        None, description="a name of letters, digits, '.', '_' and '-', starting with a letter or digit, at most "
                          "128 characters: it names the output files (default: the file's name)")
    description: str = Field("", description="a string")
    # Read by orchestrator.scenario before this model sees the file: what it validates is the merged scenario.
    extends: NonEmpty | None = Field(
        None, description="a shipped scenario's name or a path to a scenario file, relative to this one: this file "
                          "changes that scenario (its tables merged key by key; system, step_size and duration "
                          "may come from it)")
    system: NonEmpty = Field(description="a path to an .ssd or .ssp file, relative to the scenario (or a [fleet] "
                                         "table in its place)")
    seed: int = Field(0, ge=0, lt=2**31, description="a non-negative integer")
    step_size: Seconds = Field(description="a positive number of seconds")
    duration: Annotated[float, Field(gt=0, le=MAX_DURATION_S, allow_inf_nan=False)] = Field(
        description=f"a positive number of seconds, at most {MAX_DURATION_S:.0f} (366 days)")
    start_time: Annotated[str, AfterValidator(_utc_timestamp)] = Field(
        DEFAULT_START_TIME, description=f'a UTC timestamp from 1970 on, such as "{DEFAULT_START_TIME}"')
    algorithm: Literal["jacobi", "gauss-seidel"] = Field("jacobi", description='"jacobi" or "gauss-seidel"')
    parameters: dict[ParameterName, ParameterValue] = Field(
        {}, description='a table of "component.variable" = value')
    components: dict[str, ComponentTable] = Field({}, description="a table of component tables")
    mission: dict[str, Any] = Field(
        {}, description=f"a table (read by the mission's settings; a setting may be {DISTRIBUTION_TEXT})")
    trace: TraceTable = Field(TraceTable(), description="a table of trace settings")
    fleet: FleetTable | None = Field(None, description="a table (a fleet of usvs and uavs instead of a system file)")

    @field_validator("duration")
    @classmethod
    def _whole_steps(cls, duration: float, info: ValidationInfo) -> float:
        step = info.data.get("step_size")  # validated first (declared first); absent when it was refused
        if step is None:
            return duration
        if duration + step == duration:  # the clock could not advance: t + h == t
            expected = f"a duration that step_size = {step!r} s can advance (t + h == t at t = {duration!r} s)"
            raise PydanticCustomError("scenario", "{expected}", {"expected": expected})
        if duration / step > MAX_STEPS:
            expected = f"at most {MAX_STEPS:.0e} steps of step_size = {step!r} s (got {duration / step:.3g})"
            raise PydanticCustomError("scenario", "{expected}", {"expected": expected})
        if abs(duration / step - round(duration / step)) > 1e-9 * max(1.0, duration / step):
            raise PydanticCustomError("scenario", "{expected}", {"expected": f"a whole number of step_size = {step} s"})
        return duration


# ---- validation with our error messages ---------------------------------------------------------------------


def validate(raw: Mapping[str, Any], where: str, *, origin: Callable[[str], str] | None = None,
             missing_hint: str = "") -> ScenarioFile:
    """The scenario's shape checked; a mistake raises ScenarioError naming `where`, the dotted key, what the
    key expects and the value got (pydantic's own wording never reaches the user). For a scenario merged from
    several files (`extends`), `origin` names the file that wrote a dotted key, and `missing_hint` is added
    to a missing key's message (which files were looked in)."""
    try:
        return ScenarioFile.model_validate(raw)
    except ValidationError as exc:
        # an unknown key first: after a typo, the other complaints (say, a missing key) only mislead
        error = min(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        raise _translate(error, raw, where, origin, missing_hint) from None


def _translate(error: Mapping[str, Any], raw: Mapping[str, Any], where: str,
               origin: Callable[[str], str] | None = None, missing_hint: str = "") -> ScenarioError:
    loc = tuple(error["loc"])
    if error["type"] == "extra_forbidden":
        keys, table = _described(loc[:-1])
        prefix = "".join(f"{k}." for k in keys)
        return unknown_key_error(origin(prefix + str(loc[-1])) if origin else where, prefix, str(loc[-1]),
                                 table["properties"])
    keys, node = _described(loc)
    key = ".".join(keys)
    if error["type"] == "missing":
        return ScenarioError(f"{where}: missing key '{key}': expected {node['description']}{missing_hint}")
    # our own checks (type "scenario") say what they expected; pydantic's wording is never shown
    expected = error["ctx"]["expected"] if error["type"] == "scenario" else node["description"]
    return expected_error(origin(key) if origin else where, key, expected, _value_at(raw, keys),
                          show_got="[key]" not in loc)


def _described(loc: tuple[Any, ...]) -> tuple[list[str], dict[str, Any]]:
    """The dotted key and schema node an error at pydantic's `loc` is reported on: the deepest node along it
    with a description (an error inside `aliases` is about `aliases`; union member names in `loc` drop out)."""
    node, keys = _schema(), []
    found = (keys, node)
    for i, part in enumerate(loc):
        if loc[i + 1:i + 2] == ("[key]",):  # the key itself is wrong (a parameter name without a dot)
            return keys + [str(part)], node["propertyNames"]
        child = (node.get("properties", {}).get(part) or next(iter(node.get("patternProperties", {}).values()), None)
                 or node.get("additionalProperties"))
        if not isinstance(child, dict):
            break
        node, keys = child, keys + [str(part)]
        if "description" in node:
            found = (keys, node)
    return found


def _value_at(raw: Mapping[str, Any], keys: list[str]) -> Any:
    value: Any = raw
    for k in keys:
        value = value.get(k) if isinstance(value, Mapping) else None
    return value


# ---- JSON Schema ------------------------------------------------------------------------------------------


class _TomlJsonSchema(GenerateJsonSchema):
    """pydantic's JSON Schema, adjusted to what the loader accepts from TOML."""

    def nullable_schema(self, schema: core_schema.NullableSchema) -> dict[str, Any]:
        return self.generate_inner(schema["schema"])  # None only stands for an absent key

    def default_schema(self, schema: core_schema.WithDefaultSchema) -> dict[str, Any]:
        out = super().default_schema(schema)
        if "default" in out and out["default"] is None:
            del out["default"]
        return out

    def dict_schema(self, schema: core_schema.DictSchema) -> dict[str, Any]:
        out = super().dict_schema(schema)
        if "patternProperties" in out:
            out["additionalProperties"] = False  # the loader refuses a key that does not match the pattern
        return out

    def field_title_should_be_set(self, schema: Any) -> bool:
        return False  # titles would only repeat the key


def _inline(node: Any, defs: Mapping[str, Any]) -> Any:
    """Replace every $ref with its definition (the models are not recursive), so one reads the schema top down."""
    if isinstance(node, dict):
        if "$ref" in node:
            target = defs[node["$ref"].rsplit("/", 1)[-1]]
            node = {**target, **{k: v for k, v in node.items() if k != "$ref"}}
        return {k: _inline(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


@functools.cache
def _schema() -> dict[str, Any]:
    schema = ScenarioFile.model_json_schema(schema_generator=_TomlJsonSchema)
    defs = schema.pop("$defs", {})
    schema = _inline(schema, defs)
    # A file that extends another may leave what the base sets: required only where nothing is extended.
    required = schema.pop("required", [])
    schema["if"] = {"not": {"required": ["extends"]}}
    # ... and a file with a [fleet] table may leave out the system, which the table generates
    schema["then"] = {"if": {"not": {"required": ["fleet"]}}, "then": {"required": required},
                      "else": {"required": [k for k in required if k != "system"]}}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


def json_schema() -> dict[str, Any]:
    """The scenario file's JSON Schema (draft 2020-12): every key, its type and what it expects."""
    return copy.deepcopy(_schema())


__all__ = ["DEFAULT_START_TIME", "TABLES", "ComponentTable", "FleetTable", "ScenarioError", "ScenarioFile",
           "TraceTable", "expected_error", "json_schema", "unknown_key_error", "validate"]
