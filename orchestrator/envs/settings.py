"""Mission settings: the scenario's [mission] block, validated, with the paper's variants beside ours (README.md).

Each setting has a default, a check and a sentence saying what it expects, so a malformed mission block
gets an error naming the file, the key and what was expected (like the rest of the scenario).

A scenario family may give a setting as a distribution (orchestrator.families), drawn anew for every
episode (`episode_settings`), except the settings that shape the spaces and the decisions (FIXED): an env's
observation and action spaces stay the same from episode to episode.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from ..families import Distribution, is_distribution, parse_distribution
from ..scenario import Scenario, ScenarioError

# settings a family cannot draw per episode, and why
FIXED = {"kind": "it is the mission", "observation": "it shapes the observation space",
         "estimator": "it shapes the observation space", "control_period": "it is the decision period",
         "sample_rate": "it sets the sensor sampling", "k_usvs": "it shapes the observation space",
         "k_uavs": "it shapes the observation space"}

# Settings of the world and the task, not of the controller. A policy trained with one of them set (`seaair train
# --set mission.d_max=...`, a training distribution) acts wherever it runs with the scenario's own, while its
# observation, sensing, action range and reward settings travel with it.
WORLD = frozenset({"kind", "T_target", "direction", "polarity", "tolerance_m", "lost_mean_m", "start_jitter_m",
                   "lost_m", "comms", "beidou_period", "beidou_loss", "beidou_delay", "beidou_bytes", "d_max",
                   "link_rate", "data_volume", "launch_time", "launch_hold_max", "battery_reserve", "separation_m"})


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pos(v: Any) -> bool:
    return _num(v) and v > 0


def _nonneg(v: Any) -> bool:
    return _num(v) and v >= 0


def _int_pos(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _choice(*options: str) -> Callable[[Any], bool]:
    return lambda v: v in options


def _per_agent(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: check(v) or (isinstance(v, list) and len(v) > 0 and all(check(x) for x in v))


def _target(v: Any) -> bool:
    return _num(v) or v == "start"


def setting(default: Any, check: Callable[[Any], bool], expected: str) -> Any:
    return field(default=default, metadata={"check": check, "expected": expected})


@dataclass
class CommonSettings:
    kind: str = setting("isotherm", _choice("isotherm", "rendezvous", "fleet"), '"isotherm", "rendezvous" or "fleet"')
    control_period: float = setting(1.0, _pos, "the decision period in seconds, a multiple of step_size")
    sample_rate: float = setting(10.0, _pos, "sensor samples per second (at most 1 / step_size)")
    T_target: Any = setting("start", _per_agent(_target),
                            'the target isotherm in degC, "start" (the true temperature at the start), or one per USV')
    direction: Any = setting("ccw", _per_agent(_choice("ccw", "cw")), '"ccw" or "cw", or one per USV')
    polarity: str = setting("warm", _choice("warm", "cold"), '"warm" (core warmer than the edge) or "cold"')
    heading_range_deg: float = setting(60.0, lambda v: _num(v) and 0 < v <= 180,
                                       "the largest heading change per decision in degrees (the paper: 60)")
    T_scale: float = setting(1.0, _pos, "the temperature scale of the observations in degC")
    filter_tau: float = setting(5.0, _pos, "time constant of the onboard temperature filter in seconds")
    estimator: str = setting("alpha-beta", _choice("alpha-beta", "compass"),
                             '"alpha-beta" (thermometer only, filter_tau) or "compass" (a Kalman filter that also '
                             "reads the vehicle's heading)")
    ekf_q: float = setting(0.03, _pos, "compass filter: process noise of the temperature rate (dimensionless)")
    ekf_q_omega: float = setting(0.03, _pos, "compass filter: process noise of the gradient's turn rate "
                                 "(dimensionless)")
    tolerance_m: float = setting(10.0, _pos, "cross-track distance counted as on the isotherm, in metres")
    lost_mean_m: float = setting(10.0, _pos, "a USV whose mean cross-track distance over the episode exceeds this has "
                                 "lost its isotherm (the metric lost_frac), in metres")
    start_jitter_m: float = setting(0.0, _nonneg, "random offset of the USVs' start positions per episode, in metres")


@dataclass
class IsothermSettings(CommonSettings):
    observation: str = setting("onboard", _choice("onboard", "paper"), '"onboard" or "paper"')
    reward: str = setting("shaped", _choice("shaped", "paper"), '"shaped" or "paper"')
    w1: float = setting(0.5, _num, "the paper's reward coefficient w1 (Table 2)")
    w2: float = setting(0.5, _num, "the paper's penalty coefficient w2 (Table 2)")
    r_arrive: float = setting(1.0, _num, "the paper's arrival reward")
    K_goal: float = setting(0.1, _pos, "the paper's arrival threshold |T - T_target| in degC")
    T_range: Any = setting(None, lambda v: v is None or (isinstance(v, list) and len(v) == 2 and all(map(_num, v))
                                                         and v[0] < v[1]),
                           "[T_low, T_high] in degC for the paper's normalized temperature K (default T_target -/+ 5)")
    lookahead_m: float = setting(0.0, _nonneg,
                                 "line-of-sight lookahead of the paper's angle to the target trajectory, in metres "
                                 "(0: five times tolerance_m)")
    back: bool = setting(False, lambda v: isinstance(v, bool), "true or false: the paper's `back` action")
    back_patience: int = setting(10, _int_pos, "decisions below back_threshold before steering back")
    back_threshold: float = setting(0.0, _num, "reward below which a decision counts towards `back`")
    lost_m: float = setting(0.0, _nonneg, "end the episode for a USV farther than this from its isotherm (0: never)")
    precision: float = setting(1.0, lambda v: _num(v) and 0 < v <= 1,
                               "shaped reward: the fine cross-track scale as a fraction of tolerance_m, in (0, 1] "
                               "(1: one scale, tolerance_m)")
    track_penalty: float = setting(0.05, _nonneg, "shaped reward: weight of the cross-track penalty "
                                   "min(|e| / tolerance_m, 10) per decision")
    approach: float = setting(0.0, _nonneg, "shaped reward: weight of the approach term (the decision's reduction of "
                              "the cross-track distance per nominal distance sailed) away from the isotherm (0: none)")
    fine_T: float = setting(0.05, lambda v: _num(v) and 0 < v <= 1,
                            "onboard observation: the fine temperature scale as a fraction of T_scale, in (0, 1]")


@dataclass
class RendezvousSettings(CommonSettings):
    control_period: float = setting(300.0, _pos, "the decision period in seconds, a multiple of step_size")
    sample_rate: float = setting(1.0, _pos, "sensor samples per second (at most 1 / step_size)")
    observation: str = setting("full", _choice("full", "paper", "mission"),
                               '"full" (eq. 33 plus own state), "paper" (eq. 33) or "mission" (full plus the plan\'s '
                               'launch time, battery, radio range and BeiDou period)')
    reward: str = setting("shaped", _choice("shaped", "paper", "paper-local"),
                          '"shaped", "paper" (eq. 37, shared) or "paper-local" (eqs. 35-36, per agent)')
    lambda1: float = setting(0.5, _num, "the paper's distance coefficient (Table 4)")
    lambda2: float = setting(0.5, _num, "the paper's speed-change coefficient (Table 4)")
    comms: str = setting("beidou", _choice("ideal", "beidou"), '"ideal" or "beidou"')
    beidou_period: float = setting(600.0, _pos, "seconds between one agent's BeiDou short messages")
    beidou_loss: float = setting(0.0, lambda v: _num(v) and 0 <= v < 1,
                                 "probability that a BeiDou message to one receiver is lost, in [0, 1)")
    beidou_delay: float = setting(0.0, _nonneg, "seconds from sending a BeiDou message to its arrival")
    beidou_bytes: int = setting(70, lambda v: isinstance(v, int) and 20 <= v <= 70,
                                "bytes a BeiDou short message may carry (20 to 70)")
    d_max: float = setting(5000.0, _pos, "radio range between the UAV and a USV in metres")
    link_rate: float = setting(2.0e6, _pos, "radio link rate in bit/s")
    data_volume: float = setting(50.0e6, _pos, "data volume each USV holds, in bytes")
    launch_time: float = setting(3600.0, _nonneg, "when the UAV takes off, in seconds (the earliest, when its "
                                 "flight plan holds it: launch_hold_max)")
    launch_hold_max: float = setting(86400.0, _nonneg,
                                     "how long past launch_time the UAV's flight plan may hold its take-off, in "
                                     "seconds (RendezvousEnv.hold_launch; 0: it takes off at launch_time)")
    battery_reserve: Any = setting(0.1, lambda v: v is False or _nonneg(v),
                                   "the UAV's battery reserve as a margin: it turns home, at best-range speed, once "
                                   "the energy left is no more than the way home at best-range speed times 1 + the "
                                   "margin plus the landing (0.1: 10 %); false: no reserve rule")
    d_scale: float = setting(50000.0, _pos, "distance scale of the observations in metres")
    speed_penalty: float = setting(0.1, _nonneg, "shaped reward: penalty per unit change of the UAV speed action")
    home_energy: bool = setting(True, lambda v: isinstance(v, bool),
                                "shaped reward: true to charge the UAV's energy as used plus what the way home from "
                                "where it is takes at best-range speed (a potential: the episode's sum is the same, "
                                "the cost of flying out comes at once), false for the energy used alone")
    crash_penalty: float = setting(20.0, _nonneg, "shaped reward: penalty when the UAV's battery empties in flight")
    energy_weight: float = setting(10.0, _nonneg, "shaped reward: penalty for using the UAV's whole battery "
                                   "(charged in proportion to the energy)")
    efficiency_weight: float = setting(0.0, _nonneg, "shaped reward: penalty for the UAV's cruise energy beyond what "
                                       "the same distance takes at best-range speed, per battery capacity (0: none)")
    approach_weight: float = setting(10.0, _nonneg, "shaped reward: weight of the approach term, each unread USV's "
                                     "progress towards the UAV's course per d_scale (a potential; 0: none)")


@dataclass
class FleetSettings(RendezvousSettings):
    """Mission 2 for fleets (orchestrator.envs.fleet): N USVs, M UAVs, one eddy; what differs from one UAV's."""

    observation: str = setting("fleet", _choice("fleet"), '"fleet" (own state, the k nearest USVs and UAVs known '
                               "from messages, mean-field summaries: a size independent of N and M)")
    reward: str = setting("shaped", _choice("shaped"), '"shaped" (shared by all agents)')
    launch_time: Any = setting(3600.0, _per_agent(_nonneg),
                               "the earliest a UAV takes off (when its action releases it), in seconds: one time for "
                               "all UAVs or one per UAV")
    k_usvs: int = setting(4, _int_pos, "the observation's nearest unread USVs (known from messages), a count >= 1")
    k_uavs: int = setting(2, _int_pos, "the observation's nearest UAVs (known from messages), a count >= 1")
    separation_m: float = setting(200.0, _pos, "horizontal separation of two airborne UAVs below which they count "
                                  "as a near miss, in metres")
    near_miss_penalty: float = setting(5.0, _nonneg, "shaped reward: penalty per near miss of two UAVs")


SETTINGS_OF_KIND = {"isotherm": IsothermSettings, "rendezvous": RendezvousSettings, "fleet": FleetSettings}


def _where(scenario: Scenario, key: str | None = None) -> str:
    """The file that wrote `mission.KEY` (a scenario it extends, perhaps), else the scenario's."""
    if key is not None and f"mission.{key}" in scenario.origins:
        return scenario.origins[f"mission.{key}"]
    return str(scenario.path) if scenario.path else "<scenario>"


def mission_family(scenario: Scenario, overrides: Mapping[str, Any] | None = None) -> dict[str, Distribution]:
    """The mission settings drawn per episode, by setting name: the scenario's distributions that `overrides`
    do not replace, and the distribution tables among `overrides`."""
    overrides = overrides or {}
    out = {k.removeprefix("mission."): d for k, d in scenario.family.items()
           if k.startswith("mission.") and k.removeprefix("mission.") not in overrides}
    for key, value in overrides.items():
        if is_distribution(value):
            out[key] = parse_distribution(value, f"mission.{key}", f"{_where(scenario)} (override {key}=...)")
    return out


def parse_settings(scenario: Scenario, overrides: Mapping[str, Any] | None = None):
    """The scenario's mission block (plus overrides) as validated settings of the mission's kind; a setting
    drawn per episode (`mission_family`) holds its draw for the scenario's seed, and every value it can draw
    is checked here."""
    family = mission_family(scenario, overrides)
    raw = {**scenario.mission, **(overrides or {}), **{k: d.sample(scenario.seed) for k, d in family.items()}}
    kind = raw.get("kind", "isotherm")
    cls = SETTINGS_OF_KIND.get(kind) if isinstance(kind, str) else None
    where = _where(scenario)
    if cls is None:
        raise ScenarioError(f"{where}: key 'mission.kind': expected \"isotherm\", \"rendezvous\" or \"fleet\", "
                            f"got {kind!r}")
    known = {f.name: f for f in fields(cls)}
    for key, dist in family.items():
        _check_family(known, key, dist, _where(scenario, key))
    values = {}
    for key, value in raw.items():
        if key not in known:
            close = difflib.get_close_matches(key, list(known), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f"; allowed keys: {', '.join(known)}"
            raise ScenarioError(f"{where}: unknown key 'mission.{key}'{hint}")
        f = known[key]
        if not f.metadata["check"](value):
            raise ScenarioError(f"{where}: key 'mission.{key}': expected {f.metadata['expected']}, got {value!r}")
        values[key] = value
    settings = cls(**values)
    period_steps = settings.control_period / scenario.step_size
    if abs(period_steps - round(period_steps)) > 1e-9 or round(period_steps) < 1:
        raise ScenarioError(f"{where}: key 'mission.control_period': expected a multiple of step_size = "
                            f"{scenario.step_size} s, got {settings.control_period}")
    if settings.sample_rate * scenario.step_size > 1 + 1e-9:
        raise ScenarioError(f"{where}: key 'mission.sample_rate': expected at most 1 / step_size = "
                            f"{1 / scenario.step_size:g} Hz, got {settings.sample_rate}")
    return settings


def _check_family(known: Mapping[str, Any], key: str, dist: Distribution, where: str) -> None:
    """A setting drawn per episode: one that may vary, with every value it can draw passing the setting's check."""
    if key not in known:
        return  # the unknown key is refused with the others
    if key in FIXED:
        raise ScenarioError(f"{where}: key 'mission.{key}': expected one value, not a distribution: {FIXED[key]}, "
                            f"which stays the same for every episode of an env, got {dist.table()!r}")
    f = known[key]
    if dist.real and f.type in ("int", "bool", "str"):
        raise ScenarioError(f"{where}: key 'mission.{key}': expected {{ choice = [...] }} of {f.metadata['expected']} "
                            f"(uniform and normal draw real numbers), got {dist.table()!r}")
    for value in dist.support():
        if not f.metadata["check"](value):
            raise ScenarioError(f"{where}: key 'mission.{key}': expected {f.metadata['expected']}, got {value!r}, "
                                f"which {dist.table()!r} can draw")


def episode_settings(base: Any, draws: Mapping[str, Any], where: str, seed: int) -> Any:
    """`base` settings with one episode's draws of its family (setting name -> value), each checked."""
    known = {f.name: f for f in fields(base)}
    for key, value in draws.items():
        f = known[key]
        if not f.metadata["check"](value):
            raise ScenarioError(f"{where}: key 'mission.{key}': expected {f.metadata['expected']}, got {value!r} "
                                f"(drawn for episode seed {seed})")
    return replace(base, **draws) if draws else base


def per_agent(value: Any, n: int, where: str, key: str) -> list[Any]:
    """A setting given once for all USVs or as one value per USV."""
    if isinstance(value, list):
        if len(value) != n:
            raise ScenarioError(f"{where}: key 'mission.{key}': expected one value or {n} values (one per USV), "
                                f"got {len(value)}")
        return list(value)
    return [value] * n
