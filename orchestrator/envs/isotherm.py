"""Mission 1: USVs find and follow an isotherm (the paper's section 3).

Action per USV: a heading change a * heading_range_deg (the paper's +-60 degrees) applied to the
autopilot's set-point. Observations (selectable):
- "onboard" (default): only what the vehicle senses, in a canonical frame (counter-clockwise round a
  warm core; other directions and polarities are mirrored, so one policy serves all); 8 values, see
  sensing.onboard_observation: the filtered temperature error and its trend, each at T_scale and at the
  finer fine_T * T_scale, the samples' spread, the own yaw rate (as r / r_max and as the heading turned
  over the horizon), the last action. With `estimator = "compass"` (a Kalman filter on the thermometer
  and the compass, sensing.CompassFilter) 4 more: its estimates of the cross-track distance (at
  tolerance_m and tolerance_m / 5), of the heading relative to the isotherm and of the gradient's turn rate.
- "paper": {theta_t, K_t} of eq. 13: the angle between the heading and a line of sight to the target
  trajectory in [-1, 1] (needs ground truth), and the normalized temperature in [0, 1].
Rewards (selectable):
- "shaped" (default): progress along the isotherm in the commanded direction (per nominal distance
  sailed in a decision), weighted by w(e) = exp(-(e / tolerance)^2), minus track_penalty (default 0.05) times
  min(|e| / tolerance, 10); e is the true cross-track distance. Two optional terms (off by default, on in the
  DDPG default preset): `precision` < 1 makes w(e) the mean of that Gaussian and a narrower one of width
  precision * tolerance, so that the last metre still pays (a sub-metre target is invisible in
  exp(-(0.4 / 5)^2) = 0.994);
  `approach` > 0 adds approach * (1 - w(e)) * (reduction of |e| in the decision) / nominal distance, a dense
  signal to find the isotherm from afar, where progress along it is worth nothing.
- "paper": eqs. 18-19 as printed: r_arrive if the decision's mean temperature is within K_goal [degC] of
  the target (|K_t - K_0| <= K_goal in temperature units), else w1 (theta_t - theta_{t-1})
  - w2 |K_t - K_{t-1}|, with w1 = w2 = 0.5 and r_arrive = 1 (Table 2); K_t is the decision's mean.
Optional `back`: after back_patience decisions with reward below back_threshold the autopilot steers back
to the last position where the paper's arrival condition held, then hands control back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
from gymnasium import spaces

from ..scenario import Scenario
from .base import MissionEnv, UsvState
from .geometry import clamp, cross_track, los_heading, tangent_heading, wrap
from .metrics import TrackingMetrics, mean_over
from .sensing import COMPASS_EXTRA, ONBOARD_DIM, SensorSummary, onboard_observation, sensor_info
from .settings import IsothermSettings


@dataclass(slots=True)
class LastDecision:
    """What the rewards compare a decision with: the previous decision's values."""

    theta: float = math.nan    # the paper's angle to the target trajectory, in [-1, 1]
    K: float = math.nan        # the paper's normalized temperature
    e: float = math.nan        # true cross-track distance [m]
    x: float = math.nan        # position [m]
    y: float = math.nan
    tangent: float = math.nan  # the isotherm's direction there [rad]
    U: float = math.nan        # speed [m/s]


@dataclass(slots=True, kw_only=True)
class IsothermUsv(UsvState):
    """One USV in mission 1: UsvState's fields, then the isotherm's (set per episode by `reset_mission`)."""

    metrics: TrackingMetrics
    T_lo: float = math.nan     # the paper's normalized temperature K is 0 here [degC]
    T_hi: float = math.nan     # and 1 here
    prev: LastDecision = field(default_factory=LastDecision)
    back_count: int = 0        # decisions in a row below back_threshold
    back_target: tuple[float, float] | None = None  # where the arrival condition last held
    backing: bool = False      # steering back to back_target

    def reset_mission(self, T_true: float, T: float, psi: float, T_range: list[float] | None, T_scale: float,
                      tolerance: float) -> None:
        """Start an episode (UsvState.reset) with fresh metrics and `back` state."""
        UsvState.reset(self, T_true, T, psi)  # (slots dataclasses cannot use the bare super())
        self.T_lo = T_range[0] if T_range else self.T_target - 5.0 * T_scale
        self.T_hi = T_range[1] if T_range else self.T_target + 5.0 * T_scale
        self.metrics = TrackingMetrics(tolerance, self.direction)
        self.prev = LastDecision()
        self.back_count, self.back_target, self.backing = 0, None, False


class IsothermEnv(MissionEnv[IsothermUsv]):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_isotherm_v0", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: IsothermSettings, render_mode: str | None = None):
        super().__init__(scenario, settings, render_mode)
        self.possible_agents = list(self.usvs)
        self.agents: list[str] = []
        self.obs_dim = 2 if settings.observation == "paper" else ONBOARD_DIM + (
            COMPASS_EXTRA if settings.estimator == "compass" else 0)
        self.lookahead = settings.lookahead_m or 5.0 * settings.tolerance_m
        self.horizon = 10.0 * settings.control_period

    def _redraw(self) -> None:
        super()._redraw()
        self.lookahead = self.settings.lookahead_m or 5.0 * self.settings.tolerance_m

    def _new_vehicle(self, **shared: Any) -> IsothermUsv:
        return IsothermUsv(**shared, metrics=TrackingMetrics(self.settings.tolerance_m, shared["direction"]))

    @property
    def backing(self) -> dict[str, bool]:
        return {u: v.backing for u, v in self.vehicles.items()}

    @property
    def back_target(self) -> dict[str, tuple[float, float] | None]:
        return {u: v.back_target for u, v in self.vehicles.items()}

    @cache  # noqa: B019 - spaces are per env and agent, as PettingZoo recommends
    def observation_space(self, agent: str) -> spaces.Box:
        if self.settings.observation == "paper":
            return spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 1.0], np.float32), dtype=np.float32)
        return spaces.Box(-1.0, 1.0, shape=(self.obs_dim,), dtype=np.float32)

    @cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    # ---- episode ----

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._begin_episode(seed)
        s = self.settings
        self.agents = list(self.possible_agents)
        usv, probe = self.usv_state(), self.probe_state()
        for u, v in self.vehicles.items():
            v.reset_mission(probe[u]["T_true"], probe[u]["T"], usv[u]["psi"], s.T_range, s.T_scale, s.tolerance_m)
        summary = {u: v.filter.summary() for u, v in self.vehicles.items()}
        cx, cy = self.centre()
        obs, infos = {}, {}
        for u in self.agents:
            v, st = self.vehicles[u], usv[u]
            truth = self._truth(v, st, probe[u])
            v.metrics.swept.update(st["x"], st["y"], cx, cy)
            v.prev = LastDecision(truth["theta"], self._K(v, summary[u].mean), truth["e"], st["x"], st["y"],
                                  truth["tangent"], st["U"])
            obs[u] = self._observe(v, summary[u], st, truth)
            infos[u] = self._info(v, summary[u], st, truth)
            v.path.append((st["x"], st["y"]))
        return obs, self.note_episode(infos)

    def step(self, actions: dict[str, np.ndarray]):
        s = self.settings
        usv = self.usv_state()
        for u in self.agents:
            v = self.vehicles[u]
            a = clamp(float(np.asarray(actions[u], dtype=float).reshape(-1)[0]), -1.0, 1.0)
            v.last_action = a
            if v.backing and v.back_target is not None:
                tx, ty = v.back_target
                v.psi_cmd = math.atan2(ty - usv[u]["y"], tx - usv[u]["x"])
            else:
                v.psi_cmd = usv[u]["psi"] + v.direction * a * math.radians(s.heading_range_deg)
        self.write_commands()
        self.advance()
        usv, probe = self.usv_state(), self.probe_state()
        cx, cy = self.centre()
        t = self.master.time
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        truncated = self.truncated_now
        for u in list(self.agents):
            v, st = self.vehicles[u], usv[u]
            summary = v.filter.summary()
            truth = self._truth(v, st, probe[u])
            if v.metrics.update(t, truth["e"], st["x"], st["y"], cx, cy, st["energy_used"]):
                self.emit("acquired", f"{u} acquired its isotherm ({v.T_target:.3f} degC)", agent=u,
                          cross_track_m=truth["e"])
            reward = self._reward(v, summary, st, truth)
            self._update_back(v, reward, summary, st)
            obs[u] = self._observe(v, summary, st, truth)
            rewards[u] = float(reward)
            lost = s.lost_m > 0 and abs(truth["e"]) > s.lost_m
            empty = st["soc"] <= 0.0
            if lost:
                self.emit("lost", f"{u} is {abs(truth['e']):.0f} m from its isotherm", level="warning", agent=u)
            if empty:
                self.emit("battery_empty", f"{u} battery empty", level="warning", agent=u)
            terms[u] = bool(lost or empty)
            truncs[u] = bool(truncated and not terms[u])
            infos[u] = self._info(v, summary, st, truth)
            v.path.append((st["x"], st["y"]))
            v.prev.x, v.prev.y, v.prev.tangent, v.prev.U = st["x"], st["y"], truth["tangent"], st["U"]
            if terms[u] or truncs[u]:
                infos[u]["metrics"] = self._metrics(v)
        self._end_step(terms, truncs, infos, self._episode_metrics)
        return obs, rewards, terms, truncs, infos

    def _episode_metrics(self) -> dict[str, Any]:
        """The mean of every USV's metrics; a metric some USV lacks is None for all, with the reasons."""
        results = [self._metrics(v) for v in self.vehicles.values()]
        summary_all = mean_over(results)
        unavailable: dict[str, str] = {}
        for r in results:
            for key, why in r.get("metrics_unavailable", {}).items():
                unavailable[key] = f"{unavailable[key]}; {why}" if key in unavailable else why
        if unavailable:  # a mean over the USVs that have it would pass for the fleet's: none at all
            summary_all.update(dict.fromkeys(unavailable))
            summary_all["metrics_unavailable"] = unavailable
        return summary_all

    # ---- pieces ----

    def _metrics(self, v: IsothermUsv) -> dict[str, Any]:
        """One USV's episode metrics; one its FMU gives no data for is None, with the reason under
        `metrics_unavailable`."""
        m: dict[str, Any] = v.metrics.result()
        e = m.get("cross_track_mean_m")
        m["lost"] = 0.0 if e is not None and math.isfinite(e) and e <= self.settings.lost_mean_m else 1.0
        missing = self.unavailable[v.name]
        if "energy_used" in missing:
            m["energy_wh"] = None
            m["metrics_unavailable"] = {"energy_wh": missing["energy_used"]}
        return m

    def _K(self, v: IsothermUsv, T: float) -> float:
        return clamp((T - v.T_lo) / (v.T_hi - v.T_lo), 0.0, 1.0)

    def _truth(self, v: IsothermUsv, state: dict, probe: dict) -> dict[str, float]:
        d = v.direction
        e = cross_track(probe["T_true"], v.T_target, probe["dTdx"], probe["dTdy"], self.pol)
        e = clamp(e, -1e9, 1e9)
        psi_d = los_heading(e, probe["dTdx"], probe["dTdy"], self.pol, d, self.lookahead)
        return {"e": e, "theta": wrap(psi_d - state["psi"]) / math.pi,
                "tangent": tangent_heading(probe["dTdx"], probe["dTdy"], self.pol, d)}

    def _observe(self, v: IsothermUsv, summary: SensorSummary, state: dict, truth: dict) -> np.ndarray:
        s = self.settings
        if s.observation == "paper":
            return np.array([truth["theta"], self._K(v, summary.mean)], dtype=np.float32)
        return onboard_observation(summary, v.T_target, self.pol, v.direction, state["r"], v.r_max, v.last_action,
                                   s.T_scale, self.horizon, s.fine_T, state["U"], s.tolerance_m)

    def _info(self, v: IsothermUsv, summary: SensorSummary, state: dict, truth: dict) -> dict[str, Any]:
        return {
            "sensor": sensor_info(summary, v.T_target, self.pol, v.direction, state),
            "cross_track_m": truth["e"],
            "position": (state["x"], state["y"]),
            "backing": v.backing,
        }

    def _reward(self, v: IsothermUsv, summary: SensorSummary, state: dict, truth: dict) -> float:
        s, prev = self.settings, v.prev
        if s.reward == "paper":
            K = self._K(v, summary.mean)
            if abs(summary.mean - v.T_target) <= s.K_goal:
                r = s.r_arrive
            else:
                r = s.w1 * (truth["theta"] - prev.theta) - s.w2 * abs(K - prev.K)
            prev.theta, prev.K = truth["theta"], K
            return r
        dx, dy = state["x"] - prev.x, state["y"] - prev.y
        along = dx * math.cos(prev.tangent) + dy * math.sin(prev.tangent)
        nominal = max(prev.U, 0.1) * s.control_period
        e, e0 = truth["e"], s.tolerance_m
        prev.theta = truth["theta"]
        weight = math.exp(-((e / e0) ** 2))
        if s.precision < 1.0:
            weight = 0.5 * (weight + math.exp(-((e / (s.precision * e0)) ** 2)))
        r = along / nominal * weight - s.track_penalty * min(abs(e) / e0, 10.0)
        if s.approach > 0.0:
            closer = (abs(prev.e) - abs(e)) / nominal
            r += s.approach * (1.0 - weight) * closer
        prev.e = e
        return r

    def _update_back(self, v: IsothermUsv, reward: float, summary: SensorSummary, state: dict) -> None:
        s, u = self.settings, v.name
        if not s.back:
            return
        if abs(summary.mean - v.T_target) <= s.K_goal:
            v.back_target = (state["x"], state["y"])
        if v.backing:
            tx, ty = v.back_target  # (backing has a target)
            if math.hypot(tx - state["x"], ty - state["y"]) <= max(s.tolerance_m, state["U"] * s.control_period):
                v.backing = False
                v.back_count = 0
                self.emit("back_done", f"{u} is back where it last met its isotherm", agent=u)
            return
        v.back_count = v.back_count + 1 if reward < s.back_threshold else 0
        if v.back_count >= s.back_patience and v.back_target is not None:
            v.backing = True
            tx, ty = v.back_target
            self.emit("back", f"{u} steers back to ({tx:.1f}, {ty:.1f}) after {v.back_count} poor decisions",
                      agent=u, x=tx, y=ty)

    def state(self) -> np.ndarray:
        """Global state for centralized critics: every USV's position, heading and speed."""
        parts = []
        usv = self.usv_state()
        for u in self.possible_agents:
            parts.append([usv[u]["x"], usv[u]["y"], usv[u]["psi"], usv[u]["U"]])
        return np.asarray(parts, dtype=np.float32).ravel()
