"""The mission envs' own state: one typed record per USV (and one for the UAV), every attribute declared in
`__init__` (reset and step add none), a reset that leaves nothing of the last episode, and FMU parameters
read from the scenario or the model description, with a clear error where neither gives one."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import PARTNER_ALIASES, SCENARIOS

from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.base import UsvState
from seaair.orchestrator.envs.isotherm import IsothermEnv, IsothermUsv
from seaair.orchestrator.envs.rendezvous import RendezvousEnv, RendezvousUsv, UavState
from seaair.orchestrator.fmu import describe
from seaair.orchestrator.scenario import ScenarioError, load_scenario

# (scenario, duration [s], mission settings): both missions, the estimators, the paper variants, `back`
VARIANTS = [
    ("isotherm-paper", 20.0, {}),
    ("isotherm-paper", 20.0, {"estimator": "compass", "observation": "paper", "reward": "paper", "back": True,
                              "back_patience": 1}),
    ("isotherm-eddy", 600.0, {"start_jitter_m": 50.0, "precision": 0.5, "approach": 1.0}),
    ("rendezvous-paper", 1800.0, {"control_period": 300.0, "launch_time": 0.0}),
    ("rendezvous-paper", 1800.0, {"control_period": 300.0, "launch_time": 0.0, "comms": "ideal",
                                  "estimator": "compass", "reward": "paper-local", "observation": "paper"}),
]
IDS = [f"{name}-{i}" for i, (name, _, _) in enumerate(VARIANTS)]


def env_of(name: str, duration: float, mission: dict[str, Any]):
    return make(load_scenario(name, {"duration": duration}), **mission)


def random_actions(env, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def plain(x: Any) -> Any:
    """A record's content as plain data (nested objects, slots included), for comparing two records."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return ("array", x.tolist())
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    if hasattr(x, "__dict__"):
        return {"type": type(x).__name__, **{k: plain(v) for k, v in vars(x).items()}}
    return x


@pytest.mark.parametrize("name,duration,mission", VARIANTS, ids=IDS)
def test_reset_and_step_add_no_attributes(name, duration, mission):
    env = env_of(name, duration, mission)
    declared = set(vars(env))
    rng = np.random.default_rng(0)
    for seed in (1, 2):
        env.reset(seed=seed)
        assert set(vars(env)) == declared, f"reset added {set(vars(env)) - declared}"
        while env.agents:
            env.step(random_actions(env, rng))
            assert set(vars(env)) == declared, f"step added {set(vars(env)) - declared}"
    env.close()


@pytest.mark.parametrize("name,duration,mission", VARIANTS, ids=IDS)
def test_each_usv_is_one_record_of_the_mission_type(name, duration, mission):
    env = env_of(name, duration, mission)
    record = IsothermUsv if isinstance(env, IsothermEnv) else RendezvousUsv
    for when in ("init", "reset"):
        assert list(env.vehicles) == env.usvs, when
        for u, v in env.vehicles.items():
            assert type(v) is record and isinstance(v, UsvState) and v.name == u, (when, u)
            assert not hasattr(v, "__dict__"), "records are slots dataclasses: a typo cannot add a field"
        if isinstance(env, RendezvousEnv):
            assert type(env.aircraft) is UavState and not hasattr(env.aircraft, "__dict__")
        env.reset(seed=3)
    # the per-agent views read the records
    assert env.T_target == {u: v.T_target for u, v in env.vehicles.items()}
    assert all(env.paths[u] is v.path for u, v in env.vehicles.items())
    env.close()


@pytest.mark.parametrize("name,duration,mission", VARIANTS, ids=IDS)
def test_reset_leaves_nothing_of_the_last_episode(name, duration, mission):
    """A reset after a whole episode gives the records a fresh env has after the same reset."""
    used, fresh = env_of(name, duration, mission), env_of(name, duration, mission)
    rng = np.random.default_rng(1)
    used.reset(seed=4)
    while used.agents:
        used.step(random_actions(used, rng))
    used.reset(seed=5)
    fresh.reset(seed=5)
    for u in used.usvs:
        assert plain(used.vehicles[u]) == plain(fresh.vehicles[u]), u
    if isinstance(used, RendezvousEnv):
        assert plain(used.aircraft) == plain(fresh.aircraft)
    used.close()
    fresh.close()


# ---- parameters: the scenario's value, else the FMU's start value, else a clear error ------------------


def scenario_file(tmp_path: Path, shipped: str, tables: str = "", parameters: str = "",
                  drop: tuple[str, ...] = ()) -> Path:
    """A shipped scenario with its system as an absolute path, more [parameters] (and `drop`ped lines), and
    more tables at the end."""
    text = (SCENARIOS / f"{shipped}.toml").read_text(encoding="utf-8")
    system = next(line for line in text.splitlines() if line.startswith("system = "))
    absolute = SCENARIOS / json.loads(system.split("=", 1)[1].strip())
    text = text.replace(system, f"system = {json.dumps(str(absolute))}")
    text = text.replace("[parameters]\n", f"[parameters]\n{parameters}\n", 1)
    for line in drop:
        assert line in text
        text = text.replace(line, "")
    path = tmp_path / f"{shipped}-variant.toml"
    path.write_text(text + "\n" + tables, encoding="utf-8")
    return path


def test_limits_and_start_speed_come_from_the_scenario_else_the_fmu(tmp_path):
    scenario = load_scenario(scenario_file(tmp_path, "rendezvous-paper", parameters='"usv_1.U_max" = 2.0'))
    env = make(scenario)
    usv_vars = describe(scenario.component("usv_0").path).variables
    uav_vars = describe(scenario.component("uav_0").path).variables
    start = {n: usv_vars[n].start for n in ("U_min", "U_max", "U0", "r_max")}
    assert env.vehicles["usv_0"].U_limits == (start["U_min"], start["U_max"])
    assert env.vehicles["usv_1"].U_limits == (start["U_min"], 2.0)
    assert all(v.U0 == start["U0"] and v.r_max == start["r_max"] for v in env.vehicles.values())
    assert env.V_limits == (uav_vars["V_min"].start, uav_vars["V_max"].start)
    assert env.E_bat == uav_vars["E_bat"].start
    env.close()


def test_an_alias_to_a_parameter_the_fmu_lacks_is_refused_when_the_scenario_loads(tmp_path):
    # the FMU has no "yaw_limit": refused before any env is built, naming the alias and the FMU's names
    file = scenario_file(tmp_path, "isotherm-paper", '[components.usv_0]\naliases = { r_max = "yaw_limit" }\n',
                         drop=('"usv_0.r_max" = 1.2',))
    with pytest.raises(ScenarioError) as err:
        load_scenario(file)
    msg = str(err.value)
    assert str(file) in msg and "yaw_limit" in msg and "USV.fmu" in msg


def _without(monkeypatch, component: str, name: str) -> None:
    """Make one parameter look like a partner FMU that has neither a scenario value nor a start value."""
    from seaair.orchestrator.scenario import Scenario

    real = Scenario.parameter

    def parameter(self, comp, var, fallback=None):
        return fallback if (comp, var) == (component, name) else real(self, comp, var, fallback)

    monkeypatch.setattr(Scenario, "parameter", parameter)


def test_a_usv_without_a_yaw_rate_limit_is_refused_by_name(monkeypatch):
    _without(monkeypatch, "usv_0", "r_max")
    with pytest.raises(ScenarioError) as err:
        make(load_scenario("isotherm-paper"))
    msg = str(err.value)
    assert "component usv_0 (USV.fmu): no value for parameter 'r_max'" in msg
    assert "yaw rate" in msg and '"usv_0.r_max"' in msg


def test_a_partner_usv_without_the_mission_parameters_is_refused_by_name(tmp_path, partner_usv_fmu):
    aliases = ", ".join(f"{k} = {json.dumps(v)}" for k, v in PARTNER_ALIASES.items())
    lines = [f"system = {json.dumps(str(SCENARIOS / 'systems' / 'isotherm.ssd'))}", "step_size = 0.5",
             "duration = 20.0", "[parameters]", '"usv_0.east0" = 0.22', '"usv_0.north0" = 0.02',
             "[components.usv_0]", f"source = {json.dumps(str(partner_usv_fmu))}", f"aliases = {{ {aliases} }}",
             "[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false",
             "[mission]", "sample_rate = 2.0"]
    file = tmp_path / "partner.toml"
    file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as err:
        make(load_scenario(file))
    msg = str(err.value)  # all it lacks, in one refusal
    assert msg.startswith(f"{file}: 2 parameters that the mission needs have no value")
    for name in ("r_max", "U0"):
        assert f"component usv_0 (PartnerUSV.fmu): no value for parameter '{name}'" in msg


def test_a_uav_without_its_battery_capacity_is_refused_by_name(monkeypatch):
    _without(monkeypatch, "uav_0", "E_bat")
    with pytest.raises(ScenarioError, match=r"component uav_0 \(UAV.fmu\): no value for parameter 'E_bat', which "
                                            r"the mission needs \(its battery capacity"):
        make(load_scenario("rendezvous-paper"))


def test_what_only_the_plan_needs_is_required_only_by_the_plan(monkeypatch):
    _without(monkeypatch, "uav_0", "t_vtol")
    env = make(load_scenario("rendezvous-paper", {"duration": 600.0}))
    env.reset(seed=0)  # the mission itself runs
    with pytest.raises(ScenarioError, match=r"component uav_0 \(UAV.fmu\): no value for parameter 't_vtol'"):
        env.plan()
    env.close()
