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
  sailed in a decision), weighted by w(e) = exp(-(e / tolerance)^2), minus 0.05 * min(|e| / tolerance, 10);
  e is the true cross-track distance. Two optional terms (off by default, on in the DDPG default preset):
  `precision` < 1 makes w(e) the mean of that Gaussian and a narrower one of width precision * tolerance,
  so that the last metre still pays (a sub-metre target is invisible in exp(-(0.4 / 5)^2) = 0.994);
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
from functools import cache
from typing import Any

import numpy as np
from gymnasium import spaces

from ..scenario import Scenario
from .base import MissionEnv
from .geometry import cross_track, los_heading, tangent_heading, wrap
from .metrics import TrackingMetrics, mean_over
from .sensing import COMPASS_EXTRA, ONBOARD_DIM, onboard_observation, sensor_info
from .settings import IsothermSettings


class IsothermEnv(MissionEnv):
    metadata = {"render_modes": ["rgb_array"], "name": "seaair_isotherm_v0", "is_parallelizable": True}

    def __init__(self, scenario: Scenario, settings: IsothermSettings, render_mode: str | None = None):
        super().__init__(scenario, settings, render_mode)
        self.possible_agents = list(self.usvs)
        self.agents: list[str] = []
        self.obs_dim = 2 if settings.observation == "paper" else ONBOARD_DIM + (
            COMPASS_EXTRA if settings.estimator == "compass" else 0)
        self.lookahead = settings.lookahead_m or 5.0 * settings.tolerance_m
        self.horizon = 10.0 * settings.control_period
        self.r_max = {u: float(scenario.component(u).parameters.get("r_max", 0.17453292519943295)) for u in self.usvs}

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
        self.T_target = {}
        for u in self.usvs:
            t = self.targets_setting[u]
            self.T_target[u] = probe[u]["T_true"] if t == "start" else float(t)
        self.T_lo = {u: (s.T_range[0] if s.T_range else self.T_target[u] - 5.0 * s.T_scale) for u in self.usvs}
        self.T_hi = {u: (s.T_range[1] if s.T_range else self.T_target[u] + 5.0 * s.T_scale) for u in self.usvs}
        self.filters = self.new_filters()
        for u in self.usvs:
            self.filters[u].reset(probe[u]["T"])
        self.metrics = {u: TrackingMetrics(s.tolerance_m, self.direction[u]) for u in self.usvs}
        self.last_action = dict.fromkeys(self.usvs, 0.0)
        self.prev = {}
        self.back_count = dict.fromkeys(self.usvs, 0)
        self.back_target: dict[str, tuple[float, float] | None] = dict.fromkeys(self.usvs)
        self.backing = dict.fromkeys(self.usvs, False)
        self.psi_cmd = {u: usv[u]["psi"] for u in self.usvs}
        self.U_cmd = {u: float(self.scenario.component(u).parameters.get("U0", 1.5)) for u in self.usvs}
        summary = {u: self.filters[u].summary() for u in self.usvs}
        cx, cy = self.centre()
        obs, infos = {}, {}
        for u in self.agents:
            truth = self._truth(u, usv[u], probe[u])
            self.metrics[u].swept.update(usv[u]["x"], usv[u]["y"], cx, cy)
            self.prev[u] = {"theta": truth["theta"], "K": self._K(u, summary[u].mean), "e": truth["e"],
                            "x": usv[u]["x"], "y": usv[u]["y"], "tangent": truth["tangent"], "U": usv[u]["U"]}
            obs[u] = self._observe(u, summary[u], usv[u], truth)
            infos[u] = self._info(u, summary[u], usv[u], truth)
            self.paths[u].append((usv[u]["x"], usv[u]["y"]))
        return obs, infos

    def step(self, actions: dict[str, np.ndarray]):
        s = self.settings
        usv = self.usv_state()
        for u in self.agents:
            a = float(np.clip(np.asarray(actions[u], dtype=float).reshape(-1)[0], -1.0, 1.0))
            self.last_action[u] = a
            if self.backing[u] and self.back_target[u] is not None:
                tx, ty = self.back_target[u]
                self.psi_cmd[u] = math.atan2(ty - usv[u]["y"], tx - usv[u]["x"])
            else:
                self.psi_cmd[u] = usv[u]["psi"] + self.direction[u] * a * math.radians(s.heading_range_deg)
        self.usv_writer.write([v for u in self.usvs for v in (self.psi_cmd[u], self.U_cmd[u])])
        self.advance(self.filters)
        usv, probe = self.usv_state(), self.probe_state()
        cx, cy = self.centre()
        t = self.master.time
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        truncated = self.truncated_now
        for u in list(self.agents):
            summary = self.filters[u].summary()
            truth = self._truth(u, usv[u], probe[u])
            if self.metrics[u].update(t, truth["e"], usv[u]["x"], usv[u]["y"], cx, cy, usv[u]["energy_used"]):
                self.emit("acquired", f"{u} acquired its isotherm ({self.T_target[u]:.3f} degC)", agent=u,
                          cross_track_m=truth["e"])
            reward = self._reward(u, summary, usv[u], truth)
            self._update_back(u, reward, summary, usv[u])
            obs[u] = self._observe(u, summary, usv[u], truth)
            rewards[u] = float(reward)
            lost = s.lost_m > 0 and abs(truth["e"]) > s.lost_m
            empty = usv[u]["soc"] <= 0.0
            if lost:
                self.emit("lost", f"{u} is {abs(truth['e']):.0f} m from its isotherm", level="warning", agent=u)
            if empty:
                self.emit("battery_empty", f"{u} battery empty", level="warning", agent=u)
            terms[u] = bool(lost or empty)
            truncs[u] = bool(truncated and not terms[u])
            infos[u] = self._info(u, summary, usv[u], truth)
            self.paths[u].append((usv[u]["x"], usv[u]["y"]))
            self.prev[u].update(x=usv[u]["x"], y=usv[u]["y"], tangent=truth["tangent"], U=usv[u]["U"])
            if terms[u] or truncs[u]:
                infos[u]["metrics"] = self.metrics[u].result()
        self.agents = [u for u in self.agents if not (terms[u] or truncs[u])]
        if not self.agents:
            summary_all = mean_over([self.metrics[u].result() for u in self.usvs])
            for u in infos:
                infos[u]["episode_metrics"] = summary_all
        return obs, rewards, terms, truncs, infos

    # ---- pieces ----

    def _K(self, u: str, T: float) -> float:
        return float(np.clip((T - self.T_lo[u]) / (self.T_hi[u] - self.T_lo[u]), 0.0, 1.0))

    def _truth(self, u: str, state: dict, probe: dict) -> dict[str, float]:
        d = self.direction[u]
        e = cross_track(probe["T_true"], self.T_target[u], probe["dTdx"], probe["dTdy"], self.pol)
        e = float(np.clip(e, -1e9, 1e9))
        psi_d = los_heading(e, probe["dTdx"], probe["dTdy"], self.pol, d, self.lookahead)
        return {"e": e, "theta": wrap(psi_d - state["psi"]) / math.pi,
                "tangent": tangent_heading(probe["dTdx"], probe["dTdy"], self.pol, d)}

    def _observe(self, u: str, summary, state: dict, truth: dict) -> np.ndarray:
        s = self.settings
        if s.observation == "paper":
            return np.array([truth["theta"], self._K(u, summary.mean)], dtype=np.float32)
        return onboard_observation(summary, self.T_target[u], self.pol, self.direction[u], state["r"],
                                   self.r_max[u], self.last_action[u], s.T_scale, self.horizon, s.fine_T,
                                   state["U"], s.tolerance_m)

    def _info(self, u: str, summary, state: dict, truth: dict) -> dict[str, Any]:
        return {
            "sensor": sensor_info(summary, self.T_target[u], self.pol, self.direction[u], state),
            "cross_track_m": truth["e"],
            "position": (state["x"], state["y"]),
            "backing": self.backing[u],
        }

    def _reward(self, u: str, summary, state: dict, truth: dict) -> float:
        s, prev = self.settings, self.prev[u]
        if s.reward == "paper":
            K = self._K(u, summary.mean)
            if abs(summary.mean - self.T_target[u]) <= s.K_goal:
                r = s.r_arrive
            else:
                r = s.w1 * (truth["theta"] - prev["theta"]) - s.w2 * abs(K - prev["K"])
            prev["theta"], prev["K"] = truth["theta"], K
            return r
        dx, dy = state["x"] - prev["x"], state["y"] - prev["y"]
        along = dx * math.cos(prev["tangent"]) + dy * math.sin(prev["tangent"])
        nominal = max(prev["U"], 0.1) * s.control_period
        e, e0 = truth["e"], s.tolerance_m
        prev["theta"] = truth["theta"]
        weight = math.exp(-((e / e0) ** 2))
        if s.precision < 1.0:
            weight = 0.5 * (weight + math.exp(-((e / (s.precision * e0)) ** 2)))
        r = along / nominal * weight - 0.05 * min(abs(e) / e0, 10.0)
        if s.approach > 0.0:
            closer = (abs(prev["e"]) - abs(e)) / nominal
            r += s.approach * (1.0 - weight) * closer
        prev["e"] = e
        return r

    def _update_back(self, u: str, reward: float, summary, state: dict) -> None:
        s = self.settings
        if not s.back:
            return
        if abs(summary.mean - self.T_target[u]) <= s.K_goal:
            self.back_target[u] = (state["x"], state["y"])
        if self.backing[u]:
            tx, ty = self.back_target[u]
            if math.hypot(tx - state["x"], ty - state["y"]) <= max(s.tolerance_m, state["U"] * s.control_period):
                self.backing[u] = False
                self.back_count[u] = 0
                self.emit("back_done", f"{u} is back where it last met its isotherm", agent=u)
            return
        self.back_count[u] = self.back_count[u] + 1 if reward < s.back_threshold else 0
        if self.back_count[u] >= s.back_patience and self.back_target[u] is not None:
            self.backing[u] = True
            tx, ty = self.back_target[u]
            self.emit("back", f"{u} steers back to ({tx:.1f}, {ty:.1f}) after {self.back_count[u]} poor decisions",
                      agent=u, x=tx, y=ty)

    def state(self) -> np.ndarray:
        """Global state for centralized critics: every USV's position, heading and speed."""
        parts = []
        usv = self.usv_state()
        for u in self.possible_agents:
            parts.append([usv[u]["x"], usv[u]["y"], usv[u]["psi"], usv[u]["U"]])
        return np.asarray(parts, dtype=np.float32).ravel()
