"""orchestrator.envs.settings: every mistake in a scenario's [mission] block (or in make()'s overrides) is
refused with a ScenarioError naming the file, the key `mission.X` and what was expected."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from conftest import SCENARIOS

from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.settings import IsothermSettings, RendezvousSettings, parse_settings
from seaair.orchestrator.scenario import ScenarioError, load_scenario

SYSTEMS = {"isotherm": (SCENARIOS / "systems" / "isotherm.ssd").as_posix(),
           "rendezvous": (SCENARIOS / "systems" / "rendezvous.ssd").as_posix()}
STEP = {"isotherm": 0.1, "rendezvous": 1.0}


def toml_value(v) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return json.dumps(v)  # strings, numbers, booleans and lists read the same in TOML


def mission_file(tmp_path: Path, kind: str, mission: dict) -> Path:
    """A scenario on the shipped system of `kind` (three USVs) with this [mission] block."""
    lines = ['name = "t"', f'system = "{SYSTEMS[kind]}"', f"step_size = {STEP[kind]}", "duration = 10.0", "",
             "[mission]", f'kind = "{kind}"']
    lines += [f"{k} = {toml_value(v)}" for k, v in mission.items()]
    path = tmp_path / "t.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def refused(target, *pieces: str, **overrides) -> str:
    """make() must fail with a ScenarioError naming the scenario file and every piece given."""
    with pytest.raises(ScenarioError) as info:
        make(target, **overrides)
    message = str(info.value)
    path = target if isinstance(target, Path) else SCENARIOS / f"{target}.toml"
    assert str(path) in message, message
    for piece in pieces:
        assert piece in message, f"{piece!r} not in {message!r}"
    return message


# ---- unknown keys -----------------------------------------------------------------------------------


@pytest.mark.parametrize("kind,key,hint", [
    ("isotherm", "contrl_period", "did you mean 'control_period'?"),
    ("isotherm", "sample_rat", "did you mean 'sample_rate'?"),
    ("isotherm", "lookahead", "did you mean 'lookahead_m'?"),
    ("rendezvous", "beidou_perod", "did you mean 'beidou_period'?"),
    ("rendezvous", "lamda1", "did you mean 'lambda1'?"),
    ("isotherm", "zzz", "allowed keys: kind, control_period, sample_rate"),
])
def test_unknown_key_suggests_the_right_one(tmp_path, kind, key, hint):
    refused(mission_file(tmp_path, kind, {key: 1.0}), f"unknown key 'mission.{key}'", hint)


@pytest.mark.parametrize("kind,key,value", [
    ("isotherm", "comms", "ideal"),        # mission 2 only
    ("isotherm", "d_max", 5000.0),
    ("rendezvous", "back", True),          # mission 1 only
    ("rendezvous", "K_goal", 0.1),
])
def test_keys_of_the_other_mission_are_unknown(tmp_path, kind, key, value):
    refused(mission_file(tmp_path, kind, {key: value}), f"unknown key 'mission.{key}'")


def test_overrides_are_checked_like_the_file():
    """make()'s keyword overrides and load_scenario's `mission.KEY` overrides name the shipped file."""
    refused("isotherm-paper", "unknown key 'mission.rewrd'", "did you mean 'reward'?", rewrd="paper")
    refused("rendezvous-paper", "key 'mission.comms'", 'expected "ideal" or "beidou", got \'radio\'', comms="radio")
    sc = load_scenario("isotherm-paper", {"mission.observaton": "paper"})
    with pytest.raises(ScenarioError, match=r"isotherm-paper\.toml: unknown key 'mission\.observaton' "
                                            r"\(did you mean 'observation'\?\)"):
        make(sc)


# ---- wrong types and values -------------------------------------------------------------------------


@pytest.mark.parametrize("kind,key,value,expected", [
    ("isotherm", "kind", "hover", 'expected "isotherm", "rendezvous" or "fleet", got \'hover\''),
    ("isotherm", "kind", ["isotherm"], 'expected "isotherm", "rendezvous" or "fleet", got [\'isotherm\']'),
    ("isotherm", "kind", 1, 'expected "isotherm", "rendezvous" or "fleet", got 1'),
    ("isotherm", "control_period", "fast", "expected the decision period in seconds, a multiple of step_size, "
                                           "got 'fast'"),
    ("isotherm", "control_period", 0.0, "expected the decision period in seconds"),
    ("isotherm", "control_period", True, "expected the decision period in seconds"),
    ("isotherm", "control_period", math.nan, "expected the decision period in seconds"),
    ("isotherm", "sample_rate", -10.0, "expected sensor samples per second (at most 1 / step_size), got -10.0"),
    ("isotherm", "T_target", "stat", 'expected the target isotherm in degC, "start"'),
    ("isotherm", "T_target", [10.0, "x", 9.0], "expected the target isotherm in degC"),
    ("isotherm", "T_target", [], "expected the target isotherm in degC"),
    ("isotherm", "direction", "left", 'expected "ccw" or "cw", or one per USV, got \'left\''),
    ("isotherm", "direction", ["cw", "up", "ccw"], 'expected "ccw" or "cw", or one per USV'),
    ("isotherm", "polarity", "hot", 'expected "warm" (core warmer than the edge) or "cold"'),
    ("isotherm", "heading_range_deg", 200.0, "expected the largest heading change per decision in degrees"),
    ("isotherm", "T_scale", 0.0, "expected the temperature scale of the observations in degC, got 0.0"),
    ("isotherm", "filter_tau", True, "expected time constant of the onboard temperature filter"),
    ("isotherm", "tolerance_m", -5.0, "expected cross-track distance counted as on the isotherm"),
    ("isotherm", "start_jitter_m", -1.0, "expected random offset of the USVs' start positions"),
    ("isotherm", "observation", "full", 'expected "onboard" or "paper", got \'full\''),
    ("isotherm", "reward", "paper-local", 'expected "shaped" or "paper", got \'paper-local\''),
    ("isotherm", "w1", "half", "expected the paper's reward coefficient w1 (Table 2), got 'half'"),
    ("isotherm", "K_goal", 0.0, "expected the paper's arrival threshold"),
    ("isotherm", "T_range", [15.0, 10.0], "expected [T_low, T_high] in degC"),
    ("isotherm", "T_range", [10.0], "expected [T_low, T_high] in degC"),
    ("isotherm", "lookahead_m", -1.0, "expected line-of-sight lookahead"),
    ("isotherm", "back", "yes", "expected true or false: the paper's `back` action, got 'yes'"),
    ("isotherm", "back_patience", 2.5, "expected decisions below back_threshold before steering back, got 2.5"),
    ("isotherm", "back_patience", 0, "expected decisions below back_threshold"),
    ("isotherm", "lost_m", -1.0, "expected end the episode for a USV farther than this"),
    ("rendezvous", "observation", "onboard", 'expected "full" (eq. 33 plus own state), "paper" (eq. 33) or '
                                             '"mission" (full plus the plan\'s launch time, battery, radio range'),
    ("rendezvous", "reward", "paper_local", 'expected "shaped", "paper" (eq. 37, shared) or "paper-local"'),
    ("rendezvous", "comms", "radio", 'expected "ideal" or "beidou", got \'radio\''),
    ("rendezvous", "beidou_period", 0.0, "expected seconds between one agent's BeiDou short messages"),
    ("rendezvous", "beidou_bytes", 100, "expected bytes a BeiDou short message may carry (20 to 70), got 100"),
    ("rendezvous", "beidou_bytes", 19, "expected bytes a BeiDou short message may carry (20 to 70)"),
    ("rendezvous", "beidou_bytes", 40.0, "expected bytes a BeiDou short message may carry (20 to 70)"),
    ("rendezvous", "d_max", 0.0, "expected radio range between the UAV and a USV in metres"),
    ("rendezvous", "link_rate", "fast", "expected radio link rate in bit/s"),
    ("rendezvous", "data_volume", -1.0, "expected data volume each USV holds, in bytes"),
    ("rendezvous", "launch_time", -5.0, "expected when the UAV takes off, in seconds"),
    ("rendezvous", "lambda2", "x", "expected the paper's speed-change coefficient (Table 4)"),
    ("rendezvous", "speed_penalty", -0.1, "expected shaped reward: penalty per unit change"),
])
def test_wrong_values_are_refused(tmp_path, kind, key, value, expected):
    if key == "kind":
        path = mission_file(tmp_path, kind, {})
        path.write_text(path.read_text().replace(f'kind = "{kind}"', f"kind = {toml_value(value)}"))
    else:
        path = mission_file(tmp_path, kind, {key: value})
    refused(path, f"key 'mission.{key}'", expected)


# ---- checks against the scenario --------------------------------------------------------------------


@pytest.mark.parametrize("kind,period", [("isotherm", 0.15), ("isotherm", 0.05), ("rendezvous", 2.5),
                                         ("rendezvous", 0.5)])
def test_control_period_must_be_a_multiple_of_step_size(tmp_path, kind, period):
    refused(mission_file(tmp_path, kind, {"control_period": period}), "key 'mission.control_period'",
            f"expected a multiple of step_size = {STEP[kind]} s, got {period}")


@pytest.mark.parametrize("period", [0.3, 0.7, 2.1])
def test_control_period_multiples_survive_rounding(tmp_path, period):
    """0.3 / 0.1 is 2.9999999999999996 in floating point: still three steps."""
    env = make(mission_file(tmp_path, "isotherm", {"control_period": period}))
    assert env.steps_per_decision == round(period / 0.1)


@pytest.mark.parametrize("kind,rate", [("isotherm", 20.0), ("isotherm", 10.5), ("rendezvous", 2.0)])
def test_sample_rate_at_most_once_a_step(tmp_path, kind, rate):
    refused(mission_file(tmp_path, kind, {"sample_rate": rate}), "key 'mission.sample_rate'",
            f"expected at most 1 / step_size = {1 / STEP[kind]:g} Hz, got {rate}")


@pytest.mark.parametrize("kind,key,value", [
    ("isotherm", "direction", ["cw", "ccw"]),
    ("isotherm", "T_target", [19.0, 18.0, 17.0, 16.0]),
    ("rendezvous", "direction", ["cw"] * 4),
    ("rendezvous", "T_target", ["start", 10.5]),
])
def test_per_usv_list_of_the_wrong_length(tmp_path, kind, key, value):
    refused(mission_file(tmp_path, kind, {key: value}), f"key 'mission.{key}'",
            f"expected one value or 3 values (one per USV), got {len(value)}")


def test_per_usv_list_on_a_one_usv_scenario():
    refused("isotherm-paper", "key 'mission.direction'", "expected one value or 1 values (one per USV), got 2",
            direction=["cw", "ccw"])


# ---- what is accepted -------------------------------------------------------------------------------


def test_defaults_and_good_values(tmp_path):
    iso = parse_settings(load_scenario(mission_file(tmp_path, "isotherm", {})))
    assert isinstance(iso, IsothermSettings)
    assert (iso.control_period, iso.sample_rate, iso.observation, iso.reward) == (1.0, 10.0, "onboard", "shaped")
    assert (iso.w1, iso.w2, iso.r_arrive, iso.heading_range_deg) == (0.5, 0.5, 1.0, 60.0)  # the paper's
    rdv = parse_settings(load_scenario(mission_file(tmp_path, "rendezvous", {})))
    assert isinstance(rdv, RendezvousSettings)
    assert (rdv.control_period, rdv.comms, rdv.beidou_period, rdv.beidou_bytes) == (300.0, "beidou", 600.0, 70)
    assert (rdv.lambda1, rdv.lambda2) == (0.5, 0.5)
    env = make(mission_file(tmp_path, "isotherm", {
        "direction": ["cw", "ccw", "cw"], "T_target": [19.0, "start", 12.5], "T_range": [5.0, 20.0],
        "back": True, "back_patience": 3, "observation": "paper", "reward": "paper", "control_period": 0.5,
        "sample_rate": 2.0}))
    assert env.direction == {"usv_0": -1, "usv_1": 1, "usv_2": -1}
    assert env.targets_setting == {"usv_0": 19.0, "usv_1": "start", "usv_2": 12.5}
    assert (env.steps_per_decision, env.sample_every) == (5, 5)
    env2 = make("rendezvous-paper", comms="ideal", beidou_bytes=20, reward="paper-local", d_max=1.0e4)
    assert env2.settings.comms == "ideal" and env2.settings.d_max == 1.0e4
