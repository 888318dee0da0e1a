"""Onboard temperature sensing: what a vehicle can know from its own thermometer.

Samples arrive at the sensor rate inside each decision. An alpha-beta filter (critically damped,
Benedict-Bordner gains, time constant `tau`) tracks the temperature along the path and its rate of
change; the decision also keeps the mean and the spread of its raw samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class SensorSummary:
    """One decision's view of the water temperature [degC, degC/s]."""

    filtered: float
    trend: float
    mean: float
    spread: float
    n: int


class TemperatureFilter:
    def __init__(self, tau: float, sample_dt: float):
        self.dt = sample_dt
        self.alpha = 1.0 - math.exp(-sample_dt / tau)
        self.beta = self.alpha**2 / (2.0 - self.alpha)
        self.level = math.nan
        self.trend = 0.0
        self._samples: list[float] = []

    def reset(self, first: float) -> None:
        self.level, self.trend = float(first), 0.0
        self._samples = []

    def add(self, z: float) -> None:
        if math.isnan(self.level):
            self.reset(z)
        predicted = self.level + self.trend * self.dt
        residual = z - predicted
        self.level = predicted + self.alpha * residual
        self.trend += self.beta / self.dt * residual
        self._samples.append(float(z))

    def summary(self) -> SensorSummary:
        """Close the decision: its filter state and its raw samples' mean and spread."""
        s = np.asarray(self._samples) if self._samples else np.array([self.level])
        self._samples = []
        return SensorSummary(self.level, self.trend, float(s.mean()), float(s.std()), len(s))


def onboard_observation(summary: SensorSummary, T_target: float, polarity: int, direction: int, r: float,
                        r_max: float, last_action: float, T_scale: float, horizon: float) -> np.ndarray:
    """Mission 1's onboard observation in the canonical frame (counter-clockwise round a warm core):
    [tanh(filtered error / T_scale), tanh(trend * horizon / T_scale), tanh(spread / T_scale), r / r_max,
    last action]. Other directions and polarities are mirrored, so one policy serves them all."""
    err = polarity * (summary.filtered - T_target) / T_scale
    trend = polarity * summary.trend * horizon / T_scale
    return np.array([math.tanh(err), math.tanh(trend), math.tanh(summary.spread / T_scale),
                     float(np.clip(direction * r / r_max, -1.0, 1.0)), last_action], dtype=np.float32)


def sensor_info(summary: SensorSummary, T_target: float, polarity: int, direction: int, state: dict) -> dict:
    """The same in physical units, for classical controllers."""
    return {"T_filtered": summary.filtered, "T_trend": summary.trend, "T_mean": summary.mean,
            "T_spread": summary.spread, "T_target": T_target, "direction": direction, "polarity": polarity,
            "r": state["r"], "psi": state["psi"], "U": state["U"]}
