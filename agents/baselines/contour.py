"""A gradient-free sliding-mode isoline tracker (after Matveev et al.; Dong & You) for mission 1, and the
heading controller of the mission-2 hybrid.

It needs only the thermometer - the onboard filter's temperature error and its trend, from
infos[agent]["sensor"] - and the mission settings: no gradient, no position, no map. In the canonical
frame (counter-clockwise round a warm core: the core is on the left, a positive action turns left; other
directions and polarities are mirrored by the sign of the error and by the environment), with the
mission's temperature scale T_scale and trend horizon H = 10 decisions:

    e_n   = pol * (T_filtered - T_target) / T_scale          normalized error, > 0 on the core side
    de_n  = pol * H * dT/dt / T_scale                         normalized trend
    I    <- I + sat(e_n, 1)                                   integral of the error, one term a decision
    chi   = sat(lam * (e_n + sat(ki * I, i_max)), chi_max)    the rate of approach the error asks for
    sigma = de_n + chi                                        the sliding surface
    a     = -turn * tanh(sigma / eps)                         heading change, as a fraction of the range

Inside the isotherm (e_n > 0) the vehicle turns outward until the temperature falls at the rate chi asks
for, and the reverse outside; on the isotherm chi = 0 and the law holds de_n = 0, i.e. a heading along
the isotherm. chi_max (below the normalized trend of a crossing at right angles, H G / T_scale with G =
speed x gradient) bounds the approach angle, so the sliding surface is reachable from anywhere and the
vehicle arrives at an angle instead of head-on. eps sets the width of the boundary layer: a linear law
(gain turn / eps) near the surface, saturating at +-turn (turn x heading_range_deg per decision) away from
it, which keeps the sensor noise from chattering the rudder. The slow, bounded integral ki removes the
steady offset that the isotherm's curvature would otherwise leave (holding a turn needs sigma != 0).
For the first warmup_tau x filter_tau seconds the tracker holds its heading (a = 0): the onboard filter
starts from one raw sample, and with a noisy thermometer its trend is a transient, not the water, until
it has settled.

One set of gains serves every scenario when the scenario keeps the normalized loop similar: T_scale ~ the
temperature change over the cross-track distance of 5-30 decisions of travel, filter_tau ~ 1-2 decisions
(see the comments in the scenario files).
Tuned on the paper replica (isotherm-paper, sigma = 0.707 degC) and checked on the other three shipped
scenarios; `bench/baselines.py` has the numbers (isotherm-paper over 16 seeds: mean cross-track 3.3 m with
the noise, 0.64 m without, 1.2 laps in 1200 s; isotherm-eddy: ~110 m with a 250 m tolerance).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class ContourGains:
    lam: float = 1.0  # approach rate asked per unit of normalized error
    chi_max: float = 0.3  # largest approach rate asked (normalized trend)
    eps: float = 0.4  # boundary-layer width of the sliding surface
    turn: float = 0.15  # largest heading change per decision (fraction of heading_range_deg)
    ki: float = 0.01  # integral gain (per decision)
    i_max: float = 0.1  # bound of the integral's contribution to chi
    warmup_tau: float = 2.0  # hold the heading for this many filter time constants after the start


def _sat(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


@dataclass
class ContourTracker:
    gains: ContourGains = field(default_factory=ContourGains)
    name: str = "contour"

    def reset(self, env: Any) -> None:
        self.integral: dict[str, float] = {}
        self.decisions: dict[str, int] = {}
        self.errors: dict[str, float] = {}  # each agent's last normalized error e_n (a residual's gate reads it)
        self.T_scale = float(env.settings.T_scale)
        self.horizon = float(env.horizon)
        self.warmup = math.ceil(self.gains.warmup_tau * env.settings.filter_tau / env.settings.control_period - 1e-9)

    def heading_action(self, agent: str, sensor: dict) -> float:
        g = self.gains
        pol = sensor["polarity"]
        e = pol * (sensor["T_filtered"] - sensor["T_target"]) / self.T_scale
        de = pol * sensor["T_trend"] * self.horizon / self.T_scale
        n = self.decisions[agent] = self.decisions.get(agent, 0) + 1
        self.errors[agent] = e
        if n <= self.warmup or not (math.isfinite(e) and math.isfinite(de)):
            return 0.0  # hold the heading while the filter settles from its first, noisy sample
        integral = self.integral.get(agent, 0.0) + _sat(e, 1.0)
        integral = _sat(integral, g.i_max / g.ki) if g.ki > 0 else 0.0  # anti-windup
        self.integral[agent] = integral
        chi = _sat(g.lam * (e + g.ki * integral), g.chi_max)
        return float(-g.turn * math.tanh((de + chi) / g.eps))

    def act(self, observations, infos):
        return {a: np.array([self.heading_action(a, infos[a]["sensor"])], dtype=np.float32) for a in observations}
