"""The battery reserve: a hard limit round whatever flies a UAV, in the single-UAV mission and in fleets.

Flying, once the energy left is no more than the way home at best-range speed times 1 + the margin
(`battery_reserve`) plus the landing, the UAV turns home and flies there at best-range speed whatever its
speed action says. The envs apply the rule at every step; a block of quiet steps (MissionEnv.advance) ends no
later than the step the rule could fire, from the most the margin can fall in a second. What both envs share
lives here: the UAV's energy model as its parameters give it, the margin left, and that bound.
"""
from __future__ import annotations

import math
from typing import Any

from .bounds import Aircraft


def energy_model(env: Any, uav: str, margin: float | bool) -> tuple[float, float, float, float, float]:
    """a_max, m, eta, E_vtol and t_vtol of a UAV, as `env` (a MissionEnv) reads parameters. A partner UAV that lacks
    one of the acceleration model or t_vtol gets the values that keep the reserve and the bounds safe: no
    acceleration limit (any energy a metre may go to accelerating), wing-borne at once (the vertical power is then
    E_vtol a step). The landing energy has no safe default for the reserve (none counted, a reserve that fires on
    time lands with too little), so with the reserve on (`margin`) E_vtol is required; without, the bounds count
    none."""
    a_max, m, eta = (env.optional_value(uav, n) for n in ("a_max", "m", "eta"))
    accel = (math.inf, 1.0, 1.0) if None in (a_max, m, eta) else (float(a_max), float(m), float(eta))
    if margin is not False:
        E_vtol = env.start_value(uav, "E_vtol", "the battery reserve's landing energy: 0 for a UAV that lands "
                                                "without a vertical manoeuvre; or mission.battery_reserve = false")
    else:
        E_vtol = env.optional_value(uav, "E_vtol")
    t_vtol = env.optional_value(uav, "t_vtol")
    return (*accel, 0.0 if E_vtol is None else float(E_vtol), 0.0 if t_vtol is None else float(t_vtol))


def margin_left(margin: float | bool, aircraft: Aircraft, wh_per_m: float, energy_used: float,
                way_home: float) -> float:
    """The energy left beyond what the way home (`way_home` metres) needs [Wh]: at best-range speed (`wh_per_m`),
    times 1 + `margin`, plus the landing. The rule fires at 0 or less; inf when there is no rule (False)."""
    if margin is False:
        return math.inf
    need = (1.0 + margin) * wh_per_m * way_home + aircraft.E_vtol
    return aircraft.E_bat - energy_used - need


def drain_rate(aircraft: Aircraft, margin: float | bool, wh_per_m: float, t_vtol: float, step_size: float) -> float:
    """The most `margin_left` can fall in a second [Wh/s]: the UAV's largest power (cruise at a speed limit plus
    acceleration, or a vertical manoeuvre) and the way home growing at V_max. 0 with no rule."""
    if margin is False:
        return 0.0
    ac = aircraft
    t_vtol = t_vtol if t_vtol > 0 else step_size
    power = max(ac.power(ac.V_min), ac.power(ac.V_max)) + ac.mass * ac.V_max * ac.a_max / ac.eta
    power = max(power, ac.E_vtol * 3600.0 / t_vtol)
    return power / 3600.0 + (1.0 + margin) * wh_per_m * ac.V_max


def steps_before(left: float, rate: float, step_size: float, most: int) -> int:
    """Steps (1 to `most`) a block of flight may take with `left` Wh beyond the reserve's line, falling by at most
    `rate` Wh a second: the block ends no later than the step the rule fires."""
    fall = 1.01 * rate * step_size
    steps = left / fall if fall > 0 else math.inf
    return int(max(1, min(steps, most)))
