"""Onboard temperature sensing: what a vehicle can know from its own thermometer (and compass).

Samples arrive at the sensor rate inside each decision. Two estimators (mission setting `estimator`):

- "alpha-beta" (default): an alpha-beta filter (critically damped, Benedict-Bordner gains, time constant
  `tau`) tracks the temperature along the path and its rate of change.
- "compass": an extended Kalman filter that also reads the vehicle's own heading at every sample. In a
  locally linear field the temperature rate along the path is V = G U cos(psi - beta) (G = |grad T|,
  beta its direction, U the speed), and its sensitivity to the heading is S = dV/dpsi = -G U sin(psi - beta):
  a turn by dpsi rotates the pair (V, S) by dpsi, exactly. The state is [T, V, S, omega], omega the rate at
  which the gradient's direction turns under the moving vehicle (the isotherm's curvature times U);
  prediction per sample: T += V dt, (V, S) rotated by (dpsi - omega dt). The thermometer alone cannot tell
  a rising temperature caused by the vehicle's own turn from one caused by the water; with the compass the
  filter predicts the first and averages the noise over much longer times without lag. From the state it
  gives, with no ground truth: |grad T| = sqrt(V^2 + S^2) / U, the cross-track distance (T - T_target) / |grad T|
  and the heading relative to the isotherm's tangent, atan2(V, S) in the canonical frame. Its measurement
  noise is the decisions' raw-sample spread (averaged), so one filter serves a clean and a noisy
  thermometer; the process noises are scaled by the decision horizon H (10 control periods):
  q_gain = (ekf_q)^2 / H per second on V and S (relative to G U), q_omega = (ekf_q_omega / H^1.5)^2.

Either way the decision also keeps the mean and the spread of its raw samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import clamp


@dataclass
class SensorSummary:
    """One decision's view of the water temperature [degC, degC/s]."""

    filtered: float
    trend: float
    mean: float
    spread: float
    n: int
    # the compass filter's extras (None from the alpha-beta filter)
    sensitivity: float | None = None  # S = dV/dpsi [degC/s/rad]
    omega: float | None = None        # turn rate of the gradient's direction under the vehicle [rad/s]


def _mean_std(samples: list[float], empty: float) -> tuple[float, float, int]:
    """Mean, standard deviation and count of a decision's samples (`empty` alone if there are none), with
    the reductions `ndarray.mean` and `ndarray.std` make, so the same bits, without their per-call cost."""
    s = np.array(samples if samples else [empty])
    n = s.size
    mean = float(np.add.reduce(s)) / n
    d = s - np.add.reduce(s) / n
    return mean, math.sqrt(float(np.add.reduce(d * d)) / n), n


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

    def add(self, z: float, heading: float | None = None) -> None:
        if math.isnan(self.level):
            self.reset(z)
        predicted = self.level + self.trend * self.dt
        residual = z - predicted
        self.level = predicted + self.alpha * residual
        self.trend += self.beta / self.dt * residual
        self._samples.append(float(z))

    def add_many(self, zs: list[float], headings: list[float] | None = None) -> None:
        """`add` of each sample in turn, with the same float operations, in one call (a block of steps)."""
        if not zs:
            return
        if math.isnan(self.level):
            self.add(zs[0])
            zs = zs[1:]
        level, trend, dt, alpha, gain = self.level, self.trend, self.dt, self.alpha, self.beta / self.dt
        for z in zs:
            predicted = level + trend * dt
            residual = z - predicted
            level = predicted + alpha * residual
            trend += gain * residual
        self.level, self.trend = level, trend
        self._samples.extend(zs)

    def summary(self) -> SensorSummary:
        """Close the decision: its filter state and its raw samples' mean and spread."""
        mean, spread, n = _mean_std(self._samples, self.level)
        self._samples = []
        return SensorSummary(self.level, self.trend, mean, spread, n)


# the fewest filters a TemperatureBank steps: a row costs it a few numpy calls (~1 us each), a Python loop ~0.13 us
# a filter, so below ~40 filters each one's own add_many is the cheaper
BANK_MIN = 40


def add_columns(filters: list, zs: np.ndarray, headings: np.ndarray) -> None:
    """Each filter's `add_many` of its column of `zs` (rows x filters; `headings` alike), with the same float
    operations: many alpha-beta filters under way are stepped together (TemperatureBank), any other mix (or a
    few) filter by filter."""
    if not zs.shape[0]:
        return
    bank = TemperatureBank.start(filters, holding=True)
    if bank is None:
        for i, f in enumerate(filters):
            f.add_many(zs[:, i].tolist(), headings[:, i].tolist())
        return
    bank.add(zs)
    bank.write_back()


def summaries(filters: list) -> list[SensorSummary]:
    """`[f.summary() for f in filters]`, the same values: alpha-beta filters that all hold the same number of
    samples have their means and spreads reduced together (_reduce_rows); any other mix goes filter by filter."""
    n = len(filters[0]._samples) if filters else 0
    if not n or not all(type(f) is TemperatureFilter and len(f._samples) == n for f in filters):
        return [f.summary() for f in filters]
    out = []
    for f, mean, sd in zip(filters, *_reduce_rows(np.array([f._samples for f in filters]))):
        f._samples = []
        out.append(SensorSummary(f.level, f.trend, mean, sd, n))
    return out


def _reduce_rows(s: np.ndarray) -> tuple[list[float], list[float]]:
    """_mean_std's mean and spread of each row of `s` (C order, rows x samples), the same bits: numpy sums along
    the contiguous last axis pairwise, row by row, as it sums one row's array."""
    n = s.shape[1]
    mean = np.add.reduce(s, axis=1) / n
    d = s - mean[:, None]
    return mean.tolist(), np.sqrt(np.add.reduce(d * d, axis=1) / n).tolist()


class TemperatureBank:
    """Alpha-beta filters (TemperatureFilter) stepped together through one decision: `add` takes a block's
    columns (rows x filters) with add_many's float operations, one numpy operation a row over all filters, and
    keeps the blocks; `summaries` ends the decision as each filter's `summary` would (its state written back,
    its samples' mean and spread reduced as _mean_std reduces them) without a Python loop per vehicle and
    sample. Until then the filters' own state is that of the decision's start (`write_back` brings it up to
    date, the samples kept as `add_many` keeps them). `start` gives None where the filters do not fit or do not
    pay: fewer than BANK_MIN, another estimator, a filter waiting for its first sample or (unless only written
    back) holding samples already."""

    def __init__(self, filters: list[TemperatureFilter]):
        self.filters = filters
        self.level = np.array([f.level for f in filters])
        self.trend = np.array([f.trend for f in filters])
        self.dt = np.array([f.dt for f in filters])
        self.alpha = np.array([f.alpha for f in filters])
        self.gain = np.array([f.beta / f.dt for f in filters])  # add_many's gain, the same division
        self.blocks: list[np.ndarray] = []

    @classmethod
    def start(cls, filters: list, holding: bool = False) -> TemperatureBank | None:
        """A bank of `filters`, or None where they do not fit (`holding`: they may hold samples already, for a
        bank that only steps them and writes back)."""
        if len(filters) >= BANK_MIN and all(type(f) is TemperatureFilter and not math.isnan(f.level)
                                            and (holding or not f._samples) for f in filters):
            return cls(filters)
        return None

    def add(self, zs: np.ndarray) -> None:
        if not zs.shape[0]:
            return
        level, trend, dt, alpha, gain = self.level, self.trend, self.dt, self.alpha, self.gain
        for z in zs:  # add_many's loop, elementwise
            predicted = level + trend * dt
            residual = z - predicted
            level = predicted + alpha * residual
            trend = trend + gain * residual
        self.level, self.trend = level, trend
        self.blocks.append(zs)

    def write_back(self) -> None:
        """The filters' state and samples as add_many would have left them (the bank then holds no blocks)."""
        for f, lv, tr in zip(self.filters, self.level.tolist(), self.trend.tolist()):
            f.level, f.trend = lv, tr
        for zs in self.blocks:
            for f, col in zip(self.filters, zs.T.tolist()):
                f._samples.extend(col)
        self.blocks = []

    def summaries(self) -> list[SensorSummary]:
        """Every filter's `summary()`, the same values, and the filters left as it leaves them."""
        if not self.blocks:
            self.write_back()
            return [f.summary() for f in self.filters]
        s = np.ascontiguousarray(np.concatenate(self.blocks, axis=0).T)  # filters x samples
        n = s.shape[1]
        self.blocks = []
        out = []
        for f, lv, tr, mean, sd in zip(self.filters, self.level.tolist(), self.trend.tolist(), *_reduce_rows(s)):
            f.level, f.trend, f._samples = lv, tr, []
            out.append(SensorSummary(lv, tr, mean, sd, n))
        return out


class CompassFilter:
    """The "compass" estimator: an extended Kalman filter on [T, V, S, omega] (see the module docstring)."""

    def __init__(self, sample_dt: float, T_scale: float, horizon: float, q: float = 0.03, q_omega: float = 0.03):
        self.dt, self.T_scale, self.horizon = sample_dt, T_scale, horizon
        self.rate_scale = T_scale / horizon           # prior scale of V and S [degC/s]
        self.q_gain = q**2 / horizon                  # relative random walk of (V, S) per second
        self.q_omega = (q_omega / horizon**1.5) ** 2  # random walk of omega per second [rad^2/s^3]
        self.q_level = (1e-3 * T_scale) ** 2 / horizon
        self.R_floor = (1e-3 * T_scale) ** 2
        self.heading: float | None = None
        self.reset(0.0)

    def reset(self, first: float, heading: float | None = None) -> None:
        self.x = np.array([float(first), 0.0, 0.0, 0.0])
        rs = self.rate_scale
        self.P = np.diag([self.T_scale**2, rs**2, rs**2, (0.3 / self.horizon) ** 2])
        self.R = (0.1 * self.T_scale) ** 2  # until the first decision's spread
        self._started = False
        self.heading = heading
        self._samples: list[float] = []

    def add_many(self, zs: list[float], headings: list[float]) -> None:
        """`add` of each sample in turn (a block of steps)."""
        for z, heading in zip(zs, headings):
            self.add(z, heading)

    def add(self, z: float, heading: float | None = None) -> None:
        if heading is None:
            raise ValueError("the compass filter needs the heading at every sample")
        if self.heading is None:
            self.heading = heading
        d_psi = (heading - self.heading + math.pi) % (2.0 * math.pi) - math.pi
        self.heading = heading
        T, V, S, w = self.x
        dt = self.dt
        a = d_psi - w * dt
        c, s = math.cos(a), math.sin(a)
        V2, S2 = V * c + S * s, S * c - V * s
        self.x = np.array([T + V * dt, V2, S2, w])
        F = np.array([[1.0, dt, 0.0, 0.0], [0.0, c, s, -S2 * dt], [0.0, -s, c, V2 * dt], [0.0, 0.0, 0.0, 1.0]])
        g2 = V * V + S * S + (0.1 * self.rate_scale) ** 2
        Q = np.diag([self.q_level * dt, self.q_gain * g2 * dt, self.q_gain * g2 * dt, self.q_omega * dt])
        P = F @ self.P @ F.T + Q
        innovation = z - self.x[0]
        K = P[:, 0] / (P[0, 0] + self.R)
        self.x = self.x + K * innovation
        self.P = P - np.outer(K, P[0, :])
        self._samples.append(float(z))

    def summary(self) -> SensorSummary:
        mean, spread, n = _mean_std(self._samples, float(self.x[0]))
        self._samples = []
        if n > 1:  # measurement noise from the raw samples' spread, averaged over decisions
            target = max(spread**2, self.R_floor)
            self.R = target if not self._started else 0.9 * self.R + 0.1 * target
            self._started = True
        T, V, S, w = self.x
        return SensorSummary(float(T), float(V), mean, spread, n, float(S), float(w))


ONBOARD_DIM = 8
COMPASS_EXTRA = 4


def compass_estimates(summary: SensorSummary, T_target: float, polarity: int, direction: int, U: float):
    """The compass filter's geometry in the canonical frame: cross-track distance [m] (positive on the core
    side), heading relative to the isotherm's tangent [rad] (positive: towards the core), the gradient's turn
    rate under the vehicle [rad/s], |grad T| [degC/m]. None from the alpha-beta filter."""
    if summary.sensitivity is None:
        return None
    V, S = summary.trend, summary.sensitivity
    grad = max(math.hypot(V, S) / max(U, 1e-6), 1e-12)
    e = polarity * (summary.filtered - T_target) / grad
    h = math.atan2(polarity * V, polarity * direction * S)
    return e, h, direction * summary.omega, grad


def onboard_observation(summary: SensorSummary, T_target: float, polarity: int, direction: int, r: float,
                        r_max: float, last_action: float, T_scale: float, horizon: float,
                        fine: float = 0.05, U: float = 0.0, e_scale: float = 0.0) -> np.ndarray:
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
    With the compass filter (and e_scale > 0, the tolerance in metres) 4 more follow, its geometry:
    [tanh(e / e_scale), tanh(5 e / e_scale), h / pi, tanh(omega horizon)] (see compass_estimates).
    Other directions and polarities are mirrored, so one policy serves them all."""
    err = polarity * (summary.filtered - T_target) / T_scale
    trend = polarity * summary.trend * horizon / T_scale
    rc = direction * r
    obs = [math.tanh(err), math.tanh(err / fine), math.tanh(trend), math.tanh(trend / fine),
           math.tanh(summary.spread / T_scale), clamp(rc / r_max, -1.0, 1.0), math.tanh(rc * horizon),
           last_action]
    geo = compass_estimates(summary, T_target, polarity, direction, U) if e_scale > 0 else None
    if geo is not None:
        e, h, w, _ = geo
        obs += [math.tanh(e / e_scale), math.tanh(5.0 * e / e_scale), h / math.pi, math.tanh(w * horizon)]
    return np.array(obs, dtype=np.float32)


def sensor_info(summary: SensorSummary, T_target: float, polarity: int, direction: int, state: dict) -> dict:
    """The same in physical units, for classical controllers (with the compass filter, its geometry too)."""
    out = {"T_filtered": summary.filtered, "T_trend": summary.trend, "T_mean": summary.mean,
           "T_spread": summary.spread, "T_target": T_target, "direction": direction, "polarity": polarity,
           "r": state["r"], "psi": state["psi"], "U": state["U"]}
    geo = compass_estimates(summary, T_target, polarity, direction, state["U"])
    if geo is not None:
        out.update(zip(("cross_track_est_m", "heading_rel_est", "omega_est", "grad_est"), geo))
    return out
