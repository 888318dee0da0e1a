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


ONBOARD_DIM = 8


def onboard_observation(summary: SensorSummary, T_target: float, polarity: int, direction: int, r: float,
                        r_max: float, last_action: float, T_scale: float, horizon: float,
                        fine: float = 0.05) -> np.ndarray:
    """Mission 1's onboard observation in the canonical frame (counter-clockwise round a warm core), 8 values
    in [-1, 1]:

        [tanh(err / T_scale), tanh(err / (fine T_scale)),
         tanh(trend horizon / T_scale), tanh(trend horizon / (fine T_scale)),
         tanh(spread / T_scale), r / r_max, tanh(r horizon), last action]

    err is the filtered temperature error, trend its rate of change, spread the std of the decision's raw
    samples, r the own yaw rate. Each temperature quantity comes twice: at T_scale (to find the isotherm
    from afar) and at fine * T_scale (default 1/20: about 2 m of cross-track on the paper replica), so that
    sub-metre errors are not lost in the first digits of a coarse tanh. The yaw rate comes as a fraction of
    the vehicle's limit and as the heading turned over the horizon at that rate [rad, squashed]: tracking a
    curved isotherm needs a small, steady turn that r / r_max alone would show only in its third digit.
    Other directions and polarities are mirrored, so one policy serves them all."""
    err = polarity * (summary.filtered - T_target) / T_scale
    trend = polarity * summary.trend * horizon / T_scale
    rc = direction * r
    return np.array([math.tanh(err), math.tanh(err / fine), math.tanh(trend), math.tanh(trend / fine),
                     math.tanh(summary.spread / T_scale), float(np.clip(rc / r_max, -1.0, 1.0)),
                     math.tanh(rc * horizon), last_action], dtype=np.float32)


def sensor_info(summary: SensorSummary, T_target: float, polarity: int, direction: int, state: dict) -> dict:
    """The same in physical units, for classical controllers."""
    return {"T_filtered": summary.filtered, "T_trend": summary.trend, "T_mean": summary.mean,
            "T_spread": summary.spread, "T_target": T_target, "direction": direction, "polarity": polarity,
            "r": state["r"], "psi": state["psi"], "U": state["U"]}
