"""A gradient-free sliding-mode isoline tracker (after Matveev et al.; Dong & You) for mission 1.

It needs only the thermometer: no gradient, no position. In the canonical frame (counter-clockwise
round a warm core), with the onboard filter's temperature error e and its trend de/dt, normalized by the
mission's temperature scale T_scale and trend horizon H (so one set of gains serves eddies of any size):

    e_n = e / T_scale,   de_n = H * (de/dt) / T_scale
    sigma = de_n + chi,  chi = sat(lam * (e_n + ki * sum(e_n)), chi_max)
    heading change = -turn * tanh(sigma / eps)          (as a fraction of the heading range)

Inside the isotherm (e > 0) the vehicle turns outward until the temperature falls fast enough, and the
reverse outside. chi is bounded below the rate the vehicle can achieve crossing the field, so the sliding
surface is reachable from anywhere; the integral term removes the steady offset that the isotherm's
curvature would otherwise leave.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ContourGains:
    lam: float = 0.2
    chi_max: float = 0.2
    eps: float = 0.05
    turn: float = 0.1
    ki: float = 0.0


@dataclass
class ContourTracker:
    gains: ContourGains = field(default_factory=ContourGains)
    name: str = "contour"

    def reset(self, env) -> None:
        self.integral: dict[str, float] = {}
        self.T_scale = env.settings.T_scale
        self.horizon = env.horizon

    def heading_action(self, agent: str, sensor: dict) -> float:
        g = self.gains
        pol = sensor["polarity"]
        e = pol * (sensor["T_filtered"] - sensor["T_target"]) / self.T_scale
        de = pol * sensor["T_trend"] * self.horizon / self.T_scale
        self.integral[agent] = self.integral.get(agent, 0.0) + e
        chi = max(-g.chi_max, min(g.chi_max, g.lam * (e + g.ki * self.integral[agent])))
        return float(-g.turn * math.tanh((de + chi) / g.eps))

    def act(self, observations, infos):
        return {a: np.array([self.heading_action(a, infos[a]["sensor"])], dtype=np.float32) for a in observations}
